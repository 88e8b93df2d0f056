//! `fbilc feedforward`: the learned F of a state's last trial on a new
//! reference.

use super::*;

/// The learned PIDs and F from a state's last trial (what `feedforward`
/// prints).
fn learned_from_state(dir: &Path, config: Option<&Path>) -> Result<(State, Loaded, LearnedPids)> {
    let last = last_trial(dir, config)?;
    if !last.loaded.experiment.learns_pid() {
        bail!(
            "feedforward: {} (the controller: {})",
            fbilc::fit::FEEDFORWARD_ONLY,
            last.loaded
                .experiment
                .nominal_loop()
                .controller()
                .describe()
        );
    }
    let learned = fbilc::experiment::learn_pids(
        &last.loaded.experiment,
        &fbilc::experiment::LearnedTrial {
            y_d: &last.state.y_d,
            u: &last.u,
            e: &last.e,
            u_ff: &last.u_ff,
            ilc_final_rmse: last.ilc_final,
        },
    )?;
    Ok((last.state, last.loaded, learned))
}

#[derive(Serialize)]
struct FeedforwardCmdJson {
    /// The PID to run beside the feedforward (the recommended one).
    pid: crate::summary::Gains,
    pid_key: String,
    /// How the gains are read: `pid (2.5)` or `pid_filtered (parallel, tf .., ..)`.
    pid_controller: String,
    /// The margins of that PID's loop on the plant.
    pid_margins: crate::summary::MarginsSummary,
    pid_max_pole_radius: f64,
    feedforward: crate::summary::FeedforwardJson,
    /// Data rows written (`u_ff(0..M-1)`).
    rows: usize,
    out: String,
    warnings: Vec<String>,
}

/// `fbilc feedforward`: the learned F applied to a new reference.
pub fn feedforward_cmd(
    dir: &Path,
    reference: &Path,
    out: &Path,
    config: Option<&Path>,
    json: bool,
) -> Result<()> {
    if let Some(state) = super::mimo::several_axes(dir, config)? {
        return super::mimo_learned::feedforward(dir, &state, reference, out, json);
    }
    let (state, loaded, learned) = learned_from_state(dir, config)?;
    let fit = match learned.feedforward {
        None => {
            bail!("the stored experiment has [feedforward] enabled = false: no learned feedforward")
        }
        Some(Err(e)) => bail!("no learned feedforward could be fitted to the last trial: {e}"),
        Some(Ok(f)) => f,
    };
    let two = learned
        .two_dof
        .as_ref()
        .expect("a fitted F gives a 2-DOF controller");
    let origin = reference.display().to_string();
    let cap = trialcsv::byte_cap(fbilc::error::MAX_SAMPLES);
    let text = fsio::read_text(reference, "reference file", cap)?;
    let table = trialcsv::parse(
        &text,
        &origin,
        &["y_d"],
        &["t"],
        Some(fbilc::error::MAX_SAMPLES + 1),
    )?;
    if table.get("t").is_some() {
        table.check_time(state.ts, &origin)?;
    }
    let y_d = table.column("y_d")?;
    if y_d.len() < 2 {
        bail!(
            "{origin}: the reference needs at least 2 rows (t = 0 and one more), found {}",
            y_d.len()
        );
    }
    let abs = check_output(out, dir, reference, "reference file", None)?;
    let u_ff = fit
        .feedforward
        .apply(y_d)
        .with_context(|| format!("{origin}: column y_d"))?;
    crate::signals::write_reference_feedforward(
        &abs,
        &u_ff,
        state.ts,
        &origin,
        &crate::state::short(&state.checksums.all),
        &loaded.units,
    )?;
    // F's own warnings, then the recommendation's about F and the 2-DOF
    // controller (selected by kind, not by wording).
    let mut warnings: Vec<String> = fit.warnings.iter().map(|w| w.to_string()).collect();
    warnings.extend(
        learned
            .recommended
            .warnings
            .iter()
            .filter(|w| w.topic() == fbilc::experiment::Topic::Feedforward)
            .map(crate::summary::warning_text),
    );
    let family = loaded
        .experiment
        .nominal_loop()
        .pid_family()?
        .map_or_else(|| "pid (2.5)".to_string(), |f| f.describe());
    if json {
        let out = FeedforwardCmdJson {
            pid: crate::summary::Gains {
                kp: two.gains.kp,
                ki: two.gains.ki,
                kd: two.gains.kd,
            },
            pid_key: two.pid_id.key(),
            pid_controller: family.clone(),
            pid_margins: (&learned.recommended.analysis.margins).into(),
            pid_max_pole_radius: learned.recommended.analysis.max_pole_radius,
            feedforward: crate::summary::feedforward_json(&fit),
            rows: u_ff.len(),
            out: abs.display().to_string(),
            warnings,
        };
        say!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    let ff = &fit.feedforward;
    say!(
        "learned feedforward F: {} from {} data ({}, relative residual {:.3e})",
        ff.structure.describe(),
        ff.data.key(),
        ff.describe_poles(),
        ff.fit_relative_residual
    );
    say!(
        "wrote {} rows of u_ff = F(y_d) to {}",
        u_ff.len(),
        abs.display()
    );
    say!(
        "run it with the PID {} ({}): {} as {family}",
        two.pid_id.key(),
        two.pid_id.label(),
        fbilc_config::text::gains_text(two.gains, 9)
    );
    let m = &learned.recommended.analysis.margins;
    say!("  its loop: {}", crate::print::margins_text(m));
    for w in &warnings {
        warn!("warning: {w}");
    }
    Ok(())
}

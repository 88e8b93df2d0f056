//! `fbilc fit-pid`: Algorithm 2 on a state's last trial or on a logged CSV.

use super::*;

/// The constraints `fit-pid` uses: the stored `[fit]` section's when it is
/// constrained, else fbilc's defaults.
fn fit_settings(loaded: Option<&Loaded>) -> (FitConstraints, FitOptions) {
    loaded
        .and_then(|l| {
            l.experiment
                .fit
                .constrained
                .map(|c| (c, l.experiment.fit.options.clone()))
        })
        .unwrap_or_default()
}

#[derive(Serialize)]
struct LiteralJson {
    kp: f64,
    ki: f64,
    kd: f64,
    relative_residual: f64,
    cond_phi: f64,
    /// null without the plant (`--trial` without `--config`).
    max_pole_radius: Option<f64>,
    stable: Option<bool>,
    /// The loop's margins (null without the plant or when it is unstable).
    margins: Option<crate::summary::MarginsSummary>,
}

#[derive(Serialize)]
struct FitPidJson {
    literal: LiteralJson,
    /// null without the experiment (`--trial` without `--config`).
    recommended_pid: Option<crate::summary::RecommendedPid>,
    fit_warnings: std::collections::BTreeMap<String, Vec<String>>,
    /// The learned feedforward F (with the experiment, when enabled).
    #[serde(skip_serializing_if = "Option::is_none")]
    learned_feedforward: Option<crate::summary::FeedforwardSummary>,
    /// The recommended PID with F.
    #[serde(skip_serializing_if = "Option::is_none")]
    learned_2dof: Option<crate::summary::TwoDofSummary>,
}

/// The literal fit (3.17): over the experiment's PID family (the paper's
/// PID, or a filtered PID with its `tf`), or the paper's PID without one;
/// an error naming why for a loop that learns its feedforward only.
fn literal_fit(
    u: &[f64],
    e: &[f64],
    ts: f64,
    loaded: Option<&Loaded>,
) -> Result<fbilc::fit::PidFit> {
    match loaded {
        Some(l) if !l.experiment.learns_pid() => bail!(
            "fit-pid: {} (the controller: {})",
            fbilc::fit::FEEDFORWARD_ONLY,
            l.experiment.nominal_loop().controller().describe()
        ),
        Some(l) => Ok(fbilc::fit::fit_pid_on(l.experiment.actual_loop(), u, e)?),
        None => Ok(fit_pid(u, e, ts)?),
    }
}

/// `fit-pid --json`: the literal fit and, with the experiment, the
/// `recommended_pid` object of `summary.json`.
fn fit_pid_json(
    u: &[f64],
    e: &[f64],
    u_ff: &[f64],
    ts: f64,
    loaded: Option<&Loaded>,
    ilc_final: f64,
) -> Result<()> {
    let fit = literal_fit(u, e, ts, loaded)?;
    let analysed = loaded
        .map(|l| analyse_fit_on(l.experiment.actual_loop(), fit.clone()))
        .transpose()?;
    let learned = match loaded {
        Some(l) => {
            let exp = &l.experiment;
            Some(fbilc::experiment::learn_pids(
                exp,
                &fbilc::experiment::LearnedTrial {
                    y_d: exp.y_d(),
                    u,
                    e,
                    u_ff,
                    ilc_final_rmse: ilc_final,
                },
            )?)
        }
        None => None,
    };
    let out = FitPidJson {
        literal: LiteralJson {
            kp: fit.gains.kp,
            ki: fit.gains.ki,
            kd: fit.gains.kd,
            relative_residual: fit.relative_residual,
            cond_phi: fit.cond_phi,
            max_pole_radius: analysed.as_ref().map(|a| a.max_pole_radius),
            stable: analysed.as_ref().map(|a| a.stable),
            margins: match (loaded, &analysed) {
                (Some(l), Some(a)) if a.stable => Some(
                    (&l.experiment
                        .actual_loop()
                        .with_gains(fit.gains)?
                        .margins()?)
                        .into(),
                ),
                _ => None,
            },
        },
        recommended_pid: learned
            .as_ref()
            .map(|p| crate::summary::recommended_pid(&p.recommended, ts)),
        learned_feedforward: learned
            .as_ref()
            .and_then(|p| p.feedforward.as_ref())
            .map(crate::summary::feedforward_summary),
        learned_2dof: learned
            .as_ref()
            .and_then(|p| p.two_dof.as_ref())
            .map(crate::summary::two_dof_summary),
        fit_warnings: learned
            .map(|p| {
                p.fit_warnings
                    .into_iter()
                    .map(|(id, w)| {
                        (
                            id.key(),
                            w.iter().map(crate::summary::warning_text).collect(),
                        )
                    })
                    .collect()
            })
            .unwrap_or_default(),
    };
    say!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}

pub fn fit_pid_cmd(
    dir: Option<&Path>,
    trial: Option<&Path>,
    ts: Option<f64>,
    config: Option<&Path>,
    method: Option<&str>,
    json: bool,
) -> Result<()> {
    if let (Some(d), None) = (dir, trial) {
        if let Some(state) = super::mimo::several_axes(d, config)? {
            return super::mimo_learned::fit_pid(d, &state, json);
        }
    }
    if let (None, Some(t), Some(c)) = (dir, trial, config) {
        if crate::config::is_mimo_file(c)? {
            let crate::config::AnyLoaded::Mimo(loaded) = ExperimentFile::load_any(c)? else {
                unreachable!("a file with several axes loads as one")
            };
            if let Some(ts) = ts.filter(|ts| (ts - loaded.ts).abs() > 1e-12 * loaded.ts) {
                bail!(
                    "--ts {ts} differs from the experiment's Ts = {} s (--ts may be left out \
                     with a MIMO --config)",
                    loaded.ts
                );
            }
            if method.is_some() {
                bail!(
                    "--method: with several axes both the literal and the constrained PIDs are \
                     fitted and shown"
                );
            }
            return super::mimo_learned::fit_pid_trial(t, *loaded, json);
        }
    }
    fit_pid_one_axis(dir, trial, ts, config, method, json)
}

fn fit_pid_one_axis(
    dir: Option<&Path>,
    trial: Option<&Path>,
    ts: Option<f64>,
    config: Option<&Path>,
    method: Option<&str>,
    json: bool,
) -> Result<()> {
    let ilc_final;
    let (u, e, u_ff, ts, loaded) = match (dir, trial) {
        (Some(d), None) => {
            let last = last_trial(d, config)?;
            ilc_final = last.ilc_final;
            (last.u, last.e, last.u_ff, last.state.ts, Some(last.loaded))
        }
        (None, Some(t)) => {
            let origin = t.display().to_string();
            let Some(ts) = ts else {
                bail!("--ts is required with --trial")
            };
            if !(ts.is_finite() && ts > 0.0) {
                bail!("--ts must be positive and finite, got {ts}");
            }
            let loaded = config.map(ExperimentFile::load).transpose()?;
            if let Some(l) = &loaded {
                l.experiment.actual.check_same_ts(ts)?;
            }
            // A logged trial of a rig: at most 10^8 samples.
            let cap = trialcsv::byte_cap(fbilc::error::MAX_SAMPLES);
            let text = fsio::read_text(t, "trial file", cap)?;
            let table = trialcsv::parse(&text, &origin, &["e", "u"], &["t", "u_ff"], None)?;
            if table.get("t").is_some() {
                table.check_time(ts, &origin)?;
            }
            let e = table.column("e")?.to_vec();
            ilc_final = rms(&e);
            let u_ff = match table.get("u_ff") {
                Some(_) => table.column("u_ff")?.to_vec(),
                None => Vec::new(),
            };
            (table.column("u")?.to_vec(), e, u_ff, ts, loaded)
        }
        _ => bail!("give either --state DIR or --trial TRIAL.csv (with --ts)"),
    };
    if json {
        return fit_pid_json(&u, &e, &u_ff, ts, loaded.as_ref(), ilc_final);
    }
    let plant = loaded.as_ref().map(|l| l.experiment.actual_loop().linear());
    let initial = loaded
        .as_ref()
        .map_or(fbilc::plant::PidGains::paper_initial(), |l| {
            l.experiment.pid
        });
    let stored_constrained = loaded
        .as_ref()
        .is_some_and(|l| l.experiment.fit.constrained.is_some());
    let method = match method {
        Some(m) => m,
        None if stored_constrained => "constrained",
        None => "literal",
    };
    let gains = match method {
        "literal" => {
            let fit = literal_fit(&u, &e, ts, loaded.as_ref())?;
            say!(
                "literal fit (3.17): {}; residual {:.6e} (relative {:.4}), cond(phi) = {:.4e}",
                fbilc_config::text::gains_text(fit.gains, 9),
                fit.residual_norm,
                fit.relative_residual,
                fit.cond_phi
            );
            fit
        }
        "constrained" => {
            let Some(p) = &plant else {
                bail!(
                    "--method constrained needs the plant: use --state, or --config with --trial"
                );
            };
            let (constraints, options) = fit_settings(loaded.as_ref());
            let source = if stored_constrained {
                "the experiment's [fit]"
            } else {
                "fbilc's defaults; the experiment has no constrained [fit]"
            };
            let f = fit_pid_constrained_on(p, &u, &e, initial, &constraints, &options)?;
            say!(
                "constrained fit ({}; {source}): {}; residual {:.6e}",
                constraints.describe(),
                fbilc_config::text::gains_text(f.pid.gains, 9),
                f.fit.residual_norm
            );
            f.fit
        }
        other => bail!("--method: expected literal or constrained, got `{other}`"),
    };
    match plant {
        Some(p) => {
            let l = analyse_fit_on(&p, gains)?;
            say!("closed-loop poles:");
            for z in &l.poles {
                say!("  {:+.9} {:+.9}i   |z| = {:.9}", z.re, z.im, z.norm());
            }
            say!(
                "largest |z| = {:.9}: {}",
                l.max_pole_radius,
                if l.stable { "stable" } else { "UNSTABLE" }
            );
            if l.stable {
                let m = p.with_gains(l.fit.gains)?.margins()?;
                say!("margins: {}", crate::print::margins_text(&m));
            } else {
                warn!("warning: the fitted PID gives an unstable loop; do not deploy it");
            }
        }
        None => say!("poles: give --config (the plant) to close the loop and check stability"),
    }
    Ok(())
}

//! `fbilc init`: a new learner state from an experiment file.

use super::*;

pub fn init(config: &Path, dir: &Path, force: bool, excitation: &[PathBuf]) -> Result<()> {
    if crate::config::is_mimo_file(config)? {
        return super::mimo::init(config, dir, force, excitation);
    }
    let origin = config.display().to_string();
    let Some(loaded) = load_or_excite(config, dir, excitation)? else {
        return Ok(());
    };
    let exp = &loaded.experiment;
    let ts = exp.nominal.ts();
    let y_d = exp.reference.sample(ts)?;
    learner_for(&loaded).with_context(|| format!("{origin}: cannot build the learner"))?;
    let _lock = new_state_dir(dir, force)?;
    let state_path = dir.join(STATE_FILE);
    let n = y_d.len() - 1;
    let ff_path = absolute(&dir.join(FEEDFORWARD_FILE))?;
    let mut state = State {
        format_version: FORMAT_VERSION,
        fingerprint: fingerprint(&loaded.resolved),
        config: loaded.resolved.clone(),
        ts,
        n,
        u_ff: exp.u0.clone().unwrap_or_else(|| vec![0.0; n]),
        y_d,
        u_prev: None,
        feedforward_file: Some(ff_path.display().to_string()),
        last_u: None,
        last_e: None,
        history: Vec::new(),
        guard: None,
        pending_extra: None,
        channels: None,
        mimo_guard: None,
        checksums: Checksums::default(),
    };
    state.check_finite()?;
    state.seal();
    // The reference, the feedforward for trial 0 and the state are one
    // write: a bad target among them changes none of them.
    let tag = feedforward_tag(0, &state.checksums.all);
    let reference = reference_csv(&state.y_d, ts);
    let feedforward = feedforward_csv(&state.u_ff, ts, &tag);
    let state_text = state.to_text()?;
    let identified_path = dir.join(IDENTIFIED_FILE);
    let reference_path = dir.join(REFERENCE_FILE);
    let mut parts: Vec<(&Path, &[u8], &str)> = vec![
        (&reference_path, reference.as_bytes(), "reference file"),
        (&ff_path, feedforward.as_bytes(), "feedforward file"),
        (&state_path, state_text.as_bytes(), "state"),
    ];
    if loaded.identified_plant.is_some() {
        // The experiment with its identified [model]: what `learn --config`
        // compares against.
        parts.push((
            &identified_path,
            loaded.resolved.as_bytes(),
            "identified experiment",
        ));
    }
    fsio::write_all(&parts)?;
    crate::out::commit();
    say!(
        "initialised {} for N = {} samples at Ts = {} s ({} backend); fingerprint {}",
        dir.display(),
        n,
        ts,
        exp.backend.name(),
        state.fingerprint
    );
    say!(
        "  wrote {} (the reference) and {} (the feedforward for trial 0)",
        dir.join(REFERENCE_FILE).display(),
        dir.join(FEEDFORWARD_FILE).display()
    );
    if loaded.identified_plant.is_some() {
        say!(
            "  wrote {} (the experiment with the identified [model]; pass it to learn --config)",
            identified_path.display()
        );
    }
    Ok(())
}

/// The experiment with its identified `[model]` (rig workflow).
pub const IDENTIFIED_FILE: &str = "identified.toml";

/// The experiment, or with `model = "identified"` and no `[model]`: without
/// `--excitation`, the excitation trials written to `dir` (and `None`);
/// with it, the experiment whose model is identified from their logs.
fn load_or_excite(config: &Path, dir: &Path, excitation: &[PathBuf]) -> Result<Option<Loaded>> {
    let (mut file, resolved, origin, stem) = ExperimentFile::read(config)?;
    if !(file.identifies() && file.model.is_none()) {
        if !excitation.is_empty() {
            bail!(
                "--excitation: only for [learning] model = \"identified\" without [model] \
                 (identifying the plant from excitation trials)"
            );
        }
        return Ok(Some(
            file.build(&stem, &origin, resolved)
                .with_context(|| format!("{origin}: invalid experiment"))?,
        ));
    }
    let plan = file
        .excitation_plan(None)
        .with_context(|| format!("{origin}: invalid experiment"))?;
    if excitation.is_empty() {
        write_excitation(dir, &plan, &origin)?;
        return Ok(None);
    }
    if excitation.len() != plan.u_ff.len() {
        bail!(
            "--excitation: {} log(s) given, the plan has {} excitation trial(s) \
             (learning.excitation_trials)",
            excitation.len(),
            plan.u_ff.len()
        );
    }
    let mut logs = Vec::new();
    for (path, u_ff) in excitation.iter().zip(&plan.u_ff) {
        logs.push(read_excitation_log(path, &plan, u_ff)?);
    }
    file.excitation_logs = Some(logs);
    let loaded = file
        .build(&stem, &origin, resolved)
        .with_context(|| format!("{origin}: invalid experiment"))?;
    if let Some(p) = &loaded.identified_plant {
        say!(
            "identified the plant from {} excitation log(s): {} taps explain {:.4} % of the output; an order-{} realisation with an input delay of {} samples fits them to {:.2e}",
            p.trials,
            p.taps.order,
            100.0 * p.taps.fit,
            p.order,
            p.delay,
            p.misfit
        );
    }
    Ok(Some(loaded))
}

/// `excitation_k.csv` (`t, u_ff`, t = 0..N-1) for each planned trial.
fn write_excitation(
    dir: &Path,
    plan: &fbilc_config::config::identified::ExcitationPlan,
    origin: &str,
) -> Result<()> {
    if std::fs::symlink_metadata(dir).is_err() {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create state folder {}", dir.display()))?;
    }
    let files: Vec<(PathBuf, String)> = plan
        .u_ff
        .iter()
        .enumerate()
        .map(|(k, u)| {
            let mut text = String::from("t,u_ff\n");
            for (i, v) in u.iter().enumerate() {
                text.push_str(&format!("{},{v:e}\n", i as f64 * plan.ts));
            }
            (dir.join(format!("excitation_{k}.csv")), text)
        })
        .collect();
    let parts: Vec<(&Path, &[u8], &str)> = files
        .iter()
        .map(|(p, t)| (p.as_path(), t.as_bytes(), "excitation file"))
        .collect();
    fsio::write_all(&parts)?;
    crate::out::commit();
    say!(
        "{origin}: model = \"identified\" and no [model]: fbilc designed {} excitation trial(s), a +-{} PRBS feedforward (seed {}, N = {} samples at Ts = {} s), within the actuator's limits",
        plan.u_ff.len(),
        plan.amplitude,
        plan.seed,
        plan.y_d.len() - 1,
        plan.ts
    );
    for (p, _) in &files {
        say!("  wrote {}", p.display());
    }
    say!(
        "  run each on the rig with the reference and the PID, log t,y (and u, the plant input, if you can), then: fbilc init --config {origin} --state {} --excitation LOG ...",
        dir.display()
    );
    Ok(())
}

/// One excitation trial's log: `t, y` and optionally `u` (the plant input;
/// else `u_ff + C e` from the reference) and `u_ff` (checked against the
/// plan's). Returns `(u(0..N), y(0..N))`.
fn read_excitation_log(
    path: &Path,
    plan: &fbilc_config::config::identified::ExcitationPlan,
    u_ff: &[f64],
) -> Result<(Vec<f64>, Vec<f64>)> {
    let n = plan.y_d.len() - 1;
    let origin = path.display().to_string();
    let text = fsio::read_text(path, "excitation log", trialcsv::byte_cap(n + 1))?;
    let table = trialcsv::parse(&text, &origin, &["t", "y"], &["u", "u_ff"], Some(n + 1))?;
    if table.rows != n + 1 {
        bail!(
            "{origin}: {} data rows, expected N + 1 = {} (one per sample t = 0..N)",
            table.rows,
            n + 1
        );
    }
    table.check_time(plan.ts, &origin)?;
    if let Some(logged) = table.get("u_ff") {
        let tol = 1e-6 * plan.amplitude;
        if let Some(i) = logged
            .iter()
            .zip(u_ff)
            .position(|(a, b)| (a - b).abs() > tol)
        {
            bail!(
                "{origin}: line {}: u_ff = {} is not the designed excitation's {} (was this log run with another excitation file?)",
                table.lines[i],
                logged[i],
                u_ff[i]
            );
        }
    }
    let y = table.column("y")?.to_vec();
    let u = match table.get("u") {
        Some(u) => u.to_vec(),
        None => TrialRecord::from_measured(&plan.y_d, &y, u_ff, plan.pid, plan.ts)?.u_applied,
    };
    Ok((u, y))
}

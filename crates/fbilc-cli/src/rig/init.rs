//! `fbilc init`: a new learner state from an experiment file.

use super::*;

pub fn init(config: &Path, dir: &Path, force: bool) -> Result<()> {
    let loaded = ExperimentFile::load(config)?;
    let origin = config.display().to_string();
    let exp = &loaded.experiment;
    let ts = exp.nominal.ts();
    let y_d = exp.reference.sample(ts)?;
    learner_for(&loaded).with_context(|| format!("{origin}: cannot build the learner"))?;
    if std::fs::symlink_metadata(dir).is_err() {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create state folder {}", dir.display()))?;
    }
    check_state_dir(dir)?;
    let _lock = Lock::acquire(dir)?;
    fsio::remove_stale_temps(dir, STATE_FILE);
    fsio::remove_stale_temps(dir, FEEDFORWARD_FILE);
    let state_path = dir.join(STATE_FILE);
    if std::fs::symlink_metadata(&state_path).is_ok() && !force {
        bail!(
            "{} already holds a learner state; use --force to overwrite it",
            dir.display()
        );
    }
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
    fsio::write_all(&[
        (
            &dir.join(REFERENCE_FILE),
            reference.as_bytes(),
            "reference file",
        ),
        (&ff_path, feedforward.as_bytes(), "feedforward file"),
        (&state_path, state_text.as_bytes(), "state"),
    ])?;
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
    Ok(())
}

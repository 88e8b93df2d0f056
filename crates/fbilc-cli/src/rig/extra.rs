//! The classic laws on the rig ([`fbilc::ilc::laws`]), and the model-free
//! law's two extra runs per update.
//!
//! The heuristic and gradient laws update from the logged trial alone, as
//! NOILC does. The model-free law needs the plant's response to two more
//! inputs after each trial (the adjoint by time reversal): `learn` writes
//! them to `extra_1_u_ff.csv` (`a_hat = mean(a)`) and `extra_2_u_ff.csv`
//! (`alpha rev(e) + a_hat`) in the state folder and keeps them in the state
//! (`pending_extra`); the rig runs each from rest with the reference, as a
//! trial; `learn --extra LOG1 LOG2` takes the two logs, in that order, and
//! writes the next feedforward. Until then `learn` refuses another trial and
//! `status` names the two runs. The files and the state are written as one
//! ([`crate::fsio::write_all`]), so a crash leaves either the old state or the
//! new one with its files.

use super::*;
use fbilc::ilc::laws::{Law, LawUpdater};

/// The extra runs' input files, in the state folder.
pub const EXTRA_FILES: [&str; 2] = ["extra_1_u_ff.csv", "extra_2_u_ff.csv"];

/// The law built on the stored experiment's nominal loop.
pub fn updater(loaded: &Loaded, learner: &NoilcLearner, law: &Law) -> Result<LawUpdater> {
    Ok(LawUpdater::new(
        law,
        loaded.experiment.nominal_loop(),
        learner.trial_len(),
        learner.relative_degree(),
    )?)
}

/// Writes the extra runs' inputs and the state that awaits them.
pub fn write_pending(
    dir: &Path,
    loaded: &Loaded,
    state: &mut State,
    k: usize,
    a: Vec<f64>,
    inputs: [Vec<f64>; 2],
) -> Result<()> {
    let paths = EXTRA_FILES.map(|f| dir.join(f));
    let files = [
        absolute(&paths[0])?.display().to_string(),
        absolute(&paths[1])?.display().to_string(),
    ];
    state.pending_extra = Some(crate::state::PendingExtra {
        trial: k,
        a,
        inputs,
        files: files.clone(),
    });
    let state_text = state.to_text()?;
    let short = crate::state::short(&state.checksums.all);
    let pending = state.pending_extra.as_ref().expect("just set");
    let texts: Vec<String> = (0..2)
        .map(|i| {
            let tag = format!(
                "# fbilc model-free extra run {} of 2 after trial {k}; state {short}",
                i + 1
            );
            feedforward_csv(&pending.inputs[i], state.ts, &tag)
        })
        .collect();
    fsio::write_all(&[
        (&paths[0], texts[0].as_bytes(), "extra run 1 input"),
        (&paths[1], texts[1].as_bytes(), "extra run 2 input"),
        (&dir.join(STATE_FILE), state_text.as_bytes(), "state"),
    ])?;
    crate::out::commit();
    let h = state.history.last().expect("trial k was just recorded");
    say!(
        "trial {k}: RMSE = {:.6e}{}; the model-free law needs two extra runs before the next \
         feedforward: run {} and then {} (each from rest, with the reference, as a trial), and \
         give their logs with `fbilc learn --state {} --extra LOG1 LOG2`",
        h.rmse,
        loaded.units.out(),
        files[0],
        files[1],
        dir.display()
    );
    Ok(())
}

/// `learn --extra LOG1 LOG2`: the model-free update from the two extra
/// runs' logs, the next feedforward written, the state saved.
pub fn learn_extra(
    dir: &Path,
    logs: &[PathBuf],
    out: Option<&Path>,
    config: Option<&Path>,
) -> Result<()> {
    let [log1, log2] = logs else {
        bail!("--extra takes the two extra runs' logs, LOG1 LOG2, in the order they were written");
    };
    check_state_dir(dir)?;
    let _lock = Lock::acquire(dir)?;
    fsio::remove_stale_temps(dir, STATE_FILE);
    fsio::remove_stale_temps(dir, FEEDFORWARD_FILE);
    let mut state = State::load(dir)?;
    check_config(&state, config)?;
    super::mimo::refuse_several_axes(&state, dir)?;
    let loaded = loaded_from(&state, dir)?;
    let Some(pending) = state.pending_extra.clone() else {
        bail!(
            "{}: no extra runs are pending (the model-free law asks for them after a trial; this \
             state's next step is a trial: `fbilc learn --state {} --trial TRIAL.csv`)",
            dir.display(),
            dir.display()
        );
    };
    let out_path = check_out_path(out.unwrap_or(&dir.join(FEEDFORWARD_FILE)), dir, log1)?;
    if out_path == absolute(log2)? {
        bail!(
            "--out is the extra run log {}: refusing to overwrite it",
            log2.display()
        );
    }
    let y1 = extra_output(log1, &state, &pending.inputs[0], &pending.files[0])?;
    let y2 = extra_output(log2, &state, &pending.inputs[1], &pending.files[1])?;
    if y1 == y2 && pending.inputs[0] != pending.inputs[1] {
        bail!(
            "{} and {}: the two extra runs logged the same output, bit for bit, for different \
             inputs: one log was given twice (or the drive did not run the second input); \
             nothing was learned",
            log1.display(),
            log2.display()
        );
    }
    let Some(law) = &loaded.experiment.law else {
        bail!("the stored experiment has no [learning] law, so no extra runs can be pending");
    };
    let learner = learner_for(&loaded)?;
    let updater = updater(&loaded, &learner, law)?;
    let next = updater
        .finish(&pending.a, &y1, &y2)
        .context("the model-free update from the extra runs failed")?;
    let next = learner.full_feedforward(&next[..learner.n()])?;
    state.pending_extra = None;
    if let Some(h) = state.history.last_mut() {
        h.extra_runs = Some(2);
    }
    let k = pending.trial;
    super::learn::write_next(dir, &mut state, next, &out_path, k)?;
    say!(
        "extra runs after trial {k} learned from (model-free law); feedforward for trial {} \
         written to {}",
        k + 1,
        out_path.display()
    );
    Ok(())
}

/// The measured output `y(0..N)` of an extra run's log, read and checked as
/// a trial's ([`super::learn::read_trial`]: rows, time, reference, the
/// divergence bound), its `u_ff` (when logged) the input it was given.
fn extra_output(log: &Path, state: &State, input: &[f64], file: &str) -> Result<Vec<f64>> {
    let origin = log.display().to_string();
    let table = super::learn::read_trial(log, &origin, state)?;
    if let Some(u) = table.get("u_ff") {
        for (k, (a, b)) in u.iter().zip(input).enumerate() {
            if (a - b).abs() > 1e-9 * (1.0 + b.abs()) {
                bail!(
                    "{origin}: line {}: u_ff = {a} differs from {file}'s {b} at sample {k}: this \
                     log is not of that extra run (give the logs in the order the files were \
                     written)",
                    table.lines[k]
                );
            }
        }
    }
    Ok(table.column("y")?.to_vec())
}

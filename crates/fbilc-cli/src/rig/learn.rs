//! `fbilc learn`: one logged trial in, the next feedforward out, the state
//! saved (see the module docs of [`crate::rig`] for what a crash can leave).

use super::*;
use fbilc::ilc::guard::{Guard, GuardAction, GuardState, TrialCheck};

/// What one trial gives: the next feedforward (with the guard's check), or
/// the model-free law's two extra runs to make first.
enum Step {
    Next(Vec<f64>, Option<Box<TrialCheck>>),
    Extra([Vec<f64>; 2]),
}

pub fn learn(
    dir: &Path,
    trial: &Path,
    out: Option<&Path>,
    config: Option<&Path>,
    again: bool,
    accept_implausible: bool,
) -> Result<()> {
    check_state_dir(dir)?;
    let _lock = Lock::acquire(dir)?;
    fsio::remove_stale_temps(dir, STATE_FILE);
    fsio::remove_stale_temps(dir, FEEDFORWARD_FILE);
    let mut state = State::load(dir)?;
    check_config(&state, config)?;
    if state.channels.is_some() {
        return super::mimo::learn(dir, state, trial, out, again, accept_implausible);
    }
    refuse_if_pending(&state, dir, trial)?;
    let loaded = loaded_from(&state, dir)?;
    let n = state.n;
    let out_path = check_out_path(out.unwrap_or(&dir.join(FEEDFORWARD_FILE)), dir, trial)?;
    let origin = trial.display().to_string();
    let table = read_trial(trial, &origin, &state)?;
    let u_applied: Vec<f64> = match table.get("u_ff") {
        Some(u) => u[..n].to_vec(),
        None => state.u_ff.clone(),
    };
    let y = table.column("y")?;
    let hash = trial_hash(y, &u_applied);
    let out_hash = output_hash(y);
    refuse_seen(&state, &hash, &out_hash, again, &origin)?;
    if !accept_implausible {
        if let Some(why) = implausible(&loaded, &state, &u_applied, y)? {
            bail!(
                "{origin}: {why}; nothing was learned from it (check the sensor, the drive and the \
                 log's columns; pass --accept-implausible to learn from it anyway)"
            );
        }
    }
    let rec = loaded
        .experiment
        .nominal_loop()
        .record_from_measured(&state.y_d, y, &u_applied)
        .with_context(|| format!("{origin}: the error is out of range"))?;
    let saturated_fraction = match table.get("u") {
        Some(u) => Some(logged_saturation(
            &loaded, &origin, &table, u, &rec.u, state.ts,
        )?),
        None => None,
    };
    let mut rec = rec;
    if let Some(u) = table.get("u") {
        // The guard identifies the plant from what it received.
        rec.u_applied = u.to_vec();
    }
    let e = rec.e.clone();
    let learner = learner_for(&loaded)?;
    let k = state.history.len();
    let step = next_step(&loaded, &learner, &mut state, k, &u_applied, &rec)
        .with_context(|| format!("{origin}: the learning update from this trial failed"))?;
    let check = match &step {
        Step::Next(_, c) => c.as_deref().cloned(),
        Step::Extra(_) => None,
    };
    let u_prev = state.u_prev.clone().unwrap_or_else(|| u_applied.clone());
    let cost = learner.cost(
        learner.window_error(&e)?,
        learner.window_feedforward(&u_applied)?,
        learner.window_feedforward(&u_prev)?,
    )?;
    // Algorithm 2 fits the input the plant received: the log's when it has one.
    let last_u = table.get("u").map_or(rec.u, <[f64]>::to_vec);
    let rmse = rms(&e);
    state.history.push(TrialEntry {
        trial: k,
        rmse,
        uff_norm: u_applied.iter().map(|v| v * v).sum::<f64>().sqrt(),
        cost,
        trial_hash: hash,
        output_hash: Some(out_hash),
        saturated_fraction,
        model_mismatch: check.as_ref().and_then(|c| c.given).map(|m| m.mismatch),
        guard_notes: check
            .as_ref()
            .map_or_else(Vec::new, |c| guard_notes(c, state.ts)),
        rmse_by_output: None,
        extra_runs: None,
    });
    state.u_prev = Some(u_applied.clone());
    state.last_u = Some(last_u);
    state.last_e = Some(e);
    let next = match step {
        Step::Next(next, _) => next,
        Step::Extra(inputs) => {
            return super::extra::write_pending(dir, &loaded, &mut state, k, u_applied, inputs)
        }
    };
    write_next(dir, &mut state, next, &out_path, k)?;
    say!(
        "trial {k}: RMSE = {rmse:.6e}{}; feedforward for trial {} written to {}",
        loaded.units.out(),
        k + 1,
        out_path.display()
    );
    if let Some(f) = saturated_fraction {
        say!("  the drive saturated on {:.2} % of the samples", 100.0 * f);
    }
    if let Some(c) = &check {
        print_check(c, state.guard.as_ref(), state.ts);
    }
    Ok(())
}

/// Refuses a trial already learned from (by its content `hash`, or its
/// measured output's `out_hash`: a log without `u_ff` hashes the state's
/// next feedforward, which learning has changed) unless `again`.
pub(super) fn refuse_seen(
    state: &State,
    hash: &str,
    out_hash: &str,
    again: bool,
    origin: &str,
) -> Result<()> {
    let seen = |h: &&TrialEntry| h.trial_hash == hash || h.output_hash.as_deref() == Some(out_hash);
    if let Some(h) = state.history.iter().find(seen) {
        if !again {
            bail!(
                "{origin}: this trial's content was already learned from as trial {} (hash {}); pass --again to learn from the same data once more",
                h.trial,
                &hash[..16]
            );
        }
    }
    Ok(())
}

/// Refuses a trial while the model-free law awaits its extra runs.
fn refuse_if_pending(state: &State, dir: &Path, trial: &Path) -> Result<()> {
    if let Some(p) = &state.pending_extra {
        bail!(
            "{}: the model-free law awaits its two extra runs after trial {}: run {} and then {} \
             (each from rest, with the reference), and give their logs with `fbilc learn --state {} \
             --extra LOG1 LOG2`; nothing was learned from {}",
            dir.display(),
            p.trial,
            p.files[0],
            p.files[1],
            dir.display(),
            trial.display()
        );
    }
    Ok(())
}

/// Writes the feedforward for trial `k + 1` to `out_path` and the state,
/// both checked and staged first: a bad target changes neither.
pub(super) fn write_next(
    dir: &Path,
    state: &mut State,
    next: Vec<f64>,
    out_path: &Path,
    k: usize,
) -> Result<()> {
    state.u_ff = next;
    state.feedforward_file = Some(out_path.display().to_string());
    let state_text = state.to_text()?;
    let tag = feedforward_tag(k + 1, &state.checksums.all);
    let feedforward = state_feedforward_csv(state, &tag);
    fsio::write_all(&[
        (out_path, feedforward.as_bytes(), "--out"),
        (&dir.join(STATE_FILE), state_text.as_bytes(), "state"),
    ])?;
    crate::out::commit();
    Ok(())
}

/// Why a logged output is implausible for this loop, or `None`: its RMS
/// over 1000 times the model's predicted output's (and the reference's), or
/// moving against the prediction (a centred correlation below -0.5: a sign
/// flip in the sensor or the drive). The prediction is the nominal loop run
/// with the applied feedforward.
fn implausible(loaded: &Loaded, state: &State, u_ff: &[f64], y: &[f64]) -> Result<Option<String>> {
    let pred = loaded
        .experiment
        .nominal_loop()
        .simulate(&state.y_d, u_ff, &fbilc::plant::Disturbances::none())?
        .y;
    Ok(implausible_output(y, &pred, &state.y_d))
}

/// Why a measured output `y` is implausible beside the model's prediction
/// `pred` for the reference `y_d` (see [`implausible`]), or `None`.
pub(super) fn implausible_output(y: &[f64], pred: &[f64], y_d: &[f64]) -> Option<String> {
    let scale = rms(pred).max(rms(y_d));
    if scale > 0.0 && rms(y) > 1000.0 * scale {
        return Some(format!(
            "the measured output's RMS {:.3e} is {:.0} times the model's prediction ({:.3e})",
            rms(y),
            rms(y) / scale,
            scale
        ));
    }
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let (my, mp) = (mean(y), mean(pred));
    let (mut xy, mut xx, mut yy) = (0.0, 0.0, 0.0);
    for (a, b) in y.iter().zip(pred) {
        xy += (a - my) * (b - mp);
        xx += (a - my) * (a - my);
        yy += (b - mp) * (b - mp);
    }
    if xx > 0.0 && yy > 0.0 && xy / (xx * yy).sqrt() < -0.5 {
        return Some(format!(
            "the measured output moves against the model's prediction (correlation {:.2}): a sign \
             flip in the sensor or the drive?",
            xy / (xx * yy).sqrt()
        ));
    }
    None
}

/// The next feedforward from this trial: a classic law's
/// ([`fbilc::ilc::laws`]; the model-free law's extra runs first), plain
/// NOILC (3.5), or NOILC through the learning guard with its state kept in
/// `state` ([`fbilc::ilc::guard`]).
fn next_step(
    loaded: &Loaded,
    learner: &NoilcLearner,
    state: &mut State,
    k: usize,
    u_applied: &[f64],
    rec: &TrialRecord,
) -> Result<Step> {
    if let Some(law) = &loaded.experiment.law {
        let updater = super::extra::updater(loaded, learner, law)?;
        if let Some(inputs) = updater.probes(u_applied, &rec.e)? {
            return Ok(Step::Extra(inputs));
        }
        let next = updater.update(u_applied, &rec.e)?;
        return Ok(Step::Next(
            learner.full_feedforward(&next[..learner.n()])?,
            None,
        ));
    }
    let settings = loaded.experiment.guard;
    if settings.is_plain() {
        return Ok(Step::Next(learner.update_trial(u_applied, &rec.e)?, None));
    }
    let guard = Guard::new(learner, loaded.experiment.nominal_loop(), settings);
    let mut gs = match &state.guard {
        Some(g) => g
            .to_state()
            .context("state.json: the learning guard's best trial is incomplete")?,
        None => GuardState::default(),
    };
    let (next, check) = guard.step(
        &mut gs,
        k,
        learner.window_feedforward(u_applied)?,
        learner.window_error(&rec.e)?,
        rec,
    )?;
    state.guard = Some((&gs).into());
    Ok(Step::Next(
        learner.full_feedforward(&next)?,
        Some(Box::new(check)),
    ))
}

/// The guard's warning and revert of a trial, for the history.
fn guard_notes(c: &TrialCheck, ts: f64) -> Vec<String> {
    let mut out: Vec<String> = c.warning(ts).into_iter().collect();
    if let GuardAction::Reverted { to } = c.action {
        out.push(format!(
            "safeguard: worse than trial {to}; learned from trial {to} with step {:.4}",
            c.step
        ));
    }
    out
}

/// What the guard saw in this trial and did about it.
fn print_check(c: &TrialCheck, g: Option<&crate::guard_state::GuardJson>, ts: f64) {
    if let Some(m) = &c.given {
        say!(
            "  model check: the measured error change differs from the given model's prediction by {:.2} % (noise explains {:.2} %){}",
            100.0 * m.mismatch,
            100.0 * m.noise_level.min(9.99),
            c.corrected_mismatch
                .map_or(String::new(), |v| format!("; from the corrected model's by {:.2} %", 100.0 * v))
        );
    }
    if let Some(w) = c.warning(ts) {
        warn!("warning: {w}");
    }
    if let Some(id) = &c.identified {
        say!(
            "  model: the plant corrected from {} trial pair(s): {} taps explain {:.4} % of the measured output changes (the given model {:.4} %)",
            id.pairs,
            id.order,
            100.0 * id.fit,
            100.0 * id.prior_fit
        );
    }
    for n in &c.notes {
        say!("  note: {n}");
    }
    if c.averaged_trials > 1 {
        say!(
            "  noise: at the noise floor (sigma {:.3e}); the next feedforward learns from the error averaged over the last {} trials",
            c.sigma,
            c.averaged_trials
        );
    }
    if let GuardAction::Reverted { to } = c.action {
        say!(
            "  safeguard: this trial is worse than trial {to} by more than the noise explains: the next feedforward starts again from trial {to}'s, with the step {:.4} ({} revert(s) so far)",
            c.step,
            g.map_or(0, |g| g.reverts)
        );
    }
}

/// The logged trial, checked against the state: N + 1 rows at its sample
/// time, its reference if it has one, and every output within the
/// divergence bound.
pub(super) fn read_trial(trial: &Path, origin: &str, state: &State) -> Result<trialcsv::Table> {
    let n = state.n;
    let text = fsio::read_text(trial, "trial file", trialcsv::byte_cap(n + 1))?;
    let table = trialcsv::parse(
        &text,
        origin,
        &["t", "y"],
        &["u_ff", "y_d", "u"],
        Some(n + 1),
    )?;
    check_rows_and_time(&table, origin, state)?;
    if let Some(yd) = table.get("y_d") {
        for (k, (a, b)) in yd.iter().zip(&state.y_d).enumerate() {
            if (a - b).abs() > 1e-9 * (1.0 + b.abs()) {
                bail!(
                    "{origin}: line {}: y_d = {a} differs from the state's reference {b} at sample {k}: this trial tracked another reference",
                    table.lines[k]
                );
            }
        }
    }
    let y = table.column("y")?;
    // A trial that left the divergence bound is a failed run or a sensor
    // fault: an update from it would be as wild as it is.
    let bound = fbilc::plant::divergence_bound(&state.y_d);
    if let Some(k) = y.iter().position(|v| v.abs() > bound) {
        bail!(
            "{origin}: line {}, column `y`: {:e} is beyond the divergence bound {bound:e} \
             (10^6 times the reference's largest value): the trial diverged or the sensor \
             failed; nothing was learned from it",
            table.lines[k],
            y[k]
        );
    }
    Ok(table)
}

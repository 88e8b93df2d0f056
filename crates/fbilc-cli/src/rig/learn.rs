//! `fbilc learn`: one logged trial in, the next feedforward out, the state
//! saved (see the module docs of [`crate::rig`] for what a crash can leave).

use super::*;

pub fn learn(
    dir: &Path,
    trial: &Path,
    out: Option<&Path>,
    config: Option<&Path>,
    again: bool,
) -> Result<()> {
    check_state_dir(dir)?;
    let _lock = Lock::acquire(dir)?;
    fsio::remove_stale_temps(dir, STATE_FILE);
    fsio::remove_stale_temps(dir, FEEDFORWARD_FILE);
    let mut state = State::load(dir)?;
    check_config(&state, config)?;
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
    // The same content, or the same measured output (a log without u_ff
    // hashes the state's next feedforward, which learning has changed).
    let seen =
        |h: &&TrialEntry| h.trial_hash == hash || h.output_hash.as_deref() == Some(&out_hash);
    if let Some(h) = state.history.iter().find(seen) {
        if !again {
            bail!(
                "{origin}: this trial's content was already learned from as trial {} (hash {}); pass --again to learn from the same data once more",
                h.trial,
                &hash[..16]
            );
        }
    }
    let rec =
        TrialRecord::from_measured(&state.y_d, y, &u_applied, loaded.experiment.pid, state.ts)
            .with_context(|| format!("{origin}: the error is out of range"))?;
    let saturated_fraction = match table.get("u") {
        Some(u) => Some(logged_saturation(
            &loaded, &origin, &table, u, &rec.u, state.ts,
        )?),
        None => None,
    };
    let e = rec.e;
    let learner = learner_for(&loaded)?;
    let next = learner
        .update_trial(&u_applied, &e)
        .with_context(|| format!("{origin}: the learning update from this trial failed"))?;
    let u_prev = state.u_prev.clone().unwrap_or_else(|| u_applied.clone());
    let cost = learner.cost(
        learner.window_error(&e)?,
        learner.window_feedforward(&u_applied)?,
        learner.window_feedforward(&u_prev)?,
    )?;
    // Algorithm 2 fits the input the plant received: the log's when it has one.
    let last_u = table.get("u").map_or(rec.u, <[f64]>::to_vec);
    let k = state.history.len();
    let rmse = rms(&e);
    state.history.push(TrialEntry {
        trial: k,
        rmse,
        uff_norm: u_applied.iter().map(|v| v * v).sum::<f64>().sqrt(),
        cost,
        trial_hash: hash,
        output_hash: Some(out_hash),
        saturated_fraction,
    });
    state.u_prev = Some(u_applied);
    state.u_ff = next;
    state.last_u = Some(last_u);
    state.last_e = Some(e);
    state.feedforward_file = Some(out_path.display().to_string());
    let state_text = state.to_text()?;
    let tag = feedforward_tag(k + 1, &state.checksums.all);
    let feedforward = feedforward_csv(&state.u_ff, state.ts, &tag);
    // The feedforward, then the state, both checked and staged first: a bad
    // target changes neither.
    fsio::write_all(&[
        (&out_path, feedforward.as_bytes(), "--out"),
        (&dir.join(STATE_FILE), state_text.as_bytes(), "state"),
    ])?;
    crate::out::commit();
    say!(
        "trial {k}: RMSE = {rmse:.6e}{}; feedforward for trial {} written to {}",
        loaded.units.out(),
        k + 1,
        out_path.display()
    );
    if let Some(f) = saturated_fraction {
        say!("  the drive saturated on {:.2} % of the samples", 100.0 * f);
    }
    Ok(())
}

/// The logged trial, checked against the state: N + 1 rows at its sample
/// time, its reference if it has one, and every output within the
/// divergence bound.
fn read_trial(trial: &Path, origin: &str, state: &State) -> Result<trialcsv::Table> {
    let n = state.n;
    let text = fsio::read_text(trial, "trial file", trialcsv::byte_cap(n + 1))?;
    let table = trialcsv::parse(
        &text,
        origin,
        &["t", "y"],
        &["u_ff", "y_d", "u"],
        Some(n + 1),
    )?;
    if table.rows != n + 1 {
        bail!(
            "{origin}: {} data rows, expected N + 1 = {} (one per sample t = 0..N)",
            table.rows,
            n + 1
        );
    }
    table.check_time(state.ts, origin)?;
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

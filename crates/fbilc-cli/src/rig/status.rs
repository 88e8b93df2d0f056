//! `fbilc status`: trials so far, RMSE per trial, beta, the feedforward's state.

use super::*;

pub(super) fn sparkline(values: &[f64]) -> String {
    const BARS: [char; 8] = ['▁', '▂', '▃', '▄', '▅', '▆', '▇', '█'];
    let logs: Vec<f64> = values.iter().map(|v| v.max(1e-300).log10()).collect();
    let (lo, hi) = logs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    logs.iter()
        .map(|v| {
            let f = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
            BARS[((f * 7.0).round() as usize).min(7)]
        })
        .collect()
}

/// How the feedforward file on disk relates to the state.
#[derive(Serialize, Debug, PartialEq)]
#[serde(rename_all = "snake_case")]
pub(super) enum FeedforwardAgreement {
    /// The file is the state's next feedforward.
    Agrees,
    /// The file is one learn ahead: the last `learn` stopped between its
    /// two writes; rerun it with the same trial.
    AheadOfState,
    /// The file is for an older trial or another state.
    Stale,
    /// The file is missing or unreadable.
    Missing,
    /// The model-free law awaits its two extra runs: no feedforward for
    /// the next trial yet.
    AwaitingExtraRuns,
}

pub(super) fn feedforward_agreement(state: &State) -> (FeedforwardAgreement, Option<String>) {
    if state.pending_extra.is_some() {
        return (
            FeedforwardAgreement::AwaitingExtraRuns,
            state.feedforward_file.clone(),
        );
    }
    let Some(path) = &state.feedforward_file else {
        return (FeedforwardAgreement::Missing, None);
    };
    let cap = trialcsv::byte_cap(state.n);
    let columns: Vec<String> = match &state.channels {
        Some(c) => c.inputs.iter().map(|i| format!("u_ff_{i}")).collect(),
        None => vec!["u_ff".into()],
    };
    let Ok(text) = fsio::read_text(Path::new(path), "feedforward file", cap) else {
        return (FeedforwardAgreement::Missing, Some(path.clone()));
    };
    let verdict = match parse_feedforward_tag(&text) {
        Some((trial, sum))
            if trial == state.next_trial() && state.checksums.all.starts_with(&sum) =>
        {
            let mut required = vec!["t"];
            required.extend(columns.iter().map(String::as_str));
            let values = trialcsv::parse(&text, path, &required, &[], Some(state.n));
            // Time-major, as the state keeps it.
            let read = values.ok().and_then(|t| {
                let cols: Option<Vec<&[f64]>> = columns.iter().map(|c| t.get(c)).collect();
                let cols = cols?;
                Some(
                    (0..t.rows)
                        .flat_map(|k| cols.iter().map(move |c| c[k]))
                        .collect::<Vec<f64>>(),
                )
            });
            match read {
                Some(v) if v == state.u_ff => FeedforwardAgreement::Agrees,
                _ => FeedforwardAgreement::Stale,
            }
        }
        Some((trial, _)) if trial == state.next_trial() + 1 => FeedforwardAgreement::AheadOfState,
        _ => FeedforwardAgreement::Stale,
    };
    (verdict, Some(path.clone()))
}

#[derive(Serialize)]
struct StatusJson {
    trials: usize,
    next_trial: usize,
    rmse: Vec<f64>,
    beta: Option<f64>,
    uff_norm: f64,
    n: usize,
    ts: f64,
    fingerprint: String,
    checksum: String,
    backend: &'static str,
    /// `none` or `exact`.
    constraints: &'static str,
    /// Per trial, when its log had the applied input `u`.
    saturated_fraction: Vec<Option<f64>>,
    feedforward_file: Option<String>,
    feedforward: FeedforwardAgreement,
    /// Per trial: the guard's model mismatch on the given model (null:
    /// trial 0 or plain NOILC).
    model_mismatch: Vec<Option<f64>>,
    /// The learning guard (null: plain NOILC).
    guard: Option<GuardStatus>,
    /// `noilc`, or the classic law of `[learning] law`.
    law: &'static str,
    /// What the rig runs next: `trial`, or the model-free law's `extra_runs`.
    next_run: &'static str,
    /// The model-free law's two extra runs awaited, in order (null: none).
    pending_extra: Option<PendingStatus>,
    /// Per trial, the extra runs learned from after it (model-free law: 2).
    extra_runs: Vec<usize>,
    /// The trial with the smallest RMSE so far (null: no trial yet).
    best_trial: Option<usize>,
}

#[derive(Serialize)]
struct PendingStatus {
    after_trial: usize,
    files: [String; 2],
}

#[derive(Serialize)]
struct GuardStatus {
    /// `given` or `adaptive`; `safeguard` on or off.
    model: &'static str,
    safeguard: bool,
    best_trial: Option<usize>,
    reverts: usize,
    /// The step factor the safeguard has shrunk to.
    step: f64,
    noise_sigma: Option<f64>,
    /// Trial pairs the plant correction rests on.
    identified_pairs: usize,
    /// Every warning and revert, trial by trial.
    notes: Vec<String>,
}

fn guard_status(loaded: &Loaded, state: &State) -> Option<GuardStatus> {
    let settings = loaded.experiment.guard;
    if settings.is_plain() {
        return None;
    }
    let g = state.guard.as_ref();
    Some(GuardStatus {
        model: settings.model.name(),
        safeguard: settings.safeguard,
        best_trial: g.and_then(|g| g.best_trial),
        reverts: g.map_or(0, |g| g.reverts),
        step: g.map_or(1.0, |g| g.step),
        noise_sigma: g.and_then(|g| g.sigma),
        identified_pairs: g.and_then(|g| g.pairs.as_ref()).map_or(0, |p| p.pairs),
        notes: state
            .history
            .iter()
            .flat_map(|h| h.guard_notes.iter().cloned())
            .collect(),
    })
}

pub fn status(dir: &Path, json: bool, config: Option<&Path>) -> Result<()> {
    check_state_dir(dir)?;
    let state = State::load(dir)?;
    check_config(&state, config)?;
    if state.channels.is_some() {
        return super::mimo::status(dir, &state, json);
    }
    let loaded = loaded_from(&state, dir)?;
    let learner = learner_for(&loaded)?;
    let backend = learner.backend_name();
    let (beta, _) = fbilc::ilc::convergence::convergence_factor(
        loaded.experiment.nominal_loop(),
        &state.y_d,
        &learner,
    )?;
    let (agreement, ff_file) = feedforward_agreement(&state);
    let rmse: Vec<f64> = state.history.iter().map(|h| h.rmse).collect();
    let out = StatusJson {
        trials: state.history.len(),
        next_trial: state.next_trial(),
        rmse: rmse.clone(),
        beta,
        uff_norm: state.u_ff.iter().map(|v| v * v).sum::<f64>().sqrt(),
        n: state.n,
        ts: state.ts,
        fingerprint: state.fingerprint.clone(),
        checksum: state.checksums.all.clone(),
        backend,
        constraints: learner.constraints().name(),
        saturated_fraction: state.history.iter().map(|h| h.saturated_fraction).collect(),
        feedforward_file: ff_file.clone(),
        feedforward: agreement,
        model_mismatch: state.history.iter().map(|h| h.model_mismatch).collect(),
        guard: guard_status(&loaded, &state),
        law: loaded.experiment.law.as_ref().map_or("noilc", |l| l.name()),
        next_run: if state.pending_extra.is_some() {
            "extra_runs"
        } else {
            "trial"
        },
        pending_extra: state.pending_extra.as_ref().map(|p| PendingStatus {
            after_trial: p.trial,
            files: p.files.clone(),
        }),
        extra_runs: state
            .history
            .iter()
            .map(|h| h.extra_runs.unwrap_or(0))
            .collect(),
        best_trial: (0..rmse.len()).min_by(|&a, &b| rmse[a].total_cmp(&rmse[b])),
    };
    if json {
        say!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    print_status(dir, &loaded, &state, &out, backend, ff_file);
    Ok(())
}

/// The status in words.
fn print_status(
    dir: &Path,
    loaded: &Loaded,
    state: &State,
    out: &StatusJson,
    backend: &str,
    ff_file: Option<String>,
) {
    let rmse = &out.rmse;
    let beta = out.beta;
    let unit = loaded.units.out();
    say!(
        "state {}: {} trials, N = {}, Ts = {} {}, {} backend, constraints {}",
        dir.display(),
        out.trials,
        out.n,
        out.ts,
        loaded.units.time,
        backend,
        out.constraints
    );
    if !rmse.is_empty() {
        say!("  RMSE per trial (log scale): {}", sparkline(rmse));
        for h in &state.history {
            let sat = h.saturated_fraction.map_or(String::new(), |f| {
                format!("   saturated {:.2} %", 100.0 * f)
            });
            let mm = h.model_mismatch.map_or(String::new(), |m| {
                format!("   model mismatch {:.2} %", 100.0 * m)
            });
            say!(
                "    trial {:>3}: RMSE = {:.6e}{unit}   ||u_ff|| = {:.4e}{}   J = {:.4e}{sat}{mm}",
                h.trial,
                h.rmse,
                h.uff_norm,
                loaded.units.inp(),
                h.cost
            );
            for n in &h.guard_notes {
                say!("               {n}");
            }
        }
    }
    if let (Some(b), Some(last)) = (out.best_trial, rmse.last()) {
        // The law learns on; it does not return to its best trial by itself
        // (NOILC's safeguard does, docs/robust-learning.md).
        if *last > 1.01 * rmse[b] {
            warn!(
                "warning: the last trial's RMSE {last:.4e}{unit} is {:.1} % above the best, trial {b} \
                 ({:.4e}{unit}); to return to it, run again the feedforward that trial ran with",
                100.0 * (last / rmse[b] - 1.0),
                rmse[b]
            );
        }
    }
    match beta {
        Some(b) => say!("  beta (4.27) = {b:.6}"),
        None => say!("  beta (4.27): not computed"),
    }
    say!(
        "  ||u_ff|| of the next trial = {:.6e}{}",
        out.uff_norm,
        loaded.units.inp()
    );
    print_feedforward(&out.feedforward, ff_file, out.next_trial);
    match &out.pending_extra {
        Some(p) => say!(
            "  next: the {} law's two extra runs after trial {}: run {} and then {} (each from \
             rest, with the reference), then `fbilc learn --state {} --extra LOG1 LOG2`",
            out.law,
            p.after_trial,
            p.files[0],
            p.files[1],
            dir.display()
        ),
        None => say!(
            "  next: trial {} ({} law), then `fbilc learn --state {} --trial TRIAL.csv`",
            out.next_trial,
            out.law,
            dir.display()
        ),
    }
}

/// Where the next feedforward file stands, in words.
pub(super) fn print_feedforward(
    agreement: &FeedforwardAgreement,
    ff_file: Option<String>,
    next_trial: usize,
) {
    let file = ff_file.unwrap_or_else(|| "(none recorded)".into());
    match agreement {
        FeedforwardAgreement::Agrees => say!(
            "  feedforward file {file}: for trial {}, agrees with the state",
            next_trial
        ),
        FeedforwardAgreement::AheadOfState => say!(
            "  feedforward file {file}: one trial ahead of the state (the last `learn` stopped between its two writes); rerun `fbilc learn` with the same trial"
        ),
        FeedforwardAgreement::Stale => say!(
            "  feedforward file {file}: does NOT hold the state's next feedforward (an older trial or another state); do not apply it"
        ),
        FeedforwardAgreement::Missing => say!("  feedforward file {file}: missing"),
        FeedforwardAgreement::AwaitingExtraRuns => {}
    }
}

//! The rig workflow on several axes (issue 28, docs/mimo.md): `init`,
//! `learn` and `status` on an experiment with several outputs and inputs.
//!
//! The state is the one-axis state ([`crate::state`], the same checksums,
//! lock and write order, so a crash leaves what it leaves on one axis) with
//! its `channels` named and its signals time-major: `y_d` and `last_e` hold
//! one value per output per sample, `u_ff`, `u_prev` and `last_u` one per
//! input. Files:
//! - `reference.csv`: `t,<output>,..` (the reference file's own layout);
//! - `next_u_ff.csv`: the tag line, then `t,u_ff_<input>,..` for `t = 0..N-1`;
//! - a trial log: `t` and `y_<output>` for every output, `t = 0..N`, and
//!   optionally `u_ff_<input>` (the feedforward that ran; all inputs or
//!   none), `u_<input>` (the input the plant received) and `y_d_<output>`
//!   (checked against the reference), the columns of `fbilc run`'s
//!   `signals.csv`.
//!
//! Learning is `fbilc run`'s: the learner its `[learning]` builds (dense,
//! Riccati or constrained MIMO NOILC) and, on by default, the never-worse
//! safeguard ([`fbilc::ilc::mimo::safeguard`]) with its best trial kept in
//! the state. Logging `fbilc run`'s trials and feeding them to `learn` gives
//! `run`'s feedforwards bit for bit (`crates/fbilc-cli/tests/mimo_rig.rs`).

use super::*;
use crate::config::mimo::MimoLoaded;
use crate::state::{Channels, MimoGuardJson};
use fbilc::experiment::mimo::TrialErrors;
use fbilc::ilc::mimo::safeguard::{relax, MimoSafeguard, Verdict};
use fbilc::ilc::mimo::Signals;

/// How far a logged input may pass an `[actuator]` limit (relative to the
/// limits' span) before the log and the config are said to disagree.
const LIMIT_TOLERANCE: f64 = 1e-6;

/// The state in `dir` when it has several axes (checked against
/// `--config`), for the commands that run them apart.
pub(super) fn several_axes(dir: &Path, config: Option<&Path>) -> Result<Option<State>> {
    check_state_dir(dir)?;
    let state = State::load(dir)?;
    if state.channels.is_none() {
        return Ok(None);
    }
    check_config(&state, config)?;
    Ok(Some(state))
}

/// Refuses a state with several axes for the commands that take one.
pub(super) fn refuse_several_axes(state: &State, dir: &Path) -> Result<()> {
    if state.channels.is_some() {
        bail!(
            "{}: this state has several axes: the model-free law's extra runs take one axis \
             (docs/mimo.md)",
            dir.display()
        );
    }
    Ok(())
}

/// `head`, then `t,<names>` and one row per sample of the time-major
/// `values` (`names.len()` per sample).
pub(super) fn columns_csv(head: &str, names: &[String], values: &[f64], ts: f64) -> String {
    let time = crate::signals::TimeFormat::new(ts);
    let width = names.len().max(1);
    let mut s = String::with_capacity(values.len() * 24 + head.len() + 64);
    s.push_str(head);
    s.push('t');
    for n in names {
        s.push(',');
        s.push_str(n);
    }
    s.push('\n');
    for (k, row) in values.chunks(width).enumerate() {
        time.write(&mut s, k);
        for v in row {
            s.push_str(&format!(",{v}"));
        }
        s.push('\n');
    }
    s
}

fn as_strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

pub(super) fn flatten(x: &[Vec<f64>]) -> Vec<f64> {
    x.iter().flatten().copied().collect()
}

pub(super) fn rows(x: &[f64], width: usize) -> Signals {
    x.chunks(width).map(<[f64]>::to_vec).collect()
}

/// The columns `prefix<name>` of `table`, time-major over `rows` rows.
pub(super) fn interleave(
    table: &trialcsv::Table,
    prefix: &str,
    names: &[String],
    rows: usize,
) -> Vec<f64> {
    let cols: Vec<&[f64]> = names
        .iter()
        .map(|n| table.get(&format!("{prefix}{n}")).unwrap_or(&[]))
        .collect();
    (0..rows)
        .flat_map(|t| cols.iter().map(move |c| c[t]))
        .collect()
}

/// The stored MIMO experiment, checked against the state's reference part.
pub(super) fn loaded_from(state: &State, dir: &Path) -> Result<MimoLoaded> {
    let file = dir.join(STATE_FILE);
    let origin = format!("{} (stored experiment)", file.display());
    let loaded = crate::config::load_mimo_text(&state.config, &origin, None, "state")?;
    let channels = Channels {
        outputs: loaded.outputs.clone(),
        inputs: loaded.inputs.clone(),
    };
    if state.channels.as_ref() != Some(&channels) {
        bail!(
            "{}: channels do not match its stored experiment's outputs {:?} and inputs {:?}",
            file.display(),
            channels.outputs,
            channels.inputs
        );
    }
    let reference = &loaded.experiment.reference;
    let n = reference.len() - 1;
    check_stored_reference(&file, state, loaded.ts, n, &flatten(reference))?;
    Ok(loaded)
}

/// `fbilc init` on an experiment with several axes.
pub(super) fn init(config: &Path, dir: &Path, force: bool, excitation: &[PathBuf]) -> Result<()> {
    let origin = config.display().to_string();
    if !excitation.is_empty() {
        bail!("--excitation: identifying the plant from excitation trials takes one axis");
    }
    let loaded = match ExperimentFile::load_any(config)? {
        crate::config::AnyLoaded::Mimo(m) => *m,
        crate::config::AnyLoaded::Siso(_) => bail!("{origin}: the experiment has one axis"),
    };
    let exp = &loaded.experiment;
    let built = exp
        .learner(false)
        .with_context(|| format!("{origin}: cannot build the learner"))?;
    let (outputs, inputs) = (&loaded.outputs, &loaded.inputs);
    let mut columns: Vec<String> = outputs.iter().map(|o| format!("y_{o}")).collect();
    columns.extend(outputs.iter().map(|o| format!("y_d_{o}")));
    columns.extend(inputs.iter().map(|i| format!("u_ff_{i}")));
    columns.extend(inputs.iter().map(|i| format!("u_{i}")));
    if let Some(c) = columns
        .iter()
        .enumerate()
        .find_map(|(i, c)| columns[..i].contains(c).then_some(c))
    {
        bail!(
            "{origin}: [model] outputs and inputs: the trial log's column `{c}` would stand for \
             two signals; rename an output or an input"
        );
    }
    let _lock = new_state_dir(dir, force)?;
    let state_path = dir.join(STATE_FILE);
    let m = inputs.len();
    let n = exp.reference.len() - 1;
    let ff_path = absolute(&dir.join(FEEDFORWARD_FILE))?;
    let mut state = fresh_state(&loaded, Some(ff_path.display().to_string()));
    state.check_finite()?;
    state.seal();
    let tag = feedforward_tag(0, &state.checksums.all);
    let reference = columns_csv("", outputs, &state.y_d, loaded.ts);
    let feedforward = state_feedforward_csv(&state, &tag);
    let state_text = state.to_text()?;
    let reference_path = dir.join(REFERENCE_FILE);
    fsio::write_all(&[
        (&reference_path, reference.as_bytes(), "reference file"),
        (&ff_path, feedforward.as_bytes(), "feedforward file"),
        (&state_path, state_text.as_bytes(), "state"),
    ])?;
    crate::out::commit();
    say!(
        "initialised {} for {} axes (outputs {}, inputs {}), N = {} samples at Ts = {} s ({} \
         backend); fingerprint {}",
        dir.display(),
        m,
        outputs.join(", "),
        inputs.join(", "),
        n,
        loaded.ts,
        built.backend,
        state.fingerprint
    );
    say!(
        "  wrote {} (the reference) and {} (the feedforward for trial 0)",
        reference_path.display(),
        ff_path.display()
    );
    say!(
        "  log each trial as t,{} (and u_ff_*, u_* if the drive logs them), then `fbilc learn \
         --state {} --trial TRIAL.csv`",
        outputs
            .iter()
            .map(|o| format!("y_{o}"))
            .collect::<Vec<_>>()
            .join(","),
        dir.display()
    );
    Ok(())
}

/// The state before any trial: zero feedforward, no history.
pub(super) fn fresh_state(loaded: &MimoLoaded, feedforward_file: Option<String>) -> State {
    let exp = &loaded.experiment;
    let (n, m) = (exp.reference.len() - 1, loaded.inputs.len());
    State {
        format_version: FORMAT_VERSION,
        fingerprint: fingerprint(&loaded.resolved),
        config: loaded.resolved.clone(),
        ts: loaded.ts,
        n,
        y_d: flatten(&exp.reference),
        u_ff: vec![0.0; n * m],
        u_prev: None,
        feedforward_file,
        last_u: None,
        last_e: None,
        history: Vec::new(),
        guard: None,
        pending_extra: None,
        channels: Some(Channels {
            outputs: loaded.outputs.clone(),
            inputs: loaded.inputs.clone(),
        }),
        mimo_guard: None,
        checksums: Checksums::default(),
    }
}

/// A logged trial checked against the state: N + 1 rows at its sample
/// time, every output within the divergence bound, its reference (if
/// logged) the state's, and its feedforward columns all or none.
pub(super) fn read_trial(
    trial: &Path,
    origin: &str,
    state: &State,
    c: &Channels,
) -> Result<trialcsv::Table> {
    let n = state.n;
    let named = |prefix: &str, names: &[String]| -> Vec<String> {
        names.iter().map(|x| format!("{prefix}{x}")).collect()
    };
    let mut required = vec!["t".to_string()];
    required.extend(named("y_", &c.outputs));
    let mut optional = named("u_ff_", &c.inputs);
    optional.extend(named("u_", &c.inputs));
    optional.extend(named("y_d_", &c.outputs));
    let text = fsio::read_text(trial, "trial file", trialcsv::byte_cap(n + 1))?;
    let table = trialcsv::parse(
        &text,
        origin,
        &as_strs(&required),
        &as_strs(&optional),
        Some(n + 1),
    )?;
    check_rows_and_time(&table, origin, state)?;
    for prefix in ["u_ff_", "u_"] {
        let present: Vec<&String> = c
            .inputs
            .iter()
            .filter(|i| table.get(&format!("{prefix}{i}")).is_some())
            .collect();
        if !present.is_empty() && present.len() < c.inputs.len() {
            let missing: Vec<String> = c
                .inputs
                .iter()
                .filter(|i| !present.contains(i))
                .map(|i| format!("{prefix}{i}"))
                .collect();
            bail!(
                "{origin}: has `{prefix}{}` but not {}: log the column for every input or for none",
                present[0],
                missing.join(", ")
            );
        }
    }
    let p = c.outputs.len();
    let bound = fbilc::plant::divergence_bound(&state.y_d);
    for (i, o) in c.outputs.iter().enumerate() {
        if let Some(yd) = table.get(&format!("y_d_{o}")) {
            for (k, a) in yd.iter().enumerate() {
                let b = state.y_d[k * p + i];
                if (a - b).abs() > 1e-9 * (1.0 + b.abs()) {
                    bail!(
                        "{origin}: line {}: y_d_{o} = {a} differs from the state's reference {b} \
                         at sample {k}: this trial tracked another reference",
                        table.lines[k]
                    );
                }
            }
        }
        let y = table.column(&format!("y_{o}"))?;
        if let Some(k) = y.iter().position(|v| v.abs() > bound) {
            bail!(
                "{origin}: line {}, column `y_{o}`: {:e} is beyond the divergence bound {bound:e} \
                 (10^6 times the reference's largest value): the trial diverged or the sensor \
                 failed; nothing was learned from it",
                table.lines[k],
                y[k]
            );
        }
    }
    Ok(table)
}

/// The fraction of samples `t = 0..N-1` at which some input was saturated:
/// at an `[actuator]` limit, box or rate (after refusing a log past one),
/// or without limits, where the drive applied something else than it was
/// commanded.
fn saturation(
    loaded: &MimoLoaded,
    origin: &str,
    table: &trialcsv::Table,
    u: &[f64],
    commanded: &[f64],
) -> Result<f64> {
    let m = loaded.inputs.len();
    let n = u.len() / m - 1;
    let ts = loaded.ts;
    let mut saturated = 0;
    for t in 0..n {
        let mut at_limit = false;
        for (i, name) in loaded.inputs.iter().enumerate() {
            let v = u[t * m + i];
            let Some(l) = &loaded.experiment.limits else {
                at_limit |= fbilc::plant::clipped(commanded[t * m + i], v);
                continue;
            };
            let tol = LIMIT_TOLERANCE * (l.u_max[i] - l.u_min[i]);
            if v > l.u_max[i] + tol || v < l.u_min[i] - tol {
                bail!(
                    "{origin}: line {}: the logged input u_{name} = {v} is outside [actuator] \
                     [{}, {}]: the drive and the config disagree about the limits",
                    table.lines[t],
                    l.u_min[i],
                    l.u_max[i]
                );
            }
            let step = l.axis(i).max_step(ts);
            let moved = (v - if t > 0 { u[(t - 1) * m + i] } else { 0.0 }).abs();
            if moved > step + tol {
                bail!(
                    "{origin}: line {}: the logged input u_{name} moves by {moved} from the \
                     sample before, more than [actuator] rate_max * Ts = {step}: the drive and \
                     the config disagree about the limits",
                    table.lines[t],
                );
            }
            at_limit |= v >= l.u_max[i] - tol || v <= l.u_min[i] + tol || moved >= step - tol;
        }
        saturated += usize::from(at_limit);
    }
    Ok(saturated as f64 / n as f64)
}

/// NOILC's cost (3.1) of a trial, `e' Q e + (u - u_prev)' R (u - u_prev) +
/// u' S u` over the lifted window (R on the change, S on the feedforward, as
/// the one-axis rig's).
fn cost(loaded: &MimoLoaded, e: &[f64], u: &[f64], u_prev: &[f64]) -> f64 {
    let du: Vec<f64> = u.iter().zip(u_prev).map(|(a, b)| a - b).collect();
    loaded.experiment.weights.cost(e, &du, u)
}

/// `fbilc learn` on a state with several axes: the lock is held and the
/// state loaded and checked against `--config` by the caller.
pub(super) fn learn(
    dir: &Path,
    mut state: State,
    trial: &Path,
    out: Option<&Path>,
    again: bool,
    accept_implausible: bool,
) -> Result<()> {
    let c = state.channels.clone().expect("a state with several axes");
    let loaded = loaded_from(&state, dir)?;
    let (n, p, m) = (state.n, c.outputs.len(), c.inputs.len());
    let out_path = check_out_path(out.unwrap_or(&dir.join(FEEDFORWARD_FILE)), dir, trial)?;
    let origin = trial.display().to_string();
    let table = read_trial(trial, &origin, &state, &c)?;
    let logged_ff = table.get(&format!("u_ff_{}", c.inputs[0])).is_some();
    let u_applied = if logged_ff {
        interleave(&table, "u_ff_", &c.inputs, n)
    } else {
        state.u_ff.clone()
    };
    let y = interleave(&table, "y_", &c.outputs, n + 1);
    let hash = trial_hash(&y, &u_applied);
    let out_hash = output_hash(&y);
    super::learn::refuse_seen(&state, &hash, &out_hash, again, &origin)?;
    let built = loaded.experiment.learner(false)?;
    let (y_d, u_rows) = (rows(&state.y_d, p), rows(&u_applied, m));
    if !accept_implausible {
        let pred = built.model_loop.simulate(&y_d, &u_rows)?.y;
        for (i, o) in c.outputs.iter().enumerate() {
            let column = |x: &Signals| x.iter().map(|v| v[i]).collect::<Vec<f64>>();
            let yi: Vec<f64> = y.iter().skip(i).step_by(p).copied().collect();
            if let Some(why) = super::learn::implausible_output(&yi, &column(&pred), &column(&y_d))
            {
                bail!(
                    "{origin}: output {o}: {why}; nothing was learned from it (check the sensor, \
                     the drive and the log's columns; pass --accept-implausible to learn from it \
                     anyway)"
                );
            }
        }
    }
    let rec = built
        .model_loop
        .record_from_measured(&y_d, rows(&y, p), &u_rows)
        .with_context(|| format!("{origin}: the error is out of range"))?;
    let logged_u = table
        .get(&format!("u_{}", c.inputs[0]))
        .map(|_| interleave(&table, "u_", &c.inputs, n + 1));
    let saturated_fraction = match &logged_u {
        Some(u) => Some(saturation(&loaded, &origin, &table, u, &flatten(&rec.u))?),
        None => None,
    };
    let errors = TrialErrors::of(&rec.e);
    let window = flatten(&rec.e[1..]);
    let k = state.history.len();
    let (mut notes, mut kept) = (Vec::new(), None);
    let next = if loaded.experiment.safeguard {
        let mut guard = match &state.mimo_guard {
            Some(g) => g
                .to_guard()
                .context("state.json: the safeguard's best trial is incomplete")?,
            None => MimoSafeguard::default(),
        };
        let (next, verdict) = guard
            .step(
                built.learner.as_ref(),
                k,
                errors.rmse,
                &u_applied,
                &window,
                &rec.e,
            )
            .with_context(|| format!("{origin}: the learning update from this trial failed"))?;
        kept = kept_line(k, errors.rmse, &guard, &verdict);
        if let Verdict::Reverted { note, .. } = verdict {
            notes.push(note);
        }
        state.mimo_guard = Some(MimoGuardJson::from_guard(&guard));
        next
    } else {
        let step = built
            .learner
            .update(&u_applied, &window)
            .with_context(|| format!("{origin}: the learning update from this trial failed"))?;
        relax(&u_applied, &step, 1.0)
    };
    let u_prev = state.u_prev.clone().unwrap_or_else(|| u_applied.clone());
    state.history.push(TrialEntry {
        trial: k,
        rmse: errors.rmse,
        uff_norm: u_applied.iter().map(|v| v * v).sum::<f64>().sqrt(),
        cost: cost(&loaded, &window, &u_applied, &u_prev),
        trial_hash: hash,
        output_hash: Some(out_hash),
        saturated_fraction,
        model_mismatch: None,
        guard_notes: notes.clone(),
        rmse_by_output: Some(errors.rmse_by_output.clone()),
        extra_runs: None,
    });
    state.u_prev = Some(u_applied);
    state.last_u = Some(logged_u.unwrap_or_else(|| flatten(&rec.u)));
    state.last_e = Some(flatten(&rec.e));
    super::learn::write_next(dir, &mut state, next, &out_path, k)?;
    let said = Said {
        saturated_fraction,
        notes: &notes,
        kept: kept.as_deref(),
    };
    print_learned(&c.outputs, &loaded, k, &errors, &out_path, &said);
    Ok(())
}

/// What `learn` says beyond the trial's errors: the saturation and what
/// the safeguard did.
struct Said<'a> {
    saturated_fraction: Option<f64>,
    notes: &'a [String],
    kept: Option<&'a str>,
}

/// `learn`'s lines: the trial's errors by output, where the next
/// feedforward went, then [`Said`].
fn print_learned(
    outputs: &[String],
    loaded: &MimoLoaded,
    k: usize,
    errors: &TrialErrors,
    out_path: &Path,
    said: &Said,
) {
    let by: Vec<String> = outputs
        .iter()
        .zip(&errors.rmse_by_output)
        .map(|(o, r)| format!("{o} {r:.4e}"))
        .collect();
    say!(
        "trial {k}: RMSE = {:.6e}{} ({}); feedforward for trial {} written to {}",
        errors.rmse,
        loaded.units.out(),
        by.join(", "),
        k + 1,
        out_path.display()
    );
    if let Some(f) = said.saturated_fraction {
        say!("  the drive saturated on {:.2} % of the samples", 100.0 * f);
    }
    for note in said.notes.iter().map(String::as_str).chain(said.kept) {
        say!("  safeguard: {note}");
    }
}

/// For a trial the safeguard built on although it is not the best: how far
/// above the best trial it is, and why that is allowed (said, not kept in
/// the history).
fn kept_line(k: usize, rmse: f64, guard: &MimoSafeguard, verdict: &Verdict) -> Option<String> {
    let b = guard
        .best
        .as_ref()
        .filter(|_| matches!(verdict, Verdict::Kept))?;
    Some(format!(
        "trial {k} is {:.1} % above the best, trial {} (RMSE {:.4e}): within the allowance (10 % \
         in mean square plus what the sensor noise explains), so it is built on",
        100.0 * (rmse / b.rmse - 1.0),
        b.trial,
        b.rmse
    ))
}

#[derive(Serialize)]
struct MimoStatusJson {
    kind: &'static str,
    trials: usize,
    next_trial: usize,
    outputs: Vec<String>,
    inputs: Vec<String>,
    /// Over all outputs and samples, per trial.
    rmse: Vec<f64>,
    /// Per output name, per trial.
    rmse_by_output: std::collections::BTreeMap<String, Vec<f64>>,
    /// `||u_ff||_2` of the next trial's feedforward, over all inputs.
    uff_norm: f64,
    n: usize,
    ts: f64,
    fingerprint: String,
    checksum: String,
    /// `dense`, `riccati` or `constrained`.
    backend: &'static str,
    /// Per trial, when its log had the applied inputs `u_*`.
    saturated_fraction: Vec<Option<f64>>,
    feedforward_file: Option<String>,
    feedforward: super::status::FeedforwardAgreement,
    /// The never-worse safeguard (null: off).
    safeguard: Option<MimoGuardStatus>,
    /// The trial with the smallest RMSE so far (null: no trial yet).
    best_trial: Option<usize>,
}

#[derive(Serialize)]
struct MimoGuardStatus {
    best_trial: Option<usize>,
    reverts: usize,
    /// The step factor the safeguard has shrunk to.
    step: f64,
    /// The smallest noise estimate per output seen, by name.
    noise_sigma: Option<std::collections::BTreeMap<String, f64>>,
    notes: Vec<String>,
}

impl MimoGuardStatus {
    fn print(&self) {
        let noise = self.noise_sigma.as_ref().map_or(String::new(), |s| {
            let by: Vec<String> = s.iter().map(|(o, v)| format!("{o} {v:.3e}")).collect();
            format!("; noise estimate {}", by.join(", "))
        });
        say!(
            "  safeguard: on; best trial {}, {} return(s) to it, step {}{noise}",
            self.best_trial.map_or("none yet".into(), |b| b.to_string()),
            self.reverts,
            self.step
        );
    }
}

/// `fbilc status` on a state with several axes.
pub(super) fn status(dir: &Path, state: &State, json: bool) -> Result<()> {
    let c = state.channels.clone().expect("a state with several axes");
    let loaded = loaded_from(state, dir)?;
    let built = loaded.experiment.learner(false)?;
    let (agreement, ff_file) = super::status::feedforward_agreement(state);
    let rmse: Vec<f64> = state.history.iter().map(|h| h.rmse).collect();
    let rmse_by_output = c
        .outputs
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let per: Vec<f64> = state
                .history
                .iter()
                .map(|h| h.rmse_by_output.as_ref().map_or(f64::NAN, |r| r[i]))
                .collect();
            (o.clone(), per)
        })
        .collect();
    let out = MimoStatusJson {
        kind: "mimo",
        trials: state.history.len(),
        next_trial: state.next_trial(),
        outputs: c.outputs.clone(),
        inputs: c.inputs.clone(),
        rmse: rmse.clone(),
        rmse_by_output,
        uff_norm: state.u_ff.iter().map(|v| v * v).sum::<f64>().sqrt(),
        n: state.n,
        ts: state.ts,
        fingerprint: state.fingerprint.clone(),
        checksum: state.checksums.all.clone(),
        backend: built.backend,
        saturated_fraction: state.history.iter().map(|h| h.saturated_fraction).collect(),
        feedforward_file: ff_file.clone(),
        feedforward: agreement,
        safeguard: loaded.experiment.safeguard.then(|| {
            let g = state.mimo_guard.as_ref();
            MimoGuardStatus {
                best_trial: g.and_then(|g| g.best_trial),
                reverts: g.map_or(0, |g| g.reverts),
                step: g.map_or(1.0, |g| g.gamma),
                noise_sigma: g
                    .and_then(|g| g.noise_sigma.as_ref())
                    .map(|s| c.outputs.iter().cloned().zip(s.iter().copied()).collect()),
                notes: state
                    .history
                    .iter()
                    .flat_map(|h| h.guard_notes.iter().cloned())
                    .collect(),
            }
        }),
        best_trial: (0..rmse.len()).min_by(|&a, &b| rmse[a].total_cmp(&rmse[b])),
    };
    if json {
        say!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    let unit = loaded.units.out();
    say!(
        "state {}: {} trials on {} axes (outputs {}, inputs {}), N = {}, Ts = {} {}, {} backend",
        dir.display(),
        out.trials,
        c.inputs.len(),
        c.outputs.join(", "),
        c.inputs.join(", "),
        out.n,
        out.ts,
        loaded.units.time,
        out.backend
    );
    if !rmse.is_empty() {
        say!(
            "  RMSE per trial (log scale): {}",
            super::status::sparkline(&rmse)
        );
        for h in &state.history {
            let by: Vec<String> = c
                .outputs
                .iter()
                .zip(h.rmse_by_output.iter().flatten())
                .map(|(o, r)| format!("{o} {r:.4e}"))
                .collect();
            let sat = h.saturated_fraction.map_or(String::new(), |f| {
                format!("   saturated {:.2} %", 100.0 * f)
            });
            say!(
                "    trial {:>3}: RMSE = {:.6e}{unit} ({})   ||u_ff|| = {:.4e}{}   J = {:.4e}{sat}",
                h.trial,
                h.rmse,
                by.join(", "),
                h.uff_norm,
                loaded.units.inp(),
                h.cost
            );
            for n in &h.guard_notes {
                say!("               {n}");
            }
        }
    }
    if let Some(g) = &out.safeguard {
        g.print();
    }
    say!(
        "  ||u_ff|| of the next trial = {:.6e}{}",
        out.uff_norm,
        loaded.units.inp()
    );
    super::status::print_feedforward(&out.feedforward, ff_file, out.next_trial);
    say!(
        "  next: trial {}, then `fbilc learn --state {} --trial TRIAL.csv`",
        out.next_trial,
        dir.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbilc::ilc::mimo::safeguard::MimoBest;

    /// A trial built on that is not the best says how far above the best it
    /// is; a new best and a return say nothing more here.
    #[test]
    fn a_kept_trial_says_how_far_above_the_best_it_is() {
        let guard = MimoSafeguard {
            best: Some(MimoBest {
                trial: 2,
                rmse: 0.5,
                u: Vec::new(),
                e: Vec::new(),
            }),
            ..MimoSafeguard::default()
        };
        assert_eq!(
            kept_line(7, 0.52, &guard, &Verdict::Kept).unwrap(),
            "trial 7 is 4.0 % above the best, trial 2 (RMSE 5.0000e-1): within the allowance \
             (10 % in mean square plus what the sensor noise explains), so it is built on"
        );
        assert_eq!(kept_line(7, 0.5, &guard, &Verdict::NewBest), None);
        let back = Verdict::Reverted {
            to: 2,
            note: String::new(),
        };
        assert_eq!(kept_line(7, 0.9, &guard, &back), None);
        assert_eq!(
            kept_line(7, 0.52, &MimoSafeguard::default(), &Verdict::Kept),
            None
        );
    }
}

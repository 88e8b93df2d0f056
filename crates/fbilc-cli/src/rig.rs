//! The between-trials workflow for a real rig: `init`, `learn`, `status`,
//! `fit-pid`. The PID and the feedforward run in the drive; between trials
//! these commands read the logged trial and write the next feedforward.
//!
//! ## What a crash can leave
//! `learn` holds the state's OS lock, computes everything in memory, checks
//! that every number is finite, then writes the next feedforward (tagged
//! with the trial it is for and the new state's checksum) and only then the
//! state, each atomically. A crash at any point leaves either the old pair,
//! or the new feedforward beside the old state (the tag says it is one trial
//! ahead; rerunning `learn` with the same trial writes the same pair), or
//! the new pair. `status` says which.

use anyhow::{bail, Context, Result};
use fbilc::experiment::LearnedPids;
use fbilc::fit::{analyse_fit, fit_pid};
use fbilc::fit::{fit_pid_constrained, FitConstraints, FitOptions};
use fbilc::ilc::{Learner, NoilcLearner};
use fbilc::plant::{rms, TrialRecord};
use serde::Serialize;
use std::path::{Path, PathBuf};

use crate::config::{load_text, ExperimentFile, Loaded};
use crate::fsio::{self, Lock};
use crate::state::{
    feedforward_tag, fingerprint, parse_feedforward_tag, trial_hash, Checksums, State, TrialEntry,
    FEEDFORWARD_FILE, FORMAT_VERSION, REFERENCE_FILE, STATE_FILE,
};
use crate::trialcsv;

/// The state's experiment, rebuilt and checked against the state's reference
/// part (so an edited `ts`, `N` or `y_d` is named even if re-sealed).
fn loaded_from(state: &State, dir: &Path) -> Result<Loaded> {
    let origin = format!("{} (stored experiment)", dir.join(STATE_FILE).display());
    let loaded = load_text(&state.config, &origin, None, "state")?;
    let ts = loaded.experiment.nominal.ts();
    let file = dir.join(STATE_FILE);
    if (ts - state.ts).abs() > 1e-12 * ts {
        bail!(
            "{}: ts = {} but its stored experiment has Ts = {ts} s",
            file.display(),
            state.ts
        );
    }
    let y_d = loaded.experiment.reference.sample(ts)?;
    if y_d.len() != state.n + 1 {
        bail!(
            "{}: n = {} but its stored experiment has N = {}",
            file.display(),
            state.n,
            y_d.len() - 1
        );
    }
    if let Some(k) = (0..y_d.len()).find(|&k| y_d[k] != state.y_d[k]) {
        bail!(
            "{}: y_d[{k}] = {} but its stored experiment gives {}",
            file.display(),
            state.y_d[k],
            y_d[k]
        );
    }
    Ok(loaded)
}

/// The state's learner: the one the stored experiment builds
/// ([`fbilc::experiment::CheckedExperiment::learner`]); `loaded_from` checked
/// that the state's reference is the experiment's.
fn learner_for(loaded: &Loaded) -> Result<NoilcLearner> {
    Ok(loaded.experiment.learner()?)
}

/// The saturated fraction of a logged applied input `u(0..N)` over
/// `t = 0..N-1`. With `[actuator]`: the samples at a limit (within the
/// tolerance), after refusing a log that passes a limit by more than it
/// (the drive and the config disagree). Without: the samples where the drive
/// applied something else than the commanded `u_ff + C e` (`commanded`).
fn logged_saturation(
    loaded: &Loaded,
    origin: &str,
    table: &trialcsv::Table,
    u: &[f64],
    commanded: &[f64],
    ts: f64,
) -> Result<f64> {
    let n = u.len() - 1;
    let Some(a) = loaded.experiment.actuator.as_ref() else {
        let clipped = (0..n)
            .filter(|&t| fbilc::plant::clipped(commanded[t], u[t]))
            .count();
        return Ok(clipped as f64 / n as f64);
    };
    let tol = loaded.log_tolerance.unwrap_or(0.0);
    let (worst, at) = a.violation(&u[..n], ts);
    if let (Some(t), true) = (at, worst > tol) {
        let v = u[t];
        let which = if v > a.u_max {
            format!("above u_max = {}", a.u_max)
        } else if v < a.u_min {
            format!("below u_min = {}", a.u_min)
        } else {
            format!(
                "a step of {} from the sample before, beyond rate_max * Ts = {}",
                v - if t > 0 { u[t - 1] } else { 0.0 },
                a.max_step(ts)
            )
        };
        bail!(
            "{origin}: line {}: the logged input u = {v} is {which} by {worst:.3e}, more than \
             [actuator] tolerance = {tol:.3e}: the drive and the config disagree about the limits",
            table.lines[t]
        );
    }
    let at_limit = a.at_limit(&u[..n], ts, tol.max(1e-12));
    Ok(at_limit.iter().filter(|&&b| b).count() as f64 / n as f64)
}

fn check_config(state: &State, config: Option<&Path>) -> Result<()> {
    if let Some(p) = config {
        let loaded = ExperimentFile::load(p)?;
        let fp = fingerprint(&loaded.resolved);
        if fp != state.fingerprint {
            bail!(
                "the state was written by a different config: its fingerprint is {}, {} has {fp}",
                state.fingerprint,
                p.display(),
            );
        }
    }
    Ok(())
}

/// `t,u_ff` rows for `t = 0..N-1` after the tag line.
fn feedforward_csv(u: &[f64], ts: f64, tag: &str) -> String {
    let mut s = String::with_capacity(u.len() * 24 + 80);
    s.push_str(tag);
    s.push_str("\nt,u_ff\n");
    for (k, v) in u.iter().enumerate() {
        s.push_str(&format!("{},{}\n", k as f64 * ts, v));
    }
    s
}

fn reference_csv(y_d: &[f64], ts: f64) -> String {
    let mut s = String::from("t,y_d\n");
    for (k, v) in y_d.iter().enumerate() {
        s.push_str(&format!("{},{}\n", k as f64 * ts, v));
    }
    s
}

/// Refuses a state folder path that is not a folder (or a symlink to one is
/// fine: it is the user's folder).
fn check_state_dir(dir: &Path) -> Result<()> {
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(m) => bail!(
            "state folder {} is {}, not a folder",
            dir.display(),
            fsio::kind(&m)
        ),
        Err(_) => bail!(
            "no learner state in {} (missing {}); create one with `fbilc init`",
            dir.display(),
            dir.join(STATE_FILE).display()
        ),
    }
}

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
        checksums: Checksums::default(),
    };
    state.check_finite()?;
    state.seal();
    fsio::atomic_write(
        &dir.join(REFERENCE_FILE),
        reference_csv(&state.y_d, ts).as_bytes(),
        "reference file",
    )?;
    let tag = feedforward_tag(0, &state.checksums.all);
    fsio::atomic_write(
        &ff_path,
        feedforward_csv(&state.u_ff, ts, &tag).as_bytes(),
        "feedforward file",
    )?;
    state.save(dir)?;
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

/// An absolute form of `p` (its folder canonicalised, the name kept).
fn absolute(p: &Path) -> Result<PathBuf> {
    let parent = fsio::parent_of(p);
    let dir = parent
        .canonicalize()
        .with_context(|| format!("folder {} does not exist", parent.display()))?;
    match p.file_name() {
        Some(name) => Ok(dir.join(name)),
        None => bail!("{}: not a file path", p.display()),
    }
}

/// Where `learn` may write the next feedforward (see `fbilc learn --help`).
fn check_out_path(out: &Path, dir: &Path, trial: &Path) -> Result<PathBuf> {
    check_output(out, dir, trial, "trial file", Some(FEEDFORWARD_FILE))
}

/// An output path that is not `input` (named `what`) and not inside the state
/// folder, except the state's own file `allowed` there.
fn check_output(
    out: &Path,
    dir: &Path,
    input: &Path,
    what: &str,
    allowed: Option<&str>,
) -> Result<PathBuf> {
    let abs = absolute(out)?;
    fsio::check_write_target(&abs, "--out")?;
    if fsio::same_file(&abs, input) {
        bail!(
            "--out {} is the {what} itself; write the feedforward elsewhere",
            out.display()
        );
    }
    let state_dir = dir
        .canonicalize()
        .with_context(|| format!("cannot resolve state folder {}", dir.display()))?;
    if fsio::parent_of(&abs) == state_dir && allowed.is_none_or(|f| abs != state_dir.join(f)) {
        match allowed {
            Some(f) => bail!(
                "--out {} is inside the state folder {}; only the default {f} may be written there",
                out.display(),
                dir.display()
            ),
            None => bail!(
                "--out {} is inside the state folder {}; write the feedforward for a new reference elsewhere",
                out.display(),
                dir.display()
            ),
        }
    }
    Ok(abs)
}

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
    let text = fsio::read_text(trial, "trial file", trialcsv::byte_cap(n + 1))?;
    let table = trialcsv::parse(
        &text,
        &origin,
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
    table.check_time(state.ts, &origin)?;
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
    let u_applied: Vec<f64> = match table.get("u_ff") {
        Some(u) => u[..n].to_vec(),
        None => state.u_ff.clone(),
    };
    let y = table.column("y")?;
    let hash = trial_hash(y, &u_applied);
    if let Some(h) = state.history.iter().find(|h| h.trial_hash == hash) {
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
    let next = learner.update_trial(&u_applied, &e)?;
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
        saturated_fraction,
    });
    state.u_prev = Some(u_applied);
    state.u_ff = next;
    state.last_u = Some(last_u);
    state.last_e = Some(e);
    state.feedforward_file = Some(out_path.display().to_string());
    state.check_finite()?;
    state.seal();
    let tag = feedforward_tag(k + 1, &state.checksums.all);
    fsio::atomic_write(
        &out_path,
        feedforward_csv(&state.u_ff, state.ts, &tag).as_bytes(),
        "--out",
    )?;
    state.save(dir)?;
    crate::out::commit();
    say!(
        "trial {k}: RMSE = {rmse:.6e}; feedforward for trial {} written to {}",
        k + 1,
        out_path.display()
    );
    if let Some(f) = saturated_fraction {
        say!("  the drive saturated on {:.2} % of the samples", 100.0 * f);
    }
    Ok(())
}

fn sparkline(values: &[f64]) -> String {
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
enum FeedforwardAgreement {
    /// The file is the state's next feedforward.
    Agrees,
    /// The file is one learn ahead: the last `learn` stopped between its
    /// two writes; rerun it with the same trial.
    AheadOfState,
    /// The file is for an older trial or another state.
    Stale,
    /// The file is missing or unreadable.
    Missing,
}

fn feedforward_agreement(state: &State) -> (FeedforwardAgreement, Option<String>) {
    let Some(path) = &state.feedforward_file else {
        return (FeedforwardAgreement::Missing, None);
    };
    let cap = trialcsv::byte_cap(state.n);
    let Ok(text) = fsio::read_text(Path::new(path), "feedforward file", cap) else {
        return (FeedforwardAgreement::Missing, Some(path.clone()));
    };
    let verdict = match parse_feedforward_tag(&text) {
        Some((trial, sum))
            if trial == state.next_trial() && state.checksums.all.starts_with(&sum) =>
        {
            let values = trialcsv::parse(&text, path, &["t", "u_ff"], &[], Some(state.n));
            match values {
                Ok(t) if t.get("u_ff") == Some(&state.u_ff[..]) => FeedforwardAgreement::Agrees,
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
}

pub fn status(dir: &Path, json: bool, config: Option<&Path>) -> Result<()> {
    check_state_dir(dir)?;
    let state = State::load(dir)?;
    check_config(&state, config)?;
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
    };
    if json {
        say!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    say!(
        "state {}: {} trials, N = {}, Ts = {} s, {} backend, constraints {}",
        dir.display(),
        out.trials,
        out.n,
        out.ts,
        backend,
        out.constraints
    );
    if !rmse.is_empty() {
        say!("  RMSE per trial (log scale): {}", sparkline(&rmse));
        for h in &state.history {
            let sat = h.saturated_fraction.map_or(String::new(), |f| {
                format!("   saturated {:.2} %", 100.0 * f)
            });
            say!(
                "    trial {:>3}: RMSE = {:.6e}   ||u_ff|| = {:.4e}   J = {:.4e}{sat}",
                h.trial,
                h.rmse,
                h.uff_norm,
                h.cost
            );
        }
    }
    match beta {
        Some(b) => say!("  beta (4.27) = {b:.6}"),
        None => say!("  beta (4.27): not computed"),
    }
    say!("  ||u_ff|| of the next trial = {:.6e}", out.uff_norm);
    let file = ff_file.unwrap_or_else(|| "(none recorded)".into());
    match out.feedforward {
        FeedforwardAgreement::Agrees => say!(
            "  feedforward file {file}: for trial {}, agrees with the state",
            out.next_trial
        ),
        FeedforwardAgreement::AheadOfState => say!(
            "  feedforward file {file}: one trial ahead of the state (the last `learn` stopped between its two writes); rerun `fbilc learn` with the same trial"
        ),
        FeedforwardAgreement::Stale => say!(
            "  feedforward file {file}: does NOT hold the state's next feedforward (an older trial or another state); do not apply it"
        ),
        FeedforwardAgreement::Missing => say!("  feedforward file {file}: missing"),
    }
    Ok(())
}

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
    let fit = fit_pid(u, e, ts)?;
    let analysed = loaded
        .map(|l| analyse_fit(&l.experiment.actual, fit.clone()))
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
    let plant = loaded.as_ref().map(|l| l.experiment.actual.clone());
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
            let fit = fit_pid(&u, &e, ts)?;
            say!(
                "literal fit (3.17): Kp = {:.9}, Ki = {:.9}, Kd = {:.9}; residual {:.6e} (relative {:.4}), cond(phi) = {:.4e}",
                fit.gains.kp, fit.gains.ki, fit.gains.kd, fit.residual_norm, fit.relative_residual, fit.cond_phi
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
            let f = fit_pid_constrained(p, &u, &e, initial, &constraints, &options)?;
            say!(
                "constrained fit ({}; {source}): Kp = {:.9}, Ki = {:.9}, Kd = {:.9}; residual {:.6e}",
                constraints.describe(),
                f.pid.gains.kp,
                f.pid.gains.ki,
                f.pid.gains.kd,
                f.fit.residual_norm
            );
            f.fit
        }
        other => bail!("--method: expected literal or constrained, got `{other}`"),
    };
    match plant {
        Some(p) => {
            let l = analyse_fit(&p, gains)?;
            say!("closed-loop poles:");
            for z in &l.poles {
                say!("  {:+.9} {:+.9}i   |z| = {:.9}", z.re, z.im, z.norm());
            }
            say!(
                "largest |z| = {:.9}: {}",
                l.max_pole_radius,
                if l.stable { "stable" } else { "UNSTABLE" }
            );
            if !l.stable {
                warn!("warning: the fitted PID gives an unstable loop; do not deploy it");
            }
        }
        None => say!("poles: give --config (the plant) to close the loop and check stability"),
    }
    Ok(())
}

/// A state and its last learned trial (what `fit-pid` and `feedforward` read).
struct LastTrial {
    state: State,
    loaded: Loaded,
    u: Vec<f64>,
    e: Vec<f64>,
    u_ff: Vec<f64>,
    ilc_final: f64,
}

fn last_trial(dir: &Path, config: Option<&Path>) -> Result<LastTrial> {
    check_state_dir(dir)?;
    let state = State::load(dir)?;
    check_config(&state, config)?;
    let loaded = loaded_from(&state, dir)?;
    let (Some(u), Some(e)) = (state.last_u.clone(), state.last_e.clone()) else {
        bail!(
            "state {} has no trial yet: run `fbilc learn` first",
            dir.display()
        );
    };
    Ok(LastTrial {
        ilc_final: state.history.last().map_or(f64::NAN, |h| h.rmse),
        u_ff: state.u_prev.clone().unwrap_or_default(),
        u,
        e,
        loaded,
        state,
    })
}

/// The learned PIDs and F from a state's last trial (what `feedforward`
/// prints).
fn learned_from_state(dir: &Path, config: Option<&Path>) -> Result<(State, Loaded, LearnedPids)> {
    let last = last_trial(dir, config)?;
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
    if json {
        let out = FeedforwardCmdJson {
            pid: crate::summary::Gains {
                kp: two.gains.kp,
                ki: two.gains.ki,
                kd: two.gains.kd,
            },
            pid_key: two.pid_id.key(),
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
        "learned feedforward F: {} from {} data (largest pole |z| = {:.6}, relative residual {:.3e})",
        ff.structure.describe(),
        ff.data.key(),
        ff.max_pole_radius,
        ff.fit_relative_residual
    );
    say!(
        "wrote {} rows of u_ff = F(y_d) to {}",
        u_ff.len(),
        abs.display()
    );
    say!(
        "run it with the PID {} ({}): Kp = {:.9}, Ki = {:.9}, Kd = {:.9}",
        two.pid_id.key(),
        two.pid_id.label(),
        two.gains.kp,
        two.gains.ki,
        two.gains.kd
    );
    for w in &warnings {
        warn!("warning: {w}");
    }
    Ok(())
}

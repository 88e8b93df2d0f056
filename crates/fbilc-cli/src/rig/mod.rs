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
use fbilc::fit::{analyse_fit_on, fit_pid};
use fbilc::fit::{fit_pid_constrained_on, FitConstraints, FitOptions};
use fbilc::ilc::{Learner, NoilcLearner};
use fbilc::plant::{rms, TrialRecord};
use serde::Serialize;
use std::path::{Path, PathBuf};

use crate::config::{load_text, ExperimentFile, Loaded};
use crate::fsio::{self, Lock};
use crate::state::{
    feedforward_tag, fingerprint, output_hash, parse_feedforward_tag, trial_hash, Checksums, State,
    TrialEntry, FEEDFORWARD_FILE, FORMAT_VERSION, REFERENCE_FILE, STATE_FILE,
};
use crate::trialcsv;

mod extra;
mod feedforward;
mod fit_pid;
mod init;
mod learn;
mod mimo;
mod mimo_learned;
mod status;

pub use extra::learn_extra;
pub use feedforward::feedforward_cmd;
pub use fit_pid::fit_pid_cmd;
pub use init::init;
pub use learn::learn;
pub use status::status;

/// The state's experiment, rebuilt and checked against the state's reference
/// part (so an edited `ts`, `N` or `y_d` is named even if re-sealed).
fn loaded_from(state: &State, dir: &Path) -> Result<Loaded> {
    let origin = format!("{} (stored experiment)", dir.join(STATE_FILE).display());
    let loaded = load_text(&state.config, &origin, None, "state")?;
    let ts = loaded.experiment.nominal.ts();
    let y_d = loaded.experiment.reference.sample(ts)?;
    check_stored_reference(&dir.join(STATE_FILE), state, ts, y_d.len() - 1, &y_d)?;
    Ok(loaded)
}

/// The state's `ts`, `n` and `y_d` (time-major on several axes) against
/// what its stored experiment gives (`ts`, `N` and `y_d`); errors name the
/// state `file`.
fn check_stored_reference(
    file: &Path,
    state: &State,
    ts: f64,
    n: usize,
    y_d: &[f64],
) -> Result<()> {
    if (ts - state.ts).abs() > 1e-12 * ts {
        bail!(
            "{}: ts = {} but its stored experiment has Ts = {ts} s",
            file.display(),
            state.ts
        );
    }
    if n != state.n {
        bail!(
            "{}: n = {} but its stored experiment has N = {n}",
            file.display(),
            state.n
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
    Ok(())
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
        let fp = match ExperimentFile::load_any(p)? {
            crate::config::AnyLoaded::Siso(l) => fingerprint(&l.resolved),
            crate::config::AnyLoaded::Mimo(m) => fingerprint(&m.resolved),
        };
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
    crate::signals::uff_text(&format!("{tag}\n"), u, ts)
}

/// The state's next feedforward as its file holds it: `t,u_ff` on one
/// axis, `t,u_ff_<input>,..` on several.
fn state_feedforward_csv(state: &State, tag: &str) -> String {
    match &state.channels {
        Some(c) => {
            let names: Vec<String> = c.inputs.iter().map(|i| format!("u_ff_{i}")).collect();
            mimo::columns_csv(&format!("{tag}\n"), &names, &state.u_ff, state.ts)
        }
        None => feedforward_csv(&state.u_ff, state.ts, tag),
    }
}

fn reference_csv(y_d: &[f64], ts: f64) -> String {
    let time = crate::signals::TimeFormat::new(ts);
    let mut s = String::from("t,y_d\n");
    for (k, v) in y_d.iter().enumerate() {
        time.write(&mut s, k);
        s.push_str(&format!(",{v}\n"));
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

/// A trial log has N + 1 rows at the state's sample time.
fn check_rows_and_time(table: &trialcsv::Table, origin: &str, state: &State) -> Result<()> {
    let n = state.n;
    if table.rows != n + 1 {
        bail!(
            "{origin}: {} data rows, expected N + 1 = {} (one per sample t = 0..N)",
            table.rows,
            n + 1
        );
    }
    table.check_time(state.ts, origin)?;
    Ok(())
}

/// The folder a new state goes into, created if missing and locked, its
/// stale temporaries removed; refused when it holds a state and not `force`.
fn new_state_dir(dir: &Path, force: bool) -> Result<Lock> {
    if std::fs::symlink_metadata(dir).is_err() {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create state folder {}", dir.display()))?;
    }
    check_state_dir(dir)?;
    let lock = Lock::acquire(dir)?;
    fsio::remove_stale_temps(dir, STATE_FILE);
    fsio::remove_stale_temps(dir, FEEDFORWARD_FILE);
    let state_path = dir.join(STATE_FILE);
    if std::fs::symlink_metadata(&state_path).is_ok() && !force {
        bail!(
            "{} already holds a learner state; use --force to overwrite it",
            dir.display()
        );
    }
    Ok(lock)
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
    mimo::refuse_several_axes(&state, dir)?;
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

//! The between-trials workflow for a real rig: `init`, `learn`, `status`,
//! `fit-pid`. The PID and the feedforward run in the drive; between trials
//! these commands read the logged trial and write the next feedforward.

use anyhow::{bail, Context, Result};
use fbilc::closed_loop::{rms, ClosedLoop};
use fbilc::constrained::{fit_pid_constrained, FitConstraints, FitOptions};
use fbilc::experiment::{build_learner, NoilcLearner};
use fbilc::fit::{analyse_fit, fit_pid};
use fbilc::noilc::Learner;
use fbilc::pid::Pid;
use serde::Serialize;
use std::path::Path;

use crate::config::{ExperimentFile, Loaded};
use crate::state::{fingerprint, Lock, State, TrialEntry, FORMAT_VERSION, STATE_FILE};
use crate::trialcsv;

fn loaded_from(state: &State, dir: &Path) -> Result<Loaded> {
    let origin = format!("{} (stored experiment)", dir.join(STATE_FILE).display());
    ExperimentFile::parse(&state.config, &origin)?.build("state", &origin)
}

fn learner_for(loaded: &Loaded, y_d: &[f64]) -> Result<NoilcLearner> {
    let exp = &loaded.experiment;
    let nominal = ClosedLoop::new(exp.nominal.clone(), exp.pid)?;
    nominal.require_stable()?;
    Ok(build_learner(
        exp.backend,
        &nominal,
        y_d,
        &exp.weights,
        exp.dense_memory_budget,
    )?)
}

fn check_config(state: &State, config: Option<&Path>) -> Result<()> {
    if let Some(p) = config {
        let text = std::fs::read_to_string(p)
            .with_context(|| format!("cannot read experiment file {}", p.display()))?;
        if fingerprint(&text) != state.fingerprint {
            bail!(
                "the state was written by a different config: its fingerprint is {}, {} has {}",
                state.fingerprint,
                p.display(),
                fingerprint(&text)
            );
        }
    }
    Ok(())
}

pub fn init(config: &Path, dir: &Path, force: bool) -> Result<()> {
    let text = std::fs::read_to_string(config)
        .with_context(|| format!("cannot read experiment file {}", config.display()))?;
    let origin = config.display().to_string();
    let loaded = ExperimentFile::parse(&text, &origin)?
        .build("state", &origin)
        .with_context(|| format!("{origin}: invalid experiment"))?;
    let exp = &loaded.experiment;
    let ts = exp.nominal.ts();
    let y_d = exp.reference.sample(ts)?;
    learner_for(&loaded, &y_d).with_context(|| format!("{origin}: cannot build the learner"))?;
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create state folder {}", dir.display()))?;
    let _lock = Lock::acquire(dir)?;
    if dir.join(STATE_FILE).exists() && !force {
        bail!(
            "{} already holds a learner state; use --force to overwrite it",
            dir.display()
        );
    }
    let n = y_d.len() - 1;
    let state = State {
        format_version: FORMAT_VERSION,
        fingerprint: fingerprint(&text),
        config: text,
        ts,
        n,
        u_ff: exp.u0.clone().unwrap_or_else(|| vec![0.0; n]),
        y_d,
        u_prev: None,
        last_u: None,
        last_e: None,
        history: Vec::new(),
    };
    state.save(dir)?;
    println!(
        "initialised {} for N = {} samples at Ts = {} s ({} backend); fingerprint {}",
        dir.display(),
        n,
        ts,
        exp.backend.name(),
        state.fingerprint
    );
    Ok(())
}

/// Writes `t,u_ff` rows for `t = 0..N-1` atomically.
fn write_feedforward(path: &Path, u: &[f64], ts: f64) -> Result<()> {
    let mut s = String::with_capacity(u.len() * 24 + 8);
    s.push_str("t,u_ff\n");
    for (k, v) in u.iter().enumerate() {
        s.push_str(&format!("{},{}\n", k as f64 * ts, v));
    }
    crate::state::atomic_write(path, s.as_bytes())
}

fn require_state(dir: &Path) -> Result<()> {
    if !dir.join(STATE_FILE).is_file() {
        bail!(
            "no learner state in {} (missing {}); create one with `fbilc init`",
            dir.display(),
            dir.join(STATE_FILE).display()
        );
    }
    Ok(())
}

pub fn learn(dir: &Path, trial: &Path, out: Option<&Path>, config: Option<&Path>) -> Result<()> {
    require_state(dir)?;
    let _lock = Lock::acquire(dir)?;
    let mut state = State::load(dir)?;
    check_config(&state, config)?;
    let loaded = loaded_from(&state, dir)?;
    let origin = trial.display().to_string();
    let text = std::fs::read_to_string(trial)
        .with_context(|| format!("cannot read trial file {origin}"))?;
    let table = trialcsv::parse(&text, &origin, &["t", "y"], &["u_ff", "y_d"])?;
    let n = state.n;
    if table.rows != n + 1 {
        bail!(
            "{origin}: {} data rows, expected N + 1 = {} (one per sample t = 0..N)",
            table.rows,
            n + 1
        );
    }
    trialcsv::check_time(table.get("t").expect("required"), state.ts, &origin)?;
    if let Some(yd) = table.get("y_d") {
        for (k, (a, b)) in yd.iter().zip(&state.y_d).enumerate() {
            if (a - b).abs() > 1e-9 * (1.0 + b.abs()) {
                bail!(
                    "{origin}: line {}: y_d = {a} differs from the state's reference {b} at sample {k}: this trial tracked another reference",
                    k + 2
                );
            }
        }
    }
    let u_applied: Vec<f64> = match table.get("u_ff") {
        Some(u) => u[..n].to_vec(),
        None => state.u_ff.clone(),
    };
    let y = table.get("y").expect("required");
    let e: Vec<f64> = state.y_d.iter().zip(y).map(|(r, y)| r - y).collect();
    let learner = learner_for(&loaded, &state.y_d)?;
    let next = learner.update(&u_applied, &e[1..])?;
    let u_prev = state.u_prev.clone().unwrap_or_else(|| u_applied.clone());
    let cost = learner.cost(&e[1..], &u_applied, &u_prev);
    let mut pid = Pid::new(loaded.experiment.pid, state.ts)?;
    let last_u: Vec<f64> = (0..=n)
        .map(|t| u_applied[t.min(n - 1)] + pid.step(e[t]))
        .collect();
    let k = state.history.len();
    state.history.push(TrialEntry {
        trial: k,
        rmse: rms(&e),
        uff_norm: u_applied.iter().map(|v| v * v).sum::<f64>().sqrt(),
        cost,
    });
    state.u_prev = Some(u_applied);
    state.u_ff = next;
    state.last_u = Some(last_u);
    state.last_e = Some(e);
    let out_path = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| dir.join("next_u_ff.csv"));
    write_feedforward(&out_path, &state.u_ff, state.ts)?;
    state.save(dir)?;
    println!(
        "trial {k}: RMSE = {:.6e}; next feedforward written to {}",
        state.history[k].rmse,
        out_path.display()
    );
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

#[derive(Serialize)]
struct StatusJson {
    trials: usize,
    rmse: Vec<f64>,
    beta: Option<f64>,
    uff_norm: f64,
    n: usize,
    ts: f64,
    fingerprint: String,
    backend: &'static str,
}

pub fn status(dir: &Path, json: bool, config: Option<&Path>) -> Result<()> {
    let state = State::load(dir)?;
    check_config(&state, config)?;
    let loaded = loaded_from(&state, dir)?;
    let learner = learner_for(&loaded, &state.y_d)?;
    let (beta, backend) = match &learner {
        NoilcLearner::Dense(l) if state.n <= fbilc::experiment::BETA_MAX_N => {
            (Some(l.beta()?), "dense")
        }
        NoilcLearner::Dense(_) => (None, "dense"),
        NoilcLearner::Riccati(_) => (None, "riccati"),
    };
    let rmse: Vec<f64> = state.history.iter().map(|h| h.rmse).collect();
    let out = StatusJson {
        trials: state.history.len(),
        rmse: rmse.clone(),
        beta,
        uff_norm: state.u_ff.iter().map(|v| v * v).sum::<f64>().sqrt(),
        n: state.n,
        ts: state.ts,
        fingerprint: state.fingerprint.clone(),
        backend,
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "state {}: {} trials, N = {}, Ts = {} s, {} backend",
        dir.display(),
        out.trials,
        out.n,
        out.ts,
        backend
    );
    if !rmse.is_empty() {
        println!("  RMSE per trial (log scale): {}", sparkline(&rmse));
        for h in &state.history {
            println!(
                "    trial {:>3}: RMSE = {:.6e}   ||u_ff|| = {:.4e}   J = {:.4e}",
                h.trial, h.rmse, h.uff_norm, h.cost
            );
        }
    }
    match beta {
        Some(b) => println!("  beta (4.27) = {b:.6}"),
        None => println!("  beta (4.27): not computed on this path"),
    }
    println!("  ||u_ff|| of the next trial = {:.6e}", out.uff_norm);
    Ok(())
}

pub fn fit_pid_cmd(
    dir: Option<&Path>,
    trial: Option<&Path>,
    ts: Option<f64>,
    config: Option<&Path>,
    method: &str,
) -> Result<()> {
    let (u, e, ts, plant, initial) = match (dir, trial) {
        (Some(d), None) => {
            let state = State::load(d)?;
            check_config(&state, config)?;
            let loaded = loaded_from(&state, d)?;
            let (Some(u), Some(e)) = (state.last_u.clone(), state.last_e.clone()) else {
                bail!(
                    "state {} has no trial yet: run `fbilc learn` first",
                    d.display()
                );
            };
            (
                u,
                e,
                state.ts,
                Some(loaded.experiment.actual.clone()),
                loaded.experiment.pid,
            )
        }
        (None, Some(t)) => {
            let origin = t.display().to_string();
            let text = std::fs::read_to_string(t)
                .with_context(|| format!("cannot read trial file {origin}"))?;
            let table = trialcsv::parse(&text, &origin, &["e", "u"], &["t"])?;
            let Some(ts) = ts else {
                bail!("--ts is required with --trial")
            };
            if !(ts.is_finite() && ts > 0.0) {
                bail!("--ts must be positive and finite, got {ts}");
            }
            if let Some(tcol) = table.get("t") {
                trialcsv::check_time(tcol, ts, &origin)?;
            }
            let (plant, pid) = match config {
                Some(c) => {
                    let l = ExperimentFile::load(c)?;
                    l.experiment.actual.check_same_ts(ts)?;
                    (Some(l.experiment.actual.clone()), l.experiment.pid)
                }
                None => (None, fbilc::pid::PidGains::paper_initial()),
            };
            (
                table.get("u").expect("required").to_vec(),
                table.get("e").expect("required").to_vec(),
                ts,
                plant,
                pid,
            )
        }
        _ => bail!("give either --state DIR or --trial TRIAL.csv (with --ts)"),
    };
    let gains = match method {
        "literal" => {
            let fit = fit_pid(&u, &e, ts)?;
            println!(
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
            let f = fit_pid_constrained(
                p,
                &u,
                &e,
                initial,
                &FitConstraints::default(),
                &FitOptions::default(),
            )?;
            println!(
                "constrained fit (rho_max 0.995): Kp = {:.9}, Ki = {:.9}, Kd = {:.9}; residual {:.6e}",
                f.pid.gains.kp, f.pid.gains.ki, f.pid.gains.kd, f.fit.residual_norm
            );
            f.fit
        }
        other => bail!("--method: expected literal or constrained, got `{other}`"),
    };
    match plant {
        Some(p) => {
            let l = analyse_fit(&p, gains)?;
            println!("closed-loop poles:");
            for z in &l.poles {
                println!("  {:+.9} {:+.9}i   |z| = {:.9}", z.re, z.im, z.norm());
            }
            println!(
                "largest |z| = {:.9}: {}",
                l.max_pole_radius,
                if l.stable { "stable" } else { "UNSTABLE" }
            );
        }
        None => println!("poles: give --config (the plant) to close the loop and check stability"),
    }
    Ok(())
}

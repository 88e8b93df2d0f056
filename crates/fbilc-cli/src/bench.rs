//! `fbilc bench`: wall-clock figures of the NOILC backends on the paper's
//! motor loop with a parabola reference of `N` samples.

use anyhow::{bail, Result};
use fbilc::closed_loop::{ClosedLoop, Disturbances};
use fbilc::learn::{build_learner, Backend, Learner, NoilcLearner};
use fbilc::model::dc_motor;
use fbilc::noilc::NoilcWeights;
use fbilc::pid::PidGains;
use fbilc::reference::{Shape, Trajectory};
use serde::Serialize;
use std::time::Instant;

#[derive(Serialize)]
pub struct BenchRun {
    pub backend: &'static str,
    pub n: usize,
    pub trials: usize,
    /// Building the learner: lifting and factorisation (dense) or the Riccati recursion.
    pub setup_s: f64,
    /// Mean time of one learning update.
    pub update_s: f64,
    /// Setup plus `trials` x (simulated trial + update).
    pub total_s: f64,
    /// Peak resident memory of the process so far (VmHWM), MiB.
    pub peak_rss_mib: Option<f64>,
}

fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn problem(n: usize) -> Result<(ClosedLoop, Vec<f64>)> {
    if n < 2 {
        bail!("--n must be at least 2");
    }
    let ts = dc_motor::PAPER_TS;
    let t = n as f64 * ts;
    let y_d = Trajectory::single(
        t,
        Shape::Parabola {
            amplitude: 1.25 * 100.0 / (t * t),
            period: t,
        },
    )?
    .sample(ts)?;
    Ok((
        ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())?,
        y_d,
    ))
}

fn run_one(backend: Backend, n: usize, trials: usize, budget: u64) -> Result<(BenchRun, Vec<f64>)> {
    let (cl, y_d) = problem(n)?;
    let start = Instant::now();
    let learner: NoilcLearner =
        build_learner(backend, &cl, &y_d, &NoilcWeights::paper(), Some(budget))?;
    let setup_s = start.elapsed().as_secs_f64();
    let mut u = vec![0.0; n];
    let mut update_total = 0.0;
    let mut first_update = Vec::new();
    for k in 0..trials.max(1) {
        let rec = cl.simulate(&y_d, &u, &Disturbances::none())?;
        let t = Instant::now();
        let next = learner.update(&u, rec.lifted_error())?;
        update_total += t.elapsed().as_secs_f64();
        if k == 0 {
            first_update = next.clone();
        }
        u = next;
    }
    let total_s = start.elapsed().as_secs_f64();
    Ok((
        BenchRun {
            backend: backend.name(),
            n,
            trials: trials.max(1),
            setup_s,
            update_s: update_total / trials.max(1) as f64,
            total_s,
            peak_rss_mib: peak_rss_mib(),
        },
        first_update,
    ))
}

pub fn bench(backend: &str, n: usize, trials: usize, json: bool, compare: bool) -> Result<()> {
    let budget = crate::config::default_dense_budget();
    fbilc::learn::check_trials(trials).map_err(|e| anyhow::anyhow!("--trials: {e}"))?;
    if compare {
        let (d, ud) = run_one(Backend::Dense, n, trials, budget)?;
        let (r, ur) = run_one(Backend::Riccati, n, trials, budget)?;
        let scale = ud
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(f64::MIN_POSITIVE);
        let max_rel_diff = ud
            .iter()
            .zip(&ur)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
            / scale;
        #[derive(Serialize)]
        struct Compare {
            n: usize,
            dense: BenchRun,
            riccati: BenchRun,
            max_rel_diff: f64,
        }
        let c = Compare {
            n,
            dense: d,
            riccati: r,
            max_rel_diff,
        };
        if json {
            say!("{}", serde_json::to_string_pretty(&c)?);
        } else {
            for b in [&c.dense, &c.riccati] {
                print_run(b);
            }
            say!("max relative difference of the first updates: {max_rel_diff:.3e}");
        }
        return Ok(());
    }
    let backend = match backend {
        "dense" => Backend::Dense,
        "riccati" => Backend::Riccati,
        other => bail!("--backend: expected dense or riccati, got `{other}`"),
    };
    let (b, _) = run_one(backend, n, trials, budget)?;
    if json {
        say!("{}", serde_json::to_string_pretty(&b)?);
    } else {
        print_run(&b);
    }
    Ok(())
}

fn print_run(b: &BenchRun) {
    say!(
        "{:<8} N = {:>8}: setup {:.4} s, update {:.6} s per trial, end to end {:.4} s for {} trials, peak RSS {}",
        b.backend,
        b.n,
        b.setup_s,
        b.update_s,
        b.total_s,
        b.trials,
        b.peak_rss_mib.map_or("?".into(), |m| format!("{m:.0} MiB"))
    );
}

//! `fbilc bench`: wall-clock figures of the NOILC backends on the paper's
//! motor loop with a parabola reference of `N` samples.

use anyhow::{bail, Result};
use fbilc::ilc::NoilcWeights;
use fbilc::ilc::{build_learner, Backend, Learner, NoilcLearner};
use fbilc::plant::dc_motor;
use fbilc::plant::reference::{Shape, Trajectory};
use fbilc::plant::PidGains;
use fbilc::plant::{ClosedLoop, Disturbances};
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

pub(crate) fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

pub(crate) fn problem(n: usize) -> Result<(ClosedLoop, Vec<f64>)> {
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

/// Refuses `n` samples on `backend` unless the learner and the run fit the
/// budget, before the reference is sampled (`--n` may be anything).
pub(crate) fn check_size(backend: Backend, n: usize, budget: u64) -> Result<()> {
    use fbilc::ilc::backend::{learner_bytes, run_bytes};
    fbilc::error::check_samples(n).map_err(|e| anyhow::anyhow!("--n: {e}"))?;
    // The paper's loop: 2 plant states and the PID's.
    let bytes = learner_bytes(
        backend,
        &NoilcWeights::paper(),
        n,
        4,
        fbilc::ilc::Constraints::None,
    )
    .saturating_add(run_bytes(n))
    .saturating_add(fbilc::experiment::budget::BASE_BYTES);
    if bytes > budget {
        bail!(
            "--n: {n} samples on the {} backend need about {} MiB, over the memory budget of {} MiB",
            backend.name(),
            bytes >> 20,
            budget >> 20
        );
    }
    Ok(())
}

fn run_one(backend: Backend, n: usize, trials: usize, budget: u64) -> Result<(BenchRun, Vec<f64>)> {
    check_size(backend, n, budget)?;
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
    fbilc::error::check_trials(trials).map_err(|e| anyhow::anyhow!("--trials: {e}"))?;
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

/// One figure of `fbilc bench --suite`.
#[derive(Serialize)]
pub struct SuiteRow {
    /// What is measured.
    pub name: &'static str,
    /// Wall time, s (best of the repeats).
    pub seconds: f64,
    /// The target from issue 15 on the development machine, s.
    pub target_s: Option<f64>,
    /// `seconds / target_s`: at most 1 meets the target.
    pub of_target: Option<f64>,
    /// The numpy peer's time for the same work (`--peer`), s.
    pub peer_s: Option<f64>,
    /// `peer_s / seconds`: how many times faster fbilc is.
    pub speedup_vs_peer: Option<f64>,
    /// Peak resident memory of the process after this figure, MiB.
    pub peak_rss_mib: Option<f64>,
}

/// The best wall time of `repeats` runs of `f`.
/// One constrained update on the paper's loop at `n` samples.
#[derive(Serialize)]
pub struct ConstrainedRun {
    pub n: usize,
    /// `u_max = -u_min`: 70 % of the peak input of the unconstrained update.
    pub u_max: f64,
    /// Building the constrained learner (its unconstrained one included).
    pub setup_s: f64,
    /// The unconstrained update (3.5) of the same trial.
    pub unconstrained_update_s: f64,
    /// One constrained update (the QP; best of the repeats).
    pub constrained_update_s: f64,
    pub iterations: u32,
    pub primal_residual: f64,
    pub dual_residual: f64,
    /// Largest |u| of the predicted next trial.
    pub max_abs_u: f64,
    pub peak_rss_mib: Option<f64>,
}

/// The update after trial 0 with the drive limited to 70 % of the peak
/// input the unconstrained update asks for.
pub fn constrained_run(n: usize, repeats: usize) -> Result<ConstrainedRun> {
    let (cl, y_d) = problem(n)?;
    let weights = NoilcWeights::paper();
    let free = build_learner(Backend::Auto, &cl, &y_d, &weights, None)?;
    let rec = cl.simulate(&y_d, &vec![0.0; n], &Disturbances::none())?;
    let (u0, e0) = (rec.u_ff[..n].to_vec(), rec.lifted_error().to_vec());
    let (unconstrained_update_s, next) = best_of(repeats, || Ok(free.update(&u0, &e0)?))?;
    let peak = cl.simulate(&y_d, &next, &Disturbances::none())?.max_abs_u();
    let limits = fbilc::plant::Actuator::new(-0.7 * peak, 0.7 * peak)?;
    let limited = cl.clone().with_actuator(Some(limits))?;
    let t = Instant::now();
    let learner = build_learner(Backend::Auto, &limited, &y_d, &weights, None)?;
    let learner = fbilc::ilc::ConstrainedNoilc::new(&limited, &y_d, learner)?;
    let setup_s = t.elapsed().as_secs_f64();
    let (constrained_update_s, sol) = best_of(repeats, || Ok(learner.solve(&u0, &e0)?))?;
    Ok(ConstrainedRun {
        n,
        u_max: limits.u_max,
        setup_s,
        unconstrained_update_s,
        constrained_update_s,
        iterations: sol.report.iterations,
        primal_residual: sol.report.primal_residual,
        dual_residual: sol.report.dual_residual,
        max_abs_u: sol.u.iter().fold(0.0, |m, v| m.max(v.abs())),
        peak_rss_mib: peak_rss_mib(),
    })
}

/// `fbilc bench --constrained`: one constrained update at each `n`.
pub fn constrained(ns: &[usize], json: bool) -> Result<()> {
    let mut runs = Vec::new();
    for &n in ns {
        fbilc::error::check_samples(n)?;
        let repeats = if n <= 10_000 { 5 } else { 1 };
        let r = constrained_run(n, repeats)?;
        if !json {
            crate::say!(
                "N = {:>7}: constrained update {:.4} s ({} iterations, residuals {:.1e} / {:.1e}), \
                 unconstrained {:.2e} s, set-up {:.4} s; |u| <= {:.4} kept (max {:.4}); peak RSS {} MiB",
                r.n,
                r.constrained_update_s,
                r.iterations,
                r.primal_residual,
                r.dual_residual,
                r.unconstrained_update_s,
                r.setup_s,
                r.u_max,
                r.max_abs_u,
                r.peak_rss_mib.map_or("?".into(), |m| format!("{m:.0}"))
            );
        }
        runs.push(r);
    }
    if json {
        crate::say!("{}", serde_json::to_string_pretty(&runs)?);
    }
    Ok(())
}

fn best_of<T>(repeats: usize, mut f: impl FnMut() -> Result<T>) -> Result<(f64, T)> {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let v = f()?;
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    Ok((best, out.expect("at least one run")))
}

/// The whole job at `n` the way a user runs it: the learner, beta and
/// cond(G_d), 20 simulated trials with their updates, and the literal fit.
fn whole_job(backend: Backend, n: usize, budget: u64) -> Result<()> {
    use fbilc::ilc::convergence::CountedLoop;
    use fbilc::linalg::inertia::TOL;
    let (cl, y_d) = problem(n)?;
    let w = NoilcWeights::paper();
    let learner = build_learner(backend, &cl, &y_d, &w, Some(budget))?;
    let sp = CountedLoop::from_loop(&cl, &y_d)?.spectrum(&w, TOL);
    sp.beta.map_err(|e| anyhow::anyhow!(e))?;
    sp.cond.map_err(|e| anyhow::anyhow!(e))?;
    let mut plant = fbilc::ilc::SimulatedPlant::new(cl.clone(), y_d)?;
    let sol = fbilc::ilc::run_ilc(&learner, &mut plant, vec![0.0; n], 20, &mut ())?;
    fbilc::fit::learned_pid_literal(&dc_motor::printed_5_3(), &sol.last)?;
    Ok(())
}

/// `fbilc bench --suite`: every figure of issue 15's table in one run,
/// each against its target and (with `peer`, the JSON of
/// `tools/bench_numpy.py 4000 --json`) against numpy.
pub fn suite(json: bool, peer: Option<&std::path::Path>) -> Result<()> {
    let budget = crate::config::default_dense_budget();
    let peer = load_peer(peer)?;
    let peer_s = |key: &str| peer.as_ref().and_then(|v| v[key].as_f64());
    let mut rows = Vec::new();
    let mut push =
        |name: &'static str, seconds: f64, target_s: Option<f64>, peer_s: Option<f64>| {
            rows.push(SuiteRow {
                name,
                seconds,
                target_s,
                of_target: target_s.map(|t| seconds / t),
                peer_s,
                speedup_vs_peer: peer_s.map(|p| p / seconds),
                peak_rss_mib: peak_rss_mib(),
            });
        };
    let nominal = crate::config::load_text(
        crate::config::PAPER_NOMINAL,
        "configs/paper-nominal.toml (built in)",
        None,
        "paper-nominal",
    )?;
    let (t, _) = best_of(3, || {
        Ok(fbilc::experiment::run_experiment(
            &nominal.experiment,
            &mut (),
        )?)
    })?;
    push(
        "paper run: learning, fits, tasks (no files)",
        t,
        Some(0.13),
        None,
    );
    let all = crate::config::paper_reproduction()?;
    let (t, _) = best_of(1, || {
        let r = fbilc::experiment::run_experiment(&all.experiment, &mut ())?;
        crate::studies::run(&all)?;
        Ok(r)
    })?;
    push(
        "reproduce: the run and its studies (no files)",
        t,
        Some(3.0),
        None,
    );
    let (t, _) = best_of(1, || {
        // Only the reference's length matters to the count.
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())?;
        let sys = fbilc::ilc::convergence::CountedLoop::from_loop(&cl, &vec![0.0; 1_000_001])?;
        let sp = sys.spectrum(&NoilcWeights::paper(), fbilc::linalg::inertia::TOL);
        sp.beta.map_err(|e| anyhow::anyhow!(e))?;
        sp.cond.map_err(|e| anyhow::anyhow!(e))?;
        Ok(())
    })?;
    push("beta and cond(G_d), N = 10^6 (counted)", t, Some(5.0), None);
    let c = constrained_run(1000, 5)?;
    push(
        "one constrained update (QP), N = 1000 (issue 13)",
        c.constrained_update_s,
        Some(0.05),
        None,
    );
    let (t, _) = best_of(3, || whole_job(Backend::Auto, 4000, budget))?;
    push(
        "whole job N = 4000: set-up, beta, cond, 20 trials, fit (default backend)",
        t,
        None,
        peer_s("whole_strong_s"),
    );
    let (t, _) = best_of(1, || whole_job(Backend::Dense, 4000, budget))?;
    push(
        "whole job N = 4000, dense backend",
        t,
        None,
        peer_s("whole_strong_s"),
    );
    let (t, _) = best_of(3, || {
        let (cl, y_d) = problem(4000)?;
        Ok(build_learner(
            Backend::Dense,
            &cl,
            &y_d,
            &NoilcWeights::paper(),
            Some(budget),
        )?)
    })?;
    push(
        "dense set-up N = 4000 (vs numpy G.T @ G, cho_factor)",
        t,
        None,
        peer_s("setup_strong_s"),
    );
    let (r, _) = run_one(Backend::Riccati, 1_000_000, 5, budget)?;
    push(
        "Riccati update N = 10^6 (one trial)",
        r.update_s,
        None,
        None,
    );
    print_suite(&rows, peer.as_ref(), json)
}

/// The numpy peer's JSON (`tools/bench_numpy.py 4000 --json`), checked.
fn load_peer(peer: Option<&std::path::Path>) -> Result<Option<serde_json::Value>> {
    Ok(match peer {
        None => None,
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| anyhow::anyhow!("--peer {}: {e}", p.display()))?;
            let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
                anyhow::anyhow!(
                    "--peer {}: not the JSON of tools/bench_numpy.py: {e}",
                    p.display()
                )
            })?;
            if v["n"] != 4000 {
                bail!(
                    "--peer {}: measured at n = {}, the suite compares at 4000",
                    p.display(),
                    v["n"]
                );
            }
            Some(v)
        }
    })
}

/// The suite's table (or JSON) on standard output.
fn print_suite(rows: &[SuiteRow], peer: Option<&serde_json::Value>, json: bool) -> Result<()> {
    if json {
        #[derive(Serialize)]
        struct Suite<'a> {
            rows: &'a [SuiteRow],
            peer_blas: Option<&'a serde_json::Value>,
        }
        say!(
            "{}",
            serde_json::to_string_pretty(&Suite {
                rows,
                peer_blas: peer.map(|v| &v["blas"]),
            })?
        );
    } else {
        say!(
            "{:<76} {:>10} {:>8} {:>9} {:>10} {:>9}",
            "figure",
            "seconds",
            "target",
            "of target",
            "numpy s",
            "speed-up"
        );
        let f = |v: Option<f64>, p: usize| v.map_or("—".to_string(), |x| format!("{x:.p$}"));
        for r in rows {
            say!(
                "{:<76} {:>10.4} {:>8} {:>9} {:>10} {:>9}",
                r.name,
                r.seconds,
                f(r.target_s, 2),
                f(r.of_target, 2),
                f(r.peer_s, 3),
                f(r.speedup_vs_peer, 1)
            );
        }
        if let Some(v) = peer {
            say!("numpy peer: {}", v["blas"]);
        }
    }
    Ok(())
}

/// `fbilc bench --law`: [`crate::bench_law::laws`].
pub fn bench_laws(laws: &[String], ns: &[usize], json: bool) -> Result<()> {
    if ns.is_empty() {
        bail!("--n: give the trial lengths, e.g. --n 10000,1000000");
    }
    crate::bench_law::laws(laws, ns, json)
}

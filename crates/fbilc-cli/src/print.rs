//! The terminal summary of a run: the initial loop, the fits, the
//! recommendation, the learned feedforward, the tasks and the drive's limits.

use crate::config;
use fbilc::experiment::ExperimentResult;
use fbilc_config::text::gains_text;

/// The drive's limits and what learning did with them, when there are any.
pub fn limits(exp: &fbilc::experiment::Experiment, res: &ExperimentResult) {
    let Some(a) = exp.actuator.as_ref() else {
        return;
    };
    let st = &res.solution.stats;
    let most = st
        .iter()
        .map(|s| s.saturated_fraction)
        .fold(0.0f64, f64::max);
    say!(
        "  actuator: u in [{}, {}]{}, anti-windup {}; learning constraints {}; the drive clipped {:.2} % of trial 0's samples, at most {:.2} % of a trial's, {:.2} % of the last",
        a.u_min,
        a.u_max,
        a.rate_max.map_or(String::new(), |r| format!(", |du/dt| <= {r}/s")),
        a.anti_windup.name(),
        exp.constraints.name(),
        100.0 * st.first().map_or(0.0, |s| s.saturated_fraction),
        100.0 * most,
        100.0 * st.last().map_or(0.0, |s| s.saturated_fraction),
    );
    let iters: Vec<u32> = st
        .iter()
        .filter_map(|s| s.qp.map(|q| q.iterations))
        .collect();
    if !iters.is_empty() {
        let solved = iters.iter().filter(|&&k| k > 0).count();
        say!(
            "  constrained updates: {solved} of {} needed the QP (the rest kept the limits unconstrained), {} interior-point iterations at most",
            iters.len(),
            iters.iter().max().copied().unwrap_or(0)
        );
    }
}

/// How close to 1 a `beta` below 1 may be and still promise a rate: within
/// 1e-6 of 1 the error shrinks by under a millionth a trial.
const USEFUL_RATE: f64 = 1e-6;

/// What beta (4.6)/(4.27) proves for this run, in words: Theorem 4.1 is
/// about the unconstrained update (3.5) on a linear loop, so a run whose
/// drive clipped, or whose updates kept limits, gets the number without
/// the claim; a beta within [`USEFUL_RATE`] of 1 promises no useful rate.
pub fn convergence_claim(res: &ExperimentResult) -> String {
    if let Some(l) = &res.law {
        return format!(
            "beta (4.27) is NOILC's; this run learned with law {} (its own convergence: the \
             learning law line)",
            l.law.name()
        );
    }
    let a = &res.analysis;
    let Some(b) = a.beta else {
        return format!(
            "beta (4.27): not computed (N = {}, backend {})",
            a.n,
            a.backend.name()
        );
    };
    let clipped = res
        .solution
        .stats
        .iter()
        .filter(|s| s.saturated_fraction > 0.0)
        .count();
    let constrained = res.solution.stats.iter().any(|s| s.qp.is_some());
    if b >= 1.0 {
        format!("beta (4.27) = {b:.6} >= 1: Theorem 4.1 does not apply")
    } else if clipped > 0 {
        format!(
            "beta (4.27) = {b:.6}, but the drive clipped the input in {clipped} trial(s): Theorem 4.1 is for a linear loop and proves nothing here"
        )
    } else if constrained {
        format!(
            "beta (4.27) = {b:.6} for the unconstrained update; the updates kept the drive's limits (a QP), which Theorem 4.1 does not cover"
        )
    } else if 1.0 - b < USEFUL_RATE {
        format!(
            "beta (4.27) = {b:.9}: below 1 by {:.1e} only, no useful convergence rate (Theorem 4.1 holds in the limit)",
            1.0 - b
        )
    } else {
        format!("beta (4.27) = {b:.6} < 1: Theorem 4.1 guarantees monotone convergence")
    }
}

/// `gain margin 3.2 (at 12.3 rad/s), phase margin 45.1 deg (at 2.10
/// rad/s), Ms 1.52`, `inf` without a crossover.
pub fn margins_text(m: &fbilc::plant::freq::Margins) -> String {
    let at = |w: Option<f64>| w.map_or(String::new(), |w| format!(" (at {w:.4} rad/s)"));
    format!(
        "gain margin {}{}, phase margin {}{}, Ms {:.4}",
        m.gain_margin.map_or("inf".into(), |g| format!("{g:.4}")),
        at(m.phase_crossover),
        m.phase_margin_deg
            .map_or("inf".into(), |p| format!("{p:.2} deg")),
        at(m.gain_crossover),
        m.sensitivity_peak
    )
}

/// The literal and constrained fits.
fn learned_pids(res: &ExperimentResult) {
    if let Some(f) = res
        .analysis
        .pid_family
        .as_ref()
        .filter(|f| *f != "pid (2.5)")
    {
        say!(
            "  learned PIDs: {f}, the initial controller's filter and discretisation, fitted in \
             parallel gains (Algorithm 2 generalised)"
        );
    }
    match &res.literal {
        Ok(l) => say!(
            "  learned PID (literal fit 3.17): {}; largest pole |z| = {:.6} -> {}",
            gains_text(l.fit.gains, 6),
            l.max_pole_radius,
            if l.stable { "stable" } else { "UNSTABLE" }
        ),
        Err(_) if res.recommended.is_none() => {}
        Err(e) => say!("  learned PID (literal fit 3.17) failed: {e}"),
    }
    match &res.constrained {
        Some(Ok(f)) => say!(
            "  learned PID (constrained fit): {}; largest pole |z| = {:.6} -> {}",
            gains_text(f.pid.gains, 6),
            f.pid.max_pole_radius,
            if f.pid.max_pole_radius < 1.0 {
                "stable"
            } else {
                "UNSTABLE"
            }
        ),
        Some(Err(e)) => say!("  learned PID (constrained fit) failed: {e}"),
        None => {}
    }
}

pub fn analysis(res: &ExperimentResult, units: &config::Units) {
    let unit = units.out();
    let a = &res.analysis;
    if a.relative_degree > 1 {
        say!(
            "  relative degree r = {}: g_1..g_{} are zero (a delay or a discrete relative degree); the learner acts on u_ff(0..N-{}) against y({}..N)",
            a.relative_degree,
            a.relative_degree - 1,
            a.relative_degree,
            a.relative_degree
        );
    }
    say!(
        "  initial loop: largest pole |z| = {:.6} (stable); leading Markov parameter g_{} = {:.6e}; cond(G_d) = {}; backend {}",
        a.max_pole_radius,
        a.relative_degree,
        a.g1,
        a.cond_gd.map_or("not computed".into(), |c| format!("{c:.4e}")),
        a.backend.name()
    );
    say!("  convergence factor {}", convergence_claim(res));
    for note in &a.notes {
        say!("  note: {note}");
    }
    if let Some(b) = a.beta.filter(|b| *b >= 1.0) {
        warn!(
            "warning: beta = {b:.6} >= 1: Theorem 4.1 does not guarantee convergence; increase S or decrease R"
        );
    }
    learned_pids(res);
    match &res.recommended {
        Some(r) => {
            say!(
                "  recommended PID: {} — {}; largest pole |z| = {:.6}; known-task RMSE {}{unit} (initial PID {}, ILC final trial {:.4e})",
                r.id.label(),
                gains_text(r.gains, 6),
                r.analysis.max_pole_radius,
                r.known_task_rmse.map_or("diverged".into(), |v| format!("{v:.4e}")),
                r.initial_pid_known_task_rmse.map_or("diverged".into(), |v| format!("{v:.4e}")),
                r.ilc_final_rmse
            );
            for w in &r.warnings {
                warn!("warning: {w}");
            }
        }
        None => say!(
            "  learned controller: none; {}",
            fbilc::experiment::run::FEEDFORWARD_ONLY
        ),
    }
    for c in &res.law_comparison {
        say!(
            "  compared law {:<10} ||e||_2 {:.4e} -> {:.4e} in {} trials, {} plant runs",
            c.law,
            c.error_norm.first().copied().unwrap_or(f64::NAN),
            c.error_norm.last().copied().unwrap_or(f64::NAN),
            c.error_norm.len().saturating_sub(1),
            c.plant_runs
        );
    }
    if let Some(g) = &res.guard {
        guard(g, res.solution.first.ts);
    }
    match (&res.feedforward, &res.two_dof) {
        (Some(Ok(f)), Some(two)) => {
            let ff = &f.feedforward;
            say!(
                "  learned feedforward F: {} from {} data, {}, relative residual {:.3e}; 2-DOF (PID {} + F) known-task RMSE {}{unit}",
                ff.structure.describe(),
                ff.data.key(),
                ff.describe_poles(),
                ff.fit_relative_residual,
                two.pid_id.key(),
                two.known_task_rmse.map_or("diverged".into(), |v| format!("{v:.4e}"))
            );
            for w in &f.warnings {
                warn!("warning: {w}");
            }
        }
        (Some(Err(e)), _) => say!("  learned feedforward F failed: {e}"),
        _ => {}
    }
    for w in &res.transfer_warnings {
        warn!("warning: {w}");
    }
    for t in &res.tasks {
        for (id, o) in &t.controllers {
            let rmse = o
                .rmse
                .map_or("diverged".to_string(), |r| format!("RMSE {r:.6}{unit}"));
            let new = o
                .rmse_new
                .map_or(String::new(), |r| format!(", new part {r:.6}{unit}"));
            say!("  task {:<14} {:<16} {rmse}{new}", t.name, id.key());
        }
        match &t.relearned {
            Some(Ok(r)) => {
                let new = r
                    .rmse_new
                    .map_or(String::new(), |v| format!(", new part {v:.6}{unit}"));
                say!(
                    "  task {:<14} {:<16} RMSE {:.6}{unit}{new} (NOILC run on this task itself)",
                    t.name,
                    "relearned_ilc",
                    r.rmse
                );
            }
            Some(Err(e)) => say!("  task {:<14} relearned_ilc     failed: {e}", t.name),
            None => {}
        }
    }
}

/// The learning guard's line, its notes and its warning.
fn guard(g: &fbilc::experiment::GuardRun, ts: f64) {
    say!(
        "  learning guard: {}",
        crate::summary::guard::guard_status(g)
    );
    for n in g.checks.iter().flat_map(|c| &c.notes) {
        say!("  note: {n}");
    }
    if let Some(w) = crate::summary::guard::guard_warning(g, ts) {
        warn!("warning: {w}");
    }
}

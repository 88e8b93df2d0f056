//! `fbilc bench --law`: the cost of one update of each learning law
//! (docs/laws.md), on the paper's motor loop at trial length `N`, against
//! NOILC's update on both backends. One trial is simulated, its error is the
//! input of every update; each time is the best of three.

use crate::bench::problem;
use anyhow::{bail, Result};
use fbilc::ilc::laws::filters::QFilterSpec;
use fbilc::ilc::laws::{model_free_update, Gradient, Heuristic, LFilterSpec};
use fbilc::ilc::{build_learner, Backend, Learner, NoilcWeights};
use fbilc::plant::Disturbances;
use serde::Serialize;
use std::time::Instant;

/// One law's update at one `N`.
#[derive(Serialize)]
pub struct LawCost {
    pub law: String,
    pub n: usize,
    /// Seconds for the update (`None`: not run, `note` says why).
    pub update_s: Option<f64>,
    /// Seconds to build the law's operator once (NOILC's factorisation).
    pub setup_s: Option<f64>,
    pub note: Option<String>,
}

/// The laws `--law` accepts.
pub const LAWS: [&str; 5] = [
    "noilc_dense",
    "noilc_riccati",
    "heuristic",
    "gradient",
    "model_free",
];

/// The best of three timed runs of `f`, seconds.
pub(crate) fn best_of_3(mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        f()?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(best)
}

fn one(law: &str, n: usize, budget: u64) -> Result<LawCost> {
    let (cl, y_d) = problem(n)?;
    let a = vec![0.0; n];
    let rec = cl.simulate(&y_d, &a, &Disturbances::none())?;
    let e = rec.e.clone();
    let cost = |update_s, setup_s, note: Option<String>| LawCost {
        law: law.to_string(),
        n,
        update_s,
        setup_s,
        note,
    };
    let timed = |setup: f64, f: &mut dyn FnMut() -> Result<()>| -> Result<LawCost> {
        Ok(cost(Some(best_of_3(f)?), Some(setup), None))
    };
    match law {
        "noilc_dense" | "noilc_riccati" => {
            let backend = if law == "noilc_dense" {
                Backend::Dense
            } else {
                Backend::Riccati
            };
            if let Err(e) = crate::bench::check_size(backend, n, budget) {
                return Ok(cost(None, None, Some(e.to_string())));
            }
            let t = Instant::now();
            let learner = build_learner(backend, &cl, &y_d, &NoilcWeights::paper(), Some(budget))?;
            let setup = t.elapsed().as_secs_f64();
            timed(setup, &mut || {
                learner
                    .update(&a, rec.lifted_error())
                    .map(|_| ())
                    .map_err(Into::into)
            })
        }
        "heuristic" => {
            let t = Instant::now();
            let h = Heuristic::new(
                &cl.linear(),
                n,
                QFilterSpec::Butterworth {
                    order: 2,
                    cutoff_hz: 5.0,
                },
                LFilterSpec::Inverse { gain: 0.5 },
            )?;
            let setup = t.elapsed().as_secs_f64();
            timed(setup, &mut || {
                h.update(&a, &e).map(|_| ()).map_err(Into::into)
            })
        }
        "gradient" => {
            let t = Instant::now();
            let g = Gradient::new(&cl.linear(), n, 0.5)?;
            let setup = t.elapsed().as_secs_f64();
            timed(setup, &mut || {
                g.update(&a, &e).map(|_| ()).map_err(Into::into)
            })
        }
        "model_free" => {
            let r = cl.relative_degree(n)?;
            let rollout = |u: &[f64]| -> fbilc::Result<Vec<f64>> {
                Ok(cl.simulate(&y_d, u, &Disturbances::none())?.y)
            };
            let mut c = timed(0.0, &mut || {
                model_free_update(&a, &e, r, 0.1, 0.5, rollout)
                    .map(|_| ())
                    .map_err(Into::into)
            })?;
            c.setup_s = None;
            c.note = Some("includes its two extra rollouts of the simulated loop".into());
            Ok(c)
        }
        other => bail!("--law: unknown law `{other}`; expected {}", LAWS.join(", ")),
    }
}

/// `fbilc bench --law LAWS --n NS`.
pub fn laws(laws: &[String], ns: &[usize], json: bool) -> Result<()> {
    let budget = crate::config::default_dense_budget();
    let list: Vec<&str> = if laws.iter().any(|l| l == "all") {
        LAWS.to_vec()
    } else {
        laws.iter().map(String::as_str).collect()
    };
    for l in &list {
        if !LAWS.contains(l) {
            bail!(
                "--law: unknown law `{l}`; expected all or {}",
                LAWS.join(", ")
            );
        }
    }
    let mut rows = Vec::new();
    for &n in ns {
        fbilc::error::check_samples(n).map_err(|e| anyhow::anyhow!("--n: {e}"))?;
        for l in &list {
            rows.push(one(l, n, budget)?);
        }
    }
    if json {
        crate::say!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    crate::say!("law            N          update      setup");
    for r in &rows {
        let fmt = |v: Option<f64>| v.map_or("-".to_string(), |s| format!("{s:.3e} s"));
        crate::say!(
            "{:<14} {:<10} {:<11} {:<11} {}",
            r.law,
            r.n,
            fmt(r.update_s),
            fmt(r.setup_s),
            r.note.as_deref().unwrap_or("")
        );
    }
    Ok(())
}

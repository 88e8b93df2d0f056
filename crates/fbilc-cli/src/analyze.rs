//! `fbilc analyze`: the discrete model, the closed loop's poles and the
//! lifted problem (g1, cond(G_d), beta), without running trials.

use crate::config::Loaded;
use crate::summary;
use anyhow::{Context, Result};
use fbilc::experiment::prepare;
use fbilc::plant::ClosedLoop;
use serde::Serialize;

#[derive(Serialize)]
struct AnalyzeJson {
    ad: Vec<Vec<f64>>,
    bd: Vec<f64>,
    cd: Vec<f64>,
    ts: f64,
    poles: Vec<[f64; 2]>,
    max_pole_radius: f64,
    stable: bool,
    g1: Option<f64>,
    cond_gd: Option<f64>,
    beta: Option<f64>,
    n: usize,
    /// What `fbilc run` holds at most ([`crate::run::memory_estimate`]).
    memory_estimate_bytes: u64,
}

pub fn analyze(loaded: &Loaded, json: bool) -> Result<()> {
    let exp = &loaded.experiment;
    let origin = &loaded.origin;
    let cl = ClosedLoop::new(exp.nominal.clone(), exp.pid)
        .with_context(|| format!("{origin}: [pid]"))?;
    let poles = cl.poles()?;
    let max_pole_radius = poles.first().map_or(0.0, |z| z.norm());
    let stable = max_pole_radius < 1.0;
    let lifted = if stable {
        Some(
            prepare(exp)
                .with_context(|| format!("{origin}: cannot lift the problem"))?
                .1,
        )
    } else {
        None
    };
    let out = AnalyzeJson {
        ad: exp.nominal.a_rows(),
        bd: exp.nominal.b().to_vec(),
        cd: exp.nominal.c().to_vec(),
        ts: exp.nominal.ts(),
        poles: summary::poles(&poles),
        max_pole_radius,
        stable,
        g1: lifted.as_ref().map(|a| a.g1),
        cond_gd: lifted.as_ref().and_then(|a| a.cond_gd),
        beta: lifted.as_ref().and_then(|a| a.beta),
        n: exp.reference.samples(exp.nominal.ts())?,
        memory_estimate_bytes: crate::run::memory_estimate(loaded, false).total(),
    };
    if json {
        say!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    say!("{}: {}", loaded.name, loaded.model_description);
    say!("  Ts = {} s, N = {}", out.ts, out.n);
    for (i, r) in out.ad.iter().enumerate() {
        say!("  A_d[{i}] = {r:?}   B_d[{i}] = {:e}", out.bd[i]);
    }
    say!("  C_d = {:?}", out.cd);
    say!("  closed-loop poles (roots of (4.4)):");
    for p in &poles {
        say!("    {:+.9} {:+.9}i   |z| = {:.9}", p.re, p.im, p.norm());
    }
    say!(
        "  largest |z| = {max_pole_radius:.9} ({})",
        if stable {
            "stable"
        } else {
            "UNSTABLE: learning is refused"
        }
    );
    if let Some(a) = &lifted {
        say!(
            "  g1 = {:.6e}, cond(G_d) = {}, beta = {} (backend {})",
            a.g1,
            a.cond_gd
                .map_or("not computed".into(), |c| format!("{c:.6e}")),
            a.beta.map_or("not computed".into(), |b| format!("{b:.9}")),
            a.backend.name()
        );
        if let Some(b) = a.beta.filter(|b| *b >= 1.0) {
            warn!("warning: beta = {b:.6} >= 1: Theorem 4.1 does not guarantee convergence");
        }
    }
    let memory = crate::run::memory_estimate(loaded, false);
    say!(
        "  memory: `fbilc run` needs at most about {} MiB of the budget of {} MiB (largest part: {})",
        memory.total().div_ceil(1 << 20),
        exp.memory_budget.map_or("no".into(), |b| (b >> 20).to_string()),
        memory.largest().map_or("none", |p| p.what.as_str())
    );
    Ok(())
}

#[derive(Serialize)]
struct MimoAnalyzeJson {
    kind: &'static str,
    outputs: Vec<String>,
    inputs: Vec<String>,
    controller: String,
    ts: f64,
    n: usize,
    /// Poles, largest modulus first, and loop-at-a-time margins by input
    /// (`summary.json`'s `initial_loop`; margins empty when unstable).
    initial_loop: crate::summary::mimo::MimoLoop,
    stable: bool,
    /// `dense`, `riccati` or `constrained` (null when unstable).
    backend: Option<&'static str>,
    beta: Option<f64>,
    cond_gd: Option<f64>,
}

/// `fbilc analyze` on an experiment with several axes: the model's loop
/// under its controller (poles, loop-at-a-time and disk margins per input)
/// and the learner `run` would build, with `beta` and `cond(G_d)` where the
/// dense backend computes them.
pub fn analyze_mimo(loaded: &crate::config::mimo::MimoLoaded, json: bool) -> Result<()> {
    use fbilc::ilc::mimo::DecentralisedLoop;
    let exp = &loaded.experiment;
    let origin = &loaded.origin;
    let lp = DecentralisedLoop::with_controller(&exp.model, exp.controller.clone())
        .with_context(|| format!("{origin}: the loop"))?;
    let poles = lp.poles()?;
    let rho = poles.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let stable = rho < 1.0;
    let (margins, built) = if stable {
        let built = exp
            .learner(true)
            .with_context(|| format!("{origin}: cannot build the learner"))?;
        (lp.axis_margins()?, Some(built))
    } else {
        (Vec::new(), None)
    };
    let out = MimoAnalyzeJson {
        kind: "mimo",
        outputs: loaded.outputs.clone(),
        inputs: loaded.inputs.clone(),
        controller: loaded.controller_description.clone(),
        ts: loaded.ts,
        n: exp.reference.len() - 1,
        initial_loop: crate::summary::mimo::MimoLoop::new(&loaded.inputs, &poles, &margins),
        stable,
        backend: built.as_ref().map(|b| b.backend),
        beta: built.as_ref().and_then(|b| b.spectral).map(|s| s.0),
        cond_gd: built.as_ref().and_then(|b| b.spectral).map(|s| s.1),
    };
    if json {
        say!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    say!("{}: {}", loaded.name, loaded.model_description);
    say!("  controller: {}", loaded.controller_description);
    say!(
        "  Ts = {} s, N = {}; outputs {}, inputs {}",
        out.ts,
        out.n,
        out.outputs.join(", "),
        out.inputs.join(", ")
    );
    say!("  closed-loop poles (largest modulus first):");
    for p in &poles {
        say!("    {:+.9} {:+.9}i   |z| = {:.9}", p.re, p.im, p.norm());
    }
    say!(
        "  largest |z| = {rho:.9} ({})",
        if stable {
            "stable"
        } else {
            "UNSTABLE: learning is refused"
        }
    );
    for (name, m) in loaded.inputs.iter().zip(&margins) {
        say!(
            "  {name}: loop at a time {}; disk margin {:.4} (gain {:.3}..{:.3}, phase {:.1} deg)",
            crate::print::margins_text(&m.margins),
            m.disk_alpha,
            m.disk_gain[0],
            m.disk_gain[1],
            m.disk_phase_deg
        );
    }
    if let Some(b) = &built {
        let fmt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or("not computed".into(), f);
        say!(
            "  beta = {}, cond(G_d) = {} (backend {})",
            fmt(out.beta, &|v| format!("{v:.9}")),
            fmt(out.cond_gd, &|v| format!("{v:.6e}")),
            b.backend
        );
    }
    Ok(())
}

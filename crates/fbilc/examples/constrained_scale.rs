//! One constrained NOILC update on the paper's loop at several trial
//! lengths: `cargo run --release -p fbilc --example constrained_scale [N...]`.
//!
//! The limit is 70 % of the peak input of unconstrained learning's trial 1;
//! the update is the one after trial 0.
use fbilc::ilc::ConstrainedNoilc;
use fbilc::plant::Actuator;
use fbilc::prelude::*;
use std::time::Instant;

fn main() -> fbilc::Result<()> {
    let ns: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("N"))
        .collect();
    let ns = if ns.is_empty() { vec![1000, 2000] } else { ns };
    for n in ns {
        let ts = dc_motor::PAPER_TS;
        // The paper's parabola stretched over N samples, peak 31.25.
        let duration = n as f64 * ts;
        let y_d: Vec<f64> = (0..=n)
            .map(|t| {
                let s = t as f64 * ts;
                1.25 * s * (duration - s) * (10.0 / duration).powi(2)
            })
            .collect();
        let plant = dc_motor::printed_5_3();
        let cl = ClosedLoop::new(plant.clone(), PidGains::paper_initial())?;
        let free = build_learner(Backend::Auto, &cl, &y_d, &NoilcWeights::paper(), None)?;
        let rec = cl.simulate(&y_d, &vec![0.0; n], &Disturbances::none())?;
        let next = free.update(&rec.u_ff[..n], rec.lifted_error())?;
        let peak = cl.simulate(&y_d, &next, &Disturbances::none())?.max_abs_u();
        let limits = Actuator::new(-0.7 * peak, 0.7 * peak)?;
        let limited = cl.clone().with_actuator(Some(limits))?;
        let inner = build_learner(Backend::Auto, &limited, &y_d, &NoilcWeights::paper(), None)?;
        let l = ConstrainedNoilc::new(&limited, &y_d, inner)?;
        let t0 = Instant::now();
        let sol = l.solve(&rec.u_ff[..n], rec.lifted_error())?;
        let dt = t0.elapsed().as_secs_f64();
        let max_u = sol.u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        println!(
            "N = {n}: peak {peak:.4}, limit {:.4}, solve {dt:.4} s, {} iterations, r_prim {:.1e}, r_dual {:.1e}, max|u| {max_u:.6}",
            0.7 * peak,
            sol.report.iterations,
            sol.report.primal_residual,
            sol.report.dual_residual
        );
    }
    Ok(())
}

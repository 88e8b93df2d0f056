//! The constrained NOILC update (issue 13): equal to an independent dense QP
//! solve (tools/qp_reference.py: cvxpy, OSQP and Clarabel on the lifted
//! u_ff formulation), the KKT conditions on random loops, equal to the
//! unconstrained update when no limit binds, and its errors.
#![allow(clippy::needless_range_loop)] // dense index algebra reads as the math

use fbilc::ilc::NoilcWeights;
use fbilc::ilc::Weight;
use fbilc::ilc::{build_learner, Backend, Learner, NoilcLearner};
use fbilc::ilc::{ConstrainedNoilc, Constraints};
use fbilc::plant::PidGains;
use fbilc::plant::{dc_motor, DiscreteSs};
use fbilc::plant::{Actuator, AntiWindup};
use fbilc::plant::{ClosedLoop, Disturbances};
use proptest::prelude::*;

fn parabola(duration: f64, ts: f64) -> Vec<f64> {
    let n = (duration / ts).round() as usize;
    (0..=n)
        .map(|t| {
            let t = t as f64 * ts;
            1.25 * t * (duration - t) * (10.0 / duration).powi(2)
        })
        .collect()
}

fn limits(u_min: f64, u_max: f64, rate_max: Option<f64>) -> Actuator {
    Actuator {
        u_min,
        u_max,
        rate_max,
        anti_windup: AntiWindup::None,
    }
}

/// The learner on `plant` with `limits`, and trial 0's `(u_ff, e)` from the
/// linear loop (as the reference script computes it).
fn setup(
    plant: DiscreteSs,
    gains: PidGains,
    y_d: &[f64],
    weights: &NoilcWeights,
    limits: Actuator,
) -> (ConstrainedNoilc, NoilcLearner, Vec<f64>, Vec<f64>) {
    let n = y_d.len() - 1;
    let linear = ClosedLoop::new(plant.clone(), gains).unwrap();
    let rec = linear
        .simulate(y_d, &vec![0.0; n], &Disturbances::none())
        .unwrap();
    let limited = linear.clone().with_actuator(Some(limits)).unwrap();
    let free = build_learner(Backend::Auto, &limited, y_d, weights, None).unwrap();
    let free2 = build_learner(Backend::Auto, &limited, y_d, weights, None).unwrap();
    let c = ConstrainedNoilc::new(&limited, y_d, free).unwrap();
    (c, free2, vec![0.0; n], rec.lifted_error().to_vec())
}

fn reference(name: &str) -> Vec<f64> {
    let path = format!("{}/tests/data/qp_{name}.txt", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.parse().unwrap())
        .collect()
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let n: f64 = b.iter().map(|y| y * y).sum();
    (d / n).sqrt()
}

/// Reference: tools/qp_reference.py (cvxpy; OSQP and Clarabel agree to 1e-7
/// on the dense formulation before the values are written).
#[test]
fn constrained_update_equals_the_independent_qp() {
    let cases = [
        ("box_n1000", 10.0, limits(-3.6, 3.6, None)),
        ("rate_n1000", 10.0, limits(-1.0, 3.6, Some(20.0))),
        ("box_n2000", 20.0, limits(-1.5, 1.8, None)),
    ];
    for (name, duration, lim) in cases {
        let y_d = parabola(duration, 0.01);
        let (l, _, u0, e0) = setup(
            dc_motor::printed_5_3(),
            PidGains::paper_initial(),
            &y_d,
            &NoilcWeights::paper(),
            lim,
        );
        let expected = reference(name);
        let sol = l.solve(&u0, &e0).unwrap();
        let err = rel(&sol.u_ff, &expected);
        assert!(err < 1e-6, "{name}: relative difference {err:e}");
        // The learner's update is that solve (the limits bind here).
        let (next, report) = l.update_reported(&u0, &e0).unwrap();
        assert_eq!(next, sol.u_ff);
        assert!(report.qp.unwrap().iterations > 0);
        // And the predicted input keeps the limits.
        let u = l.predicted_input(&next).unwrap();
        let tol = 1e-7;
        let mut prev = 0.0;
        for &v in &u {
            assert!(v <= lim.u_max + tol && v >= lim.u_min - tol, "{name}: {v}");
            if let Some(r) = lim.rate_max {
                assert!(
                    (v - prev).abs() <= r * 0.01 + tol,
                    "{name}: step {}",
                    v - prev
                );
            }
            prev = v;
        }
    }
}

/// With limits that never bind the QP is the unconstrained update (3.5):
/// solved by Clarabel (not the shortcut) it equals the Riccati update.
#[test]
fn without_binding_limits_the_qp_is_the_unconstrained_update() {
    let y_d = parabola(10.0, 0.01);
    let (l, free, u0, e0) = setup(
        dc_motor::printed_5_3(),
        PidGains::paper_initial(),
        &y_d,
        &NoilcWeights::paper(),
        limits(-1e3, 1e3, Some(1e5)),
    );
    let sol = l.solve(&u0, &e0).unwrap();
    let want = free.update(&u0, &e0).unwrap();
    let err = rel(&sol.u_ff, &want);
    assert!(err < 1e-7, "{err:e}");
    assert!(sol.upper.iter().chain(&sol.lower).all(|m| m.abs() < 1e-9));
    let (next, report) = l.update_reported(&u0, &e0).unwrap();
    assert_eq!(next, want);
    assert_eq!(report.qp.unwrap().iterations, 0);
}

/// Dense `G_d` (window output `y(1..N)`) and `G_u` (input `u(0..N-1)`) of the
/// linear loop, column by column from unit pulses of the simulated loop.
fn dense_maps(plant: &DiscreteSs, gains: PidGains, n: usize) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let cl = ClosedLoop::new(plant.clone(), gains).unwrap();
    let zero = vec![0.0; n + 1];
    let mut gd = vec![vec![0.0; n]; n];
    let mut gu = vec![vec![0.0; n]; n];
    for j in 0..n {
        let mut pulse = vec![0.0; n];
        pulse[j] = 1.0;
        let r = cl.simulate(&zero, &pulse, &Disturbances::none()).unwrap();
        for i in 0..n {
            gd[i][j] = r.y[i + 1];
            gu[i][j] = r.u[i];
        }
    }
    (gd, gu)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]
    /// KKT of each solved update, on random second-order plants, PIDs,
    /// weights and limits: stationarity of the dense QP in u_ff, primal
    /// feasibility, dual feasibility and complementary slackness.
    #[test]
    fn solved_updates_satisfy_kkt(
        p1 in 0.3f64..0.95, p2 in 0.0f64..0.9, gain in 0.05f64..1.0,
        kp in 0.1f64..1.0, ki in 0.0f64..0.5, kd in 0.0f64..0.05,
        r in 0.01f64..1.0, s in 0.0f64..0.1, frac in 0.3f64..0.9,
        rate in prop::option::of(2.0f64..40.0),
    ) {
        let ts = 0.05;
        let n = 40;
        // (z - p1)(z - p2): a stable plant with gain `gain`.
        let plant = DiscreteSs::new(
            &[vec![p1 + p2, -p1 * p2], vec![1.0, 0.0]],
            vec![1.0, 0.0],
            vec![gain, 0.0],
            0.0,
            ts,
        ).unwrap();
        let gains = PidGains::new(kp, ki, kd);
        let cl = ClosedLoop::new(plant.clone(), gains).unwrap();
        prop_assume!(cl.max_pole_radius().unwrap() < 0.99);
        let y_d: Vec<f64> = (0..=n).map(|t| (0.2 * t as f64).sin() + 0.05 * t as f64).collect();
        let weights = NoilcWeights { q: Weight::Scalar(1.0), r: Weight::Scalar(r), s: Weight::Scalar(s) };
        // Limits at `frac` of the unconstrained update's peak input.
        let free = build_learner(Backend::Riccati, &cl, &y_d, &weights, None).unwrap();
        let rec = cl.simulate(&y_d, &vec![0.0; n], &Disturbances::none()).unwrap();
        let e0 = rec.lifted_error().to_vec();
        let u0 = vec![0.0; n];
        let next = free.update(&u0, &e0).unwrap();
        let peak = cl.simulate(&y_d, &next, &Disturbances::none()).unwrap().max_abs_u();
        let step0 = rate.map_or(f64::INFINITY, |r| r * ts);
        let lim = limits(-frac * peak, frac * peak, rate);
        let limited = ClosedLoop::new(plant.clone(), gains)
            .and_then(|l| l.with_actuator(Some(lim)))
            .unwrap();
        let l = match ConstrainedNoilc::new(&limited, &y_d, free) {
            Ok(l) => l,
            Err(e) => {
                // Only the reachability check may refuse these limits.
                prop_assert!(e.to_string().starts_with("invalid rate_max"), "{e}");
                return Ok(());
            }
        };
        let sol = l.solve(&u0, &e0).unwrap();
        let (gd, gu) = dense_maps(&plant, gains, n);
        // c_k = e_0 + G_d u_0 = e_0 (u_0 = 0).
        let z = &sol.u_ff;
        let u: Vec<f64> = (0..n).map(|i| (0..n).map(|j| gu[i][j] * z[j]).sum::<f64>()).collect();
        let d_u: Vec<f64> = (0..n).map(|i| sol.u[i] - u[i]).collect();
        // d_u is the input with u_ff = 0: the linear loop's.
        for i in 0..n {
            prop_assert!((d_u[i] - rec.u[i]).abs() <= 1e-7 * (1.0 + rec.u[i].abs()), "d_u {i}");
        }
        let scale = 1.0 + peak;
        let tol = 1e-6 * scale;
        // Primal feasibility.
        let mut prev = 0.0;
        for &v in &sol.u {
            prop_assert!(v <= lim.u_max + tol && v >= lim.u_min - tol);
            prop_assert!((v - prev).abs() <= step0 + tol);
            prev = v;
        }
        // Stationarity: (G^T G + R + S) z - G^T e0 + G_u^T (up - lo) + D^T (ru - rd) = 0.
        let mut mult = vec![0.0; n];
        for i in 0..n {
            mult[i] = sol.upper[i] - sol.lower[i];
            if rate.is_some() {
                mult[i] += sol.rate_up[i] - sol.rate_down[i];
                if i + 1 < n {
                    mult[i] -= sol.rate_up[i + 1] - sol.rate_down[i + 1];
                }
            }
        }
        let ez: Vec<f64> = (0..n).map(|i| e0[i] - (0..n).map(|j| gd[i][j] * z[j]).sum::<f64>()).collect();
        let mut worst = 0.0f64;
        let mut size = 0.0f64;
        for j in 0..n {
            let grad = -(0..n).map(|i| gd[i][j] * ez[i]).sum::<f64>() + (r + s) * z[j];
            let cons: f64 = (0..n).map(|i| gu[i][j] * mult[i]).sum();
            worst = worst.max((grad + cons).abs());
            size = size.max(grad.abs()).max(cons.abs());
        }
        prop_assert!(worst <= 1e-6 * (1.0 + size), "stationarity {worst:e} of {size:e}");
        // Dual feasibility and complementary slackness.
        let all = sol.upper.iter().chain(&sol.lower).chain(&sol.rate_up).chain(&sol.rate_down);
        prop_assert!(all.clone().all(|m| *m >= -1e-9));
        for i in 0..n {
            prop_assert!(sol.upper[i] * (lim.u_max - sol.u[i]) <= tol * (1.0 + sol.upper[i]));
            prop_assert!(sol.lower[i] * (sol.u[i] - lim.u_min) <= tol * (1.0 + sol.lower[i]));
        }
    }
}

#[test]
fn limits_the_reference_cannot_follow_are_refused_by_name() {
    let y_d = parabola(10.0, 0.01);
    // At 0.05 per second the input cannot follow where the box could.
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())
        .and_then(|l| l.with_actuator(Some(limits(-5.0, 5.0, Some(0.05)))))
        .unwrap();
    let free = build_learner(Backend::Auto, &cl, &y_d, &NoilcWeights::paper(), None).unwrap();
    let err = ConstrainedNoilc::new(&cl, &y_d, free)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("invalid rate_max: the reference's sample ")
            && err.contains("is out of reach: within the box the output could reach"),
        "{err}"
    );
    // No limits at all: constraints = exact has nothing to keep.
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
    let free = build_learner(Backend::Auto, &cl, &y_d, &NoilcWeights::paper(), None).unwrap();
    let err = free
        .with_constraints(Constraints::Exact, &cl, &y_d, None)
        .unwrap_err()
        .to_string();
    assert_eq!(
        err,
        "invalid constraints: Constraints::Exact keeps the drive's limits, and the loop has none \
         (ClosedLoop::with_actuator)"
    );
}

/// Trial 0 may saturate (the PID's doing before any learning); the
/// constrained learner copes, and from trial 1 on the drive clips nothing.
#[test]
fn trial_zero_may_saturate_the_learner_copes() {
    use fbilc::ilc::{run_ilc, SimulatedPlant};
    let y_d = parabola(10.0, 0.01);
    let lim = limits(-2.0, 2.0, None); // trial 0 asks for 2.44
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())
        .and_then(|l| l.with_actuator(Some(lim)))
        .unwrap();
    let learner = build_learner(Backend::Auto, &cl, &y_d, &NoilcWeights::paper(), None)
        .unwrap()
        .with_constraints(Constraints::Exact, &cl, &y_d, None)
        .unwrap();
    let mut plant = SimulatedPlant::new(cl, y_d).unwrap();
    let sol = run_ilc(&learner, &mut plant, vec![0.0; 1000], 5, &mut ()).unwrap();
    assert!(sol.stats[0].saturated_fraction > 0.0);
    assert!(sol.stats[0].qp.is_none());
    for s in &sol.stats[1..] {
        assert_eq!(s.saturated_fraction, 0.0, "trial {}", s.trial);
        assert!(s.max_abs_u <= 2.0 * (1.0 + 1e-9), "trial {}", s.trial);
        assert!(s.qp.unwrap().iterations > 0);
    }
    assert!(sol.stats[5].rmse < sol.stats[0].rmse);
}

/// The QP's memory counts against the budget like the learners'.
#[test]
fn the_qp_must_fit_the_memory_budget() {
    let y_d = parabola(10.0, 0.01);
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())
        .and_then(|l| l.with_actuator(Some(limits(-3.6, 3.6, None))))
        .unwrap();
    let free = build_learner(Backend::Auto, &cl, &y_d, &NoilcWeights::paper(), None).unwrap();
    assert_eq!(fbilc::ilc::constrained::qp_bytes(1000, 5), 9_216_000);
    let err = free
        .with_constraints(Constraints::Exact, &cl, &y_d, Some(1 << 20))
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("the constrained update's QP for N = 1000 lifted samples"),
        "{err}"
    );
}

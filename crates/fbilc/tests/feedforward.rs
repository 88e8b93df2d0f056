//! The learned feedforward F: recovery of a known inverse, the stability
//! bound on any data, references of any length, and the paper's transfer.

use fbilc::experiment::{learn_pids, paper_experiment, run_experiment, ControllerId, LearnedTrial};
use fbilc::fit::feedforward::{
    fit_feedforward, FeedforwardSettings, FeedforwardWarning, FitData, Structure, TrialData,
};
use fbilc::ilc::{run_ilc, SimulatedPlant};
use fbilc::plant::Disturbances;
use proptest::prelude::*;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Uniform};

fn uni(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    Uniform::new(lo, hi).unwrap().sample(rng)
}

/// A smooth but rich signal: a sum of seeded sines and a ramp.
fn rich_signal(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let parts: Vec<(f64, f64, f64)> = (0..6)
        .map(|_| {
            (
                uni(&mut rng, 0.2, 3.0),
                uni(&mut rng, 0.005, 0.2),
                uni(&mut rng, 0.0, 6.0),
            )
        })
        .collect();
    (0..=n)
        .map(|t| {
            let t = t as f64;
            0.01 * t
                + parts
                    .iter()
                    .map(|(a, w, p)| a * (w * t + p).sin())
                    .sum::<f64>()
        })
        .collect()
}

/// `u(t) = −Σ a_i u(t−i) + Σ_j b_j x(t + from + j)`, zero initial state,
/// `x` held at its ends: the same convention as the library.
fn arx(a: &[f64], b: &[f64], from: i64, x: &[f64]) -> Vec<f64> {
    let n = x.len() - 1;
    let mut u: Vec<f64> = Vec::with_capacity(n);
    let dc = x[0] * b.iter().sum::<f64>() / (1.0 + a.iter().sum::<f64>());
    for t in 0..n {
        let mut v = 0.0;
        for (j, bj) in b.iter().enumerate() {
            let k = (t as i64 + from + j as i64).clamp(0, n as i64) as usize;
            v += bj * x[k];
        }
        for (i, ai) in a.iter().enumerate() {
            let k = t as i64 - 1 - i as i64;
            v -= ai * if k >= 0 { u[k as usize] } else { dc };
        }
        u.push(v);
    }
    u
}

fn trial<'a>(x: &'a [f64], w: &'a [f64]) -> TrialData<'a> {
    TrialData {
        y_d: x,
        y: x,
        u: w,
        u_ff: w,
        ts: 0.01,
    }
}

fn fixed(s: Structure) -> FeedforwardSettings {
    FeedforwardSettings {
        data: Some(FitData::Measured),
        structure: Some(s),
        ..FeedforwardSettings::default()
    }
}

#[test]
fn recovers_a_known_iir_inverse_to_1e_8() {
    let x = rich_signal(1500, 7);
    let (a, b) = (vec![-1.2, 0.45], vec![3.0, -5.5, 2.25, 0.4]);
    let w = arx(&a, &b, -2, &x);
    let s = Structure::Iir {
        poles: 2,
        past: 2,
        preview: 1,
    };
    let f = fit_feedforward(&trial(&x, &w), 1, &fixed(s)).unwrap();
    let ff = &f.feedforward;
    assert!(!ff.constrained);
    assert_eq!(ff.taps_from, -2);
    for (got, want) in ff.a.iter().zip(&a).chain(ff.b.iter().zip(&b)) {
        assert!((got - want).abs() < 1e-8, "{:?} {:?}", ff.a, ff.b);
    }
    // F applied in the library equals the generating filter.
    let u = ff.apply(&x).unwrap();
    let worst = u
        .iter()
        .zip(&w)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-7, "{worst}");
}

#[test]
fn recovers_fir_and_derivative_coefficients() {
    let x = rich_signal(1200, 3);
    let b = vec![0.5, -1.0, 2.0, 0.25];
    let w = arx(&[], &b, -1, &x);
    let f = fit_feedforward(
        &trial(&x, &w),
        1,
        &fixed(Structure::Fir {
            past: 1,
            preview: 2,
        }),
    )
    .unwrap();
    for (got, want) in f.feedforward.b.iter().zip(&b) {
        assert!((got - want).abs() < 1e-8);
    }
    // u = 0.3 y + 2 ∇y(t+1)/Ts + 0.01 ∇²y(t+1)/Ts²: taps on y(t-1..t+1).
    let ts = 0.01;
    let c = [0.3, 2.0, 0.01];
    let taps = vec![
        c[2] / (ts * ts),
        -c[1] / ts - 2.0 * c[2] / (ts * ts),
        c[0] + c[1] / ts + c[2] / (ts * ts),
    ];
    let w = arx(&[], &taps, -1, &x);
    let f = fit_feedforward(
        &trial(&x, &w),
        1,
        &fixed(Structure::Derivatives {
            order: 2,
            preview: 1,
        }),
    )
    .unwrap();
    for (got, want) in f.feedforward.derivative_coefficients.iter().zip(&c) {
        assert!(
            (got - want).abs() < 1e-8 * want.abs().max(1.0),
            "{got} {want}"
        );
    }
}

#[test]
fn automatic_choice_finds_the_generating_structure_class() {
    let x = rich_signal(1500, 11);
    let w = arx(&[-0.9], &[2.0, -1.5], 0, &x);
    let f = fit_feedforward(&trial(&x, &w), 1, &FeedforwardSettings::default()).unwrap();
    let ff = &f.feedforward;
    assert!(ff.fit_relative_residual < 1e-8, "{ff:?}");
    assert!(ff.structure.parameters() <= 4, "{:?}", ff.structure);
    assert!(f.candidates.len() > 10);
}

#[test]
fn references_shorter_and_longer_than_the_known_task() {
    let x = rich_signal(800, 5);
    let w = arx(&[-0.5], &[1.0, 0.5], 0, &x);
    let f = fit_feedforward(&trial(&x, &w), 1, &FeedforwardSettings::default()).unwrap();
    for len in [2, 10, 801, 5001] {
        let r = rich_signal(len - 1, 9);
        let u = f.feedforward.apply(&r).unwrap();
        assert_eq!(u.len(), len - 1);
        assert!(u.iter().all(|v| v.is_finite()));
    }
    let err = f.feedforward.apply(&[1.0]).unwrap_err();
    assert!(err.to_string().contains("at least 2 samples"), "{err}");
}

#[test]
fn an_unstable_inverse_is_fitted_under_the_bound() {
    // Data from a filter with a pole at 1.05: the fit must stay within 0.995.
    let x = rich_signal(400, 2);
    let w = arx(&[-1.05], &[1.0, -0.5], 0, &x[..120]);
    let x = &x[..120];
    let s = Structure::Iir {
        poles: 1,
        past: 0,
        preview: 1,
    };
    let f = fit_feedforward(&trial(x, &w), 1, &fixed(s)).unwrap();
    let ff = &f.feedforward;
    assert!(ff.constrained);
    assert!(
        ff.max_pole_radius <= 0.995 + 1e-12,
        "{}",
        ff.max_pole_radius
    );
    assert!(f
        .warnings
        .iter()
        .any(|w| matches!(w, FeedforwardWarning::PoleBound { .. })));
    // The search is a real minimum: no a on a fine grid of [-0.995, 0.995]
    // with its least-squares numerator does better.
    let cost = |a: f64| {
        // numerator by least squares for fixed a (2 taps: x(t), x(t+1))
        let rows: Vec<usize> = (1..w.len()).filter(|t| t + 1 < x.len()).collect();
        let (mut s00, mut s01, mut s11, mut r0, mut r1) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &t in &rows {
            let target = w[t] + a * w[t - 1];
            let (p, q) = (x[t], x[t + 1]);
            s00 += p * p;
            s01 += p * q;
            s11 += q * q;
            r0 += p * target;
            r1 += q * target;
        }
        let det = s00 * s11 - s01 * s01;
        let b0 = (r0 * s11 - r1 * s01) / det;
        let b1 = (s00 * r1 - s01 * r0) / det;
        rows.iter()
            .map(|&t| (w[t] + a * w[t - 1] - b0 * x[t] - b1 * x[t + 1]).powi(2))
            .sum::<f64>()
    };
    let got = cost(ff.a[0]);
    let grid = (0..=4000)
        .map(|i| -0.995 + 1.99 * i as f64 / 4000.0)
        .map(cost)
        .fold(f64::INFINITY, f64::min);
    assert!(got <= grid * (1.0 + 1e-6) + 1e-12, "{got} vs grid {grid}");
}

#[test]
fn unidentifiable_structure_falls_back_with_a_warning() {
    // A constant reference excites one direction only.
    let x = vec![2.0; 300];
    let w = vec![1.0; 299];
    let f = fit_feedforward(
        &trial(&x, &w),
        1,
        &fixed(Structure::Fir {
            past: 2,
            preview: 2,
        }),
    )
    .unwrap();
    assert_eq!(
        f.feedforward.structure,
        Structure::Fir {
            past: 0,
            preview: 0
        }
    );
    assert!(
        (f.feedforward.b[0] - 0.5).abs() < 1e-12,
        "a static gain u = x / 2"
    );
    assert!(f
        .warnings
        .iter()
        .any(|w| matches!(w, FeedforwardWarning::Fallback { .. })));
}

#[test]
fn bad_settings_name_the_field() {
    let x = rich_signal(100, 1);
    let w = vec![0.0; 100];
    let bad = FeedforwardSettings {
        rho_max: 1.0,
        ..FeedforwardSettings::default()
    };
    let e = fit_feedforward(&trial(&x, &w), 1, &bad).unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid rho_max: must be in (0, 1) (the feedforward F must be stable), got 1"
    );
    let e = fit_feedforward(&trial(&x, &w[..50]), 1, &FeedforwardSettings::default()).unwrap_err();
    assert!(e.to_string().contains("input u"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    /// On any data, every fitted F has its poles within the bound, or the
    /// fit is an error; never a panic or a non-finite coefficient.
    #[test]
    fn stability_bound_holds_on_random_data(
        seed in 0u64..10_000,
        poles in 1usize..4,
        past in 0usize..3,
        preview in 1usize..3,
        rho in 0.5f64..0.999,
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = 200;
        let x: Vec<f64> = (0..=n).map(|_| uni(&mut rng, -1.0, 1.0)).collect();
        let w: Vec<f64> = (0..n).map(|_| uni(&mut rng, -1.0, 1.0)).collect();
        let s = FeedforwardSettings {
            rho_max: rho,
            ..fixed(Structure::Iir { poles, past, preview })
        };
        if let Ok(f) = fit_feedforward(&trial(&x, &w), 1, &s) {
            let ff = f.feedforward;
            prop_assert!(ff.max_pole_radius <= rho * (1.0 + 1e-9), "{} > {rho}", ff.max_pole_radius);
            prop_assert!(ff.a.iter().chain(&ff.b).all(|v| v.is_finite()));
            let u = ff.apply(&x).unwrap();
            prop_assert!(u.iter().all(|v| v.is_finite()));
        }
    }
}

/// The paper's example: the learned 2-DOF controller transfers to both
/// varying tasks (issue 12's target: new-part RMSE <= 0.01), the relearned
/// ILC is reported, and DL-IFT's feedforward is run on the tasks.
#[test]
fn paper_two_dof_transfers_to_the_varying_tasks() {
    let res = run_experiment(&paper_experiment().check().unwrap(), &mut ()).unwrap();
    let two = res.two_dof.as_ref().expect("a 2-DOF controller");
    assert!(two.feedforward.max_pole_radius < 0.995);
    for t in &res.tasks[1..] {
        let (_, o) = t
            .controllers
            .iter()
            .find(|(id, _)| *id == ControllerId::Learned2Dof)
            .unwrap();
        let new = o.rmse_new.unwrap();
        assert!(new <= 0.01, "{}: {new}", t.name);
        let pid_alone = t
            .controllers
            .iter()
            .find(|(id, _)| *id == two.pid_id)
            .unwrap()
            .1
            .rmse_new
            .unwrap();
        assert!(new < pid_alone);
        let relearned = t.relearned.as_ref().unwrap().as_ref().unwrap();
        assert_eq!(relearned.rmse_per_trial.len(), 21);
        assert!(relearned.rmse_new.unwrap() < 0.1);
    }
    assert!(
        res.tasks[0].relearned.is_none(),
        "the known task has no new part"
    );
}

/// With measurement noise in the learned trial the fit may gain nothing,
/// but the 2-DOF controller is never silently worse than its PID alone on
/// the known task.
#[test]
fn noisy_trial_never_silently_worse_than_the_pid_alone() {
    use rand_distr::Normal;
    for (seed, std) in [(1u64, 0.001), (2, 0.05), (3, 0.2)] {
        let mut exp = paper_experiment();
        exp.fit = fbilc::experiment::FitSettings::recommended();
        let exp = exp.check().unwrap();
        let learner = exp.learner().unwrap();
        let actual = exp.actual_loop().clone();
        let y_d = exp.reference.sample(0.01).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, std).unwrap();
        let mut rig = SimulatedPlant::new(actual, y_d.clone())
            .unwrap()
            .with_disturbances(move |_| Disturbances {
                noise: Some((0..=1000).map(|_| normal.sample(&mut rng)).collect()),
                ..Disturbances::none()
            });
        let sol = run_ilc(&learner, &mut rig, vec![0.0; 1000], 20, &mut ()).unwrap();
        let p = learn_pids(
            &exp,
            &LearnedTrial {
                y_d: &y_d,
                u: &sol.last.u,
                e: &sol.last.e,
                u_ff: &sol.last.u_ff,
                ilc_final_rmse: sol.stats[20].rmse,
            },
        )
        .unwrap();
        let r = &p.recommended;
        let two = p.two_dof.as_ref().unwrap();
        let warned = r
            .warnings
            .iter()
            .any(|w| w.topic() == fbilc::experiment::Topic::Feedforward);
        eprintln!(
            "noise std {std}: F = {} from {:?} data; known task 2-DOF {:?} vs PID alone {:?}",
            two.feedforward.structure.describe(),
            two.feedforward.data,
            two.known_task_rmse,
            r.known_task_rmse
        );
        match (two.known_task_rmse, r.known_task_rmse) {
            (Some(a), Some(b)) => assert!(a <= b || warned, "std {std}: {a} vs {b}"),
            _ => assert!(warned, "std {std}"),
        }
        assert!(two.feedforward.max_pole_radius <= 0.995);
    }
}

/// A plant with an input delay (relative degree 3): F gets enough preview,
/// the relearned ILC runs on the delayed window, and the 2-DOF controller
/// beats its PID alone on the new part.
#[test]
fn input_delay_plant_transfers_and_relearns() {
    let mut exp = paper_experiment();
    let plant = fbilc::plant::dc_motor::printed_5_3()
        .with_input_delay(2)
        .unwrap();
    exp.nominal = plant.clone();
    exp.actual = plant;
    exp.tasks.remove(0);
    let res = run_experiment(&exp.check().unwrap(), &mut ()).unwrap();
    assert_eq!(res.analysis.relative_degree, 3);
    let two = res.two_dof.as_ref().unwrap();
    assert!(
        two.feedforward.structure.preview() >= 3,
        "{:?}",
        two.feedforward.structure
    );
    for t in &res.tasks {
        let get = |id| {
            t.controllers
                .iter()
                .find(|(i, _)| *i == id)
                .unwrap()
                .1
                .rmse_new
                .unwrap()
        };
        assert!(
            get(ControllerId::Learned2Dof) < get(two.pid_id),
            "{}",
            t.name
        );
        let r = t.relearned.as_ref().unwrap().as_ref().unwrap();
        assert!(r.rmse_new.unwrap().is_finite());
    }
}

/// Data whose exact inverse has the poles `a` (denominator `1 + a_1 z⁻¹ +
/// ..`): the fit with that many poles, inside the default region and with
/// the damping bound off.
fn fit_with_poles(a: &[f64], zeta_min: f64) -> fbilc::fit::feedforward::FeedforwardFit {
    let x = rich_signal(400, 7);
    let w = arx(a, &[1.0, -0.3], 0, &x);
    let s = Structure::Iir {
        poles: a.len(),
        past: 0,
        preview: 1,
    };
    fit_feedforward(
        &trial(&x, &w),
        1,
        &FeedforwardSettings {
            zeta_min,
            ..fixed(s)
        },
    )
    .unwrap()
}

#[test]
fn a_pole_near_minus_one_or_lightly_damped_is_kept_out_of_f() {
    use fbilc::fit::feedforward::damping;
    // z = −0.95: a sampling zero of the plant inverted (ζ = 0.016), and a
    // pair 0.9·e^{±i} (ζ = 0.105): both stable, both outside the region.
    for a in [vec![0.95], vec![-2.0 * 0.9 * 1f64.cos(), 0.81]] {
        let free = fit_with_poles(&a, 0.0);
        assert!(!free.feedforward.constrained, "{a:?}");
        assert!(free.feedforward.min_damping() < 0.11, "{a:?}");
        assert!(free.feedforward.fit_relative_residual < 1e-9);
        let f = fit_with_poles(&a, 0.2);
        let ff = &f.feedforward;
        assert!(ff.constrained, "{a:?}");
        assert!(
            ff.poles.iter().all(|z| damping(*z) >= 0.2 - 1e-9),
            "{:?}",
            ff.poles
        );
        assert!(ff.max_pole_radius <= 0.995 + 1e-12);
        let w = f
            .warnings
            .iter()
            .find(|w| matches!(w, FeedforwardWarning::PoleBound { .. }))
            .expect("the region was needed");
        let text = w.to_string();
        assert!(text.contains("damping >= 0.2"), "{text}");
        assert!(
            text.contains("a pole near -1 inverts a sampling zero"),
            "{text}"
        );
        assert_eq!(w.kind(), "feedforward_pole_bound");
    }
    // The damping ratio itself, against its closed form.
    let z = |re: f64, im: f64| fbilc::faer::c64::new(re, im);
    assert_eq!(damping(z(0.0, 0.0)), 1.0);
    assert!((damping(z(0.5, 0.0)) - 1.0).abs() < 1e-15);
    assert!((damping(z(-0.995, 0.0)) - 0.005012 / (0.005012f64.powi(2) + PI2).sqrt()).abs() < 1e-6);
    assert!(damping(z(0.6, 0.8)).abs() < 1e-12);
}

const PI2: f64 = std::f64::consts::PI * std::f64::consts::PI;

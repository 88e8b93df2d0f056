//! Tests of the constrained fit ([`super`]).

use super::*;
use crate::experiment::{paper_experiment, run_experiment};
use crate::plant::dc_motor;
use proptest::prelude::*;

#[test]
fn paper_example_meets_its_constraints() {
    let mut exp = paper_experiment();
    exp.tasks.clear();
    exp.fit = crate::experiment::FitSettings::default();
    let res = run_experiment(&exp.clone().check().unwrap(), &mut ()).unwrap();
    let last = &res.solution.last;
    let plant = dc_motor::printed_5_3();
    for rho in [0.995, 0.99] {
        let c = FitConstraints {
            rho_max: rho,
            ..Default::default()
        };
        let fit = fit_pid_constrained(
            &plant,
            &last.u,
            &last.e,
            exp.pid,
            &c,
            &FitOptions::default(),
        )
        .unwrap();
        assert!(fit.pid.max_pole_radius <= rho, "{fit:?}");
        assert!(!fit.pid.unconstrained_was_feasible);
        // It explains the learned input better than the initial gains do.
        let init = crate::fit::fit_pid(&last.u, &last.e, last.ts).unwrap();
        assert!(fit.fit.residual_norm >= init.residual_norm);
    }
    let c = FitConstraints {
        rho_max: 0.995,
        gain_margin_min: Some(1.5),
        phase_margin_min_deg: Some(30.0),
        ..Default::default()
    };
    let fit = fit_pid_constrained(
        &plant,
        &last.u,
        &last.e,
        exp.pid,
        &c,
        &FitOptions::default(),
    )
    .unwrap();
    let m = fit.pid.margins;
    assert!(fit.pid.max_pole_radius <= 0.995);
    assert!(
        m.gain_margin
            .is_none_or(|g| g.ln().abs() >= 1.5f64.ln() - 1e-12),
        "{m:?}"
    );
    assert!(m.phase_margin_deg.is_none_or(|p| p >= 30.0 - 1e-9), "{m:?}");
}

#[test]
fn impossible_constraint_is_an_error_with_the_best_radius() {
    // The motor has a pole at z = 1 (integrator) and one at 0.8187; no PID
    // places every closed-loop pole inside |z| <= 0.05.
    let plant = dc_motor::printed_5_3();
    let u: Vec<f64> = (0..300).map(|t| (t as f64 * 0.05).sin()).collect();
    let e: Vec<f64> = (0..300).map(|t| (t as f64 * 0.031).cos()).collect();
    let c = FitConstraints {
        rho_max: 0.05,
        ..Default::default()
    };
    let err = fit_pid_constrained(
        &plant,
        &u,
        &e,
        PidGains::paper_initial(),
        &c,
        &FitOptions::default(),
    )
    .unwrap_err();
    let Error::NoFeasibleController { best_radius, .. } = err else {
        panic!("{err:?}")
    };
    assert!(best_radius > 0.05 && best_radius < 1.5, "{best_radius}");
}

#[test]
fn feasible_literal_fit_is_returned_unchanged() {
    // Data produced by a stabilising PID: the literal fit recovers it and
    // it meets the constraint, so the constrained fit returns it.
    let plant = DiscreteSs::new(
        &[vec![0.5, 0.2], vec![0.0, 0.6]],
        vec![0.5, 0.5],
        vec![1.0, 0.3],
        0.0,
        0.1,
    )
    .unwrap();
    let g = PidGains::new(0.05, 0.5, 0.01);
    let cl = ClosedLoop::new(plant.clone(), g).unwrap();
    // python-control: largest closed-loop pole |z| = 0.8922.
    assert!((cl.max_pole_radius().unwrap() - 0.8921715755502014).abs() < 1e-9);
    let y_d: Vec<f64> = (0..=400)
        .map(|t| (t as f64 * 0.05).sin() + 0.2 * (t as f64 * 0.17).cos())
        .collect();
    let rec = cl
        .simulate(&y_d, &vec![0.0; 400], &Disturbances::none())
        .unwrap();
    let literal = crate::fit::fit_pid(&rec.u, &rec.e, 0.1).unwrap();
    let fit = fit_pid_constrained(
        &plant,
        &rec.u,
        &rec.e,
        PidGains::paper_initial(),
        &FitConstraints::default(),
        &FitOptions::default(),
    )
    .unwrap();
    assert!(fit.pid.unconstrained_was_feasible);
    assert_eq!(fit.pid.gains, literal.gains);
}

#[test]
fn bad_constraints_are_errors() {
    let plant = dc_motor::printed_5_3();
    let c = FitConstraints {
        rho_max: 1.2,
        ..Default::default()
    };
    let base = ClosedLoop::new(plant, PidGains::paper_initial()).unwrap();
    let e =
        constrained_minimum(&base, &|_| 0.0, &c, PidGains::paper_initial(), None, &[]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid rho_max: must lie in (0, 1), got 1.2"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]
    /// On random stable plants and random data the result always meets the constraint.
    #[test]
    fn constrained_fit_meets_the_constraint_on_random_plants(
        p1 in -0.5f64..0.9, p2 in 0.0f64..0.9, b1 in 0.1f64..1.0,
        seed in 0u64..1000, rho in 0.99f64..0.999,
    ) {
        let plant = DiscreteSs::new(&[vec![p1, 0.2], vec![0.0, p2]], vec![b1, 0.5], vec![1.0, 0.3], 0.0, 0.1).unwrap();
        let initial = PidGains::new(0.05, 0.5, 0.0);
        prop_assume!(ClosedLoop::new(plant.clone(), initial).unwrap().max_pole_radius().unwrap() < rho);
        let u: Vec<f64> = (0..120).map(|t| ((t as f64 + seed as f64) * 0.13).sin() * 5.0).collect();
        let e: Vec<f64> = (0..120).map(|t| ((t as f64 * 0.07) + seed as f64).cos()).collect();
        let c = FitConstraints { rho_max: rho, ..Default::default() };
        let fit = fit_pid_constrained(&plant, &u, &e, initial, &c, &FitOptions::default()).unwrap();
        prop_assert!(fit.pid.max_pole_radius <= rho);
    }
}

//! Tests of the closed loop (`super`).
#![allow(clippy::excessive_precision)] // reference values pasted as printed

use super::*;
use crate::plant::dc_motor;
use approx::assert_relative_eq;

/// A record rebuilt from a simulated trial's output is that trial.
#[test]
fn from_measured_rebuilds_a_simulated_trial() {
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
    let y_d = crate::plant::reference::paper_known_task()
        .sample(0.01)
        .unwrap();
    let u_ff: Vec<f64> = (0..1000).map(|t| (t as f64 * 0.01).sin()).collect();
    let sim = cl.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
    let rec =
        TrialRecord::from_measured(&y_d, &sim.y, &u_ff, cl.pid_gains().unwrap(), 0.01).unwrap();
    assert_eq!(rec, sim);
    let e = TrialRecord::from_measured(&y_d, &sim.y[..5], &u_ff, cl.pid_gains().unwrap(), 0.01)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "measured output y: expected 1001 entries, found 5"
    );
}

/// Reference: roots of 1 + H(z) C(theta, z) (4.4) by numpy.roots on the
/// python-control transfer function, tools/reference_values.py.
#[test]
fn initial_loop_poles_match_python_control() {
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
    let poles = cl.poles().unwrap();
    let expected = [
        (0.998555497535986, 0.007063903569674),
        (0.998555497535986, -0.007063903569674),
        (0.995652288051749, 0.0),
        (0.818699999999965, 0.0),
        (-0.105004383123686, 0.0),
    ];
    assert_eq!(poles.len(), 5);
    for (p, (re, im)) in poles.iter().zip(expected) {
        assert_relative_eq!(p.re, re, epsilon = 1e-10);
        assert_relative_eq!(p.im, im, epsilon = 1e-10);
    }
    assert_relative_eq!(
        cl.max_pole_radius().unwrap(),
        0.998580482681783,
        epsilon = 1e-10
    );

    let zoh = ClosedLoop::new(
        dc_motor::table1_zoh(0.01).unwrap(),
        PidGains::paper_initial(),
    )
    .unwrap();
    assert_relative_eq!(
        zoh.max_pole_radius().unwrap(),
        0.999992222382724,
        epsilon = 1e-10
    );
}

/// Reference: scipy.signal.dimpulse of python-control's feedback(H, C),
/// tools/reference_values.py.
#[test]
fn markov_parameters_match_scipy() {
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
    let g = cl.augmented().markov_uff(10);
    let expected = [
        0.02110000000000145,
        0.0189814627900011,
        0.01929890947711741,
        0.01935850680329048,
        0.01944312305619152,
        0.01952305989659743,
        0.01960143993339388,
        0.01967793951393253,
        0.01975259693960748,
        0.01982541258613046,
    ];
    for (a, b) in g.iter().zip(expected) {
        assert_relative_eq!(*a, b, max_relative = 1e-10);
    }
    let zoh = ClosedLoop::new(
        dc_motor::table1_zoh(0.01).unwrap(),
        PidGains::paper_initial(),
    )
    .unwrap();
    let g = zoh.augmented().markov_uff(3);
    let expected = [
        4.0048978799944734e-08,
        2.6814730516781940e-07,
        6.9314460359763425e-07,
    ];
    // python-control's feedback() realisation of this badly scaled loop
    // loses about 1e-8 relative; g_1 = C B is also pinned exactly to c2d's B_d[2].
    for (a, b) in g.iter().zip(expected) {
        assert_relative_eq!(*a, b, max_relative = 1e-7);
    }
    assert_relative_eq!(g[0], 4.004897918684500e-08, max_relative = 1e-12);
}

#[test]
fn unstable_loop_is_refused_with_its_radius() {
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::new(105.7, 43.1, -5.76)).unwrap();
    let err = cl.require_stable().unwrap_err();
    let Error::UnstableLoop { radius } = err else {
        panic!("wrong error {err:?}")
    };
    assert!(radius > 9.0 && radius < 10.0, "{radius}");
    assert!(err.to_string().starts_with(
        "the closed loop with this feedback controller is unstable: largest pole |z| = 9.6"
    ));
}

#[test]
fn diverging_run_is_truncated_without_nan() {
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::new(105.7, 43.1, -5.76)).unwrap();
    let y_d: Vec<f64> = (0..=2000).map(|t| (t as f64 * 0.01).sin()).collect();
    let rec = cl
        .simulate(&y_d, &vec![0.0; 2000], &Disturbances::none())
        .unwrap();
    let at = rec.diverged_at.expect("must diverge");
    assert_eq!(rec.len(), at);
    assert!(rec.y.iter().chain(&rec.u).all(|v| v.is_finite()));
}

#[test]
fn noise_reaches_the_controller_but_not_the_true_output() {
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
    let y_d = vec![0.0; 11];
    let noise: Vec<f64> = (0..11).map(|t| if t == 0 { 1.0 } else { 0.0 }).collect();
    let dist = Disturbances {
        noise: Some(noise),
        ..Disturbances::none()
    };
    let rec = cl.simulate(&y_d, &[0.0; 10], &dist).unwrap();
    assert_eq!(rec.y[0], 0.0);
    assert_eq!(rec.y_measured[0], 1.0);
    assert_eq!(rec.e[0], -1.0);
    assert!(rec.y[2] != 0.0, "the controller reacted to the noise");
}

/// Limits that never bind change no bit of a trial, whatever the
/// anti-windup; limits that bind clip the applied input only.
#[test]
fn limits_that_never_bind_change_nothing() {
    use crate::plant::{Actuator, AntiWindup};
    let y_d = crate::plant::reference::paper_known_task()
        .sample(0.01)
        .unwrap();
    let u_ff: Vec<f64> = (0..1000).map(|t| (t as f64 * 0.01).sin()).collect();
    let free = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
    let want = free.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
    for aw in [
        AntiWindup::None,
        AntiWindup::Clamping,
        AntiWindup::BackCalculation { tracking_time: 0.5 },
    ] {
        let wide = Actuator {
            u_min: -1e6,
            u_max: 1e6,
            rate_max: Some(1e9),
            anti_windup: aw,
        };
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())
            .unwrap()
            .with_actuator(Some(wide))
            .unwrap();
        let rec = cl.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
        assert_eq!(rec, want, "{aw:?}");
        assert_eq!(rec.saturated_fraction(), 0.0);
    }
    let tight = Actuator::new(-1.0, 1.0).unwrap();
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())
        .unwrap()
        .with_actuator(Some(tight))
        .unwrap();
    let rec = cl.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
    assert!(rec.u_applied.iter().all(|u| u.abs() <= 1.0));
    assert!(
        rec.saturated_fraction() > 0.1,
        "{}",
        rec.saturated_fraction()
    );
    assert!(rec.max_abs_u() > 1.0);
}

#[test]
fn direct_feedthrough_is_refused() {
    let p = DiscreteSs::new(&[vec![0.5]], vec![1.0], vec![1.0], 0.3, 0.1).unwrap();
    let err = ClosedLoop::new(p, PidGains::paper_initial()).unwrap_err();
    assert_eq!(err, Error::NotStrictlyProper { d: 0.3 });
}

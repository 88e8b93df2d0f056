//! The classic ILC laws (issue 25) against plain numpy/scipy
//! implementations of their formulas (`tools/laws_reference.py`, values in
//! `tests/data/laws_reference.txt`) on two loops, and the model-free update
//! against the gradient update with the true plant's adjoint.

use fbilc::ilc::laws::filters::{QFilter, QFilterSpec};
use fbilc::ilc::laws::{
    lifted_iteration, model_free_update, Gradient, Heuristic, LFilterSpec, Law,
};
use fbilc::plant::{ClosedLoop, ContinuousSs, Disturbances, PidGains};
use std::collections::HashMap;

const TS: f64 = 0.01;
const N: usize = 80;

fn reference() -> HashMap<String, Vec<f64>> {
    let text = include_str!("data/laws_reference.txt");
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let mut it = l.split_whitespace();
            let name = it.next().unwrap().to_string();
            (name, it.map(|v| v.parse().unwrap()).collect())
        })
        .collect()
}

fn loops() -> Vec<(&'static str, ClosedLoop)> {
    let second = ContinuousSs::from_tf(&[1.0], &[1.0, 2.0, 1.0])
        .unwrap()
        .c2d_zoh(TS)
        .unwrap();
    // The motor (5.3) exactly as printed (the reference script's matrices).
    let motor = fbilc::plant::dc_motor::printed_5_3();
    vec![
        (
            "second_order",
            ClosedLoop::new(second, PidGains::new(2.0, 1.0, 0.1)).unwrap(),
        ),
        (
            "motor",
            ClosedLoop::new(motor, PidGains::new(0.2, 0.1, 0.05)).unwrap(),
        ),
    ]
}

fn a_sig() -> Vec<f64> {
    (0..N).map(|t| 0.1 * (0.05 * t as f64).sin()).collect()
}

fn e_sig() -> Vec<f64> {
    (0..=N)
        .map(|t| 0.01 * (0.03 * t as f64).cos() + 0.005 * (0.2 * t as f64).sin())
        .collect()
}

fn close(name: &str, got: &[f64], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len(), "{name}: length");
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * scale,
            "{name}[{i}]: {g} vs {w} (scale {scale})"
        );
    }
}

const FIRST: QFilterSpec = QFilterSpec::FirstOrder { tau: 0.05 };
const BUTTER: QFilterSpec = QFilterSpec::Butterworth {
    order: 2,
    cutoff_hz: 5.0,
};
const PD: LFilterSpec = LFilterSpec::Pd { kp: 0.8, kd: 0.3 };
const INVERSE: LFilterSpec = LFilterSpec::Inverse { gain: 0.7 };

#[test]
fn butterworth_and_zero_phase_match_scipy() {
    let r = reference();
    for (order, fc) in [(2usize, 5.0f64), (4, 10.0)] {
        let q = QFilter::new(
            QFilterSpec::Butterworth {
                order,
                cutoff_hz: fc,
            },
            TS,
        )
        .unwrap();
        close(
            "butter b",
            q.b(),
            &r[&format!("butter_{order}_{fc}_b")],
            1e-12,
        );
        close(
            "butter a",
            q.a(),
            &r[&format!("butter_{order}_{fc}_a")],
            1e-12,
        );
    }
    let q = QFilter::new(FIRST, TS).unwrap();
    close(
        "zero phase",
        &q.zero_phase(&a_sig()),
        &r["zero_phase_first_order"],
        1e-12,
    );
}

#[test]
fn every_law_matches_its_formula_on_two_loops() {
    let r = reference();
    for (name, cl) in loops() {
        let (a, e) = (a_sig(), e_sig());
        let h = Heuristic::new(&cl, N, FIRST, PD).unwrap();
        assert_eq!(h.relative_degree() as f64, r[&format!("{name}_r")][0]);
        close(
            &format!("{name} heuristic pd"),
            &h.update(&a, &e).unwrap(),
            &r[&format!("{name}_heuristic_pd")],
            1e-10,
        );
        // The inverse carries cond(G_w) into the rounding (3.5e5 on the
        // second-order loop, 90 on the motor): 2e-15 cond of it, 1e-12 at least.
        let h = Heuristic::new(&cl, N, BUTTER, INVERSE).unwrap();
        let cond: f64 = if name == "motor" { 90.0 } else { 3.5e5 };
        close(
            &format!("{name} heuristic inverse"),
            &h.update(&a, &e).unwrap(),
            &r[&format!("{name}_heuristic_inverse")],
            (2e-15 * cond).max(1e-12),
        );
        let g = Gradient::new(&cl, N, 0.5).unwrap();
        close(
            &format!("{name} gradient"),
            &g.update(&a, &e).unwrap(),
            &r[&format!("{name}_gradient")],
            1e-10,
        );
        for (law, key) in [
            (Law::Heuristic { q: FIRST, l: PD }, "heuristic_pd_norm"),
            (Law::Gradient { step: 0.5 }, "gradient_norm"),
        ] {
            let c = lifted_iteration(&cl, N, &law).unwrap();
            close(
                &format!("{name} {key}"),
                &[c.lifted_norm, c.spectral_radius],
                &r[&format!("{name}_{key}")],
                1e-9,
            );
        }
    }
}

/// On a linear plant the model-free update is the gradient update with the
/// true plant's adjoint, to rounding.
#[test]
fn the_model_free_update_is_the_gradient_with_the_true_adjoint() {
    for (name, cl) in loops() {
        let y_d: Vec<f64> = (0..=N).map(|t| (t as f64 / N as f64).powi(2)).collect();
        let a = a_sig();
        let rec = cl.simulate(&y_d, &a, &Disturbances::none()).unwrap();
        let g = Gradient::new(&cl, N, 0.5).unwrap();
        let mut runs = 0;
        let mf = model_free_update(&a, &rec.e, g.relative_degree(), 1.3, 0.5, |u| {
            runs += 1;
            Ok(cl.simulate(&y_d, u, &Disturbances::none())?.y)
        })
        .unwrap();
        assert_eq!(runs, 2);
        close(
            &format!("{name} model-free"),
            &mf,
            &g.update(&a, &rec.e).unwrap(),
            1e-10,
        );
    }
}

/// The inverse's refusals and notes: a zero outside the unit circle is
/// named; the PID's integrator zero at z = 1 is allowed with a note.
#[test]
fn the_inverse_names_its_zeros() {
    let (_, cl) = loops().swap_remove(0);
    let h = Heuristic::new(&cl, N, FIRST, INVERSE).unwrap();
    assert!(
        h.notes
            .iter()
            .any(|n| n.contains("zero on the unit circle")),
        "{:?}",
        h.notes
    );
    // (1 - 2 s) / (s + 1)^2: a right-half-plane zero, outside the circle
    // after ZOH.
    let nmp = ContinuousSs::from_tf(&[-2.0, 1.0], &[1.0, 2.0, 1.0])
        .unwrap()
        .c2d_zoh(TS)
        .unwrap();
    let cl = ClosedLoop::new(nmp, PidGains::new(0.5, 0.5, 0.0)).unwrap();
    let e = Heuristic::new(&cl, N, FIRST, INVERSE)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(
            "invalid l_filter: kind = \"inverse\": the learned path has a zero at z = 1.005"
        ),
        "{e}"
    );
    assert!(Heuristic::new(&cl, N, FIRST, PD).is_ok());
}

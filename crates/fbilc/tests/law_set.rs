//! A classic law's convergence over the uncertainty set (issue 25, item 4;
//! `fbilc::robust::law_set_convergence`): with no uncertainty it is the law's
//! analysis on the actual loop exactly; on causal draws the lifted norm of a
//! long trial approaches the frequency supremum; a diagonal draw has the
//! lifted analysis only; the model-free law's iteration matrix is symmetric.

use fbilc::experiment::paper_experiment;
use fbilc::ilc::laws::{frequency_condition, lifted_iteration_on, Law};
use fbilc::plant::Trajectory;
use fbilc::robust::{law_set_convergence, UncertaintyStructure, UncertaintyStudy};

fn experiment(law: Law) -> fbilc::experiment::CheckedExperiment {
    let mut exp = paper_experiment();
    // A 3 s parabola-like ramp on the motor: N = 300.
    let values: Vec<f64> = (0..=300)
        .map(|t| {
            let s = t as f64 / 300.0;
            s * s * (3.0 - 2.0 * s)
        })
        .collect();
    exp.reference = Trajectory::from_samples(0.01, values).unwrap();
    exp.tasks.clear();
    exp.trials = 2;
    exp.law = Some(law);
    exp.check().unwrap()
}

fn study(structure: UncertaintyStructure, lambda_norm: f64, runs: usize) -> UncertaintyStudy {
    UncertaintyStudy {
        lambda_norm,
        w_norm: 0.53,
        structure,
        seed: 2026,
        r_values: vec![0.01],
        runs,
    }
}

// |G| of the motor's learned path peaks near 10: step 0.01 ~ 1 / |G|^2.
const LAWS: [Law; 2] = [
    Law::Gradient { step: 0.01 },
    Law::ModelFree {
        alpha: 1.0,
        step: 0.01,
    },
];

/// The model-free law's adjoint is a recursion in the analysis on a loop and a
/// dense transpose in the perturbed one: equal to rounding.
fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-10 * b.abs().max(1.0)
}

#[test]
fn without_uncertainty_it_is_the_actual_loops_analysis() {
    for law in LAWS {
        let exp = experiment(law);
        let set =
            law_set_convergence(&exp, &law, &study(UncertaintyStructure::Causal, 0.0, 2)).unwrap();
        let (model, actual) = (exp.nominal_loop().linear(), exp.actual_loop().linear());
        let want = lifted_iteration_on(&model, &actual, exp.n(), &law).unwrap();
        for c in &set.lifted {
            assert!(
                same(c.lifted_norm, want.lifted_norm),
                "{law:?}: {c:?} vs {want:?}"
            );
            assert!(
                same(c.spectral_radius, want.spectral_radius),
                "{law:?}: {c:?} vs {want:?}"
            );
        }
        let curve = frequency_condition(&model, &actual, exp.n(), &law, &set.omega).unwrap();
        assert_eq!(set.band_max, curve);
        assert_eq!(set.unperturbed, curve);
    }
}

#[test]
fn causal_draws_agree_in_time_and_frequency_and_diagonal_draws_have_no_frequency() {
    for law in LAWS {
        let exp = experiment(law);
        let set =
            law_set_convergence(&exp, &law, &study(UncertaintyStructure::Causal, 0.67, 3)).unwrap();
        assert_eq!((set.lifted.len(), set.frequency_sup.len()), (3, 3));
        for (c, sup) in set.lifted.iter().zip(&set.frequency_sup) {
            // A finite section of an LTI iteration: its norm approaches the
            // long-trial supremum as N grows (N = 300 here).
            assert!(
                (c.lifted_norm - sup).abs() < 0.05 * sup.max(1.0),
                "{law:?}: {c:?} vs {sup}"
            );
            if matches!(law, Law::ModelFree { .. }) {
                // I - beta (G P)^T G P is symmetric: its norm is its spectral radius.
                assert!((c.lifted_norm - c.spectral_radius).abs() < 1e-9, "{c:?}");
            }
        }
        for k in 0..set.omega.len() {
            assert!(set.band_min[k] <= set.band_max[k]);
        }
        let diag = law_set_convergence(&exp, &law, &study(UncertaintyStructure::Diagonal, 0.67, 2))
            .unwrap();
        assert!(diag.omega.is_empty() && diag.frequency_sup.is_empty());
        assert_eq!(diag.lifted.len(), 2);
        assert!(diag.notes[0].contains("time-varying"), "{:?}", diag.notes);
    }
}

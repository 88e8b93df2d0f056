//! Robustness studies of Sections 4.3 and 5.2: measurement noise (Fig. 7), a
//! real-time step disturbance (Fig. 8) and model uncertainty (4.25)-(4.32)
//! (Fig. 9), each repeatable over many seeds (Monte Carlo); and actuator
//! saturation ([`run_saturation`], beyond the paper).
//!
//! ## Randomness and determinism
//! Every random signal comes from a ChaCha8 generator seeded with the study's
//! `seed`, on a stream chosen by what is drawn: Monte Carlo run `r` and trial
//! `k` use stream `(r << 32) | k` for noise, run `r` uses stream `r` for its
//! uncertainty draw. Runs are independent of each other and of the thread that
//! computes them, so results are bit-identical for any thread count (runs
//! execute in parallel with rayon and are collected in order).
//!
//! ## Model uncertainty
//! The actual system is `G_Lambda = G_d (I + W Lambda)` (4.25) with `W = w I`
//! and `||Lambda||_2 = lambda_norm <= 1`. Because `G_d` is the closed loop from
//! `u_ff` to `y`, this is simulated exactly as the nominal closed loop driven
//! by the perturbed feedforward `(I + w Lambda) u_ff`; the trial record keeps
//! the commanded `u_ff`. Two structures are offered:
//! - [`UncertaintyStructure::Diagonal`]: `Lambda = diag(l_i)` with `l_i`
//!   uniform in `[-1, 1]`, scaled so `max |l_i| = lambda_norm` (a memoryless,
//!   time-varying gain error).
//! - [`UncertaintyStructure::Causal`]: `Lambda` lower-triangular Toeplitz of
//!   the impulse response of a random stable second-order filter (pole radius
//!   uniform in `[0.5, 0.95]`, angle in `[0, pi]`, random numerator), scaled
//!   to spectral norm `lambda_norm` (largest singular value of the `N x N`
//!   matrix), so the uncertain plant is still a causal LTI system.
//!
//! The learner always keeps the nominal model.
//!
//! ## References
//! - The paper, Section 4.3, Theorem 4.2.
//! - D. H. Owens, *Iterative Learning Control: An Optimization Paradigm*,
//!   Springer 2016, Ch. 9 (robustness of NOILC to multiplicative uncertainty).

mod frequency;
mod law_set;
pub mod mimo_noise;
mod noise;
mod saturation;
mod stats;
mod step;
mod studies;
mod uncertainty;

pub use frequency::{
    default_r_grid, frequency_robust_choice, FrequencyCondition, LoopSet, MeasuredResponse,
};
pub use law_set::{law_set_convergence, LawSetConvergence};
pub use noise::{gaussian_noise, run_noise, NoiseResult, NoiseStudy};
pub use saturation::{
    run_saturation, SaturatedFit, SaturationCase, SaturationResult, SaturationStudy,
};
pub use stats::Band;
pub use step::{run_step, DisturbanceLocation, StepResult, StepStudy};
pub use studies::{run_studies, Studies, Study, StudyProgress, StudyResults};
pub use uncertainty::{
    draw_lambda, robust_choice, robust_conditions, robust_conditions_counted, run_uncertainty,
    set_bound, CausalFilter, Lambda, RobustConditions, UncertainPlant, UncertaintyRun,
    UncertaintyStructure, UncertaintyStudy,
};

use crate::error::{Error, Result};
use crate::ilc::DenseNoilc;
use crate::ilc::Learner;
use crate::ilc::TrialPlant;
use faer::Mat;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// The most Monte Carlo runs a study accepts: each run is a whole learning
/// experiment, so more than this is a typo, not a study.
pub const MAX_RUNS: usize = 100_000;

/// Algorithm 1 for every plant with one dense learner, the runs in
/// lockstep: each trial's updates (3.5) for all runs are one product
/// `G_d^T Q E` and one multi-RHS solve with `M`'s Cholesky factor, instead of
/// a Toeplitz product and two triangular solves per run. The same numbers as
/// [`crate::ilc::run_ilc`] per run (to rounding; the RMSE and the true
/// RMSE per trial are what is kept) and
/// the same errors: a trial that leaves its bound or an update that is not
/// finite is [`Error::Diverged`].
pub(crate) fn run_batched<P: TrialPlant + Send>(
    learner: &DenseNoilc,
    g: &Mat<f64>,
    mut plants: Vec<P>,
    u0: &[f64],
    trials: usize,
) -> Result<Vec<(Vec<f64>, Vec<f64>)>> {
    let n = learner.n();
    let runs = plants.len();
    let weights = learner.weights();
    let mut u = Mat::from_fn(n, runs, |i, _| u0[i]);
    let mut rmse = vec![
        (
            Vec::with_capacity(trials + 1),
            Vec::with_capacity(trials + 1)
        );
        runs
    ];
    for k in 0..=trials {
        let records = plants
            .par_iter_mut()
            .enumerate()
            .map(|(j, p)| {
                let col: Vec<f64> = u.col(j).iter().copied().collect();
                p.run_trial(k, &col)
            })
            .collect::<Result<Vec<_>>>()?;
        let mut qe = Mat::<f64>::zeros(n, runs);
        for (j, rec) in records.iter().enumerate() {
            rec.check(n)?;
            if let Some(t) = rec.diverged_at {
                return Err(Error::Diverged {
                    trial: k,
                    detail: format!("the output left its bound at sample {t}"),
                });
            }
            let r = rec.rmse();
            if !(r.is_finite() && r <= crate::error::MAX_MAGNITUDE) {
                return Err(Error::Diverged {
                    trial: k,
                    detail: format!("RMSE {r} is not finite"),
                });
            }
            rmse[j].0.push(r);
            rmse[j].1.push(rec.rmse_true());
            for (i, v) in weights.q.apply(rec.lifted_error())?.into_iter().enumerate() {
                qe[(i, j)] = v;
            }
        }
        if k == trials {
            break;
        }
        // rhs = G^T Q E - S U; U <- U + M^{-1} rhs.
        let mut rhs = g.transpose() * &qe;
        for j in 0..runs {
            let col: Vec<f64> = u.col(j).iter().copied().collect();
            for (i, v) in weights.s.apply(&col)?.into_iter().enumerate() {
                rhs[(i, j)] -= v;
            }
        }
        learner.solve_in_place(rhs.as_mut())?;
        u += &rhs;
        if let Some(bad) = (0..runs).find(|&j| u.col(j).iter().any(|v| !v.is_finite())) {
            return Err(Error::Diverged {
                trial: k,
                detail: format!("the learning update of run {bad} is not finite"),
            });
        }
    }
    Ok(rmse)
}

pub(crate) fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

pub(crate) fn check_runs(runs: usize) -> Result<()> {
    if runs == 0 {
        return Err(Error::InvalidParameter {
            name: "runs",
            reason: "Monte Carlo needs at least one run".into(),
        });
    }
    crate::error::check_count(
        "runs",
        runs,
        MAX_RUNS,
        "each Monte Carlo run is a whole learning experiment",
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::{paper_experiment, run_experiment};
    use crate::ilc::LiftedSystem;
    use crate::ilc::Weight;
    use crate::ilc::{DenseNoilc, NoilcWeights};
    use approx::assert_relative_eq;
    use faer::{Mat, Side};

    #[test]
    fn noise_is_seeded_and_has_the_requested_std() {
        let a = gaussian_noise(0.2, 200_000, 7, 3).unwrap();
        let b = gaussian_noise(0.2, 200_000, 7, 3).unwrap();
        let c = gaussian_noise(0.2, 200_000, 8, 3).unwrap();
        let d = gaussian_noise(0.2, 200_000, 7, 4).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        let std = (a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (a.len() - 1) as f64).sqrt();
        // Standard error of the sample std is 0.2 / sqrt(2 * 2e5) = 3.2e-4.
        assert!((std - 0.2).abs() < 2e-3, "{std}");
        assert!(mean.abs() < 3e-3, "{mean}");
        assert_eq!(
            gaussian_noise(-0.1, 3, 0, 0).unwrap_err().to_string(),
            "invalid noise std: must be finite and >= 0, got -0.1"
        );
    }

    #[test]
    fn lambda_has_the_requested_norm_and_is_causal() {
        for s in [UncertaintyStructure::Diagonal, UncertaintyStructure::Causal] {
            let l = draw_lambda(s, 120, 0.67, 11, 0).unwrap();
            assert_relative_eq!(l.norm().unwrap(), 0.67, max_relative = 1e-12);
            let m = l.dense();
            for i in 0..120 {
                for j in i + 1..120 {
                    assert_eq!(m[(i, j)], 0.0);
                }
            }
        }
        assert_eq!(
            draw_lambda(UncertaintyStructure::Diagonal, 5, 1.5, 0, 0)
                .unwrap_err()
                .to_string(),
            "invalid uncertainty norm ||Lambda||: must lie in [0, 1] (Section 4.3), got 1.5"
        );
    }

    /// (4.26) by the formula equals ||L_u - L_e G_Lambda||_2 with explicitly
    /// formed gains (3.6) and G_Lambda = G_d (I + W Lambda) (4.25).
    #[test]
    fn condition_4_26_two_ways() {
        let n: usize = 60;
        let markov: Vec<f64> = (0..n)
            .map(|i| 0.2 * 0.93f64.powi(i as i32) + 0.02)
            .collect();
        let lifted = LiftedSystem::from_parts(markov, vec![0.0; n], 0.01).unwrap();
        let learner = DenseNoilc::new(lifted, NoilcWeights::paper()).unwrap();
        let w = 0.53;
        let g = learner.lifted().dense();
        let gtqg = g.transpose() * &g;
        let mut lu = &gtqg + Weight::Scalar(0.1).to_dense(n);
        learner.solve_in_place(lu.as_mut()).unwrap();
        let mut le = g.transpose().to_owned();
        learner.solve_in_place(le.as_mut()).unwrap();
        let mut got = None;
        for structure in [UncertaintyStructure::Diagonal, UncertaintyStructure::Causal] {
            let lambda = draw_lambda(structure, n, 0.67, 5, 0).unwrap();
            let c = robust_conditions(&learner, w, &lambda).unwrap();
            let g_lambda = &g * (Mat::<f64>::identity(n, n) + lambda.dense() * faer::Scale(w));
            let direct = (&lu - &le * &g_lambda).singular_values().unwrap()[0];
            assert_relative_eq!(c.c426, direct, max_relative = 1e-9);
            got = Some(c);
        }
        let got = got.unwrap();
        // (4.28) with S = 0.01 I: eigenvalues of (A + sI)^{-1} A W are w lambda / (lambda + s).
        let ev = gtqg.self_adjoint_eigenvalues(Side::Lower).unwrap();
        let lmax = ev[ev.len() - 1];
        assert_relative_eq!(
            got.c428.unwrap(),
            w * lmax / (lmax + 0.01),
            max_relative = 1e-9
        );
    }

    /// (4.28) counted on the state-space loop equals the dense solve and SVD.
    #[test]
    fn condition_4_28_counted_equals_dense() {
        use crate::plant::ClosedLoop;
        let exp = paper_experiment();
        let y_d = exp.reference.sample(exp.nominal.ts()).unwrap();
        let cl = ClosedLoop::new(exp.nominal.clone(), exp.pid).unwrap();
        let learner = DenseNoilc::from_loop(&cl, &y_d, NoilcWeights::paper()).unwrap();
        let sys = crate::ilc::convergence::CountedLoop::from_loop(&cl, &y_d).unwrap();
        let lambda = draw_lambda(UncertaintyStructure::Causal, y_d.len() - 1, 0.67, 5, 0).unwrap();
        let dense = robust_conditions(&learner, 0.53, &lambda).unwrap();
        let counted = robust_conditions_counted(&learner, 0.53, &lambda, Some(&sys)).unwrap();
        assert_eq!(dense.c426, counted.c426);
        assert_relative_eq!(
            dense.c428.unwrap(),
            counted.c428.unwrap(),
            max_relative = 1e-9
        );
    }

    #[test]
    fn zero_uncertainty_reproduces_the_core_run_exactly() {
        let mut exp = paper_experiment();
        exp.trials = 4;
        exp.fit = crate::experiment::FitSettings::default();
        exp.tasks.clear();
        let exp = exp.check().unwrap();
        let core = run_experiment(&exp, &mut ()).unwrap();
        let study = UncertaintyStudy {
            lambda_norm: 0.0,
            w_norm: 0.53,
            structure: UncertaintyStructure::Causal,
            seed: 1,
            r_values: vec![0.1],
            runs: 2,
        };
        let res = run_uncertainty(&exp, &study, &|| ()).unwrap();
        // The runs learn in lockstep with batched updates (one G^T Q E
        // product and one multi-RHS solve per trial): the core run's numbers
        // to rounding, not bit for bit.
        for run in &res[0].rmse {
            assert_eq!(run.len(), 5);
            for (a, b) in run.iter().zip(core.solution.rmse()) {
                assert_relative_eq!(*a, b, max_relative = 1e-12);
            }
        }
    }

    #[test]
    fn monte_carlo_is_deterministic_for_any_thread_count() {
        let mut exp = paper_experiment();
        exp.trials = 3;
        let exp = exp.check().unwrap();
        let study = NoiseStudy {
            std: 0.2,
            seed: 42,
            runs: 6,
        };
        let pool = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
        };
        let one = pool(1).install(|| run_noise(&exp, &study, &|| ()).unwrap());
        let two = pool(2).install(|| run_noise(&exp, &study, &|| ()).unwrap());
        assert_eq!(one.rmse, two.rmse);
        assert_ne!(
            one.rmse[0], one.rmse[1],
            "different runs draw different noise"
        );
        let other = run_noise(&exp, &NoiseStudy { seed: 43, ..study }, &|| ()).unwrap();
        assert_ne!(one.rmse, other.rmse);
        // The true error is below the measured one: the noise itself is not tracked.
        assert!(one.rmse_true[0][3] < one.rmse[0][3]);
    }

    #[test]
    fn step_rejected_within_trial_and_recovered_after() {
        let exp = paper_experiment().check().unwrap();
        let study = StepStudy {
            trial: 10,
            start_time: 3.0,
            amplitude: 1.0,
            location: DisturbanceLocation::Output,
        };
        let res = run_step(&exp, &study).unwrap();
        assert_eq!(res.start_sample, 300);
        assert_eq!(
            res.records.iter().map(|r| r.0).collect::<Vec<_>>(),
            vec![10, 11, 12]
        );
        let rmse: Vec<f64> = res.stats.iter().map(|s| s.rmse).collect();
        assert!(rmse[10] > 10.0 * rmse[9], "the step shows: {rmse:?}");
        assert!(
            rmse[12] < rmse[10] && rmse[20] < 2.0 * rmse[9],
            "recovers: {rmse:?}"
        );
        let bad = StepStudy {
            start_time: 12.0,
            ..study
        };
        assert_eq!(
            run_step(&exp, &bad).unwrap_err().to_string(),
            "invalid start_time: must lie inside the trial [0, 10] s, got 12"
        );
    }
}

//! Robustness studies of Sections 4.3 and 5.2: measurement noise (Fig. 7), a
//! real-time step disturbance (Fig. 8) and model uncertainty (4.25)-(4.32)
//! (Fig. 9), each repeatable over many seeds (Monte Carlo).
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

use crate::closed_loop::{ClosedLoop, Disturbances, TrialRecord};
use crate::error::{Error, Result};
use crate::experiment::{prepare, run_task, Experiment, TaskOutcome};
use crate::fit::{learned_pid_literal, LearnedPid};
use crate::lifted::LiftedSystem;
use crate::noilc::{DenseNoilc, Learner, NoilcWeights};
use crate::runner::{run_ilc, IlcSolution, SimulatedPlant, TrialPlant, TrialStats};
use crate::toeplitz::LowerToeplitz;
use crate::weights::Weight;
use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};
use rayon::prelude::*;

fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// `len` samples of zero-mean Gaussian noise with standard deviation `std`.
pub fn gaussian_noise(std: f64, len: usize, seed: u64, stream: u64) -> Result<Vec<f64>> {
    if !(std.is_finite() && std >= 0.0) {
        return Err(Error::InvalidParameter {
            name: "noise std",
            reason: format!("must be finite and >= 0, got {std}"),
        });
    }
    let normal = Normal::new(0.0, std).map_err(|e| Error::InvalidParameter {
        name: "noise std",
        reason: e.to_string(),
    })?;
    let mut r = rng(seed, stream);
    Ok((0..len).map(|_| normal.sample(&mut r)).collect())
}

fn noise_stream(run: usize, trial: usize) -> u64 {
    ((run as u64) << 32) | trial as u64
}

/// Per-trial statistics over Monte Carlo runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Mean per trial.
    pub mean: Vec<f64>,
    /// Minimum per trial.
    pub min: Vec<f64>,
    /// Maximum per trial.
    pub max: Vec<f64>,
}

impl Band {
    /// Mean, min and max per index over equally long series.
    pub fn of(series: &[Vec<f64>]) -> Band {
        let len = series.first().map_or(0, Vec::len);
        let at = |k: usize| series.iter().map(move |s| s[k]);
        Band {
            mean: (0..len)
                .map(|k| at(k).sum::<f64>() / series.len() as f64)
                .collect(),
            min: (0..len)
                .map(|k| at(k).fold(f64::INFINITY, f64::min))
                .collect(),
            max: (0..len)
                .map(|k| at(k).fold(f64::NEG_INFINITY, f64::max))
                .collect(),
        }
    }
}

fn check_runs(runs: usize) -> Result<()> {
    if runs == 0 {
        return Err(Error::InvalidParameter {
            name: "runs",
            reason: "Monte Carlo needs at least one run".into(),
        });
    }
    Ok(())
}

/// Measurement noise on every trial (Fig. 7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseStudy {
    /// Standard deviation of the output noise (the paper: 0.2).
    pub std: f64,
    /// Base seed.
    pub seed: u64,
    /// Monte Carlo runs (run 0 is the one shown in plots).
    pub runs: usize,
}

/// Outcome of [`run_noise`].
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseResult {
    /// RMSE of the measured error per trial, one series per run.
    pub rmse: Vec<Vec<f64>>,
    /// RMSE of the true (noise-free) error per trial, one series per run.
    pub rmse_true: Vec<Vec<f64>>,
    /// Learning run 0 in full.
    pub run0: IlcSolution,
    /// Algorithm 2 on run 0's noisy last trial.
    pub learned: std::result::Result<LearnedPid, Error>,
    /// The initial PID on the known task, with noise (stream of run 0, trial `kappa + 1`).
    pub initial_pid: TaskOutcome,
    /// The learned PID on the known task with the same noise, when the fit succeeded.
    pub learned_pid: Option<TaskOutcome>,
}

/// Runs the learning experiment with Gaussian measurement noise on every trial.
pub fn run_noise(
    exp: &Experiment,
    study: &NoiseStudy,
    progress: &(dyn Fn() + Sync),
) -> Result<NoiseResult> {
    check_runs(study.runs)?;
    gaussian_noise(study.std, 0, study.seed, 0)?;
    let (learner, analysis, actual) = prepare(exp)?;
    let ts = exp.nominal.ts();
    let y_d = exp.reference.sample(ts)?;
    let len = y_d.len();
    let u0 = exp.u0.clone().unwrap_or_else(|| vec![0.0; analysis.n]);
    let one = |run: usize| -> Result<IlcSolution> {
        let mut plant =
            SimulatedPlant::new(actual.clone(), y_d.clone())?.with_disturbances(|k| Disturbances {
                noise: Some(
                    gaussian_noise(study.std, len, study.seed, noise_stream(run, k))
                        .expect("std validated"),
                ),
                ..Disturbances::none()
            });
        let sol = run_ilc(&learner, &mut plant, u0.clone(), exp.trials, &mut ())?;
        progress();
        Ok(sol)
    };
    let sols: Vec<IlcSolution> = (0..study.runs)
        .into_par_iter()
        .map(one)
        .collect::<Result<_>>()?;
    let rmse = sols.iter().map(|s| s.rmse()).collect();
    let rmse_true = sols
        .iter()
        .map(|s| s.stats.iter().map(|t| t.rmse_true).collect())
        .collect();
    let run0 = sols.into_iter().next().expect("runs >= 1");
    let learned = learned_pid_literal(&exp.actual, &run0.last);
    let task_noise = Disturbances {
        noise: Some(gaussian_noise(
            study.std,
            len,
            study.seed,
            noise_stream(0, exp.trials + 1),
        )?),
        ..Disturbances::none()
    };
    let initial_pid = run_task(&exp.actual, exp.pid, &y_d, None, &task_noise)?;
    let learned_pid = match &learned {
        Ok(l) => Some(run_task(&exp.actual, l.fit.gains, &y_d, None, &task_noise)?),
        Err(_) => None,
    };
    Ok(NoiseResult {
        rmse,
        rmse_true,
        run0,
        learned,
        initial_pid,
        learned_pid,
    })
}

/// Where a disturbance enters the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DisturbanceLocation {
    /// Added to the plant output (`eta` of Fig. 1 as an output disturbance).
    Output,
    /// Added to the plant input (a load disturbance).
    Input,
}

/// A step disturbance during one trial (Fig. 8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepStudy {
    /// The trial it occurs in (the paper: 10).
    pub trial: usize,
    /// Start time in seconds (the paper: 3 s).
    pub start_time: f64,
    /// Step height (the paper: 1).
    pub amplitude: f64,
    /// Where it enters.
    pub location: DisturbanceLocation,
}

/// Outcome of [`run_step`].
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    /// Per-trial statistics of the disturbed run.
    pub stats: Vec<TrialStats>,
    /// The trial with the step and the two after it (fewer if the run ends).
    pub records: Vec<(usize, TrialRecord)>,
    /// First sample of the step.
    pub start_sample: usize,
}

/// Runs the learning experiment with a step disturbance in one trial only.
pub fn run_step(exp: &Experiment, study: &StepStudy) -> Result<StepResult> {
    let (learner, analysis, actual) = prepare(exp)?;
    let ts = exp.nominal.ts();
    let y_d = exp.reference.sample(ts)?;
    let len = y_d.len();
    let duration = exp.reference.duration();
    if !(study.start_time.is_finite() && study.start_time >= 0.0 && study.start_time <= duration) {
        return Err(Error::InvalidParameter {
            name: "step start time",
            reason: format!(
                "must lie inside the trial [0, {duration}] s, got {}",
                study.start_time
            ),
        });
    }
    if study.trial > exp.trials {
        return Err(Error::InvalidParameter {
            name: "step trial",
            reason: format!("the run has trials 0..={}, got {}", exp.trials, study.trial),
        });
    }
    if !study.amplitude.is_finite() {
        return Err(Error::InvalidParameter {
            name: "step amplitude",
            reason: format!("must be finite, got {}", study.amplitude),
        });
    }
    let start_sample = (study.start_time / ts - 1e-9).ceil() as usize;
    let step: Vec<f64> = (0..len)
        .map(|t| {
            if t >= start_sample {
                study.amplitude
            } else {
                0.0
            }
        })
        .collect();
    let mut plant = SimulatedPlant::new(actual, y_d)?.with_disturbances(|k| {
        if k != study.trial {
            return Disturbances::none();
        }
        match study.location {
            DisturbanceLocation::Output => Disturbances {
                output: Some(step.clone()),
                ..Disturbances::none()
            },
            DisturbanceLocation::Input => Disturbances {
                input: Some(step.clone()),
                ..Disturbances::none()
            },
        }
    });
    let mut records = Vec::new();
    let keep = study.trial..=study.trial + 2;
    let mut obs = |s: &TrialStats, r: &TrialRecord| {
        if keep.contains(&s.trial) {
            records.push((s.trial, r.clone()));
        }
    };
    let u0 = exp.u0.clone().unwrap_or_else(|| vec![0.0; analysis.n]);
    let sol = run_ilc(&learner, &mut plant, u0, exp.trials, &mut obs)?;
    Ok(StepResult {
        stats: sol.stats,
        records,
        start_sample,
    })
}

/// How `Lambda` is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UncertaintyStructure {
    /// Diagonal: a time-varying memoryless gain error.
    Diagonal,
    /// Causal lower-triangular Toeplitz: a random stable LTI filter.
    Causal,
}

/// A drawn uncertainty factor `Lambda`.
#[derive(Debug, Clone, PartialEq)]
pub enum Lambda {
    /// `diag(l)`.
    Diagonal(Vec<f64>),
    /// Lower-triangular Toeplitz of the impulse response `h_0..h_{N-1}`.
    Toeplitz(LowerToeplitz),
}

impl Lambda {
    /// `Lambda u`.
    pub fn apply(&self, u: &[f64]) -> Vec<f64> {
        match self {
            Lambda::Diagonal(l) => u.iter().zip(l).map(|(a, b)| a * b).collect(),
            Lambda::Toeplitz(t) => t.apply(u),
        }
    }

    /// The dense `N x N` matrix.
    pub fn dense(&self) -> Mat<f64> {
        match self {
            Lambda::Diagonal(l) => {
                Mat::from_fn(l.len(), l.len(), |i, j| if i == j { l[i] } else { 0.0 })
            }
            Lambda::Toeplitz(t) => t.dense(),
        }
    }

    /// Spectral norm.
    pub fn norm(&self) -> Result<f64> {
        match self {
            Lambda::Diagonal(l) => Ok(l.iter().fold(0.0, |m, v| m.max(v.abs()))),
            Lambda::Toeplitz(t) => t.spectral_norm(),
        }
    }
}

/// Draws `Lambda` of size `n` with spectral norm `norm` (see the module docs).
pub fn draw_lambda(
    structure: UncertaintyStructure,
    n: usize,
    norm: f64,
    seed: u64,
    stream: u64,
) -> Result<Lambda> {
    if !(norm.is_finite() && (0.0..=1.0).contains(&norm)) {
        return Err(Error::InvalidParameter {
            name: "uncertainty norm ||Lambda||",
            reason: format!("must lie in [0, 1] (Section 4.3), got {norm}"),
        });
    }
    let mut r = rng(seed, stream);
    let unit = Uniform::new_inclusive(-1.0, 1.0).expect("valid range");
    let raw = match structure {
        UncertaintyStructure::Diagonal => {
            Lambda::Diagonal((0..n).map(|_| unit.sample(&mut r)).collect())
        }
        UncertaintyStructure::Causal => {
            let radius = 0.5 + 0.45 * (unit.sample(&mut r) + 1.0) / 2.0;
            let angle = std::f64::consts::PI * (unit.sample(&mut r) + 1.0) / 2.0;
            let (b0, b1) = (unit.sample(&mut r), unit.sample(&mut r));
            let (a1, a2) = (2.0 * radius * angle.cos(), -radius * radius);
            // h = impulse response of (b0 + b1 z^-1) / (1 - a1 z^-1 - a2 z^-2).
            let mut h = vec![0.0; n];
            for t in 0..n {
                let x = if t == 0 {
                    b0
                } else if t == 1 {
                    b1
                } else {
                    0.0
                };
                let y1 = if t >= 1 { h[t - 1] } else { 0.0 };
                let y2 = if t >= 2 { h[t - 2] } else { 0.0 };
                h[t] = x + a1 * y1 + a2 * y2;
            }
            Lambda::Toeplitz(LowerToeplitz::new(h))
        }
    };
    let raw_norm = raw.norm()?;
    if raw_norm == 0.0 || norm == 0.0 {
        return Ok(match raw {
            Lambda::Diagonal(l) => Lambda::Diagonal(vec![0.0; l.len()]),
            Lambda::Toeplitz(t) => Lambda::Toeplitz(LowerToeplitz::new(vec![0.0; t.n()])),
        });
    }
    let k = norm / raw_norm;
    Ok(match raw {
        Lambda::Diagonal(l) => Lambda::Diagonal(l.iter().map(|v| v * k).collect()),
        Lambda::Toeplitz(t) => Lambda::Toeplitz(LowerToeplitz::new(
            t.first_column().iter().map(|v| v * k).collect(),
        )),
    })
}

/// The actual system `G_d (I + w Lambda)` of (4.25) as a trial plant.
pub struct UncertainPlant {
    loop_: ClosedLoop,
    y_d: Vec<f64>,
    w: f64,
    lambda: Lambda,
}

impl UncertainPlant {
    /// The nominal `loop_` tracking `y_d`, with input-multiplicative uncertainty `w Lambda`.
    pub fn new(loop_: ClosedLoop, y_d: Vec<f64>, w: f64, lambda: Lambda) -> Self {
        Self {
            loop_,
            y_d,
            w,
            lambda,
        }
    }
}

impl TrialPlant for UncertainPlant {
    fn n(&self) -> usize {
        self.y_d.len() - 1
    }

    fn run_trial(&mut self, _trial: usize, u_ff: &[f64]) -> Result<TrialRecord> {
        let perturbation = self.lambda.apply(u_ff);
        let perturbed: Vec<f64> = u_ff
            .iter()
            .zip(&perturbation)
            .map(|(u, p)| u + self.w * p)
            .collect();
        let mut rec = self
            .loop_
            .simulate(&self.y_d, &perturbed, &Disturbances::none())?;
        for t in 0..rec.len() {
            rec.u_ff[t] = u_ff[t.min(u_ff.len() - 1)];
            rec.u[t] = rec.u_ff[t] + rec.u_fb[t];
        }
        Ok(rec)
    }
}

/// Model-uncertainty study (Fig. 9).
#[derive(Debug, Clone, PartialEq)]
pub struct UncertaintyStudy {
    /// `||Lambda||` (the paper: 0.67).
    pub lambda_norm: f64,
    /// `||W||`, with `W = w I` (the paper: 0.53).
    pub w_norm: f64,
    /// Structure of `Lambda`.
    pub structure: UncertaintyStructure,
    /// Base seed.
    pub seed: u64,
    /// Values `r` of `R = r I` to run (the paper shows several).
    pub r_values: Vec<f64>,
    /// Monte Carlo runs (draws of `Lambda`); run 0's draw is the one the
    /// conditions (4.26) and (4.28) are reported for.
    pub runs: usize,
}

/// The robust-convergence quantities for one `R`.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustConditions {
    /// `||L_u - L_e G_Lambda||_2` (4.26), for run 0's `Lambda`.
    pub c426: f64,
    /// `||(G_d^T Q G_d + S)^{-1} G_d^T Q G_d W||_2` (4.28); `None` when
    /// `G_d^T Q G_d + S` is singular.
    pub c428: Option<f64>,
}

/// Outcome for one `R`.
#[derive(Debug, Clone, PartialEq)]
pub struct UncertaintyRun {
    /// The `r` of `R = r I`.
    pub r: f64,
    /// RMSE per trial, one series per run.
    pub rmse: Vec<Vec<f64>>,
    /// Conditions for run 0's draw.
    pub conditions: RobustConditions,
    /// Nominal beta (4.27) for this R.
    pub beta: f64,
}

/// `||L_u - L_e G_Lambda||_2 = ||M^{-1} (R - G_d^T Q G_d Delta)||_2` with
/// `Delta = w Lambda` ((4.29), first line), and (4.28).
pub fn robust_conditions(
    learner: &DenseNoilc,
    w: f64,
    lambda: &Lambda,
) -> Result<RobustConditions> {
    let n = learner.n();
    let weights = learner.weights();
    let gtqg = learner.gtqg();
    let gtqg_delta = match lambda {
        Lambda::Diagonal(l) => Mat::from_fn(n, n, |i, j| gtqg[(i, j)] * w * l[j]),
        Lambda::Toeplitz(t) => &gtqg * (t.dense() * faer::Scale(w)),
    };
    let mut x = weights.r.to_dense(n) - gtqg_delta;
    learner.solve_in_place(x.as_mut());
    let c426 = x
        .singular_values()
        .map_err(|_| Error::Numerical("SVD for (4.26) did not converge"))?[0];
    let a = &gtqg + weights.s.to_dense(n);
    let c428 = match a.llt(Side::Lower) {
        Ok(llt) => {
            let mut y = gtqg.clone() * faer::Scale(w);
            llt.solve_in_place(y.as_mut());
            Some(
                y.singular_values()
                    .map_err(|_| Error::Numerical("SVD for (4.28) did not converge"))?[0],
            )
        }
        Err(_) => None,
    };
    Ok(RobustConditions { c426, c428 })
}

/// Runs the uncertain plant for every `R` and every draw of `Lambda`.
pub fn run_uncertainty(
    exp: &Experiment,
    study: &UncertaintyStudy,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<UncertaintyRun>> {
    check_runs(study.runs)?;
    if !(study.w_norm.is_finite() && study.w_norm >= 0.0) {
        return Err(Error::InvalidParameter {
            name: "uncertainty weight ||W||",
            reason: format!("must be finite and >= 0, got {}", study.w_norm),
        });
    }
    if study.r_values.is_empty() {
        return Err(Error::InvalidParameter {
            name: "r_values",
            reason: "give at least one R".into(),
        });
    }
    let ts = exp.nominal.ts();
    let y_d = exp.reference.sample(ts)?;
    let nominal = ClosedLoop::new(exp.nominal.clone(), exp.pid)?;
    nominal.require_stable()?;
    let lifted = LiftedSystem::from_loop(&nominal, &y_d)?;
    let n = lifted.n();
    let lambdas: Vec<Lambda> = (0..study.runs)
        .into_par_iter()
        .map(|run| {
            draw_lambda(
                study.structure,
                n,
                study.lambda_norm,
                study.seed,
                run as u64,
            )
        })
        .collect::<Result<_>>()?;
    let u0 = exp.u0.clone().unwrap_or_else(|| vec![0.0; n]);
    let actual = ClosedLoop::new(exp.nominal.clone(), exp.pid)?;
    study
        .r_values
        .par_iter()
        .map(|&r| {
            let weights = NoilcWeights {
                r: Weight::Scalar(r),
                ..exp.weights.clone()
            };
            let learner = DenseNoilc::new(lifted.clone(), weights)?;
            let conditions = robust_conditions(&learner, study.w_norm, &lambdas[0])?;
            let rmse = lambdas
                .par_iter()
                .map(|lambda| {
                    let mut plant = UncertainPlant::new(
                        actual.clone(),
                        y_d.clone(),
                        study.w_norm,
                        lambda.clone(),
                    );
                    let sol = run_ilc(&learner, &mut plant, u0.clone(), exp.trials, &mut ())?;
                    progress();
                    Ok(sol.rmse())
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(UncertaintyRun {
                r,
                rmse,
                conditions,
                beta: learner.beta()?,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::{paper_experiment, run_experiment};
    use approx::assert_relative_eq;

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
        let lambda = draw_lambda(UncertaintyStructure::Causal, n, 0.67, 5, 0).unwrap();
        let w = 0.53;
        let got = robust_conditions(&learner, w, &lambda).unwrap();
        let g = learner.lifted().dense();
        let gtqg = g.transpose() * &g;
        let mut lu = &gtqg + Weight::Scalar(0.1).to_dense(n);
        learner.solve_in_place(lu.as_mut());
        let mut le = g.transpose().to_owned();
        learner.solve_in_place(le.as_mut());
        let g_lambda = &g * (Mat::<f64>::identity(n, n) + lambda.dense() * faer::Scale(w));
        let direct = (&lu - &le * &g_lambda).singular_values().unwrap()[0];
        assert_relative_eq!(got.c426, direct, max_relative = 1e-9);
        // (4.28) with S = 0.01 I: eigenvalues of (A + sI)^{-1} A W are w lambda / (lambda + s).
        let ev = gtqg.self_adjoint_eigenvalues(Side::Lower).unwrap();
        let lmax = ev[ev.len() - 1];
        assert_relative_eq!(
            got.c428.unwrap(),
            w * lmax / (lmax + 0.01),
            max_relative = 1e-9
        );
    }

    #[test]
    fn zero_uncertainty_reproduces_the_core_run_exactly() {
        let mut exp = paper_experiment();
        exp.trials = 4;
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
        assert_eq!(res[0].rmse[0], core.solution.rmse());
        assert_eq!(res[0].rmse[1], core.solution.rmse());
    }

    #[test]
    fn monte_carlo_is_deterministic_for_any_thread_count() {
        let mut exp = paper_experiment();
        exp.trials = 3;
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
        let exp = paper_experiment();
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
            "invalid step start time: must lie inside the trial [0, 10] s, got 12"
        );
    }
}

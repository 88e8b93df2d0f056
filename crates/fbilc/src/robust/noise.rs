//! Measurement noise on every trial (Fig. 7).

use super::{check_runs, rng, Band};
use crate::error::{Error, Result};
use crate::experiment::{run_task, CheckedExperiment, ReferenceFeedforward, TaskOutcome};
use crate::fit::{learned_pid_literal_on, LearnedPid};
use crate::ilc::{run_ilc, IlcSolution, NoilcLearner, SimulatedPlant};
use crate::plant::Disturbances;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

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

/// The generator stream of trial `trial` of Monte Carlo run `run`.
pub(crate) fn noise_stream(run: usize, trial: usize) -> u64 {
    ((run as u64) << 32) | trial as u64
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

impl NoiseStudy {
    /// Checks the settings: `std` finite and `>= 0`, `1 <= runs <= MAX_RUNS`.
    pub fn check(self) -> Result<Self> {
        if !(self.std.is_finite() && self.std >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "std",
                reason: format!("must be finite and >= 0, got {}", self.std),
            });
        }
        check_runs(self.runs)?;
        Ok(self)
    }
}

/// Outcome of [`run_noise`].
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseResult {
    /// RMSE of the measured error per trial, one series per run.
    pub rmse: Vec<Vec<f64>>,
    /// RMSE of the true (noise-free) error per trial, one series per run.
    pub rmse_true: Vec<Vec<f64>>,
    /// Mean, min and max of `rmse` per trial.
    pub band: Band,
    /// Mean, min and max of `rmse_true` per trial.
    pub band_true: Band,
    /// Learning run 0 in full.
    pub run0: IlcSolution,
    /// Algorithm 2 on run 0's noisy last trial.
    pub learned: std::result::Result<LearnedPid, Error>,
    /// The initial PID on the known task, with noise (stream of run 0, trial `kappa + 1`).
    pub initial_pid: TaskOutcome,
    /// The learned PID on the known task with the same noise, when the fit succeeded.
    pub learned_pid: Option<TaskOutcome>,
}

/// The actual loop with the measurement noise of Monte Carlo run `run`
/// (stream `(run << 32) | k` in trial `k`), as [`run_noise`] draws it.
struct NoisyPlant {
    loop_: crate::plant::ClosedLoop,
    y_d: Vec<f64>,
    std: f64,
    seed: u64,
    run: usize,
}

impl crate::ilc::TrialPlant for NoisyPlant {
    fn n(&self) -> usize {
        self.y_d.len() - 1
    }

    fn run_trial(&mut self, trial: usize, u_ff: &[f64]) -> Result<crate::plant::TrialRecord> {
        let noise = gaussian_noise(
            self.std,
            self.y_d.len(),
            self.seed,
            noise_stream(self.run, trial),
        )?;
        let dist = Disturbances {
            noise: Some(noise),
            ..Disturbances::none()
        };
        self.loop_.simulate(&self.y_d, u_ff, &dist)
    }
}

/// Runs the learning experiment with Gaussian measurement noise on every trial.
pub fn run_noise(
    exp: &CheckedExperiment,
    study: &NoiseStudy,
    progress: &(dyn Fn() + Sync),
) -> Result<NoiseResult> {
    let study = &study.check()?;
    let learner = exp.learner()?;
    let actual = exp.actual_loop();
    let y_d = exp.y_d().to_vec();
    let len = y_d.len();
    let u0 = exp.u0().to_vec();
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
    let per_run = |s: &IlcSolution| -> (Vec<f64>, Vec<f64>) {
        (s.rmse(), s.stats.iter().map(|t| t.rmse_true).collect())
    };
    // Run 0 is kept whole; with the dense learner the others advance in
    // lockstep with batched updates (super::run_batched).
    let (run0, mut rest) = match (&learner, study.runs > 1) {
        (NoilcLearner::Dense(d), true) => {
            let (run0, rest) = rayon::join(
                || one(0),
                || {
                    let plants = (1..study.runs)
                        .map(|run| NoisyPlant {
                            loop_: actual.clone(),
                            y_d: y_d.clone(),
                            std: study.std,
                            seed: study.seed,
                            run,
                        })
                        .collect();
                    super::run_batched(d, &d.lifted().dense(), plants, &u0, exp.trials)
                },
            );
            let rest = rest?;
            rest.iter().for_each(|_| progress());
            (run0?, rest)
        }
        _ => {
            let mut sols: Vec<IlcSolution> = (0..study.runs)
                .into_par_iter()
                .map(one)
                .collect::<Result<_>>()?;
            if sols.is_empty() {
                return Err(Error::Numerical("no Monte Carlo run was computed"));
            }
            let rest = sols.iter().skip(1).map(per_run).collect();
            (sols.swap_remove(0), rest)
        }
    };
    rest.insert(0, per_run(&run0));
    let (rmse, rmse_true): (Vec<Vec<f64>>, Vec<Vec<f64>>) = rest.into_iter().unzip();
    let band = Band::of(&rmse)?;
    let band_true = Band::of(&rmse_true)?;
    let learned = learned_pid_literal_on(exp.actual_loop(), &run0.last);
    let task_noise = Disturbances {
        noise: Some(gaussian_noise(
            study.std,
            len,
            study.seed,
            noise_stream(0, exp.trials + 1),
        )?),
        ..Disturbances::none()
    };
    let none = ReferenceFeedforward::None;
    let initial_pid = run_task(actual, &none, &y_d, None, &task_noise)?;
    let learned_pid = match &learned {
        Ok(l) => Some(run_task(
            &actual.with_gains(l.fit.gains)?,
            &none,
            &y_d,
            None,
            &task_noise,
        )?),
        Err(_) => None,
    };
    Ok(NoiseResult {
        rmse,
        rmse_true,
        band,
        band_true,
        run0,
        learned,
        initial_pid,
        learned_pid,
    })
}

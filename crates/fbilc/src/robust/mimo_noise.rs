//! Sensor noise on several axes: the learning run of a MIMO experiment
//! repeated with seeded Gaussian measurement noise on every output of every
//! trial (the one-axis study of Fig. 7, [`crate::robust::run_noise`], per
//! output). It runs after [`MimoExperiment::run`], on the same loop and
//! learner.
//!
//! In trial `k` of run `r` output `i` is measured as `y_i(t) + sigma_i z`,
//! `z` standard normal from the ChaCha8 stream `(r << 32) | k` of `seed`
//! (one draw per output per sample, time-major): the same numbers on every
//! machine and thread count, and run `r` is the same whatever the number of
//! runs. The PIDs act on the measured outputs, the learner learns from the
//! measured error and the never-worse safeguard judges it with its noise
//! term ([`crate::ilc::mimo::safeguard`]); the true error `y_d - y` is kept
//! beside it. Noise of standard deviation zero is the nominal run exactly.

use super::noise::{gaussian_noise, noise_stream};
use super::Band;
use crate::error::{Error, Result};
use crate::experiment::mimo::{LearningRun, MimoExperiment};
use crate::ilc::mimo::{DecentralisedLoop, Signals};
use rayon::prelude::*;

/// Gaussian measurement noise on every output of every trial.
#[derive(Debug, Clone, PartialEq)]
pub struct MimoNoiseStudy {
    /// Standard deviation per output.
    pub std: Vec<f64>,
    /// Seed of the generator (ChaCha8).
    pub seed: u64,
    /// Monte Carlo runs (each a whole learning run).
    pub runs: usize,
}

impl MimoNoiseStudy {
    /// Errors unless there is one standard deviation per output, each
    /// finite and `>= 0`, and `1 <= runs <= MAX_RUNS`.
    pub fn check(&self, outputs: usize) -> Result<()> {
        if self.std.len() != outputs {
            return Err(Error::InvalidParameter {
                name: "noise std",
                reason: format!(
                    "{} values for the plant's {outputs} outputs",
                    self.std.len()
                ),
            });
        }
        if let Some(i) = self.std.iter().position(|s| !(s.is_finite() && *s >= 0.0)) {
            return Err(Error::InvalidParameter {
                name: "noise std",
                reason: format!("output {i}: must be finite and >= 0, got {}", self.std[i]),
            });
        }
        super::check_runs(self.runs)
    }

    /// `y_d` as the loop sees it in trial `trial` of run `run`: the
    /// controller acts on `y_d - (y + n) = (y_d - n) - y`.
    pub fn measured_reference(&self, y_d: &Signals, run: usize, trial: usize) -> Result<Signals> {
        let p = self.std.len();
        let z = gaussian_noise(1.0, y_d.len() * p, self.seed, noise_stream(run, trial))?;
        Ok(y_d
            .iter()
            .zip(z.chunks(p))
            .map(|(row, z)| {
                row.iter()
                    .zip(z)
                    .zip(&self.std)
                    .map(|((r, z), s)| r - s * z)
                    .collect()
            })
            .collect())
    }
}

/// What [`MimoExperiment::noise_study`] measured.
#[derive(Debug, Clone, PartialEq)]
pub struct MimoNoiseResult {
    /// The study.
    pub study: MimoNoiseStudy,
    /// RMSE of the measured error per trial, one series per run.
    pub rmse: Vec<Vec<f64>>,
    /// RMSE of the true error `y_d - y` per trial, one series per run.
    pub rmse_true: Vec<Vec<f64>>,
    /// Mean, min and max of `rmse` per trial.
    pub band: Band,
    /// Mean, min and max of `rmse_true` per trial.
    pub band_true: Band,
    /// The true RMSE of the last trial per output, mean over the runs.
    pub last_true_by_output: Vec<f64>,
    /// The safeguard's returns to its best trial, per run.
    pub returns: Vec<usize>,
    /// Run 0's noise estimate per output (the safeguard's, the smallest
    /// over its trials; none with the safeguard off).
    pub noise_estimate: Option<Vec<f64>>,
}

/// One run's record, without its signals (a study of many long runs holds
/// only these).
struct RunSummary {
    rmse: Vec<f64>,
    rmse_true: Vec<f64>,
    last_true: Vec<f64>,
    returns: usize,
    noise: Option<Vec<f64>>,
}

impl From<LearningRun> for RunSummary {
    fn from(r: LearningRun) -> Self {
        let last_true = r
            .true_errors
            .last()
            .map_or_else(Vec::new, |t| t.rmse_by_output.clone());
        Self {
            rmse: r.trials.iter().map(|t| t.rmse).collect(),
            rmse_true: r.true_errors.iter().map(|t| t.rmse).collect(),
            last_true,
            returns: r.guard.reverts,
            noise: r.guard.noise,
        }
    }
}

/// The learning run of `e` repeated `study.runs` times with measurement
/// noise (module docs), the runs in parallel: on `e`'s actual plant (its
/// model without one) under its controller, with the learner
/// [`MimoExperiment::run`] uses.
pub fn run_mimo_noise(e: &MimoExperiment, study: &MimoNoiseStudy) -> Result<MimoNoiseResult> {
    study.check(e.model.outputs())?;
    let built = e.learner(false)?;
    let lp = match &e.actual {
        Some(a) => DecentralisedLoop::with_controller(a, e.controller.clone())?,
        None => built.model_loop.clone(),
    };
    let learner = built.learner.as_ref();
    let runs: Vec<RunSummary> = (0..study.runs)
        .into_par_iter()
        .map(|r| {
            let seen = |k: usize| study.measured_reference(&e.reference, r, k);
            e.learning_run(learner, &lp, Some(&seen))
                .map(RunSummary::from)
        })
        .collect::<Result<_>>()?;
    let rmse: Vec<Vec<f64>> = runs.iter().map(|r| r.rmse.clone()).collect();
    let rmse_true: Vec<Vec<f64>> = runs.iter().map(|r| r.rmse_true.clone()).collect();
    let p = e.model.outputs();
    let last_true_by_output = (0..p)
        .map(|i| runs.iter().map(|r| r.last_true[i]).sum::<f64>() / runs.len() as f64)
        .collect();
    Ok(MimoNoiseResult {
        band: Band::of(&rmse)?,
        band_true: Band::of(&rmse_true)?,
        rmse,
        rmse_true,
        last_true_by_output,
        returns: runs.iter().map(|r| r.returns).collect(),
        noise_estimate: if e.safeguard {
            runs[0].noise.clone()
        } else {
            None
        },
        study: study.clone(),
    })
}

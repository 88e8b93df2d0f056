//! A step disturbance during one trial (Fig. 8).

use crate::error::{Error, Result};
use crate::experiment::CheckedExperiment;
use crate::ilc::{run_ilc, SimulatedPlant, TrialStats};
use crate::plant::{Disturbances, TrialRecord};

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

impl StepStudy {
    /// Checks the settings against the experiment: the step starts inside
    /// its trial (`[0, duration]` s), in one of its trials `0..=trials`, with a
    /// finite height.
    pub fn check(self, exp: &CheckedExperiment) -> Result<Self> {
        let (duration, trials) = (exp.reference.duration(), exp.trials);
        if !(self.start_time.is_finite() && self.start_time >= 0.0 && self.start_time <= duration) {
            return Err(Error::InvalidParameter {
                name: "start_time",
                reason: format!(
                    "must lie inside the trial [0, {duration}] s, got {}",
                    self.start_time
                ),
            });
        }
        if self.trial > trials {
            return Err(Error::InvalidParameter {
                name: "trial",
                reason: format!("the run has trials 0..={trials}, got {}", self.trial),
            });
        }
        if !self.amplitude.is_finite() || self.amplitude.abs() > crate::error::MAX_MAGNITUDE {
            return Err(Error::InvalidParameter {
                name: "amplitude",
                reason: format!(
                    "must be finite and at most 1e150 in magnitude, got {}",
                    self.amplitude
                ),
            });
        }
        Ok(self)
    }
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
pub fn run_step(exp: &CheckedExperiment, study: &StepStudy) -> Result<StepResult> {
    let study = &study.check(exp)?;
    let learner = exp.learner()?;
    let ts = exp.ts();
    let y_d = exp.y_d().to_vec();
    let len = y_d.len();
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
    let mut plant = SimulatedPlant::new(exp.actual_loop().clone(), y_d)?.with_disturbances(|k| {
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
    let sol = run_ilc(
        &learner,
        &mut plant,
        exp.u0().to_vec(),
        exp.trials,
        &mut obs,
    )?;
    Ok(StepResult {
        stats: sol.stats,
        records,
        start_sample,
    })
}

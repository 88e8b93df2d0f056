//! Task evaluation: a controller run on a reference without learning
//! (3.21), with or without a reference feedforward, what relearning on the
//! task itself reaches, and where the learned 2-DOF controller transfers
//! worse than its PID alone.

use super::id::ControllerId;
use super::learner::LearnerOptions;
use super::settings::CheckedExperiment;
use super::warning::Warning;
use crate::error::{Error, Result};
use crate::fit::feedforward::LearnedFeedforward;
use crate::ilc::{run_ilc, Backend, SimulatedPlant};
use crate::plant::{rms, ClosedLoop, Disturbances, TrialRecord};

/// One controller run on one task.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskOutcome {
    /// The simulated run (truncated if it diverged).
    pub record: TrialRecord,
    /// Largest closed-loop pole modulus of this controller on the plant.
    pub max_pole_radius: f64,
    /// True if the loop is unstable or the output left its bound.
    pub diverged: bool,
    /// RMSE over the whole run; `None` when diverged.
    pub rmse: Option<f64>,
    /// RMSE over the new part (samples from `new_from`); `None` when diverged
    /// or when the task has a single segment.
    pub rmse_new: Option<f64>,
}

/// The feedforward a controller puts on the reference (none for a 1-DOF PID).
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceFeedforward {
    /// `u_ff = 0` (3.21).
    None,
    /// The learned `F` ([`crate::fit::feedforward`]).
    Learned(LearnedFeedforward),
    /// DL-IFT's `f_v ∇/Ts + f_a ∇²/Ts²` ([`crate::baselines::dl_ift_feedforward`]).
    DlIft([f64; 2]),
}

impl ReferenceFeedforward {
    /// `u_ff(0..N−1)` for the reference `y_d(0..N)`.
    pub fn apply(&self, y_d: &[f64], ts: f64) -> Result<Vec<f64>> {
        let n = y_d.len().saturating_sub(1);
        match self {
            ReferenceFeedforward::None => Ok(vec![0.0; n]),
            ReferenceFeedforward::Learned(f) => f.apply(y_d),
            ReferenceFeedforward::DlIft(ff) => {
                Ok(crate::baselines::dl_ift_feedforward(*ff, ts, y_d))
            }
        }
    }
}

/// Runs the loop `cl` (plant, drive and PID) tracking `y_d(0..N)` with the
/// reference feedforward `feedforward` (`u = F(y_d) + C (y_d − y)`;
/// [`ReferenceFeedforward::None`] is (3.21)).
///
/// `new_from` is the first sample of the task's new part, if any; `dist`
/// may add noise or disturbances (RMSEs are of the measured error). An
/// unstable loop is reported as diverged (its RMSE would grow without bound
/// with the run length) even when the run stayed inside the bound.
pub fn run_task(
    cl: &ClosedLoop,
    feedforward: &ReferenceFeedforward,
    y_d: &[f64],
    new_from: Option<usize>,
    dist: &Disturbances,
) -> Result<TaskOutcome> {
    let max_pole_radius = cl.max_pole_radius()?;
    let u_ff = feedforward.apply(y_d, cl.ts())?;
    let record = cl.simulate(y_d, &u_ff, dist)?;
    let diverged = max_pole_radius >= 1.0 || record.diverged_at.is_some();
    let rmse = (!diverged).then(|| record.rmse());
    let rmse_new = match new_from {
        Some(s) if !diverged && s > 0 && s < record.len() => Some(rms(&record.e[s..])),
        _ => None,
    };
    Ok(TaskOutcome {
        record,
        max_pole_radius,
        diverged,
        rmse,
        rmse_new,
    })
}

/// What relearning on a task itself reaches: NOILC run on the task's own
/// reference for the experiment's number of trials, from `u_ff = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Relearned {
    /// RMSE of the last trial.
    pub rmse: f64,
    /// RMSE of the last trial over the new part.
    pub rmse_new: Option<f64>,
    /// RMSE per trial.
    pub rmse_per_trial: Vec<f64>,
}

/// One task with every controller's outcome, in a fixed order.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskResult {
    /// Task name.
    pub name: String,
    /// First sample of the new part, for varying tasks.
    pub new_from: Option<usize>,
    /// `(controller, outcome)`: the initial PID, then the literal fit when
    /// it succeeded, then the constrained fits, the model-based reference and
    /// the baselines when asked for (as in
    /// [`crate::experiment::ExperimentResult::controllers`]).
    pub controllers: Vec<(ControllerId, TaskOutcome)>,
    /// NOILC relearned on this task, when asked for (every task whose
    /// reference differs from the known one), or why it could not run.
    pub relearned: Option<std::result::Result<Relearned, Error>>,
}

/// NOILC on a task's own reference, from `u_ff = 0`, for `exp.trials` trials
/// with the experiment's loop and weights.
pub(crate) fn relearn(
    exp: &CheckedExperiment,
    y_d: &[f64],
    new_from: Option<usize>,
) -> Result<Relearned> {
    // What relearning would reach, not the paper's lifted form: the
    // linear-time backend when the weights allow (equal to the dense update
    // to 1e-9, crate::ilc::riccati), so a long task costs O(N n^2) per trial.
    let learner = exp.learner_with(LearnerOptions {
        y_d: Some(y_d),
        backend: Some(Backend::Auto),
        ..LearnerOptions::default()
    })?;
    let mut plant = SimulatedPlant::new(exp.actual_loop().clone(), y_d.to_vec())?;
    let sol = run_ilc(
        &learner,
        &mut plant,
        vec![0.0; y_d.len() - 1],
        exp.trials,
        &mut (),
    )?;
    let rmse_new = new_from
        .filter(|s| *s > 0 && *s < sol.last.len())
        .map(|s| rms(&sol.last.e[s..]));
    Ok(Relearned {
        rmse: sol.last.rmse(),
        rmse_new,
        rmse_per_trial: sol.rmse(),
    })
}

/// A warning for every task on which the 2-DOF controller is worse than its
/// PID alone (whole run, or the new part where there is one).
pub(crate) fn transfer_warnings(tasks: &[TaskResult], pid: ControllerId) -> Vec<Warning> {
    let mut w = Vec::new();
    for t in tasks {
        let find = |id: ControllerId| t.controllers.iter().find(|(i, _)| *i == id).map(|(_, o)| o);
        let (Some(two), Some(alone)) = (find(ControllerId::Learned2Dof), find(pid)) else {
            continue;
        };
        let pick = |o: &TaskOutcome| o.rmse_new.or(o.rmse);
        match (pick(two), pick(alone)) {
            (None, Some(_)) => w.push(Warning::TaskTwoDofDiverges {
                task: t.name.clone(),
            }),
            (Some(a), Some(b)) if a > b => w.push(Warning::TaskTwoDofWorse {
                task: t.name.clone(),
                rmse: a,
                pid_rmse: b,
            }),
            _ => {}
        }
    }
    w
}

//! Experiments: the Section 5.2 pipeline in one call and the policies
//! around it.
//!
//! - [`settings`]: [`Experiment`] and its one check into a
//!   [`CheckedExperiment`]; [`learner`]: the one learner factory every
//!   study uses ([`CheckedExperiment::learner_with`]).
//! - [`run`]: [`run_experiment`] — analyse the initial loop, learn for
//!   `kappa` trials (Algorithm 1), fit the learned PIDs (Algorithm 2), run
//!   the baselines, run every controller on every task (3.21).
//! - [`analysis`]: the initial loop and the lifted problem, and any
//!   controller's loop; [`tasks`]: task evaluation and relearning.
//! - [`recommend`]: which learned PID to deploy; [`learned`]: the fits of a
//!   learned trial, the learned feedforward and the 2-DOF controller.
//! - [`budget`]: the one memory estimate of a whole run, checked against
//!   the budget before anything is allocated.
//! - [`id`]: controller identities; [`warning`]: typed warnings.
//! - [`paper`]: the paper's experiment.
//!
//! This is plain numerics: configs, files and plots belong to the faces.

pub mod analysis;
pub mod budget;
pub mod compare_laws;
pub mod export;
pub mod id;
pub mod learned;
pub mod learner;
pub mod mimo;
pub mod paper;
pub mod recommend;
pub mod run;
pub mod settings;
pub mod tasks;
#[cfg(test)]
mod tests;
pub mod warning;

pub use analysis::{analyse_loop, prepare, ControllerAnalysis, LoopAnalysis};
pub use budget::MemoryEstimate;
pub use compare_laws::LawComparison;
pub use export::{export_feedforward, ExportedFeedforward};
pub use id::ControllerId;
pub use learned::{
    fit_feedforward_on_loop, learn_pids, LearnedPids, LearnedTrial, LoopFeedforward, TwoDof,
};
pub use learner::LearnerOptions;
pub use paper::paper_experiment;
pub use recommend::{pid_warnings, FitWarnings, Recommendation};
pub use run::{run_experiment, ComparisonResult, ExperimentResult, GuardRun, LawRun};
pub use settings::{
    check_task_count, check_task_name, CheckedExperiment, ComparisonSettings, Experiment,
    FitSettings, LoopForm, Task, MAX_TASKS, TASK_NAME_MAX,
};
pub use tasks::{run_task, ReferenceFeedforward, Relearned, TaskOutcome, TaskResult};
pub use warning::{Gain, Topic, Warning};

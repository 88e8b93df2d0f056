//! Typed warnings: what the experiment's policies (the recommendation, the
//! learned 2-DOF controller, transfer to new tasks) and the fits found that
//! a user must know before deploying anything.
//!
//! A [`Warning`] is a kind with its data; [`std::fmt::Display`] gives the
//! text. Faces (the CLI, the report, the rig workflow, Python) select
//! warnings by kind ([`Warning::topic`], or by matching the variant), never
//! by their wording, and may reword a kind for their own users.

use super::id::ControllerId;
use crate::fit::feedforward::FeedforwardWarning;
use crate::Error;
use std::fmt;

/// What a warning is about, for faces that show only some of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// One learned (or the recommended) PID: stability, gains, margins, tracking.
    Pid,
    /// Which PID is recommended and why.
    Recommendation,
    /// The learned feedforward `F` and the 2-DOF controller built with it.
    Feedforward,
    /// The 2-DOF controller on a task other than the learned one.
    Transfer,
}

/// A gain of the PID (2.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gain {
    /// `Kp`.
    Kp,
    /// `Ki`.
    Ki,
    /// `Kd`.
    Kd,
}

impl Gain {
    /// `Kp`, `Ki` or `Kd`.
    pub fn name(self) -> &'static str {
        match self {
            Gain::Kp => "Kp",
            Gain::Ki => "Ki",
            Gain::Kd => "Kd",
        }
    }
}

/// One warning (see the module docs).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Warning {
    /// A PID closes an unstable loop on the model.
    Unstable {
        /// Which PID.
        controller: ControllerId,
        /// Its largest closed-loop pole modulus.
        radius: f64,
    },
    /// A PID has a negative gain.
    NegativeGain {
        /// Which PID.
        controller: ControllerId,
        /// Which gain.
        gain: Gain,
        /// Its value.
        value: f64,
    },
    /// A PID tracks the known task worse than the initial PID.
    WorseThanInitial {
        /// Which PID.
        controller: ControllerId,
        /// Its known-task RMSE.
        rmse: f64,
        /// The initial PID's.
        initial_rmse: f64,
    },
    /// A stable PID's gain margin is below the recommended minimum.
    LowGainMargin {
        /// Which PID.
        controller: ControllerId,
        /// Its gain margin.
        gain_margin: f64,
        /// The minimum.
        min: f64,
    },
    /// A stable PID's phase margin is below the recommended minimum.
    LowPhaseMargin {
        /// Which PID.
        controller: ControllerId,
        /// Its phase margin, degrees.
        phase_margin_deg: f64,
        /// The minimum, degrees.
        min_deg: f64,
    },
    /// A fit could not be computed.
    FitFailed {
        /// Which fit.
        controller: ControllerId,
        /// Why.
        error: Error,
    },
    /// A constrained fit found no PID meeting its constraints.
    Infeasible {
        /// Which fit.
        controller: ControllerId,
    },
    /// No constrained fit was asked for (`FitSettings::constrained` is
    /// `None`): the recommendation is the initial PID.
    NoConstrainedFit,
    /// No learned PID met the constraints: the recommendation is the
    /// initial PID.
    NoneFeasible,
    /// The best learned PID does not track the known task better than the
    /// initial PID, which is therefore recommended.
    BestNotBetter {
        /// The best learned PID.
        controller: ControllerId,
        /// Its known-task RMSE (`None`: diverged).
        rmse: Option<f64>,
        /// The initial PID's (`None`: diverged).
        initial_rmse: Option<f64>,
    },
    /// The paper's literal fit (3.17) is unstable; it is reported, not
    /// recommended.
    LiteralUnstable {
        /// Its largest closed-loop pole modulus.
        radius: f64,
    },
    /// No learned feedforward `F` could be fitted.
    NoFeedforward {
        /// Why.
        error: Error,
    },
    /// The fit of `F` itself warns.
    Feedforward(FeedforwardWarning),
    /// The 2-DOF controller tracks the known task worse than its PID alone.
    TwoDofWorse {
        /// The 2-DOF controller's RMSE.
        rmse: f64,
        /// The PID's alone.
        pid_rmse: f64,
    },
    /// The 2-DOF controller diverges on the known task through the model.
    TwoDofDiverges,
    /// On a task, the 2-DOF controller diverges while its PID alone does not.
    TaskTwoDofDiverges {
        /// The task.
        task: String,
    },
    /// On a task, the 2-DOF controller tracks worse than its PID alone.
    TaskTwoDofWorse {
        /// The task.
        task: String,
        /// The 2-DOF controller's RMSE (the new part where there is one).
        rmse: f64,
        /// The PID's alone.
        pid_rmse: f64,
    },
}

impl Warning {
    /// What the warning is about.
    pub fn topic(&self) -> Topic {
        match self {
            Warning::Unstable { .. }
            | Warning::NegativeGain { .. }
            | Warning::WorseThanInitial { .. }
            | Warning::LowGainMargin { .. }
            | Warning::LowPhaseMargin { .. }
            | Warning::FitFailed { .. }
            | Warning::Infeasible { .. }
            | Warning::LiteralUnstable { .. } => Topic::Pid,
            Warning::NoConstrainedFit | Warning::NoneFeasible | Warning::BestNotBetter { .. } => {
                Topic::Recommendation
            }
            Warning::NoFeedforward { .. }
            | Warning::Feedforward(_)
            | Warning::TwoDofWorse { .. }
            | Warning::TwoDofDiverges => Topic::Feedforward,
            Warning::TaskTwoDofDiverges { .. } | Warning::TaskTwoDofWorse { .. } => Topic::Transfer,
        }
    }

    /// A short stable name of the kind, e.g. `negative_gain` (for JSON).
    pub fn kind(&self) -> &'static str {
        match self {
            Warning::Unstable { .. } => "unstable",
            Warning::NegativeGain { .. } => "negative_gain",
            Warning::WorseThanInitial { .. } => "worse_than_initial",
            Warning::LowGainMargin { .. } => "low_gain_margin",
            Warning::LowPhaseMargin { .. } => "low_phase_margin",
            Warning::FitFailed { .. } => "fit_failed",
            Warning::Infeasible { .. } => "infeasible",
            Warning::NoConstrainedFit => "no_constrained_fit",
            Warning::NoneFeasible => "none_feasible",
            Warning::BestNotBetter { .. } => "best_not_better",
            Warning::LiteralUnstable { .. } => "literal_unstable",
            Warning::NoFeedforward { .. } => "no_feedforward",
            Warning::Feedforward(w) => w.kind(),
            Warning::TwoDofWorse { .. } => "two_dof_worse",
            Warning::TwoDofDiverges => "two_dof_diverges",
            Warning::TaskTwoDofDiverges { .. } => "task_two_dof_diverges",
            Warning::TaskTwoDofWorse { .. } => "task_two_dof_worse",
        }
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or("—".into(), |v| format!("{v:.4}"))
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Warning::Unstable { controller, radius } => write!(
                f,
                "{} is unstable on the model (largest pole |z| = {radius:.4}); do not deploy it",
                controller.label()
            ),
            Warning::NegativeGain {
                controller,
                gain,
                value,
            } => write!(
                f,
                "{} has a negative gain {} = {value:.4}",
                controller.label(),
                gain.name()
            ),
            Warning::WorseThanInitial {
                controller,
                rmse,
                initial_rmse,
            } => write!(
                f,
                "{} tracks the known task worse than the initial PID (RMSE {rmse:.4} vs {initial_rmse:.4})",
                controller.label()
            ),
            Warning::LowGainMargin {
                controller,
                gain_margin,
                min,
            } => write!(
                f,
                "{} has a gain margin of {gain_margin:.3}, below {min}",
                controller.label()
            ),
            Warning::LowPhaseMargin {
                controller,
                phase_margin_deg,
                min_deg,
            } => write!(
                f,
                "{} has a phase margin of {phase_margin_deg:.1} deg, below {min_deg} deg",
                controller.label()
            ),
            Warning::FitFailed { controller, error } => {
                write!(f, "{}: {error}", controller.label())
            }
            Warning::Infeasible { controller } => {
                write!(f, "{}: no PID met the constraints", controller.label())
            }
            Warning::NoConstrainedFit => write!(
                f,
                "no constrained fit was asked for (the fit settings have no constraints): the recommendation is the initial PID"
            ),
            Warning::NoneFeasible => write!(
                f,
                "no learned PID met the constraints: the recommendation is the initial PID"
            ),
            Warning::BestNotBetter {
                controller,
                rmse,
                initial_rmse,
            } => write!(
                f,
                "the best learned PID ({}) does not track the known task better than the initial PID (RMSE {} vs {}): the recommendation is the initial PID",
                controller.label(),
                opt(*rmse),
                opt(*initial_rmse)
            ),
            Warning::LiteralUnstable { radius } => write!(
                f,
                "the paper's literal fit (3.17) is unstable (largest pole |z| = {radius:.4}); it is reported, not recommended"
            ),
            Warning::NoFeedforward { error } => write!(f, "no learned feedforward F: {error}"),
            Warning::Feedforward(w) => write!(f, "{w}"),
            Warning::TwoDofWorse { rmse, pid_rmse } => write!(
                f,
                "the learned 2-DOF controller tracks the known task worse than its PID alone (RMSE {rmse:.4} vs {pid_rmse:.4}): deploy the PID without F"
            ),
            Warning::TwoDofDiverges => write!(
                f,
                "the learned 2-DOF controller diverges on the known task through the model: deploy the PID without F"
            ),
            Warning::TaskTwoDofDiverges { task } => write!(
                f,
                "task `{task}`: the learned 2-DOF controller diverges while its PID alone does not"
            ),
            Warning::TaskTwoDofWorse {
                task,
                rmse,
                pid_rmse,
            } => write!(
                f,
                "task `{task}`: the learned 2-DOF controller tracks worse than its PID alone (RMSE {rmse:.4} vs {pid_rmse:.4})"
            ),
        }
    }
}

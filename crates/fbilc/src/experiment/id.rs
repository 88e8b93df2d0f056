//! Which controller a result belongs to: one typed identity shared by the
//! summary, the figures, the report and the warnings, so no two places
//! spell a controller's name alike by hand.

use crate::fit::FitConstraints;

/// Which controller a result belongs to: one identity shared by the
/// summary, the figures and the report (no names spelled alike in two
/// places).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControllerId {
    /// The initial PID of the experiment.
    InitialPid,
    /// Algorithm 2's literal least-squares fit (3.17).
    LearnedLiteral,
    /// The stability-constrained fit under the experiment's main constraints.
    LearnedConstrained,
    /// The constrained fit under one of the comparison constraint sets.
    LearnedConstrainedVariant(FitConstraints),
    /// The model-based reference PID ([`crate::fit::best_tracking_pid`]).
    ModelBasedBest,
    /// Ziegler-Nichols from the ultimate gain.
    ZieglerNichols,
    /// Iterative feedback tuning's PID.
    Ift,
    /// DL-IFT's PID (without its feedforward).
    DlIft,
    /// DL-IFT's PID with its feedforward `f_v ∇ + f_a ∇²` on the reference.
    DlIftWithFeedforward,
    /// The recommended PID with the learned feedforward `F`
    /// ([`crate::fit::feedforward`]): the learned 2-DOF controller.
    Learned2Dof,
}

impl ControllerId {
    /// The key in `summary.json` and CSV headers, e.g. `learned_literal` or
    /// `learned_constrained_rho0.99`.
    pub fn key(&self) -> String {
        match self {
            ControllerId::InitialPid => "initial_pid".into(),
            ControllerId::LearnedLiteral => "learned_literal".into(),
            ControllerId::LearnedConstrained => "learned_constrained".into(),
            ControllerId::LearnedConstrainedVariant(c) => {
                format!("learned_constrained_{}", c.label())
            }
            ControllerId::ModelBasedBest => "model_based_best".into(),
            ControllerId::ZieglerNichols => "zn_pid".into(),
            ControllerId::Ift => "ift_pid".into(),
            ControllerId::DlIft => "dl_ift_pid".into(),
            ControllerId::DlIftWithFeedforward => "dl_ift_2dof".into(),
            ControllerId::Learned2Dof => "learned_2dof".into(),
        }
    }

    /// A name for people, e.g. `learned PID (literal fit 3.17)`.
    pub fn label(&self) -> String {
        match self {
            ControllerId::InitialPid => "initial PID".into(),
            ControllerId::LearnedLiteral => "learned PID (literal fit 3.17)".into(),
            ControllerId::LearnedConstrained => "learned PID (constrained fit)".into(),
            ControllerId::LearnedConstrainedVariant(c) => {
                format!("learned PID (constrained, {})", c.label())
            }
            ControllerId::ModelBasedBest => "model-based best PID (reference)".into(),
            ControllerId::ZieglerNichols => "Ziegler-Nichols PID".into(),
            ControllerId::Ift => "IFT PID".into(),
            ControllerId::DlIft => "DL-IFT PID (without its feedforward)".into(),
            ControllerId::DlIftWithFeedforward => "DL-IFT PID with its feedforward".into(),
            ControllerId::Learned2Dof => "learned 2-DOF (recommended PID + learned F)".into(),
        }
    }

    /// True for the Section 5.3 baselines.
    pub fn is_baseline(&self) -> bool {
        matches!(
            self,
            ControllerId::ZieglerNichols
                | ControllerId::Ift
                | ControllerId::DlIft
                | ControllerId::DlIftWithFeedforward
        )
    }
}

//! Fitting learned controllers to a learned trial: the literal least-squares
//! PID of Algorithm 2 (3.10)-(3.17), the same fit under stability and margin
//! constraints, and the learned reference feedforward `F` of the 2-DOF
//! controller. Pure fits: which one to deploy is the experiment's policy
//! ([`crate::experiment`]).

pub mod constrained;
pub mod decentralised;
pub mod feedforward;
pub mod literal;
pub mod mimo_feedforward;

pub use constrained::{
    best_tracking_pid, constrained_minimum, fit_pid_constrained, fit_pid_constrained_on,
    ConstrainedFit, ConstrainedPid, FitConstraints, FitOptions,
};
pub use literal::{
    analyse_fit, analyse_fit_on, fit_pid, fit_pid_on, information_matrix, learned_pid_literal,
    learned_pid_literal_on, LearnedPid, PidFit,
};

/// Why a loop learns no PID: its controller is not in a PID family
/// ([`crate::plant::PidFamily`]), or the loop is not sampled with the
/// learned signal at the plant input.
pub const FEEDFORWARD_ONLY: &str = "only the feedforward is learned on this loop: Algorithm 2 \
    fits a controller linear in three gains, u = C(theta) e, to the converged trial (the \
    paper's PID (2.5), or a filtered PID with the loop's own tf); a transfer-function or \
    state-space controller has no such gains, and with reference injection or a loop closed \
    in continuous time the converged input is not u_ff + C(theta) e of a sampled PID";

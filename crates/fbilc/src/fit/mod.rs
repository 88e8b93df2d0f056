//! Fitting learned controllers to a learned trial: the literal least-squares
//! PID of Algorithm 2 (3.10)-(3.17), the same fit under stability and margin
//! constraints, and the learned reference feedforward `F` of the 2-DOF
//! controller. Pure fits: which one to deploy is the experiment's policy
//! ([`crate::experiment`]).

pub mod constrained;
pub mod feedforward;
pub mod literal;

pub use constrained::{
    best_tracking_pid, constrained_minimum, fit_pid_constrained, ConstrainedFit, ConstrainedPid,
    FitConstraints, FitOptions,
};
pub use literal::{
    analyse_fit, fit_pid, information_matrix, learned_pid_literal, LearnedPid, PidFit,
};

//! # fbilc: feedback-based iterative learning control
//!
//! A discrete PID loop runs in real time; a norm-optimal ILC (NOILC) learns a
//! feedforward signal from trial to trial in the lifted (Toeplitz) framework;
//! once learning has converged a least-squares fit folds feedforward plus
//! feedback into one "learning-based" PID. Equation numbers such as (3.17) are
//! the article's; docs/theory.md states each of them.
//!
//! ## Tour
//! The modules are stages; each depends only on the ones above it
//! (docs/architecture.md):
//! - [`error`]: the one error type and the input checks every stage uses.
//! - [`linalg`]: Toeplitz operators, extreme eigenvalues by counting, norms.
//! - [`plant`]: continuous and discrete SISO state space, ZOH, the DC motor
//!   of Section 5.1 in its two forms ([`plant::dc_motor`]), the PID
//!   (2.2)/(2.5), the drive's limits and anti-windup, one trial of the loop
//!   of Fig. 1/2 ([`plant::ClosedLoop`]), poles (4.4), margins and Bode data
//!   ([`plant::freq`]), references ([`plant::reference`]).
//! - [`ilc`]: the [`ilc::Learner`] trait; the lifted model (2.9)-(2.14); the
//!   NOILC update (3.1)-(3.6) on dense matrices, in linear time (Riccati) and
//!   under the drive's limits (a QP); the backend choice; Algorithm 1
//!   ([`ilc::run_ilc`]); `beta` (4.6)/(4.27) at any trial length.
//! - [`fit`]: Algorithm 2, the PID fit (3.10)-(3.17), the same fit under
//!   stability and margin constraints, and the learned feedforward `F`.
//! - [`baselines`]: Ziegler-Nichols, IFT / DL-IFT, PID-type ILC (Section 5.3).
//! - [`experiment`]: the Section 5.2 pipeline in one call, the
//!   recommendation policy, typed [`Warning`]s, controller identities.
//! - [`robust`]: noise, step disturbance and model uncertainty (4.25)-(4.32),
//!   actuator saturation, with seeded, thread-count-independent Monte Carlo.
//!
//! ## Example
//! ```
//! use fbilc::prelude::*;
//!
//! # fn main() -> fbilc::Result<()> {
//! let plant = dc_motor::printed_5_3();                       // (5.3)
//! let y_d = reference::paper_known_task().sample(plant.ts())?; // 1.25 t (10 - t)
//! let cl = ClosedLoop::new(plant, PidGains::paper_initial())?;
//! cl.require_stable()?;                                        // (4.5)
//! let learner = DenseNoilc::new(LiftedSystem::from_loop(&cl, &y_d)?, NoilcWeights::paper())?;
//! assert!(learner.beta()? < 1.0);                              // Theorem 4.1
//! let mut rig = SimulatedPlant::new(cl, y_d)?;
//! let sol = run_ilc(&learner, &mut rig, vec![0.0; learner.n()], 20, &mut ())?;
//! assert!(sol.rmse()[20] < 0.013);                             // Fig. 5
//! let fit = fit::fit_pid(&sol.last.u, &sol.last.e, sol.last.ts)?; // (3.17)
//! println!("learned gains {:?}", fit.gains);
//! # Ok(()) }
//! ```
//!
//! ## Determinism
//! faer is built without its rayon feature, so every dense kernel is
//! sequential and gives the same bits on every thread count.
#![warn(missing_docs)]

pub mod baselines;
pub mod error;
pub mod experiment;
pub mod fit;
pub mod ilc;
pub mod linalg;
pub mod plant;
pub mod robust;

pub use error::{Error, Result};
pub use experiment::Warning;

/// Complex numbers used for poles.
pub use faer::c64;

/// The linear-algebra crate behind fbilc's matrices (dense weights, `G_d`),
/// re-exported so users need not pin its version themselves.
pub use faer;

/// The common imports.
pub mod prelude {
    pub use crate::experiment::{paper_experiment, run_experiment, Experiment, Task};
    pub use crate::fit;
    pub use crate::ilc::{
        build_learner, run_ilc, Backend, DenseNoilc, Learner, LiftedSystem, NoilcLearner,
        NoilcWeights, Observer, SimulatedPlant, TrialPlant, TrialStats, Weight,
    };
    pub use crate::plant::{
        dc_motor, reference, ClosedLoop, ContinuousSs, DiscreteSs, Disturbances, Pid, PidGains,
        Shape, Trajectory, TrialRecord,
    };
}

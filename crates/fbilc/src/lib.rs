//! # fbilc: feedback-based iterative learning control
//!
//! A discrete PID loop runs in real time; a norm-optimal ILC (NOILC) learns a
//! feedforward signal from trial to trial in the lifted (Toeplitz) framework;
//! once learning has converged a least-squares fit folds feedforward plus
//! feedback into one "learning-based" PID (the paper in `shared/paper`,
//! equations cited by its numbers).
//!
//! ## Tour
//! - [`model`]: continuous and discrete SISO state space, ZOH, the DC motor
//!   of Section 5.1 in its two forms ([`model::dc_motor`]).
//! - [`pid`]: the PID (2.2)/(2.5), per-sample and as a system.
//! - [`actuator`]: input limits, rate limits and anti-windup of a real drive.
//! - [`closed_loop`]: one trial of the loop of Fig. 1/2, closed-loop poles (4.4).
//! - [`lifted`]: `y = G_d u_ff + d` (2.9)-(2.14).
//! - [`weights`], [`noilc`]: the NOILC update (3.1)-(3.6) and `beta` (4.6)/(4.27);
//!   [`riccati`]: the same update in linear time; [`learn`]: the [`learn::Learner`]
//!   trait, the backend choice and the factory.
//! - [`constrained_ilc`]: NOILC whose updates keep the actuator's limits (a QP).
//! - [`runner`]: Algorithm 1 against an actual plant, with observers.
//! - [`fit`]: Algorithm 2, the PID fit (3.10)-(3.17); [`constrained`]: the
//!   same fit under stability and margin constraints; [`freq`]: Bode data,
//!   margins and the sensitivity peak.
//! - [`reference`]: the known and varying tasks; [`experiment`]: the
//!   Section 5.2 pipeline in one call.
//! - [`robust`]: noise, step disturbance and model uncertainty (4.25)-(4.32),
//!   with seeded, thread-count-independent Monte Carlo.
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

pub mod actuator;
pub mod baselines;
pub mod closed_loop;
pub mod constrained;
pub mod constrained_ilc;
pub mod error;
pub mod experiment;
pub mod feedforward;
pub mod fit;
pub mod freq;
pub mod inertia;
pub mod learn;
pub mod lifted;
pub mod model;
pub mod noilc;
pub mod pid;
pub mod reference;
pub mod riccati;
pub mod robust;
pub mod runner;
pub mod spectral;
pub mod toeplitz;
pub mod weights;

pub use error::{Error, Result};

/// Complex numbers used for poles.
pub use faer::c64;

/// The linear-algebra crate behind fbilc's matrices (dense weights, `G_d`),
/// re-exported so users need not pin its version themselves.
pub use faer;

/// The common imports.
pub mod prelude {
    pub use crate::closed_loop::{ClosedLoop, Disturbances, TrialRecord};
    pub use crate::experiment::{paper_experiment, run_experiment, Experiment, Task};
    pub use crate::fit;
    pub use crate::learn::{build_learner, Backend, Learner, NoilcLearner};
    pub use crate::lifted::LiftedSystem;
    pub use crate::model::{dc_motor, ContinuousSs, DiscreteSs};
    pub use crate::noilc::{DenseNoilc, NoilcWeights};
    pub use crate::pid::{Pid, PidGains};
    pub use crate::reference::{self, Shape, Trajectory};
    pub use crate::runner::{run_ilc, Observer, SimulatedPlant, TrialPlant, TrialStats};
    pub use crate::weights::Weight;
}

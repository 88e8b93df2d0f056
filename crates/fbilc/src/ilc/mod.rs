//! Learning from trial to trial: the [`Learner`] trait and its report, the
//! NOILC weights and lifted model (2.7)-(2.14), the dense, linear-time
//! (Riccati) and constrained NOILC backends (3.1)-(3.6), the backend choice,
//! the runner of Algorithm 1 and the convergence figures (4.6)/(4.27).

pub mod backend;
pub mod constrained;
pub mod convergence;
pub mod dense;
pub mod excite;
pub mod guard;
pub mod identify;
pub mod laws;
pub mod learner;
pub mod lifted;
pub mod mimo;
pub mod riccati;
pub mod runner;
pub mod terminal;
pub mod weights;

pub use backend::{build_learner, Backend, NoilcLearner};
pub use constrained::{ConstrainedNoilc, Constraints};
pub use dense::DenseNoilc;
pub use learner::{Learner, QpReport, UpdateReport};
pub use lifted::LiftedSystem;
pub use riccati::RiccatiNoilc;
pub use runner::{run_ilc, IlcSolution, Observer, SimulatedPlant, TrialPlant, TrialStats};
pub use terminal::{hold_from, terminal_region, TerminalRegion, TERMINAL_FRACTION};
pub use weights::{NoilcWeights, Weight};

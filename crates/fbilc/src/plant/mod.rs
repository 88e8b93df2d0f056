//! The plant and its loop: models and their discretisation, the PID, the
//! drive's limits, the closed loop and one trial of it, frequency analysis
//! and references. Everything here is one trial of a fixed loop; nothing
//! here learns.

pub mod actuator;
pub mod closed_loop;
pub mod controller;
pub mod dc_motor;
pub mod expm;
pub mod family;
pub mod freq;
pub mod mimo;
pub mod model;
pub mod pid;
mod realise;
pub mod record;
pub mod reference;

pub use actuator::{Actuator, AntiWindup};

/// How a trial's feedforward is named in errors about its length: `N`
/// values `u_ff(0..N-1)`, or the `N + 1` of a record.
pub const FEEDFORWARD: &str =
    "feedforward u_ff (N values u_ff(0..N-1), or the N + 1 of a trial record)";
pub use closed_loop::{divergence_bound, AugmentedLoop, ClosedLoop};
pub use controller::{Controller, Discretisation, Domain, FilteredPid, PidForm};
pub use family::PidFamily;
pub use model::{eigenvalues, ContinuousSs, DiscreteSs};
pub use pid::{Pid, PidGains};
pub use record::{clipped, rms, Disturbances, TrialRecord, CLIP_TOL};
pub use reference::{Shape, Trajectory};

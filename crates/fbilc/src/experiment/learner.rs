//! The one place a learner is built from an experiment: the run, the
//! relearned tasks, every study and the rig workflow call
//! [`CheckedExperiment::learner_with`], changing only what they study.

use super::settings::CheckedExperiment;
use crate::error::Result;
use crate::ilc::{build_learner, Backend, Constraints, NoilcLearner, NoilcWeights};
use crate::plant::{Actuator, ClosedLoop};

/// What a study changes when it builds a learner from an experiment; every
/// `None` keeps the experiment's own setting.
#[derive(Debug, Clone, Copy, Default)]
pub struct LearnerOptions<'a> {
    /// Another reference (a task's own) instead of the known task.
    pub y_d: Option<&'a [f64]>,
    /// Other weights (e.g. another `R`).
    pub weights: Option<&'a NoilcWeights>,
    /// Another backend.
    pub backend: Option<Backend>,
    /// Other limits for the nominal loop (`Some(None)`: unlimited).
    pub actuator: Option<Option<Actuator>>,
    /// Whether the updates keep the limits.
    pub constraints: Option<Constraints>,
}

impl CheckedExperiment {
    /// The experiment's own learner: its backend, weights, reference and
    /// constraints, on the nominal loop.
    pub fn learner(&self) -> Result<NoilcLearner> {
        self.learner_with(LearnerOptions::default())
    }

    /// The nominal loop a learner with these options learns on.
    pub fn nominal_loop_with(&self, options: LearnerOptions<'_>) -> Result<ClosedLoop> {
        match options.actuator {
            Some(a) => self.nominal_loop().linear().with_actuator(a),
            None => Ok(self.nominal_loop().clone()),
        }
    }

    /// A learner for the experiment with `options` changed: the nominal
    /// loop must be stable (4.5), the problem well posed and within the
    /// experiment's memory budget ([`build_learner`]), and the constrained
    /// learner's QP too ([`NoilcLearner::with_constraints`]).
    pub fn learner_with(&self, options: LearnerOptions<'_>) -> Result<NoilcLearner> {
        let nominal = self.nominal_loop_with(options)?;
        nominal.require_stable()?;
        let y_d = options.y_d.unwrap_or(self.y_d());
        let weights = options.weights.unwrap_or(&self.weights);
        let backend = options.backend.unwrap_or(self.backend);
        let constraints = options.constraints.unwrap_or(self.constraints);
        build_learner(backend, &nominal, y_d, weights, self.memory_budget)?.with_constraints(
            constraints,
            &nominal,
            y_d,
            self.memory_budget,
        )
    }
}

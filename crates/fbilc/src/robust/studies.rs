//! The robustness studies of one experiment together: their settings, one
//! check against the experiment, and one run that puts them side by side.

use super::{
    run_noise, run_saturation, run_step, run_uncertainty, NoiseResult, NoiseStudy,
    SaturationResult, SaturationStudy, StepResult, StepStudy, UncertaintyRun, UncertaintyStudy,
};
use crate::error::Result;
use crate::experiment::budget::{record_bytes, signals_bytes, Phase};
use crate::experiment::{CheckedExperiment, MemoryEstimate};
use crate::ilc::backend::{dense_bytes, learner_bytes, run_bytes, uses_riccati};
use crate::ilc::Constraints;

/// Which study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Study {
    /// Measurement noise (Fig. 7).
    Noise,
    /// A step disturbance in one trial (Fig. 8).
    Step,
    /// Model uncertainty (Fig. 9).
    Uncertainty,
    /// Actuator saturation.
    Saturation,
}

impl Study {
    /// The field of [`Studies`] that holds the study's settings.
    pub fn field(self) -> &'static str {
        match self {
            Study::Noise => "noise",
            Study::Step => "step",
            Study::Uncertainty => "uncertainty",
            Study::Saturation => "saturation",
        }
    }
}

/// Sees the Monte Carlo runs of the studies as they complete (a progress
/// bar, for example). Called from the threads that compute the runs.
pub trait StudyProgress: Sync {
    /// One of `total` runs of `study` is done.
    fn run_done(&self, study: Study, total: usize);
    /// `study` is done.
    fn finished(&self, _study: Study) {}
}

impl StudyProgress for () {
    fn run_done(&self, _: Study, _: usize) {}
}

/// The studies an experiment asks for.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Studies {
    /// Measurement noise.
    pub noise: Option<NoiseStudy>,
    /// A step disturbance.
    pub step: Option<StepStudy>,
    /// Model uncertainty.
    pub uncertainty: Option<UncertaintyStudy>,
    /// Actuator saturation.
    pub saturation: Option<SaturationStudy>,
}

impl Studies {
    /// Checks every study against `exp`; an error names the study's field
    /// ([`crate::Error::Setting`]).
    pub fn check(self, exp: &CheckedExperiment) -> Result<Self> {
        let within = |s: Study| move |e: crate::Error| e.in_field(s.field());
        let checked = Self {
            noise: self
                .noise
                .map(NoiseStudy::check)
                .transpose()
                .map_err(within(Study::Noise))?,
            step: self
                .step
                .map(|s| s.check(exp))
                .transpose()
                .map_err(within(Study::Step))?,
            uncertainty: self
                .uncertainty
                .map(UncertaintyStudy::check)
                .transpose()
                .map_err(within(Study::Uncertainty))?,
            saturation: self
                .saturation
                .map(SaturationStudy::check)
                .transpose()
                .map_err(within(Study::Saturation))?,
        };
        // The experiment and every study, before any of them allocates.
        checked
            .memory_estimate(exp)
            .check(exp.memory_budget)
            .map_err(|e| e.in_field("memory_budget"))?;
        Ok(checked)
    }
}

/// What every study gave, with its settings.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyResults {
    /// Measurement noise.
    pub noise: Option<(NoiseStudy, NoiseResult)>,
    /// A step disturbance.
    pub step: Option<(StepStudy, StepResult)>,
    /// Model uncertainty, one run per `R`.
    pub uncertainty: Option<(UncertaintyStudy, Vec<UncertaintyRun>)>,
    /// With a classic `[learning] law`, its convergence over the
    /// uncertainty study's draws ([`super::law_set_convergence`]).
    pub law_uncertainty: Option<super::LawSetConvergence>,
    /// Actuator saturation.
    pub saturation: Option<(SaturationStudy, SaturationResult)>,
}

/// Runs every study of `studies` on `exp`. The studies are independent:
/// they run side by side (each is parallel inside too), and their errors
/// are reported in the order noise, step, uncertainty, saturation, each
/// naming its study's field.
pub fn run_studies(
    exp: &CheckedExperiment,
    studies: &Studies,
    progress: &dyn StudyProgress,
) -> Result<StudyResults> {
    let named = |s: Study| move |e: crate::Error| e.in_field(s.field());
    let noise = || -> Result<_> {
        let Some(s) = &studies.noise else {
            return Ok(None);
        };
        let r = run_noise(exp, s, &|| progress.run_done(Study::Noise, s.runs))
            .map_err(named(Study::Noise))?;
        progress.finished(Study::Noise);
        Ok(Some((*s, r)))
    };
    let step = || -> Result<_> {
        let Some(s) = &studies.step else {
            return Ok(None);
        };
        Ok(Some((*s, run_step(exp, s).map_err(named(Study::Step))?)))
    };
    let uncertainty = || -> Result<_> {
        let Some(s) = &studies.uncertainty else {
            return Ok(None);
        };
        let total = s.runs * s.r_values.len();
        let r = run_uncertainty(exp, s, &|| progress.run_done(Study::Uncertainty, total))
            .map_err(named(Study::Uncertainty))?;
        let law = exp
            .law
            .as_ref()
            .map(|l| super::law_set_convergence(exp, l, s))
            .transpose()
            .map_err(named(Study::Uncertainty))?;
        progress.finished(Study::Uncertainty);
        Ok(Some(((s.clone(), r), law)))
    };
    let saturation = || -> Result<_> {
        let Some(s) = &studies.saturation else {
            return Ok(None);
        };
        let r = run_saturation(exp, s).map_err(named(Study::Saturation))?;
        Ok(Some((*s, r)))
    };
    // The saturation study first in its pair: its constrained case is the
    // longest sequential run.
    let ((noise, step), (saturation, uncertainty)) = rayon::join(
        || rayon::join(noise, step),
        || rayon::join(saturation, uncertainty),
    );
    let (uncertainty, law_uncertainty) = match uncertainty? {
        Some((u, l)) => (Some(u), l),
        None => (None, None),
    };
    Ok(StudyResults {
        noise: noise?,
        step: step?,
        uncertainty,
        law_uncertainty,
        saturation: saturation?,
    })
}

impl Studies {
    /// The bytes the studies hold at once, added to the experiment's own
    /// ([`CheckedExperiment::memory_estimate`]): they run side by side, each
    /// in parallel over at most as many runs as the thread pool has threads.
    /// Counted per study: its learners, the lifted matrix a dense learner
    /// batches its runs with, the trial records each run holds and what the
    /// result keeps (see [`crate::experiment::budget`]).
    pub fn memory_estimate(&self, exp: &CheckedExperiment) -> MemoryEstimate {
        let mut m = exp.memory_estimate();
        let n = exp.n();
        let states = exp.nominal_loop().augmented().b_ff.len();
        let threads = rayon::current_num_threads().max(1) as u64;
        let learner = |c| learner_bytes(exp.backend, &exp.weights, n, states, c);
        let dense = !uses_riccati(exp.backend, &exp.weights, n);
        // An IlcSolution: the first and the last record, the next feedforward.
        let solution = record_bytes(n)
            .saturating_mul(2)
            .saturating_add(signals_bytes(1, n));
        let lifted = (n as u64).saturating_mul(n as u64).saturating_mul(8);
        if let Some(s) = &self.noise {
            let runs = s.runs as u64;
            let bytes = if dense {
                // Run 0 whole, the others batched on the dense lifted matrix.
                learner(exp.constraints)
                    .saturating_add(lifted)
                    .saturating_add(run_bytes(n))
                    .saturating_add(signals_bytes(8, n).saturating_mul(runs))
            } else {
                learner(exp.constraints)
                    .saturating_add(solution.saturating_mul(runs))
                    .saturating_add(run_bytes(n).saturating_mul(threads.min(runs)))
            };
            m.add(
                format!("the noise study ({} runs)", s.runs),
                bytes,
                Phase::Studies,
                Phase::Studies,
            );
        }
        if self.step.is_some() {
            // Three trials' records are kept (the step's trial and two after).
            let kept = record_bytes(n).saturating_mul(3);
            m.add(
                "the step-disturbance study",
                learner(exp.constraints)
                    .saturating_add(run_bytes(n))
                    .saturating_add(kept),
                Phase::Studies,
                Phase::Studies,
            );
        }
        if let Some(s) = &self.uncertainty {
            let runs = s.runs as u64;
            let dense_fits = exp.memory_budget.is_none_or(|b| dense_bytes(n) <= b);
            let per_r = learner(Constraints::None)
                .saturating_add(if dense_fits {
                    dense_bytes(n).saturating_add(lifted)
                } else {
                    0
                })
                .saturating_add(signals_bytes(3, n).saturating_mul(runs))
                .saturating_add(run_bytes(n).saturating_mul(threads.min(runs)));
            m.add(
                format!(
                    "the uncertainty study ({} runs for each of {} R values)",
                    s.runs,
                    s.r_values.len()
                ),
                signals_bytes(1, n)
                    .saturating_mul(runs)
                    .saturating_add(lifted.saturating_mul(u64::from(dense_fits)))
                    .saturating_add(per_r.saturating_mul(s.r_values.len() as u64)),
                Phase::Studies,
                Phase::Studies,
            );
        }
        if self.saturation.is_some() {
            // Five cases side by side, each a (possibly constrained) learning
            // run whose first and last records are kept.
            let case = learner(Constraints::Exact)
                .saturating_add(run_bytes(n))
                .saturating_add(record_bytes(n).saturating_mul(2));
            m.add(
                "the saturation study (5 cases)",
                case.saturating_mul(5),
                Phase::Studies,
                Phase::Studies,
            );
        }
        m
    }
}

//! The robustness studies of one experiment together: their settings, one
//! check against the experiment, and one run that puts them side by side.

use super::{
    run_noise, run_saturation, run_step, run_uncertainty, NoiseResult, NoiseStudy,
    SaturationResult, SaturationStudy, StepResult, StepStudy, UncertaintyRun, UncertaintyStudy,
};
use crate::error::Result;
use crate::experiment::CheckedExperiment;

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
        Ok(Self {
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
        })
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
        progress.finished(Study::Uncertainty);
        Ok(Some((s.clone(), r)))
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
    Ok(StudyResults {
        noise: noise?,
        step: step?,
        uncertainty: uncertainty?,
        saturation: saturation?,
    })
}

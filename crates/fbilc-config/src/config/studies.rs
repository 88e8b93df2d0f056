//! The robustness study sections: `[noise]`, `[step_disturbance]`,
//! `[uncertainty]` and `[saturation_study]`.

use fbilc::robust;
use serde::Deserialize;

/// Monte Carlo runs when a study does not say.
pub const DEFAULT_RUNS: usize = 100;

fn default_runs() -> usize {
    DEFAULT_RUNS
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Standard deviation of Gaussian output noise.
    pub std: f64,
    /// Seed of the generator (ChaCha8).
    pub seed: u64,
    #[serde(default = "default_runs")]
    pub runs: usize,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum LocationSpec {
    Output,
    Input,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct StepSpec {
    pub trial: usize,
    pub start_time: f64,
    pub amplitude: f64,
    pub location: LocationSpec,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StructureSpec {
    Diagonal,
    Causal,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct UncertaintySpec {
    pub lambda_norm: f64,
    pub w_norm: f64,
    pub structure: StructureSpec,
    pub seed: u64,
    pub r_values: Vec<f64>,
    #[serde(default = "default_runs")]
    pub runs: usize,
}

/// `[saturation_study]`: `u_max` at `fraction` of the unconstrained peak input.
#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct SaturationSpec {
    #[serde(default = "default_fraction")]
    pub fraction: f64,
    pub tracking_time: Option<f64>,
}

fn default_fraction() -> f64 {
    0.7
}

/// The study sections of an experiment file, in the library's types
/// (checked with the experiment, [`robust::Studies::check`]).
pub(super) fn studies(
    noise: Option<&NoiseSpec>,
    step: Option<&StepSpec>,
    unc: Option<&UncertaintySpec>,
    sat: Option<&SaturationSpec>,
) -> robust::Studies {
    robust::Studies {
        saturation: sat.map(|s| robust::SaturationStudy {
            fraction: s.fraction,
            tracking_time: s.tracking_time,
        }),
        noise: noise.map(|n| robust::NoiseStudy {
            std: n.std,
            seed: n.seed,
            runs: n.runs,
        }),
        step: step.map(|s| robust::StepStudy {
            trial: s.trial,
            start_time: s.start_time,
            amplitude: s.amplitude,
            location: match s.location {
                LocationSpec::Output => robust::DisturbanceLocation::Output,
                LocationSpec::Input => robust::DisturbanceLocation::Input,
            },
        }),
        uncertainty: unc.map(|u| robust::UncertaintyStudy {
            lambda_norm: u.lambda_norm,
            w_norm: u.w_norm,
            structure: match u.structure {
                StructureSpec::Diagonal => robust::UncertaintyStructure::Diagonal,
                StructureSpec::Causal => robust::UncertaintyStructure::Causal,
            },
            seed: u.seed,
            r_values: u.r_values.clone(),
            runs: u.runs,
        }),
    }
}

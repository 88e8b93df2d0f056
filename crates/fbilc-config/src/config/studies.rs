//! The robustness study sections: `[noise]`, `[step_disturbance]`,
//! `[uncertainty]` and `[saturation_study]`.

use fbilc::robust;
use serde::Deserialize;

/// Monte Carlo runs when a study does not say.
pub const DEFAULT_RUNS: usize = 100;

pub(super) fn default_runs() -> usize {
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

/// `[measured_response]`: the plant's measured frequency response with its
/// error radius (`file` with columns `f_hz, re, im, radius`, inlined while
/// resolving, or the four arrays), and the R values to check (default: the
/// experiment's R and a grid, [`robust::default_r_grid`]).
#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct MeasuredResponseSpec {
    pub f_hz: Vec<f64>,
    pub re: Vec<f64>,
    pub im: Vec<f64>,
    pub radius: Vec<f64>,
    pub r_values: Option<Vec<f64>>,
}

/// The frequency-domain robust-convergence check of a measured response
/// (`summary.json` `measured_response`, docs/robust-learning.md).
#[derive(Debug, Clone)]
pub struct MeasuredAnalysis {
    /// Points measured and their range, Hz.
    pub points: usize,
    pub f_min_hz: f64,
    pub f_max_hz: f64,
    /// The condition for the experiment's own R.
    pub configured: robust::FrequencyCondition,
    /// The condition for every R checked, in order.
    pub by_r: Vec<robust::FrequencyCondition>,
    /// The R with the smallest worst-case factor below 1, and that factor.
    pub choice: Option<(f64, f64)>,
}

impl MeasuredResponseSpec {
    /// The check on the experiment's nominal loop and scalar weights.
    pub fn analyse(
        &self,
        exp: &fbilc::experiment::CheckedExperiment,
    ) -> anyhow::Result<MeasuredAnalysis> {
        use anyhow::{anyhow, bail};
        let key = |e: fbilc::Error| anyhow!("measured_response: {e}");
        let w = &exp.experiment().weights;
        let (Some(q), Some(r), Some(s)) = (w.q.as_scalar(), w.r.as_scalar(), w.s.as_scalar())
        else {
            bail!(
                "measured_response: the frequency-domain condition needs scalar weights.q, \
                 weights.r and weights.s (time-varying weights have no frequency response)"
            );
        };
        let resp = robust::MeasuredResponse::new(
            self.f_hz.clone(),
            &self.re,
            &self.im,
            self.radius.clone(),
        )
        .map_err(key)?;
        let set = robust::LoopSet::new(exp.nominal_loop(), &resp).map_err(key)?;
        let grid = match &self.r_values {
            Some(v) => {
                if let Some(bad) = v.iter().find(|r| !(r.is_finite() && **r >= 0.0)) {
                    bail!("measured_response.r_values: {bad} is not a finite R >= 0");
                }
                v.clone()
            }
            None => robust::default_r_grid(&set, q),
        };
        let by_r = grid
            .iter()
            .map(|r| set.condition(q, *r, s))
            .collect::<fbilc::Result<Vec<_>>>()
            .map_err(key)?;
        Ok(MeasuredAnalysis {
            points: resp.f_hz().len(),
            f_min_hz: resp.f_hz()[0],
            f_max_hz: *resp.f_hz().last().unwrap_or(&0.0),
            configured: set.condition(q, r, s).map_err(key)?,
            choice: robust::frequency_robust_choice(&by_r),
            by_r,
        })
    }
}

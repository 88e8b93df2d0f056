//! The learned PIDs in `summary.json`: the literal and constrained fits,
//! the model-based reference, every controller's loop, and the
//! recommendation.

use super::poles;
use fbilc::fit::LearnedPid;
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Serialize)]
pub struct LearnedPids {
    pub literal: FitSummary,
    /// The stability-constrained fit, when the experiment asks for it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub constrained: Option<ConstrainedSummary>,
    /// Constrained fits for the comparison constraint sets, keyed by their label.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub constrained_variants: BTreeMap<String, ConstrainedSummary>,
    /// The model-based reference (minimises the known task's RMSE directly).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_based_reference: Option<ConstrainedSummary>,
}

#[derive(Serialize)]
#[serde(untagged)]
pub enum ConstrainedSummary {
    Found {
        kp: f64,
        ki: f64,
        kd: f64,
        max_pole_radius: f64,
        stable: bool,
        gain_margin: Option<f64>,
        phase_margin_deg: Option<f64>,
        sensitivity_peak: f64,
        rho_max: f64,
        /// Objective reached: V of (3.16) for fits, the known-task RMSE for the reference.
        objective: f64,
        /// Residual ||U - phi theta|| of (3.16) (fits only).
        #[serde(skip_serializing_if = "Option::is_none")]
        residual_norm: Option<f64>,
        unconstrained_was_feasible: bool,
    },
    Failed {
        error: String,
    },
}

#[derive(Serialize)]
pub struct ControllerSummary {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    pub max_pole_radius: f64,
    pub stable: bool,
    pub poles: Vec<[f64; 2]>,
    pub gain_margin: Option<f64>,
    pub phase_crossover: Option<f64>,
    pub phase_margin_deg: Option<f64>,
    pub gain_crossover: Option<f64>,
    pub sensitivity_peak: f64,
}

pub(super) fn constrained_summary(
    rho_max: f64,
    r: &Result<fbilc::fit::ConstrainedPid, fbilc::Error>,
    residual: Option<f64>,
) -> ConstrainedSummary {
    match r {
        Ok(p) => ConstrainedSummary::Found {
            kp: p.gains.kp,
            ki: p.gains.ki,
            kd: p.gains.kd,
            max_pole_radius: p.max_pole_radius,
            stable: p.max_pole_radius < 1.0,
            gain_margin: p.margins.gain_margin,
            phase_margin_deg: p.margins.phase_margin_deg,
            sensitivity_peak: p.margins.sensitivity_peak,
            rho_max,
            objective: p.objective,
            residual_norm: residual,
            unconstrained_was_feasible: p.unconstrained_was_feasible,
        },
        Err(e) => ConstrainedSummary::Failed {
            error: e.to_string(),
        },
    }
}

pub(super) fn fit_constrained_summary(
    rho_max: f64,
    r: &Result<fbilc::fit::ConstrainedFit, fbilc::Error>,
) -> ConstrainedSummary {
    match r {
        Ok(f) => constrained_summary(rho_max, &Ok(f.pid.clone()), Some(f.fit.residual_norm)),
        Err(e) => ConstrainedSummary::Failed {
            error: e.to_string(),
        },
    }
}

#[derive(Serialize)]
#[serde(untagged)]
pub enum FitSummary {
    Fitted {
        kp: f64,
        ki: f64,
        kd: f64,
        max_pole_radius: f64,
        stable: bool,
        poles: Vec<[f64; 2]>,
        residual_norm: f64,
        relative_residual: f64,
        cond_phi: f64,
    },
    Failed {
        error: String,
    },
}

pub fn fit_summary(lit: &Result<LearnedPid, fbilc::Error>) -> FitSummary {
    match lit {
        Ok(l) => FitSummary::Fitted {
            kp: l.fit.gains.kp,
            ki: l.fit.gains.ki,
            kd: l.fit.gains.kd,
            max_pole_radius: l.max_pole_radius,
            stable: l.stable,
            poles: poles(&l.poles),
            residual_norm: l.fit.residual_norm,
            relative_residual: l.fit.relative_residual,
            cond_phi: l.fit.cond_phi,
        },
        Err(e) => FitSummary::Failed {
            error: e.to_string(),
        },
    }
}

/// A loop's margins in `summary.json`'s convention: gain margin and phase
/// margin (null without a crossover), their crossover frequencies (rad/s)
/// and the sensitivity peak `Ms`.
#[derive(Serialize)]
pub struct MarginsSummary {
    pub gain_margin: Option<f64>,
    pub phase_crossover: Option<f64>,
    pub phase_margin_deg: Option<f64>,
    pub gain_crossover: Option<f64>,
    pub sensitivity_peak: f64,
}

impl From<&fbilc::plant::freq::Margins> for MarginsSummary {
    fn from(m: &fbilc::plant::freq::Margins) -> Self {
        Self {
            gain_margin: m.gain_margin,
            phase_crossover: m.phase_crossover,
            phase_margin_deg: m.phase_margin_deg,
            gain_crossover: m.gain_crossover,
            sensitivity_peak: m.sensitivity_peak,
        }
    }
}

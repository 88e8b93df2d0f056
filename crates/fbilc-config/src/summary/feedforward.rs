//! The learned feedforward `F` and the learned 2-DOF controller in
//! `summary.json`.

use super::{poles, Gains};
use serde::Serialize;

/// `learned_feedforward`: the fitted F, or why it failed.
#[derive(Serialize)]
#[serde(untagged)]
pub enum FeedforwardSummary {
    Fitted(Box<FeedforwardJson>),
    Failed { error: String },
}

#[derive(Serialize)]
pub struct FeedforwardJson {
    /// `fir`, `iir` or `derivatives`.
    pub structure: &'static str,
    /// e.g. `iir(poles 1, past 1, preview 1)`.
    pub description: String,
    /// `measured` (y to u) or `reference` (y_d to u_ff).
    pub data: &'static str,
    /// Denominator order (poles of F; 0 for FIR and derivatives).
    pub order: usize,
    /// Samples of preview.
    pub preview: usize,
    pub coefficients: FfCoefficients,
    pub poles: Vec<[f64; 2]>,
    pub max_pole_radius: f64,
    /// Whether the stability bound on the poles was active.
    pub stability_constraint_active: bool,
    pub dc_gain: f64,
    pub fit_relative_residual: f64,
    /// Condition number of the column-scaled regression.
    pub conditioning: f64,
    pub rows: usize,
    /// Every structure tried: hold-out score, conditioning, why skipped.
    pub candidates: Vec<FfCandidateJson>,
    pub warnings: Vec<String>,
}

#[derive(Serialize)]
pub struct FfCoefficients {
    /// `a_1..a_na` of `u(t) = -sum a_i u(t-i) + sum_j b_j y_d(t + taps_from + j)`.
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub taps_from: i64,
    /// `c_0..c_K` on `nabla^k y_d(t + preview) / Ts^k` (derivative basis only).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub derivatives: Vec<f64>,
}

#[derive(Serialize)]
pub struct FfCandidateJson {
    pub structure: String,
    pub score: Option<f64>,
    pub conditioning: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
}

fn coefficients(ff: &fbilc::fit::feedforward::LearnedFeedforward) -> FfCoefficients {
    FfCoefficients {
        a: ff.a.clone(),
        b: ff.b.clone(),
        taps_from: ff.taps_from,
        derivatives: ff.derivative_coefficients.clone(),
    }
}

pub fn feedforward_json(f: &fbilc::fit::feedforward::FeedforwardFit) -> FeedforwardJson {
    let ff = &f.feedforward;
    FeedforwardJson {
        structure: ff.structure.kind(),
        description: ff.structure.describe(),
        data: ff.data.key(),
        order: ff.structure.poles(),
        preview: ff.structure.preview(),
        coefficients: coefficients(ff),
        poles: poles(&ff.poles),
        max_pole_radius: ff.max_pole_radius,
        stability_constraint_active: ff.constrained,
        dc_gain: ff.dc_gain(),
        fit_relative_residual: ff.fit_relative_residual,
        conditioning: ff.conditioning,
        rows: ff.rows,
        candidates: f
            .candidates
            .iter()
            .map(|c| FfCandidateJson {
                structure: c.structure.describe(),
                score: c.score,
                conditioning: c.conditioning.is_finite().then_some(c.conditioning),
                skipped: c.skipped.clone(),
            })
            .collect(),
        warnings: f.warnings.iter().map(|w| w.to_string()).collect(),
    }
}

pub fn feedforward_summary(
    f: &Result<fbilc::fit::feedforward::FeedforwardFit, fbilc::Error>,
) -> FeedforwardSummary {
    match f {
        Ok(f) => FeedforwardSummary::Fitted(Box::new(feedforward_json(f))),
        Err(e) => FeedforwardSummary::Failed {
            error: e.to_string(),
        },
    }
}

/// `learned_2dof`: the PID to deploy with F beside it.
#[derive(Serialize)]
pub struct TwoDofSummary {
    pub pid: Gains,
    /// Which PID (a `recommended_pid.key`).
    pub pid_key: String,
    /// RMSE on the known task through the nominal model; null if diverged.
    pub known_task_rmse: Option<f64>,
    /// The same as `learned_feedforward` (without the candidates).
    pub feedforward: FeedforwardBrief,
}

#[derive(Serialize)]
pub struct FeedforwardBrief {
    pub structure: &'static str,
    pub description: String,
    pub coefficients: FfCoefficients,
    pub max_pole_radius: f64,
}

pub fn two_dof_summary(t: &fbilc::experiment::TwoDof) -> TwoDofSummary {
    let ff = &t.feedforward;
    TwoDofSummary {
        pid: Gains {
            kp: t.gains.kp,
            ki: t.gains.ki,
            kd: t.gains.kd,
        },
        pid_key: t.pid_id.key(),
        known_task_rmse: t.known_task_rmse,
        feedforward: FeedforwardBrief {
            structure: ff.structure.kind(),
            description: ff.structure.describe(),
            coefficients: coefficients(ff),
            max_pole_radius: ff.max_pole_radius,
        },
    }
}

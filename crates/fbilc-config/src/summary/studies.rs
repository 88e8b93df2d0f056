//! The `summary.json` sections of the robustness studies.

use fbilc::experiment::ControllerId;
use fbilc::robust::StudyResults;
use fbilc::robust::{DisturbanceLocation, UncertaintyStructure};
use serde::Serialize;
use std::collections::BTreeMap;

use crate::summary::{task_summary, TaskSummary};

pub fn structure_name(s: UncertaintyStructure) -> &'static str {
    match s {
        UncertaintyStructure::Diagonal => "diagonal",
        UncertaintyStructure::Causal => "causal",
    }
}

#[derive(Serialize)]
pub struct NoiseSummary {
    pub std: f64,
    pub seed: u64,
    pub runs: usize,
    /// Mean over runs of the measured-error RMSE, per trial.
    pub rmse: Vec<f64>,
    pub rmse_min: Vec<f64>,
    pub rmse_max: Vec<f64>,
    /// Mean over runs of the true-error RMSE, per trial.
    pub rmse_true: Vec<f64>,
    pub learned_pid_literal: crate::summary::FitSummary,
    /// The initial and learned PIDs on the known task with noise (run 0's generator).
    pub known_task: BTreeMap<String, TaskSummary>,
}

#[derive(Serialize)]
pub struct StepSummary {
    pub trial: usize,
    pub start_time: f64,
    pub amplitude: f64,
    pub location: &'static str,
    pub rmse: Vec<f64>,
    /// RMSE of the disturbed trial and the two after it, keyed by trial.
    pub rmse_trials: BTreeMap<String, f64>,
}

#[derive(Serialize)]
pub struct UncertaintySummary {
    pub lambda_norm: f64,
    pub w_norm: f64,
    pub structure: &'static str,
    pub seed: u64,
    pub runs: usize,
    /// ||L_u - L_e G_Lambda|| (4.26) for run 0's Lambda, keyed by R.
    pub condition_4_26: BTreeMap<String, Option<f64>>,
    pub holds_4_26: BTreeMap<String, Option<bool>>,
    /// (4.28), independent of R; null if G^T Q G + S is singular.
    pub condition_4_28: Option<f64>,
    pub holds_4_28: Option<bool>,
    pub beta_by_r: BTreeMap<String, Option<f64>>,
    /// The bound of (4.26) over the whole uncertainty set, keyed by R
    /// (docs/robust-learning.md); below 1 guarantees monotone convergence
    /// for every plant of the set. Null unless Q, R, S are scalars.
    pub set_bound_by_r: BTreeMap<String, Option<f64>>,
    /// The R of the study with the smallest set bound below 1 (null: none
    /// is guaranteed).
    pub robust_choice: Option<RobustChoice>,
    /// Mean RMSE per trial over the draws, keyed by R.
    pub rmse_by_r: BTreeMap<String, Vec<f64>>,
    pub rmse_min_by_r: BTreeMap<String, Vec<f64>>,
    pub rmse_max_by_r: BTreeMap<String, Vec<f64>>,
    /// With a classic `[learning] law`: its convergence on every drawn
    /// plant (absent with NOILC, whose conditions are (4.26)-(4.28) above).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub law_convergence: Option<LawSetSummary>,
}

/// A classic law's convergence over the draws (docs/laws.md).
#[derive(Serialize)]
pub struct LawSetSummary {
    pub law: &'static str,
    pub draws: usize,
    /// `sup_w` of the long-trial condition per draw (causal Lambda only).
    pub frequency_sup: Vec<f64>,
    /// Its greatest value over the draws (null: a diagonal Lambda).
    pub frequency_sup_max: Option<f64>,
    /// `||T||_2` per draw (empty above N = 2000).
    pub lifted_norm: Vec<f64>,
    pub spectral_radius: Vec<f64>,
    /// Draws shown monotone (`||T||_2 < 1 - 1e-6`, else the frequency
    /// supremum below 1).
    pub monotone_draws: usize,
    pub notes: Vec<String>,
}

#[derive(Serialize)]
pub struct RobustChoice {
    pub r: f64,
    pub set_bound: f64,
}

#[derive(Serialize, Default)]
pub struct StudiesSummary {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_disturbance: Option<StepSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintySummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub saturation_study: Option<SaturationSummary>,
}

/// `saturation_study`: unconstrained NOILC behind a clipping drive (without
/// and with anti-windup) against constrained NOILC, at `u_max = fraction *
/// peak_input`.
#[derive(Serialize)]
pub struct SaturationSummary {
    pub fraction: f64,
    pub peak_input: f64,
    pub u_min: f64,
    pub u_max: f64,
    /// Of the back-calculation case, seconds.
    pub tracking_time: f64,
    /// By case key: `unlimited`, `clipped_none`, `clipped_clamping`,
    /// `clipped_back_calculation`, `constrained`.
    pub cases: BTreeMap<String, SaturationCaseSummary>,
}

#[derive(Serialize)]
pub struct SaturationCaseSummary {
    pub label: &'static str,
    pub rmse: Vec<f64>,
    pub final_rmse: Option<f64>,
    pub max_abs_u: Vec<f64>,
    pub saturated_fraction: Vec<f64>,
    /// First trial whose RMSE is not 1 % below the trial before.
    pub stalled_at: Option<usize>,
    /// Why the run stopped early (null: it ran every trial).
    pub diverged: Option<String>,
    pub learned_pid_literal: SaturatedFitSummary,
    pub learned_pid_constrained: SaturatedFitSummary,
}

#[derive(Serialize)]
pub struct SaturatedFitSummary {
    pub gains: Option<[f64; 3]>,
    pub max_pole_radius: Option<f64>,
    pub stable: Option<bool>,
    pub error: Option<String>,
}

fn saturated_fit(f: &fbilc::robust::SaturatedFit) -> SaturatedFitSummary {
    SaturatedFitSummary {
        gains: f.gains.as_ref().ok().copied(),
        max_pole_radius: f.max_pole_radius,
        stable: f.max_pole_radius.map(|r| r < 1.0),
        error: f.gains.as_ref().err().cloned(),
    }
}

fn r_key(r: f64) -> String {
    format!("{r}")
}

pub fn summary(res: &StudyResults) -> StudiesSummary {
    let saturation_study = res.saturation.as_ref().map(|(s, r)| SaturationSummary {
        fraction: s.fraction,
        peak_input: r.peak_input,
        u_min: r.limits.u_min,
        u_max: r.limits.u_max,
        tracking_time: r.tracking_time,
        cases: r
            .cases
            .iter()
            .map(|c| {
                (
                    c.key.to_string(),
                    SaturationCaseSummary {
                        label: c.label,
                        final_rmse: c
                            .diverged
                            .is_none()
                            .then(|| c.rmse.last().copied())
                            .flatten(),
                        rmse: c.rmse.clone(),
                        max_abs_u: c.max_abs_u.clone(),
                        saturated_fraction: c.saturated_fraction.clone(),
                        stalled_at: c.stalled_at,
                        diverged: c.diverged.clone(),
                        learned_pid_literal: saturated_fit(&c.literal),
                        learned_pid_constrained: saturated_fit(&c.constrained),
                    },
                )
            })
            .collect(),
    });
    let noise = res.noise.as_ref().map(|(s, r)| {
        let b = r.band.clone();
        let mut known_task = BTreeMap::new();
        known_task.insert(ControllerId::InitialPid.key(), task_summary(&r.initial_pid));
        if let Some(o) = &r.learned_pid {
            known_task.insert(ControllerId::LearnedLiteral.key(), task_summary(o));
        }
        NoiseSummary {
            std: s.std,
            seed: s.seed,
            runs: s.runs,
            rmse: b.mean,
            rmse_min: b.min,
            rmse_max: b.max,
            rmse_true: r.band_true.clone().mean,
            learned_pid_literal: crate::summary::fit_summary(&r.learned),
            known_task,
        }
    });
    let step_disturbance = res.step.as_ref().map(|(s, r)| StepSummary {
        trial: s.trial,
        start_time: s.start_time,
        amplitude: s.amplitude,
        location: match s.location {
            DisturbanceLocation::Output => "output",
            DisturbanceLocation::Input => "input",
        },
        rmse: r.stats.iter().map(|st| st.rmse).collect(),
        rmse_trials: r
            .records
            .iter()
            .map(|(k, rec)| (k.to_string(), rec.rmse()))
            .collect(),
    });
    let uncertainty = res.uncertainty.as_ref().map(|(s, runs)| {
        let c428 = runs
            .first()
            .and_then(|u| u.conditions.as_ref())
            .and_then(|c| c.c428);
        UncertaintySummary {
            lambda_norm: s.lambda_norm,
            w_norm: s.w_norm,
            structure: structure_name(s.structure),
            seed: s.seed,
            runs: s.runs,
            condition_4_26: runs
                .iter()
                .map(|u| (r_key(u.r), u.conditions.as_ref().map(|c| c.c426)))
                .collect(),
            holds_4_26: runs
                .iter()
                .map(|u| (r_key(u.r), u.conditions.as_ref().map(|c| c.c426 < 1.0)))
                .collect(),
            condition_4_28: c428,
            holds_4_28: c428.map(|c| c < 1.0),
            beta_by_r: runs.iter().map(|u| (r_key(u.r), u.beta)).collect(),
            set_bound_by_r: runs.iter().map(|u| (r_key(u.r), u.set_bound)).collect(),
            robust_choice: fbilc::robust::robust_choice(runs)
                .map(|(r, set_bound)| RobustChoice { r, set_bound }),
            rmse_by_r: runs
                .iter()
                .map(|u| (r_key(u.r), u.band.clone().mean))
                .collect(),
            rmse_min_by_r: runs
                .iter()
                .map(|u| (r_key(u.r), u.band.clone().min))
                .collect(),
            rmse_max_by_r: runs
                .iter()
                .map(|u| (r_key(u.r), u.band.clone().max))
                .collect(),
            law_convergence: res.law_uncertainty.as_ref().map(law_set_summary),
        }
    });
    StudiesSummary {
        noise,
        step_disturbance,
        uncertainty,
        saturation_study,
    }
}

/// `measured_response`: robust monotone convergence from a measured
/// frequency response with error bounds (docs/robust-learning.md).
#[derive(Serialize)]
pub struct MeasuredResponseSummary {
    pub points: usize,
    pub f_min_hz: f64,
    pub f_max_hz: f64,
    /// The experiment's R: the largest worst-case contraction factor over
    /// the measured frequencies (null: the set reaches the loop's stability
    /// boundary), where, and whether it is below 1.
    pub r: f64,
    pub condition: Option<f64>,
    pub worst_f_hz: f64,
    pub holds: bool,
    /// The same for every R checked.
    pub condition_by_r: BTreeMap<String, Option<f64>>,
    pub holds_by_r: BTreeMap<String, bool>,
    /// The R with the smallest factor below 1 (null: no R checked
    /// guarantees convergence).
    pub robust_choice: Option<FrequencyChoice>,
    /// Frequencies whose measured set holds a plant on the loop's stability
    /// boundary (nothing is guaranteed there).
    pub unbounded_at_hz: Vec<f64>,
}

#[derive(Serialize)]
pub struct FrequencyChoice {
    pub r: f64,
    pub condition: f64,
}

pub fn measured_summary(m: &crate::config::MeasuredAnalysis) -> MeasuredResponseSummary {
    let finite = |v: f64| v.is_finite().then_some(v);
    MeasuredResponseSummary {
        points: m.points,
        f_min_hz: m.f_min_hz,
        f_max_hz: m.f_max_hz,
        r: m.configured.r,
        condition: finite(m.configured.sup),
        worst_f_hz: m.configured.worst_f_hz,
        holds: m.configured.holds,
        condition_by_r: m.by_r.iter().map(|c| (r_key(c.r), finite(c.sup))).collect(),
        holds_by_r: m.by_r.iter().map(|c| (r_key(c.r), c.holds)).collect(),
        robust_choice: m
            .choice
            .map(|(r, condition)| FrequencyChoice { r, condition }),
        unbounded_at_hz: m.configured.unbounded_at.clone(),
    }
}

/// One line on the measured-response check, for the printout and report.
pub fn measured_status(m: &crate::config::MeasuredAnalysis) -> String {
    let c = &m.configured;
    let verdict = if c.holds {
        format!(
            "monotone convergence guaranteed for R = {} (worst-case factor {:.4} at {:.3} Hz)",
            c.r, c.sup, c.worst_f_hz
        )
    } else if c.sup.is_finite() {
        format!(
            "monotone convergence NOT guaranteed for R = {} (worst-case factor {:.4} at {:.3} Hz)",
            c.r, c.sup, c.worst_f_hz
        )
    } else {
        format!(
            "monotone convergence NOT guaranteed for R = {}: the measured set reaches the loop's \
             stability boundary at {:.3} Hz",
            c.r, c.worst_f_hz
        )
    };
    let choice = match m.choice {
        Some((r, f)) => format!("robust_choice R = {r:.4e} (factor {f:.4})"),
        None => format!(
            "no R of the {} checked guarantees it (a phase error beyond 90 degrees, or a radius \
             above the response, cannot be bought with R; docs/robust-learning.md)",
            m.by_r.len()
        ),
    };
    format!(
        "measured response ({} points, {:.3}-{:.3} Hz, long-trial frequency condition): {verdict}; {choice}",
        m.points, m.f_min_hz, m.f_max_hz
    )
}

/// `uncertainty.law_convergence`.
fn law_set_summary(l: &fbilc::robust::LawSetConvergence) -> LawSetSummary {
    LawSetSummary {
        law: l.law,
        draws: l.draws,
        frequency_sup: l.frequency_sup.clone(),
        frequency_sup_max: l.frequency_sup.iter().copied().reduce(f64::max),
        lifted_norm: l.lifted.iter().map(|c| c.lifted_norm).collect(),
        spectral_radius: l.lifted.iter().map(|c| c.spectral_radius).collect(),
        monotone_draws: l.monotone_draws,
        notes: l.notes.clone(),
    }
}

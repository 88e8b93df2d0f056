//! What actuator saturation does to the paper's method (issue 13, item 3).
//!
//! The limit is set to `fraction` (about 70 %) of the peak input that
//! unconstrained learning needs on the experiment's loop without limits:
//! `u_max = -u_min = fraction * max_k max_t |u_k(t)|`. Then, for the same
//! number of trials:
//! - (a) unconstrained NOILC (3.5) while the drive clips the input, with no
//!   anti-windup, with clamping and with back-calculation
//!   ([`crate::plant::actuator`]);
//! - (b) constrained NOILC ([`crate::ilc::constrained`]), whose updates keep
//!   the limit on the predicted trial.
//!
//! A loop whose controller is not the PID (2.5) runs without the two
//! anti-windup cases (they are that PID's), and one learning at the
//! setpoint without the constrained case (its model is the plant input).
//!
//! Each case reports RMSE, `max |u|` and the clipped fraction per trial,
//! where its learning stalls (the first trial whose RMSE is not 1 % below
//! the one before) or diverges, and Algorithm 2's fits (literal (3.17) and
//! stability-constrained) on its last, possibly saturated, trial.

use crate::error::{Error, Result};
use crate::experiment::{CheckedExperiment, LearnerOptions};
use crate::fit::{fit_pid_constrained_on, FitOptions};
use crate::ilc::{run_ilc, Backend, Constraints, SimulatedPlant};
use crate::plant::{Actuator, AntiWindup};
use rayon::prelude::*;

/// The study's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SaturationStudy {
    /// `u_max` as a fraction of the unconstrained peak input, in `(0, 1]`.
    pub fraction: f64,
    /// Tracking time of the back-calculation case, seconds (default:
    /// `sqrt(Kd / Ki)` of the initial PID, or 1 s without I or D).
    pub tracking_time: Option<f64>,
}

impl SaturationStudy {
    /// 70 % of the peak input.
    pub fn paper() -> Self {
        Self {
            fraction: 0.7,
            tracking_time: None,
        }
    }

    /// Errors unless `0 < fraction <= 1` and a tracking time is positive.
    pub fn check(self) -> Result<Self> {
        if !(self.fraction > 0.0 && self.fraction <= 1.0) {
            return Err(Error::InvalidParameter {
                name: "fraction",
                reason: format!("must lie in (0, 1], got {}", self.fraction),
            });
        }
        if let Some(t) = self.tracking_time {
            if !(t.is_finite() && t > 0.0) {
                return Err(Error::InvalidParameter {
                    name: "tracking_time",
                    reason: format!("must be a positive number of seconds, got {t}"),
                });
            }
        }
        Ok(self)
    }
}

/// Algorithm 2 on a case's last trial.
#[derive(Debug, Clone, PartialEq)]
pub struct SaturatedFit {
    /// `[Kp, Ki, Kd]` of the fit, or why it failed.
    pub gains: std::result::Result<[f64; 3], String>,
    /// Largest closed-loop pole modulus with those gains.
    pub max_pole_radius: Option<f64>,
}

/// One learning run of the study.
#[derive(Debug, Clone, PartialEq)]
pub struct SaturationCase {
    /// `unlimited`, `clipped_none`, `clipped_clamping`,
    /// `clipped_back_calculation` or `constrained`.
    pub key: &'static str,
    /// Words for reports.
    pub label: &'static str,
    /// RMSE per trial (up to the divergence).
    pub rmse: Vec<f64>,
    /// `max |u(t)|` of the commanded input per trial.
    pub max_abs_u: Vec<f64>,
    /// Clipped fraction per trial.
    pub saturated_fraction: Vec<f64>,
    /// The first trial `k >= 1` whose RMSE is not 1 % below trial `k - 1`'s.
    pub stalled_at: Option<usize>,
    /// Why the run stopped early, if it did.
    pub diverged: Option<String>,
    /// The literal fit (3.17) of the last trial.
    pub literal: SaturatedFit,
    /// The stability-constrained fit of the last trial.
    pub constrained: SaturatedFit,
}

/// The study's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct SaturationResult {
    /// The unconstrained peak input `max_k max_t |u_k(t)|`.
    pub peak_input: f64,
    /// The limits used.
    pub limits: Actuator,
    /// The back-calculation case's tracking time, seconds.
    pub tracking_time: f64,
    /// The runs, in the order of the module docs (unlimited first).
    pub cases: Vec<SaturationCase>,
}

fn fit_of<T>(r: Result<T>, gains: impl Fn(&T) -> ([f64; 3], f64)) -> SaturatedFit {
    match r {
        Ok(f) => {
            let (g, rho) = gains(&f);
            SaturatedFit {
                gains: Ok(g),
                max_pole_radius: Some(rho),
            }
        }
        Err(e) => SaturatedFit {
            gains: Err(e.to_string()),
            max_pole_radius: None,
        },
    }
}

/// What one case's learning produced: the run (or why it stopped) and per
/// trial `(RMSE, max |u|, saturated fraction)`.
type Run = (Result<crate::ilc::IlcSolution>, Vec<(f64, f64, f64)>);

/// One case: its key, label, the drive's limits and the learning's constraints.
type Spec = (&'static str, &'static str, Option<Actuator>, Constraints);

/// Learns on `exp` behind the drive `limits`, keeping each trial's figures.
fn learn_behind(
    exp: &CheckedExperiment,
    limits: Option<Actuator>,
    constraints: Constraints,
) -> Result<Run> {
    let act = exp.actual_loop().linear().with_actuator(limits)?;
    // Beyond the paper: the linear-time backend when the weights allow
    // (equal to the dense update to 1e-9, crate::ilc::riccati).
    let learner = exp.learner_with(LearnerOptions {
        backend: Some(Backend::Auto),
        actuator: Some(limits),
        constraints: Some(constraints),
        ..LearnerOptions::default()
    })?;
    let mut records = Vec::new();
    let mut keep = |_: &crate::ilc::TrialStats, r: &crate::plant::TrialRecord| {
        records.push((r.rmse(), r.max_abs_u(), r.saturated_fraction()));
    };
    let mut plant = SimulatedPlant::new(act, exp.y_d().to_vec())?;
    let sol = run_ilc(
        &learner,
        &mut plant,
        exp.u0().to_vec(),
        exp.trials,
        &mut keep,
    );
    Ok((sol, records))
}

/// The five cases of the module docs for the limit `base` (`|u| <= u_max`).
fn specs(base: Actuator, tracking_time: f64) -> [Spec; 5] {
    let with = |aw| Actuator {
        anti_windup: aw,
        ..base
    };
    [
        ("unlimited", "no limit (reference)", None, Constraints::None),
        (
            "clipped_none",
            "(a) clipped, no anti-windup",
            Some(base),
            Constraints::None,
        ),
        (
            "clipped_clamping",
            "(a) clipped, clamping",
            Some(with(AntiWindup::Clamping)),
            Constraints::None,
        ),
        (
            "clipped_back_calculation",
            "(a) clipped, back-calculation",
            Some(with(AntiWindup::BackCalculation { tracking_time })),
            Constraints::None,
        ),
        (
            "constrained",
            "(b) constrained NOILC",
            Some(base),
            Constraints::Exact,
        ),
    ]
}

/// One case's outcome from its run: the figures per trial and Algorithm 2
/// (literal and constrained) on its last trial.
fn case_of(exp: &CheckedExperiment, spec: &Spec, run: Run) -> Result<SaturationCase> {
    let (key, label, _, _) = *spec;
    let (sol, records) = run;
    let (diverged, last) = match sol {
        Ok(s) => (None, Some(s.last)),
        Err(Error::Diverged { trial, detail }) => (Some(format!("trial {trial}: {detail}")), None),
        Err(e) => return Err(e),
    };
    let rmse: Vec<f64> = records.iter().map(|r| r.0).collect();
    let stalled_at = (1..rmse.len()).find(|&k| rmse[k] > 0.99 * rmse[k - 1]);
    let constraints = exp.fit.constrained.unwrap_or_default();
    let (literal, constrained) = match &last {
        Some(last) => (
            fit_of(
                crate::fit::learned_pid_literal_on(exp.actual_loop(), last),
                |f| (f.fit.gains.to_array(), f.max_pole_radius),
            ),
            fit_of(
                fit_pid_constrained_on(
                    exp.actual_loop(),
                    &last.u_applied,
                    &last.e,
                    exp.pid,
                    &constraints,
                    &FitOptions::default(),
                ),
                |f| (f.pid.gains.to_array(), f.pid.max_pole_radius),
            ),
        ),
        None => {
            let none = SaturatedFit {
                gains: Err("the run diverged".into()),
                max_pole_radius: None,
            };
            (none.clone(), none)
        }
    };
    Ok(SaturationCase {
        key,
        label,
        max_abs_u: records.iter().map(|r| r.1).collect(),
        saturated_fraction: records.iter().map(|r| r.2).collect(),
        rmse,
        stalled_at,
        diverged,
        literal,
        constrained,
    })
}

/// Runs the study on `exp`'s loop, reference, weights and trial count (its
/// own limits, if any, are replaced by the study's).
pub fn run_saturation(
    exp: &CheckedExperiment,
    study: &SaturationStudy,
) -> Result<SaturationResult> {
    let study = &study.check()?;
    let (free, free_records) = learn_behind(exp, None, Constraints::None)?;
    let free = free?;
    let peak_input = free_records.iter().fold(0.0f64, |m, r| m.max(r.1));
    if peak_input <= 0.0 || peak_input.is_nan() {
        return Err(Error::InvalidParameter {
            name: "fraction",
            reason: "the unconstrained learning needs no input at all: nothing to saturate".into(),
        });
    }
    let u_max = study.fraction * peak_input;
    let tracking_time = study.tracking_time.unwrap_or_else(|| {
        let g = exp.pid;
        if g.ki != 0.0 && g.kd != 0.0 {
            (g.kd / g.ki).abs().sqrt()
        } else {
            1.0
        }
    });
    let base = Actuator {
        u_min: -u_max,
        u_max,
        rate_max: None,
        anti_windup: AntiWindup::None,
    }
    .check()?;
    // Clamping and back-calculation are the PID (2.5)'s anti-windup, and
    // constrained NOILC models the plant input as the learned signal plus a
    // sampled controller's output: a loop without them runs the other cases.
    let nominal = exp.nominal_loop();
    if nominal.is_continuous() {
        return Err(Error::InvalidParameter {
            name: "saturation_study",
            reason:
                "a loop closed in continuous time has no model of a limited drive (no ODE solver): \
                     the study cannot limit it"
                    .into(),
        });
    }
    let paper_pid = nominal.pid_gains().is_some();
    let input = nominal.injection() == crate::plant::closed_loop::Injection::Input;
    let all = specs(base, tracking_time);
    let kept: Vec<&Spec> = all
        .iter()
        .filter(|s| match s.0 {
            "clipped_clamping" | "clipped_back_calculation" => paper_pid,
            "constrained" => input,
            _ => true,
        })
        .collect();
    let cases = kept
        .par_iter()
        .copied()
        .enumerate()
        .map(|(i, spec)| {
            let run = if i == 0 {
                (Ok(free.clone()), free_records.clone())
            } else {
                learn_behind(exp, spec.2, spec.3)?
            };
            case_of(exp, spec, run)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(SaturationResult {
        peak_input,
        limits: base,
        tracking_time,
        cases,
    })
}

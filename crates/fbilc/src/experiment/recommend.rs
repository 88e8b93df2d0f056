//! The recommendation policy: which learned PID fbilc recommends deploying,
//! with the evidence for it and the warnings that go with every fit.
//!
//! Candidates are the feasible constrained fits (the main one and the
//! comparison sets); each is run through the *nominal* loop on the known
//! task with no feedforward (3.21). The recommendation is the candidate with
//! the smallest RMSE there; if there is none, or none tracks better than the
//! initial PID, it is the initial PID, and a warning says why. The paper's
//! literal fit (3.17) is always judged and reported, never recommended.

use super::analysis::ControllerAnalysis;
use super::id::ControllerId;
use super::settings::CheckedExperiment;
use super::tasks::{run_task, ReferenceFeedforward};
use super::warning::{Gain, Warning};
use crate::error::Result;
use crate::fit::{ConstrainedFit, FitConstraints, LearnedPid};
use crate::plant::{Disturbances, PidGains};

/// Gain margins below this (as `|ln GM| < ln 2`) are warned about.
pub const GAIN_MARGIN_WARNING: f64 = 2.0;

/// Phase margins below this many degrees are warned about.
pub const PHASE_MARGIN_WARNING_DEG: f64 = 30.0;

/// The learned PID fbilc recommends deploying, with the evidence for it
/// (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Recommendation {
    /// Which controller.
    pub id: ControllerId,
    /// Its gains.
    pub gains: PidGains,
    /// Its loop on the nominal model: poles and margins.
    pub analysis: ControllerAnalysis,
    /// RMSE on the known task through the nominal model, no feedforward.
    pub known_task_rmse: Option<f64>,
    /// The initial PID's RMSE there.
    pub initial_pid_known_task_rmse: Option<f64>,
    /// The ILC's RMSE in its last trial (with its learned feedforward).
    pub ilc_final_rmse: f64,
    /// What a user must know before deploying it.
    pub warnings: Vec<Warning>,
    /// Every learned PID's RMSE on the known task through the nominal
    /// model, no feedforward (`None`: diverged), by controller.
    pub evaluations: Vec<(ControllerId, Option<f64>)>,
}

/// Warnings per learned PID.
pub type FitWarnings = Vec<(ControllerId, Vec<Warning>)>;

/// Warnings about one PID: instability, negative gains, tracking worse than
/// the initial PID, margins below [`GAIN_MARGIN_WARNING`] and
/// [`PHASE_MARGIN_WARNING_DEG`].
pub fn pid_warnings(
    id: ControllerId,
    analysis: &ControllerAnalysis,
    known_task_rmse: Option<f64>,
    initial_rmse: Option<f64>,
) -> Vec<Warning> {
    let mut w = Vec::new();
    if !analysis.stable() {
        w.push(Warning::Unstable {
            controller: id,
            radius: analysis.max_pole_radius,
        });
    }
    let g = analysis.gains;
    for (gain, value) in [(Gain::Kp, g.kp), (Gain::Ki, g.ki), (Gain::Kd, g.kd)] {
        if value < 0.0 {
            w.push(Warning::NegativeGain {
                controller: id,
                gain,
                value,
            });
        }
    }
    if let (Some(rmse), Some(initial_rmse)) = (known_task_rmse, initial_rmse) {
        if rmse > initial_rmse {
            w.push(Warning::WorseThanInitial {
                controller: id,
                rmse,
                initial_rmse,
            });
        }
    }
    if analysis.stable() {
        if let Some(gm) = analysis.margins.gain_margin {
            if gm.ln().abs() < GAIN_MARGIN_WARNING.ln() {
                w.push(Warning::LowGainMargin {
                    controller: id,
                    gain_margin: gm,
                    min: GAIN_MARGIN_WARNING,
                });
            }
        }
        if let Some(pm) = analysis.margins.phase_margin_deg {
            if pm < PHASE_MARGIN_WARNING_DEG {
                w.push(Warning::LowPhaseMargin {
                    controller: id,
                    phase_margin_deg: pm,
                    min_deg: PHASE_MARGIN_WARNING_DEG,
                });
            }
        }
    }
    w
}

/// A judged candidate: its identity, gains, loop and known-task RMSE.
type Candidate = (ControllerId, PidGains, ControllerAnalysis, Option<f64>);

/// The learned PIDs of one trial, as [`recommend`] judges them.
pub(crate) struct Fits<'a> {
    pub literal: &'a Result<LearnedPid>,
    pub constrained: &'a Option<Result<ConstrainedFit>>,
    pub variants: &'a [(FitConstraints, Result<ConstrainedFit>)],
}

/// The recommendation and the per-fit warnings (see the module docs).
pub(crate) fn recommend(
    exp: &CheckedExperiment,
    y_d: &[f64],
    ilc_final_rmse: f64,
    fits: Fits<'_>,
) -> Result<(Recommendation, FitWarnings)> {
    let on_nominal = |g: PidGains| -> Result<Option<f64>> {
        let cl = exp.nominal_loop().with_gains(g)?;
        let none = ReferenceFeedforward::None;
        Ok(run_task(&cl, &none, y_d, None, &Disturbances::none())?.rmse)
    };
    let initial_rmse = on_nominal(exp.pid)?;
    let mut fit_warnings = Vec::new();
    let mut evaluations = Vec::new();
    let mut candidates: Vec<Candidate> = Vec::new();
    let mut infeasible = Vec::new();
    if let Ok(l) = fits.literal {
        let id = ControllerId::LearnedLiteral;
        let a = ControllerAnalysis::on(id, exp.nominal_loop(), l.fit.gains)?;
        let rmse = on_nominal(l.fit.gains)?;
        evaluations.push((id, rmse));
        fit_warnings.push((id, pid_warnings(id, &a, rmse, initial_rmse)));
    }
    let constrained = fits
        .constrained
        .iter()
        .map(|f| (ControllerId::LearnedConstrained, f))
        .chain(
            fits.variants
                .iter()
                .map(|(c, f)| (ControllerId::LearnedConstrainedVariant(*c), f)),
        );
    for (id, f) in constrained {
        match f {
            Ok(f) => {
                let a = ControllerAnalysis::on(id, exp.nominal_loop(), f.pid.gains)?;
                let rmse = on_nominal(f.pid.gains)?;
                evaluations.push((id, rmse));
                fit_warnings.push((id, pid_warnings(id, &a, rmse, initial_rmse)));
                candidates.push((id, f.pid.gains, a, rmse));
            }
            Err(e) => {
                fit_warnings.push((
                    id,
                    vec![Warning::FitFailed {
                        controller: id,
                        error: e.clone(),
                    }],
                ));
                infeasible.push(id);
            }
        }
    }
    let mut warnings = Vec::new();
    if fits.constrained.is_none() {
        warnings.push(Warning::NoConstrainedFit);
    }
    for id in infeasible {
        warnings.push(Warning::Infeasible { controller: id });
    }
    let choice = choose(
        &candidates,
        initial_rmse,
        fits.constrained.is_some(),
        &mut warnings,
    );
    let (id, gains, analysis, known_task_rmse) = match choice {
        Some(c) => c,
        None => (
            ControllerId::InitialPid,
            exp.pid,
            ControllerAnalysis::on(ControllerId::InitialPid, exp.nominal_loop(), exp.pid)?,
            initial_rmse,
        ),
    };
    warnings.extend(pid_warnings(id, &analysis, known_task_rmse, initial_rmse));
    if let Ok(l) = fits.literal {
        if !l.stable {
            warnings.push(Warning::LiteralUnstable {
                radius: l.max_pole_radius,
            });
        }
    }
    Ok((
        Recommendation {
            id,
            gains,
            analysis,
            known_task_rmse,
            initial_pid_known_task_rmse: initial_rmse,
            ilc_final_rmse,
            warnings,
            evaluations,
        },
        fit_warnings,
    ))
}

/// The stable candidate that tracks best, if it tracks better than the
/// initial PID; otherwise `None`, with a warning saying why.
fn choose(
    candidates: &[Candidate],
    initial_rmse: Option<f64>,
    constrained_asked: bool,
    warnings: &mut Vec<Warning>,
) -> Option<Candidate> {
    let best = candidates
        .iter()
        .filter(|(_, _, a, r)| a.stable() && r.is_some())
        .min_by(|x, y| x.3.partial_cmp(&y.3).unwrap_or(std::cmp::Ordering::Equal));
    match best {
        Some(c) if c.3.zip(initial_rmse).is_some_and(|(r, i)| r < i) => Some(c.clone()),
        Some((id, _, _, r)) => {
            warnings.push(Warning::BestNotBetter {
                controller: *id,
                rmse: *r,
                initial_rmse,
            });
            None
        }
        None if constrained_asked => {
            warnings.push(Warning::NoneFeasible);
            None
        }
        None => None,
    }
}

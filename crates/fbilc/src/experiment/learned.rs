//! Algorithm 2 on a learned trial, every way the experiment asks for: the
//! literal and constrained PID fits, the recommendation, the learned
//! feedforward `F` and the learned 2-DOF controller built from them. What
//! [`crate::experiment::run_experiment`] reports and the rig's `fit-pid`
//! prints.

use super::id::ControllerId;
use super::recommend::{recommend, FitWarnings, Fits, Recommendation};
use super::settings::CheckedExperiment;
use super::tasks::{run_task, ReferenceFeedforward};
use super::warning::Warning;
use crate::error::{Error, Result};
use crate::fit::feedforward::{
    fit_feedforward, FeedforwardFit, FeedforwardSettings, FeedforwardWarning, FitData,
    LearnedFeedforward, TrialData,
};
use crate::fit::LearnedPid;
use crate::fit::{
    analyse_fit_on, fit_pid_constrained_on, fit_pid_on, ConstrainedFit, FitConstraints,
};
use crate::plant::{ClosedLoop, Disturbances, PidGains};
use rayon::prelude::*;

/// Algorithm 2 on a learned trial with the recommendation and the learned
/// feedforward (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedPids {
    /// The literal fit (3.17) on the actual plant, or why it failed.
    pub literal: Result<LearnedPid>,
    /// The constrained fit under the main constraints, when asked for.
    pub constrained: Option<Result<ConstrainedFit>>,
    /// The constrained fits under the comparison constraint sets.
    pub constrained_variants: Vec<(FitConstraints, Result<ConstrainedFit>)>,
    /// The PID to deploy.
    pub recommended: Recommendation,
    /// Warnings per learned PID.
    pub fit_warnings: FitWarnings,
    /// The learned feedforward `F`, when asked for, or why it failed.
    pub feedforward: Option<Result<FeedforwardFit>>,
    /// The learned 2-DOF controller: the recommended PID with `F`.
    pub two_dof: Option<TwoDof>,
}

/// The learned two-degree-of-freedom controller `u = F(y_d) + C (y_d − y)`.
#[derive(Debug, Clone, PartialEq)]
pub struct TwoDof {
    /// The PID `C` (the recommended one).
    pub gains: PidGains,
    /// Which PID that is.
    pub pid_id: ControllerId,
    /// The feedforward `F`.
    pub feedforward: LearnedFeedforward,
    /// RMSE on the known task through the nominal model (`None`: diverged).
    pub known_task_rmse: Option<f64>,
}

/// One learned trial: what Algorithm 2 and the feedforward fit read.
#[derive(Debug, Clone, Copy)]
pub struct LearnedTrial<'a> {
    /// The known task `y_d(0..N)`.
    pub y_d: &'a [f64],
    /// Total input `u(0..N)` (at least `0..N−1` for the feedforward).
    pub u: &'a [f64],
    /// Measured error `e(0..N)`.
    pub e: &'a [f64],
    /// Applied feedforward `u_ff(0..N−1)`.
    pub u_ff: &'a [f64],
    /// The ILC's RMSE in that trial.
    pub ilc_final_rmse: f64,
}

/// Fits the learned PIDs to a trial's total input `u(0..N)` and error
/// `e(0..N)` and recommends one (see [`Recommendation`]); `y_d` is the known
/// task the candidates are judged on. With `exp.feedforward`, also fits `F`
/// ([`crate::fit::feedforward`]) and forms the 2-DOF controller.
pub fn learn_pids(exp: &CheckedExperiment, trial: &LearnedTrial<'_>) -> Result<LearnedPids> {
    let LearnedTrial {
        y_d,
        u,
        e,
        u_ff: _,
        ilc_final_rmse,
    } = *trial;
    let base = exp.actual_loop();
    let literal = fit_pid_on(base, u, e).and_then(|f| analyse_fit_on(base, f));
    let fit_with =
        |c: &FitConstraints| fit_pid_constrained_on(base, u, e, exp.pid, c, &exp.fit.options);
    // The main fit and the comparison fits are independent searches: run
    // them in parallel, collected in order (the same numbers on any number
    // of threads).
    let sets: Vec<FitConstraints> = match &exp.fit.constrained {
        Some(main) => std::iter::once(*main)
            .chain(exp.fit.compare.iter().copied())
            .collect(),
        None => Vec::new(),
    };
    let (mut fits, ff_fits): (Vec<Result<ConstrainedFit>>, _) = rayon::join(
        || sets.par_iter().map(&fit_with).collect(),
        || {
            exp.feedforward
                .as_ref()
                .map(|settings| feedforward_fits(exp, trial, settings))
        },
    );
    let constrained_variants: Vec<(FitConstraints, Result<ConstrainedFit>)> = if fits.is_empty() {
        Vec::new()
    } else {
        sets[1..].iter().copied().zip(fits.drain(1..)).collect()
    };
    let constrained = fits.pop();
    let (mut recommended, fit_warnings) = recommend(
        exp,
        y_d,
        ilc_final_rmse,
        Fits {
            literal: &literal,
            constrained: &constrained,
            variants: &constrained_variants,
        },
    )?;
    let (feedforward, two_dof) = match (&exp.feedforward, ff_fits) {
        (Some(settings), Some(fits)) => {
            learn_feedforward(exp, trial, settings, &mut recommended, fits?)?
        }
        _ => (None, None),
    };
    Ok(LearnedPids {
        literal,
        constrained,
        constrained_variants,
        recommended,
        fit_warnings,
        feedforward,
        two_dof,
    })
}

/// The fits of `F` for every data source asked for (both when
/// `settings.data` is `None`), in parallel: they need only the trial, so
/// they run beside the PID fits.
fn feedforward_fits(
    exp: &CheckedExperiment,
    trial: &LearnedTrial<'_>,
    settings: &FeedforwardSettings,
) -> Result<Vec<Result<FeedforwardFit>>> {
    let y_d = trial.y_d;
    crate::error::check_len("error e", trial.e, y_d.len())?;
    let y: Vec<f64> = y_d.iter().zip(trial.e).map(|(r, e)| r - e).collect();
    let r = exp.nominal_loop().relative_degree(y_d.len() - 1)?;
    let data = TrialData {
        y_d,
        y: &y,
        u: trial.u,
        u_ff: trial.u_ff,
        ts: exp.ts(),
    };
    Ok(fit_each_source(&data, r, settings))
}

/// `F` fitted to `data` from every source `settings.data` asks for (both
/// when it is `None`), in parallel and collected in order.
fn fit_each_source(
    data: &TrialData<'_>,
    relative_degree: usize,
    settings: &FeedforwardSettings,
) -> Vec<Result<FeedforwardFit>> {
    let sources: Vec<FitData> = match settings.data {
        Some(d) => vec![d],
        None => vec![FitData::Measured, FitData::Reference],
    };
    sources
        .par_iter()
        .map(|&d| {
            fit_feedforward(
                data,
                relative_degree,
                &FeedforwardSettings {
                    data: Some(d),
                    ..*settings
                },
            )
        })
        .collect()
}

/// The fit of `F` kept, with its 2-DOF RMSE, and the first failure.
type Best = (Option<(Option<f64>, FeedforwardFit)>, Option<Error>);

/// Of the fits of `F`, the one whose 2-DOF controller `F + PID` tracks
/// `y_d` better through `cl` (a diverged run loses to any finite one), with
/// its RMSE (`None`: diverged); the first failure when a fit failed. When
/// both sources were tried (`settings.data` is `None`) and one failed, the
/// fit kept says so.
fn best_on_loop(
    cl: &ClosedLoop,
    y_d: &[f64],
    settings: &FeedforwardSettings,
    fits: Vec<Result<FeedforwardFit>>,
) -> Result<Best> {
    let mut best: Option<(Option<f64>, FeedforwardFit)> = None;
    let mut first_err = None;
    for fit in fits {
        match fit {
            Ok(f) => {
                let ff = ReferenceFeedforward::Learned(f.feedforward.clone());
                let out = run_task(cl, &ff, y_d, None, &Disturbances::none())?;
                let better = match &best {
                    None => true,
                    Some((b, _)) => match (out.rmse, b) {
                        (Some(x), Some(y)) => x < *y,
                        (Some(_), None) => true,
                        _ => false,
                    },
                };
                if better {
                    best = Some((out.rmse, f));
                }
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    if let (Some((_, fit)), Some(error), None) = (&mut best, &first_err, settings.data) {
        fit.warnings.push(FeedforwardWarning::OtherSourceFailed {
            error: error.clone(),
        });
    }
    Ok((best, first_err))
}

/// `F` fitted to one trial of `cl` and judged on it: what
/// [`fit_feedforward_on_loop`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopFeedforward {
    /// The fit kept (its warnings include the other source's failure).
    pub fit: FeedforwardFit,
    /// RMSE of `F + PID` on the trial's reference through `cl` (`None`:
    /// diverged).
    pub two_dof_rmse: Option<f64>,
    /// RMSE of the PID alone there (`None`: diverged).
    pub pid_rmse: Option<f64>,
    /// What the user should know: the 2-DOF controller tracks worse than the
    /// PID alone, or diverges.
    pub warnings: Vec<Warning>,
}

/// The learned feedforward `F` of a trial run on `cl`, chosen as the CLI
/// chooses it: the relative degree (so the preview) from the loop, and with
/// `settings.data = None` both data sources fitted and the one whose 2-DOF
/// controller tracks the trial's reference better through `cl` kept.
pub fn fit_feedforward_on_loop(
    cl: &ClosedLoop,
    trial: &TrialData<'_>,
    settings: &FeedforwardSettings,
) -> Result<LoopFeedforward> {
    let y_d = trial.y_d;
    crate::error::check_reference_len(y_d)?;
    if (trial.ts - cl.ts()).abs() > 1e-12 * cl.ts() {
        return Err(Error::SampleTimeMismatch {
            left: cl.ts(),
            right: trial.ts,
        });
    }
    let r = cl.relative_degree(y_d.len() - 1)?;
    let fits = fit_each_source(trial, r, settings);
    let (best, first_err) = best_on_loop(cl, y_d, settings, fits)?;
    let Some((two_dof_rmse, fit)) = best else {
        return Err(first_err.expect("one source was tried"));
    };
    let pid_rmse = run_task(
        cl,
        &ReferenceFeedforward::None,
        y_d,
        None,
        &Disturbances::none(),
    )?
    .rmse;
    let mut warnings = Vec::new();
    match (two_dof_rmse, pid_rmse) {
        (Some(a), Some(b)) if a > b => warnings.push(Warning::TwoDofWorse {
            rmse: a,
            pid_rmse: b,
        }),
        (None, _) => warnings.push(Warning::TwoDofDiverges),
        _ => {}
    }
    Ok(LoopFeedforward {
        fit,
        two_dof_rmse,
        pid_rmse,
        warnings,
    })
}

/// Keeps the fit of `F` (of [`feedforward_fits`]) whose 2-DOF controller
/// tracks the known task better through the nominal loop and forms the
/// 2-DOF controller with the recommended PID; warnings go to the
/// recommendation.
fn learn_feedforward(
    exp: &CheckedExperiment,
    trial: &LearnedTrial<'_>,
    settings: &FeedforwardSettings,
    recommended: &mut Recommendation,
    fits: Vec<Result<FeedforwardFit>>,
) -> Result<(Option<Result<FeedforwardFit>>, Option<TwoDof>)> {
    let y_d = trial.y_d;
    let cl = exp.nominal_loop().with_gains(recommended.gains)?;
    let (best, first_err) = best_on_loop(&cl, y_d, settings, fits)?;
    let Some((rmse, fit)) = best else {
        let e = first_err.expect("one source was tried");
        recommended
            .warnings
            .push(Warning::NoFeedforward { error: e.clone() });
        return Ok((Some(Err(e)), None));
    };
    if let (Some(a), Some(b)) = (rmse, recommended.known_task_rmse) {
        if a > b {
            recommended.warnings.push(Warning::TwoDofWorse {
                rmse: a,
                pid_rmse: b,
            });
        }
    }
    if rmse.is_none() {
        recommended.warnings.push(Warning::TwoDofDiverges);
    }
    let two_dof = TwoDof {
        gains: recommended.gains,
        pid_id: recommended.id,
        feedforward: fit.feedforward.clone(),
        known_task_rmse: rmse,
    };
    Ok((Some(Ok(fit)), Some(two_dof)))
}

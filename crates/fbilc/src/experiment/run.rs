//! The whole pipeline of Section 5.2 as one call: analyse the initial loop,
//! learn for `kappa` trials (Algorithm 1), fit the learned PIDs
//! (Algorithm 2), run the baselines when asked, and run every controller
//! on every task (3.21).

use super::analysis::{analyse_loop, ControllerAnalysis, LoopAnalysis};
use super::export::{export_feedforward, ExportedFeedforward};
use super::id::ControllerId;
use super::learned::{learn_pids, LearnedPids, LearnedTrial, TwoDof};
use super::recommend::{FitWarnings, Recommendation};
use super::settings::{CheckedExperiment, ComparisonSettings};
use super::tasks::{relearn, run_task, transfer_warnings, ReferenceFeedforward, TaskResult};
use super::warning::Warning;
use crate::baselines::{
    run_dl_ift, run_ift, run_pid_ilc, ultimate_gain, zn_gains, PidIlcSettings, TuningResult,
    UltimateGain, ZnRule,
};
use crate::error::{Error, Result};
use crate::fit::feedforward::FeedforwardFit;
use crate::fit::{best_tracking_pid, ConstrainedFit, ConstrainedPid, FitConstraints, LearnedPid};
use crate::ilc::guard::{run_guarded, Guard, GuardSettings, TrialCheck};
use crate::ilc::{run_ilc, IlcSolution, Observer, SimulatedPlant};
use crate::plant::{Disturbances, PidGains};
use rayon::prelude::*;

/// Outcomes of the baselines; each is the method's result or why it failed.
#[derive(Debug, Clone, PartialEq)]
pub struct ComparisonResult {
    /// Ziegler-Nichols on the actual plant: ultimate gain and PID gains.
    pub zn: std::result::Result<(UltimateGain, PidGains), Error>,
    /// IFT.
    pub ift: std::result::Result<TuningResult, Error>,
    /// DL-IFT.
    pub dl_ift: std::result::Result<TuningResult, Error>,
    /// PID-type ILC.
    pub pid_ilc: std::result::Result<TuningResult, Error>,
}

/// The outcome of [`run_experiment`].
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentResult {
    /// The initial loop and lifted problem.
    pub analysis: LoopAnalysis,
    /// Algorithm 1's trials.
    pub solution: IlcSolution,
    /// Algorithm 2's literal fit, or why it failed.
    pub literal: std::result::Result<LearnedPid, Error>,
    /// The constrained fit, when asked for, or why none was found.
    pub constrained: Option<std::result::Result<ConstrainedFit, Error>>,
    /// Constrained fits for the comparison constraint sets.
    pub constrained_variants: Vec<(FitConstraints, std::result::Result<ConstrainedFit, Error>)>,
    /// The model-based reference, when asked for.
    pub model_based: Option<std::result::Result<ConstrainedPid, Error>>,
    /// Every controller that was run on the tasks, in task order.
    pub controllers: Vec<ControllerAnalysis>,
    /// The Section 5.3 baselines, when asked for.
    pub comparison: Option<ComparisonResult>,
    /// Every controller on every task.
    pub tasks: Vec<TaskResult>,
    /// The PID to deploy, with its evidence and warnings (`None` for a loop
    /// other than the paper's, [`CheckedExperiment::is_paper_loop`]: only
    /// its feedforward is learned, and `literal` says why).
    pub recommended: Option<Recommendation>,
    /// Warnings about each learned PID (the literal fit included).
    pub fit_warnings: FitWarnings,
    /// The learned feedforward `F`, when asked for, or why it failed.
    pub feedforward: Option<std::result::Result<FeedforwardFit, Error>>,
    /// The learned 2-DOF controller (recommended PID + `F`).
    pub two_dof: Option<TwoDof>,
    /// Tasks on which the 2-DOF controller tracks worse than its PID alone.
    pub transfer_warnings: Vec<Warning>,
    /// The next feedforward as exported for a drive: NOILC's terminal
    /// region held ([`super::export`]).
    pub exported: ExportedFeedforward,
    /// What the guard saw and did on every trial (`None`: plain NOILC,
    /// [`crate::ilc::guard::GuardSettings::paper`], or a classic law).
    pub guard: Option<GuardRun>,
    /// The classic law's run and convergence (`None`: NOILC).
    pub law: Option<LawRun>,
    /// `law_comparison`'s runs, in its order (empty: none asked).
    pub law_comparison: Vec<super::LawComparison>,
}

/// A classic law's run ([`crate::ilc::laws`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LawRun {
    /// The law.
    pub law: crate::ilc::laws::Law,
    /// Plant runs and notes.
    pub outcome: crate::ilc::laws::LawOutcome,
    /// Convergence on the model (`None` above
    /// [`crate::ilc::laws::LIFTED_ANALYSIS_MAX`] samples).
    pub convergence: Option<crate::ilc::laws::Convergence>,
    /// The same on the actual loop, when it differs from the model.
    pub on_actual: Option<crate::ilc::laws::Convergence>,
}

/// The guard's record of a run ([`crate::ilc::guard`]).
#[derive(Debug, Clone, PartialEq)]
pub struct GuardRun {
    /// The settings it ran with.
    pub settings: GuardSettings,
    /// Whether the model was corrected from the trials.
    pub corrects_model: bool,
    /// Each trial's check (the last keeps its series and model).
    pub checks: Vec<TrialCheck>,
    /// Reverts to the best trial.
    pub reverts: usize,
    /// The best trial (by measured error).
    pub best_trial: Option<usize>,
    /// The noise estimate the guard kept.
    pub sigma: Option<f64>,
}

/// A controller run on the tasks: its identity, gains and reference feedforward.
type Controller = (ControllerId, PidGains, ReferenceFeedforward);

/// Algorithm 1 with a classic law, and the law's convergence on the model
/// (and on the actual loop when it differs).
fn run_with_law<O: Observer>(
    exp: &CheckedExperiment,
    law: &crate::ilc::laws::Law,
    learner: &crate::ilc::NoilcLearner,
    plant: &mut SimulatedPlant<'_>,
    u0: Vec<f64>,
    observer: &mut O,
) -> Result<(IlcSolution, LawRun)> {
    use crate::ilc::laws::{lifted_iteration_on, run_law, LIFTED_ANALYSIS_MAX};
    let (nominal, actual) = (exp.nominal_loop().linear(), exp.actual_loop().linear());
    let y_d = exp.y_d();
    let n = y_d.len() - 1;
    // Convergence before trial 0: the figures name a divergence.
    let analyse = |on: &crate::plant::ClosedLoop| {
        (n <= LIFTED_ANALYSIS_MAX)
            .then(|| lifted_iteration_on(&nominal, on, n, law))
            .transpose()
    };
    let convergence = analyse(&nominal)?;
    let on_actual = if exp.nominal != exp.actual {
        analyse(&actual)?
    } else {
        None
    };
    let (sol, mut outcome) = run_law(
        law, learner, &nominal, &actual, y_d, plant, u0, exp.trials, observer,
    )
    .map_err(|e| match (e, &convergence) {
        (Error::Diverged { trial, detail }, Some(c)) => Error::Diverged {
            trial,
            detail: format!(
                "{detail}; law {} on the model: ||T||_2 = {:.6}, spectral radius {:.6} (at or \
                 above 1: no convergence; a smaller step or gain, or a stronger Q)",
                c.law, c.lifted_norm, c.spectral_radius
            ),
        },
        (e, _) => e,
    })?;
    if !exp.guard.is_plain() {
        outcome.notes.push(format!(
            "law = \"{}\": the learning guard (safeguard, model correction, noise gain) acts on \
             NOILC only; this law ran as specified",
            law.name()
        ));
    }
    Ok((
        sol,
        LawRun {
            law: *law,
            outcome,
            convergence,
            on_actual,
        },
    ))
}

/// Runs Algorithm 1 on the actual plant, Algorithm 2, the baselines when
/// asked, and every controller on every task.
pub fn run_experiment<O: Observer>(
    exp: &CheckedExperiment,
    observer: &mut O,
) -> Result<ExperimentResult> {
    let learner = exp.learner()?;
    exp.actual_loop().require_stable()?;
    let y_d = exp.y_d();
    let mut plant = SimulatedPlant::new(exp.actual_loop().clone(), y_d.to_vec())?;
    // The loop analysis (poles, beta, cond(G_d)) needs no trial: it runs on
    // another thread while the trials run on this one (the observer stays here).
    let mut analysis = None;
    let run = rayon::in_place_scope(|s| {
        s.spawn(|_| analysis = Some(analyse_loop(exp.nominal_loop(), &learner, y_d)));
        let u0 = exp.u0().to_vec();
        if let Some(law) = &exp.law {
            return run_with_law(exp, law, &learner, &mut plant, u0, observer)
                .map(|(s, l)| (s, None, Some(l)));
        }
        if exp.guard.is_plain() {
            return run_ilc(&learner, &mut plant, u0, exp.trials, observer)
                .map(|s| (s, None, None));
        }
        let guard = Guard::new(&learner, exp.nominal_loop(), exp.guard);
        let (sol, checks, state) = run_guarded(&guard, &mut plant, u0, exp.trials, observer)?;
        Ok((
            sol,
            Some(GuardRun {
                settings: exp.guard,
                corrects_model: guard.corrects_model(),
                checks,
                reverts: state.reverts,
                best_trial: state.best.as_ref().map(|b| b.trial),
                sigma: state.sigma,
            }),
            None,
        ))
    });
    let analysis = analysis.expect("the scope waited for the analysis")?;
    let (solution, guard, law) = run?;
    let law_comparison = super::compare_laws::compare_laws(exp, &learner)?;
    if !exp.learns_pid() {
        return general_result(exp, analysis, solution, (guard, law, law_comparison));
    }
    let last = &solution.last;
    let ilc_final = solution.stats.last().map_or(f64::NAN, |s| s.rmse);
    let learned = learn_pids(
        exp,
        &LearnedTrial {
            y_d,
            u: &last.u_applied,
            e: &last.e,
            u_ff: &last.u_ff,
            ilc_final_rmse: ilc_final,
        },
    )?;
    let mut controllers = learned_controllers(exp, &learned);
    let learned_starts: Vec<PidGains> = controllers.iter().skip(1).map(|(_, g, _)| *g).collect();
    if let Some(t) = &learned.two_dof {
        controllers.push((
            ControllerId::Learned2Dof,
            t.gains,
            ReferenceFeedforward::Learned(t.feedforward.clone()),
        ));
    }
    // The model-based reference and the baselines are independent searches.
    let (model_based, comparison) = rayon::join(
        || match (&exp.fit.constrained, exp.fit.model_based_reference) {
            (Some(c), true) => Some(best_tracking_pid(
                exp.actual_loop(),
                y_d,
                c,
                &learned_starts,
            )),
            _ => None,
        },
        || exp.comparison.as_ref().map(|c| baselines(exp, c)),
    );
    push_references(&mut controllers, &model_based, &comparison);
    let analyses = controllers
        .par_iter()
        .map(|(id, g, _)| ControllerAnalysis::on(*id, exp.actual_loop(), *g))
        .collect::<Result<Vec<_>>>()?;
    let tasks = run_tasks(exp, &controllers)?;
    let transfer_warnings = learned
        .two_dof
        .as_ref()
        .map(|two| transfer_warnings(&tasks, two.pid_id))
        .unwrap_or_default();
    let LearnedPids {
        literal,
        constrained,
        constrained_variants,
        recommended,
        fit_warnings,
        feedforward,
        two_dof,
    } = learned;
    let exported = export_feedforward(exp, &solution.next_u_ff)?;
    Ok(ExperimentResult {
        guard,
        law,
        law_comparison,
        exported,
        transfer_warnings,
        analysis,
        solution,
        literal,
        constrained,
        constrained_variants,
        model_based,
        controllers: analyses,
        comparison,
        tasks,
        recommended: Some(recommended),
        fit_warnings,
        feedforward,
        two_dof,
    })
}

pub use crate::fit::FEEDFORWARD_ONLY;

/// The result for a loop other than the paper's: the learning, its
/// analysis and the exported feedforward; the tasks run with the loop's own
/// controller and no feedforward.
fn general_result(
    exp: &CheckedExperiment,
    analysis: LoopAnalysis,
    solution: IlcSolution,
    (guard, law, law_comparison): (Option<GuardRun>, Option<LawRun>, Vec<super::LawComparison>),
) -> Result<ExperimentResult> {
    let controllers = vec![(
        ControllerId::InitialPid,
        exp.pid,
        ReferenceFeedforward::None,
    )];
    let tasks = run_tasks(exp, &controllers)?;
    let exported = export_feedforward(exp, &solution.next_u_ff)?;
    Ok(ExperimentResult {
        guard,
        law,
        law_comparison,
        exported,
        transfer_warnings: Vec::new(),
        analysis,
        solution,
        literal: Err(Error::InvalidParameter {
            name: "controller",
            reason: FEEDFORWARD_ONLY.into(),
        }),
        constrained: None,
        constrained_variants: Vec::new(),
        model_based: None,
        controllers: vec![ControllerAnalysis::of_loop(
            ControllerId::InitialPid,
            exp.actual_loop(),
        )?],
        comparison: None,
        tasks,
        recommended: None,
        fit_warnings: Vec::new(),
        feedforward: None,
        two_dof: None,
    })
}

/// The initial PID and the learned PIDs that were fitted, in report order.
fn learned_controllers(exp: &CheckedExperiment, learned: &LearnedPids) -> Vec<Controller> {
    let none = ReferenceFeedforward::None;
    let mut controllers = vec![(ControllerId::InitialPid, exp.pid, none.clone())];
    if let Ok(l) = &learned.literal {
        controllers.push((ControllerId::LearnedLiteral, l.fit.gains, none.clone()));
    }
    if let Some(Ok(f)) = &learned.constrained {
        controllers.push((ControllerId::LearnedConstrained, f.pid.gains, none.clone()));
    }
    for (c, f) in &learned.constrained_variants {
        if let Ok(f) = f {
            controllers.push((
                ControllerId::LearnedConstrainedVariant(*c),
                f.pid.gains,
                none.clone(),
            ));
        }
    }
    controllers
}

/// The Section 5.3 baselines on the actual loop: Ziegler-Nichols from the
/// ultimate gain, IFT, DL-IFT and PID-type ILC, side by side.
fn baselines(exp: &CheckedExperiment, c: &ComparisonSettings) -> ComparisonResult {
    let y_d = exp.y_d();
    let actual = exp.actual_loop();
    let zn = ultimate_gain(&exp.actual).map(|u| (u, zn_gains(&u, ZnRule::Pid)));
    let ((ift, dl_ift), pid_ilc) = rayon::join(
        || {
            rayon::join(
                || run_ift(actual, y_d, &c.ift),
                || run_dl_ift(actual, y_d, &c.dl_ift),
            )
        },
        || {
            let settings = PidIlcSettings {
                trials: exp.trials,
                ..c.pid_ilc
            };
            run_pid_ilc(actual, y_d, &settings)
        },
    );
    ComparisonResult {
        zn,
        ift,
        dl_ift,
        pid_ilc,
    }
}

/// Appends the model-based reference and the baselines that succeeded.
fn push_references(
    controllers: &mut Vec<Controller>,
    model_based: &Option<Result<ConstrainedPid>>,
    comparison: &Option<ComparisonResult>,
) {
    let none = ReferenceFeedforward::None;
    if let Some(Ok(m)) = model_based {
        controllers.push((ControllerId::ModelBasedBest, m.gains, none.clone()));
    }
    let Some(c) = comparison else { return };
    if let Ok((_, g)) = &c.zn {
        controllers.push((ControllerId::ZieglerNichols, *g, none.clone()));
    }
    if let Ok(t) = &c.ift {
        controllers.push((ControllerId::Ift, t.gains, none.clone()));
    }
    if let Ok(t) = &c.dl_ift {
        controllers.push((ControllerId::DlIft, t.gains, none.clone()));
        if let Some(ff) = t.feedforward {
            controllers.push((
                ControllerId::DlIftWithFeedforward,
                t.gains,
                ReferenceFeedforward::DlIft(ff),
            ));
        }
    }
}

/// Every controller on every task; tasks, and the controllers on each, are
/// independent: in parallel, collected in order (the same numbers on any
/// number of threads).
fn run_tasks(exp: &CheckedExperiment, controllers: &[Controller]) -> Result<Vec<TaskResult>> {
    let ts = exp.ts();
    exp.tasks
        .par_iter()
        .map(|task| {
            let y_d = task.trajectory.sample(ts)?;
            let start = task.trajectory.last_segment_start();
            let new_from = (start > 0.0).then(|| (start / ts).round() as usize + 1);
            let outcomes = controllers
                .par_iter()
                .map(|(id, gains, ff)| {
                    let cl = if exp.learns_pid() {
                        exp.actual_loop().with_gains(*gains)?
                    } else {
                        exp.actual_loop().clone()
                    };
                    Ok((
                        *id,
                        run_task(&cl, ff, &y_d, new_from, &Disturbances::none())?,
                    ))
                })
                .collect::<Result<Vec<_>>>()?;
            // Relearning is the reference for transfer: every task other
            // than the known one.
            let relearned =
                (exp.relearn_tasks && y_d != exp.y_d()).then(|| relearn(exp, &y_d, new_from));
            Ok(TaskResult {
                name: task.name.clone(),
                new_from,
                controllers: outcomes,
                relearned,
            })
        })
        .collect()
}

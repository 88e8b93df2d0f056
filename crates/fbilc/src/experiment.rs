//! The whole pipeline of Section 5.2 as one call: analyse the initial loop,
//! learn for `kappa` trials (Algorithm 1), fit the learned PID (Algorithm 2),
//! and run every controller on every task (3.21).
//!
//! This is plain numerics: configs, files and plots belong to the CLI.

use crate::baselines::{
    run_dl_ift, run_ift, run_pid_ilc, ultimate_gain, zn_gains, IftSettings, PidIlcSettings,
    TuningResult, UltimateGain, ZnRule,
};
use crate::closed_loop::{rms, ClosedLoop, Disturbances, TrialRecord};
use crate::constrained::{
    best_tracking_pid, fit_pid_constrained, ConstrainedFit, ConstrainedPid, FitConstraints,
    FitOptions,
};
use crate::error::{Error, Result};
use crate::feedforward::{
    fit_feedforward, FeedforwardFit, FeedforwardSettings, FitData, LearnedFeedforward, TrialData,
};
use crate::fit::LearnedPid;
use crate::freq::{margins, Margins};
use crate::learn::{build_learner, Backend, Learner, NoilcLearner};
use crate::model::DiscreteSs;
use crate::noilc::NoilcWeights;
use crate::pid::PidGains;
use crate::reference::Trajectory;
use crate::runner::{run_ilc, IlcSolution, Observer, SimulatedPlant};
use faer::c64;
use rayon::prelude::*;

/// Which controller a result belongs to: one identity shared by the
/// summary, the figures and the report (no names spelled alike in two
/// places).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControllerId {
    /// The initial PID of the experiment.
    InitialPid,
    /// Algorithm 2's literal least-squares fit (3.17).
    LearnedLiteral,
    /// The stability-constrained fit under the experiment's main constraints.
    LearnedConstrained,
    /// The constrained fit under one of the comparison constraint sets.
    LearnedConstrainedVariant(FitConstraints),
    /// The model-based reference PID ([`best_tracking_pid`]).
    ModelBasedBest,
    /// Ziegler-Nichols from the ultimate gain.
    ZieglerNichols,
    /// Iterative feedback tuning's PID.
    Ift,
    /// DL-IFT's PID (without its feedforward).
    DlIft,
    /// DL-IFT's PID with its feedforward `f_v ∇ + f_a ∇²` on the reference.
    DlIftWithFeedforward,
    /// The recommended PID with the learned feedforward `F`
    /// ([`crate::feedforward`]): the learned 2-DOF controller.
    Learned2Dof,
}

impl ControllerId {
    /// The key in `summary.json` and CSV headers, e.g. `learned_literal` or
    /// `learned_constrained_rho0.99`.
    pub fn key(&self) -> String {
        match self {
            ControllerId::InitialPid => "initial_pid".into(),
            ControllerId::LearnedLiteral => "learned_literal".into(),
            ControllerId::LearnedConstrained => "learned_constrained".into(),
            ControllerId::LearnedConstrainedVariant(c) => {
                format!("learned_constrained_{}", c.label())
            }
            ControllerId::ModelBasedBest => "model_based_best".into(),
            ControllerId::ZieglerNichols => "zn_pid".into(),
            ControllerId::Ift => "ift_pid".into(),
            ControllerId::DlIft => "dl_ift_pid".into(),
            ControllerId::DlIftWithFeedforward => "dl_ift_2dof".into(),
            ControllerId::Learned2Dof => "learned_2dof".into(),
        }
    }

    /// A name for people, e.g. `learned PID (literal fit 3.17)`.
    pub fn label(&self) -> String {
        match self {
            ControllerId::InitialPid => "initial PID".into(),
            ControllerId::LearnedLiteral => "learned PID (literal fit 3.17)".into(),
            ControllerId::LearnedConstrained => "learned PID (constrained fit)".into(),
            ControllerId::LearnedConstrainedVariant(c) => {
                format!("learned PID (constrained, {})", c.label())
            }
            ControllerId::ModelBasedBest => "model-based best PID (reference)".into(),
            ControllerId::ZieglerNichols => "Ziegler-Nichols PID".into(),
            ControllerId::Ift => "IFT PID".into(),
            ControllerId::DlIft => "DL-IFT PID (without its feedforward)".into(),
            ControllerId::DlIftWithFeedforward => "DL-IFT PID with its feedforward".into(),
            ControllerId::Learned2Dof => "learned 2-DOF (recommended PID + learned F)".into(),
        }
    }

    /// True for the Section 5.3 baselines.
    pub fn is_baseline(&self) -> bool {
        matches!(
            self,
            ControllerId::ZieglerNichols
                | ControllerId::Ift
                | ControllerId::DlIft
                | ControllerId::DlIftWithFeedforward
        )
    }
}

/// A named reference to run controllers on without learning.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    /// Name used in reports (`known`, `varying_yr1`, ...).
    pub name: String,
    /// The reference.
    pub trajectory: Trajectory,
}

/// Everything Algorithm 1 and 2 need, plus the tasks to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// The model the learner lifts (2.9).
    pub nominal: DiscreteSs,
    /// The plant that is actually run (equal to `nominal` unless studying mismatch).
    pub actual: DiscreteSs,
    /// The initial PID.
    pub pid: PidGains,
    /// The known task that is learned.
    pub reference: Trajectory,
    /// NOILC weights.
    pub weights: NoilcWeights,
    /// `kappa`, the number of learning trials after trial 0.
    pub trials: usize,
    /// `u_0^ff(0..N-1)`; `None` means zero.
    pub u0: Option<Vec<f64>>,
    /// Tasks on which the initial and learned PIDs are run.
    pub tasks: Vec<Task>,
    /// How the learned PID is fitted besides the literal (3.17).
    pub fit: FitSettings,
    /// The Section 5.3 baselines to run, if any.
    pub comparison: Option<ComparisonSettings>,
    /// The NOILC backend.
    pub backend: Backend,
    /// Refuse the dense backend above this many bytes (`None`: no limit).
    pub memory_budget: Option<u64>,
    /// The learned feedforward `F` and the 2-DOF controller, if wanted.
    pub feedforward: Option<FeedforwardSettings>,
    /// Also run NOILC on every task with a new part for `trials` trials
    /// (what relearning would reach; the upper reference for transfer).
    pub relearn_tasks: bool,
    /// Whether the updates keep the actuator's limits of `nominal`
    /// ([`crate::constrained_ilc`]).
    pub constraints: crate::constrained_ilc::Constraints,
}

/// Which fits to compute after learning. The literal fit (3.17) is always
/// computed and reported as measured.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FitSettings {
    /// The stability-constrained fit ([`crate::constrained`]), if wanted.
    pub constrained: Option<FitConstraints>,
    /// Ridge and sample weights of the constrained fit.
    pub options: FitOptions,
    /// Further constraint sets to compare (same options).
    pub compare: Vec<FitConstraints>,
    /// Also compute the model-based reference PID that minimises the known
    /// task's tracking RMSE directly under the same constraints.
    pub model_based_reference: bool,
}

impl FitSettings {
    /// The constraints fbilc recommends when an experiment names none:
    /// closed-loop spectral radius `<= 0.995`, gain margin `>= 2`, phase
    /// margin `>= 30` deg (a robust loop, not only a stable one: a radius
    /// bound alone can leave GM 1.01 and PM 1 deg, see the README).
    pub fn recommended() -> Self {
        Self {
            constrained: Some(FitConstraints {
                rho_max: 0.995,
                gain_margin_min: Some(2.0),
                phase_margin_min_deg: Some(30.0),
            }),
            ..Self::default()
        }
    }
}

/// The learned PID fbilc recommends deploying, with the evidence for it.
///
/// Candidates are the feasible constrained fits (the main one and the
/// comparison sets); each is run through the *nominal* model on the known
/// task with no feedforward (3.21). The recommendation is the candidate with
/// the smallest RMSE there; if there is none, or none tracks better than the
/// initial PID, it is the initial PID, and a warning says why.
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
    /// Plain-language warnings.
    pub warnings: Vec<String>,
    /// Every learned PID's RMSE on the known task through the nominal
    /// model, no feedforward (`None`: diverged), by controller.
    pub evaluations: Vec<(ControllerId, Option<f64>)>,
}

/// Warnings about one learned PID: instability, negative gains, tracking
/// worse than the initial PID, margins below the recommended thresholds.
pub fn pid_warnings(
    id: ControllerId,
    analysis: &ControllerAnalysis,
    known_task_rmse: Option<f64>,
    initial_rmse: Option<f64>,
) -> Vec<String> {
    let mut w = Vec::new();
    let name = id.label();
    if !analysis.stable() {
        w.push(format!(
            "{name} is unstable on the model (largest pole |z| = {:.4}); do not deploy it",
            analysis.max_pole_radius
        ));
    }
    for (g, v) in [
        ("Kp", analysis.gains.kp),
        ("Ki", analysis.gains.ki),
        ("Kd", analysis.gains.kd),
    ] {
        if v < 0.0 {
            w.push(format!("{name} has a negative gain {g} = {v:.4}"));
        }
    }
    if let (Some(a), Some(b)) = (known_task_rmse, initial_rmse) {
        if a > b {
            w.push(format!(
                "{name} tracks the known task worse than the initial PID (RMSE {a:.4} vs {b:.4})"
            ));
        }
    }
    if analysis.stable() {
        if let Some(gm) = analysis.margins.gain_margin {
            if gm.ln().abs() < 2f64.ln() {
                w.push(format!("{name} has a gain margin of {gm:.3}, below 2"));
            }
        }
        if let Some(pm) = analysis.margins.phase_margin_deg {
            if pm < 30.0 {
                w.push(format!(
                    "{name} has a phase margin of {pm:.1} deg, below 30 deg"
                ));
            }
        }
    }
    w
}

/// Settings of the Section 5.3 baselines ([`crate::baselines`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComparisonSettings {
    /// Iterative feedback tuning.
    pub ift: IftSettings,
    /// 2-DOF IFT.
    pub dl_ift: IftSettings,
    /// Norm-optimal PID-type ILC (its trials are the experiment's `trials`).
    pub pid_ilc: PidIlcSettings,
}

impl ComparisonSettings {
    /// Checks every method's settings; the error names the method.
    pub fn check(&self) -> Result<()> {
        let named = |method: &'static str, e: Error| match e {
            Error::InvalidParameter { name, reason } => Error::InvalidParameter {
                name,
                reason: format!("{reason} ({method})"),
            },
            other => other,
        };
        self.ift.check().map_err(|e| named("IFT", e))?;
        self.dl_ift.check().map_err(|e| named("DL-IFT", e))?;
        self.pid_ilc.check().map_err(|e| named("PID-type ILC", e))
    }
}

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

/// One controller of the comparison: its loop and margins on the actual plant.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerAnalysis {
    /// Which controller.
    pub id: ControllerId,
    /// The gains.
    pub gains: PidGains,
    /// Closed-loop poles, decreasing modulus.
    pub poles: Vec<c64>,
    /// Largest pole modulus.
    pub max_pole_radius: f64,
    /// Margins and sensitivity peak of `H C`.
    pub margins: Margins,
}

impl ControllerAnalysis {
    /// Analyses `gains` on `plant`.
    pub fn new(id: ControllerId, plant: &DiscreteSs, gains: PidGains) -> Result<Self> {
        let poles = ClosedLoop::new(plant.clone(), gains)?.poles()?;
        Ok(Self {
            id,
            gains,
            max_pole_radius: poles.first().map_or(0.0, |z| z.norm()),
            poles,
            margins: margins(plant, gains)?,
        })
    }

    /// `max_pole_radius < 1`.
    pub fn stable(&self) -> bool {
        self.max_pole_radius < 1.0
    }
}

/// Largest `N` for which [`LoopAnalysis::cond_gd`] is computed (a dense SVD).
pub const COND_GD_MAX_N: usize = 2000;

/// Largest `N` for which [`LoopAnalysis::beta`] is computed (an `O(N^3)`
/// eigensolve).
pub const BETA_MAX_N: usize = 4000;

/// The initial loop and the lifted problem, before any trial.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopAnalysis {
    /// Closed-loop poles with the initial PID (roots of (4.4)).
    pub poles: Vec<c64>,
    /// Their largest modulus.
    pub max_pole_radius: f64,
    /// The leading Markov parameter `g_r` of `G_c` (`g_1` for relative
    /// degree 1), the diagonal of the lifted `G_d`.
    pub g1: f64,
    /// The relative degree `r` the lifted window is shifted by (1 for the
    /// paper's motor; see [`crate::lifted`]).
    pub relative_degree: usize,
    /// 2-norm condition number of `G_d`, at any `N` on either backend by
    /// counting eigenvalues ([`crate::inertia`], `O(N n^3)`, bracketed to
    /// 1e-13 relative); `None` when `G_d` is singular to working precision
    /// (the reason is in `notes`).
    pub cond_gd: Option<f64>,
    /// Convergence factor (4.6)/(4.27): for a scalar `R` by counting, at any
    /// `N` on either backend; for a non-scalar `R` the dense `||M^{-1} R||`
    /// (an SVD, dense backend, `N <= BETA_MAX_N`); else `None` (see `notes`).
    pub beta: Option<f64>,
    /// `rho(M^{-1} R) = ||M^{-1} R||_M` ([`crate::inertia::LiftedSs::beta_m`]):
    /// equal to `beta` for a scalar `R`; for a per-sample diagonal `R` the
    /// contraction factor of (3.5) in the `M`-norm, counted at any `N`.
    pub beta_m: Option<f64>,
    /// Why `beta` or `cond_gd` is missing, or how it was computed when not
    /// by counting.
    pub notes: Vec<String>,
    /// Lifted trial length.
    pub n: usize,
    /// The NOILC backend in use.
    pub backend: Backend,
}

impl LoopAnalysis {
    /// Whether Theorem 4.1's condition `beta < 1` holds (`None` when beta
    /// was not computed).
    pub fn converges(&self) -> Option<bool> {
        self.beta.map(|b| b < 1.0)
    }
}

/// One controller run on one task, with `u_ff = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskOutcome {
    /// The simulated run (truncated if it diverged).
    pub record: TrialRecord,
    /// Largest closed-loop pole modulus of this controller on the plant.
    pub max_pole_radius: f64,
    /// True if the loop is unstable or the output left its bound.
    pub diverged: bool,
    /// RMSE over the whole run; `None` when diverged.
    pub rmse: Option<f64>,
    /// RMSE over the new part (samples from `new_from`); `None` when diverged
    /// or when the task has a single segment.
    pub rmse_new: Option<f64>,
}

/// Runs `gains` on `plant` tracking `y_d(0..N)` with no feedforward (3.21).
///
/// `new_from` is the first sample of the task's new part, if any; `dist`
/// may add noise or disturbances (RMSEs are of the measured error). An unstable
/// loop is reported as diverged (its RMSE would grow without bound with the
/// run length) even when the run stayed inside the bound.
pub fn run_task(
    plant: &DiscreteSs,
    gains: PidGains,
    y_d: &[f64],
    new_from: Option<usize>,
    dist: &Disturbances,
) -> Result<TaskOutcome> {
    run_task_with(
        plant,
        gains,
        &ReferenceFeedforward::None,
        y_d,
        new_from,
        dist,
    )
}

/// [`run_task`] for a 2-DOF controller: `u = F(y_d) + C (y_d − y)`.
pub fn run_task_with(
    plant: &DiscreteSs,
    gains: PidGains,
    feedforward: &ReferenceFeedforward,
    y_d: &[f64],
    new_from: Option<usize>,
    dist: &Disturbances,
) -> Result<TaskOutcome> {
    let cl = ClosedLoop::new(plant.clone(), gains)?;
    let max_pole_radius = cl.max_pole_radius()?;
    let u_ff = feedforward.apply(y_d, plant.ts())?;
    let record = cl.simulate(y_d, &u_ff, dist)?;
    let diverged = max_pole_radius >= 1.0 || record.diverged_at.is_some();
    let rmse = (!diverged).then(|| record.rmse());
    let rmse_new = match new_from {
        Some(s) if !diverged && s > 0 && s < record.len() => Some(rms(&record.e[s..])),
        _ => None,
    };
    Ok(TaskOutcome {
        record,
        max_pole_radius,
        diverged,
        rmse,
        rmse_new,
    })
}

/// The feedforward a controller puts on the reference (none for a 1-DOF PID).
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceFeedforward {
    /// `u_ff = 0` (3.21).
    None,
    /// The learned `F` ([`crate::feedforward`]).
    Learned(LearnedFeedforward),
    /// DL-IFT's `f_v ∇/Ts + f_a ∇²/Ts²` ([`crate::baselines::dl_ift_feedforward`]).
    DlIft([f64; 2]),
}

impl ReferenceFeedforward {
    /// `u_ff(0..N−1)` for the reference `y_d(0..N)`.
    pub fn apply(&self, y_d: &[f64], ts: f64) -> Result<Vec<f64>> {
        let n = y_d.len().saturating_sub(1);
        match self {
            ReferenceFeedforward::None => Ok(vec![0.0; n]),
            ReferenceFeedforward::Learned(f) => f.apply(y_d),
            ReferenceFeedforward::DlIft(ff) => {
                Ok(crate::baselines::dl_ift_feedforward(*ff, ts, y_d))
            }
        }
    }
}

/// What relearning on a task itself reaches: NOILC run on the task's own
/// reference for the experiment's number of trials, from `u_ff = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Relearned {
    /// RMSE of the last trial.
    pub rmse: f64,
    /// RMSE of the last trial over the new part.
    pub rmse_new: Option<f64>,
    /// RMSE per trial.
    pub rmse_per_trial: Vec<f64>,
}

/// One task with every controller's outcome, in a fixed order.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskResult {
    /// Task name.
    pub name: String,
    /// First sample of the new part, for varying tasks.
    pub new_from: Option<usize>,
    /// `(controller, outcome)`: the initial PID, then the literal fit when
    /// it succeeded, then the constrained fits, the model-based reference and
    /// the baselines when asked for (as in [`ExperimentResult::controllers`]).
    pub controllers: Vec<(ControllerId, TaskOutcome)>,
    /// NOILC relearned on this task, when asked for (every task whose
    /// reference differs from the known one), or why it could not run.
    pub relearned: Option<std::result::Result<Relearned, Error>>,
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
    /// The PID to deploy, with its evidence and warnings.
    pub recommended: Recommendation,
    /// Warnings about each learned PID (the literal fit included).
    pub fit_warnings: Vec<(ControllerId, Vec<String>)>,
    /// The learned feedforward `F`, when asked for, or why it failed.
    pub feedforward: Option<std::result::Result<FeedforwardFit, Error>>,
    /// The learned 2-DOF controller (recommended PID + `F`).
    pub two_dof: Option<TwoDof>,
    /// Tasks on which the 2-DOF controller tracks worse than its PID alone.
    pub transfer_warnings: Vec<String>,
}

impl Experiment {
    /// Checks every setting once, before any work: the plants share one
    /// sample time, the reference and every task sample to whole trials at
    /// it, the weights fit `N`, `u0` has `N` finite values, the trial count
    /// is within [`crate::learn::MAX_TRIALS`], and the fit and comparison
    /// settings are valid. [`prepare`] and [`run_experiment`] call it.
    pub fn check(&self) -> Result<()> {
        let ts = self.nominal.ts();
        self.actual.check_same_ts(ts)?;
        self.pid.check()?;
        let n = self.reference.samples(ts)?;
        crate::learn::check_samples(n)?;
        crate::learn::check_trials(self.trials)?;
        self.weights.validate(n)?;
        if let Some(u0) = &self.u0 {
            crate::error::check_len("initial feedforward u_0", u0, n)?;
            crate::error::check_finite("initial feedforward u_0", u0)?;
        }
        for t in &self.tasks {
            t.trajectory.samples(ts)?;
        }
        if let Some(c) = &self.fit.constrained {
            c.check()?;
            for c in &self.fit.compare {
                c.check()?;
            }
            self.fit.options.check(Some(n))?;
        }
        if let Some(c) = &self.comparison {
            c.check()?;
        }
        if let Some(f) = &self.feedforward {
            f.check()?;
        }
        Ok(())
    }
}

/// `beta` (4.6)/(4.27): the counted value, or for a non-scalar `R` the
/// dense `||M^{-1} R||` (dense backend, `N <= BETA_MAX_N`), or `None`;
/// `notes` says which and why.
fn beta_or_dense(
    counted: std::result::Result<crate::inertia::Bracket, String>,
    learner: &NoilcLearner,
    notes: &mut Vec<String>,
) -> Result<Option<f64>> {
    Ok(match (counted, learner.unconstrained()) {
        (Ok(b), _) => Some(b.value()),
        (Err(_), NoilcLearner::Dense(l)) if l.n() <= BETA_MAX_N => {
            notes.push("beta = ||M^-1 R|| from a dense SVD (R is not a scalar)".into());
            Some(l.beta()?)
        }
        (Err(why), _) => {
            notes.push(format!("beta not computed: {why}"));
            None
        }
    })
}

/// `beta` (4.6)/(4.27) of `learner` (its weights, on its lifted window)
/// for `nominal` tracking `y_d`, as [`prepare`] computes it (counted at any
/// N, see [`crate::inertia`]), with notes on how or why not.
pub fn convergence_factor(
    nominal: &ClosedLoop,
    y_d: &[f64],
    learner: &NoilcLearner,
) -> Result<(Option<f64>, Vec<String>)> {
    let counted = crate::inertia::LiftedSs::from_loop(nominal, y_d)?
        .beta(learner.weights(), crate::inertia::TOL);
    let mut notes = Vec::new();
    let beta = beta_or_dense(counted, learner, &mut notes)?;
    Ok((beta, notes))
}

/// Builds the learner for `exp` and analyses the initial loop.
pub fn prepare(exp: &Experiment) -> Result<(NoilcLearner, LoopAnalysis, ClosedLoop)> {
    let (learner, nominal, actual, y_d) = prepare_learner(exp)?;
    let analysis = analyse_loop(&nominal, &learner, &y_d)?;
    Ok((learner, analysis, actual))
}

/// The first half of [`prepare`]: the checked experiment's learner, with
/// the nominal and the actual loop and the sampled reference `y_d`.
fn prepare_learner(exp: &Experiment) -> Result<(NoilcLearner, ClosedLoop, ClosedLoop, Vec<f64>)> {
    exp.check()?;
    let ts = exp.nominal.ts();
    let y_d = exp.reference.sample(ts)?;
    let nominal = ClosedLoop::new(exp.nominal.clone(), exp.pid)?;
    nominal.require_stable()?;
    let learner = build_learner(exp.backend, &nominal, &y_d, &exp.weights, exp.memory_budget)?
        .with_constraints(exp.constraints, &nominal, &y_d, exp.memory_budget)?;
    let actual = ClosedLoop::new(exp.actual.clone(), exp.pid)?;
    Ok((learner, nominal, actual, y_d))
}

/// The second half of [`prepare`]: the analysis of the initial loop and the
/// lifted problem, which no trial needs (so [`run_experiment`] runs it
/// beside the learning).
fn analyse_loop(nominal: &ClosedLoop, learner: &NoilcLearner, y_d: &[f64]) -> Result<LoopAnalysis> {
    // The loop was checked stable by prepare_learner: its radius is the
    // first pole's modulus (ClosedLoop::max_pole_radius), no second solve.
    let poles = nominal.poles()?;
    let max_pole_radius = poles.first().map_or(0.0, |z| z.norm());
    let n = y_d.len() - 1;
    let relative_degree = learner.relative_degree();
    let g1 = nominal.augmented().shifted(relative_degree).markov_uff(1)[0];
    let backend = match learner.unconstrained() {
        NoilcLearner::Dense(_) => Backend::Dense,
        _ => Backend::Riccati,
    };
    let sys = crate::inertia::LiftedSs::from_loop(nominal, y_d)?;
    let spectrum = sys.spectrum(learner.weights(), crate::inertia::TOL);
    let mut notes = Vec::new();
    let cond_gd = match spectrum.cond {
        Ok(b) => Some(b.value()),
        Err(why) => {
            notes.push(format!("cond(G_d) not computed: {why}"));
            None
        }
    };
    let scalar_r = learner.weights().r.as_scalar().is_some();
    let beta = beta_or_dense(spectrum.beta, learner, &mut notes)?;
    let beta_m = if scalar_r {
        beta
    } else {
        match sys.beta_m(learner.weights(), crate::inertia::TOL) {
            Ok(b) => Some(b.value()),
            Err(e) => {
                notes.push(format!("rho(M^-1 R) not computed: {e}"));
                None
            }
        }
    };
    Ok(LoopAnalysis {
        poles,
        max_pole_radius,
        g1,
        relative_degree,
        cond_gd,
        beta,
        beta_m,
        notes,
        n,
        backend,
    })
}

/// Runs Algorithm 1 on the actual plant, Algorithm 2, and every task.
pub fn run_experiment<O: Observer>(exp: &Experiment, observer: &mut O) -> Result<ExperimentResult> {
    let (learner, nominal, actual, y_d) = prepare_learner(exp)?;
    actual.require_stable()?;
    let ts = exp.nominal.ts();
    let y_d_known = y_d.clone();
    let u0 = exp.u0.clone().unwrap_or_else(|| vec![0.0; y_d.len() - 1]);
    let mut plant = SimulatedPlant::new(actual, y_d)?;
    // The loop analysis (poles, beta, cond(G_d)) needs no trial: it runs on
    // another thread while the trials run on this one (the observer stays here).
    let mut analysis = None;
    let solution = rayon::in_place_scope(|s| {
        s.spawn(|_| analysis = Some(analyse_loop(&nominal, &learner, &y_d_known)));
        run_ilc(&learner, &mut plant, u0, exp.trials, observer)
    });
    let analysis = analysis.expect("the scope waited for the analysis")?;
    let solution = solution?;
    let last = &solution.last;
    let ilc_final = solution.stats.last().map_or(f64::NAN, |s| s.rmse);
    let LearnedPids {
        literal,
        constrained,
        constrained_variants,
        recommended,
        fit_warnings,
        feedforward,
        two_dof,
    } = learn_pids(
        exp,
        &LearnedTrial {
            y_d: &y_d_known,
            u: &last.u_applied,
            e: &last.e,
            u_ff: &last.u_ff,
            ilc_final_rmse: ilc_final,
        },
    )?;
    let none = ReferenceFeedforward::None;
    let mut controllers = vec![(ControllerId::InitialPid, exp.pid, none.clone())];
    if let Ok(l) = &literal {
        controllers.push((ControllerId::LearnedLiteral, l.fit.gains, none.clone()));
    }
    if let Some(Ok(f)) = &constrained {
        controllers.push((ControllerId::LearnedConstrained, f.pid.gains, none.clone()));
    }
    for (c, f) in &constrained_variants {
        if let Ok(f) = f {
            controllers.push((
                ControllerId::LearnedConstrainedVariant(*c),
                f.pid.gains,
                none.clone(),
            ));
        }
    }
    let learned_starts: Vec<PidGains> = controllers.iter().skip(1).map(|(_, g, _)| *g).collect();
    if let Some(t) = &two_dof {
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
                &exp.actual,
                &y_d_known,
                exp.pid,
                c,
                &learned_starts,
            )),
            _ => None,
        },
        || {
            exp.comparison.as_ref().map(|c| {
                let zn = ultimate_gain(&exp.actual).map(|u| (u, zn_gains(&u, ZnRule::Pid)));
                let ((ift, dl_ift), pid_ilc) = rayon::join(
                    || {
                        rayon::join(
                            || run_ift(&exp.actual, exp.pid, &y_d_known, &c.ift),
                            || run_dl_ift(&exp.actual, exp.pid, &y_d_known, &c.dl_ift),
                        )
                    },
                    || {
                        ClosedLoop::new(exp.actual.clone(), exp.pid).and_then(|cl| {
                            run_pid_ilc(
                                &cl,
                                &y_d_known,
                                &PidIlcSettings {
                                    trials: exp.trials,
                                    ..c.pid_ilc
                                },
                            )
                        })
                    },
                );
                ComparisonResult {
                    zn,
                    ift,
                    dl_ift,
                    pid_ilc,
                }
            })
        },
    );
    if let Some(Ok(m)) = &model_based {
        controllers.push((ControllerId::ModelBasedBest, m.gains, none.clone()));
    }
    if let Some(c) = &comparison {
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
    let analyses = controllers
        .par_iter()
        .map(|(id, g, _)| ControllerAnalysis::new(*id, &exp.actual, *g))
        .collect::<Result<Vec<_>>>()?;
    // Tasks, and the controllers on each, are independent: in parallel,
    // collected in order (the same numbers on any number of threads).
    let tasks = exp
        .tasks
        .par_iter()
        .map(|task| {
            let y_d = task.trajectory.sample(ts)?;
            let start = task.trajectory.last_segment_start();
            let new_from = (start > 0.0).then(|| (start / ts).round() as usize + 1);
            let outcomes = controllers
                .par_iter()
                .map(|(id, gains, ff)| {
                    Ok((
                        *id,
                        run_task_with(
                            &exp.actual,
                            *gains,
                            ff,
                            &y_d,
                            new_from,
                            &Disturbances::none(),
                        )?,
                    ))
                })
                .collect::<Result<Vec<_>>>()?;
            // Relearning is the reference for transfer: every task other
            // than the known one.
            let relearned =
                (exp.relearn_tasks && y_d != y_d_known).then(|| relearn(exp, &y_d, new_from));
            Ok(TaskResult {
                name: task.name.clone(),
                new_from,
                controllers: outcomes,
                relearned,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let transfer_warnings = two_dof
        .as_ref()
        .map(|two| transfer_warnings(&tasks, two.pid_id))
        .unwrap_or_default();
    Ok(ExperimentResult {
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
        recommended,
        fit_warnings,
        feedforward,
        two_dof,
    })
}

/// A warning for every task on which the 2-DOF controller is worse than its
/// PID alone (whole run, or the new part where there is one).
fn transfer_warnings(tasks: &[TaskResult], pid: ControllerId) -> Vec<String> {
    let mut w = Vec::new();
    for t in tasks {
        let find = |id: ControllerId| t.controllers.iter().find(|(i, _)| *i == id).map(|(_, o)| o);
        let (Some(two), Some(alone)) = (find(ControllerId::Learned2Dof), find(pid)) else {
            continue;
        };
        let pick = |o: &TaskOutcome| o.rmse_new.or(o.rmse);
        match (pick(two), pick(alone)) {
            (None, Some(_)) => w.push(format!(
                "task `{}`: the learned 2-DOF controller diverges while its PID alone does not",
                t.name
            )),
            (Some(a), Some(b)) if a > b => w.push(format!(
                "task `{}`: the learned 2-DOF controller tracks worse than its PID alone (RMSE {a:.4} vs {b:.4})",
                t.name
            )),
            _ => {}
        }
    }
    w
}

/// NOILC on a task's own reference, from `u_ff = 0`, for `exp.trials` trials
/// with the experiment's loop, weights and backend.
fn relearn(exp: &Experiment, y_d: &[f64], new_from: Option<usize>) -> Result<Relearned> {
    let nominal = ClosedLoop::new(exp.nominal.clone(), exp.pid)?;
    // What relearning would reach, not the paper's lifted form: the
    // linear-time backend when the weights allow (equal to the dense update
    // to 1e-9, crate::riccati), so a long task costs O(N n^2) per trial.
    let learner = build_learner(
        Backend::Auto,
        &nominal,
        y_d,
        &exp.weights,
        exp.memory_budget,
    )?
    .with_constraints(exp.constraints, &nominal, y_d, exp.memory_budget)?;
    let actual = ClosedLoop::new(exp.actual.clone(), exp.pid)?;
    let mut plant = SimulatedPlant::new(actual, y_d.to_vec())?;
    let sol = run_ilc(
        &learner,
        &mut plant,
        vec![0.0; y_d.len() - 1],
        exp.trials,
        &mut (),
    )?;
    let rmse_new = new_from
        .filter(|s| *s > 0 && *s < sol.last.len())
        .map(|s| rms(&sol.last.e[s..]));
    Ok(Relearned {
        rmse: sol.last.rmse(),
        rmse_new,
        rmse_per_trial: sol.rmse(),
    })
}

/// Algorithm 2 on a learned trial, every way the experiment asks for, the
/// recommendation, and the learned feedforward: what [`run_experiment`]
/// reports and what the rig's `fit-pid` prints.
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
/// ([`crate::feedforward`]) and forms the 2-DOF controller.
pub fn learn_pids(exp: &Experiment, trial: &LearnedTrial<'_>) -> Result<LearnedPids> {
    let ts = exp.nominal.ts();
    let LearnedTrial {
        y_d,
        u,
        e,
        u_ff: _,
        ilc_final_rmse,
    } = *trial;
    let literal =
        crate::fit::fit_pid(u, e, ts).and_then(|f| crate::fit::analyse_fit(&exp.actual, f));
    let fit_with =
        |c: &FitConstraints| fit_pid_constrained(&exp.actual, u, e, exp.pid, c, &exp.fit.options);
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
        || {
            use rayon::prelude::*;
            sets.par_iter().map(&fit_with).collect()
        },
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
        &literal,
        &constrained,
        &constrained_variants,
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

/// Fits `F` (both data sources when `settings.data` is `None`, keeping the
/// one whose 2-DOF controller tracks the known task better through the
/// nominal model) and forms the 2-DOF controller with the recommended PID;
/// warnings go to the recommendation.
/// The fits of `F` for every data source asked for (both when
/// `settings.data` is `None`), in parallel: they need only the trial, so
/// they run beside the PID fits.
fn feedforward_fits(
    exp: &Experiment,
    trial: &LearnedTrial<'_>,
    settings: &FeedforwardSettings,
) -> Result<Vec<Result<FeedforwardFit>>> {
    use rayon::prelude::*;
    let ts = exp.nominal.ts();
    let y_d = trial.y_d;
    crate::error::check_len("error e", trial.e, y_d.len())?;
    let y: Vec<f64> = y_d.iter().zip(trial.e).map(|(r, e)| r - e).collect();
    let r = crate::lifted::relative_degree(
        &ClosedLoop::new(exp.nominal.clone(), exp.pid)?,
        y_d.len() - 1,
    )?;
    let data = TrialData {
        y_d,
        y: &y,
        u: trial.u,
        u_ff: trial.u_ff,
        ts,
    };
    let sources: Vec<FitData> = match settings.data {
        Some(d) => vec![d],
        None => vec![FitData::Measured, FitData::Reference],
    };
    Ok(sources
        .par_iter()
        .map(|&d| {
            fit_feedforward(
                &data,
                r,
                &FeedforwardSettings {
                    data: Some(d),
                    ..*settings
                },
            )
        })
        .collect())
}

/// Keeps the fit of `F` (of [`feedforward_fits`]) whose 2-DOF controller
/// tracks the known task better through the nominal model and forms the
/// 2-DOF controller with the recommended PID; warnings go to the
/// recommendation.
fn learn_feedforward(
    exp: &Experiment,
    trial: &LearnedTrial<'_>,
    settings: &FeedforwardSettings,
    recommended: &mut Recommendation,
    fits: Vec<Result<FeedforwardFit>>,
) -> Result<(Option<Result<FeedforwardFit>>, Option<TwoDof>)> {
    let y_d = trial.y_d;
    let mut best: Option<(Option<f64>, FeedforwardFit)> = None;
    let mut first_err = None;
    for fit in fits {
        match fit {
            Ok(f) => {
                let ff = ReferenceFeedforward::Learned(f.feedforward.clone());
                let out = run_task_with(
                    &exp.nominal,
                    recommended.gains,
                    &ff,
                    y_d,
                    None,
                    &Disturbances::none(),
                )?;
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
    let Some((rmse, mut fit)) = best else {
        let e = first_err.expect("one source was tried");
        recommended
            .warnings
            .push(format!("no learned feedforward F: {e}"));
        return Ok((Some(Err(e)), None));
    };
    if settings.data.is_none() {
        if let Some(e) = first_err {
            fit.warnings
                .push(format!("the other data source could not be fitted: {e}"));
        }
    }
    if let (Some(a), Some(b)) = (rmse, recommended.known_task_rmse) {
        if a > b {
            recommended.warnings.push(format!(
                "the learned 2-DOF controller tracks the known task worse than its PID alone (RMSE {a:.4} vs {b:.4}): deploy the PID without F"
            ));
        }
    }
    if rmse.is_none() {
        recommended.warnings.push(
            "the learned 2-DOF controller diverges on the known task through the model: deploy the PID without F".into(),
        );
    }
    let two_dof = TwoDof {
        gains: recommended.gains,
        pid_id: recommended.id,
        feedforward: fit.feedforward.clone(),
        known_task_rmse: rmse,
    };
    Ok((Some(Ok(fit)), Some(two_dof)))
}

/// Warnings per learned PID.
pub type FitWarnings = Vec<(ControllerId, Vec<String>)>;

/// The recommendation and the per-fit warnings (see [`Recommendation`]).
fn recommend(
    exp: &Experiment,
    y_d: &[f64],
    ilc_final_rmse: f64,
    literal: &Result<LearnedPid>,
    constrained: &Option<Result<ConstrainedFit>>,
    variants: &[(FitConstraints, Result<ConstrainedFit>)],
) -> Result<(Recommendation, FitWarnings)> {
    let on_nominal = |g: PidGains| -> Result<Option<f64>> {
        Ok(run_task(&exp.nominal, g, y_d, None, &Disturbances::none())?.rmse)
    };
    let initial_rmse = on_nominal(exp.pid)?;
    let mut fit_warnings = Vec::new();
    let mut evaluations = Vec::new();
    let mut candidates: Vec<(ControllerId, PidGains, ControllerAnalysis, Option<f64>)> = Vec::new();
    let mut none_feasible = Vec::new();
    if let Ok(l) = literal {
        let a = ControllerAnalysis::new(ControllerId::LearnedLiteral, &exp.nominal, l.fit.gains)?;
        let rmse = on_nominal(l.fit.gains)?;
        evaluations.push((ControllerId::LearnedLiteral, rmse));
        fit_warnings.push((
            ControllerId::LearnedLiteral,
            pid_warnings(ControllerId::LearnedLiteral, &a, rmse, initial_rmse),
        ));
    }
    let fits = constrained
        .iter()
        .map(|f| (ControllerId::LearnedConstrained, f))
        .chain(
            variants
                .iter()
                .map(|(c, f)| (ControllerId::LearnedConstrainedVariant(*c), f)),
        );
    for (id, f) in fits {
        match f {
            Ok(f) => {
                let a = ControllerAnalysis::new(id, &exp.nominal, f.pid.gains)?;
                let rmse = on_nominal(f.pid.gains)?;
                evaluations.push((id, rmse));
                fit_warnings.push((id, pid_warnings(id, &a, rmse, initial_rmse)));
                candidates.push((id, f.pid.gains, a, rmse));
            }
            Err(e) => {
                fit_warnings.push((id, vec![format!("{}: {e}", id.label())]));
                none_feasible.push(id.label());
            }
        }
    }
    let best = candidates
        .iter()
        .filter(|(_, _, a, r)| a.stable() && r.is_some())
        .min_by(|x, y| x.3.partial_cmp(&y.3).unwrap_or(std::cmp::Ordering::Equal));
    let mut warnings = Vec::new();
    if constrained.is_none() {
        warnings.push(
            "no constrained fit was asked for ([fit] method = \"literal\"): the recommendation is the initial PID".to_string(),
        );
    }
    for n in &none_feasible {
        warnings.push(format!("{n}: no PID met the constraints"));
    }
    let choice = match best {
        Some((id, g, a, r)) if r.zip(initial_rmse).is_some_and(|(r, i)| r < i) => {
            Some((*id, *g, a.clone(), *r))
        }
        Some((id, _, _, r)) => {
            warnings.push(format!(
                "the best learned PID ({}) does not track the known task better than the initial PID (RMSE {} vs {}): the recommendation is the initial PID",
                id.label(),
                r.map_or("—".into(), |v| format!("{v:.4}")),
                initial_rmse.map_or("—".into(), |v| format!("{v:.4}"))
            ));
            None
        }
        None if constrained.is_some() => {
            warnings.push(
                "no learned PID met the constraints: the recommendation is the initial PID".into(),
            );
            None
        }
        None => None,
    };
    let (id, gains, analysis, known_task_rmse) = match choice {
        Some(c) => c,
        None => (
            ControllerId::InitialPid,
            exp.pid,
            ControllerAnalysis::new(ControllerId::InitialPid, &exp.nominal, exp.pid)?,
            initial_rmse,
        ),
    };
    warnings.extend(pid_warnings(id, &analysis, known_task_rmse, initial_rmse));
    if let Ok(l) = literal {
        if !l.stable {
            warnings.push(format!(
                "the paper's literal fit (3.17) is unstable (largest pole |z| = {:.4}); it is reported, not recommended",
                l.max_pole_radius
            ));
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

/// The experiment of Section 5.2 with the paper's settings: model (5.3),
/// `Ts = 0.01 s`, the parabola over 10 s, initial PID (0.2, 0.1, 0.05),
/// `Q = I, R = 0.1 I, S = 0.01 I`, 20 trials, `u_0^ff = 0`, and the known and
/// two varying tasks.
pub fn paper_experiment() -> Experiment {
    use crate::model::dc_motor;
    use crate::reference;
    let plant = dc_motor::printed_5_3();
    Experiment {
        nominal: plant.clone(),
        actual: plant,
        pid: PidGains::paper_initial(),
        reference: reference::paper_known_task(),
        weights: NoilcWeights::paper(),
        trials: 20,
        u0: None,
        fit: FitSettings::default(),
        comparison: None,
        backend: Backend::Dense,
        memory_budget: None,
        feedforward: Some(FeedforwardSettings::default()),
        relearn_tasks: true,
        constraints: crate::constrained_ilc::Constraints::None,
        tasks: vec![
            Task {
                name: "known".into(),
                trajectory: reference::paper_known_task(),
            },
            Task {
                name: "varying_yr1".into(),
                trajectory: reference::paper_varying_yr1(),
            },
            Task {
                name: "varying_yr2".into(),
                trajectory: reference::paper_varying_yr2(),
            },
        ],
    }
}

#[cfg(test)]
#[allow(clippy::excessive_precision)] // reference values pasted as printed
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Reference: numpy.linalg.lstsq on the same trial-20 data from the
    /// independent numpy implementation, tools/reference_values.py.
    #[test]
    fn paper_pipeline_reports_the_literal_fit_as_computed() {
        let res = run_experiment(&paper_experiment(), &mut ()).unwrap();
        let lit = res.literal.as_ref().unwrap();
        assert_relative_eq!(lit.fit.gains.kp, 105.71289633279547, max_relative = 1e-5);
        assert_relative_eq!(lit.fit.gains.ki, 43.05790299854871, max_relative = 1e-5);
        assert_relative_eq!(lit.fit.gains.kd, -5.760505923887343, max_relative = 1e-5);
        assert_relative_eq!(lit.fit.cond_phi, 27.317776511797064, max_relative = 1e-5);
        assert_relative_eq!(lit.max_pole_radius, 9.665826892539213, max_relative = 1e-5);
        assert!(!lit.stable);
        assert_eq!(res.tasks.len(), 3);
        for t in &res.tasks {
            let (id, init) = &t.controllers[0];
            assert_eq!(*id, ControllerId::InitialPid);
            assert!(!init.diverged && init.rmse.is_some());
            let (id, learned) = &t.controllers[1];
            assert_eq!(*id, ControllerId::LearnedLiteral);
            assert!(learned.diverged && learned.rmse.is_none());
            assert!(learned.record.y.iter().all(|v| v.is_finite()));
        }
        assert_eq!(res.tasks[1].new_from, Some(1001));
    }

    #[test]
    fn unstable_initial_loop_is_refused() {
        let mut exp = paper_experiment();
        exp.pid = PidGains::new(-5.0, 0.0, 0.0);
        let err = run_experiment(&exp, &mut ()).unwrap_err();
        assert!(matches!(err, Error::UnstableLoop { .. }), "{err:?}");
    }
}

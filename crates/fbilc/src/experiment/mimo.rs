//! A whole experiment on several axes (issue 28): a square MIMO plant under
//! one PID (2.5) per axis, MIMO NOILC (3.1)-(3.6) from trial to trial on the
//! dense or the Riccati backend, the analysis of the initial loop, the
//! learned PIDs per axis (Algorithm 2 (3.17) per axis, literal and
//! constrained so the MIMO loop keeps its stability and margins) and every
//! controller on every task.
//!
//! The learner uses the model; the trials run on the actual plant when one
//! is given (a learner is judged on plants that are not its model).
//!
//! RMSE over all outputs and samples: `sqrt(sum_i sum_t e_i(t)^2 / (p (N + 1)))`;
//! per output: `sqrt(sum_t e_i(t)^2 / (N + 1))`.

use crate::error::{Error, Result, MAX_MAGNITUDE};
use crate::fit::decentralised::{
    constrain_decentralised, fit_decentralised, AxisLimits, ConstrainedDecentralised,
    DecentralisedFit,
};
use crate::fit::mimo_feedforward::{fit_mimo_fir, MimoFir, AHEAD, BACK};
use crate::ilc::mimo::analysis::AxisMargins;
use crate::ilc::mimo::constrained::{InputLimits, MimoConstrained};
use crate::ilc::mimo::controller::MimoController;
use crate::ilc::mimo::riccati::MimoRiccati;
use crate::ilc::mimo::safeguard::{MimoSafeguard, Verdict};
use crate::ilc::mimo::{
    check_not_diverged, DecentralisedLoop, MimoLearner, MimoNoilc, MimoTrial, MimoWeights, Signals,
};
use crate::plant::mimo::MimoSs;
use crate::plant::PidGains;
use faer::c64;

/// Which MIMO NOILC backend computes the updates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MimoBackend {
    /// Dense up to [`DENSE_AUTO_MAX`] lifted inputs, Riccati above.
    #[default]
    Auto,
    /// The block-Toeplitz model and a Cholesky factor of `M`.
    Dense,
    /// The Riccati recursion, `O(N n^2)` per trial.
    Riccati,
}

/// The largest `m N` the automatic choice runs densely.
pub const DENSE_AUTO_MAX: usize = 2000;

/// The largest `m N` for which `beta` and `cond(G_d)` are computed (dense
/// SVDs, `O((m N)^3)`).
pub const SPECTRAL_MAX: usize = 2000;

/// A MIMO experiment's settings.
#[derive(Debug, Clone)]
pub struct MimoExperiment {
    /// The learner's model (discrete).
    pub model: MimoSs,
    /// The plant the trials run on, when it is not the model (discrete,
    /// the model's shape).
    pub actual: Option<MimoSs>,
    /// The feedback: one PID (2.5) or LTI controller per axis, or a full
    /// MIMO LTI controller ([`MimoController`]).
    pub controller: MimoController,
    /// `y_d(0..N)`, each sample one value per output.
    pub reference: Signals,
    /// Learning trials `kappa`.
    pub trials: usize,
    /// The NOILC backend.
    pub backend: MimoBackend,
    /// `Q` per output, `R` and `S` per input: per axis, one matrix or one
    /// matrix per sample ([`MimoWeights`]).
    pub weights: MimoWeights,
    /// What the constrained learned PIDs keep.
    pub fit_limits: AxisLimits,
    /// Named references the learned controllers are tried on.
    pub tasks: Vec<(String, Signals)>,
    /// The most entries a dense lifted model may have.
    pub max_dense_entries: usize,
    /// The drive's per-input limits on the total input (none: linear).
    pub limits: Option<InputLimits>,
    /// Whether each update keeps `limits` on the predicted trial (a QP,
    /// [`crate::ilc::mimo::constrained`]); with `false` the drive clips
    /// what the learner asks for.
    pub constrained: bool,
    /// Never build on a trial worse than the best ([`MimoResult::safeguard_notes`]).
    pub safeguard: bool,
}

/// Errors per trial.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialErrors {
    /// Over all outputs and samples (module docs).
    pub rmse: f64,
    /// Per output.
    pub rmse_by_output: Vec<f64>,
    /// `||e||_2` over all outputs and samples.
    pub error_norm: f64,
    /// Per input, the largest `|u(t)|` the drive applied.
    pub max_abs_u: Vec<f64>,
}

impl TrialErrors {
    /// The errors of a trial, and its largest inputs.
    pub fn of_trial(t: &MimoTrial) -> Self {
        let m = t.u.first().map_or(0, Vec::len);
        Self {
            max_abs_u: (0..m)
                .map(|i| t.u.iter().map(|v| v[i].abs()).fold(0.0, f64::max))
                .collect(),
            ..Self::of(&t.e)
        }
    }

    /// The errors of `y_d - y` (a trial's true errors under sensor noise).
    pub fn between(y_d: &[Vec<f64>], y: &[Vec<f64>]) -> Self {
        let e: Vec<Vec<f64>> = y_d
            .iter()
            .zip(y)
            .map(|(a, b)| a.iter().zip(b).map(|(a, b)| a - b).collect())
            .collect();
        Self::of(&e)
    }

    /// The errors of `e(0..N)`.
    pub fn of(e: &[Vec<f64>]) -> Self {
        let p = e.first().map_or(0, Vec::len);
        let len = e.len().max(1) as f64;
        let by: Vec<f64> = (0..p)
            .map(|i| (e.iter().map(|v| v[i] * v[i]).sum::<f64>() / len).sqrt())
            .collect();
        let ss: f64 = e.iter().flatten().map(|v| v * v).sum();
        Self {
            rmse: (ss / (len * p.max(1) as f64)).sqrt(),
            rmse_by_output: by,
            error_norm: ss.sqrt(),
            max_abs_u: Vec::new(),
        }
    }
}

/// The initial loop.
#[derive(Debug, Clone, PartialEq)]
pub struct MimoLoopAnalysis {
    /// Poles of the joined loop, largest modulus first.
    pub poles: Vec<c64>,
    /// Their largest modulus.
    pub max_pole_radius: f64,
    /// Loop-at-a-time margins per axis.
    pub margins: Vec<AxisMargins>,
    /// `||M^{-1} R||_2` of (4.6), dense, `m N <= SPECTRAL_MAX`.
    pub beta: Option<f64>,
    /// `cond(G_d)`, dense, `m N <= SPECTRAL_MAX`.
    pub cond_gd: Option<f64>,
    /// Why `beta` or `cond_gd` is absent.
    pub notes: Vec<String>,
}

/// One controller on one task.
#[derive(Debug, Clone, PartialEq)]
pub struct MimoTaskResult {
    /// `reference` (the learned task) or the task's name.
    pub task: String,
    /// `initial`, `learned_literal` or `learned_constrained`.
    pub controller: &'static str,
    /// Its errors without feedforward.
    pub errors: TrialErrors,
}

/// Everything a MIMO experiment produces.
#[derive(Debug, Clone)]
pub struct MimoResult {
    /// `dense`, `riccati` or `constrained` (the QP of
    /// [`crate::ilc::mimo::constrained`]).
    pub backend: &'static str,
    /// The initial loop.
    pub analysis: MimoLoopAnalysis,
    /// Trials `0..=kappa`.
    pub trials: Vec<TrialErrors>,
    /// Trial 0.
    pub first: MimoTrial,
    /// The last trial.
    pub last: MimoTrial,
    /// The trial the learned controllers are fitted on: the best with the
    /// safeguard on ([`Self::best_trial`]), else the last.
    pub fitted_on: MimoTrial,
    /// The feedforward the last trial ran, `u_ff(0..N-1)`.
    pub u_ff: Signals,
    /// The literal per-axis fit of [`Self::fitted_on`], or why it failed.
    pub literal: std::result::Result<DecentralisedFit, String>,
    /// The constrained per-axis fit, or why there is none.
    pub constrained: std::result::Result<ConstrainedDecentralised, String>,
    /// The learned reference feedforward `F` (every output to each input),
    /// or why there is none.
    pub feedforward: std::result::Result<MimoFir, String>,
    /// Every controller on the reference and every task.
    pub tasks: Vec<MimoTaskResult>,
    /// The trial with the smallest RMSE (with the safeguard on; the fits
    /// learn from it).
    pub best_trial: Option<usize>,
    /// What the safeguard did, trial by trial.
    pub safeguard_notes: Vec<String>,
}

/// One learning run ([`MimoExperiment::learning_run`]).
pub struct LearningRun {
    /// Trials `0..=kappa`, measured.
    pub trials: Vec<TrialErrors>,
    /// The true errors `y_d - y` per trial (with noise only).
    pub true_errors: Vec<TrialErrors>,
    /// Trial 0.
    pub first: MimoTrial,
    /// The last trial.
    pub last: MimoTrial,
    /// The safeguard's best trial (with the safeguard on).
    pub best: Option<MimoTrial>,
    /// What the safeguard did.
    pub notes: Vec<String>,
    /// The feedforward the last trial ran.
    pub u: Vec<f64>,
    /// The safeguard at the end.
    pub guard: MimoSafeguard,
}

/// The initial loop is unstable (largest pole modulus `rho`).
fn unstable(rho: f64) -> Error {
    Error::InvalidParameter {
        name: "controller",
        reason: format!(
            "the initial loop (the model under its controller) is unstable (largest pole \
             modulus {rho:.4}): learning needs a stable loop"
        ),
    }
}

/// The controllers learned from one trial ([`MimoExperiment::learn_controllers`]).
#[derive(Debug, Clone)]
pub struct LearnedControllers {
    /// The literal per-axis fit (3.17), or why it failed.
    pub literal: std::result::Result<DecentralisedFit, String>,
    /// The constrained per-axis fit, or why there is none.
    pub constrained: std::result::Result<ConstrainedDecentralised, String>,
    /// The learned reference feedforward `F`, or why there is none.
    pub feedforward: std::result::Result<MimoFir, String>,
}

/// A MIMO experiment's learner, built from the model
/// ([`MimoExperiment::learner`]).
pub struct BuiltLearner {
    /// The model under the initial PIDs.
    pub model_loop: DecentralisedLoop,
    /// The update.
    pub learner: Box<dyn MimoLearner + Send + Sync>,
    /// `dense`, `riccati` or `constrained`.
    pub backend: &'static str,
    /// `beta` and `cond(G_d)` (dense, when computed).
    pub spectral: Option<(f64, f64)>,
}

impl MimoExperiment {
    fn check(&self) -> Result<()> {
        let (m, p) = (self.model.inputs(), self.model.outputs());
        if let Some(a) = &self.actual {
            if (a.inputs(), a.outputs(), a.ts()) != (m, p, self.model.ts()) {
                return Err(Error::InvalidParameter {
                    name: "actual plant",
                    reason: format!(
                        "must have the model's {m} inputs, {p} outputs and sample time; it has \
                         {} inputs and {} outputs",
                        a.inputs(),
                        a.outputs()
                    ),
                });
            }
        }
        let check_ref = |name: &str, r: &Signals| -> Result<()> {
            if r.len() < 2 {
                return Err(Error::InvalidParameter {
                    name: "reference",
                    reason: format!("{name}: needs at least 2 samples (t = 0..N)"),
                });
            }
            if let Some(t) = r.iter().position(|v| v.len() != p) {
                return Err(Error::InvalidParameter {
                    name: "reference",
                    reason: format!(
                        "{name}: sample {t} has {} values, the plant has {p} outputs",
                        r[t].len()
                    ),
                });
            }
            crate::error::check_samples(r.len() - 1)?;
            for (t, row) in r.iter().enumerate() {
                let bad = |v: &f64| !v.is_finite() || v.abs() > MAX_MAGNITUDE;
                if let Some(i) = row.iter().position(bad) {
                    return Err(Error::InvalidParameter {
                        name: "reference",
                        reason: format!(
                            "{name}: sample {t}, output {i} is {:e}: values must be finite and \
                             at most {MAX_MAGNITUDE:e} in magnitude",
                            row[i]
                        ),
                    });
                }
            }
            Ok(())
        };
        crate::error::check_trials(self.trials)?;
        if let Some(l) = &self.limits {
            l.check(m)?;
        }
        check_ref("reference", &self.reference)?;
        for (name, r) in &self.tasks {
            check_ref(name, r)?;
        }
        Ok(())
    }

    /// The learner the experiment's model builds: constrained NOILC behind
    /// `limits` with `constrained`, else dense or Riccati NOILC by
    /// `backend`; with `spectral`, `beta` and `cond(G_d)` where the dense
    /// backend can compute them (`m N <= SPECTRAL_MAX`). Errors when the
    /// model's loop under the initial controller is unstable.
    pub fn learner(&self, spectral: bool) -> Result<BuiltLearner> {
        self.check()?;
        let model_loop = DecentralisedLoop::with_controller(&self.model, self.controller.clone())?;
        let rho = model_loop.max_pole_radius()?;
        if rho >= 1.0 {
            return Err(unstable(rho));
        }
        let m = model_loop.axes();
        let n = self.reference.len() - 1;
        let dense = match self.backend {
            MimoBackend::Dense => true,
            MimoBackend::Riccati => false,
            MimoBackend::Auto => m * n <= DENSE_AUTO_MAX,
        };
        let mut spectral_values = None;
        let (learner, backend): (Box<dyn MimoLearner + Send + Sync>, _) =
            if let (Some(l), true) = (&self.limits, self.constrained) {
                (
                    Box::new(MimoConstrained::new(
                        &model_loop,
                        &self.reference,
                        &self.weights,
                        l.clone(),
                    )?),
                    "constrained",
                )
            } else if dense {
                let g = model_loop.lifted(n, self.max_dense_entries)?;
                let learner = MimoNoilc::new(g, m, &self.weights)?;
                if spectral && m * n <= SPECTRAL_MAX {
                    spectral_values = Some(learner.spectral()?);
                }
                (Box::new(learner), "dense")
            } else {
                (
                    Box::new(MimoRiccati::new(&model_loop, n, &self.weights)?),
                    "riccati",
                )
            };
        Ok(BuiltLearner {
            model_loop,
            learner,
            backend,
            spectral: spectral_values,
        })
    }

    /// Runs the experiment (module docs).
    pub fn run(&self) -> Result<MimoResult> {
        self.check()?;
        let model_loop = DecentralisedLoop::with_controller(&self.model, self.controller.clone())?;
        let actual_loop = match &self.actual {
            Some(a) => DecentralisedLoop::with_controller(a, self.controller.clone())?,
            None => model_loop.clone(),
        };
        let m = model_loop.axes();
        let n = self.reference.len() - 1;
        let mut analysis = self.analyse(&model_loop)?;
        let built = self.learner(true)?;
        let (learner, backend) = (built.learner, built.backend);
        if let Some((beta, cond)) = built.spectral {
            analysis.beta = Some(beta);
            analysis.cond_gd = Some(cond);
        }
        if analysis.beta.is_none() {
            analysis.notes.push(if backend == "dense" {
                format!(
                    "beta and cond(G_d) come from dense SVDs, computed up to m N = {SPECTRAL_MAX} \
                     (this run: {})",
                    m * n
                )
            } else {
                format!(
                    "beta and cond(G_d) come from the dense backend's matrices; this run learns \
                     on the {backend} backend"
                )
            });
        }
        let run = self.learning_run(learner.as_ref(), &actual_loop, None)?;
        // The fits and the feedforward learn from the best trial when the
        // safeguard is on (the experience worth keeping), else the last.
        let best_trial = run.guard.best.as_ref().map(|b| b.trial);
        let fitted_on = run.best.unwrap_or_else(|| run.last.clone());
        let learned = self.learn_controllers(&model_loop, &fitted_on, &run.first);
        let (literal, constrained, feedforward) =
            (learned.literal, learned.constrained, learned.feedforward);
        let tasks = self.evaluate_tasks(&literal, &constrained, &feedforward)?;
        Ok(MimoResult {
            backend,
            analysis,
            trials: run.trials,
            first: run.first,
            last: run.last,
            fitted_on,
            u_ff: run.u.chunks(m).map(<[f64]>::to_vec).collect(),
            literal,
            constrained,
            feedforward,
            tasks,
            best_trial,
            safeguard_notes: run.notes,
        })
    }

    /// Algorithm 1 on several axes: trials `0..=kappa` on `lp` from a zero
    /// feedforward, each update by `learner` through the never-worse
    /// safeguard when it is on. With `seen`, trial `k` runs on the
    /// reference `seen(k)` the controller sees instead of `y_d` (a sensor's
    /// noise `n`: `y_d - n`, as the loop acts on `y_d - (y + n)`), its error
    /// is the measured one and its true error `y_d - y` is kept beside it
    /// (`crate::robust::mimo_noise`).
    pub fn learning_run(
        &self,
        learner: &dyn MimoLearner,
        lp: &DecentralisedLoop,
        seen: Option<&(dyn Fn(usize) -> Result<Signals> + Sync)>,
    ) -> Result<LearningRun> {
        let m = lp.axes();
        let n = self.reference.len() - 1;
        let mut u = vec![0.0; m * n];
        let mut trials = Vec::with_capacity(self.trials + 1);
        let mut true_errors = Vec::new();
        let (mut first, mut last) = (None, None);
        let mut guard = MimoSafeguard::default();
        let (mut best, mut notes) = (None, Vec::new());
        for k in 0..=self.trials {
            let rows: Signals = u.chunks(m).map(<[f64]>::to_vec).collect();
            let rec = match seen {
                None => self.trial(lp, &self.reference, &rows)?,
                Some(seen) => {
                    let rec = self.trial(lp, &seen(k)?, &rows)?;
                    true_errors.push(TrialErrors::between(&self.reference, &rec.y));
                    rec
                }
            };
            check_not_diverged(k, &self.reference, &rec)?;
            let errors = TrialErrors::of_trial(&rec);
            let window: Vec<f64> = rec.e[1..].iter().flatten().copied().collect();
            let rmse = errors.rmse;
            trials.push(errors);
            let verdict = if self.safeguard {
                let verdict = guard.judge(k, rmse, &u, &window, &rec.e);
                match &verdict {
                    Verdict::NewBest => best = Some(rec.clone()),
                    Verdict::Reverted { note, .. } => notes.push(note.clone()),
                    Verdict::Kept => {}
                }
                verdict
            } else {
                Verdict::Kept
            };
            if k < self.trials {
                u = guard.next(learner, &verdict, &u, &window)?;
            }
            if k == 0 {
                first = Some(rec.clone());
            }
            last = Some(rec);
        }
        Ok(LearningRun {
            trials,
            true_errors,
            first: first.expect("trial 0 ran"),
            last: last.expect("a trial ran"),
            best,
            notes,
            u,
            guard,
        })
    }

    /// The learned controllers from the trial `on` (the model's loop
    /// `model_loop`; `first`, a trial whose input is the initial
    /// controller's alone, for the PIDs nearest a non-PID controller): the
    /// literal per-axis fit (3.17), the constrained one, and the learned
    /// feedforward `F` from every output (module docs). What `run` and the
    /// rig's `fit-pid` and `feedforward` report.
    pub fn learn_controllers(
        &self,
        model_loop: &DecentralisedLoop,
        on: &MimoTrial,
        first: &MimoTrial,
    ) -> LearnedControllers {
        let literal = fit_decentralised(&self.model, on).map_err(|e| e.to_string());
        // The search starts from the initial PIDs, or with another
        // controller from the PIDs closest to it (fitted on `first`).
        let center = match self.controller.pid_gains() {
            Some(g) => Ok(g),
            None => fit_decentralised(&self.model, first)
                .map(|f| f.axes.iter().map(|a| a.gains).collect::<Vec<_>>())
                .map_err(|e| format!("no PIDs near the initial controller: {e}")),
        };
        let constrained = match (&literal, &center) {
            (Ok(fit), Ok(center)) => {
                constrain_decentralised(model_loop, center, fit, on, self.fit_limits)
                    .map_err(|e| e.to_string())
            }
            (Err(e), _) => Err(format!("no literal fit: {e}")),
            (_, Err(e)) => Err(e.clone()),
        };
        let n = on.u.len().saturating_sub(1);
        let feedforward = fit_mimo_fir(&on.y, &on.u[..n], BACK, AHEAD).map_err(|e| e.to_string());
        LearnedControllers {
            literal,
            constrained,
            feedforward,
        }
    }

    /// One trial of `lp`, behind the drive's limits when there are any.
    fn trial(&self, lp: &DecentralisedLoop, y_d: &Signals, u_ff: &Signals) -> Result<MimoTrial> {
        match &self.limits {
            Some(l) => lp.simulate_limited(y_d, u_ff, l),
            None => lp.simulate(y_d, u_ff),
        }
    }

    fn analyse(&self, lp: &DecentralisedLoop) -> Result<MimoLoopAnalysis> {
        let poles = lp.poles()?;
        let max_pole_radius = poles.iter().map(|z| z.norm()).fold(0.0, f64::max);
        if max_pole_radius >= 1.0 {
            return Err(unstable(max_pole_radius));
        }
        Ok(MimoLoopAnalysis {
            poles,
            max_pole_radius,
            margins: lp.axis_margins()?,
            beta: None,
            cond_gd: None,
            notes: Vec::new(),
        })
    }

    /// The initial and learned PIDs, alone and beside the learned
    /// feedforward (`two_dof_*`: `u = F(y_d) + C (y_d - y)`), on the
    /// reference and every task, on the actual plant; an unstable loop is
    /// left out.
    fn evaluate_tasks(
        &self,
        literal: &std::result::Result<DecentralisedFit, String>,
        constrained: &std::result::Result<ConstrainedDecentralised, String>,
        feedforward: &std::result::Result<MimoFir, String>,
    ) -> Result<Vec<MimoTaskResult>> {
        let plant = self.actual.as_ref().unwrap_or(&self.model);
        let f = feedforward.as_ref().ok();
        let pids = |g: Vec<PidGains>| MimoController::pids(&g);
        let mut controllers: Vec<(&'static str, MimoController, Option<&MimoFir>)> =
            vec![("initial", self.controller.clone(), None)];
        if let Ok(fit) = literal {
            controllers.push((
                "learned_literal",
                pids(fit.axes.iter().map(|a| a.gains).collect()),
                None,
            ));
        }
        if let Ok(c) = constrained {
            controllers.push(("learned_constrained", pids(c.gains.clone()), None));
        }
        if f.is_some() {
            controllers.push(("two_dof_initial", self.controller.clone(), f));
            if let Ok(c) = constrained {
                controllers.push(("two_dof_constrained", pids(c.gains.clone()), f));
            }
        }
        let mut out = Vec::new();
        let known = ("reference".to_string(), self.reference.clone());
        for (name, r) in std::iter::once(&known).chain(&self.tasks) {
            for (controller, feedback, ff) in &controllers {
                let lp = DecentralisedLoop::with_controller(plant, feedback.clone())?;
                // An unstable learned loop has no meaningful tracking error.
                if lp.max_pole_radius()? >= 1.0 {
                    continue;
                }
                let u_ff = match ff {
                    Some(f) => f.apply(r)?,
                    None => vec![vec![0.0; lp.axes()]; r.len() - 1],
                };
                let rec = self.trial(&lp, r, &u_ff)?;
                out.push(MimoTaskResult {
                    task: name.clone(),
                    controller,
                    errors: TrialErrors::of_trial(&rec),
                });
            }
        }
        Ok(out)
    }
}

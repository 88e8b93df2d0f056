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

use crate::error::{Error, Result};
use crate::fit::decentralised::{
    constrain_decentralised, fit_decentralised, AxisLimits, ConstrainedDecentralised,
    DecentralisedFit,
};
use crate::fit::mimo_feedforward::{fit_mimo_fir, MimoFir, AHEAD, BACK};
use crate::ilc::mimo::analysis::AxisMargins;
use crate::ilc::mimo::constrained::{InputLimits, MimoConstrained};
use crate::ilc::mimo::riccati::MimoRiccati;
use crate::ilc::mimo::{DecentralisedLoop, MimoLearner, MimoNoilc, MimoTrial, Signals};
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
    /// One PID per axis.
    pub pids: Vec<PidGains>,
    /// `y_d(0..N)`, each sample one value per output.
    pub reference: Signals,
    /// Learning trials `kappa`.
    pub trials: usize,
    /// The NOILC backend.
    pub backend: MimoBackend,
    /// Per output.
    pub q: Vec<f64>,
    /// Per input.
    pub r: Vec<f64>,
    /// Per input.
    pub s: Vec<f64>,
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
    /// The learned feedforward of the last trial, `u_ff(0..N-1)`.
    pub u_ff: Signals,
    /// The literal per-axis fit of the last trial, or why it failed.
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

/// The best trial so far.
#[derive(Debug)]
struct Best {
    trial: usize,
    rmse: f64,
    u: Vec<f64>,
    e: Vec<f64>,
    record: MimoTrial,
}

/// Never build on a trial worse than the best (the SISO guard's rule 3,
/// [`crate::ilc::guard`], without its noise term: these trials have no
/// noise): a trial whose mean-square error exceeds the best trial's by more
/// than 10 % is not built on; the next feedforward starts again from the
/// best trial's feedforward and error with the step `gamma` halved,
/// `u = u_best + gamma (L(u_best, e_best) - u_best)`, a relaxation that
/// keeps the limits when `L` does (the predicted input is affine in `u`).
#[derive(Debug)]
struct Safeguard {
    best: Option<Best>,
    gamma: f64,
    notes: Vec<String>,
}

impl Default for Safeguard {
    fn default() -> Self {
        Self {
            best: None,
            gamma: 1.0,
            notes: Vec::new(),
        }
    }
}

impl Safeguard {
    /// The base `(u, e)` the next update starts from, after trial `k`.
    fn judge(
        &mut self,
        k: usize,
        rmse: f64,
        u: &[f64],
        e: &[f64],
        rec: &MimoTrial,
    ) -> (Vec<f64>, Vec<f64>) {
        match &self.best {
            Some(b) if rmse * rmse > 1.1 * b.rmse * b.rmse => {
                self.gamma *= 0.5;
                self.notes.push(format!(
                    "trial {k}: RMSE {rmse:.4e} is more than 5 % over the best trial {}'s \
                     {:.4e}: the next feedforward starts again from trial {} with the step \
                     halved to {}",
                    b.trial, b.rmse, b.trial, self.gamma
                ));
                (b.u.clone(), b.e.clone())
            }
            Some(b) if rmse >= b.rmse => (u.to_vec(), e.to_vec()),
            _ => {
                self.best = Some(Best {
                    trial: k,
                    rmse,
                    u: u.to_vec(),
                    e: e.to_vec(),
                    record: rec.clone(),
                });
                (u.to_vec(), e.to_vec())
            }
        }
    }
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
            Ok(())
        };
        if let Some(l) = &self.limits {
            l.check(m)?;
        }
        check_ref("reference", &self.reference)?;
        for (name, r) in &self.tasks {
            check_ref(name, r)?;
        }
        Ok(())
    }

    /// Runs the experiment (module docs).
    pub fn run(&self) -> Result<MimoResult> {
        self.check()?;
        let model_loop = DecentralisedLoop::new(&self.model, &self.pids)?;
        let actual_loop = match &self.actual {
            Some(a) => DecentralisedLoop::new(a, &self.pids)?,
            None => model_loop.clone(),
        };
        let m = model_loop.axes();
        let n = self.reference.len() - 1;
        let dense = match self.backend {
            MimoBackend::Dense => true,
            MimoBackend::Riccati => false,
            MimoBackend::Auto => m * n <= DENSE_AUTO_MAX,
        };
        let mut analysis = self.analyse(&model_loop)?;
        let (learner, backend): (Box<dyn MimoLearner>, _) =
            if let (Some(l), true) = (&self.limits, self.constrained) {
                (
                    Box::new(MimoConstrained::new(
                        &model_loop,
                        &self.reference,
                        &self.q,
                        &self.r,
                        &self.s,
                        l.clone(),
                    )?),
                    "constrained",
                )
            } else if dense {
                let g = model_loop.lifted(n, self.max_dense_entries)?;
                let learner = MimoNoilc::new(g, m, &self.q, &self.r, &self.s)?;
                if m * n <= SPECTRAL_MAX {
                    let (beta, cond) = learner.spectral()?;
                    analysis.beta = Some(beta);
                    analysis.cond_gd = Some(cond);
                }
                (Box::new(learner), "dense")
            } else {
                (
                    Box::new(MimoRiccati::new(&model_loop, n, &self.q, &self.r, &self.s)?),
                    "riccati",
                )
            };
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
        let mut u = vec![0.0; m * n];
        let mut trials = Vec::with_capacity(self.trials + 1);
        let mut first = None;
        let mut last = None;
        let mut guard = Safeguard::default();
        for k in 0..=self.trials {
            let rows: Signals = u.chunks(m).map(<[f64]>::to_vec).collect();
            let rec = self.trial(&actual_loop, &self.reference, &rows)?;
            let errors = TrialErrors::of_trial(&rec);
            let window: Vec<f64> = rec.e[1..].iter().flatten().copied().collect();
            let (base_u, base_e) = if self.safeguard {
                guard.judge(k, errors.rmse, &u, &window, &rec)
            } else {
                (u.clone(), window)
            };
            trials.push(errors);
            if k < self.trials {
                let step = learner.update(&base_u, &base_e)?;
                u = base_u
                    .iter()
                    .zip(&step)
                    .map(|(a, b)| a + guard.gamma * (b - a))
                    .collect();
            }
            if k == 0 {
                first = Some(rec.clone());
            }
            last = Some(rec);
        }
        // The fits and the feedforward learn from the best trial when the
        // safeguard is on (the experience worth keeping), else the last.
        let (best_trial, notes) = (guard.best.as_ref().map(|b| b.trial), guard.notes);
        let last = match guard.best {
            Some(b) => b.record,
            None => last.expect("a trial ran"),
        };
        let first = first.expect("trial 0 ran");
        let literal = fit_decentralised(&self.model, &last).map_err(|e| e.to_string());
        let constrained = match &literal {
            Ok(fit) => {
                constrain_decentralised(&self.model, &self.pids, fit, &last, self.fit_limits)
                    .map_err(|e| e.to_string())
            }
            Err(e) => Err(format!("no literal fit: {e}")),
        };
        let u_applied: Signals = last.u[..n].to_vec();
        let feedforward = fit_mimo_fir(&last.y, &u_applied, BACK, AHEAD).map_err(|e| e.to_string());
        let tasks = self.evaluate_tasks(&literal, &constrained, &feedforward)?;
        Ok(MimoResult {
            backend,
            analysis,
            trials,
            first,
            last,
            u_ff: u.chunks(m).map(<[f64]>::to_vec).collect(),
            literal,
            constrained,
            feedforward,
            tasks,
            best_trial,
            safeguard_notes: notes,
        })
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
            return Err(Error::InvalidParameter {
                name: "pid",
                reason: format!(
                    "the initial decentralised loop is unstable (largest pole modulus \
                     {max_pole_radius:.4}): learning needs a stable loop"
                ),
            });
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
        let mut controllers: Vec<(&'static str, Vec<PidGains>, Option<&MimoFir>)> =
            vec![("initial", self.pids.clone(), None)];
        if let Ok(fit) = literal {
            controllers.push((
                "learned_literal",
                fit.axes.iter().map(|a| a.gains).collect(),
                None,
            ));
        }
        if let Ok(c) = constrained {
            controllers.push(("learned_constrained", c.gains.clone(), None));
        }
        if f.is_some() {
            controllers.push(("two_dof_initial", self.pids.clone(), f));
            if let Ok(c) = constrained {
                controllers.push(("two_dof_constrained", c.gains.clone(), f));
            }
        }
        let mut out = Vec::new();
        let known = ("reference".to_string(), self.reference.clone());
        for (name, r) in std::iter::once(&known).chain(&self.tasks) {
            for (controller, gains, ff) in &controllers {
                let lp = DecentralisedLoop::new(plant, gains)?;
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

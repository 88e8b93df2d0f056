//! Learning on the plant you have: every trial checks the model, the
//! learner never builds on a trial worse than its best, the model is
//! corrected from the trials, and the gain shrinks at the noise floor.
//!
//! [`Guard`] wraps any [`NoilcLearner`] (built on the given model) and
//! keeps a [`GuardState`] from trial to trial (in memory for a run, on disk
//! for the rig). After trial `k` ([`Guard::step`]):
//!
//! 1. **Noise floor.** `sigma` is estimated from the trial's own error by
//!    the second-difference estimator `sigma = 1.4826 median|D^2 e| / sqrt 6`
//!    (`D^2 e(t) = e(t+1) - 2 e(t) + e(t-1)` cancels a smooth tracking error
//!    and has variance `6 sigma^2` on white noise; the median ignores the
//!    few samples where the error bends sharply); the state keeps the
//!    smallest estimate seen, since a sensor does not get quieter.
//! 2. **Model check.** The measured change of the error `e_k - e_{k-1}`
//!    against the change the given model predicts for the applied change of
//!    feedforward, `-G (a_k - a_{k-1})` ([`ModelCheck`]): the relative
//!    mismatch, the part noise explains (`sqrt(2 m) sigma` over the
//!    prediction's norm), and what the mismatch looks like (gain, delay,
//!    resonance or unexplained).
//! 3. **Never worse.** With the safeguard on, a trial whose mean-square
//!    error exceeds the best trial's by more than 10 % (5 % in RMS) plus three
//!    standard deviations of noise (`6 sigma^2 / sqrt m`) is not built on:
//!    the next feedforward starts again from the best trial's feedforward
//!    and error, with the step halved.
//! 4. **Model correction** (`model = "adaptive"`): the controller is known
//!    exactly, the plant is not, so the plant is corrected: `P = P0 f` with
//!    `f` an FIR input-side correction of `L` taps (a delay, a gain error, a
//!    drive lag or a resonance is a short `f`; the closed loop's own
//!    response is long). Each pair of consecutive trials whose predicted
//!    change is well above the noise (three times `sqrt(2 m) sigma`) gives
//!    `y_k - y_{k-1} = f * (P0 (u_k - u_{k-1}))` from the measured plant input
//!    `u` ([`ImpulseEstimator`], prior `f0` = the unit impulse). The update
//!    uses NOILC (3.5) on the corrected loop `P0 f / (1 + C P0 f)`, on the
//!    dense backend (trials up to [`ADAPTIVE_MAX_SAMPLES`]).
//! 5. **Noise** (`noise_gain = "decreasing"`). On a model that explains
//!    the trials, `z_k = e_k + G a_k` is the error the loop would have with
//!    no feedforward: the same on every trial but for the noise. The guard
//!    keeps `r`, the average of `z` over the trials since it last changed
//!    (a Kalman filter of a constant with no process noise, whose gain on
//!    the newest trial is `1 / j` after `j` trials), and learns from
//!    `r - G a_k` instead of `e_k`: the new trial's noise enters the
//!    feedforward with the weight `1 / j`, the gain that shrinks at the
//!    noise floor of Saab's stochastic ILC (2001) and of Butcher, Karimi,
//!    Longchamp (2008), while the learner's own rate on the repeating error
//!    is unchanged (the averaged error equals the measured one but for its
//!    noise). `z_k` joins the average only while it differs from `r` by
//!    what the noise explains (`ms(z_k - r) <= 2 sigma^2 (1 + 1/j)`); a
//!    larger difference (a transient, a model that is being corrected, a
//!    changed plant) starts the average again from `z_k`, which is plain
//!    learning from `e_k`.
//!
//! The update from a base `(a, e)` with a step `gamma` is
//! `a + gamma (L(a, e) - a)`, `L` the NOILC update: a relaxation, which for
//! `0 < gamma <= 1` keeps Theorem 4.1's convergence on the exact model and
//! keeps the actuator's limits when `L` does (the feasible set is convex).

mod check;

use check::relative_distance;
pub use check::{mean_square, model_check, noise_sigma, MismatchKind, ModelCheck, MISMATCH_WARN};

use crate::error::{check_len, Result};
use crate::ilc::identify::{IdentifiedModel, ImpulseEstimator, PairStats};
use crate::ilc::runner::run_trials;
use crate::ilc::{
    DenseNoilc, IlcSolution, Learner, LiftedSystem, NoilcLearner, Observer, TrialPlant,
    UpdateReport,
};
use crate::linalg::causal_convolution;
use crate::plant::{ClosedLoop, Disturbances, PidGains, TrialRecord};

/// The largest lifted window on which `model = "adaptive"` corrects the
/// model (its update factors a dense `m x m` matrix per trial); beyond it
/// the given model is kept and [`TrialCheck::notes`] says so.
pub const ADAPTIVE_MAX_SAMPLES: usize = 3000;

/// The taps of the plant correction `f` identified unless set (at most
/// the trial's `N + 1`).
pub const DEFAULT_TAPS: usize = 250;

/// How far (in mean square, over the noise's) a trial's repeating error
/// may differ from the average and still join it ([`Guard`], item 5).
pub const FLOOR_FACTOR: f64 = 2.0;

/// Which model the learner learns with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ModelMode {
    /// The model as given (the paper).
    Given,
    /// The given model corrected from the trials (default).
    #[default]
    Adaptive,
}

impl ModelMode {
    /// `given` or `adaptive`.
    pub fn name(self) -> &'static str {
        match self {
            ModelMode::Given => "given",
            ModelMode::Adaptive => "adaptive",
        }
    }
}

/// How the guard acts (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardSettings {
    /// Never build on a trial worse than the best.
    pub safeguard: bool,
    /// The model learned with.
    pub model: ModelMode,
    /// Average the repeating error over the trials at the noise floor.
    pub decreasing_gain: bool,
    /// Taps of the plant correction to identify (`None`: [`DEFAULT_TAPS`]).
    pub taps: Option<usize>,
}

impl Default for GuardSettings {
    fn default() -> Self {
        Self {
            safeguard: true,
            model: ModelMode::Adaptive,
            decreasing_gain: true,
            taps: None,
        }
    }
}

impl GuardSettings {
    /// The paper's Algorithm 1 as printed: no safeguard, the given model,
    /// a constant gain.
    pub fn paper() -> Self {
        Self {
            safeguard: false,
            model: ModelMode::Given,
            decreasing_gain: false,
            taps: None,
        }
    }

    /// Whether the guard changes anything about plain NOILC.
    pub fn is_plain(&self) -> bool {
        !self.safeguard && self.model == ModelMode::Given && !self.decreasing_gain
    }
}

/// The best trial so far: what a revert returns to.
#[derive(Debug, Clone, PartialEq)]
pub struct BestTrial {
    /// Its index.
    pub trial: usize,
    /// Its lifted mean-square error.
    pub ms: f64,
    /// Its learned feedforward (lifted window).
    pub u_ff: Vec<f64>,
    /// Its lifted error.
    pub e: Vec<f64>,
}

/// The previous trial as the guard keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct Previous {
    /// Learned feedforward (lifted window).
    pub a: Vec<f64>,
    /// Lifted error.
    pub e: Vec<f64>,
    /// Measured error `e(0..N)`.
    pub e_full: Vec<f64>,
    /// Plant input `u(0..N)`.
    pub u: Vec<f64>,
}

/// What the guard keeps from trial to trial.
#[derive(Debug, Clone, PartialEq)]
pub struct GuardState {
    /// The best trial.
    pub best: Option<BestTrial>,
    /// The safeguard's step factor (1, halved on every revert).
    pub step: f64,
    /// Reverts so far.
    pub reverts: usize,
    /// Trials in the average `repeat` less one (0: the last trial only).
    pub floor_trials: usize,
    /// The average repeating error `r` (`noise_gain = "decreasing"`, item 5
    /// of the module docs), lifted window.
    pub repeat: Option<Vec<f64>>,
    /// The smallest noise estimate seen.
    pub sigma: Option<f64>,
    /// The previous trial: learned feedforward and error (lifted window),
    /// the whole measured error `e(0..N)` and plant input `u(0..N)`.
    pub previous: Option<Previous>,
    /// The identification's statistics (`model = "adaptive"`).
    pub pairs: Option<PairStats>,
    /// The corrected loop's Markov parameters (lifted window) the last
    /// update used (`None`: the given model).
    pub planned: Option<Vec<f64>>,
}

impl Default for GuardState {
    fn default() -> Self {
        Self {
            best: None,
            step: 1.0,
            reverts: 0,
            floor_trials: 0,
            repeat: None,
            sigma: None,
            previous: None,
            pairs: None,
            planned: None,
        }
    }
}

/// What the guard did after a trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GuardAction {
    /// Learned from this trial.
    Learned,
    /// Learned from the best trial instead, with the step halved.
    Reverted {
        /// The trial returned to.
        to: usize,
    },
}

impl GuardAction {
    /// `learned` or `reverted to trial k`.
    pub fn describe(&self) -> String {
        match self {
            GuardAction::Learned => "learned".to_string(),
            GuardAction::Reverted { to } => format!("reverted to trial {to}"),
        }
    }
}

impl TrialCheck {
    /// The warning of this trial's model check, or `None`: how far the
    /// measured error change is from the given model's prediction, how much
    /// of that the noise explains, and what the mismatch looks like.
    pub fn warning(&self, ts: f64) -> Option<String> {
        let g = self.given.filter(|g| g.warns)?;
        Some(format!(
            "trial {}: the measured error change differs from the given model's prediction by \
             {:.0} % (noise explains {:.0} %): {}",
            self.trial,
            100.0 * g.mismatch,
            100.0 * g.noise_level.min(9.99),
            g.kind
                .map_or_else(|| "unnamed".to_string(), |k| k.describe(ts))
        ))
    }
}

/// One trial as the guard saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialCheck {
    /// The trial.
    pub trial: usize,
    /// The noise estimate from this trial.
    pub sigma: f64,
    /// The lifted RMS error.
    pub rms: f64,
    /// Against the given model (from trial 1 on).
    pub given: Option<ModelCheck>,
    /// Against the model that planned this trial when it was the corrected one.
    pub corrected_mismatch: Option<f64>,
    /// What the guard did.
    pub action: GuardAction,
    /// The step applied to the update (the safeguard's).
    pub step: f64,
    /// Trials in the averaged repeating error the update learned from
    /// (`noise_gain = "decreasing"`; 1: this trial's error as measured, 0:
    /// the constant gain).
    pub averaged_trials: usize,
    /// The predicted error change (for the figure), from trial 1 on.
    pub predicted: Option<Vec<f64>>,
    /// The measured error change, from trial 1 on.
    pub measured: Option<Vec<f64>>,
    /// The corrected model, when one was identified (kept for the last
    /// trial of a run only; [`TrialCheck::model_fit`] for every trial).
    pub identified: Option<IdentifiedModel>,
    /// The corrected model's fit to the pairs so far.
    pub model_fit: Option<f64>,
    /// Notes (e.g. why the model stayed given).
    pub notes: Vec<String>,
    /// How the update was computed (the constrained learner's QP).
    pub report: UpdateReport,
}

/// What [`Guard::compare`] found.
#[derive(Default)]
struct Compared {
    check: Option<ModelCheck>,
    corrected_mismatch: Option<f64>,
    predicted: Option<Vec<f64>>,
    measured: Option<Vec<f64>>,
    identified: Option<IdentifiedModel>,
}

/// The guard around a learner (module docs).
pub struct Guard<'a> {
    learner: &'a NoilcLearner,
    nominal: ClosedLoop,
    settings: GuardSettings,
    /// The given plant's Markov parameters `h_0..h_N` when the model is
    /// corrected.
    plant_markov: Option<Vec<f64>>,
    taps: usize,
}

impl<'a> Guard<'a> {
    /// The guard of `learner`, built on the loop `nominal`.
    pub fn new(learner: &'a NoilcLearner, nominal: &ClosedLoop, settings: GuardSettings) -> Self {
        let n = learner.trial_len();
        // The correction's model P0 f / (1 + C P0 f) is of a sampled loop
        // learning at the plant input: off for any other loop.
        let adaptive = settings.model == ModelMode::Adaptive
            && learner.n() <= ADAPTIVE_MAX_SAMPLES
            && !matches!(learner, NoilcLearner::Constrained(_))
            && nominal.injection() == crate::plant::closed_loop::Injection::Input
            && !nominal.is_continuous();
        Self {
            learner,
            nominal: nominal.linear(),
            settings,
            plant_markov: adaptive.then(|| nominal.plant().markov(n + 1)),
            taps: settings.taps.unwrap_or(DEFAULT_TAPS).clamp(1, n + 1),
        }
    }

    /// The settings.
    pub fn settings(&self) -> &GuardSettings {
        &self.settings
    }

    /// Whether the model is corrected from the trials.
    pub fn corrects_model(&self) -> bool {
        self.plant_markov.is_some()
    }

    /// `G a` on the given model over the lifted window: the linear nominal
    /// loop run from rest with no reference (`O(N)`).
    pub fn predict(&self, a: &[f64]) -> Result<Vec<f64>> {
        let n = self.learner.trial_len();
        let full = self.learner.full_feedforward(a)?;
        let rec = self
            .nominal
            .simulate(&vec![0.0; n + 1], &full, &Disturbances::none())?;
        Ok(rec.y[self.learner.relative_degree()..].to_vec())
    }

    /// After trial `trial` ran the learned feedforward `a` (lifted window)
    /// and measured the lifted error `e`, the whole error `e_full(0..N)` and
    /// the plant input `u(0..N)`: the next learned feedforward, and what the
    /// guard saw and did. `state` is updated.
    pub fn step(
        &self,
        state: &mut GuardState,
        trial: usize,
        a: &[f64],
        e: &[f64],
        measured: &TrialRecord,
    ) -> Result<(Vec<f64>, TrialCheck)> {
        let m = self.learner.n();
        let n = self.learner.trial_len();
        check_len("learned feedforward", a, m)?;
        check_len("lifted error", e, m)?;
        check_len("trial error e(0..N)", &measured.e, n + 1)?;
        check_len("plant input u(0..N)", &measured.u_applied, n + 1)?;
        let ms = mean_square(e);
        let sigma_k = noise_sigma(e);
        let sigma = state.sigma.map_or(sigma_k, |s| s.min(sigma_k));
        state.sigma = Some(sigma);
        let mut notes = Vec::new();
        if self.settings.model == ModelMode::Adaptive && !self.corrects_model() && trial == 0 {
            notes.push(self.why_given());
        }
        let seen = self.compare(state, a, e, measured, sigma)?;
        state.previous = Some(Previous {
            a: a.to_vec(),
            e: e.to_vec(),
            e_full: measured.e.clone(),
            u: measured.u_applied.clone(),
        });
        let improved = state.best.as_ref().is_none_or(|b| ms < b.ms);
        let worse = state
            .best
            .as_ref()
            .is_some_and(|b| ms > 1.1025 * b.ms + 6.0 * sigma * sigma / (m as f64).sqrt());
        let action = match &state.best {
            Some(b) if self.settings.safeguard && worse => {
                state.step *= 0.5;
                state.reverts += 1;
                GuardAction::Reverted { to: b.trial }
            }
            _ => GuardAction::Learned,
        };
        if improved {
            state.best = Some(BestTrial {
                trial,
                ms,
                u_ff: a.to_vec(),
                e: e.to_vec(),
            });
        }
        let (base_a, base_e) = match (&action, &state.best) {
            (GuardAction::Reverted { .. }, Some(b)) => (b.u_ff.clone(), b.e.clone()),
            _ => (a.to_vec(), e.to_vec()),
        };
        let corrected = match &state.planned {
            Some(g) => Some(self.corrected_learner(g)?),
            None => None,
        };
        let learn_e = if self.settings.decreasing_gain && action == GuardAction::Learned {
            let restart = seen.identified.is_some();
            self.averaged_error(state, corrected.as_ref(), a, e, sigma, restart)?
        } else {
            // A revert learns from the best trial itself; the average
            // starts again after it.
            state.repeat = None;
            state.floor_trials = 0;
            base_e
        };
        let (full, report) = match &corrected {
            Some(l) => (l.update(&base_a, &learn_e)?, UpdateReport::default()),
            None => self.learner.update_reported(&base_a, &learn_e)?,
        };
        let gain = state.step;
        // A whole step is the update itself, bit for bit.
        let next: Vec<f64> = if gain == 1.0 {
            full
        } else {
            base_a
                .iter()
                .zip(&full)
                .map(|(u, v)| u + gain * (v - u))
                .collect()
        };
        crate::error::check_finite("guarded update", &next)?;
        Ok((
            next,
            TrialCheck {
                trial,
                sigma: sigma_k,
                rms: ms.sqrt(),
                given: seen.check,
                corrected_mismatch: seen.corrected_mismatch,
                action,
                step: gain,
                averaged_trials: if self.settings.decreasing_gain && action == GuardAction::Learned
                {
                    state.floor_trials + 1
                } else {
                    usize::from(self.settings.decreasing_gain)
                },
                predicted: seen.predicted,
                measured: seen.measured,
                model_fit: seen.identified.as_ref().map(|i| i.fit),
                identified: seen.identified,
                notes,
                report,
            },
        ))
    }

    /// Items 2 and 4 of the module docs: this trial against the previous
    /// one on the given (and the corrected) model, and the new pair.
    fn compare(
        &self,
        state: &mut GuardState,
        a: &[f64],
        e: &[f64],
        measured: &TrialRecord,
        sigma: f64,
    ) -> Result<Compared> {
        let m = self.learner.n();
        let mut seen = Compared::default();
        let estimator = self.estimator(state)?;
        if let Some(prev) = &state.previous {
            let da = difference(a, &prev.a);
            let de = difference(e, &prev.e);
            let gda = self.predict(&da)?;
            let pred: Vec<f64> = gda.iter().map(|v| -v).collect();
            let c = model_check(&pred, &de, sigma, self.nominal.ts());
            if let Some(planned) = &state.planned {
                // The corrected model that planned this trial.
                let p = LiftedSystem::from_window(planned.clone(), 1, 1.0)?.apply(&da)?;
                seen.corrected_mismatch = Some(relative_distance(&de, &p, -1.0));
            }
            if let (Some(mut est), Some(h)) = (estimator, &self.plant_markov) {
                let floor = 3.0 * (2.0 * m as f64).sqrt() * sigma;
                if c.predicted_norm > floor {
                    // dy = f * (P0 du): the given plant's response to the
                    // measured change of its input is the regressor.
                    let dy = difference(&prev.e_full, &measured.e);
                    let w = causal_convolution(h, &difference(&measured.u_applied, &prev.u));
                    est.add_pair(&w, &dy)?;
                    if let Some(id) = est.estimate()? {
                        state.planned = Some(self.corrected_loop(h, &id.markov));
                        seen.identified = Some(id);
                    }
                    state.pairs = Some(est.stats().clone());
                }
            }
            seen.predicted = Some(pred);
            seen.measured = Some(de);
            seen.check = Some(c);
        }
        Ok(seen)
    }

    fn why_given(&self) -> String {
        if matches!(self.learner, NoilcLearner::Constrained(_)) {
            "model = \"adaptive\": the constrained learner keeps the given model (its limits are \
             on the model's predicted input); the safeguard still acts"
                .to_string()
        } else {
            format!(
                "model = \"adaptive\": the lifted window has {} samples, above the {} on which \
                 the model is corrected (a dense update per trial); the given model is kept and \
                 the safeguard still acts",
                self.learner.n(),
                ADAPTIVE_MAX_SAMPLES
            )
        }
    }

    fn estimator(&self, state: &GuardState) -> Result<Option<ImpulseEstimator>> {
        if !self.corrects_model() {
            return Ok(None);
        }
        // The prior correction is none: the unit impulse.
        let mut prior = vec![0.0; self.taps];
        prior[0] = 1.0;
        Ok(Some(match &state.pairs {
            Some(s) => ImpulseEstimator::from_stats(prior, s.clone())?,
            None => ImpulseEstimator::new(prior)?,
        }))
    }

    /// The lifted-window Markov parameters `g_r..g_N` of the loop
    /// `P0 f / (1 + C P0 f)` with the PID (2.5) of the nominal loop.
    pub fn corrected_loop(&self, plant_markov: &[f64], f: &[f64]) -> Vec<f64> {
        let h = causal_convolution(f, plant_markov);
        let g = match self.nominal.pid_gains() {
            Some(pid) => closed_loop_markov(&h, pid, self.nominal.ts()),
            None => closed_loop_markov_with(&h, &self.nominal.controller_ss().markov(h.len())),
        };
        g[self.learner.relative_degree()..].to_vec()
    }

    /// NOILC (3.5) on the corrected model with the learner's own weights.
    fn corrected_learner(&self, markov: &[f64]) -> Result<DenseNoilc> {
        let lifted = LiftedSystem::from_window(
            markov.to_vec(),
            self.learner.relative_degree(),
            self.nominal.ts(),
        )?;
        DenseNoilc::new(lifted, self.learner.weights().clone())
    }

    /// Item 5 of the module docs: the error to learn from, `r - G a`, `r`
    /// the average repeating error `z = e + G a` over the trials at the
    /// noise floor (`G` the model the update uses). `restart` (a revert, a
    /// new correction of the model) starts the average again; so does a
    /// trial whose `z` differs from it by more than the noise explains.
    /// Returns `e` itself when the average holds one trial.
    fn averaged_error(
        &self,
        state: &mut GuardState,
        corrected: Option<&DenseNoilc>,
        a: &[f64],
        e: &[f64],
        sigma: f64,
        restart: bool,
    ) -> Result<Vec<f64>> {
        let ga = match corrected {
            Some(l) => l.lifted().apply(a)?,
            None => self.predict(a)?,
        };
        let z: Vec<f64> = e.iter().zip(&ga).map(|(e, g)| e + g).collect();
        let joins = state.repeat.as_ref().is_some_and(|r| {
            let count = (state.floor_trials + 1) as f64;
            !restart
                && r.len() == z.len()
                && mean_square(&difference(&z, r))
                    <= FLOOR_FACTOR * sigma * sigma * (1.0 + 1.0 / count)
        });
        match (&mut state.repeat, joins) {
            (Some(r), true) => {
                state.floor_trials += 1;
                let w = 1.0 / (state.floor_trials + 1) as f64;
                for (r, z) in r.iter_mut().zip(&z) {
                    *r += w * (z - *r);
                }
            }
            _ => {
                state.floor_trials = 0;
                state.repeat = Some(z);
                return Ok(e.to_vec());
            }
        }
        let r = state.repeat.as_deref().unwrap_or(e);
        Ok(r.iter().zip(&ga).map(|(r, g)| r - g).collect())
    }
}

/// Algorithm 1 with the guard: [`crate::ilc::run_ilc`] whose learning
/// step is [`Guard::step`]. Returns the run and each trial's check; only the
/// last check keeps its error-change series and identified model (a long
/// run would otherwise hold `O(N)` per trial).
pub fn run_guarded<P: TrialPlant, O: Observer>(
    guard: &Guard<'_>,
    plant: &mut P,
    u0: Vec<f64>,
    kappa: usize,
    observer: &mut O,
) -> Result<(IlcSolution, Vec<TrialCheck>, GuardState)> {
    let mut state = GuardState::default();
    let mut checks: Vec<TrialCheck> = Vec::with_capacity(kappa + 1);
    let sol = run_trials(
        guard.learner,
        plant,
        u0,
        kappa,
        observer,
        &mut |k, a, e, rec| {
            let (next, check) = guard.step(&mut state, k, a, e, rec)?;
            if let Some(prev) = checks.last_mut() {
                prev.predicted = None;
                prev.measured = None;
                prev.identified = None;
            }
            let report = check.report;
            checks.push(check);
            Ok((next, report))
        },
    )?;
    Ok((sol, checks, state))
}

/// `x - y`, elementwise.
fn difference(x: &[f64], y: &[f64]) -> Vec<f64> {
    x.iter().zip(y).map(|(a, b)| a - b).collect()
}

/// The impulse response from `u_ff` to `y` of the loop closed by the PID
/// (2.5) around a plant of impulse response `h` (`h_0 = 0`):
/// `g = h - (h * c) * g`, `c` the PID's impulse response
/// (`c_0 = Kp + Ki Ts + Kd / Ts`, `c_1 = Ki Ts - Kd / Ts`, `c_t = Ki Ts`).
/// `O(len^2)`.
pub fn closed_loop_markov(h: &[f64], pid: PidGains, ts: f64) -> Vec<f64> {
    let len = h.len();
    let c: Vec<f64> = (0..len)
        .map(|t| match t {
            0 => pid.kp + pid.ki * ts + pid.kd / ts,
            1 => pid.ki * ts - pid.kd / ts,
            _ => pid.ki * ts,
        })
        .collect();
    closed_loop_markov_with(h, &c)
}

/// [`closed_loop_markov`] for any controller given by its impulse response
/// `c(0..len)` (`c(0) = D_c`).
pub fn closed_loop_markov_with(h: &[f64], c: &[f64]) -> Vec<f64> {
    let len = h.len();
    let q = causal_convolution(c, h);
    let mut g = vec![0.0; len];
    for t in 0..len {
        let mut v = h[t];
        for j in 1..=t {
            v -= q[j] * g[t - j];
        }
        g[t] = v;
    }
    g
}

//! Analysis before and beside learning: the initial loop and the lifted
//! problem ([`LoopAnalysis`]: poles (4.4), `g_1`, `cond(G_d)`, `beta`
//! (4.6)/(4.27)), and any controller's loop on a plant
//! ([`ControllerAnalysis`]: poles and margins).

use super::id::ControllerId;
use super::settings::CheckedExperiment;
use crate::error::Result;
use crate::ilc::convergence::{beta_or_dense, CountedLoop};
use crate::ilc::{Backend, Learner, NoilcLearner};
use crate::linalg::inertia::TOL;
use crate::plant::freq::{margins, Margins};
use crate::plant::{ClosedLoop, DiscreteSs, PidGains};
use faer::c64;

/// One controller of the comparison: its loop and margins on a plant.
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
    /// The loop itself when its controller is not the paper's PID
    /// ([`ControllerAnalysis::of_loop`]; `gains` are then zero and mean
    /// nothing): the figures read `L` from it.
    pub general: Option<Box<ClosedLoop>>,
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
            general: None,
        })
    }

    /// Analyses `gains` in `base`'s PID family ([`ClosedLoop::with_gains`]):
    /// for the paper's PID [`ControllerAnalysis::new`] on `base`'s plant;
    /// for a filtered PID the loop with those parallel gains and `base`'s
    /// `tf` (kept in `general`, which the figures read).
    pub fn on(id: ControllerId, base: &ClosedLoop, gains: PidGains) -> Result<Self> {
        if base.pid_gains().is_some() {
            return Self::new(id, base.plant(), gains);
        }
        Ok(Self {
            id,
            gains,
            ..Self::of_loop(id, &base.with_gains(gains)?)?
        })
    }

    /// Analyses a loop other than the paper's (any controller, continuous
    /// feedback): its poles and the margins of [`ClosedLoop::loop_response`].
    pub fn of_loop(id: ControllerId, cl: &ClosedLoop) -> Result<Self> {
        let poles = cl.poles()?;
        Ok(Self {
            id,
            gains: PidGains::new(0.0, 0.0, 0.0),
            max_pole_radius: poles.first().map_or(0.0, |z| z.norm()),
            poles,
            margins: cl.margins()?,
            general: Some(Box::new(cl.linear())),
        })
    }

    /// `L` at `omega` rad/s: `H C(gains)` on `plant`, or the general loop's own.
    pub fn loop_gain(&self, plant: &DiscreteSs, omega: f64) -> c64 {
        match &self.general {
            Some(l) => l.loop_response(omega),
            None => crate::plant::freq::loop_gain(plant, self.gains, omega),
        }
    }

    /// The label in figures and tables: the controller's id, or "initial
    /// controller (...)" for a loop without PID gains.
    pub fn label(&self) -> String {
        match &self.general {
            Some(l) if l.family_gains().is_none() => {
                format!("initial controller ({})", l.controller().describe())
            }
            _ => self.id.label(),
        }
    }

    /// `max_pole_radius < 1`.
    pub fn stable(&self) -> bool {
        self.max_pole_radius < 1.0
    }
}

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
    /// paper's motor; see [`crate::ilc::lifted`]).
    pub relative_degree: usize,
    /// 2-norm condition number of `G_d`, at any `N` on either backend by
    /// counting eigenvalues ([`crate::linalg::inertia`], `O(N n^3)`,
    /// bracketed to 1e-10 relative); `None` when `G_d` is singular to
    /// working precision (the reason is in `notes`).
    pub cond_gd: Option<f64>,
    /// Convergence factor (4.6)/(4.27): for a scalar `R` by counting, at any
    /// `N` on either backend; for a non-scalar `R` the dense `||M^{-1} R||`
    /// (an SVD, dense backend, `N <= BETA_MAX_N`); else `None` (see `notes`).
    pub beta: Option<f64>,
    /// `rho(M^{-1} R) = ||M^{-1} R||_M` ([`CountedLoop::beta_m`]): equal to
    /// `beta` for a scalar `R`; for a per-sample diagonal `R` the
    /// contraction factor of (3.5) in the `M`-norm, counted at any `N`.
    pub beta_m: Option<f64>,
    /// Why `beta` or `cond_gd` is missing, or how it was computed when not
    /// by counting.
    pub notes: Vec<String>,
    /// The feedback controller ([`crate::plant::Controller::describe`]).
    pub controller: String,
    /// The family the learned PIDs are fitted over ([`crate::plant::PidFamily`]:
    /// `pid (2.5)` or `pid_filtered (parallel, tf .., ..)`); `None` when the
    /// loop learns its feedforward only.
    pub pid_family: Option<String>,
    /// Margins and `Ms` of the initial loop on the model
    /// ([`ClosedLoop::margins`]; `None` when not computable, see `notes`).
    pub margins: Option<Margins>,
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

/// The analysis of the initial loop `nominal` and the lifted problem of
/// `learner` for the reference `y_d`, which no trial needs (so
/// [`crate::experiment::run_experiment`] runs it beside the learning).
/// The loop must be stable (the learner was built for it).
pub fn analyse_loop(
    nominal: &ClosedLoop,
    learner: &NoilcLearner,
    y_d: &[f64],
) -> Result<LoopAnalysis> {
    // The learner was built for a stable loop: its radius is the first
    // pole's modulus (ClosedLoop::max_pole_radius), no second solve.
    let poles = nominal.poles()?;
    let max_pole_radius = poles.first().map_or(0.0, |z| z.norm());
    let n = y_d.len() - 1;
    let relative_degree = learner.relative_degree();
    let g1 = nominal.augmented().shifted(relative_degree).markov_uff(1)[0];
    let backend = match learner.unconstrained() {
        NoilcLearner::Dense(_) => Backend::Dense,
        _ => Backend::Riccati,
    };
    let sys = CountedLoop::from_loop(nominal, y_d)?;
    let spectrum = sys.spectrum(learner.weights(), TOL);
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
        match sys.beta_m(learner.weights(), TOL) {
            Ok(b) => Some(b.value()),
            Err(e) => {
                notes.push(format!("rho(M^-1 R) not computed: {e}"));
                None
            }
        }
    };
    let margins = match nominal.margins() {
        Ok(m) => Some(m),
        Err(e) => {
            notes.push(format!("margins not computed: {e}"));
            None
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
        controller: nominal.controller().describe(),
        pid_family: nominal.pid_family()?.map(|f| f.describe()),
        margins,
        n,
        backend,
    })
}

/// The experiment's learner and the analysis of its initial loop.
pub fn prepare(exp: &CheckedExperiment) -> Result<(NoilcLearner, LoopAnalysis)> {
    let learner = exp.learner()?;
    let analysis = analyse_loop(exp.nominal_loop(), &learner, exp.y_d())?;
    Ok((learner, analysis))
}

//! The 2-DOF loop of Fig. 1 / Fig. 2: plant `H`, PID `C(theta)`, feedforward `u_ff`.
//!
//! One trial runs over `t = 0..N` (`N + 1` samples) with
//! `u(t) = u_ff(t) + u_fb(t)` (2.3). At each sample the output is measured,
//! the error `e(t) = y_d(t) - y_measured(t)` drives the PID (2.5), and the
//! total input moves the plant to `x(t+1)`. The plant starts from rest every
//! trial (the identical-initial-state assumption of Theorem 4.1).
//!
//! Closed-loop poles are the roots of (4.4), computed as the eigenvalues of
//! the augmented state matrix (plant states plus the PID's two states).

use super::actuator::{Actuator, AntiWindup, LimitedPid};
use super::controller::Controller;
use super::model::{dot, eigenvalues, mat_vec, ContinuousSs, DiscreteSs};
use super::pid::{Pid, PidGains};
use super::record::{Disturbances, Sample, TrialRecord};
use crate::error::{check_finite, check_reference_len, Error, Result};
use faer::{c64, Mat};

/// The augmented closed loop from `(u_ff, y_d)` to `y`, without disturbances.
///
/// State `[x; x_pid]`, with `x_pid = [sum_{j<t} e(j), e(t-1)]`:
/// `A_cl = [[A - B D_c C, B C_c], [-B_c C, A_c]]`, `b_ff = [B; 0]`,
/// `b_r = [B D_c; B_c]`, `c = [C, 0]`.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentedLoop {
    /// Closed-loop state matrix.
    pub a: Mat<f64>,
    /// Input vector of the feedforward `u_ff`.
    pub b_ff: Vec<f64>,
    /// Input vector of the reference `y_d`.
    pub b_r: Vec<f64>,
    /// Output vector.
    pub c: Vec<f64>,
}

impl AugmentedLoop {
    /// The loop seen `r - 1` samples later: output `c A^{r-1}`. When the
    /// first `r - 1` Markov parameters are zero (relative degree `r`),
    /// `y(t + r - 1) = c A^{r-1} xi(t)` exactly, so this system's Markov
    /// parameters are `g_r, g_{r+1}, ...` and its relative degree is 1.
    pub fn shifted(&self, r: usize) -> AugmentedLoop {
        let mut c = self.c.clone();
        let mut next = vec![0.0; c.len()];
        for _ in 1..r {
            // c <- c A, i.e. (A^T c^T)^T.
            for (j, nj) in next.iter_mut().enumerate() {
                *nj = (0..c.len()).map(|i| c[i] * self.a[(i, j)]).sum();
            }
            std::mem::swap(&mut c, &mut next);
        }
        AugmentedLoop {
            a: self.a.clone(),
            b_ff: self.b_ff.clone(),
            b_r: self.b_r.clone(),
            c,
        }
    }

    /// Markov parameters `g_i = c A^{i-1} b_ff`, `i = 1..=n` of `G_c` (2.7).
    pub fn markov_uff(&self, n: usize) -> Vec<f64> {
        let mut out = Vec::with_capacity(n);
        let mut x = self.b_ff.clone();
        let mut next = vec![0.0; x.len()];
        for _ in 0..n {
            out.push(dot(&self.c, &x));
            mat_vec(&self.a, &x, &mut next);
            std::mem::swap(&mut x, &mut next);
        }
        out
    }
}

/// Where the learned signal enters the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Injection {
    /// At the plant input, `u = a + C e` (the paper's `u_ff`, (2.3)).
    #[default]
    Input,
    /// Added to the setpoint, `u = C (y_d + a - y)`: a closed drive whose
    /// torque cannot be reached. The tracking error stays `y_d - y`.
    Reference,
}

impl Injection {
    /// The configuration name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Input => "input",
            Self::Reference => "reference",
        }
    }
}

/// A plant under feedback: the loop of Fig. 1, behind the drive's limits
/// when it has any.
///
/// The controller is the paper's PID (2.5) ([`ClosedLoop::new`]) or any
/// proper LTI controller ([`ClosedLoop::with_controller`]); the loop is
/// sampled (the controller runs at `Ts`) or closed in continuous time
/// ([`ClosedLoop::with_continuous_feedback`]: the continuous loop,
/// ZOH-sampled at `Ts`); the learned signal enters at the plant input or the
/// setpoint ([`Injection`]). The learner's lifted model is the path from the
/// learned signal to `y` in every case ([`ClosedLoop::augmented`]).
///
/// The limits belong to the loop, not to the linear model: every simulated
/// trial applies them ([`crate::plant::actuator`]), while every linear
/// analysis (lifting, poles, margins) is of the loop inside its limits.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoop {
    plant: DiscreteSs,
    controller: Controller,
    actuator: Option<Actuator>,
    injection: Injection,
    /// The continuous plant of a loop closed in continuous time.
    continuous: Option<Box<ContinuousSs>>,
}

impl ClosedLoop {
    /// Closes the loop around a strictly proper plant with the paper's PID
    /// (2.5), without limits.
    pub fn new(plant: DiscreteSs, gains: PidGains) -> Result<Self> {
        let gains = gains.check()?;
        Self::with_controller(plant, Controller::Pid(gains))
    }

    /// Closes the loop with any controller. Errors for an algebraic loop
    /// (`D_c D_p != 0`) and a plant with feedthrough.
    pub fn with_controller(plant: DiscreteSs, controller: Controller) -> Result<Self> {
        let dc = controller.discrete(plant.ts())?.d();
        if plant.d() != 0.0 && dc != 0.0 && controller.pid_gains().is_none() {
            return Err(Error::InvalidParameter {
                name: "controller",
                reason: format!(
                    "the loop is algebraic: the controller's feedthrough D_c = {dc} times the                      plant's D_p = {} is not zero, so u(t) depends on y(t) which depends on u(t)",
                    plant.d()
                ),
            });
        }
        if plant.d() != 0.0 {
            return Err(Error::NotStrictlyProper { d: plant.d() });
        }
        Ok(Self {
            plant,
            controller,
            actuator: None,
            injection: Injection::Input,
            continuous: None,
        })
    }

    /// The same loop with the learned signal entering at `injection`.
    pub fn with_injection(mut self, injection: Injection) -> Self {
        self.injection = injection;
        self
    }

    /// Where the learned signal enters.
    pub fn injection(&self) -> Injection {
        self.injection
    }

    /// The same controller closed around the continuous `plant` in
    /// continuous time; the loop is ZOH-sampled at `Ts` (the learned signal,
    /// the reference and the noise held over each sample), and the discrete
    /// plant becomes `plant`'s ZOH. Errors unless the controller was given in
    /// continuous time, for a plant with feedthrough, and behind a drive's
    /// limits (a saturating continuous loop needs an ODE solver, not built).
    pub fn with_continuous_feedback(mut self, plant: ContinuousSs) -> Result<Self> {
        let ts = self.ts();
        let Some(c) = self.controller.continuous() else {
            return Err(Error::InvalidParameter {
                name: "feedback",
                reason: "continuous feedback needs a controller given in continuous time                          (kind pid_filtered, transfer_function or state_space with domain =                          \"continuous\"); the paper's PID (2.5) is discrete"
                    .into(),
            });
        };
        if plant.d() != 0.0 && c.d() != 0.0 {
            return Err(Error::InvalidParameter {
                name: "controller",
                reason: format!(
                    "the loop is algebraic: D_c = {} times the plant's D_p = {} is not zero",
                    c.d(),
                    plant.d()
                ),
            });
        }
        if plant.d() != 0.0 {
            return Err(Error::NotStrictlyProper { d: plant.d() });
        }
        if self.actuator.is_some() {
            return Err(continuous_limits());
        }
        self.plant = plant.c2d_zoh(ts)?;
        self.continuous = Some(Box::new(plant));
        Ok(self)
    }

    /// Whether the loop is closed in continuous time.
    pub fn is_continuous(&self) -> bool {
        self.continuous.is_some()
    }

    /// The same loop behind a drive with these limits (`None`: unlimited).
    /// Errors as [`Actuator::check`] and [`Actuator::check_start`]; a general
    /// controller runs behind plain limits (anti-windup is the PID's), and a
    /// continuous loop has none.
    pub fn with_actuator(mut self, actuator: Option<Actuator>) -> Result<Self> {
        if let Some(a) = actuator {
            a.check()?.check_start(self.ts())?;
            if self.continuous.is_some() {
                return Err(continuous_limits());
            }
            if self.controller.pid_gains().is_none() && a.anti_windup != AntiWindup::None {
                return Err(Error::InvalidParameter {
                    name: "anti_windup",
                    reason: format!(
                        "is {}: clamping and back-calculation are the PID (2.5)'s anti-windup; \
                         a {} runs behind plain limits (anti_windup = \"none\")",
                        a.anti_windup.name(),
                        self.controller.describe()
                    ),
                });
            }
        }
        self.actuator = actuator;
        Ok(self)
    }

    /// The drive's limits, if any.
    pub fn actuator(&self) -> Option<&Actuator> {
        self.actuator.as_ref()
    }

    /// The same loop without limits: what the linear analysis sees.
    pub fn linear(&self) -> Self {
        Self {
            actuator: None,
            ..self.clone()
        }
    }

    /// The plant.
    pub fn plant(&self) -> &DiscreteSs {
        &self.plant
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The paper PID's gains (`None` for any other controller).
    pub fn pid_gains(&self) -> Option<PidGains> {
        self.controller.pid_gains()
    }

    /// The paper PID's gains, or an error naming what needs them (`what`:
    /// "the learned PID fit (3.17)", ...).
    pub fn require_pid(&self, what: &str) -> Result<PidGains> {
        match (self.pid_gains(), &self.continuous) {
            (Some(g), None) => Ok(g),
            _ => {
                Err(Error::InvalidParameter {
                    name: "controller",
                    reason: format!(
                    "{what} needs the paper's PID (2.5) in a sampled loop; this loop has a {}{}",
                    self.controller.describe(),
                    if self.continuous.is_some() { ", closed in continuous time" } else { "" }
                ),
                })
            }
        }
    }

    /// The learned path's frequency response at `omega` rad/s: the sampled
    /// `c (zI - A)^-1 b_ff` of [`ClosedLoop::augmented`] (`P / (1 + C P)`
    /// with input injection, `C P / (1 + C P)` at the setpoint).
    pub fn path_response(&self, omega: f64) -> c64 {
        let z = c64::new(0.0, omega * self.ts()).exp();
        if let (Some(g), Injection::Input, None) =
            (self.pid_gains(), self.injection, &self.continuous)
        {
            let p = super::freq::plant_response(&self.plant, omega);
            let c = super::freq::pid_response(g, self.ts(), omega);
            return p / (c64::new(1.0, 0.0) + c * p);
        }
        let aug = self.augmented();
        crate::linalg::response(&aug.a, &aug.b_ff, &aug.c, 0.0, z)
    }

    /// The controller's discrete state space at `Ts` (for a continuous loop,
    /// its sampled form is not the loop's: use [`ClosedLoop::augmented`]).
    pub fn controller_ss(&self) -> DiscreteSs {
        self.controller
            .discrete(self.ts())
            .expect("the controller was built at the plant's Ts")
    }

    /// The loop gain `L` at `omega` rad/s: `P(z) C(z)` on the unit circle,
    /// or `P(j omega) C(j omega)` for a loop closed in continuous time.
    pub fn loop_response(&self, omega: f64) -> c64 {
        match &self.continuous {
            Some(p) => {
                let s = c64::new(0.0, omega);
                let c = self.controller.continuous_response(omega).expect("checked");
                crate::linalg::response(p.a(), p.b(), p.c(), p.d(), s) * c
            }
            None => {
                super::freq::plant_response(&self.plant, omega)
                    * self.controller.response(omega, self.ts())
            }
        }
    }

    /// Margins and `Ms` of [`ClosedLoop::loop_response`] (for the paper's
    /// PID, [`super::freq::margins`]).
    pub fn margins(&self) -> Result<super::freq::Margins> {
        match (self.pid_gains(), &self.continuous) {
            (Some(g), None) => super::freq::margins(&self.plant, g),
            _ => super::freq::margins_of(self.ts(), |w| self.loop_response(w)),
        }
    }

    /// Sample time.
    pub fn ts(&self) -> f64 {
        self.plant.ts()
    }

    /// The same plant and limits with other gains `theta = [kp, ki, kd]`:
    /// the paper's PID (2.5) with them, or for a filtered PID the parallel
    /// filtered PID with them and the loop's `tf` and discretisation
    /// ([`super::PidFamily`]). Errors for any other controller, or a loop
    /// closed in continuous time or learning at the setpoint (its structure
    /// would be lost).
    pub fn with_gains(&self, gains: PidGains) -> Result<Self> {
        let Some(family) = self.family_kind() else {
            return Err(Error::InvalidParameter {
                name: "controller",
                reason: format!(
                    "is a {}{}: gains replace only a PID's, (2.5) or a filtered PID's, in a \
                     sampled loop learning at the plant input",
                    self.controller.describe(),
                    if self.continuous.is_some() {
                        " closed in continuous time"
                    } else {
                        ""
                    }
                ),
            });
        };
        let controller = match family {
            None => Controller::Pid(gains.check()?),
            Some(p) => Controller::pid_filtered(
                super::FilteredPid {
                    kp: gains.kp,
                    ki: gains.ki,
                    kd: gains.kd,
                    tf: p.tf,
                    form: super::PidForm::Parallel,
                },
                self.controller
                    .domain()
                    .expect("an LTI controller has a domain"),
                self.ts(),
            )?,
        };
        Ok(Self {
            controller,
            ..self.clone()
        })
    }

    /// `Some(None)` for the paper's PID, `Some(Some(pid))` for a filtered
    /// PID, in a sampled loop with input injection; else `None`.
    fn family_kind(&self) -> Option<Option<super::FilteredPid>> {
        if self.continuous.is_some() || self.injection != Injection::Input {
            return None;
        }
        match (&self.controller, self.controller.kind()) {
            (Controller::Pid(_), _) => Some(None),
            (_, Some(super::controller::ControllerKind::PidFiltered(p))) => Some(Some(*p)),
            _ => None,
        }
    }

    /// The family the learned PID is fitted over (Algorithm 2 generalised,
    /// [`super::PidFamily`]): the paper's PID or a filtered PID with this
    /// loop's `tf`, in a sampled loop learning at the plant input; `None`
    /// otherwise (such a loop learns its feedforward only).
    pub fn pid_family(&self) -> Result<Option<super::PidFamily>> {
        match self.family_kind() {
            None => Ok(None),
            Some(_) => super::PidFamily::of(&self.controller, self.ts()),
        }
    }

    /// `theta = [kp, ki, kd]` of the loop's controller when it has a
    /// [`ClosedLoop::pid_family`] (a filtered PID's parallel gains).
    pub fn family_gains(&self) -> Option<PidGains> {
        self.family_kind()?;
        super::PidFamily::gains_of(&self.controller)
    }

    /// The record of a trial run on a rig with this loop's controller,
    /// rebuilt from its logged output `y(0..N)` and the learned signal
    /// `u_ff(0..N-1)` it ran with: `e = y_d - y`, and the controller run from
    /// rest on what it saw (`e`, or `e + u_ff` with reference injection). For
    /// the paper's PID, [`TrialRecord::from_measured`] exactly. A controller
    /// closed in continuous time is replayed by its sampled form (the logged
    /// `u`, when there is one, is what the drive applied; learning reads
    /// `e` and `u_ff` only).
    pub fn record_from_measured(
        &self,
        y_d: &[f64],
        y: &[f64],
        u_ff: &[f64],
    ) -> Result<TrialRecord> {
        if let (Some(g), Injection::Input, None) =
            (self.pid_gains(), self.injection, &self.continuous)
        {
            return TrialRecord::from_measured(y_d, y, u_ff, g, self.ts());
        }
        let zeros = PidGains::new(0.0, 0.0, 0.0);
        let mut rec = TrialRecord::from_measured(y_d, y, u_ff, zeros, self.ts())?;
        let seen: Vec<f64> = match self.injection {
            Injection::Input => rec.e.clone(),
            Injection::Reference => rec.e.iter().zip(&rec.u_ff).map(|(e, a)| e + a).collect(),
        };
        rec.u_fb = self.controller_ss().forced_response(&seen);
        check_finite("the controller's output to the measured error", &rec.u_fb)?;
        rec.u = match self.injection {
            Injection::Input => rec.u_ff.iter().zip(&rec.u_fb).map(|(a, b)| a + b).collect(),
            Injection::Reference => rec.u_fb.clone(),
        };
        rec.u_applied = rec.u.clone();
        Ok(rec)
    }

    /// The augmented state-space form of the loop, with `b_ff` the input
    /// vector of the learned signal: `[B; 0]` at the plant input, `b_r` at
    /// the setpoint. A continuous loop is the ZOH of the continuous
    /// augmented loop.
    pub fn augmented(&self) -> AugmentedLoop {
        let (a, b_u, b_r, c) = self.augmented_parts();
        let b_ff = match self.injection {
            Injection::Input => b_u,
            Injection::Reference => b_r.clone(),
        };
        AugmentedLoop { a, b_ff, b_r, c }
    }

    /// `(A_cl, b_u, b_r, c)`: the state matrix, the plant input's and the
    /// controller input's vectors, the output, sampled at `Ts`.
    fn augmented_parts(&self) -> (Mat<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        match &self.continuous {
            None => {
                let ctrl = self.controller_ss();
                let p = &self.plant;
                let (a, b_u, b_r, c) = join(
                    (p.a(), p.b(), p.c()),
                    (ctrl.a(), ctrl.b(), ctrl.c(), ctrl.d()),
                );
                (a, b_u, b_r, c)
            }
            Some(p) => {
                let ctrl = self.controller.continuous().expect("checked");
                let (a, b_u, b_r, c) = join(
                    (p.a(), p.b(), p.c()),
                    (ctrl.a(), ctrl.b(), ctrl.c(), ctrl.d()),
                );
                let (ad, gu, gr) = zoh_two_inputs(&a, &b_u, &b_r, self.ts());
                (ad, gu, gr, c)
            }
        }
    }

    /// The relative degree of `loop_` over a trial of `n` samples: the index
    /// `r` of its first Markov parameter that is not exactly zero (structural
    /// zeros of a delay or of a discrete transfer function are exact in floating
    /// point). Errors when all of `g_1..g_n` are zero.
    pub fn relative_degree(&self, n: usize) -> Result<usize> {
        let aug = self.augmented();
        // Look in blocks so a long trial with r = 1 costs one block.
        let mut seen = 0;
        let mut x = aug.b_ff.clone();
        let mut next = vec![0.0; x.len()];
        while seen < n {
            let g: f64 = aug.c.iter().zip(&x).map(|(a, b)| a * b).sum();
            if !g.is_finite() {
                return Err(Error::NonFinite {
                    what: "Markov parameters of G_d",
                    index: seen,
                    value: g,
                });
            }
            seen += 1;
            if g != 0.0 {
                return Ok(seen);
            }
            for (i, ni) in next.iter_mut().enumerate() {
                *ni = (0..x.len()).map(|j| aug.a[(i, j)] * x[j]).sum();
            }
            std::mem::swap(&mut x, &mut next);
        }
        Err(Error::NoResponse { samples: n })
    }

    /// Closed-loop poles, the roots of (4.4), sorted by decreasing modulus.
    pub fn poles(&self) -> Result<Vec<c64>> {
        eigenvalues(&self.augmented().a)
    }

    /// Largest closed-loop pole modulus (spectral radius).
    pub fn max_pole_radius(&self) -> Result<f64> {
        Ok(self.poles()?.first().map_or(0.0, |z| z.norm()))
    }

    /// The spectral radius, or [`Error::UnstableLoop`] if it is `>= 1` (4.5).
    pub fn require_stable(&self) -> Result<f64> {
        let radius = self.max_pole_radius()?;
        if radius < 1.0 {
            Ok(radius)
        } else {
            Err(Error::UnstableLoop { radius })
        }
    }

    /// Simulates one trial over `t = 0..N` in the time domain.
    ///
    /// `y_d` has `N + 1` samples and `u_ff` has `N` (the lifted `u_ff(0..N-1)`
    /// of (2.10)) or the `N + 1` of a [`TrialRecord`] (its `u_ff(N)` is
    /// recorded and moves nothing within the trial, so a record's `u_ff` run
    /// again gives the same record); disturbances, when given, have `N + 1`. The run stops, and
    /// [`TrialRecord::diverged_at`] is set, at the first sample whose output
    /// is not finite or exceeds `1e6 * max(1, max |y_d|)` in magnitude: the
    /// record then holds only the samples before it, so it never contains NaN.
    pub fn simulate(&self, y_d: &[f64], u_ff: &[f64], dist: &Disturbances) -> Result<TrialRecord> {
        check_reference_len(y_d)?;
        let n = y_d.len() - 1;
        check_finite("reference y_d", y_d)?;
        // N values, or the N + 1 of a record (u_ff(N) is recorded, it moves
        // nothing within the trial).
        crate::error::feedforward_window(super::FEEDFORWARD, u_ff, n)?;
        check_finite("feedforward u_ff", u_ff)?;
        dist.check(n + 1)?;
        let gains = match (&self.controller, self.injection, &self.continuous) {
            (Controller::Pid(g), Injection::Input, None) => *g,
            _ => return Ok(self.simulate_general(y_d, u_ff, dist)),
        };
        let bound = divergence_bound(y_d);
        let order = self.plant.order();
        let (a, b, c) = (self.plant.a(), self.plant.b(), self.plant.c());
        let mut pid = Pid::new(gains, self.ts())?;
        let mut x = vec![0.0; order];
        let mut next = vec![0.0; order];
        let mut rec = TrialRecord::with_capacity(self.ts(), n + 1);
        let mut limited = self.actuator.map(|a| LimitedPid::new(gains, self.ts(), a));
        let at = |s: &Option<Vec<f64>>, t: usize| s.as_ref().map_or(0.0, |v| v[t]);
        for t in 0..=n {
            let y = dot(c, &x) + at(&dist.output, t);
            let y_meas = y + at(&dist.noise, t);
            let e = y_d[t] - y_meas;
            let uff = u_ff[t.min(u_ff.len() - 1)];
            let (ufb, applied) = match &mut limited {
                None => {
                    let ufb = pid.step(e);
                    (ufb, uff + ufb)
                }
                Some(l) => l.step(e, uff),
            };
            let u = uff + ufb;
            if !(y.is_finite() && y.abs() <= bound && u.is_finite()) {
                rec.diverged_at = Some(t);
                break;
            }
            rec.push(Sample {
                y_d: y_d[t],
                y,
                y_measured: y_meas,
                e,
                u_ff: uff,
                u_fb: ufb,
                u,
                u_applied: applied,
            });
            let u_plant = applied + at(&dist.input, t);
            mat_vec(a, &x, &mut next);
            for (xi, bi) in next.iter_mut().zip(b) {
                *xi += bi * u_plant;
            }
            std::mem::swap(&mut x, &mut next);
        }
        Ok(rec)
    }
    /// A trial of any other loop (a general controller, reference
    /// injection, continuous feedback), on inputs [`ClosedLoop::simulate`]
    /// checked. The learned signal `a` is recorded as `u_ff`; with reference
    /// injection it enters the setpoint and `u = u_fb`.
    fn simulate_general(&self, y_d: &[f64], u_ff: &[f64], dist: &Disturbances) -> TrialRecord {
        let n = y_d.len() - 1;
        let ts = self.ts();
        let bound = divergence_bound(y_d);
        let at = |s: &Option<Vec<f64>>, t: usize| s.as_ref().map_or(0.0, |v| v[t]);
        let mut rec = TrialRecord::with_capacity(ts, n + 1);
        // One state vector: the plant's and the controller's states, stepped
        // as the augmented loop (continuous: its ZOH) or sample by sample.
        let ctrl = self.controller_ss();
        let np = self.plant.order();
        let sampled = self.continuous.is_none();
        let (a_cl, g_u, g_r, c_cl) = self.augmented_parts();
        let (ac, bc, cc, dc) = (ctrl.a(), ctrl.b(), ctrl.c(), ctrl.d());
        let cont_ctrl = self.controller.continuous();
        let (cc_out, dc_out) = match (sampled, cont_ctrl) {
            (false, Some(k)) => (k.c().to_vec(), k.d()),
            _ => (cc.to_vec(), dc),
        };
        let mut x = vec![0.0; np + cc_out.len()];
        let mut next = vec![0.0; x.len()];
        let mut xc_next = vec![0.0; cc_out.len()];
        let mut prev_applied = 0.0;
        for t in 0..=n {
            let y = dot(&c_cl, &x) + at(&dist.output, t);
            let y_meas = y + at(&dist.noise, t);
            let e = y_d[t] - y_meas;
            let learned = u_ff[t.min(u_ff.len() - 1)];
            let (u_in, e_c) = match self.injection {
                Injection::Input => (learned, e),
                Injection::Reference => (0.0, e + learned),
            };
            let ufb = dot(&cc_out, &x[np..]) + dc_out * e_c;
            let u = u_in + ufb;
            let applied = match &self.actuator {
                Some(act) => act.apply(u, prev_applied, ts),
                None => u,
            };
            if !(y.is_finite() && y.abs() <= bound && u.is_finite()) {
                rec.diverged_at = Some(t);
                break;
            }
            rec.push(Sample {
                y_d: y_d[t],
                y,
                y_measured: y_meas,
                e,
                u_ff: learned,
                u_fb: ufb,
                u,
                u_applied: applied,
            });
            prev_applied = applied;
            let d_in = at(&dist.input, t);
            if sampled {
                // Plant from the applied input; controller from e_c.
                let (a, b) = (self.plant.a(), self.plant.b());
                mat_vec(a, &x[..np], &mut next[..np]);
                for (xi, bi) in next[..np].iter_mut().zip(b) {
                    *xi += bi * (applied + d_in);
                }
                mat_vec(ac, &x[np..], &mut xc_next);
                for (xi, bi) in xc_next.iter_mut().zip(bc) {
                    *xi += bi * e_c;
                }
                next[np..].copy_from_slice(&xc_next);
            } else {
                // The ZOH of the continuous loop: the controller's input
                // offset (setpoint, learned signal, disturbance, noise) and
                // the plant's extra input held over the sample.
                let r_in = e_c + dot(&c_cl, &x);
                mat_vec(&a_cl, &x, &mut next);
                for ((xi, gu), gr) in next.iter_mut().zip(&g_u).zip(&g_r) {
                    *xi += gu * (u_in + d_in) + gr * r_in;
                }
            }
            std::mem::swap(&mut x, &mut next);
        }
        rec
    }
}

/// The feedback interconnection of a plant `(A, B, C)` and a controller
/// `(A_c, B_c, C_c, D_c)`: `A_cl = [[A - B D_c C, B C_c], [-B_c C, A_c]]`,
/// `b_u = [B; 0]`, `b_r = [B D_c; B_c]`, `c = [C, 0]` (the operations in the
/// order the paper's loop always used, so its numbers keep every bit).
fn join(
    (a, b, c): (&Mat<f64>, &[f64], &[f64]),
    (ac, bc, cc, dc): (&Mat<f64>, &[f64], &[f64], f64),
) -> (Mat<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = b.len();
    let m = bc.len();
    let acl = Mat::from_fn(n + m, n + m, |i, j| match (i < n, j < n) {
        (true, true) => a[(i, j)] - b[i] * dc * c[j],
        (true, false) => b[i] * cc[j - n],
        (false, true) => -bc[i - n] * c[j],
        (false, false) => ac[(i - n, j - n)],
    });
    let mut b_u = b.to_vec();
    b_u.extend(std::iter::repeat_n(0.0, m));
    let mut b_r: Vec<f64> = b.iter().map(|bi| bi * dc).collect();
    b_r.extend(bc);
    let mut cv = c.to_vec();
    cv.extend(std::iter::repeat_n(0.0, m));
    (acl, b_u, b_r, cv)
}

/// The ZOH of `x' = A x + b_u u + b_r r` at `ts`:
/// `exp([[A, b_u, b_r], [0, 0, 0]] ts)`.
fn zoh_two_inputs(
    a: &Mat<f64>,
    b_u: &[f64],
    b_r: &[f64],
    ts: f64,
) -> (Mat<f64>, Vec<f64>, Vec<f64>) {
    let n = b_u.len();
    let m = Mat::from_fn(n + 2, n + 2, |i, j| {
        if i >= n {
            0.0
        } else if j < n {
            a[(i, j)] * ts
        } else if j == n {
            b_u[i] * ts
        } else {
            b_r[i] * ts
        }
    });
    let e = super::expm::expm(&m).expect("a stable loop's exponential is finite");
    (
        Mat::from_fn(n, n, |i, j| e[(i, j)]),
        (0..n).map(|i| e[(i, n)]).collect(),
        (0..n).map(|i| e[(i, n + 1)]).collect(),
    )
}

fn continuous_limits() -> Error {
    Error::InvalidParameter {
        name: "actuator",
        reason: "a loop closed in continuous time runs without a drive's limits here: a \
                 saturating continuous loop needs an ODE solver, which fbilc does not have; \
                 use feedback = \"sampled\" for limits"
            .into(),
    }
}

/// The output beyond which a run tracking `y_d` has diverged:
/// `10^6 max(1, max |y_d|)`. A simulation stops there
/// ([`TrialRecord::diverged_at`](super::TrialRecord)), and a logged trial
/// beyond it is not learned from (the rig's `learn`).
pub fn divergence_bound(y_d: &[f64]) -> f64 {
    1e6 * y_d.iter().fold(1.0f64, |m, v| m.max(v.abs()))
}

#[cfg(test)]
#[path = "closed_loop_tests.rs"]
mod tests;

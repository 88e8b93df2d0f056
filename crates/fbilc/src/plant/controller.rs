//! Feedback controllers: the paper's PID (2.5) and any proper LTI controller.
//!
//! [`Controller::Pid`] is the paper's discrete PID (2.2)/(2.5), unchanged and
//! the default. [`Controller::Lti`] is any proper single-input single-output
//! controller, held as its state space at the loop's sample time (and, when
//! it was given in continuous time, also as the continuous state space, for
//! a loop closed in continuous time, [`crate::plant::ClosedLoop::with_continuous_feedback`]):
//!
//! - a PID with a derivative filter ([`FilteredPid`]) in three forms, each
//!   with the filter time constant `tf` on the derivative action:
//!   - parallel: `kp + ki / s + kd s / (tf s + 1)` (MATLAB's `pid(Kp, Ki, Kd, Tf)`);
//!   - standard: `kp (1 + 1 / (Ti s) + Td s / (tf s + 1))`, with `ki = Ti` and
//!     `kd = Td` (MATLAB's `pidstd` with `Tf = Td / N`; ControlSystems.jl's
//!     `form = :standard` takes `(Kp, Ti, Td)` too);
//!   - series: `kp (1 + 1 / (Ti s)) (Td s + 1) / (tf s + 1)`, `ki = Ti`, `kd = Td`
//!     (ControlSystems.jl's `:series` `Kc (1 + 1/(Ti s)) (Td s + 1)`, with the
//!     lead filtered). IterativeLearningControl2.jl's benchmark controller
//!     `10 (s + 1)^2 / (s (0.02 s + 1))` is `kp = 10, ki = 1, kd = 1, tf = 0.02`.
//! - a transfer function `num / den` (highest power first), proper;
//! - a state space `(A, B, C, D)`.
//!
//! A continuous controller is discretised by [`Discretisation`]: Tustin
//! (the default: it maps the stable half plane onto the unit disk, so a stable
//! continuous controller stays stable, and matches the continuous frequency
//! response to second order below Nyquist), ZOH (exact for a piecewise-constant
//! input, which a sampled error is not: it delays the controller by half a
//! sample on average) or backward Euler. [`Domain::Discrete`] takes the
//! parameters as the discrete controller itself: for a filtered PID, the
//! backward-Euler substitution `s = (z - 1) / (Ts z)` of the form (MATLAB's
//! discrete `pid` with `IFormula = DFormula = BackwardEuler`), which with
//! `tf = 0` in parallel form is the paper's (2.5) exactly.
//!
//! The discretisations follow scipy's `cont2discrete` (`zoh`, `bilinear`,
//! `backward_diff`: the generalised bilinear transform with `alpha = 1/2`
//! and `1`), which python-control's `c2d` calls; the tests compare them.

use crate::error::{check_finite, check_ts, Error, Result};
use crate::plant::{ContinuousSs, DiscreteSs, PidGains};
use faer::linalg::solvers::Solve;
use faer::{c64, Mat};

/// The three forms of a filtered PID (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PidForm {
    /// `kp + ki / s + kd s / (tf s + 1)`.
    Parallel,
    /// `kp (1 + 1 / (ki s)) (kd s + 1) / (tf s + 1)`.
    Series,
    /// `kp (1 + 1 / (ki s) + kd s / (tf s + 1))`.
    Standard,
}

impl PidForm {
    /// The configuration name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Parallel => "parallel",
            Self::Series => "series",
            Self::Standard => "standard",
        }
    }
}

/// How a continuous controller becomes a discrete one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Discretisation {
    /// Zero-order hold.
    Zoh,
    /// Bilinear (Tustin), `s = 2 (z - 1) / (Ts (z + 1))`.
    Tustin,
    /// Backward Euler, `s = (z - 1) / (Ts z)`.
    BackwardEuler,
}

impl Discretisation {
    /// The configuration name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Zoh => "zoh",
            Self::Tustin => "tustin",
            Self::BackwardEuler => "backward_euler",
        }
    }
}

/// Whether a controller's parameters describe it in continuous time (then
/// discretised) or as the discrete controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Domain {
    /// Continuous, discretised for a sampled loop.
    Continuous(Discretisation),
    /// Discrete at the loop's sample time.
    Discrete,
}

/// A PID with a derivative filter (see the module documentation for the forms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilteredPid {
    /// Proportional gain (`Kc` of the series form).
    pub kp: f64,
    /// Parallel form: the integral gain; standard and series: `Ti`, seconds.
    pub ki: f64,
    /// Parallel form: the derivative gain; standard and series: `Td`, seconds.
    pub kd: f64,
    /// Derivative filter time constant, seconds (`>= 0`).
    pub tf: f64,
    /// The form.
    pub form: PidForm,
}

fn invalid(name: &'static str, reason: String) -> Error {
    Error::InvalidParameter { name, reason }
}

impl FilteredPid {
    /// Errors unless the parameters are finite, `tf >= 0`, and `Ti > 0` in
    /// the standard and series forms.
    pub fn check(self) -> Result<Self> {
        check_finite(
            "PID parameters [kp, ki, kd, tf]",
            &[self.kp, self.ki, self.kd, self.tf],
        )?;
        if self.tf < 0.0 {
            return Err(invalid(
                "tf",
                format!("is {}; a filter time constant is >= 0", self.tf),
            ));
        }
        if self.form != PidForm::Parallel && self.ki <= 0.0 {
            return Err(invalid(
                "ki",
                format!(
                    "is {}; in the {} form ki is the integral time Ti, which must be > 0 \
                     (for no integral action use form = \"parallel\" with ki = 0)",
                    self.ki,
                    self.form.name()
                ),
            ));
        }
        Ok(self)
    }

    /// `C(s) = num(s) / den(s)`, highest power first, as written (not
    /// reduced; improper when a derivative is unfiltered, `tf = 0`).
    pub fn continuous_tf(self) -> (Vec<f64>, Vec<f64>) {
        let (kp, tf) = (self.kp, self.tf);
        match self.form {
            PidForm::Parallel => parallel_tf(kp, self.ki, self.kd, tf),
            // kp + kp/(Ti s) + kp Td s / (tf s + 1).
            PidForm::Standard => parallel_tf(kp, kp / self.ki, kp * self.kd, tf),
            PidForm::Series => {
                let (ti, td) = (self.ki, self.kd);
                // kp (Ti s + 1)(Td s + 1) / (Ti s (tf s + 1)).
                let num = vec![kp * ti * td, kp * (ti + td), kp];
                let den = vec![ti * tf, ti, 0.0];
                (num, den)
            }
        }
    }
}

/// `kp + ki / s + kd s / (tf s + 1)` over `s (tf s + 1)`.
fn parallel_tf(kp: f64, ki: f64, kd: f64, tf: f64) -> (Vec<f64>, Vec<f64>) {
    (vec![kp * tf + kd, kp + ki * tf, ki], vec![tf, 1.0, 0.0])
}

/// What an LTI controller was given as (for reports).
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerKind {
    /// A filtered PID.
    PidFiltered(FilteredPid),
    /// A transfer function.
    TransferFunction,
    /// A state space.
    StateSpace,
}

/// A proper LTI controller: its state space at the loop's sample time and,
/// when given in continuous time, its continuous state space.
#[derive(Debug, Clone, PartialEq)]
pub struct LtiController {
    kind: ControllerKind,
    domain: Domain,
    discrete: DiscreteSs,
    continuous: Option<ContinuousSs>,
}

/// The loop's feedback controller, from the error `e` (or, with reference
/// injection, `y_d + a - y`) to `u_fb`.
#[derive(Debug, Clone, PartialEq)]
pub enum Controller {
    /// The paper's PID (2.5).
    Pid(PidGains),
    /// Any proper LTI controller.
    Lti(Box<LtiController>),
}

impl From<PidGains> for Controller {
    fn from(g: PidGains) -> Self {
        Self::Pid(g)
    }
}

impl Controller {
    /// A filtered PID (errors name `tf` for an unfiltered derivative in
    /// continuous time, which is improper).
    pub fn pid_filtered(pid: FilteredPid, domain: Domain, ts: f64) -> Result<Self> {
        let pid = pid.check()?;
        let (num, den) = pid.continuous_tf();
        let built = match domain {
            Domain::Discrete => {
                let (nz, dz) = backward_euler_tf(&num, &den, ts)?;
                Self::from_tf_parts(&nz, &dz, domain, ts)
            }
            Domain::Continuous(_) => Self::from_tf_parts(&num, &den, domain, ts),
        };
        let mut c = built.map_err(|e| match e {
            Error::InvalidParameter {
                name: "num",
                reason,
            } if reason.contains("improper") => invalid(
                "tf",
                format!(
                    "is {}: the derivative is unfiltered, so C(s) is improper ({reason}); \
                         give tf > 0, or domain = \"discrete\" for the backward-Euler form",
                    pid.tf
                ),
            ),
            e => e,
        })?;
        c.kind = ControllerKind::PidFiltered(pid);
        Ok(Self::Lti(Box::new(c)))
    }

    /// `num / den` (highest power first), proper, in `domain`.
    pub fn transfer_function(num: &[f64], den: &[f64], domain: Domain, ts: f64) -> Result<Self> {
        Ok(Self::Lti(Box::new(Self::from_tf_parts(
            num, den, domain, ts,
        )?)))
    }

    /// `(A, B, C, D)`, `A` row by row, in `domain`.
    pub fn state_space(
        a: &[Vec<f64>],
        b: Vec<f64>,
        c: Vec<f64>,
        d: f64,
        domain: Domain,
        ts: f64,
    ) -> Result<Self> {
        check_ts(ts)?;
        let n = a.len();
        if a.iter().any(|r| r.len() != n) || b.len() != n || c.len() != n {
            return Err(invalid(
                "a",
                format!(
                    "A must be n x n with B and C of n entries: A has {n} rows, B {} and C {} \
                     entries",
                    b.len(),
                    c.len()
                ),
            ));
        }
        let flat: Vec<f64> = a.iter().flatten().copied().collect();
        check_finite("A", &flat)?;
        check_finite("B", &b)?;
        check_finite("C", &c)?;
        check_finite("D", &[d])?;
        let am = Mat::from_fn(n, n, |i, j| a[i][j]);
        Ok(Self::Lti(Box::new(LtiController::build(
            ControllerKind::StateSpace,
            domain,
            am,
            b,
            c,
            d,
            ts,
        )?)))
    }

    fn from_tf_parts(num: &[f64], den: &[f64], domain: Domain, ts: f64) -> Result<LtiController> {
        check_ts(ts)?;
        let (a, b, c, d) = proper_realisation(num, den)?;
        LtiController::build(ControllerKind::TransferFunction, domain, a, b, c, d, ts)
    }

    /// The controller's discrete state space at `ts` (the PID's realisation
    /// of [`PidGains::to_state_space`]).
    pub fn discrete(&self, ts: f64) -> Result<DiscreteSs> {
        match self {
            Self::Pid(g) => g.to_state_space(ts),
            Self::Lti(c) => {
                c.discrete.check_same_ts(ts)?;
                Ok(c.discrete.clone())
            }
        }
    }

    /// The continuous state space, for a controller given in continuous time.
    pub fn continuous(&self) -> Option<&ContinuousSs> {
        match self {
            Self::Pid(_) => None,
            Self::Lti(c) => c.continuous.as_ref(),
        }
    }

    /// The paper PID's gains (`None` for any other controller).
    pub fn pid_gains(&self) -> Option<PidGains> {
        match self {
            Self::Pid(g) => Some(*g),
            Self::Lti(_) => None,
        }
    }

    /// How an LTI controller's parameters were given (`None` for (2.5)).
    pub fn domain(&self) -> Option<Domain> {
        match self {
            Self::Pid(_) => None,
            Self::Lti(c) => Some(c.domain),
        }
    }

    /// What it was given as.
    pub fn kind(&self) -> Option<&ControllerKind> {
        match self {
            Self::Pid(_) => None,
            Self::Lti(c) => Some(&c.kind),
        }
    }

    /// The sampled controller's frequency response `C(e^{j omega Ts})`.
    pub fn response(&self, omega: f64, ts: f64) -> c64 {
        match self {
            Self::Pid(g) => crate::plant::freq::pid_response(*g, ts, omega),
            Self::Lti(c) => {
                let z = c64::new(0.0, omega * ts).exp();
                let s = &c.discrete;
                crate::linalg::response(s.a(), s.b(), s.c(), s.d(), z)
            }
        }
    }

    /// The continuous controller's response `C(j omega)` (`None` unless given
    /// in continuous time).
    pub fn continuous_response(&self, omega: f64) -> Option<c64> {
        self.continuous()
            .map(|s| crate::linalg::response(s.a(), s.b(), s.c(), s.d(), c64::new(0.0, omega)))
    }

    /// A one-line description for reports: `pid (2.5)`, `pid_filtered
    /// (series, tustin)`, `transfer_function (discrete, 2 states)`, ...
    pub fn describe(&self) -> String {
        match self {
            Self::Pid(g) => format!("pid (2.5): kp {}, ki {}, kd {}", g.kp, g.ki, g.kd),
            Self::Lti(c) => {
                let domain = match c.domain {
                    Domain::Discrete => "discrete".to_string(),
                    Domain::Continuous(d) => format!("continuous, {}", d.name()),
                };
                let states = c.discrete.order();
                match &c.kind {
                    ControllerKind::PidFiltered(p) => format!(
                        "pid_filtered ({}, {domain}): kp {}, ki {}, kd {}, tf {}",
                        p.form.name(),
                        p.kp,
                        p.ki,
                        p.kd,
                        p.tf
                    ),
                    ControllerKind::TransferFunction => {
                        format!("transfer_function ({domain}, {states} states)")
                    }
                    ControllerKind::StateSpace => {
                        format!("state_space ({domain}, {states} states)")
                    }
                }
            }
        }
    }
}

impl LtiController {
    fn build(
        kind: ControllerKind,
        domain: Domain,
        a: Mat<f64>,
        b: Vec<f64>,
        c: Vec<f64>,
        d: f64,
        ts: f64,
    ) -> Result<Self> {
        let (discrete, continuous) = match domain {
            Domain::Discrete => (DiscreteSs::from_parts(a, b, c, d, ts), None),
            Domain::Continuous(method) => {
                let cont = ContinuousSs::from_parts(a, b, c, d);
                (discretise(&cont, ts, method)?, Some(cont))
            }
        };
        Ok(Self {
            kind,
            domain,
            discrete,
            continuous,
        })
    }
}

/// `(A, B, C, D)` of a SISO state space.
pub(crate) type SsMatrices = (Mat<f64>, Vec<f64>, Vec<f64>, f64);

/// A proper `num / den` in controllable canonical form with its
/// feedthrough: `D = num_0 / den_0` when the degrees are equal, the
/// strictly proper remainder realised as [`DiscreteSs::from_tf`] does. A
/// constant (degree-0 denominator) has no state.
pub(crate) fn proper_realisation(num: &[f64], den: &[f64]) -> Result<SsMatrices> {
    check_finite("num", num)?;
    check_finite("den", den)?;
    let strip = |v: &[f64]| -> Vec<f64> { v.iter().copied().skip_while(|x| *x == 0.0).collect() };
    let (num, den) = (strip(num), strip(den));
    if den.is_empty() {
        return Err(invalid("den", "the denominator is zero".into()));
    }
    let n = den.len() - 1;
    if num.is_empty() {
        return Err(invalid(
            "num",
            "the numerator is zero: the controller gives no feedback (a loop without feedback \
             is the plant alone; give a controller that acts)"
                .into(),
        ));
    }
    if num.len() > den.len() {
        return Err(invalid(
            "num",
            format!(
                "the controller is improper: the numerator has degree {} and the denominator \
                 {n}; a realisable controller has degree of num <= degree of den",
                num.len() - 1
            ),
        ));
    }
    let lead = den[0];
    let den: Vec<f64> = den.iter().map(|v| v / lead).collect();
    let mut num: Vec<f64> = std::iter::repeat_n(0.0, den.len() - num.len())
        .chain(num.iter().map(|v| v / lead))
        .collect();
    let all = den.iter().chain(&num);
    if let Some(v) = all
        .clone()
        .find(|v| !v.is_finite() || v.abs() > crate::error::MAX_MAGNITUDE)
    {
        return Err(invalid(
            "den",
            format!(
                "the leading coefficient {lead:e} is tiny against the others (a monic \
                 coefficient {v:e}); drop a leading zero or rescale"
            ),
        ));
    }
    let d = num[0];
    for (nk, dk) in num.iter_mut().zip(&den) {
        *nk -= d * dk;
    }
    let a = Mat::from_fn(n, n, |i, j| {
        if i == 0 {
            -den[j + 1]
        } else if j + 1 == i {
            1.0
        } else {
            0.0
        }
    });
    let mut b = vec![0.0; n];
    if n > 0 {
        b[0] = 1.0;
    }
    Ok((a, b, num[1..].to_vec(), d))
}

/// `p(s)` and `q(s)` with `s = (z - 1) / (Ts z)`, both multiplied by
/// `(Ts z)^n`, `n` their larger degree: the discrete `num(z) / den(z)`.
fn backward_euler_tf(num: &[f64], den: &[f64], ts: f64) -> Result<(Vec<f64>, Vec<f64>)> {
    check_ts(ts)?;
    let n = num.len().max(den.len()) - 1;
    let sub = |p: &[f64]| -> Vec<f64> {
        // p highest first; coefficient of s^k is p[len - 1 - k].
        let mut out = vec![0.0; n + 1];
        for (idx, &pk) in p.iter().enumerate() {
            let k = p.len() - 1 - idx;
            // (z - 1)^k (Ts z)^(n - k), highest power first, degree n.
            let mut poly = vec![1.0];
            for _ in 0..k {
                poly = convolve(&poly, &[1.0, -1.0]);
            }
            let scale = ts.powi((n - k) as i32);
            // Times z^(n-k): pad on the right.
            poly.extend(std::iter::repeat_n(0.0, n - k));
            for (o, v) in out.iter_mut().zip(&poly) {
                *o += pk * scale * v;
            }
        }
        out
    };
    Ok((sub(num), sub(den)))
}

fn convolve(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// A continuous state space at sample time `ts` by `method`. Tustin and
/// backward Euler are the generalised bilinear transform of scipy's
/// `cont2discrete` with `alpha = 1/2` and `1`:
/// `M = I - alpha Ts A`, `A_d = M^-1 (I + (1 - alpha) Ts A)`,
/// `B_d = M^-1 Ts B`, `C_d = C M^-1`, `D_d = D + alpha C B_d`.
pub fn discretise(sys: &ContinuousSs, ts: f64, method: Discretisation) -> Result<DiscreteSs> {
    check_ts(ts)?;
    let n = sys.order();
    if n == 0 {
        return Ok(DiscreteSs::from_parts(
            Mat::zeros(0, 0),
            Vec::new(),
            Vec::new(),
            sys.d(),
            ts,
        ));
    }
    let alpha = match method {
        Discretisation::Zoh => return sys.c2d_zoh(ts),
        Discretisation::Tustin => 0.5,
        Discretisation::BackwardEuler => 1.0,
    };
    let a = sys.a();
    let eye = |i: usize, j: usize| if i == j { 1.0 } else { 0.0 };
    let m = Mat::from_fn(n, n, |i, j| eye(i, j) - alpha * ts * a[(i, j)]);
    let lu = m.partial_piv_lu();
    let rhs = Mat::from_fn(n, n + 1, |i, j| {
        if j < n {
            eye(i, j) + (1.0 - alpha) * ts * a[(i, j)]
        } else {
            ts * sys.b()[i]
        }
    });
    let x = lu.solve(&rhs);
    let ct = Mat::from_fn(n, 1, |i, _| sys.c()[i]);
    let cd = m.transpose().partial_piv_lu().solve(&ct);
    let ad = Mat::from_fn(n, n, |i, j| x[(i, j)]);
    let bd: Vec<f64> = (0..n).map(|i| x[(i, n)]).collect();
    let cd: Vec<f64> = (0..n).map(|i| cd[(i, 0)]).collect();
    let dd = sys.d() + alpha * sys.c().iter().zip(&bd).map(|(c, b)| c * b).sum::<f64>();
    let all = ad
        .col_iter()
        .flat_map(|c| c.iter().copied().collect::<Vec<_>>());
    if !all
        .chain(bd.iter().copied())
        .chain(cd.iter().copied())
        .all(f64::is_finite)
    {
        return Err(invalid(
            "discretisation",
            format!(
                "{} is singular here: I - {alpha} Ts A has no inverse (a pole at s = {})",
                method.name(),
                1.0 / (alpha * ts)
            ),
        ));
    }
    Ok(DiscreteSs::from_parts(ad, bd, cd, dd, ts))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With tf = 0 in parallel form, the discrete filtered PID is (2.5).
    #[test]
    fn discrete_unfiltered_parallel_pid_is_the_papers() {
        let ts = 0.01;
        let g = PidGains::new(0.7, 2.0, 0.03);
        let c = Controller::pid_filtered(
            FilteredPid {
                kp: g.kp,
                ki: g.ki,
                kd: g.kd,
                tf: 0.0,
                form: PidForm::Parallel,
            },
            Domain::Discrete,
            ts,
        )
        .unwrap();
        for w in [0.3, 3.0, 30.0, 250.0] {
            let a = c.response(w, ts);
            let b = Controller::Pid(g).response(w, ts);
            assert!((a - b).norm() <= 1e-12 * b.norm(), "{w}: {a} vs {b}");
        }
    }

    /// The series form of the ILC2 benchmark is `10 (s + 1)^2 / (s (0.02 s + 1))`.
    #[test]
    fn series_form_is_the_benchmark_controller() {
        let p = FilteredPid {
            kp: 10.0,
            ki: 1.0,
            kd: 1.0,
            tf: 0.02,
            form: PidForm::Series,
        };
        let (num, den) = p.continuous_tf();
        assert_eq!(num, vec![10.0, 20.0, 10.0]);
        assert_eq!(den, vec![0.02, 1.0, 0.0]);
    }

    #[test]
    fn improper_controllers_are_refused_by_key() {
        let p = FilteredPid {
            kp: 1.0,
            ki: 1.0,
            kd: 0.1,
            tf: 0.0,
            form: PidForm::Parallel,
        };
        let e = Controller::pid_filtered(p, Domain::Continuous(Discretisation::Tustin), 0.01)
            .unwrap_err();
        assert!(
            matches!(e, Error::InvalidParameter { name: "tf", .. }),
            "{e}"
        );
        let e =
            Controller::transfer_function(&[1.0, 0.0, 0.0], &[1.0, 1.0], Domain::Discrete, 0.01)
                .unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid num: the controller is improper: the numerator has degree 2 and the \
             denominator 1; a realisable controller has degree of num <= degree of den"
        );
    }
}

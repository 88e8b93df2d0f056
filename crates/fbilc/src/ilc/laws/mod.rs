//! The classic ILC laws beside NOILC (issue 25): the heuristic
//! `a+ = Q (a + L e)`, the model-based gradient `a+ = a + beta G^T e` and the
//! model-free gradient of Huo et al. (the adjoint by time reversal), with the
//! convergence of each before trial 0 ([`Convergence`]).
//!
//! ## Conventions
//! A trial runs over `t = 0..N`: the learned signal `a(0..N-1)` has `N`
//! samples (the feedforward `u_ff`), the error `e(0..N)` has `N + 1`. The
//! learned path is the closed loop from `u_ff` to `y`, of relative degree
//! `r`: `a(0..N-r)` moves `y(r..N)` through the lower-triangular Toeplitz
//! `G_w` of the Markov parameters `g_r, g_{r+1}, ...` (the lifted window of
//! [`crate::ilc::LiftedSystem`]); `a(N-r+1..N-1)` does not reach the output
//! within the trial and no model-based law changes it.
//!
//! - **Heuristic** ([`Heuristic`]): `a+ = Q(a + L e)` over all `N` samples,
//!   `Q` zero-phase ([`filters`]). `L` is either
//!   - `Pd { kp, kd }`: `(L e)(t) = kp e(t+1) + kd (e(t+1) - e(t))`, MATLAB's
//!     model-free P/PD-type law (no model), or
//!   - `Inverse { gain }`: `g G_w^-1 e(r..N)` on `a(0..N-r)` (zero beyond),
//!     the model's inverse applied non-causally over the relative degree, by
//!     the inverse state-space recursion (`O(N n^2)`). A zero of the learned
//!     path outside the unit circle makes that recursion grow without bound:
//!     refused with the zero named. A zero on the circle (the PID's
//!     integrator puts one at `z = 1` on the path from the plant input) is a
//!     marginally stable inverse, fine over a finite trial: allowed, with a
//!     note.
//! - **Gradient** ([`Gradient`]): `a+ = a + beta G_w^T e(r..N)`, the adjoint
//!   run backwards in time on the loop's state space (`O(N n^2)`).
//! - **Model-free** ([`model_free_update`]): the same step with the adjoint
//!   taken from the plant by time reversal (`G_w^T = J G_w J`, `J` the
//!   reversal): two extra rollouts per update, `a_hat = mean(a)` and
//!   `alpha J e + a_hat`, then `a+ = a + (beta / alpha) J (y(alpha J e + a_hat) -
//!   y(a_hat))` on the window (Huo et al.; IterativeLearningControl2.jl's
//!   `ModelFreeILC`).

pub mod filters;
mod run;
mod set;

pub use run::{run_law, LawOutcome, LawUpdater};
pub use set::{frequency_condition_with, lifted_iteration_perturbed};

use crate::error::{check_finite, check_len, Error, Result};
use crate::ilc::LiftedSystem;
use crate::plant::{eigenvalues, AugmentedLoop, ClosedLoop};
use faer::{c64, Mat};
use filters::{QFilter, QFilterSpec};

/// `L` of a heuristic law (`[learning] l_filter`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LFilterSpec {
    /// `g` times the inverse of the learned path (module docs).
    Inverse {
        /// The gain `g` (0 < g, 1 the full inverse).
        gain: f64,
    },
    /// `kp e(t+1) + kd (e(t+1) - e(t))`.
    Pd {
        /// Proportional gain.
        kp: f64,
        /// Derivative gain.
        kd: f64,
    },
}

/// The learned path's state space seen `r - 1` samples later (its Markov
/// parameters `g_r, g_{r+1}, ...`), with `r` and `N`.
#[derive(Debug, Clone)]
struct Window {
    sys: AugmentedLoop,
    /// `c A`, so that `y(i + r) = c_a xi(i) + h0 a(i)`.
    ca: Vec<f64>,
    h0: f64,
    r: usize,
    n: usize,
}

impl Window {
    fn new(model: &ClosedLoop, n: usize) -> Result<Self> {
        let r = model.relative_degree(n)?;
        let sys = model.augmented().shifted(r);
        let h0 = crate::plant::model::dot(&sys.c, &sys.b_ff);
        let mut ca = vec![0.0; sys.c.len()];
        for (j, v) in ca.iter_mut().enumerate() {
            *v = (0..sys.c.len()).map(|i| sys.c[i] * sys.a[(i, j)]).sum();
        }
        Ok(Self { sys, ca, h0, r, n })
    }

    /// `m = N - r + 1`, the window's length.
    fn m(&self) -> usize {
        self.n + 1 - self.r
    }

    /// `G_w x` (`x` of `m` samples), from rest.
    fn apply(&self, x: &[f64]) -> Vec<f64> {
        let k = self.sys.c.len();
        let mut xi = vec![0.0; k];
        let mut next = vec![0.0; k];
        x.iter()
            .map(|u| {
                let y = crate::plant::model::dot(&self.ca, &xi) + self.h0 * u;
                crate::plant::model::mat_vec(&self.sys.a, &xi, &mut next);
                for (n, b) in next.iter_mut().zip(&self.sys.b_ff) {
                    *n += b * u;
                }
                std::mem::swap(&mut xi, &mut next);
                y
            })
            .collect()
    }

    /// `G_w^T y`: `lambda(j) = A^T lambda(j+1) + (c A)^T y(j+1)` backwards,
    /// `(G^T y)(j) = h0 y(j) + b^T lambda(j)`.
    fn apply_transpose(&self, y: &[f64]) -> Vec<f64> {
        let k = self.sys.c.len();
        let m = y.len();
        let mut lambda = vec![0.0; k];
        let mut next = vec![0.0; k];
        let mut out = vec![0.0; m];
        for j in (0..m).rev() {
            out[j] = self.h0 * y[j] + crate::plant::model::dot(&self.sys.b_ff, &lambda);
            // lambda(j-1) = A^T lambda(j) + (cA)^T y(j).
            for (i, v) in next.iter_mut().enumerate() {
                *v =
                    (0..k).map(|l| self.sys.a[(l, i)] * lambda[l]).sum::<f64>() + self.ca[i] * y[j];
            }
            std::mem::swap(&mut lambda, &mut next);
        }
        out
    }

    /// `G_w^-1 y`: `a(i) = (y(i) - c A xi(i)) / h0`.
    fn solve(&self, y: &[f64]) -> Vec<f64> {
        let k = self.sys.c.len();
        let mut xi = vec![0.0; k];
        let mut next = vec![0.0; k];
        y.iter()
            .map(|y| {
                let u = (y - crate::plant::model::dot(&self.ca, &xi)) / self.h0;
                crate::plant::model::mat_vec(&self.sys.a, &xi, &mut next);
                for (n, b) in next.iter_mut().zip(&self.sys.b_ff) {
                    *n += b * u;
                }
                std::mem::swap(&mut xi, &mut next);
                u
            })
            .collect()
    }

    /// The zeros of the learned path: the eigenvalues of the zero dynamics
    /// `A - b (c A) / h0`, without the one at the origin the shift adds.
    fn zeros(&self) -> Result<Vec<c64>> {
        let k = self.sys.c.len();
        let m = Mat::from_fn(k, k, |i, j| {
            self.sys.a[(i, j)] - self.sys.b_ff[i] * self.ca[j] / self.h0
        });
        let mut z = eigenvalues(&m)?;
        if let Some(i) = z
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.norm().total_cmp(&b.1.norm()))
            .map(|(i, _)| i)
        {
            z.remove(i);
        }
        Ok(z)
    }
}

fn check_trial(what: &'static str, a: &[f64], e: &[f64], n: usize) -> Result<()> {
    check_len("learned signal a(0..N-1)", a, n)?;
    check_len("error e(0..N)", e, n + 1)?;
    check_finite(what, a)?;
    check_finite(what, e)
}

/// The heuristic law `a+ = Q (a + L e)` (module docs).
#[derive(Debug, Clone)]
pub struct Heuristic {
    q: QFilter,
    l: LFilterSpec,
    window: Window,
    ts: f64,
    /// What the constructor noticed (a zero on the unit circle).
    pub notes: Vec<String>,
}

impl Heuristic {
    /// The law on `model` for trials of `n + 1` samples.
    pub fn new(model: &ClosedLoop, n: usize, q: QFilterSpec, l: LFilterSpec) -> Result<Self> {
        let ts = model.ts();
        let q = QFilter::new(q, ts)?;
        let window = Window::new(model, n)?;
        let mut notes = Vec::new();
        match l {
            LFilterSpec::Inverse { gain } => {
                if !(gain.is_finite() && gain > 0.0) {
                    return Err(Error::InvalidParameter {
                        name: "l_filter.gain",
                        reason: format!("must be finite and above 0, got {gain}"),
                    });
                }
                for z in window.zeros()? {
                    let rho = z.norm();
                    if rho > 1.0 + 1e-6 {
                        return Err(Error::InvalidParameter {
                            name: "l_filter",
                            reason: format!(
                                "kind = \"inverse\": the learned path has a zero at z = {:.6}{:+.6}i \
                                 (|z| = {rho:.6}) outside the unit circle, so its causal inverse \
                                 grows without bound over the trial (a stable non-causal inversion \
                                 is not built); use l_filter kind = \"pd\", or law = \"gradient\" \
                                 or \"noilc\"",
                                z.re, z.im
                            ),
                        });
                    }
                    if rho > 1.0 - 1e-6 && !notes.iter().any(|n: &String| n.contains("unit circle"))
                    {
                        notes.push(format!(
                            "l_filter kind = \"inverse\": the learned path has a zero on the unit \
                             circle at z = {:.6}{:+.6}i (the PID's integrator puts one at z = 1): \
                             the inverse is marginally stable, which is fine over a finite trial",
                            z.re, z.im
                        ));
                    }
                }
            }
            LFilterSpec::Pd { kp, kd } => {
                if !(kp.is_finite() && kd.is_finite()) {
                    return Err(Error::InvalidParameter {
                        name: "l_filter",
                        reason: format!("kp and kd must be finite, got {kp} and {kd}"),
                    });
                }
            }
        }
        Ok(Self {
            q,
            l,
            window,
            ts,
            notes,
        })
    }

    /// The relative degree of the learned path.
    pub fn relative_degree(&self) -> usize {
        self.window.r
    }

    /// `L e`, `N` samples.
    pub fn l_apply(&self, e: &[f64]) -> Vec<f64> {
        let n = self.window.n;
        match self.l {
            LFilterSpec::Pd { kp, kd } => (0..n)
                .map(|t| kp * e[t + 1] + kd * (e[t + 1] - e[t]))
                .collect(),
            LFilterSpec::Inverse { gain } => {
                let mut out = self.window.solve(&e[self.window.r..]);
                for v in &mut out {
                    *v *= gain;
                }
                out.resize(n, 0.0);
                out
            }
        }
    }

    /// `a+ = Q (a + L e)`.
    pub fn update(&self, a: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        check_trial("heuristic update", a, e, self.window.n)?;
        let le = self.l_apply(e);
        let x: Vec<f64> = a.iter().zip(&le).map(|(a, l)| a + l).collect();
        let out = self.q.zero_phase(&x);
        check_finite("heuristic update", &out)?;
        Ok(out)
    }

    /// `|Q(e^{jw})|^2 |1 - L(e^{jw}) G(e^{jw})|` on the model (module docs
    /// of [`Convergence`]).
    pub fn frequency_factor(&self, model: &ClosedLoop, omega: f64) -> f64 {
        self.frequency_factor_on(model, model, omega)
    }

    /// The same with `L` from `model` and `G` from `plant`.
    pub fn frequency_factor_on(&self, model: &ClosedLoop, plant: &ClosedLoop, omega: f64) -> f64 {
        self.frequency_factor_at(model, omega, path_response(plant, omega))
    }

    /// The same with `L` from `model` and the actual path's response `g`
    /// at `omega` (for a path that is not a [`ClosedLoop`]'s: an uncertain plant).
    pub fn frequency_factor_at(&self, model: &ClosedLoop, omega: f64, g: c64) -> f64 {
        let q = self.q.response(omega, self.ts).norm_sqr();
        let lg = match self.l {
            // L = g z^r / G_model's window: L G = g G_plant / G_model.
            LFilterSpec::Inverse { gain } => g / path_response(model, omega) * gain,
            LFilterSpec::Pd { kp, kd } => {
                let z = c64::new(0.0, omega * self.ts).exp();
                (z * (kp + kd) - c64::new(kd, 0.0)) * g
            }
        };
        q * (c64::new(1.0, 0.0) - lg).norm()
    }
}

/// The learned path's frequency response `P / (1 + C P)` at `omega` rad/s.
pub fn path_response(model: &ClosedLoop, omega: f64) -> c64 {
    model.path_response(omega)
}

/// The gradient law `a+ = a + beta G_w^T e` (module docs).
#[derive(Debug, Clone)]
pub struct Gradient {
    beta: f64,
    window: Window,
}

impl Gradient {
    /// The law on `model` for trials of `n + 1` samples with step `beta`.
    pub fn new(model: &ClosedLoop, n: usize, beta: f64) -> Result<Self> {
        if !(beta.is_finite() && beta > 0.0) {
            return Err(Error::InvalidParameter {
                name: "step",
                reason: format!("must be finite and above 0, got {beta}"),
            });
        }
        Ok(Self {
            beta,
            window: Window::new(model, n)?,
        })
    }

    /// The relative degree of the learned path.
    pub fn relative_degree(&self) -> usize {
        self.window.r
    }

    /// `G_w^T y` (`y` of `N - r + 1` samples), `O(N n^2)`.
    pub fn adjoint(&self, y: &[f64]) -> Result<Vec<f64>> {
        check_len("window output", y, self.window.m())?;
        Ok(self.window.apply_transpose(y))
    }

    /// `a+ = a + beta G_w^T e(r..N)` on `a(0..N-r)`.
    pub fn update(&self, a: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        check_trial("gradient update", a, e, self.window.n)?;
        let g = self.window.apply_transpose(&e[self.window.r..]);
        let mut out = a.to_vec();
        for (o, g) in out.iter_mut().zip(&g) {
            *o += self.beta * g;
        }
        check_finite("gradient update", &out)?;
        Ok(out)
    }

    /// `|1 - beta |G(e^{jw})|^2|`.
    pub fn frequency_factor(&self, model: &ClosedLoop, omega: f64) -> f64 {
        (1.0 - self.beta * path_response(model, omega).norm_sqr()).abs()
    }
}

/// One model-free update from the error `e` of the trial that ran `a`,
/// with `rollout(u_ff)` running the plant and returning its output
/// `y(0..N)` (module docs). Returns the next `a`.
pub fn model_free_update(
    a: &[f64],
    e: &[f64],
    r: usize,
    alpha: f64,
    beta: f64,
    mut rollout: impl FnMut(&[f64]) -> Result<Vec<f64>>,
) -> Result<Vec<f64>> {
    let [a_hat, probe] = model_free_probes(a, e, r, alpha, beta)?;
    let y_hat = rollout(&a_hat)?;
    let y_probe = rollout(&probe)?;
    model_free_finish(a, r, alpha, beta, &y_hat, &y_probe)
}

/// The two inputs of the model-free law's extra rollouts after the trial
/// that ran `a` with error `e`: `a_hat = mean(a)` and
/// `alpha rev(e) + a_hat` (the error over the window reversed in time).
pub fn model_free_probes(
    a: &[f64],
    e: &[f64],
    r: usize,
    alpha: f64,
    beta: f64,
) -> Result<[Vec<f64>; 2]> {
    let n = a.len();
    check_trial("model-free update", a, e, n)?;
    if !(alpha.is_finite() && alpha > 0.0 && beta.is_finite() && beta > 0.0) {
        return Err(Error::InvalidParameter {
            name: "alpha, step",
            reason: format!("must be finite and above 0, got {alpha} and {beta}"),
        });
    }
    if r == 0 || r > n {
        return Err(Error::InvalidParameter {
            name: "relative degree",
            reason: format!("must lie in 1..={n}, got {r}"),
        });
    }
    let mean = a.iter().sum::<f64>() / n as f64;
    let a_hat = vec![mean; n];
    let mut probe = a_hat.clone();
    for (i, v) in e[r..].iter().rev().enumerate() {
        probe[i] += alpha * v;
    }
    check_finite("model-free probe", &probe)?;
    Ok([a_hat, probe])
}

/// The model-free update from the outputs `y(0..N)` of the two rollouts of
/// [`model_free_probes`]: `a + (beta / alpha) rev(y_probe - y_hat)` over
/// the window.
pub fn model_free_finish(
    a: &[f64],
    r: usize,
    alpha: f64,
    beta: f64,
    y_hat: &[f64],
    y_probe: &[f64],
) -> Result<Vec<f64>> {
    let n = a.len();
    check_len("rollout output y(0..N)", y_hat, n + 1)?;
    check_len("rollout output y(0..N)", y_probe, n + 1)?;
    check_finite("rollout output y(0..N)", y_hat)?;
    check_finite("rollout output y(0..N)", y_probe)?;
    let m = n + 1 - r;
    let mut out = a.to_vec();
    // J over the window: a(j) moves with y(r + m - 1 - j).
    let diff = y_probe[r..].iter().zip(&y_hat[r..]).rev();
    for (o, (p, h)) in out[..m].iter_mut().zip(diff) {
        *o += beta / alpha * (p - h);
    }
    check_finite("model-free update", &out)?;
    Ok(out)
}

/// The lifted model of the learned path on the window (for references).
pub fn window_lifted(model: &ClosedLoop, n: usize) -> Result<LiftedSystem> {
    let w = Window::new(model, n)?;
    let markov = w.sys.markov_uff(w.m());
    LiftedSystem::from_window(markov, w.r, model.ts())
}

/// A learning law (`[learning] law`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Law {
    /// `a+ = Q (a + L e)`.
    Heuristic {
        /// The robustness filter, applied zero-phase.
        q: QFilterSpec,
        /// The learning filter.
        l: LFilterSpec,
    },
    /// `a+ = a + step G^T e`.
    Gradient {
        /// `beta`.
        step: f64,
    },
    /// The gradient step with the adjoint from the plant by time reversal.
    ModelFree {
        /// The probe's scale `alpha`.
        alpha: f64,
        /// `beta`.
        step: f64,
    },
}

impl Law {
    /// `heuristic`, `gradient` or `model_free`.
    pub fn name(&self) -> &'static str {
        match self {
            Law::Heuristic { .. } => "heuristic",
            Law::Gradient { .. } => "gradient",
            Law::ModelFree { .. } => "model_free",
        }
    }
}

/// Builds `law` on `model` once to check it (a filter's settings, the
/// inverse's zeros, a step above 0).
pub fn check_law(model: &ClosedLoop, n: usize, law: &Law) -> Result<()> {
    match law {
        Law::Heuristic { q, l } => Heuristic::new(model, n, *q, *l).map(|_| ()),
        Law::Gradient { step } => Gradient::new(model, n, *step).map(|_| ()),
        Law::ModelFree { alpha, step } => {
            if !(alpha.is_finite() && *alpha > 0.0 && step.is_finite() && *step > 0.0) {
                return Err(Error::InvalidParameter {
                    name: "alpha, step",
                    reason: format!("must be finite and above 0, got {alpha} and {step}"),
                });
            }
            Ok(())
        }
    }
}

/// A law's convergence on a model before trial 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Convergence {
    /// The law.
    pub law: &'static str,
    /// `||T||_2` of the lifted iteration matrix `T` (`a+ - a* = T (a - a*)`):
    /// below 1, the learned signal converges monotonically. The heuristic
    /// law's `T = Q (I - L G)` acts on all `N` samples; the gradient laws'
    /// `T = I - beta G_w^T G_w` on the window (the samples that reach the
    /// output).
    pub lifted_norm: f64,
    /// Its spectral radius: below 1, it converges (perhaps not monotonically).
    pub spectral_radius: f64,
    /// `sup_w |Q(e^{jw})|^2 |1 - L(e^{jw}) G(e^{jw})|` (heuristic) or
    /// `sup_w |1 - beta |G(e^{jw})|^2|` (gradient) on a grid of 2000
    /// frequencies: the long-trial condition.
    pub frequency_sup: f64,
    /// `lifted_norm < 1 - 1e-6` ([`NO_RATE`]): a norm within `1e-6` of 1
    /// proves no useful rate.
    pub monotone: bool,
}

/// `|1 - beta conj(G_model) G_plant|` at `omega`: the gradient laws' long-trial factor.
fn gradient_factor(model: &ClosedLoop, plant: &ClosedLoop, beta: f64, omega: f64) -> f64 {
    gradient_factor_at(
        path_response(model, omega),
        path_response(plant, omega),
        beta,
    )
}

/// `|1 - beta conj(gm) gp|`.
fn gradient_factor_at(gm: c64, gp: c64, beta: f64) -> f64 {
    (c64::new(1.0, 0.0) - gm.conj() * gp * beta).norm()
}

/// The long-trial condition of `law` built on `model` and run on `plant`
/// at each frequency of `omega` (rad/s): `|Q|^2 |1 - L G|` (heuristic) or
/// `|1 - beta conj(G) G|` (gradient; the model-free law's adjoint is the
/// plant's own); below 1 at every frequency, the long-trial iteration
/// contracts ([`Convergence::frequency_sup`] is its supremum on the
/// 2000-point grid). NOILC's condition is (4.6)/(4.27) instead.
pub fn frequency_condition(
    model: &ClosedLoop,
    plant: &ClosedLoop,
    n: usize,
    law: &Law,
    omega: &[f64],
) -> Result<Vec<f64>> {
    Ok(match law {
        Law::Heuristic { q, l } => {
            let h = Heuristic::new(model, n, *q, *l)?;
            omega
                .iter()
                .map(|w| h.frequency_factor_on(model, plant, *w))
                .collect()
        }
        Law::Gradient { step } => omega
            .iter()
            .map(|w| gradient_factor(model, plant, *step, *w))
            .collect(),
        Law::ModelFree { step, .. } => omega
            .iter()
            .map(|w| gradient_factor(plant, plant, *step, *w))
            .collect(),
    })
}

/// How close to 1 a contraction factor proves no useful convergence rate.
pub const NO_RATE: f64 = 1e-6;

/// The largest trial on which [`lifted_iteration`] forms `T` densely.
pub const LIFTED_ANALYSIS_MAX: usize = 2000;

/// The convergence of `law` built on `model` for trials of `n + 1`
/// samples ([`Convergence`]); `n <= LIFTED_ANALYSIS_MAX`.
pub fn lifted_iteration(model: &ClosedLoop, n: usize, law: &Law) -> Result<Convergence> {
    lifted_iteration_on(model, model, n, law)
}

/// The same with the law built on `model` and run on `plant` (the actual
/// loop, when it differs): `T = Q (I - L G_plant)`, `I - beta G^T G_plant`.
pub fn lifted_iteration_on(
    model: &ClosedLoop,
    plant: &ClosedLoop,
    n: usize,
    law: &Law,
) -> Result<Convergence> {
    if n > LIFTED_ANALYSIS_MAX {
        return Err(Error::InvalidParameter {
            name: "trial length for the lifted convergence analysis",
            reason: format!("N = {n} is above {LIFTED_ANALYSIS_MAX}"),
        });
    }
    let omega = crate::plant::freq::grid(model.ts(), 2000);
    let (t, freq): (Mat<f64>, f64) = match law {
        Law::Heuristic { q, l } => {
            let h = Heuristic::new(model, n, *q, *l)?;
            let p = Window::new(plant, n)?;
            let m = p.m();
            let mut t = Mat::<f64>::zeros(n, n);
            let mut a = vec![0.0; n];
            for j in 0..n {
                a.fill(0.0);
                a[j] = 1.0;
                let mut e = vec![0.0; n + 1];
                for (i, v) in p.apply(&a[..m]).iter().enumerate() {
                    e[p.r + i] = -v;
                }
                let col = h.update(&a, &e)?;
                for (i, v) in col.iter().enumerate() {
                    t[(i, j)] = *v;
                }
            }
            let f = omega
                .iter()
                .map(|w| h.frequency_factor_on(model, plant, *w))
                .fold(0.0, f64::max);
            (t, f)
        }
        Law::Gradient { step } | Law::ModelFree { step, .. } => {
            // The model-free law's adjoint is the plant's own.
            let on = if matches!(law, Law::ModelFree { .. }) {
                plant
            } else {
                model
            };
            let g = Gradient::new(on, n, *step)?;
            let p = Window::new(plant, n)?;
            if p.r != g.window.r {
                return Err(Error::InvalidParameter {
                    name: "actual loop",
                    reason: format!(
                        "its relative degree {} differs from the model's {}: the gradient's window \
                         does not reach its output",
                        p.r, g.window.r
                    ),
                });
            }
            let m = p.m();
            let mut t = Mat::<f64>::zeros(m, m);
            let mut a = vec![0.0; m];
            for j in 0..m {
                a.fill(0.0);
                a[j] = 1.0;
                let gtg = g.window.apply_transpose(&p.apply(&a));
                for (i, v) in gtg.iter().enumerate() {
                    t[(i, j)] = a[i] - step * v;
                }
            }
            let f = omega
                .iter()
                .map(|w| gradient_factor(on, plant, *step, *w))
                .fold(0.0, f64::max);
            (t, f)
        }
    };
    convergence_of(law, &t, freq)
}

/// [`Convergence`] of the lifted iteration matrix `t` with the frequency
/// supremum `freq`.
fn convergence_of(law: &Law, t: &Mat<f64>, freq: f64) -> Result<Convergence> {
    let lifted_norm = t
        .singular_values()
        .map_err(|_| Error::InvalidParameter {
            name: "iteration matrix",
            reason: "has no SVD".into(),
        })?
        .first()
        .copied()
        .unwrap_or(0.0);
    let spectral_radius = eigenvalues(t)?.iter().map(|z| z.norm()).fold(0.0, f64::max);
    Ok(Convergence {
        law: law.name(),
        lifted_norm,
        spectral_radius,
        frequency_sup: freq,
        monotone: lifted_norm < 1.0 - NO_RATE,
    })
}

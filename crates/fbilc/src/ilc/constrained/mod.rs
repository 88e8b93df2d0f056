//! Norm-optimal ILC under actuator limits: each update minimises the cost
//! (3.1) subject to the drive's limits over the predicted next trial.
//!
//! With the nominal loop, the total input of the next trial is
//! `u = G_u u_ff + d_u` (`G_u`: the lower-triangular map from feedforward to
//! total input, unit diagonal; `d_u`: the input the PID gives the reference
//! alone), and the predicted error is `e_{k+1} = e_k - G_d (u_{k+1} - u_k)`
//! as in (3.2). The update is the convex QP
//!
//! `min ||e_{k+1}||_Q^2 + ||u_{k+1} - u_k||_R^2 + ||u_{k+1}||_S^2`
//! subject to `u_min <= u(t) <= u_max` and `|u(t) - u(t-1)| <= rate_max Ts`
//! (`u(-1) = 0`), `t = 0..n-1`.
//!
//! ## How it is solved
//! Not on the dense lifted matrices (O(N^3) per interior-point step), but in
//! the loop's state-space form: the variables of sample `t` are the
//! feedforward `u_ff(t)`, the total input `u(t)`, the predicted error and the
//! loop state `xi(t+1)`, tied by `xi(t+1) = A_cl xi(t) + b_ff u_ff(t)`,
//! `u(t) = u_ff(t) + k xi(t) + d_u(t)` and `e(t) = c_k(t) - c xi(t+1)`. The box
//! limits are then simple bounds on `u(t)` and the rate limits a banded
//! difference. The KKT matrix is block-banded, so the sparse LDL factorisation
//! inside the interior-point solver (Clarabel, QDLDL with AMD ordering) is a
//! Riccati-like sweep: O(N n^2) memory and time per iteration for a loop of
//! `n` states, at any trial length.
//!
//! Clarabel (Goulart and Chen, Oxford) is the solver: a maintained pure-Rust
//! interior-point method with certified termination, so an update is either
//! optimal to its tolerances or an [`Error::Solver`] with the status.
//!
//! When the unconstrained update (3.5) already keeps every limit on the
//! predicted trial it is the QP's solution (a convex problem whose
//! unconstrained minimiser is feasible) and is returned without a solve
//! (reported as 0 iterations).
//!
//! With relative degree `r > 1` the learner acts on the window of
//! [`crate::ilc::lifted`]: the limits are kept on `u(0..n-1)`, `n = N - r + 1`; the
//! last `r - 1` inputs do not reach the output within the trial.

use crate::error::{check_len, Error, Result};
use crate::ilc::{Learner, NoilcLearner, NoilcWeights, QpReport, UpdateReport};
use crate::plant::Actuator;
use crate::plant::{ClosedLoop, Disturbances};

pub(crate) mod qp;

/// Whether the learner keeps the actuator's limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Constraints {
    /// The update (3.5) as is; the drive clips what it cannot apply.
    #[default]
    None,
    /// Each update is the QP of this module.
    Exact,
}

impl Constraints {
    /// `none` or `exact`.
    pub fn name(self) -> &'static str {
        match self {
            Constraints::None => "none",
            Constraints::Exact => "exact",
        }
    }
}

/// A solved constrained update with its multipliers, for checking the KKT
/// conditions.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    /// The next learned feedforward `u_ff(0..n-1)`.
    pub u_ff: Vec<f64>,
    /// The predicted total input `u(0..n-1)`.
    pub u: Vec<f64>,
    /// Multipliers of `u(t) <= u_max` (each `>= 0`).
    pub upper: Vec<f64>,
    /// Multipliers of `u(t) >= u_min`.
    pub lower: Vec<f64>,
    /// Multipliers of `u(t) - u(t-1) <= rate_max Ts` (empty without a rate limit).
    pub rate_up: Vec<f64>,
    /// Multipliers of `u(t-1) - u(t) <= rate_max Ts`.
    pub rate_down: Vec<f64>,
    /// The solve.
    pub report: QpReport,
}

/// Relative tolerance of the solver's gap and feasibility tests.
pub const QP_TOL: f64 = 1e-12;

/// Interior-point iterations before an update is a [`Error::Solver`]
/// (Clarabel's default; the paper's loop needs 10-15 at any N).
pub const MAX_QP_ITERATIONS: u32 = 200;

/// Bytes the interior-point solve of one update needs for `n` lifted samples
/// and a loop of `states` states: the stage-wise KKT matrix, its LDL factor
/// and the solver's vectors, `256 (states + 1)^2` bytes per sample
/// (saturating; measured: 762 MiB peak at N = 10^5 for the paper's 5 states,
/// against 922 MB from this bound).
pub fn qp_bytes(n: usize, states: usize) -> u64 {
    let per = 256u64.saturating_mul((states as u64 + 1).saturating_pow(2));
    (n as u64).saturating_mul(per)
}

/// NOILC whose updates keep the actuator's limits on the predicted trial.
#[derive(Debug)]
pub struct ConstrainedNoilc {
    inner: Box<NoilcLearner>,
    limits: Actuator,
    ts: f64,
    n: usize,
    /// Closed-loop state matrix, row-major, `m x m`.
    a: Vec<f64>,
    b: Vec<f64>,
    /// Output row of the lifted window, `c A^{r-1}`.
    c: Vec<f64>,
    /// `u(t) = u_ff(t) + k xi(t) + d_u(t)`.
    k: Vec<f64>,
    d_u: Vec<f64>,
    q: Vec<f64>,
    r: Vec<f64>,
    s: Vec<f64>,
}

impl ConstrainedNoilc {
    /// The constrained learner for the nominal loop tracking `y_d(0..N)`,
    /// around the unconstrained learner `inner` built for the same loop,
    /// reference and weights. The limits are the nominal plant's
    /// ([`crate::plant::ClosedLoop::with_actuator`]).
    ///
    /// Errors unless the plant has limits, every weight is a scalar or a
    /// diagonal, and the rate limit can follow the reference's first samples.
    pub fn new(nominal: &ClosedLoop, y_d: &[f64], inner: NoilcLearner) -> Result<Self> {
        let limits = *nominal.actuator().ok_or_else(|| Error::InvalidParameter {
            name: "constraints",
            reason: "Constraints::Exact keeps the drive's limits, and the loop has none \
                         (ClosedLoop::with_actuator)"
                .into(),
        })?;
        let n = inner.n();
        let rdeg = inner.relative_degree();
        check_len("reference y_d", y_d, inner.trial_len() + 1)?;
        let weights = inner.weights();
        let diag = |w: &crate::ilc::Weight, name: &'static str| {
            w.diagonal(n).ok_or(Error::InvalidWeight {
                name,
                requirement: "scalar or diagonal for constrained learning",
                detail: "a dense weight has no stage-wise form".into(),
            })
        };
        let (q, r, s) = (
            diag(&weights.q, "Q")?,
            diag(&weights.r, "R")?,
            diag(&weights.s, "S")?,
        );
        let ts = nominal.ts();
        let aug = nominal.augmented();
        let shifted = aug.shifted(rdeg);
        let m = aug.b_ff.len();
        let a: Vec<f64> = (0..m * m).map(|i| aug.a[(i / m, i % m)]).collect();
        let pid = nominal.controller_ss();
        let order = nominal.plant().order();
        let mut k: Vec<f64> = nominal.plant().c().iter().map(|c| -pid.d() * c).collect();
        k.extend(pid.c());
        // The input the loop gives the reference with u_ff = 0, linear.
        let linear = nominal.linear();
        let free = linear.simulate(y_d, &vec![0.0; y_d.len() - 1], &Disturbances::none())?;
        if let Some(t) = free.diverged_at {
            return Err(Error::Diverged {
                trial: 0,
                detail: format!(
                    "the loop's own response to the reference left its bound at sample {t}: \
                     no input can be predicted (is the loop stable?)"
                ),
            });
        }
        let d_u = free.u[..y_d.len() - 1].to_vec();
        debug_assert_eq!(k.len(), m);
        debug_assert_eq!(order + pid.order(), m);
        let l = Self {
            inner: Box::new(inner),
            limits,
            ts,
            n,
            a,
            b: aug.b_ff.clone(),
            c: shifted.c,
            k,
            d_u,
            q,
            r,
            s,
        };
        check_reachable(nominal.plant(), &limits, y_d, rdeg)?;
        Ok(l)
    }

    /// The unconstrained learner inside.
    pub fn inner(&self) -> &NoilcLearner {
        &self.inner
    }

    /// The limits kept.
    pub fn limits(&self) -> &Actuator {
        &self.limits
    }

    /// The predicted total input `u(0..n-1) = G_u u_ff + d_u` and, when
    /// `y` is given, fills it with `G_d u_ff` (the window's output).
    fn forward(&self, u_ff: &[f64], mut y: Option<&mut Vec<f64>>) -> Vec<f64> {
        let m = self.b.len();
        let mut xi = vec![0.0; m];
        let mut next = vec![0.0; m];
        let mut u = Vec::with_capacity(self.n);
        for (t, &z) in u_ff.iter().enumerate() {
            u.push(z + dot(&self.k, &xi) + self.d_u[t]);
            self.step(&xi, z, &mut next);
            std::mem::swap(&mut xi, &mut next);
            if let Some(y) = y.as_deref_mut() {
                y.push(dot(&self.c, &xi));
            }
        }
        u
    }

    /// The QP of this module for the trial that ran `u_ff(0..n-1)` and gave
    /// the lifted error `e`, solved by Clarabel whatever the limits (no
    /// unconstrained shortcut), with its multipliers.
    pub fn solve(&self, u_ff: &[f64], e: &[f64]) -> Result<QpSolution> {
        self.solve_within(u_ff, e, MAX_QP_ITERATIONS)
    }

    /// True when the predicted input of `u_ff` keeps every limit.
    fn keeps_limits(&self, u_ff: &[f64]) -> bool {
        let u = self.forward(u_ff, None);
        self.limits.violation(&u, self.ts).1.is_none()
    }

    /// `next = A_cl xi + b_ff z`: one sample of the loop driven by `z`.
    fn step(&self, xi: &[f64], z: f64, next: &mut [f64]) {
        let m = self.b.len();
        for (i, ni) in next.iter_mut().enumerate() {
            *ni = dot(&self.a[i * m..(i + 1) * m], xi) + self.b[i] * z;
        }
    }

    /// The predicted total input of the trial run with `u_ff(0..n-1)`.
    pub fn predicted_input(&self, u_ff: &[f64]) -> Result<Vec<f64>> {
        check_len("learned feedforward u_ff", u_ff, self.n)?;
        Ok(self.forward(u_ff, None))
    }
}

/// The samples [`check_reachable`] looks at, at most.
pub const REACH_WINDOW: usize = 4096;

/// Errors, naming `actuator.rate_max`, if the rate limit makes one of the
/// reference's first samples unreachable: at a sample `t >= r` before the
/// rate limit lets the input reach the box from rest, the box alone would let
/// the output reach `|y_d(t)|` (`sum_{j<t} |h(t-j)| U >= |y_d(t)|`) but the
/// ramp does not (`sum_{j<t} |h(t-j)| min(U, (j+1) rate_max Ts) < |y_d(t)|`),
/// with `h` the plant's impulse response and `U = max(|u_min|, |u_max|)`.
/// (Where the box alone cannot reach the reference the learner does its best
/// under the limits; that is not an error.)
pub fn check_reachable(
    plant: &crate::plant::DiscreteSs,
    limits: &Actuator,
    y_d: &[f64],
    rdeg: usize,
) -> Result<()> {
    let Some(rate) = limits.rate_max else {
        return Ok(());
    };
    let step = rate * plant.ts();
    let big = limits.u_max.abs().max(limits.u_min.abs());
    // The ramp's first REACH_WINDOW samples: the check is O(ramp^2), and a
    // reference a slow ramp cannot follow fails there already.
    let ramp = ((big / step).ceil() as usize)
        .min(y_d.len() - 1)
        .min(REACH_WINDOW);
    let h = plant.markov(ramp + 1);
    for t in rdeg.max(1)..=ramp {
        let (mut reach, mut boxed) = (0.0, 0.0);
        for j in 0..t {
            reach += h[t - j].abs() * big.min((j + 1) as f64 * step);
            boxed += h[t - j].abs() * big;
        }
        let target = y_d[t].abs();
        if boxed >= target && target > reach * (1.0 + 1e-12) {
            return Err(Error::InvalidParameter {
                name: "rate_max",
                reason: format!(
                    "the reference's sample {t} (y_d = {:.6e}) is out of reach: within the box the \
                     output could reach {boxed:.4e} by then, but from rest an input changing by at \
                     most rate_max * Ts = {step} per sample reaches at most {reach:.4e}",
                    y_d[t]
                ),
            });
        }
    }
    Ok(())
}

pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Learner for ConstrainedNoilc {
    fn n(&self) -> usize {
        self.n
    }

    fn update(&self, u_ff: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        Ok(self.update_reported(u_ff, e)?.0)
    }

    fn update_reported(&self, u_ff: &[f64], e: &[f64]) -> Result<(Vec<f64>, UpdateReport)> {
        let free = self.inner.update(u_ff, e)?;
        if self.keeps_limits(&free) {
            let none = QpReport {
                iterations: 0,
                primal_residual: 0.0,
                dual_residual: 0.0,
            };
            return Ok((free, UpdateReport { qp: Some(none) }));
        }
        let sol = self.solve(u_ff, e)?;
        Ok((
            sol.u_ff,
            UpdateReport {
                qp: Some(sol.report),
            },
        ))
    }

    fn weights(&self) -> &NoilcWeights {
        self.inner.weights()
    }

    fn relative_degree(&self) -> usize {
        self.inner.relative_degree()
    }

    /// The trial's `u_ff(0..N-1)` from the learned `u_ff(0..N-r)`: the last
    /// `r - 1` samples hold the last learned value, moved just enough that
    /// the predicted input keeps the limits there too. They do not reach the
    /// output within the trial, so they change no feedback of it, and each is
    /// set in turn (the rate limit ties it to the one before).
    fn full_feedforward(&self, learned: &[f64]) -> Result<Vec<f64>> {
        check_len("learned feedforward u_ff(0..N-r)", learned, self.n)?;
        let total = self.d_u.len();
        let hold = learned.last().copied().unwrap_or(0.0);
        let m = self.b.len();
        let mut xi = vec![0.0; m];
        let mut next = vec![0.0; m];
        let mut out = Vec::with_capacity(total);
        let mut prev = 0.0;
        for (t, d_u) in self.d_u.iter().enumerate() {
            let mut z = learned.get(t).copied().unwrap_or(hold);
            let mut u = z + dot(&self.k, &xi) + d_u;
            if t >= self.n {
                let a = self.limits.apply(u, prev, self.ts);
                z += a - u;
                u = a;
            }
            prev = u;
            out.push(z);
            self.step(&xi, z, &mut next);
            std::mem::swap(&mut xi, &mut next);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ilc::{build_learner, Backend};
    use crate::plant::dc_motor;
    use crate::plant::PidGains;

    /// A solve that stops early is an error with the solver's status, not
    /// an unconstrained update.
    #[test]
    fn a_solver_failure_is_an_error_with_its_status() {
        let y_d = crate::plant::reference::paper_known_task()
            .sample(0.01)
            .unwrap();
        let limits = Actuator::new(-3.6, 3.6).unwrap();
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())
            .and_then(|cl| cl.with_actuator(Some(limits)))
            .unwrap();
        let free = build_learner(Backend::Auto, &cl, &y_d, &NoilcWeights::paper(), None).unwrap();
        let l = ConstrainedNoilc::new(&cl, &y_d, free).unwrap();
        let rec = cl
            .simulate(&y_d, &[0.0; 1000], &Disturbances::none())
            .unwrap();
        let err = l
            .solve_within(&[0.0; 1000], rec.lifted_error(), 2)
            .unwrap_err();
        let Error::Solver {
            status, iterations, ..
        } = &err
        else {
            panic!("{err:?}")
        };
        assert_eq!((status.as_str(), *iterations), ("MaxIterations", 2));
        assert!(err.to_string().starts_with(
            "the constrained NOILC update failed: Clarabel stopped with status MaxIterations after 2 iterations"
        ));
        assert!(err
            .to_string()
            .ends_with("no unconstrained update was substituted"));
    }

    /// An unstable loop has no predictable input: an error, not a panic.
    #[test]
    fn an_unstable_loop_is_refused() {
        let y_d = crate::plant::reference::paper_known_task()
            .sample(0.01)
            .unwrap();
        let limits = Actuator::new(-3.6, 3.6).unwrap();
        // build_learner refuses this loop; a learner built for another one
        // must not make the constrained learner panic either.
        let stable = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())
            .and_then(|cl| cl.with_actuator(Some(limits)))
            .unwrap();
        let free = build_learner(
            Backend::Riccati,
            &stable,
            &y_d,
            &NoilcWeights::paper(),
            None,
        )
        .unwrap();
        let cl = stable
            .with_gains(PidGains::new(105.7, 43.1, -5.76))
            .unwrap();
        let err = ConstrainedNoilc::new(&cl, &y_d, free).unwrap_err();
        assert!(
            err.to_string()
                .contains("the loop's own response to the reference left its bound"),
            "{err}"
        );
    }
}

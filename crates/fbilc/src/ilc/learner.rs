//! The learning-law abstraction: one trait with one required step.
//!
//! [`Learner`] has the shape of an argmin solver: the expensive set-up
//! (lifting and factoring, or the Riccati recursion) happens once when the
//! learner is built; [`Learner::update`] is the per-trial step (3.5) a person
//! driving a real rig calls, and everything else (the cost (3.1), the window
//! of a loop with a relative degree above one, whole-trial updates) is
//! provided. [`crate::ilc::run_ilc`] is the runner that loops trials.

use super::weights::NoilcWeights;
use crate::error::Result;

/// How one constrained update was solved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpReport {
    /// Interior-point iterations (0: the unconstrained update kept the limits).
    pub iterations: u32,
    /// The solver's final primal residual (0 without a solve).
    pub primal_residual: f64,
    /// The solver's final dual residual (0 without a solve).
    pub dual_residual: f64,
}

/// What a learner reports about one update besides the next feedforward.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateReport {
    /// How the QP of a constrained update was solved (`None`: no QP).
    pub qp: Option<QpReport>,
}

/// A trial-to-trial learning law: from the feedforward applied in trial `k`
/// and the lifted error it produced, the feedforward for trial `k + 1`.
///
/// The expensive set-up (lifting, factorisation) happens when the learner is
/// built; `update` is the per-trial step a person driving a real rig calls.
pub trait Learner {
    /// Lifted trial length `N`.
    fn n(&self) -> usize;

    /// `u_{k+1}^ff(0..N-1)` from `u_k^ff(0..N-1)` and `e_k(1..N)` (3.5).
    fn update(&self, u_ff: &[f64], e: &[f64]) -> Result<Vec<f64>>;

    /// [`Learner::update`] with a report of how the update was computed
    /// (empty for a plain linear update).
    fn update_reported(&self, u_ff: &[f64], e: &[f64]) -> Result<(Vec<f64>, UpdateReport)> {
        Ok((self.update(u_ff, e)?, UpdateReport::default()))
    }

    /// The weights `Q`, `R`, `S` of the cost (3.1).
    fn weights(&self) -> &NoilcWeights;

    /// The cost (3.1) of trial `k`: the lifted error `e_k(1..N)`, the
    /// feedforward `u_k` it was produced with and the one before, `u_{k-1}`.
    fn cost(&self, e: &[f64], u_ff: &[f64], u_prev: &[f64]) -> Result<f64> {
        crate::error::check_len("lifted error e", e, self.n())?;
        self.weights().cost(e, u_ff, u_prev)
    }

    /// The relative degree `r` the lifted window is shifted by (1 unless
    /// the plant has a delay or a relative degree above 1; see
    /// [`crate::ilc::lifted`]). `n()` is then `N - r + 1`.
    fn relative_degree(&self) -> usize {
        1
    }

    /// The trial length `N` (samples `t = 0..N`) the learner was built for.
    fn trial_len(&self) -> usize {
        self.n() + self.relative_degree() - 1
    }

    /// The lifted error `e(r..N)` of a trial's error `e(0..N)`.
    fn window_error<'a>(&self, e: &'a [f64]) -> Result<&'a [f64]> {
        crate::error::check_len("trial error e(0..N)", e, self.trial_len() + 1)?;
        Ok(&e[self.relative_degree()..])
    }

    /// The learned part `u_ff(0..N-r)` of a trial's feedforward `u_ff(0..N-1)`.
    fn window_feedforward<'a>(&self, u_ff: &'a [f64]) -> Result<&'a [f64]> {
        let u_ff =
            crate::error::feedforward_window(crate::plant::FEEDFORWARD, u_ff, self.trial_len())?;
        Ok(&u_ff[..self.n()])
    }

    /// The trial's feedforward `u_ff(0..N-1)` from the learned `u_ff(0..N-r)`:
    /// the last `r - 1` samples, which do not reach the output within the
    /// trial, hold the last learned value.
    fn full_feedforward(&self, learned: &[f64]) -> Result<Vec<f64>> {
        crate::error::check_len("learned feedforward u_ff(0..N-r)", learned, self.n())?;
        let mut u = learned.to_vec();
        let last = learned.last().copied().unwrap_or(0.0);
        u.resize(self.trial_len(), last);
        Ok(u)
    }

    /// One learning step on whole-trial signals: the next `u_ff(0..N-1)`
    /// from the applied `u_ff(0..N-1)` and the trial's error `e(0..N)`
    /// (3.5) on the shifted window.
    fn update_trial(&self, u_ff: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        let next = self.update(self.window_feedforward(u_ff)?, self.window_error(e)?)?;
        self.full_feedforward(&next)
    }
}

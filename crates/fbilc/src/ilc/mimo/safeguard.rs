//! Never build on a trial worse than the best, on several axes (issue 28):
//! the SISO guard's rule 3 ([`crate::ilc::guard`]) without its noise term.
//!
//! A trial whose mean-square error (over all outputs and samples) exceeds
//! the best trial's by more than 10 % is not built on: the next feedforward
//! starts again from the best trial's feedforward and error with the step
//! `gamma` halved, `u = u_best + gamma (L(u_best, e_best) - u_best)`, a
//! relaxation that keeps the drive's limits when `L` does (the predicted
//! input is affine in `u`). Any other trial is built on with the current
//! `gamma`: `u = u_k + gamma (L(u_k, e_k) - u_k)`.
//!
//! The state is plain data, so the rig workflow keeps it on disk between
//! trials and `fbilc run` in memory; both take the same steps.

use super::MimoLearner;
use crate::error::Result;

/// The ratio of mean-square errors beyond which a trial is not built on.
pub const WORSE_THAN_BEST: f64 = 1.1;

/// The best trial so far: its number, RMSE, feedforward `u(0..N-1)` (`m N`,
/// time-major) and lifted error `e(1..N)` (`p N`).
#[derive(Debug, Clone, PartialEq)]
pub struct MimoBest {
    /// The trial's number.
    pub trial: usize,
    /// Its RMSE over all outputs and samples.
    pub rmse: f64,
    /// The feedforward it ran.
    pub u: Vec<f64>,
    /// Its lifted error.
    pub e: Vec<f64>,
}

/// What the safeguard keeps between trials.
#[derive(Debug, Clone, PartialEq)]
pub struct MimoSafeguard {
    /// The best trial so far (none before trial 0).
    pub best: Option<MimoBest>,
    /// The step factor, halved on every return to the best trial.
    pub gamma: f64,
    /// Returns to the best trial so far.
    pub reverts: usize,
}

impl Default for MimoSafeguard {
    fn default() -> Self {
        Self {
            best: None,
            gamma: 1.0,
            reverts: 0,
        }
    }
}

/// What the safeguard made of a trial.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// The best so far: built on.
    NewBest,
    /// No better than the best but within 10 % in mean square: built on.
    Kept,
    /// Worse than trial `to` by more than 10 % in mean square: the next
    /// feedforward starts again from it with the step halved.
    Reverted {
        /// The best trial, started again from.
        to: usize,
        /// What happened, for the user.
        note: String,
    },
}

impl MimoSafeguard {
    /// The feedforward for trial `k + 1` after trial `k` ran `u` and
    /// measured `e` with RMSE `rmse` (module docs): [`Self::judge`], then
    /// [`Self::next`].
    pub fn step(
        &mut self,
        learner: &dyn MimoLearner,
        k: usize,
        rmse: f64,
        u: &[f64],
        e: &[f64],
    ) -> Result<(Vec<f64>, Verdict)> {
        let verdict = self.judge(k, rmse, u, e);
        Ok((self.next(learner, &verdict, u, e)?, verdict))
    }

    /// Judges trial `k` (it ran `u`, measured `e`, RMSE `rmse`) against the
    /// best so far, and keeps it when it is the new best.
    pub fn judge(&mut self, k: usize, rmse: f64, u: &[f64], e: &[f64]) -> Verdict {
        match &self.best {
            Some(b) if rmse * rmse > WORSE_THAN_BEST * b.rmse * b.rmse => {
                self.gamma *= 0.5;
                self.reverts += 1;
                Verdict::Reverted {
                    to: b.trial,
                    note: format!(
                        "trial {k}: RMSE {rmse:.4e} is more than 5 % over the best trial {}'s \
                         {:.4e}: the next feedforward starts again from trial {} with the step \
                         halved to {}",
                        b.trial, b.rmse, b.trial, self.gamma
                    ),
                }
            }
            Some(b) if rmse >= b.rmse => Verdict::Kept,
            _ => {
                self.best = Some(MimoBest {
                    trial: k,
                    rmse,
                    u: u.to_vec(),
                    e: e.to_vec(),
                });
                Verdict::NewBest
            }
        }
    }

    /// The next feedforward after a trial judged `verdict` (it ran `u`,
    /// measured `e`): from the best trial after a revert, else from it.
    pub fn next(
        &self,
        learner: &dyn MimoLearner,
        verdict: &Verdict,
        u: &[f64],
        e: &[f64],
    ) -> Result<Vec<f64>> {
        let (base_u, base_e) = match (verdict, &self.best) {
            (Verdict::Reverted { .. }, Some(b)) => (b.u.as_slice(), b.e.as_slice()),
            _ => (u, e),
        };
        let next = learner.update(base_u, base_e)?;
        Ok(relax(base_u, &next, self.gamma))
    }
}

/// `base + gamma (next - base)`, element by element.
pub fn relax(base: &[f64], next: &[f64], gamma: f64) -> Vec<f64> {
    base.iter()
        .zip(next)
        .map(|(a, b)| a + gamma * (b - a))
        .collect()
}

//! Never build on a trial worse than the best, on several axes (issue 28):
//! the SISO guard's rule 3 ([`crate::ilc::guard`]) with its noise term.
//!
//! Each output's sensor noise is estimated from the trial's own error,
//! `sigma_i = 1.4826 median|D^2 e_i| / sqrt 6` ([`noise_sigma`]), and the
//! smallest estimate per output seen is kept (a sensor does not get
//! quieter). The mean square over all outputs and `M` samples of two trials
//! differs by noise alone with standard deviation
//! `(2 / p) sqrt(sum_i sigma_i^4 / M)` (white noise, `var(n^2) = 2 sigma^4`),
//! so a trial is worse than the best when its mean-square error exceeds the
//! best trial's by more than 10 % plus three such deviations,
//! `(6 / p) sqrt(sum_i sigma_i^4 / M)` (with one output, the SISO guard's
//! `6 sigma^2 / sqrt M`). Such a trial is not built on: the next feedforward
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
use crate::ilc::guard::noise_sigma;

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
    /// The smallest noise estimate per output seen (none before trial 0).
    pub noise: Option<Vec<f64>>,
}

impl Default for MimoSafeguard {
    fn default() -> Self {
        Self {
            best: None,
            gamma: 1.0,
            reverts: 0,
            noise: None,
        }
    }
}

/// Each output's noise estimate from a trial's error `e(0..N)` ([`noise_sigma`]).
pub fn output_noise(e: &[Vec<f64>]) -> Vec<f64> {
    let p = e.first().map_or(0, Vec::len);
    (0..p)
        .map(|i| noise_sigma(&e.iter().map(|v| v[i]).collect::<Vec<_>>()))
        .collect()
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
        trial_e: &[Vec<f64>],
    ) -> Result<(Vec<f64>, Verdict)> {
        let verdict = self.judge(k, rmse, u, e, trial_e);
        Ok((self.next(learner, &verdict, u, e)?, verdict))
    }

    /// What noise alone may add to a trial's mean-square error over `samples`
    /// samples per output, three standard deviations (module docs).
    pub fn noise_allowance(&self, samples: usize) -> f64 {
        let Some(s) = &self.noise else {
            return 0.0;
        };
        let p = s.len().max(1) as f64;
        let fourth: f64 = s.iter().map(|x| x.powi(4)).sum();
        6.0 / p * (fourth / samples.max(1) as f64).sqrt()
    }

    /// Judges trial `k` (it ran `u`, measured the lifted error `e` and the
    /// whole error `trial_e`, `e(0..N)`, RMSE `rmse`) against the best so
    /// far, and keeps it when it is the new best.
    pub fn judge(
        &mut self,
        k: usize,
        rmse: f64,
        u: &[f64],
        e: &[f64],
        trial_e: &[Vec<f64>],
    ) -> Verdict {
        let sigma = output_noise(trial_e);
        self.noise = Some(match self.noise.take() {
            Some(old) if old.len() == sigma.len() => {
                old.iter().zip(&sigma).map(|(a, b)| a.min(*b)).collect()
            }
            _ => sigma,
        });
        let allowance = self.noise_allowance(trial_e.len());
        match &self.best {
            Some(b) if rmse * rmse > WORSE_THAN_BEST * b.rmse * b.rmse + allowance => {
                self.gamma *= 0.5;
                self.reverts += 1;
                // The noise is named when it moved the threshold (by over 1 %).
                let noise = if allowance > 0.01 * WORSE_THAN_BEST * b.rmse * b.rmse {
                    format!(
                        " and what the sensor noise explains ({:.2e} in RMS)",
                        allowance.sqrt()
                    )
                } else {
                    String::new()
                };
                Verdict::Reverted {
                    to: b.trial,
                    note: format!(
                        "trial {k}: RMSE {rmse:.4e} is more than 5 % over the best trial {}'s \
                         {:.4e}{noise}: the next feedforward starts again from trial {} with the \
                         step halved to {}",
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

//! The feedforward a run exports for a drive: the learner's next `u_ff`,
//! with NOILC's terminal region ([`crate::ilc::terminal`]) held when that
//! serves a drive that goes on after the trial, and what it costs.

use super::settings::CheckedExperiment;
use crate::error::Result;
use crate::ilc::terminal::{hold_from, terminal_region};
use crate::plant::Disturbances;

/// The exported feedforward and how it differs from the learned one.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportedFeedforward {
    /// `u_ff(0..N-1)` as exported.
    pub u_ff: Vec<f64>,
    /// The first sample of the terminal region, when it is not empty.
    pub terminal_from: Option<usize>,
    /// Whether the region was held at `u_ff(terminal_from - 1)`.
    pub held: bool,
    /// The share of the last learned sample's effect on `y` that falls
    /// inside the trial.
    pub last_share: f64,
    /// Known-task RMSE through the nominal loop with the learned `u_ff`
    /// (`None`: diverged).
    pub rmse_learned: Option<f64>,
    /// The same with the region held.
    pub rmse_held: Option<f64>,
    /// RMSE over a run that goes on after the trial (for twenty times the
    /// region's length, at least 100 samples, at most one trial length) with
    /// the reference held at its last value and the feedforward at its last
    /// sample (a drive that goes on): learned, held.
    pub rmse_held_on: (Option<f64>, Option<f64>),
}

/// The learned `u_ff` and its terminal region (the samples of which the
/// trial sees under a tenth of the effect). Both it and the same with the
/// region held at the value before it are run through the nominal loop,
/// on the known task and on a run that goes on after the trial (twenty
/// times the region's length, at least 100 samples, at most one trial)
/// with the reference and the feedforward held at their last values; the
/// held one is exported when it does no worse there (a drive that holds its
/// last set-point is the case the hold is for), else the learned one, and
/// the region is reported either way.
pub fn export_feedforward(exp: &CheckedExperiment, u_ff: &[f64]) -> Result<ExportedFeedforward> {
    let cl = exp.nominal_loop();
    let n = exp.n();
    let r = cl.relative_degree(n)?;
    // 2N Markov parameters: the effect inside the trial and over one more
    // trial length after it.
    let region = terminal_region(&cl.augmented().markov_uff(2 * n), r, n);
    let run = |y_d: &[f64], u: &[f64]| -> Result<Option<f64>> {
        let rec = cl.simulate(y_d, u, &Disturbances::none())?;
        Ok(rec.diverged_at.is_none().then(|| rec.rmse()))
    };
    let rmse_learned = run(exp.y_d(), u_ff)?;
    let mut out = ExportedFeedforward {
        u_ff: u_ff.to_vec(),
        terminal_from: None,
        held: false,
        last_share: region.last_share,
        rmse_learned,
        rmse_held: rmse_learned,
        rmse_held_on: (None, None),
    };
    if region.from == 0 || region.from >= n {
        return Ok(out);
    }
    let held = hold_from(u_ff, region.from);
    // The run goes on for twenty times the region's length (at least 100
    // samples, at most one more trial): long enough for what the region's
    // inputs do after the trial, short on a long trial.
    let more = (20 * (n - region.from)).max(100).min(n);
    let on = |v: &[f64]| -> Vec<f64> {
        let mut v = v.to_vec();
        let last = *v.last().expect("a trial has samples");
        v.resize(v.len() + more, last);
        v
    };
    let y_on = on(exp.y_d());
    let held_on = (run(&y_on, &on(u_ff))?, run(&y_on, &on(&held))?);
    out.terminal_from = Some(region.from);
    out.rmse_held = run(exp.y_d(), &held)?;
    out.rmse_held_on = held_on;
    out.held = match held_on {
        (Some(a), Some(b)) => b <= a,
        (None, Some(_)) => true,
        _ => false,
    };
    if out.held {
        out.u_ff = held;
    }
    Ok(out)
}

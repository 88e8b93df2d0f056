//! What one trial of the loop produced, sample by sample, and the
//! exogenous signals it ran with.

use crate::error::{check_finite, check_len, check_reference_len, Error, Result};
use crate::plant::{Pid, PidGains};

/// Exogenous signals of one trial, each over `t = 0..N` when present.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Disturbances {
    /// Added to the plant output (a physical disturbance `eta` at the output).
    pub output: Option<Vec<f64>>,
    /// Added to the plant input (a load disturbance at the input).
    pub input: Option<Vec<f64>>,
    /// Measurement noise: added to what the controller and the learner see only.
    pub noise: Option<Vec<f64>>,
}

impl Disturbances {
    /// No disturbance at all.
    pub fn none() -> Self {
        Self::default()
    }

    pub(crate) fn check(&self, len: usize) -> Result<()> {
        for (what, s) in [
            ("output disturbance", &self.output),
            ("input disturbance", &self.input),
            ("measurement noise", &self.noise),
        ] {
            if let Some(s) = s {
                check_len(what, s, len)?;
                check_finite(what, s)?;
            }
        }
        Ok(())
    }
}

/// Everything that happened in one trial, sample by sample.
///
/// Index conventions: every vector is indexed by the sample `t = 0..N`
/// (`N + 1` entries, time `t * ts`). The lifted vectors of (2.10)-(2.11) are
/// slices of these: `u_ff(0..N-1)` is `u_ff[..N]` and `y(1..N)` is `y[1..]`.
/// The feedforward has no effect on the trial at `t = N` (it only moves the
/// state to `N + 1`); the record holds `u_ff(N) = u_ff(N-1)` there, as a drive
/// holds its last set-point, so that `u(N)` is defined for Algorithm 2.
///
/// If the simulation diverged (see [`crate::plant::ClosedLoop::simulate`]) the vectors stop
/// before the sample at which it did, and `diverged_at` names that sample.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialRecord {
    /// Sample time, seconds.
    pub ts: f64,
    /// Reference `y_d(t)`.
    pub y_d: Vec<f64>,
    /// True plant output, including any output disturbance, without noise.
    pub y: Vec<f64>,
    /// Output as measured: `y` plus measurement noise.
    pub y_measured: Vec<f64>,
    /// Measured tracking error `e(t) = y_d(t) - y_measured(t)`.
    pub e: Vec<f64>,
    /// Feedforward `u_ff(t)`: the learned signal (with reference injection,
    /// [`crate::plant::closed_loop::Injection::Reference`], the signal added
    /// to the setpoint).
    pub u_ff: Vec<f64>,
    /// Feedback controller output `u_fb(t)` (the PID's (2.5)).
    pub u_fb: Vec<f64>,
    /// Total controller output `u(t) = u_ff(t) + u_fb(t)` (2.3), as commanded
    /// (`u_fb(t)` with reference injection).
    pub u: Vec<f64>,
    /// The input the drive applied: `u` clipped to the actuator's limits
    /// ([`crate::plant::actuator`]); equal to `u` without limits. On a rig, the
    /// logged input when the trial's log has one.
    pub u_applied: Vec<f64>,
    /// First sample at which the output left the divergence bound, if any.
    pub diverged_at: Option<usize>,
}

/// One sample of a trial, as [`TrialRecord::push`] appends it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sample {
    pub y_d: f64,
    pub y: f64,
    pub y_measured: f64,
    pub e: f64,
    pub u_ff: f64,
    pub u_fb: f64,
    pub u: f64,
    pub u_applied: f64,
}

impl TrialRecord {
    /// An empty record with room for `len` samples.
    pub(crate) fn with_capacity(ts: f64, len: usize) -> Self {
        Self {
            ts,
            y_d: Vec::with_capacity(len),
            y: Vec::with_capacity(len),
            y_measured: Vec::with_capacity(len),
            e: Vec::with_capacity(len),
            u_ff: Vec::with_capacity(len),
            u_fb: Vec::with_capacity(len),
            u: Vec::with_capacity(len),
            u_applied: Vec::with_capacity(len),
            diverged_at: None,
        }
    }

    /// Appends one sample.
    pub(crate) fn push(&mut self, s: Sample) {
        self.y_d.push(s.y_d);
        self.y.push(s.y);
        self.y_measured.push(s.y_measured);
        self.e.push(s.e);
        self.u_ff.push(s.u_ff);
        self.u_fb.push(s.u_fb);
        self.u.push(s.u);
        self.u_applied.push(s.u_applied);
    }

    /// The record of a trial run on a rig, rebuilt from its logged output:
    /// `y(0..N)` measured, `u_ff(0..N-1)` applied, `e = y_d - y`, and the
    /// drive's PID `gains` applied to `e` as in [`crate::plant::ClosedLoop::simulate`]
    /// (`u = u_ff + u_fb`, `u_ff(N)` held at `u_ff(N-1)` unless `N + 1`
    /// values are given).
    pub fn from_measured(
        y_d: &[f64],
        y: &[f64],
        u_ff: &[f64],
        gains: PidGains,
        ts: f64,
    ) -> Result<Self> {
        check_reference_len(y_d)?;
        let n = y_d.len() - 1;
        check_len("measured output y", y, n + 1)?;
        crate::error::feedforward_window(crate::plant::FEEDFORWARD, u_ff, n)?;
        check_finite("measured output y", y)?;
        check_finite("feedforward u_ff", u_ff)?;
        let mut pid = Pid::new(gains, ts)?;
        let e: Vec<f64> = y_d.iter().zip(y).map(|(r, y)| r - y).collect();
        check_finite("tracking error e = y_d - y", &e)?;
        let u_ff: Vec<f64> = (0..=n).map(|t| u_ff[t.min(u_ff.len() - 1)]).collect();
        let u_fb: Vec<f64> = e.iter().map(|&v| pid.step(v)).collect();
        let u: Vec<f64> = u_ff.iter().zip(&u_fb).map(|(a, b)| a + b).collect();
        Ok(TrialRecord {
            ts,
            y_d: y_d.to_vec(),
            y: y.to_vec(),
            y_measured: y.to_vec(),
            e,
            u_ff,
            u_fb,
            u_applied: u.clone(),
            u,
            diverged_at: None,
        })
    }

    /// Number of samples held (`N + 1` unless the run diverged).
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// True when no sample is held.
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Sample times `t * ts`.
    pub fn time(&self) -> Vec<f64> {
        (0..self.len()).map(|t| t as f64 * self.ts).collect()
    }

    /// `max_t |u(t)|` of the commanded input over `t = 0..N-1` (the samples
    /// that act within the trial); 0 for an empty record.
    pub fn max_abs_u(&self) -> f64 {
        let n = self.u.len().min(self.y_d.len().saturating_sub(1));
        self.u[..n].iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    /// The fraction of the samples `t = 0..N-1` at which the drive changed
    /// the commanded input by more than `1e-9 (1 + |u|)` (a plan that rides
    /// a limit to the solver's last digits is not clipped): 0 without limits.
    pub fn saturated_fraction(&self) -> f64 {
        let n = self.u.len().min(self.y_d.len().saturating_sub(1));
        if n == 0 {
            return 0.0;
        }
        let clipped = self.u[..n]
            .iter()
            .zip(&self.u_applied)
            .filter(|(u, a)| clipped(**u, **a))
            .count();
        clipped as f64 / n as f64
    }

    /// RMSE of Section 5.2 of the measured error: `sqrt(sum_{t=0}^{N} e(t)^2 / (N + 1))`.
    pub fn rmse(&self) -> f64 {
        rms(&self.e)
    }

    /// RMSE of the true (noise-free) error `y_d - y`.
    pub fn rmse_true(&self) -> f64 {
        let sq: f64 = self
            .y_d
            .iter()
            .zip(&self.y)
            .map(|(r, y)| (r - y).powi(2))
            .sum();
        (sq / self.len().max(1) as f64).sqrt()
    }

    /// The lifted error `e(1..N)` used by the learning law (2.9), (3.2)
    /// (empty for an empty record).
    pub fn lifted_error(&self) -> &[f64] {
        self.e.get(1..).unwrap_or(&[])
    }

    /// Checks a record of `N + 1` samples, as a [`crate::ilc::TrialPlant`]
    /// must return: every signal has `N + 1` finite samples (fewer only up to
    /// `diverged_at` when the run diverged) and `ts` is a valid sample time.
    pub fn check(&self, n: usize) -> Result<()> {
        crate::error::check_ts(self.ts)?;
        let len = match self.diverged_at {
            Some(t) if t <= n + 1 => self.y.len().min(n + 1),
            Some(t) => {
                return Err(Error::InvalidParameter {
                    name: "trial record",
                    reason: format!("diverged_at = {t} is beyond the trial's {} samples", n + 1),
                })
            }
            None => n + 1,
        };
        let signals: [(&'static str, &[f64]); 8] = [
            ("trial record y_d", &self.y_d),
            ("trial record y", &self.y),
            ("trial record y_measured", &self.y_measured),
            ("trial record e", &self.e),
            ("trial record u_ff", &self.u_ff),
            ("trial record u_fb", &self.u_fb),
            ("trial record u", &self.u),
            ("trial record u_applied", &self.u_applied),
        ];
        for (what, v) in signals {
            check_len(what, v, len)?;
            if self.diverged_at.is_none() {
                check_finite(what, v)?;
            }
        }
        Ok(())
    }
}

/// Relative size of a change of the commanded input that counts as clipped.
pub const CLIP_TOL: f64 = 1e-9;

/// True when the drive applied `applied` for the command `commanded`:
/// they differ by more than `CLIP_TOL (1 + |commanded|)`.
pub fn clipped(commanded: f64, applied: f64) -> bool {
    (commanded - applied).abs() > CLIP_TOL * (1.0 + commanded.abs())
}

/// Root mean square of a slice (0 for an empty one).
pub fn rms(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

//! The paper's discrete PID, (2.2) and (2.5).
//!
//! `C(theta, z) = Kp + Ki Ts z / (z - 1) + Kd (z - 1) / (Ts z)`, whose
//! difference equation is
//! `u_fb(t) = Kp e(t) + Ki Ts sum_{j=0}^{t} e(j) + Kd / Ts (e(t) - e(t-1))`
//! with `e(-1) = 0` (zero initial conditions, so the per-sample controller and
//! the transfer function agree exactly). The integral includes the current
//! sample (backward rectangle), the derivative is a backward difference.
//!
//! Behind a limited drive the same PID runs with anti-windup (clamping or
//! back-calculation): its discrete forms, which reduce to (2.5) bit for bit
//! while nothing saturates, are in [`crate::plant::actuator`].

use crate::error::{check_finite, check_ts, Result};
use crate::plant::DiscreteSs;
use faer::Mat;

/// PID gains `theta = [Kp, Ki, Kd]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidGains {
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain (multiplies `Ts * sum e`).
    pub ki: f64,
    /// Derivative gain (multiplies `(e(t) - e(t-1)) / Ts`).
    pub kd: f64,
}

impl PidGains {
    /// Gains from their three values.
    pub const fn new(kp: f64, ki: f64, kd: f64) -> Self {
        Self { kp, ki, kd }
    }

    /// The paper's initial PID of Section 5.2: `Kp = 0.2, Ki = 0.1, Kd = 0.05`.
    ///
    /// The paper calls these Ziegler-Nichols gains; they follow from no ZN
    /// table (they imply `Ti / Td = 8`, the classic table gives 4). They are
    /// used as given.
    pub const fn paper_initial() -> Self {
        Self::new(0.2, 0.1, 0.05)
    }

    /// `[Kp, Ki, Kd]`.
    pub fn to_array(self) -> [f64; 3] {
        [self.kp, self.ki, self.kd]
    }

    /// `C(z)` of (2.2) in powers of `z^-1` exactly as [`Pid::step`]
    /// implements it: `(b0 + b1 z^-1 + b2 z^-2) / (1 - z^-1)` with
    /// `b0 = Kp + Ki Ts + Kd / Ts`, `b1 = -Kp - 2 Kd / Ts`, `b2 = Kd / Ts`.
    /// Returns `([b0, b1, b2], [1, -1])`.
    pub fn discrete_tf(self, ts: f64) -> ([f64; 3], [f64; 2]) {
        let d = self.kd / ts;
        (
            [self.kp + self.ki * ts + d, -self.kp - 2.0 * d, d],
            [1.0, -1.0],
        )
    }

    /// The difference equation a drive implements, in words and numbers:
    /// the positional form of (2.5) and the equivalent velocity form of
    /// [`PidGains::discrete_tf`], both from rest.
    pub fn difference_equation(self, ts: f64) -> String {
        let ([b0, b1, b2], _) = self.discrete_tf(ts);
        format!(
            "u_fb(t) = {kp} e(t) + {ki} * {ts} * sum_{{j=0..t}} e(j) + ({kd} / {ts}) (e(t) - e(t-1)), \
             with e(-1) = 0; equivalently u_fb(t) = u_fb(t-1) + {b0} e(t) + {b1} e(t-1) + {b2} e(t-2), \
             with u_fb(-1) = e(-1) = e(-2) = 0 (Ts = {ts} s)",
            kp = self.kp,
            ki = self.ki,
            kd = self.kd,
        )
    }

    /// Errors unless all three gains are finite.
    pub fn check(self) -> Result<Self> {
        check_finite("PID gains [kp, ki, kd]", &self.to_array())?;
        Ok(self)
    }

    /// A state-space realisation of (2.2) at sample time `ts`.
    ///
    /// States `[sum_{j<t} e(j), e(t-1)]`; input `e`, output `u_fb`.
    pub fn to_state_space(self, ts: f64) -> Result<DiscreteSs> {
        self.check()?;
        check_ts(ts)?;
        let a = Mat::from_fn(2, 2, |i, j| if i == 0 && j == 0 { 1.0 } else { 0.0 });
        Ok(DiscreteSs::from_parts(
            a,
            vec![1.0, 1.0],
            vec![self.ki * ts, -self.kd / ts],
            self.kp + self.ki * ts + self.kd / ts,
            ts,
        ))
    }
}

/// The PID (2.5) as a stateful per-sample controller.
#[derive(Debug, Clone)]
pub struct Pid {
    gains: PidGains,
    ts: f64,
    sum: f64,
    prev_e: f64,
}

impl Pid {
    /// A controller at rest (`sum = 0`, `e(-1) = 0`).
    pub fn new(gains: PidGains, ts: f64) -> Result<Self> {
        gains.to_state_space(ts)?; // validates gains and ts
        Ok(Self {
            gains,
            ts,
            sum: 0.0,
            prev_e: 0.0,
        })
    }

    /// The gains.
    pub fn gains(&self) -> PidGains {
        self.gains
    }

    /// Consumes `e(t)`, returns `u_fb(t)` of (2.5).
    pub fn step(&mut self, e: f64) -> f64 {
        self.sum += e;
        let u = self.gains.kp * e
            + self.gains.ki * self.ts * self.sum
            + self.gains.kd / self.ts * (e - self.prev_e);
        self.prev_e = e;
        u
    }

    /// Back to rest, as at the start of every trial.
    pub fn reset(&mut self) {
        self.sum = 0.0;
        self.prev_e = 0.0;
    }
}

#[cfg(test)]
#[allow(clippy::excessive_precision)] // reference values pasted as printed
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// The velocity form of `discrete_tf` reproduces the stateful PID.
    #[test]
    fn discrete_tf_is_the_pid_of_2_5() {
        let g = PidGains::new(0.7, 1.3, 0.02);
        let ts = 0.05;
        let ([b0, b1, b2], den) = g.discrete_tf(ts);
        assert_eq!(den, [1.0, -1.0]);
        let e: Vec<f64> = (0..40).map(|t| (0.4 * t as f64).cos()).collect();
        let mut pid = Pid::new(g, ts).unwrap();
        let (mut u1, mut e1, mut e2) = (0.0, 0.0, 0.0);
        for &x in &e {
            let u = u1 + b0 * x + b1 * e1 + b2 * e2;
            assert_relative_eq!(u, pid.step(x), epsilon = 1e-12);
            (u1, e2, e1) = (u, e1, x);
        }
        assert!(g
            .difference_equation(ts)
            .starts_with("u_fb(t) = 0.7 e(t) + 1.3 * 0.05"));
    }

    #[test]
    fn stateful_pid_equals_its_state_space_and_the_difference_equation() {
        let g = PidGains::new(0.7, 1.3, 0.02);
        let ts = 0.05;
        let e: Vec<f64> = (0..50).map(|t| (0.3 * t as f64).sin() + 0.1).collect();
        let mut pid = Pid::new(g, ts).unwrap();
        let stepped: Vec<f64> = e.iter().map(|&x| pid.step(x)).collect();
        let ss = g.to_state_space(ts).unwrap().forced_response(&e);
        for t in 0..e.len() {
            let sum: f64 = e[..=t].iter().sum();
            let prev = if t == 0 { 0.0 } else { e[t - 1] };
            let direct = g.kp * e[t] + g.ki * ts * sum + g.kd / ts * (e[t] - prev);
            assert_relative_eq!(stepped[t], direct, epsilon = 1e-12);
            assert_relative_eq!(ss[t], direct, epsilon = 1e-12);
        }
    }

    #[test]
    fn reset_restores_rest() {
        let mut pid = Pid::new(PidGains::paper_initial(), 0.01).unwrap();
        let first = pid.step(1.0);
        pid.step(2.0);
        pid.reset();
        assert_eq!(pid.step(1.0), first);
    }

    #[test]
    fn non_finite_gains_are_rejected() {
        let e = Pid::new(PidGains::new(f64::INFINITY, 0.0, 0.0), 0.01).unwrap_err();
        assert_eq!(
            e.to_string(),
            "PID gains [kp, ki, kd]: entry 0 is inf, values must be finite"
        );
    }
}

//! Actuator limits and anti-windup: what a real drive does to the total input.
//!
//! The drive applies `u_a(t) = sat(u(t))` instead of the commanded total input
//! `u(t) = u_ff(t) + u_fb(t)` (2.3), with the box `u_min <= u_a <= u_max` and,
//! optionally, the rate limit `|u_a(t) - u_a(t-1)| <= rate_max * Ts`:
//!
//! `u_a(t) = clamp(u(t), max(u_min, u_a(t-1) - rate_max Ts), min(u_max, u_a(t-1) + rate_max Ts))`,
//!
//! with `u_a(-1) = 0` (the plant starts from rest every trial, as Theorem 4.1
//! assumes). The limits belong to the loop
//! ([`crate::plant::ClosedLoop::with_actuator`]): every simulated trial of
//! that loop applies them, while every linear analysis (lifting, poles,
//! margins) uses the linear loop, which is what the drive is inside its
//! limits.
//!
//! ## Anti-windup (discrete forms next to (2.5))
//! With the PID's integral term `I(t) = Ki Ts sum_{j<=t} e(j)` of (2.5):
//! - [`AntiWindup::None`]: (2.5) as is; the integral winds up while the drive
//!   saturates.
//! - [`AntiWindup::Clamping`] (conditional integration): sample `t` adds
//!   `Ki Ts e(t)` to `I` only if the commanded input with it is not clipped, or
//!   the increment points back into the limits
//!   (`sign(Ki Ts e(t)) != sign(u(t) - u_a(t))`); otherwise `I(t) = I(t-1)`
//!   and `u(t)` is recomputed with the held integral.
//! - [`AntiWindup::BackCalculation`] with tracking time `T_t` (Åström and
//!   Hägglund, *Advanced PID Control*, 2006, Sec. 3.5):
//!   `I(t) = I(t-1) + Ki Ts e(t) + (Ts / T_t) (u_a(t-1) - u(t-1))`, the causal
//!   backward-rectangle form of `dI/dt = Ki e + (u_a - u) / T_t`.
//!
//! Without saturation every form is (2.5) to the last bit.

use crate::error::{Error, Result};

/// How the PID keeps its integral from winding up while the drive saturates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AntiWindup {
    /// No anti-windup: (2.5) as is.
    None,
    /// Conditional integration.
    Clamping,
    /// Back-calculation with tracking time `tracking_time` seconds.
    BackCalculation {
        /// `T_t > 0`, seconds.
        tracking_time: f64,
    },
}

impl AntiWindup {
    /// `none`, `clamping` or `back_calculation`.
    pub fn name(self) -> &'static str {
        match self {
            AntiWindup::None => "none",
            AntiWindup::Clamping => "clamping",
            AntiWindup::BackCalculation { .. } => "back_calculation",
        }
    }
}

/// The drive's limits on the total input, with the PID's anti-windup.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuator {
    /// Lower limit of the applied input.
    pub u_min: f64,
    /// Upper limit of the applied input.
    pub u_max: f64,
    /// Largest `|u_a(t) - u_a(t-1)| / Ts`, per second (`None`: no rate limit).
    pub rate_max: Option<f64>,
    /// The PID's anti-windup.
    pub anti_windup: AntiWindup,
}

/// The most samples a rate limit may take to cross the box
/// ([`Actuator::check_start`]).
pub const MAX_RATE_CROSSING: f64 = 1e9;

impl Actuator {
    /// Box limits only, without anti-windup.
    pub fn new(u_min: f64, u_max: f64) -> Result<Self> {
        Self {
            u_min,
            u_max,
            rate_max: None,
            anti_windup: AntiWindup::None,
        }
        .check()
    }

    /// Errors, naming the key, unless the limits are finite, `u_min < u_max`,
    /// `rate_max > 0` and a tracking time is positive and finite.
    pub fn check(self) -> Result<Self> {
        let bad =
            |name: &'static str, reason: String| Err(Error::InvalidParameter { name, reason });
        let big = crate::error::MAX_MAGNITUDE;
        for (name, v) in [("u_min", self.u_min), ("u_max", self.u_max)] {
            if !v.is_finite() {
                return bad(name, format!("{v} is not a finite number"));
            }
            if v.abs() > big {
                return bad(name, format!("{v:e} is beyond the magnitude bound {big:e}"));
            }
        }
        if self.u_min >= self.u_max {
            return bad(
                "u_min",
                format!(
                    "u_min = {} is not below u_max = {}: the limits leave no input",
                    self.u_min, self.u_max
                ),
            );
        }
        if let Some(r) = self.rate_max {
            if !(r.is_finite() && r > 0.0 && r <= big) {
                return bad(
                    "rate_max",
                    format!("{r} must be a positive finite number (per second)"),
                );
            }
        }
        if let AntiWindup::BackCalculation { tracking_time } = self.anti_windup {
            if !(tracking_time.is_finite() && tracking_time > 0.0 && tracking_time <= big) {
                return bad(
                    "tracking_time",
                    format!("{tracking_time} must be a positive finite number of seconds"),
                );
            }
        }
        Ok(self)
    }

    /// Errors unless the first applied input can be inside the box: with
    /// `u_a(-1) = 0`, `u_a(0)` must lie in `[u_min, u_max]` and within
    /// `rate_max Ts` of 0.
    ///
    /// With the sample time known, also: a rate limit crosses the box in at
    /// most [`MAX_RATE_CROSSING`] samples (`rate_max Ts >= (u_max − u_min) /
    /// 10^9`: a slower one is a unit mistake, and the reachability check
    /// would not end), and a back-calculation tracking time is at least one
    /// sample (`T_t >= Ts`: below it the correction `(Ts / T_t)(u_a − u)`
    /// overshoots the saturation it corrects and the integral oscillates).
    pub fn check_start(&self, ts: f64) -> Result<()> {
        if let AntiWindup::BackCalculation { tracking_time } = self.anti_windup {
            if tracking_time < ts {
                return Err(Error::InvalidParameter {
                    name: "tracking_time",
                    reason: format!(
                        "{tracking_time:e} s is below one sample (Ts = {ts} s): the \
                         back-calculation step Ts / T_t would exceed 1 and overshoot; use \
                         T_t >= Ts (sqrt(Kd / Ki) is the usual choice)"
                    ),
                });
            }
        }
        if let Some(r) = self.rate_max {
            let step = r * ts;
            let range = self.u_max - self.u_min;
            if step * MAX_RATE_CROSSING < range {
                return Err(Error::InvalidParameter {
                    name: "rate_max",
                    reason: format!(
                        "{r:e} per second moves the input by {step:e} per sample, so crossing \
                         the box [{}, {}] takes over {MAX_RATE_CROSSING:e} samples; check its \
                         units (per second)",
                        self.u_min, self.u_max
                    ),
                });
            }
            if self.u_min > step || self.u_max < -step {
                return Err(Error::InvalidParameter {
                    name: "rate_max",
                    reason: format!(
                        "from rest (u = 0) one sample moves the input by at most rate_max * Ts = {step}, \
                         which does not reach the box [{}, {}]",
                        self.u_min, self.u_max
                    ),
                });
            }
        }
        Ok(())
    }

    /// The largest step per sample, `rate_max * Ts` (infinite without a rate limit).
    pub fn max_step(&self, ts: f64) -> f64 {
        self.rate_max.map_or(f64::INFINITY, |r| r * ts)
    }

    /// The input the drive applies for the command `u` after applying `prev`.
    ///
    /// A `prev` more than one step outside the box (a predicted input, not
    /// one the drive applied) cannot reach it in one sample: the drive then
    /// moves it one full step towards the box.
    pub fn apply(&self, u: f64, prev: f64, ts: f64) -> f64 {
        let step = self.max_step(ts);
        let lo = self.u_min.max(prev - step);
        let hi = self.u_max.min(prev + step);
        if lo <= hi {
            u.clamp(lo, hi)
        } else if prev > self.u_max {
            lo
        } else {
            hi
        }
    }

    /// Samples of a record whose applied input sits at a limit, within `tol`
    /// (absolute): at `u_min` or `u_max`, or with a step of `rate_max Ts`
    /// from the sample before (`u_a(-1) = 0`).
    pub fn at_limit(&self, u_applied: &[f64], ts: f64, tol: f64) -> Vec<bool> {
        let step = self.max_step(ts);
        let mut prev = 0.0;
        u_applied
            .iter()
            .map(|&u| {
                let at = u >= self.u_max - tol
                    || u <= self.u_min + tol
                    || (u - prev).abs() >= step - tol;
                prev = u;
                at
            })
            .collect()
    }

    /// The largest violation of the limits by a logged applied input (0 if
    /// it keeps them), and the first sample where it occurs.
    pub fn violation(&self, u_applied: &[f64], ts: f64) -> (f64, Option<usize>) {
        let step = self.max_step(ts);
        let mut prev = 0.0;
        let (mut worst, mut at) = (0.0f64, None);
        for (t, &u) in u_applied.iter().enumerate() {
            let v = (u - self.u_max)
                .max(self.u_min - u)
                .max((u - prev).abs() - step);
            if v > worst {
                worst = v;
                at = Some(t);
            }
            prev = u;
        }
        (worst, at)
    }
}

/// The PID (2.5) driving a limited actuator, one sample at a time.
///
/// Holds the integral as `Ki Ts sum e + correction` so that, without
/// saturation, every output equals [`crate::plant::Pid::step`] bit for bit.
#[derive(Debug, Clone)]
pub(crate) struct LimitedPid {
    kp: f64,
    ki_ts: f64,
    kd_ts: f64,
    ts: f64,
    sum: f64,
    correction: f64,
    prev_e: f64,
    prev_u: f64,
    prev_applied: f64,
    limits: Actuator,
}

impl LimitedPid {
    pub(crate) fn new(gains: crate::plant::PidGains, ts: f64, limits: Actuator) -> Self {
        Self {
            kp: gains.kp,
            ki_ts: gains.ki * ts,
            kd_ts: gains.kd / ts,
            ts,
            sum: 0.0,
            correction: 0.0,
            prev_e: 0.0,
            prev_u: 0.0,
            prev_applied: 0.0,
            limits,
        }
    }

    /// `(u_fb(t), u_a(t))`: the PID's output for the error `e(t)` with the
    /// feedforward `u_ff(t)`, and the input the drive applies.
    pub(crate) fn step(&mut self, e: f64, u_ff: f64) -> (f64, f64) {
        if let AntiWindup::BackCalculation { tracking_time } = self.limits.anti_windup {
            self.correction += self.ts / tracking_time * (self.prev_applied - self.prev_u);
        }
        // The order of (2.5) in `Pid::step`, so that a zero correction
        // leaves every bit as it is.
        let pid = |s: &Self, sum: f64| {
            s.kp * e + (s.ki_ts * sum + s.correction) + s.kd_ts * (e - s.prev_e)
        };
        let sum = self.sum + e;
        let mut u_fb = pid(self, sum);
        let mut applied = self.limits.apply(u_ff + u_fb, self.prev_applied, self.ts);
        let clipped = u_ff + u_fb - applied;
        let winds_up = clipped != 0.0 && (self.ki_ts * e) * clipped > 0.0;
        if self.limits.anti_windup == AntiWindup::Clamping && winds_up {
            u_fb = pid(self, self.sum);
            applied = self.limits.apply(u_ff + u_fb, self.prev_applied, self.ts);
        } else {
            self.sum = sum;
        }
        self.prev_e = e;
        self.prev_u = u_ff + u_fb;
        self.prev_applied = applied;
        (u_fb, applied)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{Pid, PidGains};

    fn limits(anti_windup: AntiWindup) -> Actuator {
        Actuator {
            u_min: -1.0,
            u_max: 2.0,
            rate_max: Some(30.0),
            anti_windup,
        }
    }

    /// From inside the box the drive clips to the box and the rate; from a
    /// `prev` beyond one step outside it (a prediction), one full step
    /// towards it, never a panic of `f64::clamp` on crossed bounds.
    #[test]
    fn apply_keeps_the_rate_from_outside_the_box() {
        let a = limits(AntiWindup::None);
        let ts = 0.01; // step 0.3
        assert_eq!(a.apply(5.0, 1.9, ts), 2.0);
        assert_eq!(a.apply(-5.0, 0.0, ts), -0.3);
        assert_eq!(a.apply(0.1, 0.0, ts), 0.1);
        let close = |got: f64, want: f64| assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        close(a.apply(0.0, 3.0, ts), 2.7);
        close(a.apply(9.0, 3.0, ts), 2.7);
        close(a.apply(0.0, -2.0, ts), -1.7);
        // Within one step of the box the step is the rate's.
        close(a.apply(0.0, 2.2, ts), 1.9);
    }

    /// Inside the limits every anti-windup form is (2.5) bit for bit.
    #[test]
    fn without_saturation_every_form_is_the_pid() {
        let g = PidGains::new(0.7, 1.3, 0.02);
        let ts = 0.01;
        for aw in [
            AntiWindup::None,
            AntiWindup::Clamping,
            AntiWindup::BackCalculation { tracking_time: 0.3 },
        ] {
            let wide = Actuator {
                u_min: -1e9,
                u_max: 1e9,
                rate_max: None,
                anti_windup: aw,
            };
            let mut a = LimitedPid::new(g, ts, wide);
            let mut b = Pid::new(g, ts).unwrap();
            for t in 0..200 {
                let e = (0.05 * t as f64).sin();
                let (u_fb, applied) = a.step(e, 0.1);
                assert_eq!(u_fb, b.step(e));
                assert_eq!(applied, 0.1 + u_fb);
            }
        }
    }

    /// The applied input keeps the box and the rate limit whatever is commanded.
    #[test]
    fn applied_input_keeps_the_limits() {
        let l = limits(AntiWindup::None);
        let mut prev = 0.0;
        for t in 0..300 {
            let u = 5.0 * (0.07 * t as f64).sin() + if t % 17 == 0 { 9.0 } else { 0.0 };
            let a = l.apply(u, prev, 0.01);
            assert!((-1.0..=2.0).contains(&a));
            assert!((a - prev).abs() <= 0.3 + 1e-15);
            prev = a;
        }
    }

    /// Against a constant error the unprotected integral grows without
    /// bound; clamping holds it, back-calculation settles where
    /// `Ki Ts e = (Ts / T_t)(u - u_a)` (its fixed point).
    #[test]
    fn anti_windup_stops_the_integral() {
        let g = PidGains::new(0.0, 2.0, 0.0);
        let ts = 0.01;
        let run = |aw| {
            let mut p = LimitedPid::new(g, ts, limits(aw));
            let mut last = (0.0, 0.0);
            for _ in 0..5000 {
                last = p.step(1.0, 0.0);
            }
            last
        };
        let (none, _) = run(AntiWindup::None);
        assert!((none - 100.0).abs() < 1e-9, "{none}"); // Ki Ts * 5000
        let (clamped, applied) = run(AntiWindup::Clamping);
        assert_eq!(applied, 2.0);
        assert!(clamped <= 2.0 + 2.0 * ts, "{clamped}");
        let tt = 0.5;
        let (bc, applied) = run(AntiWindup::BackCalculation { tracking_time: tt });
        assert_eq!(applied, 2.0);
        // Fixed point u - u_a = Ki T_t e.
        assert!((bc - 2.0 - 2.0 * tt).abs() < 1e-6, "{bc}");
    }

    #[test]
    fn contradictory_limits_name_their_key() {
        let msg = |a: Actuator| a.check().unwrap_err().to_string();
        let mut a = limits(AntiWindup::None);
        a.u_min = 2.0;
        assert_eq!(
            msg(a),
            "invalid u_min: u_min = 2 is not below u_max = 2: the limits leave no input"
        );
        a.u_min = f64::NAN;
        assert_eq!(msg(a), "invalid u_min: NaN is not a finite number");
        let mut a = limits(AntiWindup::None);
        a.rate_max = Some(0.0);
        assert_eq!(
            msg(a),
            "invalid rate_max: 0 must be a positive finite number (per second)"
        );
        let a = limits(AntiWindup::BackCalculation {
            tracking_time: -1.0,
        });
        assert_eq!(
            msg(a),
            "invalid tracking_time: -1 must be a positive finite number of seconds"
        );
        let a = Actuator {
            u_min: 1.0,
            u_max: 2.0,
            rate_max: Some(10.0),
            anti_windup: AntiWindup::None,
        };
        assert!(a.check_start(0.01).unwrap_err().to_string().starts_with(
            "invalid rate_max: from rest (u = 0) one sample moves the input by at most"
        ));
    }

    #[test]
    fn at_limit_and_violation_read_a_log() {
        let l = limits(AntiWindup::None);
        let u = [0.1, 0.4, 0.6, 0.9, 1.2, 1.5, 1.8, 2.0, 2.0, 1.9, 2.05];
        let at = l.at_limit(&u, 0.01, 1e-9);
        let expected = [
            false, true, false, true, true, true, true, true, true, false, true,
        ];
        assert_eq!(at, expected);
        let (worst, t) = l.violation(&u, 0.01);
        assert!(
            (worst - 0.05).abs() < 1e-12 && t == Some(10),
            "{worst} {t:?}"
        );
        assert!(l.violation(&u[..10], 0.01).0 < 1e-12);
    }
}

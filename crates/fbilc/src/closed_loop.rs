//! The 2-DOF loop of Fig. 1 / Fig. 2: plant `H`, PID `C(theta)`, feedforward `u_ff`.
//!
//! One trial runs over `t = 0..N` (`N + 1` samples) with
//! `u(t) = u_ff(t) + u_fb(t)` (2.3). At each sample the output is measured,
//! the error `e(t) = y_d(t) - y_measured(t)` drives the PID (2.5), and the
//! total input moves the plant to `x(t+1)`. The plant starts from rest every
//! trial (the identical-initial-state assumption of Theorem 4.1).
//!
//! Closed-loop poles are the roots of (4.4), computed as the eigenvalues of
//! the augmented state matrix (plant states plus the PID's two states).

use crate::actuator::LimitedPid;
use crate::error::{check_finite, check_len, check_reference_len, Error, Result};
use crate::model::{dot, eigenvalues, mat_vec, DiscreteSs};
use crate::pid::{Pid, PidGains};
use faer::{c64, Mat};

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

    fn check(&self, len: usize) -> Result<()> {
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
/// If the simulation diverged (see [`ClosedLoop::simulate`]) the vectors stop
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
    /// Feedforward `u_ff(t)`.
    pub u_ff: Vec<f64>,
    /// PID output `u_fb(t)` (2.5).
    pub u_fb: Vec<f64>,
    /// Total controller output `u(t) = u_ff(t) + u_fb(t)` (2.3), as commanded.
    pub u: Vec<f64>,
    /// The input the drive applied: `u` clipped to the actuator's limits
    /// ([`crate::actuator`]); equal to `u` without limits. On a rig, the
    /// logged input when the trial's log has one.
    pub u_applied: Vec<f64>,
    /// First sample at which the output left the divergence bound, if any.
    pub diverged_at: Option<usize>,
}

impl TrialRecord {
    /// The record of a trial run on a rig, rebuilt from its logged output:
    /// `y(0..N)` measured, `u_ff(0..N-1)` applied, `e = y_d - y`, and the
    /// drive's PID `gains` applied to `e` as in [`ClosedLoop::simulate`]
    /// (`u = u_ff + u_fb`, `u_ff(N)` held at `u_ff(N-1)`).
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
        check_len("feedforward u_ff", u_ff, n)?;
        check_finite("measured output y", y)?;
        check_finite("feedforward u_ff", u_ff)?;
        let mut pid = Pid::new(gains, ts)?;
        let e: Vec<f64> = y_d.iter().zip(y).map(|(r, y)| r - y).collect();
        check_finite("tracking error e = y_d - y", &e)?;
        let u_ff: Vec<f64> = (0..=n).map(|t| u_ff[t.min(n - 1)]).collect();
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

    /// Checks a record of `N + 1` samples, as a [`crate::runner::TrialPlant`]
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

/// The augmented closed loop from `(u_ff, y_d)` to `y`, without disturbances.
///
/// State `[x; x_pid]`, with `x_pid = [sum_{j<t} e(j), e(t-1)]`:
/// `A_cl = [[A - B D_c C, B C_c], [-B_c C, A_c]]`, `b_ff = [B; 0]`,
/// `b_r = [B D_c; B_c]`, `c = [C, 0]`.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentedLoop {
    /// Closed-loop state matrix.
    pub a: Mat<f64>,
    /// Input vector of the feedforward `u_ff`.
    pub b_ff: Vec<f64>,
    /// Input vector of the reference `y_d`.
    pub b_r: Vec<f64>,
    /// Output vector.
    pub c: Vec<f64>,
}

impl AugmentedLoop {
    /// The loop seen `r - 1` samples later: output `c A^{r-1}`. When the
    /// first `r - 1` Markov parameters are zero (relative degree `r`),
    /// `y(t + r - 1) = c A^{r-1} xi(t)` exactly, so this system's Markov
    /// parameters are `g_r, g_{r+1}, ...` and its relative degree is 1.
    pub fn shifted(&self, r: usize) -> AugmentedLoop {
        let mut c = self.c.clone();
        let mut next = vec![0.0; c.len()];
        for _ in 1..r {
            // c <- c A, i.e. (A^T c^T)^T.
            for (j, nj) in next.iter_mut().enumerate() {
                *nj = (0..c.len()).map(|i| c[i] * self.a[(i, j)]).sum();
            }
            std::mem::swap(&mut c, &mut next);
        }
        AugmentedLoop {
            a: self.a.clone(),
            b_ff: self.b_ff.clone(),
            b_r: self.b_r.clone(),
            c,
        }
    }

    /// Markov parameters `g_i = c A^{i-1} b_ff`, `i = 1..=n` of `G_c` (2.7).
    pub fn markov_uff(&self, n: usize) -> Vec<f64> {
        let mut out = Vec::with_capacity(n);
        let mut x = self.b_ff.clone();
        let mut next = vec![0.0; x.len()];
        for _ in 0..n {
            out.push(dot(&self.c, &x));
            mat_vec(&self.a, &x, &mut next);
            std::mem::swap(&mut x, &mut next);
        }
        out
    }
}

/// A plant under PID feedback: the loop of Fig. 1.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoop {
    plant: DiscreteSs,
    gains: PidGains,
}

impl ClosedLoop {
    /// Closes the loop around a strictly proper plant.
    pub fn new(plant: DiscreteSs, gains: PidGains) -> Result<Self> {
        gains.check()?;
        if plant.d() != 0.0 {
            return Err(Error::NotStrictlyProper { d: plant.d() });
        }
        Ok(Self { plant, gains })
    }

    /// The plant.
    pub fn plant(&self) -> &DiscreteSs {
        &self.plant
    }

    /// The PID gains.
    pub fn gains(&self) -> PidGains {
        self.gains
    }

    /// Sample time.
    pub fn ts(&self) -> f64 {
        self.plant.ts()
    }

    /// The same plant with other PID gains.
    pub fn with_gains(&self, gains: PidGains) -> Result<Self> {
        Self::new(self.plant.clone(), gains)
    }

    /// The augmented state-space form of the loop.
    pub fn augmented(&self) -> AugmentedLoop {
        let pid = self
            .gains
            .to_state_space(self.ts())
            .expect("gains and ts were validated");
        let n = self.plant.order();
        let (a, b, c) = (self.plant.a(), self.plant.b(), self.plant.c());
        let (ac, bc, cc, dc) = (pid.a(), pid.b(), pid.c(), pid.d());
        let acl = Mat::from_fn(n + 2, n + 2, |i, j| match (i < n, j < n) {
            (true, true) => a[(i, j)] - b[i] * dc * c[j],
            (true, false) => b[i] * cc[j - n],
            (false, true) => -bc[i - n] * c[j],
            (false, false) => ac[(i - n, j - n)],
        });
        let mut b_ff = b.to_vec();
        b_ff.extend([0.0, 0.0]);
        let mut b_r: Vec<f64> = b.iter().map(|bi| bi * dc).collect();
        b_r.extend(bc);
        let mut cv = c.to_vec();
        cv.extend([0.0, 0.0]);
        AugmentedLoop {
            a: acl,
            b_ff,
            b_r,
            c: cv,
        }
    }

    /// Closed-loop poles, the roots of (4.4), sorted by decreasing modulus.
    pub fn poles(&self) -> Result<Vec<c64>> {
        eigenvalues(&self.augmented().a)
    }

    /// Largest closed-loop pole modulus (spectral radius).
    pub fn max_pole_radius(&self) -> Result<f64> {
        Ok(self.poles()?.first().map_or(0.0, |z| z.norm()))
    }

    /// The spectral radius, or [`Error::UnstableLoop`] if it is `>= 1` (4.5).
    pub fn require_stable(&self) -> Result<f64> {
        let radius = self.max_pole_radius()?;
        if radius < 1.0 {
            Ok(radius)
        } else {
            Err(Error::UnstableLoop { radius })
        }
    }

    /// Simulates one trial over `t = 0..N` in the time domain.
    ///
    /// `y_d` has `N + 1` samples and `u_ff` has `N` (the lifted `u_ff(0..N-1)`
    /// of (2.10)); disturbances, when given, have `N + 1`. The run stops, and
    /// [`TrialRecord::diverged_at`] is set, at the first sample whose output
    /// is not finite or exceeds `1e6 * max(1, max |y_d|)` in magnitude: the
    /// record then holds only the samples before it, so it never contains NaN.
    pub fn simulate(&self, y_d: &[f64], u_ff: &[f64], dist: &Disturbances) -> Result<TrialRecord> {
        check_reference_len(y_d)?;
        let n = y_d.len() - 1;
        check_finite("reference y_d", y_d)?;
        check_len("feedforward u_ff", u_ff, n)?;
        check_finite("feedforward u_ff", u_ff)?;
        dist.check(n + 1)?;
        let bound = 1e6 * y_d.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let order = self.plant.order();
        let (a, b, c) = (self.plant.a(), self.plant.b(), self.plant.c());
        let mut pid = Pid::new(self.gains, self.ts())?;
        let mut x = vec![0.0; order];
        let mut next = vec![0.0; order];
        let mut rec = TrialRecord {
            ts: self.ts(),
            y_d: Vec::with_capacity(n + 1),
            y: Vec::with_capacity(n + 1),
            y_measured: Vec::with_capacity(n + 1),
            e: Vec::with_capacity(n + 1),
            u_ff: Vec::with_capacity(n + 1),
            u_fb: Vec::with_capacity(n + 1),
            u: Vec::with_capacity(n + 1),
            u_applied: Vec::with_capacity(n + 1),
            diverged_at: None,
        };
        let mut limited = self
            .plant
            .actuator()
            .map(|a| LimitedPid::new(self.gains, self.ts(), *a));
        let at = |s: &Option<Vec<f64>>, t: usize| s.as_ref().map_or(0.0, |v| v[t]);
        for t in 0..=n {
            let y = dot(c, &x) + at(&dist.output, t);
            let y_meas = y + at(&dist.noise, t);
            let e = y_d[t] - y_meas;
            let uff = u_ff[t.min(n - 1)];
            let (ufb, applied) = match &mut limited {
                None => {
                    let ufb = pid.step(e);
                    (ufb, uff + ufb)
                }
                Some(l) => l.step(e, uff),
            };
            let u = uff + ufb;
            if !(y.is_finite() && y.abs() <= bound && u.is_finite()) {
                rec.diverged_at = Some(t);
                break;
            }
            rec.y_d.push(y_d[t]);
            rec.y.push(y);
            rec.y_measured.push(y_meas);
            rec.e.push(e);
            rec.u_ff.push(uff);
            rec.u_fb.push(ufb);
            rec.u.push(u);
            rec.u_applied.push(applied);
            let u_plant = applied + at(&dist.input, t);
            mat_vec(a, &x, &mut next);
            for (xi, bi) in next.iter_mut().zip(b) {
                *xi += bi * u_plant;
            }
            std::mem::swap(&mut x, &mut next);
        }
        Ok(rec)
    }
}

#[cfg(test)]
#[allow(clippy::excessive_precision)] // reference values pasted as printed
mod tests {
    use super::*;
    use crate::model::dc_motor;
    use approx::assert_relative_eq;

    /// A record rebuilt from a simulated trial's output is that trial.
    #[test]
    fn from_measured_rebuilds_a_simulated_trial() {
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let y_d = crate::reference::paper_known_task().sample(0.01).unwrap();
        let u_ff: Vec<f64> = (0..1000).map(|t| (t as f64 * 0.01).sin()).collect();
        let sim = cl.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
        let rec = TrialRecord::from_measured(&y_d, &sim.y, &u_ff, cl.gains(), 0.01).unwrap();
        assert_eq!(rec, sim);
        let e = TrialRecord::from_measured(&y_d, &sim.y[..5], &u_ff, cl.gains(), 0.01).unwrap_err();
        assert_eq!(
            e.to_string(),
            "measured output y: expected 1001 entries, found 5"
        );
    }

    /// Reference: roots of 1 + H(z) C(theta, z) (4.4) by numpy.roots on the
    /// python-control transfer function, tools/reference_values.py.
    #[test]
    fn initial_loop_poles_match_python_control() {
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let poles = cl.poles().unwrap();
        let expected = [
            (0.998555497535986, 0.007063903569674),
            (0.998555497535986, -0.007063903569674),
            (0.995652288051749, 0.0),
            (0.818699999999965, 0.0),
            (-0.105004383123686, 0.0),
        ];
        assert_eq!(poles.len(), 5);
        for (p, (re, im)) in poles.iter().zip(expected) {
            assert_relative_eq!(p.re, re, epsilon = 1e-10);
            assert_relative_eq!(p.im, im, epsilon = 1e-10);
        }
        assert_relative_eq!(
            cl.max_pole_radius().unwrap(),
            0.998580482681783,
            epsilon = 1e-10
        );

        let zoh = ClosedLoop::new(
            dc_motor::table1_zoh(0.01).unwrap(),
            PidGains::paper_initial(),
        )
        .unwrap();
        assert_relative_eq!(
            zoh.max_pole_radius().unwrap(),
            0.999992222382724,
            epsilon = 1e-10
        );
    }

    /// Reference: scipy.signal.dimpulse of python-control's feedback(H, C),
    /// tools/reference_values.py.
    #[test]
    fn markov_parameters_match_scipy() {
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let g = cl.augmented().markov_uff(10);
        let expected = [
            0.02110000000000145,
            0.0189814627900011,
            0.01929890947711741,
            0.01935850680329048,
            0.01944312305619152,
            0.01952305989659743,
            0.01960143993339388,
            0.01967793951393253,
            0.01975259693960748,
            0.01982541258613046,
        ];
        for (a, b) in g.iter().zip(expected) {
            assert_relative_eq!(*a, b, max_relative = 1e-10);
        }
        let zoh = ClosedLoop::new(
            dc_motor::table1_zoh(0.01).unwrap(),
            PidGains::paper_initial(),
        )
        .unwrap();
        let g = zoh.augmented().markov_uff(3);
        let expected = [
            4.0048978799944734e-08,
            2.6814730516781940e-07,
            6.9314460359763425e-07,
        ];
        // python-control's feedback() realisation of this badly scaled loop
        // loses about 1e-8 relative; g_1 = C B is also pinned exactly to c2d's B_d[2].
        for (a, b) in g.iter().zip(expected) {
            assert_relative_eq!(*a, b, max_relative = 1e-7);
        }
        assert_relative_eq!(g[0], 4.004897918684500e-08, max_relative = 1e-12);
    }

    #[test]
    fn unstable_loop_is_refused_with_its_radius() {
        let cl =
            ClosedLoop::new(dc_motor::printed_5_3(), PidGains::new(105.7, 43.1, -5.76)).unwrap();
        let err = cl.require_stable().unwrap_err();
        let Error::UnstableLoop { radius } = err else {
            panic!("wrong error {err:?}")
        };
        assert!(radius > 9.0 && radius < 10.0, "{radius}");
        assert!(err.to_string().starts_with(
            "the closed loop with these PID gains is unstable: largest pole |z| = 9.6"
        ));
    }

    #[test]
    fn diverging_run_is_truncated_without_nan() {
        let cl =
            ClosedLoop::new(dc_motor::printed_5_3(), PidGains::new(105.7, 43.1, -5.76)).unwrap();
        let y_d: Vec<f64> = (0..=2000).map(|t| (t as f64 * 0.01).sin()).collect();
        let rec = cl
            .simulate(&y_d, &vec![0.0; 2000], &Disturbances::none())
            .unwrap();
        let at = rec.diverged_at.expect("must diverge");
        assert_eq!(rec.len(), at);
        assert!(rec.y.iter().chain(&rec.u).all(|v| v.is_finite()));
    }

    #[test]
    fn noise_reaches_the_controller_but_not_the_true_output() {
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let y_d = vec![0.0; 11];
        let noise: Vec<f64> = (0..11).map(|t| if t == 0 { 1.0 } else { 0.0 }).collect();
        let dist = Disturbances {
            noise: Some(noise),
            ..Disturbances::none()
        };
        let rec = cl.simulate(&y_d, &[0.0; 10], &dist).unwrap();
        assert_eq!(rec.y[0], 0.0);
        assert_eq!(rec.y_measured[0], 1.0);
        assert_eq!(rec.e[0], -1.0);
        assert!(rec.y[2] != 0.0, "the controller reacted to the noise");
    }

    /// Limits that never bind change no bit of a trial, whatever the
    /// anti-windup; limits that bind clip the applied input only.
    #[test]
    fn limits_that_never_bind_change_nothing() {
        use crate::actuator::{Actuator, AntiWindup};
        let y_d = crate::reference::paper_known_task().sample(0.01).unwrap();
        let u_ff: Vec<f64> = (0..1000).map(|t| (t as f64 * 0.01).sin()).collect();
        let free = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let want = free.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
        for aw in [
            AntiWindup::None,
            AntiWindup::Clamping,
            AntiWindup::BackCalculation { tracking_time: 0.5 },
        ] {
            let wide = Actuator {
                u_min: -1e6,
                u_max: 1e6,
                rate_max: Some(1e9),
                anti_windup: aw,
            };
            let plant = dc_motor::printed_5_3().with_actuator(Some(wide)).unwrap();
            let cl = ClosedLoop::new(plant, PidGains::paper_initial()).unwrap();
            let rec = cl.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
            assert_eq!(rec, want, "{aw:?}");
            assert_eq!(rec.saturated_fraction(), 0.0);
        }
        let tight = Actuator::new(-1.0, 1.0).unwrap();
        let plant = dc_motor::printed_5_3().with_actuator(Some(tight)).unwrap();
        let cl = ClosedLoop::new(plant, PidGains::paper_initial()).unwrap();
        let rec = cl.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
        assert!(rec.u_applied.iter().all(|u| u.abs() <= 1.0));
        assert!(
            rec.saturated_fraction() > 0.1,
            "{}",
            rec.saturated_fraction()
        );
        assert!(rec.max_abs_u() > 1.0);
    }

    #[test]
    fn direct_feedthrough_is_refused() {
        let p = DiscreteSs::new(&[vec![0.5]], vec![1.0], vec![1.0], 0.3, 0.1).unwrap();
        let err = ClosedLoop::new(p, PidGains::paper_initial()).unwrap_err();
        assert_eq!(err, Error::NotStrictlyProper { d: 0.3 });
    }
}

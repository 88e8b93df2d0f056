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

use super::actuator::{Actuator, LimitedPid};
use super::model::{dot, eigenvalues, mat_vec, DiscreteSs};
use super::pid::{Pid, PidGains};
use super::record::{Disturbances, TrialRecord};
use crate::error::{check_finite, check_reference_len, Error, Result};
use faer::{c64, Mat};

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

/// A plant under PID feedback: the loop of Fig. 1, behind the drive's
/// limits when it has any.
///
/// The limits belong to the loop, not to the linear model: every simulated
/// trial applies them ([`crate::plant::actuator`]), while every linear
/// analysis (lifting, poles, margins) is of the loop inside its limits.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoop {
    plant: DiscreteSs,
    gains: PidGains,
    actuator: Option<Actuator>,
}

impl ClosedLoop {
    /// Closes the loop around a strictly proper plant, without limits.
    pub fn new(plant: DiscreteSs, gains: PidGains) -> Result<Self> {
        let gains = gains.check()?;
        if plant.d() != 0.0 {
            return Err(Error::NotStrictlyProper { d: plant.d() });
        }
        Ok(Self {
            plant,
            gains,
            actuator: None,
        })
    }

    /// The same loop behind a drive with these limits (`None`: unlimited).
    /// Errors as [`Actuator::check`] and [`Actuator::check_start`].
    pub fn with_actuator(mut self, actuator: Option<Actuator>) -> Result<Self> {
        if let Some(a) = actuator {
            a.check()?.check_start(self.ts())?;
        }
        self.actuator = actuator;
        Ok(self)
    }

    /// The drive's limits, if any.
    pub fn actuator(&self) -> Option<&Actuator> {
        self.actuator.as_ref()
    }

    /// The same loop without limits: what the linear analysis sees.
    pub fn linear(&self) -> Self {
        Self {
            actuator: None,
            ..self.clone()
        }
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

    /// The same plant and limits with other PID gains.
    pub fn with_gains(&self, gains: PidGains) -> Result<Self> {
        Ok(Self {
            gains: gains.check()?,
            ..self.clone()
        })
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

    /// The relative degree of `loop_` over a trial of `n` samples: the index
    /// `r` of its first Markov parameter that is not exactly zero (structural
    /// zeros of a delay or of a discrete transfer function are exact in floating
    /// point). Errors when all of `g_1..g_n` are zero.
    pub fn relative_degree(&self, n: usize) -> Result<usize> {
        let aug = self.augmented();
        // Look in blocks so a long trial with r = 1 costs one block.
        let mut seen = 0;
        let mut x = aug.b_ff.clone();
        let mut next = vec![0.0; x.len()];
        while seen < n {
            let g: f64 = aug.c.iter().zip(&x).map(|(a, b)| a * b).sum();
            if !g.is_finite() {
                return Err(Error::NonFinite {
                    what: "Markov parameters of G_d",
                    index: seen,
                    value: g,
                });
            }
            seen += 1;
            if g != 0.0 {
                return Ok(seen);
            }
            for (i, ni) in next.iter_mut().enumerate() {
                *ni = (0..x.len()).map(|j| aug.a[(i, j)] * x[j]).sum();
            }
            std::mem::swap(&mut x, &mut next);
        }
        Err(Error::NoResponse { samples: n })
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
    /// of (2.10)) or the `N + 1` of a [`TrialRecord`] (its `u_ff(N)` is
    /// recorded and moves nothing within the trial, so a record's `u_ff` run
    /// again gives the same record); disturbances, when given, have `N + 1`. The run stops, and
    /// [`TrialRecord::diverged_at`] is set, at the first sample whose output
    /// is not finite or exceeds `1e6 * max(1, max |y_d|)` in magnitude: the
    /// record then holds only the samples before it, so it never contains NaN.
    pub fn simulate(&self, y_d: &[f64], u_ff: &[f64], dist: &Disturbances) -> Result<TrialRecord> {
        check_reference_len(y_d)?;
        let n = y_d.len() - 1;
        check_finite("reference y_d", y_d)?;
        // N values, or the N + 1 of a record (u_ff(N) is recorded, it moves
        // nothing within the trial).
        crate::error::feedforward_window(super::FEEDFORWARD, u_ff, n)?;
        check_finite("feedforward u_ff", u_ff)?;
        dist.check(n + 1)?;
        let bound = divergence_bound(y_d);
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
            .actuator
            .map(|a| LimitedPid::new(self.gains, self.ts(), a));
        let at = |s: &Option<Vec<f64>>, t: usize| s.as_ref().map_or(0.0, |v| v[t]);
        for t in 0..=n {
            let y = dot(c, &x) + at(&dist.output, t);
            let y_meas = y + at(&dist.noise, t);
            let e = y_d[t] - y_meas;
            let uff = u_ff[t.min(u_ff.len() - 1)];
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

/// The output beyond which a run tracking `y_d` has diverged:
/// `10^6 max(1, max |y_d|)`. A simulation stops there
/// ([`TrialRecord::diverged_at`](super::TrialRecord)), and a logged trial
/// beyond it is not learned from (the rig's `learn`).
pub fn divergence_bound(y_d: &[f64]) -> f64 {
    1e6 * y_d.iter().fold(1.0f64, |m, v| m.max(v.abs()))
}

#[cfg(test)]
#[allow(clippy::excessive_precision)] // reference values pasted as printed
mod tests {
    use super::*;
    use crate::plant::dc_motor;
    use approx::assert_relative_eq;

    /// A record rebuilt from a simulated trial's output is that trial.
    #[test]
    fn from_measured_rebuilds_a_simulated_trial() {
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let y_d = crate::plant::reference::paper_known_task()
            .sample(0.01)
            .unwrap();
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
        use crate::plant::{Actuator, AntiWindup};
        let y_d = crate::plant::reference::paper_known_task()
            .sample(0.01)
            .unwrap();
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
            let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())
                .unwrap()
                .with_actuator(Some(wide))
                .unwrap();
            let rec = cl.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
            assert_eq!(rec, want, "{aw:?}");
            assert_eq!(rec.saturated_fraction(), 0.0);
        }
        let tight = Actuator::new(-1.0, 1.0).unwrap();
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())
            .unwrap()
            .with_actuator(Some(tight))
            .unwrap();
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

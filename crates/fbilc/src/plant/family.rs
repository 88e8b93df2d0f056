//! The PIDs a learned controller is fitted over (Algorithm 2, generalised).
//!
//! Algorithm 2 fits `theta = [Kp, Ki, Kd]` by least squares (3.16) because
//! the paper's PID (2.5) is linear in its gains. A filtered PID with a fixed
//! derivative filter `tf` is linear in its gains too: in parallel form
//! `C_theta = kp B_1 + ki B_2 + kd B_3` with the basis controllers
//! `B_1 = 1`, `B_2 = 1 / s`, `B_3 = s / (tf s + 1)`, and each of the three
//! discretisations (ZOH, Tustin, backward Euler) is linear in the system, so
//! the discrete controller is `sum theta_i B_i,d` with the `B_i,d` discretised
//! the same way. The regressor of (3.12) becomes the responses of the
//! `B_i,d` to the logged error from rest, and for (2.5) they are (3.12)
//! itself (`e(j)`, `Ts sum e`, `(e(j) - e(j-1)) / Ts`).
//!
//! Every form is in the family: the standard form `kp (1 + 1/(Ti s) +
//! Td s/(tf s + 1))` is the parallel one with `ki = kp / Ti`, `kd = kp Td`,
//! and the series form `kp (1 + 1/(Ti s)) (Td s + 1)/(tf s + 1)` the parallel
//! one with `ki = kp / Ti`, `kp' = kp (Ti + Td - tf) / Ti`,
//! `kd' = kp Td - tf kp'` (the same numerator over `s (tf s + 1)`). Learned
//! gains are therefore parallel gains with the loop's own `tf` and
//! discretisation ([`PidFamily::gains_of`] converts the initial controller).

use super::controller::{Controller, ControllerKind, Domain, FilteredPid, PidForm};
use super::model::DiscreteSs;
use super::pid::PidGains;
use crate::error::Result;
use faer::{c64, Mat};

/// A family of controllers linear in `theta = [kp, ki, kd]`.
#[derive(Debug, Clone, PartialEq)]
pub enum PidFamily {
    /// The paper's PID (2.5).
    Paper,
    /// A filtered PID in parallel form with a fixed `tf` and discretisation.
    Filtered(Box<FilteredFamily>),
}

/// The filtered PIDs with one `tf`, domain and sample time.
#[derive(Debug, Clone, PartialEq)]
pub struct FilteredFamily {
    tf: f64,
    domain: Domain,
    ts: f64,
    /// `B_1`, `B_2`, `B_3` discretised at `ts`.
    basis: [DiscreteSs; 3],
}

impl PidFamily {
    /// The family of `controller` at `ts`: the paper's PID, a filtered PID
    /// (any form), or `None` for any other controller.
    pub fn of(controller: &Controller, ts: f64) -> Result<Option<Self>> {
        match (controller, controller.kind()) {
            (Controller::Pid(_), _) => Ok(Some(Self::Paper)),
            (_, Some(ControllerKind::PidFiltered(p))) => {
                let domain = controller.domain().expect("an LTI controller has a domain");
                let unit = |kp, ki, kd| {
                    Controller::pid_filtered(
                        FilteredPid {
                            kp,
                            ki,
                            kd,
                            tf: p.tf,
                            form: PidForm::Parallel,
                        },
                        domain,
                        ts,
                    )?
                    .discrete(ts)
                };
                Ok(Some(Self::Filtered(Box::new(FilteredFamily {
                    tf: p.tf,
                    domain,
                    ts,
                    basis: [
                        unit(1.0, 0.0, 0.0)?,
                        unit(0.0, 1.0, 0.0)?,
                        unit(0.0, 0.0, 1.0)?,
                    ],
                }))))
            }
            _ => Ok(None),
        }
    }

    /// The controller with parallel gains `g` (for the paper, (2.5) itself).
    pub fn controller(&self, g: PidGains) -> Result<Controller> {
        match self {
            Self::Paper => Ok(Controller::Pid(g.check()?)),
            Self::Filtered(f) => Controller::pid_filtered(
                FilteredPid {
                    kp: g.kp,
                    ki: g.ki,
                    kd: g.kd,
                    tf: f.tf,
                    form: PidForm::Parallel,
                },
                f.domain,
                f.ts,
            ),
        }
    }

    /// `theta` of `controller` when it is in this family's kind: the paper
    /// PID's gains, or a filtered PID's parallel gains (see the module docs).
    pub fn gains_of(controller: &Controller) -> Option<PidGains> {
        if let Some(g) = controller.pid_gains() {
            return Some(g);
        }
        let Some(ControllerKind::PidFiltered(p)) = controller.kind() else {
            return None;
        };
        Some(parallel_gains(*p))
    }

    /// The information matrix: rows `j = 1..N` of the three basis
    /// controllers' responses to `e(0..N)` from rest; (3.15) for the paper.
    pub fn regressors(&self, e: &[f64], ts: f64) -> Mat<f64> {
        match self {
            Self::Paper => information_matrix(e, ts),
            Self::Filtered(f) => {
                let cols: Vec<Vec<f64>> = f.basis.iter().map(|b| b.forced_response(e)).collect();
                Mat::from_fn(e.len().saturating_sub(1), 3, |r, c| cols[c][r + 1])
            }
        }
    }

    /// The basis responses `(B_1, B_2, B_3)` at `omega` rad/s, so that
    /// `C_theta = kp B_1 + ki B_2 + kd B_3`.
    pub fn basis_response(&self, omega: f64, ts: f64) -> [c64; 3] {
        let z = c64::new(0.0, omega * ts).exp();
        match self {
            Self::Paper => {
                let one = c64::new(1.0, 0.0);
                [one, z / (z - one) * ts, (z - one) / z / ts]
            }
            Self::Filtered(f) => f
                .basis
                .each_ref()
                .map(|b| crate::linalg::response(b.a(), b.b(), b.c(), b.d(), z)),
        }
    }

    /// `C_theta(e^{j omega Ts})`.
    pub fn response(&self, g: PidGains, omega: f64, ts: f64) -> c64 {
        match self {
            Self::Paper => super::freq::pid_response(g, ts, omega),
            Self::Filtered(_) => {
                let [b1, b2, b3] = self.basis_response(omega, ts);
                b1 * g.kp + b2 * g.ki + b3 * g.kd
            }
        }
    }

    /// How the gains are read, for reports: `pid (2.5)` or `pid_filtered
    /// (parallel, tf 0.02, tustin)`.
    pub fn describe(&self) -> String {
        match self {
            Self::Paper => "pid (2.5)".into(),
            Self::Filtered(f) => format!(
                "pid_filtered (parallel, tf {}, {})",
                f.tf,
                match f.domain {
                    Domain::Discrete => "discrete",
                    Domain::Continuous(d) => d.name(),
                }
            ),
        }
    }
}

/// The information matrix (3.15): rows `phi(j)^T` for `j = 1..N` from `e(0..N)`.
pub fn information_matrix(e: &[f64], ts: f64) -> Mat<f64> {
    let n = e.len().saturating_sub(1);
    let mut sums = Vec::with_capacity(e.len());
    let mut acc = 0.0;
    for v in e {
        acc += v;
        sums.push(acc);
    }
    Mat::from_fn(n, 3, |r, c| {
        let j = r + 1;
        match c {
            0 => e[j],
            1 => ts * sums[j],
            _ => (e[j] - e[j - 1]) / ts,
        }
    })
}

/// A filtered PID's parallel gains (see the module docs for the forms).
pub fn parallel_gains(p: FilteredPid) -> PidGains {
    match p.form {
        PidForm::Parallel => PidGains::new(p.kp, p.ki, p.kd),
        PidForm::Standard => PidGains::new(p.kp, p.kp / p.ki, p.kp * p.kd),
        PidForm::Series => {
            let (ti, td) = (p.ki, p.kd);
            let kp = p.kp * (ti + td - p.tf) / ti;
            PidGains::new(kp, p.kp / ti, p.kp * td - p.tf * kp)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::fit_pid_on;
    use crate::plant::{ClosedLoop, Discretisation};

    const TS: f64 = 0.01;

    fn error_signal() -> Vec<f64> {
        (0..600)
            .map(|t| {
                (t as f64 * 0.05).sin() + 0.3 * (t as f64 * 0.011).cos() + 0.1 * (t % 7) as f64
            })
            .collect()
    }

    fn domains() -> [Domain; 4] {
        [
            Domain::Continuous(Discretisation::Tustin),
            Domain::Continuous(Discretisation::Zoh),
            Domain::Continuous(Discretisation::BackwardEuler),
            Domain::Discrete,
        ]
    }

    fn forms() -> [FilteredPid; 3] {
        let p = |kp, ki, kd, form| FilteredPid {
            kp,
            ki,
            kd,
            tf: 0.03,
            form,
        };
        [
            p(1.5, 0.7, 0.2, PidForm::Parallel),
            p(2.0, 1.6, 0.05, PidForm::Standard),
            p(10.0, 1.0, 1.0, PidForm::Series),
        ]
    }

    /// Data produced by a filtered PID alone, in any form and
    /// discretisation, is fitted exactly: the fit's gains are the form's
    /// parallel gains, and the parallel controller with them is the same
    /// controller (the same response to the same error).
    #[test]
    fn a_filtered_pid_is_recovered_from_its_own_output_in_every_form() {
        let plant = crate::plant::dc_motor::printed_5_3();
        let e = error_signal();
        for domain in domains() {
            for p in forms() {
                let c = Controller::pid_filtered(p, domain, TS).unwrap();
                let u = c.discrete(TS).unwrap().forced_response(&e);
                let base = ClosedLoop::with_controller(plant.clone(), c.clone()).unwrap();
                let fit = fit_pid_on(&base, &u, &e).unwrap();
                let want = parallel_gains(p);
                let scale = 1.0 + want.to_array().iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for (a, b) in fit.gains.to_array().iter().zip(want.to_array()) {
                    assert!((a - b).abs() < 1e-9 * scale, "{domain:?} {p:?}: {fit:?}");
                }
                assert!(fit.relative_residual < 1e-10, "{domain:?} {p:?}: {fit:?}");
                let family = base.pid_family().unwrap().unwrap();
                let same = family.controller(want).unwrap();
                let v = same.discrete(TS).unwrap().forced_response(&e);
                let err = u
                    .iter()
                    .zip(&v)
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                assert!(
                    err < 1e-9 * (1.0 + crate::plant::rms(&u)),
                    "{domain:?} {p:?}: {err}"
                );
                // The basis on the unit circle is the controller's response.
                for w in [0.3, 7.0, 150.0] {
                    let (a, b) = (family.response(want, w, TS), c.response(w, TS));
                    assert!(
                        (a - b).norm() < 1e-9 * (1.0 + b.norm()),
                        "{domain:?} {p:?} {w}"
                    );
                }
            }
        }
    }

    /// The discrete parallel form with `tf = 0` is (2.5) exactly, so its
    /// regressor is the information matrix (3.15).
    #[test]
    fn the_discrete_unfiltered_family_has_the_papers_regressor() {
        let c = Controller::pid_filtered(
            FilteredPid {
                kp: 1.0,
                ki: 1.0,
                kd: 1.0,
                tf: 0.0,
                form: PidForm::Parallel,
            },
            Domain::Discrete,
            TS,
        )
        .unwrap();
        let family = PidFamily::of(&c, TS).unwrap().unwrap();
        let e = error_signal();
        let (a, b) = (family.regressors(&e, TS), information_matrix(&e, TS));
        assert_eq!((a.nrows(), a.ncols()), (b.nrows(), 3));
        for r in 0..a.nrows() {
            for k in 0..3 {
                let tol = 1e-12 * (1.0 + b[(r, k)].abs());
                assert!((a[(r, k)] - b[(r, k)]).abs() < tol, "row {r} col {k}");
            }
        }
    }

    /// `C(z)` of (2.5) from its state space equals [`PidGains::discrete_tf`].
    #[test]
    fn the_papers_pid_transfer_function_from_its_state_space() {
        let g = PidGains::new(1.5, 0.7, 0.02);
        let (num, den) = g.to_state_space(TS).unwrap().transfer_function().unwrap();
        let (b, _) = g.discrete_tf(TS);
        for (x, y) in num.iter().zip(b) {
            assert!((x - y).abs() < 1e-12 * (1.0 + y.abs()), "{num:?} vs {b:?}");
        }
        assert_eq!(den.len(), 3);
        assert!(
            (den[1] + 1.0).abs() < 1e-12 && den[2].abs() < 1e-12,
            "{den:?}"
        );
    }
}

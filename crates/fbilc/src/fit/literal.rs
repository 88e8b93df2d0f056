//! Algorithm 2: the least-squares "learning-based" PID (3.10)-(3.17).
//!
//! From the total input `u_kappa(t) = u_ff(t) + u_fb(t)` and the error
//! `e_kappa(t)` of the last learning trial, fit `theta = [Kp, Ki, Kd]` so that
//! a PID alone reproduces the input: minimise (3.16)
//! `V(theta) = sum_{j=1}^{N} (u_kappa(j) - phi(j)^T theta)^2` with the
//! information vector (3.12)
//! `phi(j) = [e(j), Ts sum_{tau=0}^{j} e(tau), (e(j) - e(j-1)) / Ts]`.
//!
//! The paper writes the solution as `(phi^T phi)^{-1} phi^T U` (3.17); it is
//! computed here by Householder QR (faer), which solves the same problem
//! without squaring the condition number. The fit is reported exactly as
//! computed, including when the loop it gives is unstable: it is not repaired.
//!
//! ## References
//! - L. Ljung, *System Identification: Theory for the User*, 2nd ed., Ch. 7
//!   (linear regression, least squares).
//! - G. H. Golub, C. F. Van Loan, *Matrix Computations*, 4th ed., Sec. 5.3
//!   (least squares by QR).

use crate::error::{check_finite, check_ts, Error, Result};
use crate::plant::DiscreteSs;
use crate::plant::PidGains;
use crate::plant::{ClosedLoop, PidFamily, TrialRecord};
use faer::linalg::solvers::SolveLstsq;
use faer::{c64, Mat};

/// The least-squares PID of (3.17).
#[derive(Debug, Clone, PartialEq)]
pub struct PidFit {
    /// `theta-hat = [Kp, Ki, Kd]`.
    pub gains: PidGains,
    /// `||U - phi theta-hat||_2`, the square root of `V(theta-hat)`.
    pub residual_norm: f64,
    /// `||U - phi theta-hat|| / ||U||`.
    pub relative_residual: f64,
    /// 2-norm condition number of `phi`.
    pub cond_phi: f64,
    /// Rows of `phi` (`N`).
    pub rows: usize,
}

pub use crate::plant::family::information_matrix;

/// Fits (3.17) to `u(0..N)` and `e(0..N)` sampled at `ts`.
///
/// Errors on mismatched lengths, fewer than 3 regression rows, non-finite
/// data, or a rank-deficient `phi` (condition number above `1e12`).
pub fn fit_pid(u: &[f64], e: &[f64], ts: f64) -> Result<PidFit> {
    check_fit_data(u, e, ts)?;
    fit_regression(&information_matrix(e, ts), u, ts)
}

/// Fits (3.17) over `base`'s PID family ([`ClosedLoop::pid_family`]): for
/// the paper's PID [`fit_pid`] itself; for a filtered PID its parallel gains
/// with `base`'s `tf`, the regressor the basis controllers' responses to `e`
/// ([`crate::plant::PidFamily::regressors`]). Errors as [`fit_pid`], and for
/// a loop without a PID family ([`crate::fit::FEEDFORWARD_ONLY`]).
pub fn fit_pid_on(base: &ClosedLoop, u: &[f64], e: &[f64]) -> Result<PidFit> {
    let family = super::constrained::require_family(base)?;
    if family == PidFamily::Paper {
        return fit_pid(u, e, base.ts());
    }
    check_fit_data(u, e, base.ts())?;
    fit_regression(&family.regressors(e, base.ts()), u, base.ts())
}

fn check_fit_data(u: &[f64], e: &[f64], ts: f64) -> Result<()> {
    if u.len() != e.len() {
        return Err(Error::DimensionMismatch {
            what: "input u vs error e",
            expected: e.len(),
            found: u.len(),
        });
    }
    if e.len() < 4 {
        return Err(Error::InvalidParameter {
            name: "fit data",
            reason: format!(
                "needs at least 4 samples (3 regression rows), got {}",
                e.len()
            ),
        });
    }
    check_ts(ts)?;
    check_finite("input u", u)?;
    check_finite("error e", e)
}

/// The least-squares fit of `u(1..N)` on the rows of `phi`.
fn fit_regression(phi: &Mat<f64>, u: &[f64], ts: f64) -> Result<PidFit> {
    for r in 0..phi.nrows() {
        for c in 0..3 {
            if !phi[(r, c)].is_finite() {
                return Err(Error::InvalidParameter {
                    name: "fit data",
                    reason: format!(
                        "the information matrix (3.15) overflows at row {} (the error is too large for Ts = {ts})",
                        r + 1
                    ),
                });
            }
        }
    }
    let sv = phi
        .singular_values()
        .map_err(|_| Error::Numerical("SVD of phi did not converge"))?;
    let cond = if sv[2] > 0.0 {
        sv[0] / sv[2]
    } else {
        f64::INFINITY
    };
    if cond.is_nan() || cond >= 1e12 {
        return Err(Error::RankDeficient { cond });
    }
    let target = Mat::from_fn(phi.nrows(), 1, |r, _| u[r + 1]);
    let theta = phi.qr().solve_lstsq(&target);
    let gains = PidGains::new(theta[(0, 0)], theta[(1, 0)], theta[(2, 0)]);
    let fitted = phi * &theta;
    let residual_norm = (0..phi.nrows())
        .map(|r| (target[(r, 0)] - fitted[(r, 0)]).powi(2))
        .sum::<f64>()
        .sqrt();
    let u_norm = (0..phi.nrows())
        .map(|r| target[(r, 0)].powi(2))
        .sum::<f64>()
        .sqrt();
    Ok(PidFit {
        gains,
        residual_norm,
        relative_residual: if u_norm > 0.0 {
            residual_norm / u_norm
        } else {
            0.0
        },
        cond_phi: cond,
        rows: phi.nrows(),
    })
}

/// A fitted PID together with the loop it closes around a plant.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedPid {
    /// The fit.
    pub fit: PidFit,
    /// Closed-loop poles with `C(theta-hat)`, decreasing modulus.
    pub poles: Vec<c64>,
    /// Their largest modulus.
    pub max_pole_radius: f64,
    /// `max_pole_radius < 1`.
    pub stable: bool,
}

/// Algorithm 2 on the last learning trial, analysed on `plant`: the fit of
/// the input the plant received (`u_applied`, equal to `u` without limits).
pub fn learned_pid_literal(plant: &DiscreteSs, last: &TrialRecord) -> Result<LearnedPid> {
    plant.check_same_ts(last.ts)?;
    let fit = fit_pid(&last.u_applied, &last.e, last.ts)?;
    analyse_fit(plant, fit)
}

/// Algorithm 2 on the last learning trial over `base`'s PID family
/// ([`fit_pid_on`]), analysed on `base`'s plant.
pub fn learned_pid_literal_on(base: &ClosedLoop, last: &TrialRecord) -> Result<LearnedPid> {
    base.plant().check_same_ts(last.ts)?;
    let fit = fit_pid_on(base, &last.u_applied, &last.e)?;
    analyse_fit_on(base, fit)
}

/// Closes the loop of `fit` around `plant` and reports its poles.
pub fn analyse_fit(plant: &DiscreteSs, fit: PidFit) -> Result<LearnedPid> {
    let cl = ClosedLoop::new(plant.clone(), fit.gains)?;
    analyse_fit_on(&cl, fit)
}

/// Closes `base`'s loop with the fitted gains (in its PID family,
/// [`ClosedLoop::with_gains`]) and reports its poles.
pub fn analyse_fit_on(base: &ClosedLoop, fit: PidFit) -> Result<LearnedPid> {
    let poles = base.with_gains(fit.gains)?.poles()?;
    let max_pole_radius = poles.first().map_or(0.0, |z| z.norm());
    Ok(LearnedPid {
        fit,
        poles,
        max_pole_radius,
        stable: max_pole_radius < 1.0,
    })
}

#[cfg(test)]
#[allow(clippy::excessive_precision)] // reference values pasted as printed
mod tests {
    use super::*;
    use crate::plant::Pid;
    use approx::assert_relative_eq;

    /// Data produced by a PID alone is fitted exactly.
    #[test]
    fn recovers_a_pid_from_its_own_output() {
        let g = PidGains::new(1.5, 0.7, 0.02);
        let ts = 0.01;
        let e: Vec<f64> = (0..500)
            .map(|t| (t as f64 * 0.05).sin() + 0.3 * (t as f64 * 0.011).cos())
            .collect();
        let mut pid = Pid::new(g, ts).unwrap();
        let u: Vec<f64> = e.iter().map(|&x| pid.step(x)).collect();
        let fit = fit_pid(&u, &e, ts).unwrap();
        assert_relative_eq!(fit.gains.kp, 1.5, epsilon = 1e-9);
        assert_relative_eq!(fit.gains.ki, 0.7, epsilon = 1e-9);
        assert_relative_eq!(fit.gains.kd, 0.02, epsilon = 1e-9);
        assert!(fit.residual_norm < 1e-9);
    }

    #[test]
    fn rank_deficient_data_is_an_error() {
        let e = vec![0.0; 100];
        let u = vec![1.0; 100];
        let err = fit_pid(&u, &e, 0.01).unwrap_err();
        assert_eq!(
            err,
            Error::RankDeficient {
                cond: f64::INFINITY
            }
        );
    }

    #[test]
    fn mismatched_lengths_are_an_error() {
        assert_eq!(
            fit_pid(&[0.0; 5], &[0.0; 6], 0.01).unwrap_err().to_string(),
            "input u vs error e: expected 6 entries, found 5"
        );
    }
}

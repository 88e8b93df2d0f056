//! Iterative feedback tuning (IFT) and its 2-DOF variant (DL-IFT).

use super::signals::*;
use super::TuningResult;
use crate::error::{Error, Result};
use crate::plant::PidGains;
use crate::plant::{rms, ClosedLoop, Disturbances};

/// 2-DOF parameters `[kp, ki, kd, f_v, f_a]`.
pub(super) type Rho = [f64; 5];

/// Numerators `n_i(q)` with `dC_r/drho_i = n_i / (1 - q)`, and the
/// numerator `N_r` of `C_r = N_r / (1 - q)`.
pub(super) fn cr_parts(rho: &Rho, ts: f64) -> ([Vec<f64>; 5], Vec<f64>) {
    let n: [Vec<f64>; 5] = [
        diff_pow(1),
        vec![ts],
        diff_pow(2).iter().map(|v| v / ts).collect(),
        diff_pow(2).iter().map(|v| v / ts).collect(),
        diff_pow(3).iter().map(|v| v / (ts * ts)).collect(),
    ];
    let nr = (0..5).fold(vec![0.0], |acc, i| {
        poly_add(&acc, &n[i].iter().map(|v| v * rho[i]).collect::<Vec<_>>())
    });
    (n, nr)
}

/// `F(rho_f) r` over `t = 0..N-1` (the feedforward of the 2-DOF loop).
pub(super) fn feedforward(rho: &Rho, ts: f64, r: &[f64]) -> Vec<f64> {
    let num = poly_add(
        &diff_pow(1)
            .iter()
            .map(|v| v * rho[3] / ts)
            .collect::<Vec<_>>(),
        &diff_pow(2)
            .iter()
            .map(|v| v * rho[4] / (ts * ts))
            .collect::<Vec<_>>(),
    );
    let mut f = filter(&num, &[1.0], r);
    f.pop();
    f
}

/// DL-IFT's feedforward `f_v ∇ r / Ts + f_a ∇² r / Ts²` (`ff = [f_v, f_a]`,
/// [`TuningResult::feedforward`](super::TuningResult)) on a reference
/// `r(0..N)`: `u_ff(0..N−1)`.
pub fn dl_ift_feedforward(ff: [f64; 2], ts: f64, r: &[f64]) -> Vec<f64> {
    feedforward(&[0.0, 0.0, 0.0, ff[0], ff[1]], ts, r)
}

/// One run of the 2-DOF loop `u = F r + C (r - y)`: `(y, u)` over `t = 0..N`.
pub(super) fn experiment(base: &ClosedLoop, rho: &Rho, r: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    let cl = base.with_gains(PidGains::new(rho[0], rho[1], rho[2]))?;
    let rec = cl.simulate(r, &feedforward(rho, base.ts(), r), &Disturbances::none())?;
    if rec.diverged_at.is_some() {
        return Err(Error::Diverged {
            trial: 0,
            detail: "a tuning experiment left the output bound".into(),
        });
    }
    Ok((rec.y, rec.u))
}

pub(super) fn cost(y: &[f64], u: &[f64], y_d: &[f64], lambda: f64) -> f64 {
    let n = y.len() as f64;
    y.iter()
        .zip(y_d)
        .zip(u)
        .map(|((y, r), u)| (y - r).powi(2) + lambda * u * u)
        .sum::<f64>()
        / (2.0 * n)
}

/// What one IFT iteration measures.
#[derive(Debug, Clone, PartialEq)]
pub struct IftGradient {
    /// `J` at the current parameters (from the normal experiment).
    pub cost: f64,
    /// RMSE of the normal experiment.
    pub rmse: f64,
    /// `dJ/drho`.
    pub gradient: Vec<f64>,
    /// Gauss-Newton Hessian estimate.
    pub hessian: Vec<Vec<f64>>,
    /// Plant experiments used.
    pub experiments: usize,
}

pub(super) fn gradient_from(
    y1: &[f64],
    u1: &[f64],
    y_d: &[f64],
    lambda: f64,
    dy: &[Vec<f64>],
    du: &[Vec<f64>],
) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = y1.len() as f64;
    let p = dy.len();
    let g = (0..p)
        .map(|i| {
            (0..y1.len())
                .map(|t| (y1[t] - y_d[t]) * dy[i][t] + lambda * u1[t] * du[i][t])
                .sum::<f64>()
                / n
        })
        .collect();
    let h = (0..p)
        .map(|i| {
            (0..p)
                .map(|j| {
                    (0..y1.len())
                        .map(|t| dy[i][t] * dy[j][t] + lambda * du[i][t] * du[j][t])
                        .sum::<f64>()
                        / n
                })
                .collect()
        })
        .collect();
    (g, h)
}

/// `J`, RMSE, gradient and Hessian from the normal experiment `(y1, u1)`
/// and the output and input sensitivities `dy`, `du`.
pub(super) fn measured(
    y1: &[f64],
    u1: &[f64],
    y_d: &[f64],
    lambda: f64,
    dy: &[Vec<f64>],
    du: &[Vec<f64>],
    experiments: usize,
) -> IftGradient {
    let (gradient, hessian) = gradient_from(y1, u1, y_d, lambda, dy, du);
    let e: Vec<f64> = y_d.iter().zip(y1).map(|(r, y)| r - y).collect();
    IftGradient {
        cost: cost(y1, u1, y_d, lambda),
        rmse: rms(&e),
        gradient,
        hessian,
        experiments,
    }
}

/// The IFT estimate of `J`, `dJ/drho` and `R` for a PID, from two experiments.
pub fn ift_gradient(
    base: &ClosedLoop,
    gains: PidGains,
    y_d: &[f64],
    lambda: f64,
) -> Result<IftGradient> {
    let rho: Rho = [gains.kp, gains.ki, gains.kd, 0.0, 0.0];
    let ts = base.ts();
    let (n_i, nc) = cr_parts(&rho, ts);
    if max_zero_modulus(&nc)? >= 1.0 {
        return Err(Error::InvalidParameter {
            name: "IFT",
            reason: "a zero of C lies on or outside the unit circle: the C^-1 filter is unstable"
                .into(),
        });
    }
    let (y1, u1) = experiment(base, &rho, y_d)?;
    let r2: Vec<f64> = y_d.iter().zip(&y1).map(|(r, y)| r - y).collect();
    let (y2, u2) = experiment(base, &rho, &r2)?;
    let dy: Vec<Vec<f64>> = (0..3).map(|i| filter(&n_i[i], &nc, &y2)).collect();
    let du: Vec<Vec<f64>> = (0..3).map(|i| filter(&n_i[i], &nc, &u2)).collect();
    Ok(measured(&y1, &u1, y_d, lambda, &dy, &du, 2))
}

/// The same for the 2-DOF parameters `[kp, ki, kd, f_v, f_a]`, from three experiments.
pub(super) fn dl_ift_gradient(
    base: &ClosedLoop,
    rho: &Rho,
    y_d: &[f64],
    lambda: f64,
) -> Result<IftGradient> {
    let ts = base.ts();
    let (n_i, nr) = cr_parts(rho, ts);
    if max_zero_modulus(&nr)? >= 1.0 {
        return Err(Error::InvalidParameter {
            name: "DL-IFT",
            reason: "a zero of F + C lies on or outside the unit circle: the filter is unstable"
                .into(),
        });
    }
    let (y1, u1) = experiment(base, rho, y_d)?;
    let (y2, u2) = experiment(base, rho, &y1)?;
    let (y3, u3) = experiment(base, rho, y_d)?;
    let mut dy = Vec::with_capacity(5);
    let mut du = Vec::with_capacity(5);
    for (i, ni) in n_i.iter().enumerate() {
        // dC_y/drho is dC_r/drho for the PID parameters, 0 for the feedforward ones.
        let (sy, su): (Vec<f64>, Vec<f64>) = if i < 3 {
            (
                y3.iter().zip(&y2).map(|(a, b)| a - b).collect(),
                u3.iter().zip(&u2).map(|(a, b)| a - b).collect(),
            )
        } else {
            (y3.clone(), u3.clone())
        };
        dy.push(filter(ni, &nr, &sy));
        du.push(filter(ni, &nr, &su));
    }
    Ok(measured(&y1, &u1, y_d, lambda, &dy, &du, 3))
}

/// Settings of IFT and DL-IFT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IftSettings {
    /// Iterations.
    pub iterations: usize,
    /// Step size `gamma`.
    pub gamma: f64,
    /// Input weight `lambda` of the cost.
    pub lambda: f64,
}

pub(super) fn admissible(base: &ClosedLoop, rho: &Rho) -> bool {
    let ok_loop = base
        .with_gains(PidGains::new(rho[0], rho[1], rho[2]))
        .and_then(|cl| cl.max_pole_radius())
        .is_ok_and(|r| r < 1.0);
    let (_, nr) = cr_parts(rho, base.ts());
    ok_loop && max_zero_modulus(&nr).is_ok_and(|m| m < 1.0)
}

pub(super) fn tune(
    base: &ClosedLoop,
    initial: PidGains,
    y_d: &[f64],
    settings: &IftSettings,
    two_dof: bool,
) -> Result<TuningResult> {
    base.with_gains(initial)?.require_stable()?;
    let mut rho: Rho = [initial.kp, initial.ki, initial.kd, 0.0, 0.0];
    let p = if two_dof { 5 } else { 3 };
    let mut out = TuningResult {
        rmse: Vec::new(),
        cost: Vec::new(),
        experiments: Vec::new(),
        gains: initial,
        feedforward: two_dof.then_some([0.0, 0.0]),
    };
    let mut used = 0;
    for it in 0..=settings.iterations {
        let g = if two_dof {
            dl_ift_gradient(base, &rho, y_d, settings.lambda)?
        } else {
            ift_gradient(
                base,
                PidGains::new(rho[0], rho[1], rho[2]),
                y_d,
                settings.lambda,
            )?
        };
        used += g.experiments;
        out.rmse.push(g.rmse);
        out.cost.push(g.cost);
        out.experiments.push(used);
        if it == settings.iterations {
            break;
        }
        let step = solve_small(&g.hessian, &g.gradient)?;
        let mut gamma = settings.gamma;
        let mut accepted = false;
        for _ in 0..30 {
            let mut next = rho;
            for i in 0..p {
                next[i] -= gamma * step[i];
            }
            if admissible(base, &next) {
                rho = next;
                accepted = true;
                break;
            }
            gamma *= 0.5;
        }
        if !accepted {
            break;
        }
    }
    out.gains = PidGains::new(rho[0], rho[1], rho[2]);
    if two_dof {
        out.feedforward = Some([rho[3], rho[4]]);
    }
    Ok(out)
}

/// The most IFT iterations a run accepts (each is two or three experiments).
pub const MAX_IFT_ITERATIONS: usize = 100_000;

impl IftSettings {
    /// Checks the settings: `gamma` finite and `> 0`, `lambda` finite and
    /// `>= 0`, `iterations <= MAX_IFT_ITERATIONS`.
    pub fn check(self) -> Result<Self> {
        if !(self.gamma.is_finite() && self.gamma > 0.0) {
            return Err(Error::InvalidParameter {
                name: "gamma",
                reason: format!("must be finite and > 0, got {}", self.gamma),
            });
        }
        if !(self.lambda.is_finite() && self.lambda >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "lambda",
                reason: format!("must be finite and >= 0, got {}", self.lambda),
            });
        }
        crate::error::check_count(
            "iterations",
            self.iterations,
            MAX_IFT_ITERATIONS,
            "each iteration runs two or three plant experiments",
        )?;
        Ok(self)
    }
}

/// Iterative feedback tuning of the PID of `base` on the reference `y_d`:
/// every experiment runs `base` (its plant and drive) with the current gains.
pub fn run_ift(base: &ClosedLoop, y_d: &[f64], settings: &IftSettings) -> Result<TuningResult> {
    let settings = settings.check()?;
    tune(base, base.require_pid("IFT")?, y_d, &settings, false)
}

/// 2-DOF IFT ("DL-IFT") of the PID of `base` and the feedforward together.
pub fn run_dl_ift(base: &ClosedLoop, y_d: &[f64], settings: &IftSettings) -> Result<TuningResult> {
    let settings = settings.check()?;
    tune(base, base.require_pid("DL-IFT")?, y_d, &settings, true)
}

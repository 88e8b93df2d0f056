//! Baselines of Section 5.3, reconstructed from the standard literature (the
//! paper's references [28], [29] are not reproduced in its text):
//!
//! - [`ultimate_gain`], [`zn_gains`]: Ziegler-Nichols from the ultimate gain
//!   of the discrete loop. `Ku` by bisection on a pure P gain until the
//!   closed-loop spectral radius reaches 1; `Tu = 2 pi Ts / |arg z_c|` from
//!   the critical pole; the classic table (P: `0.5 Ku`; PI: `0.45 Ku`,
//!   `Ti = Tu / 1.2`; PID: `0.6 Ku`, `Ti = Tu / 2`, `Td = Tu / 8`, i.e.
//!   `Ki = 1.2 Ku / Tu`, `Kd = 0.075 Ku Tu` in the parametrisation (2.2)).
//!   A critical pole at `z = -1` (`Tu = 2 Ts`) makes the rule meaningless and
//!   is an error, as is a plant with no finite ultimate gain.
//! - [`run_ift`]: iterative feedback tuning (Hjalmarsson, Gevers, Gunnarsson,
//!   Lequin 1998) of the PID from experiments only: cost
//!   `J = 1/(2N) sum (y - y_d)^2 + lambda u^2` over `t = 0..N`, a normal
//!   experiment and a gradient experiment (reference `y_d - y_1`) per
//!   iteration, gradient and Gauss-Newton Hessian through the filters
//!   `C^{-1} dC/drho`, and `rho <- rho - gamma R^{-1} g`. Guards: the zeros of
//!   `C` must lie inside the unit circle (the `C^{-1}` filter must be stable),
//!   and `gamma` is halved (up to 30 times) while an update would make the loop
//!   unstable or move a zero of `C` outside.
//! - [`run_dl_ift`]: "DL-IFT" read as 2-DOF IFT: `u = F r + C (r - y)` with the
//!   PID `C(rho_c)` and a velocity/acceleration feedforward
//!   `F(rho_f) = f_v (1 - z^-1)/Ts + f_a (1 - z^-1)^2/Ts^2`, updated together
//!   in one Gauss-Newton step from three experiments per iteration (normal;
//!   gradient with reference `y_1`; repeat of normal, which only matters with
//!   noise). With `C_r = F + C`, `C_y = C`:
//!   `dy/drho = C_r^{-1} (dC_r/drho y_3 - dC_y/drho y_2)`, likewise for `u`.
//!   A cascade (speed/position) reading would need the motor speed, which the
//!   paper's plant does not measure; it is not implemented.
//! - [`run_pid_ilc`]: norm-optimal PID-type ILC in the parameter-optimal style
//!   of Owens and Feng: `u_{k+1} = u_k + E_k theta_{k+1}` with
//!   `E_k = [e_k(t+1), Ts sum_{j<=t+1} e_k(j), (e_k(t+1) - e_k(t))/Ts]`
//!   (the one-step shift of (2.4), PID scaling of (3.12)), and
//!   `theta = [E^T (G^T Q G + R) E]^{-1} E^T G^T Q e_k` (`R` on the input
//!   change, the paper's setting `Q = 0.1 I, R = I`), or with a 3 x 3 `R` on
//!   theta: `theta = [E^T G^T Q G E + R_theta]^{-1} E^T G^T Q e_k`.
//!
//! ## References
//! - J. G. Ziegler, N. B. Nichols, "Optimum settings for automatic
//!   controllers", Trans. ASME 64, 1942; K. J. Åström, T. Hägglund, *PID
//!   Controllers*, 2nd ed., ISA 1995, Sec. 4.3.
//! - H. Hjalmarsson, M. Gevers, S. Gunnarsson, O. Lequin, "Iterative feedback
//!   tuning: theory and applications", IEEE Control Systems Magazine 18(4), 1998.
//! - D. H. Owens, K. Feng, "Parameter optimization in iterative learning
//!   control", Int. J. Control 76(11), 2003.

use crate::closed_loop::{rms, ClosedLoop, Disturbances};
use crate::error::{Error, Result};
use crate::lifted::LiftedSystem;
use crate::model::DiscreteSs;
use crate::pid::PidGains;
use faer::linalg::solvers::Solve;
use faer::{c64, Mat};

/// The ultimate gain and period of a discrete plant under P control.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UltimateGain {
    /// `Ku`.
    pub ku: f64,
    /// `Tu`, seconds.
    pub tu: f64,
    /// The critical pole at `Ku`.
    pub critical_pole: c64,
}

fn p_radius(plant: &DiscreteSs, k: f64) -> Result<(f64, c64)> {
    let (a, b, c) = (plant.a(), plant.b(), plant.c());
    let n = plant.order();
    let acl = Mat::from_fn(n, n, |i, j| a[(i, j)] - k * b[i] * c[j]);
    let ev = crate::model::eigenvalues(&acl)?;
    Ok((ev[0].norm(), ev[0]))
}

/// `Ku` by bisection on a P gain, `Tu` from the critical pole.
pub fn ultimate_gain(plant: &DiscreteSs) -> Result<UltimateGain> {
    if plant.d() != 0.0 {
        return Err(Error::NotStrictlyProper { d: plant.d() });
    }
    let unstable = |k: f64| p_radius(plant, k).map(|(r, _)| r >= 1.0);
    let mut hi = 1e-9;
    while !unstable(hi)? {
        hi *= 2.0;
        if hi > 1e15 {
            return Err(Error::InvalidParameter {
                name: "Ziegler-Nichols",
                reason: "the P loop is stable for every gain tried (up to 1e15): no ultimate gain"
                    .into(),
            });
        }
    }
    let mut lo = hi;
    let mut found = false;
    for _ in 0..200 {
        lo *= 0.5;
        if !unstable(lo)? {
            found = true;
            break;
        }
    }
    if !found {
        return Err(Error::InvalidParameter {
            name: "Ziegler-Nichols",
            reason: "no positive P gain stabilises the plant".into(),
        });
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if unstable(mid)? {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let (_, z) = p_radius(plant, hi)?;
    let angle = z.im.atan2(z.re).abs();
    let ts = plant.ts();
    if angle < 1e-6 {
        return Err(Error::InvalidParameter {
            name: "Ziegler-Nichols",
            reason: format!(
                "the critical pole is real at z = {:.6}: no oscillation, Tu is undefined",
                z.re
            ),
        });
    }
    if (std::f64::consts::PI - angle) < 1e-6 {
        return Err(Error::InvalidParameter {
            name: "Ziegler-Nichols",
            reason: format!(
                "the critical pole sits at z = -1 (Ku = {hi:.6}, Tu = 2 Ts): the sampled loop oscillates at the Nyquist frequency and the rule is meaningless"
            ),
        });
    }
    Ok(UltimateGain {
        ku: hi,
        tu: 2.0 * std::f64::consts::PI * ts / angle,
        critical_pole: z,
    })
}

/// Rows of the classic Ziegler-Nichols table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ZnRule {
    /// `Kp = 0.5 Ku`.
    P,
    /// `Kp = 0.45 Ku`, `Ti = Tu / 1.2`.
    Pi,
    /// `Kp = 0.6 Ku`, `Ti = Tu / 2`, `Td = Tu / 8`.
    Pid,
}

/// Gains from the table, in the parametrisation (2.2) (`Ki = Kp / Ti`, `Kd = Kp Td`).
pub fn zn_gains(u: &UltimateGain, rule: ZnRule) -> PidGains {
    match rule {
        ZnRule::P => PidGains::new(0.5 * u.ku, 0.0, 0.0),
        ZnRule::Pi => PidGains::new(0.45 * u.ku, 0.54 * u.ku / u.tu, 0.0),
        ZnRule::Pid => PidGains::new(0.6 * u.ku, 1.2 * u.ku / u.tu, 0.075 * u.ku * u.tu),
    }
}

/// `y = (num / den)(q) x` with `q = z^-1`, zero initial conditions.
fn filter(num: &[f64], den: &[f64], x: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; x.len()];
    for t in 0..x.len() {
        let mut acc = 0.0;
        for (k, b) in num.iter().enumerate() {
            if t >= k {
                acc += b * x[t - k];
            }
        }
        for (k, a) in den.iter().enumerate().skip(1) {
            if t >= k {
                acc -= a * y[t - k];
            }
        }
        y[t] = acc / den[0];
    }
    y
}

fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut c = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            c[i + j] += x * y;
        }
    }
    c
}

fn poly_add(a: &[f64], b: &[f64]) -> Vec<f64> {
    (0..a.len().max(b.len()))
        .map(|i| a.get(i).copied().unwrap_or(0.0) + b.get(i).copied().unwrap_or(0.0))
        .collect()
}

/// Largest modulus of the zeros in `z` of `p(q) = p0 + p1 q + ...`, `q = 1/z`
/// (roots of `p0 z^m + p1 z^{m-1} + ...`, from the companion matrix).
fn max_zero_modulus(p: &[f64]) -> Result<f64> {
    let mut p = p.to_vec();
    while p.len() > 1 && p[p.len() - 1] == 0.0 {
        p.pop();
    }
    let m = p.len() - 1;
    if m == 0 {
        return Ok(0.0);
    }
    if p[0] == 0.0 {
        return Ok(f64::INFINITY);
    }
    let comp = Mat::from_fn(m, m, |i, j| {
        if i == 0 {
            -p[j + 1] / p[0]
        } else if i == j + 1 {
            1.0
        } else {
            0.0
        }
    });
    Ok(crate::model::eigenvalues(&comp)?[0].norm())
}

/// `(1 - q)^k`.
fn diff_pow(k: usize) -> Vec<f64> {
    (0..k).fold(vec![1.0], |acc, _| poly_mul(&acc, &[1.0, -1.0]))
}

/// 2-DOF parameters `[kp, ki, kd, f_v, f_a]`.
type Rho = [f64; 5];

/// Numerators `n_i(q)` with `dC_r/drho_i = n_i / (1 - q)`, and the
/// numerator `N_r` of `C_r = N_r / (1 - q)`.
fn cr_parts(rho: &Rho, ts: f64) -> ([Vec<f64>; 5], Vec<f64>) {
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
fn feedforward(rho: &Rho, ts: f64, r: &[f64]) -> Vec<f64> {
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

/// One run of the 2-DOF loop `u = F r + C (r - y)`: `(y, u)` over `t = 0..N`.
fn experiment(plant: &DiscreteSs, rho: &Rho, r: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    let cl = ClosedLoop::new(plant.clone(), PidGains::new(rho[0], rho[1], rho[2]))?;
    let rec = cl.simulate(r, &feedforward(rho, plant.ts(), r), &Disturbances::none())?;
    if rec.diverged_at.is_some() {
        return Err(Error::Diverged {
            trial: 0,
            detail: "a tuning experiment left the output bound".into(),
        });
    }
    Ok((rec.y, rec.u))
}

fn cost(y: &[f64], u: &[f64], y_d: &[f64], lambda: f64) -> f64 {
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

fn gradient_from(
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
fn measured(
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
    plant: &DiscreteSs,
    gains: PidGains,
    y_d: &[f64],
    lambda: f64,
) -> Result<IftGradient> {
    let rho: Rho = [gains.kp, gains.ki, gains.kd, 0.0, 0.0];
    let ts = plant.ts();
    let (n_i, nc) = cr_parts(&rho, ts);
    if max_zero_modulus(&nc)? >= 1.0 {
        return Err(Error::InvalidParameter {
            name: "IFT",
            reason: "a zero of C lies on or outside the unit circle: the C^-1 filter is unstable"
                .into(),
        });
    }
    let (y1, u1) = experiment(plant, &rho, y_d)?;
    let r2: Vec<f64> = y_d.iter().zip(&y1).map(|(r, y)| r - y).collect();
    let (y2, u2) = experiment(plant, &rho, &r2)?;
    let dy: Vec<Vec<f64>> = (0..3).map(|i| filter(&n_i[i], &nc, &y2)).collect();
    let du: Vec<Vec<f64>> = (0..3).map(|i| filter(&n_i[i], &nc, &u2)).collect();
    Ok(measured(&y1, &u1, y_d, lambda, &dy, &du, 2))
}

/// The same for the 2-DOF parameters `[kp, ki, kd, f_v, f_a]`, from three experiments.
fn dl_ift_gradient(plant: &DiscreteSs, rho: &Rho, y_d: &[f64], lambda: f64) -> Result<IftGradient> {
    let ts = plant.ts();
    let (n_i, nr) = cr_parts(rho, ts);
    if max_zero_modulus(&nr)? >= 1.0 {
        return Err(Error::InvalidParameter {
            name: "DL-IFT",
            reason: "a zero of F + C lies on or outside the unit circle: the filter is unstable"
                .into(),
        });
    }
    let (y1, u1) = experiment(plant, rho, y_d)?;
    let (y2, u2) = experiment(plant, rho, &y1)?;
    let (y3, u3) = experiment(plant, rho, y_d)?;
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

/// The course of a tuning method, one entry per iteration (0 = initial).
#[derive(Debug, Clone, PartialEq)]
pub struct TuningResult {
    /// RMSE of the normal experiment per iteration.
    pub rmse: Vec<f64>,
    /// Cost `J` per iteration.
    pub cost: Vec<f64>,
    /// Cumulative plant experiments when each RMSE was measured.
    pub experiments: Vec<usize>,
    /// Final PID.
    pub gains: PidGains,
    /// Final feedforward `[f_v, f_a]` (DL-IFT only).
    pub feedforward: Option<[f64; 2]>,
}

fn solve_small(h: &[Vec<f64>], g: &[f64]) -> Result<Vec<f64>> {
    let p = g.len();
    let m = Mat::from_fn(p, p, |i, j| h[i][j]);
    let b = Mat::from_fn(p, 1, |i, _| g[i]);
    let x = m.partial_piv_lu().solve(&b);
    let x: Vec<f64> = (0..p).map(|i| x[(i, 0)]).collect();
    if x.iter().all(|v| v.is_finite()) {
        Ok(x)
    } else {
        Err(Error::Numerical(
            "the Gauss-Newton system of IFT is singular",
        ))
    }
}

fn admissible(plant: &DiscreteSs, rho: &Rho) -> bool {
    let ok_loop = ClosedLoop::new(plant.clone(), PidGains::new(rho[0], rho[1], rho[2]))
        .and_then(|cl| cl.max_pole_radius())
        .is_ok_and(|r| r < 1.0);
    let (_, nr) = cr_parts(rho, plant.ts());
    ok_loop && max_zero_modulus(&nr).is_ok_and(|m| m < 1.0)
}

fn tune(
    plant: &DiscreteSs,
    initial: PidGains,
    y_d: &[f64],
    settings: &IftSettings,
    two_dof: bool,
) -> Result<TuningResult> {
    ClosedLoop::new(plant.clone(), initial)?.require_stable()?;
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
            dl_ift_gradient(plant, &rho, y_d, settings.lambda)?
        } else {
            ift_gradient(
                plant,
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
            if admissible(plant, &next) {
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

/// Iterative feedback tuning of the PID on the reference `y_d`.
pub fn run_ift(
    plant: &DiscreteSs,
    initial: PidGains,
    y_d: &[f64],
    settings: &IftSettings,
) -> Result<TuningResult> {
    tune(plant, initial, y_d, settings, false)
}

/// 2-DOF IFT ("DL-IFT") of the PID and the feedforward together.
pub fn run_dl_ift(
    plant: &DiscreteSs,
    initial: PidGains,
    y_d: &[f64],
    settings: &IftSettings,
) -> Result<TuningResult> {
    tune(plant, initial, y_d, settings, true)
}

/// Settings of the PID-type ILC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidIlcSettings {
    /// `Q = q I`.
    pub q: f64,
    /// `R = r I` on the input change (used when `r_theta` is `None`).
    pub r: f64,
    /// The variant with `R_theta = diag(r_theta)` on the parameters.
    pub r_theta: Option<[f64; 3]>,
    /// Trials after trial 0.
    pub trials: usize,
}

/// Parameter-optimal PID-type ILC on top of the same loop.
pub fn run_pid_ilc(
    loop_: &ClosedLoop,
    y_d: &[f64],
    settings: &PidIlcSettings,
) -> Result<TuningResult> {
    loop_.require_stable()?;
    let lifted = LiftedSystem::from_loop(loop_, y_d)?;
    let n = lifted.n();
    let ts = loop_.ts();
    let mut u = vec![0.0; n];
    let mut out = TuningResult {
        rmse: Vec::new(),
        cost: Vec::new(),
        experiments: Vec::new(),
        gains: loop_.gains(),
        feedforward: None,
    };
    for k in 0..=settings.trials {
        let rec = loop_.simulate(y_d, &u, &Disturbances::none())?;
        if rec.diverged_at.is_some() {
            return Err(Error::Diverged {
                trial: k,
                detail: "PID-type ILC left the output bound".into(),
            });
        }
        let e = &rec.e;
        out.rmse.push(rec.rmse());
        out.cost
            .push(settings.q * rec.lifted_error().iter().map(|v| v * v).sum::<f64>());
        out.experiments.push(k + 1);
        if k == settings.trials {
            break;
        }
        let mut sum = 0.0;
        let cols: [Vec<f64>; 3] = [
            (0..n).map(|t| e[t + 1]).collect(),
            (0..n)
                .map(|t| {
                    sum += e[t + 1];
                    ts * sum
                })
                .collect(),
            (0..n).map(|t| (e[t + 1] - e[t]) / ts).collect(),
        ];
        let ge: Vec<Vec<f64>> = cols.iter().map(|c| lifted.apply(c)).collect();
        let el = rec.lifted_error();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let h: Vec<Vec<f64>> = (0..3)
            .map(|i| {
                (0..3)
                    .map(|j| {
                        let base = settings.q * dot(&ge[i], &ge[j]);
                        match settings.r_theta {
                            None => base + settings.r * dot(&cols[i], &cols[j]),
                            Some(rt) => base + if i == j { rt[i] } else { 0.0 },
                        }
                    })
                    .collect()
            })
            .collect();
        let b: Vec<f64> = (0..3).map(|i| settings.q * dot(&ge[i], el)).collect();
        let theta = solve_small(&h, &b)?;
        for t in 0..n {
            u[t] += theta[0] * cols[0][t] + theta[1] * cols[1][t] + theta[2] * cols[2][t];
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::dc_motor;
    use crate::reference;
    use approx::assert_relative_eq;

    /// Closed form: H(z) = 1 / (z (z - 0.5)) under P control has the
    /// characteristic polynomial z^2 - 0.5 z + K, complex roots of modulus
    /// sqrt(K): Ku = 1, critical poles 0.25 +- j sqrt(1 - 0.0625), Tu = 2 pi Ts / acos(0.25).
    #[test]
    fn ultimate_gain_of_a_textbook_plant() {
        let plant = DiscreteSs::new(
            &[vec![0.5, 0.0], vec![1.0, 0.0]],
            vec![1.0, 0.0],
            vec![0.0, 1.0],
            0.0,
            0.1,
        )
        .unwrap();
        let u = ultimate_gain(&plant).unwrap();
        assert_relative_eq!(u.ku, 1.0, max_relative = 1e-9);
        assert_relative_eq!(
            u.tu,
            2.0 * std::f64::consts::PI * 0.1 / 0.25f64.acos(),
            max_relative = 1e-6
        );
        let g = zn_gains(&u, ZnRule::Pid);
        assert_relative_eq!(g.kp, 0.6, max_relative = 1e-9);
        assert_relative_eq!(g.ki, 1.2 / u.tu, max_relative = 1e-9);
        assert_relative_eq!(g.kd, 0.075 * u.tu, max_relative = 1e-9);
    }

    #[test]
    fn nyquist_critical_pole_is_refused() {
        // H = 1 / (z + 0.5): the P loop pole -0.5 - K crosses -1 at K = 0.5.
        let plant = DiscreteSs::new(&[vec![-0.5]], vec![1.0], vec![1.0], 0.0, 0.1).unwrap();
        let err = ultimate_gain(&plant).unwrap_err().to_string();
        assert!(err.contains("the critical pole sits at z = -1"), "{err}");
    }

    fn central_difference(
        plant: &DiscreteSs,
        g: PidGains,
        y_d: &[f64],
        lambda: f64,
        i: usize,
    ) -> f64 {
        let mut a = g.to_array();
        let h = 1e-6 * a[i].abs().max(1e-3);
        a[i] += h;
        let (yp, up) = experiment(plant, &[a[0], a[1], a[2], 0.0, 0.0], y_d).unwrap();
        a[i] -= 2.0 * h;
        let (ym, um) = experiment(plant, &[a[0], a[1], a[2], 0.0, 0.0], y_d).unwrap();
        (cost(&yp, &up, y_d, lambda) - cost(&ym, &um, y_d, lambda)) / (2.0 * h)
    }

    /// In noise-free simulation the IFT gradient is exact: it equals a central
    /// finite difference of J to 1e-6 relative.
    #[test]
    fn ift_gradient_equals_finite_differences() {
        let plant = dc_motor::printed_5_3();
        let y_d = reference::paper_known_task().sample(0.01).unwrap();
        for lambda in [0.0, 1e-3] {
            let g = PidGains::paper_initial();
            let est = ift_gradient(&plant, g, &y_d, lambda).unwrap();
            for i in 0..3 {
                let fd = central_difference(&plant, g, &y_d, lambda, i);
                assert_relative_eq!(est.gradient[i], fd, max_relative = 1e-6);
            }
        }
    }

    #[test]
    fn pid_ilc_error_never_increases() {
        let plant = dc_motor::printed_5_3();
        let y_d = reference::paper_known_task().sample(0.01).unwrap();
        let cl = ClosedLoop::new(plant, PidGains::paper_initial()).unwrap();
        for r_theta in [None, Some([1.0, 1.0, 1.0])] {
            let s = PidIlcSettings {
                q: 0.1,
                r: 1.0,
                r_theta,
                trials: 10,
            };
            let res = run_pid_ilc(&cl, &y_d, &s).unwrap();
            for w in res.cost.windows(2) {
                assert!(w[1] <= w[0] * (1.0 + 1e-12), "{:?}", res.cost);
            }
            assert!(res.rmse[10] < res.rmse[0]);
        }
    }

    #[test]
    fn ift_lowers_the_cost_and_counts_experiments() {
        let plant = dc_motor::printed_5_3();
        let y_d = reference::paper_known_task().sample(0.01).unwrap();
        let s = IftSettings {
            iterations: 5,
            gamma: 1.0,
            lambda: 0.0,
        };
        let ift = run_ift(&plant, PidGains::paper_initial(), &y_d, &s).unwrap();
        assert_eq!(ift.experiments, vec![2, 4, 6, 8, 10, 12]);
        assert!(ift.cost[5] < ift.cost[0]);
        let dl = run_dl_ift(&plant, PidGains::paper_initial(), &y_d, &s).unwrap();
        assert_eq!(dl.experiments[1], 6);
        assert!(dl.cost[5] < dl.cost[0]);
    }

    #[test]
    fn every_baseline_refuses_an_unstable_start() {
        let plant = dc_motor::printed_5_3();
        let y_d = reference::paper_known_task().sample(0.01).unwrap();
        let bad = PidGains::new(-5.0, 0.0, 0.0);
        let s = IftSettings {
            iterations: 2,
            gamma: 1.0,
            lambda: 0.0,
        };
        for r in [
            run_ift(&plant, bad, &y_d, &s),
            run_dl_ift(&plant, bad, &y_d, &s),
        ] {
            assert!(matches!(r, Err(Error::UnstableLoop { .. })), "{r:?}");
        }
        let cl = ClosedLoop::new(plant, bad).unwrap();
        let r = run_pid_ilc(
            &cl,
            &y_d,
            &PidIlcSettings {
                q: 0.1,
                r: 1.0,
                r_theta: None,
                trials: 2,
            },
        );
        assert!(matches!(r, Err(Error::UnstableLoop { .. })), "{r:?}");
    }
}

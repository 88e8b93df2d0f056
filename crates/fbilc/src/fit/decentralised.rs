//! Algorithm 2 per axis (issue 28, item 7, first part): the literal
//! least-squares PID (3.17) of each axis `i` of a decentralised loop, fitted
//! to that axis's total input `u_i(0..N)` and error `e_i(0..N)` alone, and
//! the MIMO loop those PIDs close on the plant (its spectral radius: the
//! per-axis fits can each look fine and the coupled loop still be unstable).

use crate::error::{Error, Result};
use crate::fit::{fit_pid, PidFit};
use crate::ilc::mimo::analysis::{AxisMargins, PlantGrid};
use crate::ilc::mimo::{DecentralisedLoop, MimoTrial};
use crate::plant::freq::Margins;
use crate::plant::mimo::MimoSs;
use crate::plant::PidGains;
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use std::cell::RefCell;

/// The per-axis fits and the loop they close.
#[derive(Debug, Clone, PartialEq)]
pub struct DecentralisedFit {
    /// Axis by axis.
    pub axes: Vec<PidFit>,
    /// Largest closed-loop pole modulus of the plant under the fitted PIDs.
    pub max_pole_radius: f64,
}

/// Fits (3.17) on each axis of `trial` and closes the loop on `plant`
/// (discrete, sample time `ts`). Errors name the axis whose fit fails.
pub fn fit_decentralised(plant: &MimoSs, trial: &MimoTrial) -> Result<DecentralisedFit> {
    let ts = plant.ts().ok_or_else(|| Error::InvalidParameter {
        name: "plant",
        reason: "must be discrete: discretise it first (c2d_zoh)".into(),
    })?;
    let m = plant.inputs();
    let column = |s: &[Vec<f64>], i: usize| -> Vec<f64> { s.iter().map(|v| v[i]).collect() };
    let axes = (0..m)
        .map(|i| {
            fit_pid(&column(&trial.u, i), &column(&trial.e, i), ts).map_err(|e| {
                Error::InvalidParameter {
                    name: "decentralised fit",
                    reason: format!("axis {i}: {e}"),
                }
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let gains: Vec<_> = axes.iter().map(|f| f.gains).collect();
    let max_pole_radius = DecentralisedLoop::new(plant, &gains)?.max_pole_radius()?;
    Ok(DecentralisedFit {
        axes,
        max_pole_radius,
    })
}

/// What a deployed decentralised PID must keep (the SISO constrained fit's
/// defaults, [`crate::fit::constrained`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLimits {
    /// Largest closed-loop pole modulus of the MIMO loop.
    pub max_pole_radius: f64,
    /// Smallest loop-at-a-time gain margin of every axis (absolute).
    pub min_gain_margin: f64,
    /// Smallest loop-at-a-time phase margin of every axis, degrees.
    pub min_phase_margin_deg: f64,
}

impl Default for AxisLimits {
    fn default() -> Self {
        Self {
            max_pole_radius: 0.995,
            min_gain_margin: 2.0,
            min_phase_margin_deg: 30.0,
        }
    }
}

/// The learned PIDs that keep [`AxisLimits`] on the MIMO loop: the literal
/// per-axis fit when its loop keeps them; otherwise the minimiser of the
/// summed per-axis least-squares cost (3.16), `sum_i ||U_i - phi_i
/// theta_i||^2`, over the feasible set, found as the SISO constrained fit
/// does ([`crate::fit::constrained`]): Nelder-Mead on an extreme-barrier
/// objective over all `3 m` gains from feasible starts (the initial PIDs,
/// the last feasible point on the segment to the literal fit, the initial
/// PIDs scaled by 0.5 and 2), the best feasible point evaluated returned.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstrainedDecentralised {
    /// Axis by axis.
    pub gains: Vec<PidGains>,
    /// The summed least-squares cost at `gains` over its value at the
    /// literal fit (1: the literal fit itself).
    pub cost_ratio: f64,
    /// The MIMO loop's largest pole modulus.
    pub max_pole_radius: f64,
    /// Each axis's loop-at-a-time margins.
    pub margins: Vec<AxisMargins>,
    /// The limits kept (the requested ones, loosened where the initial
    /// loop misses them).
    pub limits: AxisLimits,
    /// Cost evaluations of the search (0: the literal fit was feasible).
    pub evaluations: usize,
}

/// `sum_i ||U_i - phi_i theta_i||^2` from each axis's normal equations.
struct AxisCosts {
    /// Per axis: `phi^T phi` (3 x 3, row-major), `phi^T U`, `U^T U`.
    normal: Vec<([f64; 9], [f64; 3], f64)>,
}

impl AxisCosts {
    fn new(plant_ts: f64, trial: &MimoTrial, m: usize) -> Self {
        let normal = (0..m)
            .map(|i| {
                let e: Vec<f64> = trial.e.iter().map(|v| v[i]).collect();
                let u: Vec<f64> = trial.u.iter().skip(1).map(|v| v[i]).collect();
                let phi = crate::fit::information_matrix(&e, plant_ts);
                let mut g = [0.0; 9];
                let mut b = [0.0; 3];
                for r in 0..phi.nrows() {
                    for a in 0..3 {
                        b[a] += phi[(r, a)] * u[r];
                        for c in 0..3 {
                            g[3 * a + c] += phi[(r, a)] * phi[(r, c)];
                        }
                    }
                }
                (g, b, u.iter().map(|v| v * v).sum())
            })
            .collect();
        Self { normal }
    }

    fn cost(&self, theta: &[f64]) -> f64 {
        self.normal
            .iter()
            .enumerate()
            .map(|(i, (g, b, uu))| {
                let t = &theta[3 * i..3 * i + 3];
                let quad: f64 = (0..3)
                    .map(|a| (0..3).map(|c| t[a] * g[3 * a + c] * t[c]).sum::<f64>())
                    .sum();
                uu - 2.0 * (0..3).map(|a| t[a] * b[a]).sum::<f64>() + quad
            })
            .sum()
    }
}

fn to_gains(theta: &[f64]) -> Vec<PidGains> {
    theta
        .chunks(3)
        .map(|c| PidGains::new(c[0], c[1], c[2]))
        .collect()
}

fn to_theta(gains: &[PidGains]) -> Vec<f64> {
    gains.iter().flat_map(|g| g.to_array()).collect()
}

/// How far `theta`'s loop is from keeping `limits` (0: it keeps them).
fn violation(plant: &MimoSs, grid: &PlantGrid, theta: &[f64], limits: &AxisLimits) -> f64 {
    let Ok(lp) = DecentralisedLoop::new(plant, &to_gains(theta)) else {
        return 1e6;
    };
    let rho = lp.max_pole_radius().unwrap_or(f64::INFINITY);
    let mut v = (rho - limits.max_pole_radius).max(0.0);
    if v == 0.0 {
        match lp.axis_crossovers(grid) {
            Ok(ms) => {
                for m in ms {
                    if let Some(g) = m.gain_margin {
                        v += (limits.min_gain_margin.ln() - g.ln().abs()).max(0.0);
                    }
                    if let Some(p) = m.phase_margin_deg {
                        v += ((limits.min_phase_margin_deg - p) / 180.0).max(0.0);
                    }
                }
            }
            Err(_) => v += 1.0,
        }
    }
    if v.is_finite() {
        v
    } else {
        1e6
    }
}

/// The best feasible point a search evaluated: its cost and gains.
type Best = Option<(f64, Vec<f64>)>;

struct MimoBarrier<'a> {
    plant: &'a MimoSs,
    grid: &'a PlantGrid,
    costs: &'a AxisCosts,
    limits: &'a AxisLimits,
    penalty: f64,
    best: &'a RefCell<Best>,
    evaluations: &'a RefCell<usize>,
}

impl CostFunction for MimoBarrier<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Self::Param) -> std::result::Result<f64, argmin::core::Error> {
        *self.evaluations.borrow_mut() += 1;
        if !p.iter().all(|v| v.is_finite()) {
            return Ok(self.penalty * 2.0);
        }
        let v = violation(self.plant, self.grid, p, self.limits);
        if v > 0.0 {
            return Ok(self.penalty * (1.0 + v.min(1e3)));
        }
        let c = self.costs.cost(p);
        let mut best = self.best.borrow_mut();
        if best.as_ref().is_none_or(|(bv, _)| c < *bv) {
            *best = Some((c, p.clone()));
        }
        Ok(c)
    }
}

/// The constrained decentralised fit (see [`ConstrainedDecentralised`]).
/// `initial` is the loop the learning ran on (the plant under its initial
/// controller, any kind); `center` the PIDs the search starts from (the
/// initial PIDs, or the PIDs nearest another initial controller). A limit
/// the initial loop misses is loosened to its own value (reported in
/// [`ConstrainedDecentralised::limits`]); errors when the initial loop is
/// unstable.
pub fn constrain_decentralised(
    initial: &DecentralisedLoop,
    center: &[PidGains],
    literal: &DecentralisedFit,
    trial: &MimoTrial,
    limits: AxisLimits,
) -> Result<ConstrainedDecentralised> {
    let plant = initial.plant();
    let rho0 = initial.max_pole_radius()?;
    if rho0 >= 1.0 {
        return Err(Error::InvalidParameter {
            name: "decentralised fit",
            reason: format!("the initial decentralised loop is unstable (|z| {rho0:.4})"),
        });
    }
    let grid = PlantGrid::new(initial)?;
    let m0 = initial.axis_crossovers(&grid)?;
    let worst =
        |f: &dyn Fn(&Margins) -> Option<f64>| m0.iter().filter_map(f).fold(f64::INFINITY, f64::min);
    // Limits the initial loop itself misses are loosened to what it has:
    // the fit never demands more than the loop it starts from keeps.
    let limits = AxisLimits {
        max_pole_radius: limits.max_pole_radius.max(rho0),
        min_gain_margin: limits.min_gain_margin.min(worst(&|m| m.gain_margin)),
        min_phase_margin_deg: limits
            .min_phase_margin_deg
            .min(worst(&|m| m.phase_margin_deg)),
    };
    let ts = plant.ts().unwrap_or(1.0);
    let costs = AxisCosts::new(ts, trial, center.len());
    let target = to_theta(&literal.axes.iter().map(|a| a.gains).collect::<Vec<_>>());
    let lit = costs.cost(&target);
    let finish = |theta: Vec<f64>, evaluations: usize| -> Result<ConstrainedDecentralised> {
        let gains = to_gains(&theta);
        let lp = DecentralisedLoop::new(plant, &gains)?;
        Ok(ConstrainedDecentralised {
            cost_ratio: if lit > 0.0 {
                costs.cost(&theta) / lit
            } else {
                1.0
            },
            max_pole_radius: lp.max_pole_radius()?,
            margins: lp.axis_margins()?,
            gains,
            limits,
            evaluations,
        })
    };
    if violation(plant, &grid, &target, &limits) == 0.0 {
        return finish(target, 0);
    }
    let center = to_theta(center);
    let lerp = |s: f64| -> Vec<f64> {
        center
            .iter()
            .zip(&target)
            .map(|(a, b)| a + s * (b - a))
            .collect()
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if violation(plant, &grid, &lerp(mid), &limits) == 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let mut starts = vec![center.clone(), lerp(lo)];
    for k in [0.5, 2.0] {
        let t: Vec<f64> = center.iter().map(|v| v * k).collect();
        if violation(plant, &grid, &t, &limits) == 0.0 {
            starts.push(t);
        }
    }
    // The starts are independent: searched in parallel, combined in order
    // (ties go to the earlier start), as one after the other would.
    use rayon::prelude::*;
    let penalty = 1e6 * costs.cost(&center).abs().max(1.0);
    let found: Vec<(Best, usize)> = starts
        .par_iter()
        .map(|start| {
            let best = RefCell::new(None);
            let evaluations = RefCell::new(0);
            let problem = MimoBarrier {
                plant,
                grid: &grid,
                costs: &costs,
                limits: &limits,
                penalty,
                best: &best,
                evaluations: &evaluations,
            };
            let mut simplex = vec![start.clone()];
            for i in 0..start.len() {
                let mut y = start.clone();
                y[i] += 0.1 * start[i].abs().max(1e-3);
                simplex.push(y);
            }
            if let Ok(solver) = NelderMead::new(simplex).with_sd_tolerance(1e-12) {
                // A failed search leaves the best point recorded so far.
                let _ = Executor::new(problem, solver)
                    .configure(|s| s.max_iters(400))
                    .run();
            }
            (best.into_inner(), evaluations.into_inner())
        })
        .collect();
    let mut best = (costs.cost(&center), center.clone());
    let mut evaluations = 0;
    for (b, n) in found {
        evaluations += n;
        if let Some((c, t)) = b {
            if c < best.0 {
                best = (c, t);
            }
        }
    }
    finish(best.1, evaluations)
}

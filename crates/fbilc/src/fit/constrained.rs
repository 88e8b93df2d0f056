//! A learned PID that is stable by construction: the least-squares fit of
//! Algorithm 2 (3.16) under a closed-loop stability constraint, and optional
//! gain- and phase-margin constraints.
//!
//! Problem: minimise
//! `V(theta) = sum_j w_j (u_kappa(j) - phi(j)^T theta)^2 + ridge ||theta - theta_0||^2`
//! subject to `rho(A_cl(theta)) <= rho_max` (the spectral radius of the
//! closed loop, roots of (4.4)), and optionally `|ln GM| >= ln g_min` and
//! `PM >= phi_min` (margins as in [`crate::plant::freq`]).
//!
//! Method (documented choice): the objective is a convex quadratic, the
//! feasible set is not convex. If the unconstrained weighted/ridge
//! least-squares solution is feasible it is returned unchanged. Otherwise a
//! multi-start Nelder-Mead search (argmin) runs on an extreme-barrier
//! objective (`V` where feasible, a huge penalty growing with the violation
//! elsewhere) from: the initial gains, the last feasible point on the segment
//! from the initial gains to the least-squares solution (found by bisection),
//! and the initial gains scaled by 0.5 and 2. Every evaluated feasible point is
//! recorded and the best one is returned, so the result meets the constraints
//! by construction. If no start is feasible, a search minimising the spectral
//! radius itself looks for one; failing that, the error reports the smallest
//! radius reached.
//!
//! The same machinery minimises the known task's tracking error directly
//! ([`best_tracking_pid`]), a model-based reference point.
//!
//! ## References
//! - J. A. Nelder, R. Mead, "A simplex method for function minimization",
//!   Computer Journal 7(4), 1965; C. Audet, J. E. Dennis, "Mesh adaptive
//!   direct search algorithms for constrained optimization", SIAM J. Optim.
//!   17(1), 2006 (the extreme-barrier approach to constraints).
//! - K. J. Åström, T. Hägglund, *Advanced PID Control*, ISA 2006, Ch. 6-7
//!   (PID design under robustness constraints).

use crate::error::{check_finite, check_len, check_reference_len, Error, Result};
use crate::fit::PidFit;
use crate::fit::FEEDFORWARD_ONLY;
use crate::plant::freq::{Margins, PlantResponse};
use crate::plant::DiscreteSs;
use crate::plant::PidGains;
use crate::plant::{rms, ClosedLoop, Controller, Disturbances, PidFamily};
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use faer::linalg::solvers::SolveLstsq;
use faer::Mat;
use std::cell::RefCell;

/// Constraints on the fitted loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitConstraints {
    /// Largest allowed closed-loop pole modulus (default 0.995).
    pub rho_max: f64,
    /// Minimum gain margin `g_min > 1`, as `|ln GM| >= ln g_min`.
    pub gain_margin_min: Option<f64>,
    /// Minimum phase margin, degrees.
    pub phase_margin_min_deg: Option<f64>,
    /// Every gain `>= 0` (`[fit] nonnegative_gains`): a PID whose gains a
    /// drive's tuning screen can take, and whose terms act in the sense
    /// their names say.
    pub nonnegative_gains: bool,
}

impl Default for FitConstraints {
    fn default() -> Self {
        Self {
            rho_max: 0.995,
            gain_margin_min: None,
            phase_margin_min_deg: None,
            nonnegative_gains: false,
        }
    }
}

impl FitConstraints {
    /// Checks the constraints: `0 < rho_max < 1`, `gain_margin_min > 1`,
    /// `0 < phase_margin_min_deg < 180`, all finite.
    pub fn check(self) -> Result<Self> {
        if !(self.rho_max.is_finite() && self.rho_max > 0.0 && self.rho_max < 1.0) {
            return Err(Error::InvalidParameter {
                name: "rho_max",
                reason: format!("must lie in (0, 1), got {}", self.rho_max),
            });
        }
        if let Some(g) = self.gain_margin_min {
            if !(g.is_finite() && g > 1.0) {
                return Err(Error::InvalidParameter {
                    name: "gain_margin_min",
                    reason: format!("must be finite and > 1, got {g}"),
                });
            }
        }
        if let Some(p) = self.phase_margin_min_deg {
            if !(p.is_finite() && p > 0.0 && p < 180.0) {
                return Err(Error::InvalidParameter {
                    name: "phase_margin_min_deg",
                    reason: format!("must lie in (0, 180), got {p}"),
                });
            }
        }
        Ok(self)
    }

    /// The constraints in words, e.g. `spectral radius <= 0.995, PM >= 30 deg`.
    pub fn describe(&self) -> String {
        let mut s = format!("spectral radius <= {}", self.rho_max);
        if let Some(g) = self.gain_margin_min {
            s.push_str(&format!(", gain margin |ln GM| >= ln {g}"));
        }
        if let Some(p) = self.phase_margin_min_deg {
            s.push_str(&format!(", phase margin >= {p} deg"));
        }
        if self.nonnegative_gains {
            s.push_str(", gains >= 0");
        }
        s
    }

    /// A short name for reports, e.g. `rho0.99` or `rho0.995_gm2_pm30`.
    pub fn label(&self) -> String {
        let mut s = format!("rho{}", self.rho_max);
        if let Some(g) = self.gain_margin_min {
            s.push_str(&format!("_gm{g}"));
        }
        if let Some(p) = self.phase_margin_min_deg {
            s.push_str(&format!("_pm{p}"));
        }
        if self.nonnegative_gains {
            s.push_str("_nonneg");
        }
        s
    }

    fn needs_margins(&self) -> bool {
        self.gain_margin_min.is_some() || self.phase_margin_min_deg.is_some()
    }
}

impl FitOptions {
    /// Checks the options: `ridge` finite and `>= 0`, sample weights finite
    /// and `>= 0` (their number, one per fitted row `j = 1..N`, is checked
    /// where `N` is known).
    pub fn check(self) -> Result<Self> {
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "ridge",
                reason: format!("must be finite and >= 0, got {}", self.ridge),
            });
        }
        if let Some(w) = &self.sample_weights {
            check_finite("sample weights", w)?;
            if let Some(i) = w.iter().position(|v| *v < 0.0) {
                return Err(Error::InvalidParameter {
                    name: "sample weights",
                    reason: format!("must be >= 0, entry {i} is {}", w[i]),
                });
            }
        }
        Ok(self)
    }
}

/// Regularisation and weighting of the fit.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FitOptions {
    /// Ridge weight toward the initial gains (0 = none).
    pub ridge: f64,
    /// Per-sample weights `w_j`, `j = 1..N` (`None` = all ones).
    pub sample_weights: Option<Vec<f64>>,
}

/// How far a candidate is from meeting the constraints (0 = feasible).
#[derive(Debug, Clone, Copy)]
struct Assessment {
    radius: f64,
    violation: f64,
}

fn assess(base: &ClosedLoop, freq: &PlantResponse, g: PidGains, c: &FitConstraints) -> Assessment {
    let radius = base
        .with_gains(g)
        .and_then(|cl| cl.max_pole_radius())
        .unwrap_or(f64::INFINITY);
    let mut violation = (radius - c.rho_max).max(0.0);
    if c.nonnegative_gains {
        violation += g.to_array().iter().map(|v| (-v).max(0.0)).sum::<f64>();
    }
    if violation == 0.0 && c.needs_margins() {
        // The crossovers only: the search never looks at the sensitivity peak.
        match freq.crossovers(g) {
            Ok(mm) => {
                if let (Some(gmin), Some(gm)) = (c.gain_margin_min, mm.gain_margin) {
                    violation += (gmin.ln() - gm.ln().abs()).max(0.0);
                }
                if let (Some(pmin), Some(pm)) = (c.phase_margin_min_deg, mm.phase_margin_deg) {
                    violation += ((pmin - pm) / 180.0).max(0.0);
                }
            }
            Err(_) => violation += 1.0,
        }
    }
    if !violation.is_finite() {
        violation = 1e6;
    }
    Assessment { radius, violation }
}

/// A constrained controller and how it was found.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstrainedPid {
    /// The gains.
    pub gains: PidGains,
    /// The objective value reached.
    pub objective: f64,
    /// Closed-loop spectral radius.
    pub max_pole_radius: f64,
    /// Margins of the loop.
    pub margins: Margins,
    /// True when the unconstrained optimum already met the constraints.
    pub unconstrained_was_feasible: bool,
    /// Objective evaluations spent.
    pub evaluations: usize,
}

/// A constrained fit of (3.16): the controller plus the fit statistics of the
/// chosen gains (residual of (3.16) without the ridge term, `cond(phi)`).
#[derive(Debug, Clone, PartialEq)]
pub struct ConstrainedFit {
    /// The controller.
    pub pid: ConstrainedPid,
    /// Fit statistics at the chosen gains.
    pub fit: PidFit,
}

struct Barrier<'a> {
    objective: &'a (dyn Fn(PidGains) -> f64 + Sync),
    base: &'a ClosedLoop,
    freq: &'a PlantResponse,
    constraints: &'a FitConstraints,
    penalty: f64,
    best: &'a RefCell<Option<(f64, PidGains)>>,
    evaluations: &'a RefCell<usize>,
}

impl CostFunction for Barrier<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Self::Param) -> std::result::Result<f64, argmin::core::Error> {
        *self.evaluations.borrow_mut() += 1;
        let g = PidGains::new(p[0], p[1], p[2]);
        if !p.iter().all(|v| v.is_finite()) {
            return Ok(self.penalty * 2.0);
        }
        let a = assess(self.base, self.freq, g, self.constraints);
        if a.violation > 0.0 {
            return Ok(self.penalty * (1.0 + a.violation.min(1e3)));
        }
        let v = (self.objective)(g);
        if !v.is_finite() {
            return Ok(self.penalty);
        }
        let mut best = self.best.borrow_mut();
        if best.is_none_or(|(bv, _)| v < bv) {
            *best = Some((v, g));
        }
        Ok(v)
    }
}

fn simplex(start: PidGains) -> Vec<Vec<f64>> {
    let x = start.to_array();
    let mut s = vec![x.to_vec()];
    for i in 0..3 {
        let mut y = x.to_vec();
        y[i] += 0.1 * x[i].abs().max(1e-3);
        s.push(y);
    }
    s
}

fn nelder_mead(problem: Barrier<'_>, start: PidGains, iters: u64) {
    let Ok(solver) = NelderMead::new(simplex(start)).with_sd_tolerance(1e-12) else {
        return;
    };
    // Failures of the search itself leave the recorded best point as it is.
    let _ = Executor::new(problem, solver)
        .configure(|s| s.max_iters(iters))
        .run();
}

/// Minimises `objective` over the gains of `base`'s PID family
/// ([`ClosedLoop::pid_family`]: the paper's PID, or a filtered PID with
/// `base`'s `tf`) subject to `constraints`, from the feasible starts
/// described in the module docs. `center` is the feasible anchor (the
/// initial gains), `target` the unconstrained optimum if known,
/// `extra_starts` further candidates (used when feasible).
pub fn constrained_minimum(
    base: &ClosedLoop,
    objective: &(dyn Fn(PidGains) -> f64 + Sync),
    constraints: &FitConstraints,
    center: PidGains,
    target: Option<PidGains>,
    extra_starts: &[PidGains],
) -> Result<ConstrainedPid> {
    let constraints = &constraints.check()?;
    let center = center.check()?;
    let family = require_family(base)?;
    let freq = PlantResponse::shared_for(base.plant(), &family);
    let base = &base.linear();
    let space = Space {
        base,
        freq: &freq,
        constraints,
    };
    let finish = |g: PidGains,
                  objective_value: f64,
                  unconstrained: bool,
                  evaluations: usize|
     -> Result<ConstrainedPid> {
        let a = assess(base, &freq, g, constraints);
        Ok(ConstrainedPid {
            gains: g,
            objective: objective_value,
            max_pole_radius: a.radius,
            margins: freq.margins(g)?,
            unconstrained_was_feasible: unconstrained,
            evaluations,
        })
    };
    if let Some(t) = target {
        if t.check().is_ok() && space.feasible(t) {
            return finish(t, objective(t), true, 1);
        }
    }
    let mut starts = space.starts(center, target, extra_starts);
    if starts.is_empty() {
        starts.push(space.any_feasible(center, target)?);
    }
    let (v, g, n) = space.search(objective, &starts)?;
    finish(g, v, false, n)
}

/// The feasible set of one constrained search: the plant, its frequency
/// response and the constraints.
#[derive(Clone, Copy)]
struct Space<'a> {
    base: &'a ClosedLoop,
    freq: &'a PlantResponse,
    constraints: &'a FitConstraints,
}

impl Space<'_> {
    fn feasible(&self, g: PidGains) -> bool {
        assess(self.base, self.freq, g, self.constraints).violation == 0.0
    }

    /// The feasible starts: the center, the last feasible point on the
    /// segment from the center to the target (bisection), the center scaled
    /// by 0.5 and 2, and the feasible extra starts.
    fn starts(
        &self,
        center: PidGains,
        target: Option<PidGains>,
        extra: &[PidGains],
    ) -> Vec<PidGains> {
        let mut starts = Vec::new();
        if self.feasible(center) {
            starts.push(center);
            if let Some(t) = target {
                let lerp = |s: f64| {
                    let (a, b) = (center.to_array(), t.to_array());
                    PidGains::new(
                        a[0] + s * (b[0] - a[0]),
                        a[1] + s * (b[1] - a[1]),
                        a[2] + s * (b[2] - a[2]),
                    )
                };
                let (mut lo, mut hi) = (0.0, 1.0);
                for _ in 0..50 {
                    let mid = 0.5 * (lo + hi);
                    if self.feasible(lerp(mid)) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                starts.push(lerp(lo));
            }
        }
        for k in [0.5, 2.0] {
            let g = PidGains::new(center.kp * k, center.ki * k, center.kd * k);
            if self.feasible(g) {
                starts.push(g);
            }
        }
        starts.extend(
            extra
                .iter()
                .copied()
                .filter(|g| g.check().is_ok() && self.feasible(*g)),
        );
        starts
    }

    /// Any feasible point, by minimising the spectral radius (plus the
    /// violation) from the center and from the target; or the error with
    /// the smallest radius reached.
    fn any_feasible(&self, center: PidGains, target: Option<PidGains>) -> Result<PidGains> {
        // The two searches are independent: in parallel, combined in order
        // (the first search's feasible point first), as one after the other.
        let searches: Vec<(f64, Option<PidGains>)> = {
            use rayon::prelude::*;
            [Some(center), target]
                .into_iter()
                .flatten()
                .collect::<Vec<_>>()
                .par_iter()
                .map(|s| {
                    let best_radius = RefCell::new(f64::INFINITY);
                    let found = RefCell::new(None);
                    if let Ok(solver) = NelderMead::new(simplex(*s)).with_sd_tolerance(1e-12) {
                        let problem = Radius {
                            space: *self,
                            best_radius: &best_radius,
                            found: &found,
                        };
                        let _ = Executor::new(problem, solver)
                            .configure(|st| st.max_iters(400))
                            .run();
                    }
                    (best_radius.into_inner(), found.into_inner())
                })
                .collect()
        };
        let best_radius = searches.iter().fold(f64::INFINITY, |m, s| m.min(s.0));
        searches
            .iter()
            .find_map(|s| s.1)
            .ok_or_else(|| Error::NoFeasibleController {
                constraints: self.constraints.describe(),
                best_radius,
            })
    }

    /// Nelder-Mead on the extreme-barrier objective from every start, the
    /// best feasible point kept: `(objective, gains, evaluations)`.
    fn search(
        &self,
        objective: &(dyn Fn(PidGains) -> f64 + Sync),
        starts: &[PidGains],
    ) -> Result<(f64, PidGains, usize)> {
        let penalty = 1e12 * (1.0 + objective(starts[0]).abs());
        // The starts are independent searches: they run in parallel, and
        // their results are combined in start order keeping the first
        // strictly best point, which is what one search after the other
        // would return (the same numbers on any number of threads).
        let searches: Vec<(Option<(f64, PidGains)>, usize)> = {
            use rayon::prelude::*;
            starts
                .par_iter()
                .map(|s| {
                    let best = RefCell::new(None);
                    let evaluations = RefCell::new(0usize);
                    let problem = Barrier {
                        objective,
                        base: self.base,
                        freq: self.freq,
                        constraints: self.constraints,
                        penalty,
                        best: &best,
                        evaluations: &evaluations,
                    };
                    // The start itself is a candidate even if the simplex moves away.
                    let _ = problem.cost(&s.to_array().to_vec());
                    nelder_mead(problem, *s, 800);
                    (best.into_inner(), evaluations.into_inner())
                })
                .collect()
        };
        let mut best: Option<(f64, PidGains)> = None;
        let mut n = 0;
        for (found, evaluations) in searches {
            n += evaluations;
            if let Some((v, g)) = found {
                if best.is_none_or(|(bv, _)| v < bv) {
                    best = Some((v, g));
                }
            }
        }
        let Some((v, g)) = best else {
            // Every start was feasible but none gave a finite objective.
            return Err(Error::Numerical(
                "the fit's objective is not finite at any feasible start",
            ));
        };
        Ok((v, g, n))
    }
}

/// `base`'s PID family, or the error that says what needs one.
pub(crate) fn require_family(base: &ClosedLoop) -> Result<PidFamily> {
    match base.pid_family()? {
        Some(f) => Ok(f),
        None => Err(Error::InvalidParameter {
            name: "controller",
            reason: format!(
                "{FEEDFORWARD_ONLY} (this loop: {})",
                base.controller().describe()
            ),
        }),
    }
}

/// The spectral radius plus the violation, recording the smallest radius
/// and the first feasible point met.
struct Radius<'a> {
    space: Space<'a>,
    best_radius: &'a RefCell<f64>,
    found: &'a RefCell<Option<PidGains>>,
}

impl CostFunction for Radius<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> std::result::Result<f64, argmin::core::Error> {
        let g = PidGains::new(p[0], p[1], p[2]);
        let a = assess(self.space.base, self.space.freq, g, self.space.constraints);
        let mut b = self.best_radius.borrow_mut();
        *b = b.min(a.radius);
        if a.violation == 0.0 && self.found.borrow().is_none() {
            *self.found.borrow_mut() = Some(g);
        }
        Ok(a.radius + a.violation)
    }
}

/// The stability-constrained fit of (3.16) to `u(0..N)`, `e(0..N)` for the
/// paper's PID (2.5) on `plant`.
pub fn fit_pid_constrained(
    plant: &DiscreteSs,
    u: &[f64],
    e: &[f64],
    initial: PidGains,
    constraints: &FitConstraints,
    options: &FitOptions,
) -> Result<ConstrainedFit> {
    let base = ClosedLoop::with_controller(plant.clone(), Controller::Pid(initial))?;
    fit_pid_constrained_on(&base, u, e, initial, constraints, options)
}

/// The stability-constrained fit of (3.16) over `base`'s PID family
/// ([`ClosedLoop::pid_family`]: for a filtered PID, its gains with the same
/// `tf`, the regressor the basis controllers' responses), the loops closed
/// around `base`'s plant.
pub fn fit_pid_constrained_on(
    base: &ClosedLoop,
    u: &[f64],
    e: &[f64],
    initial: PidGains,
    constraints: &FitConstraints,
    options: &FitOptions,
) -> Result<ConstrainedFit> {
    // Validates the data and gives the unconstrained weighted/ridge optimum.
    let plain = crate::fit::fit_pid_on(base, u, e)?;
    let phi = require_family(base)?.regressors(e, base.ts());
    let n = phi.nrows();
    let options = &options.clone().check()?;
    if let Some(w) = &options.sample_weights {
        check_len("sample weights (j = 1..N)", w, n)?;
    }
    let w = options
        .sample_weights
        .clone()
        .unwrap_or_else(|| vec![1.0; n]);
    let theta0 = initial.to_array();
    let lam = options.ridge.sqrt();
    let a = Mat::from_fn(n + 3, 3, |r, c| {
        if r < n {
            w[r].sqrt() * phi[(r, c)]
        } else if r - n == c {
            lam
        } else {
            0.0
        }
    });
    let b = Mat::from_fn(n + 3, 1, |r, _| {
        if r < n {
            w[r].sqrt() * u[r + 1]
        } else {
            lam * theta0[r - n]
        }
    });
    let theta = a.qr().solve_lstsq(&b);
    let target = PidGains::new(theta[(0, 0)], theta[(1, 0)], theta[(2, 0)]);
    let objective = |g: PidGains| {
        let t = g.to_array();
        let mut v = 0.0;
        for r in 0..n {
            let res = u[r + 1] - (phi[(r, 0)] * t[0] + phi[(r, 1)] * t[1] + phi[(r, 2)] * t[2]);
            v += w[r] * res * res;
        }
        v + options.ridge * (0..3).map(|i| (t[i] - theta0[i]).powi(2)).sum::<f64>()
    };
    let pid = constrained_minimum(base, &objective, constraints, initial, Some(target), &[])?;
    let t = pid.gains.to_array();
    let residual_norm = (0..n)
        .map(|r| {
            (u[r + 1] - (phi[(r, 0)] * t[0] + phi[(r, 1)] * t[1] + phi[(r, 2)] * t[2])).powi(2)
        })
        .sum::<f64>()
        .sqrt();
    let u_norm = u[1..].iter().map(|v| v * v).sum::<f64>().sqrt();
    Ok(ConstrainedFit {
        fit: PidFit {
            gains: pid.gains,
            residual_norm,
            relative_residual: if u_norm > 0.0 {
                residual_norm / u_norm
            } else {
                0.0
            },
            cond_phi: plain.cond_phi,
            rows: n,
        },
        pid,
    })
}

/// The PID that minimises the RMSE of tracking `y_d` with the loop `base`
/// (its plant and drive, no feedforward) under `constraints`, searched from
/// `base`'s gains: a model-based reference, not learning. `extra_starts`
/// (for example the learned PIDs) are searched from too, so the reference
/// is at least as good as any of them.
pub fn best_tracking_pid(
    base: &ClosedLoop,
    y_d: &[f64],
    constraints: &FitConstraints,
    extra_starts: &[PidGains],
) -> Result<ConstrainedPid> {
    check_reference_len(y_d)?;
    check_finite("reference y_d", y_d)?;
    let start = base
        .family_gains()
        .map_or_else(|| base.require_pid("the model-based reference PID"), Ok)?;
    let n = y_d.len() - 1;
    let zeros = vec![0.0; n];
    let objective = |g: PidGains| match base
        .with_gains(g)
        .and_then(|cl| cl.simulate(y_d, &zeros, &Disturbances::none()))
    {
        Ok(rec) if rec.diverged_at.is_none() => rms(&rec.e),
        _ => f64::INFINITY,
    };
    constrained_minimum(base, &objective, constraints, start, None, extra_starts)
}

#[cfg(test)]
#[path = "constrained_tests.rs"]
mod tests;

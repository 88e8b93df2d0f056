//! The least-squares problem of one structure on one trial: the regression,
//! its column scaling and ridge, the hold-out score, and the fit under the
//! pole bound (variable projection over reflection coefficients).

use super::filter::*;
use super::structure::Structure;
use super::{Candidate, FitData, LearnedFeedforward};
use crate::error::{Error, Result};
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use faer::linalg::solvers::SolveLstsq;
use faer::Mat;
use std::cell::RefCell;

#[derive(Clone, Copy)]
pub(super) struct Problem<'a> {
    pub(super) x: &'a [f64],
    pub(super) w: &'a [f64],
    pub(super) ts: f64,
    pub(super) first: usize,
    pub(super) end: usize,
    pub(super) ridge: f64,
    pub(super) rho: f64,
    /// Least damping ratio of a pole ([`super::damping`]).
    pub(super) zeta: f64,
    pub(super) data: FitData,
}

/// Whether the denominator `a` has every pole in the region: modulus
/// `<= rho` and damping ratio `>= zeta` (module docs of [`super`]).
pub(super) fn in_region(a: &[f64], rho: f64, zeta: f64) -> Result<bool> {
    let poles = poles_of(a)?;
    let tol = 1e-9;
    Ok(poles
        .iter()
        .all(|z| z.norm() <= rho * (1.0 + tol) && super::damping(*z) >= zeta - tol))
}

/// A least-squares solution on column-scaled regressors.
struct Ls {
    theta: Vec<f64>,
    rss: f64,
}

/// The regression `w ≈ Φ θ` reduced by one Householder QR of
/// `[Φ S⁻¹ | w]` (`S` the column norms) to `k × k`: `‖Φθ − w‖² =
/// ‖R S θ − Qᵀw‖² + ρ²`. Every later solve, constrained or not, is `O(k³)`,
/// so a trial of any length costs one `O(N k²)` factorisation per fit.
struct Reduced {
    r: Mat<f64>,
    qtw: Vec<f64>,
    rho2: f64,
    scale: Vec<f64>,
    cond: f64,
    ridge: f64,
}

impl Reduced {
    fn new(columns: &[Vec<f64>], target: &[f64], ridge: f64) -> Reduced {
        let k = columns.len();
        let m = target.len();
        let scale: Vec<f64> = columns
            .iter()
            .map(|c| c.iter().map(|v| v * v).sum::<f64>().sqrt())
            .collect();
        let degenerate = Reduced {
            r: Mat::zeros(k, k),
            qtw: vec![0.0; k],
            rho2: target.iter().map(|v| v * v).sum(),
            scale: vec![1.0; k],
            cond: f64::INFINITY,
            ridge,
        };
        if k == 0 {
            return Reduced {
                cond: 1.0,
                ..degenerate
            };
        }
        if m <= k || scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return degenerate;
        }
        let z = Mat::from_fn(m, k + 1, |r, c| {
            if c < k {
                columns[c][r] / scale[c]
            } else {
                target[r]
            }
        });
        let qr = z.qr();
        let raug = qr.thin_R();
        let r = Mat::from_fn(k, k, |i, j| if j >= i { raug[(i, j)] } else { 0.0 });
        let qtw = (0..k).map(|i| raug[(i, k)]).collect();
        let rho2 = raug[(k, k)].powi(2);
        let cond = match r.singular_values() {
            Ok(sv) if sv[k - 1] > 0.0 => sv[0] / sv[k - 1],
            _ => f64::INFINITY,
        };
        Reduced {
            r,
            qtw,
            rho2,
            scale,
            cond,
            ridge,
        }
    }

    /// Least squares with the first `fixed.len()` parameters held at
    /// `fixed` (unscaled) and the rest free (ridge on the scaled free ones).
    fn solve(&self, fixed: &[f64]) -> Ls {
        self.holding(fixed.len()).solve(fixed)
    }

    /// The least-squares problem in the free parameters when the first `nf`
    /// are held, factorised once: the variable projection solves it for
    /// thousands of held values, and only its right-hand side changes.
    fn holding(&self, nf: usize) -> Holding<'_> {
        let k = self.scale.len();
        let nb = k - nf;
        let qr = (nb > 0).then(|| {
            let extra = if self.ridge > 0.0 { nb } else { 0 };
            Mat::from_fn(k + extra, nb, |i, j| {
                if i < k {
                    self.r[(i, nf + j)]
                } else if i - k == j {
                    self.ridge.sqrt()
                } else {
                    0.0
                }
            })
            .qr()
        });
        Holding {
            reduced: self,
            nf,
            qr,
        }
    }
}

/// [`Reduced`] with its first `nf` parameters held ([`Reduced::holding`]).
struct Holding<'a> {
    reduced: &'a Reduced,
    nf: usize,
    /// QR of the free columns of `R` (with the ridge rows); `None` when no
    /// parameter is free.
    qr: Option<faer::linalg::solvers::Qr<f64>>,
}

impl Holding<'_> {
    /// The free parameters' least squares for the held values `fixed`.
    fn solve(&self, fixed: &[f64]) -> Ls {
        let red = self.reduced;
        let k = red.scale.len();
        let nf = self.nf;
        assert_eq!(fixed.len(), nf, "one value per held parameter");
        let phi_a: Vec<f64> = fixed.iter().zip(&red.scale).map(|(a, s)| a * s).collect();
        let rhs: Vec<f64> = (0..k)
            .map(|i| red.qtw[i] - (0..nf).map(|j| red.r[(i, j)] * phi_a[j]).sum::<f64>())
            .collect();
        let mut phi = phi_a.clone();
        if let Some(qr) = &self.qr {
            let nb = k - nf;
            let rows = k + if red.ridge > 0.0 { nb } else { 0 };
            let b = Mat::from_fn(rows, 1, |i, _| if i < k { rhs[i] } else { 0.0 });
            let sol = qr.solve_lstsq(&b);
            phi.extend((0..nb).map(|j| sol[(j, 0)]));
        }
        let rss = (0..k)
            .map(|i| {
                let f: f64 = (i..k).map(|j| red.r[(i, j)] * phi[j]).sum();
                (red.qtw[i] - f).powi(2)
            })
            .sum::<f64>()
            + red.rho2;
        Ls {
            theta: phi.iter().zip(&red.scale).map(|(p, s)| p / s).collect(),
            rss,
        }
    }
}

impl Problem<'_> {
    /// Rows `t` in `[first, end)` with every regressor inside the data.
    fn rows(&self, s: Structure, first: usize, end: usize) -> std::ops::Range<usize> {
        let (lo, hi) = s.offsets();
        let n_x = self.x.len() as i64;
        let start = (first as i64).max(s.poles() as i64).max(-lo).max(0);
        let stop = (end as i64).min(n_x - hi).min(self.w.len() as i64);
        if stop <= start {
            return 0..0;
        }
        start as usize..stop as usize
    }

    /// Numerator regressor columns over `rows`.
    fn numerator_columns(&self, s: Structure, rows: &std::ops::Range<usize>) -> Vec<Vec<f64>> {
        let (lo, hi) = s.offsets();
        match s {
            Structure::Derivatives { order, .. } => (0..=order)
                .map(|k| {
                    let mut c = vec![0.0; k + 1];
                    c[k] = 1.0;
                    // ∇^k ending at t + preview: k + 1 taps from t + preview − k.
                    let taps = derivative_taps(&c, self.ts);
                    let from = hi - k as i64;
                    rows.clone()
                        .map(|t| {
                            taps.iter()
                                .enumerate()
                                .map(|(j, v)| v * self.x[(t as i64 + from + j as i64) as usize])
                                .sum()
                        })
                        .collect()
                })
                .collect(),
            _ => (lo..=hi)
                .map(|j| {
                    rows.clone()
                        .map(|t| self.x[(t as i64 + j) as usize])
                        .collect()
                })
                .collect(),
        }
    }

    fn denominator_columns(&self, s: Structure, rows: &std::ops::Range<usize>) -> Vec<Vec<f64>> {
        (1..=s.poles())
            .map(|i| rows.clone().map(|t| -self.w[t - i]).collect())
            .collect()
    }

    /// Fits `s` on rows in `[first, end)`: least squares, then under the
    /// stability bound if the least-squares poles break it.
    pub(super) fn fit(&self, s: Structure, first: usize, end: usize) -> Result<LearnedFeedforward> {
        let rows = self.rows(s, first, end);
        let num = self.numerator_columns(s, &rows);
        let den = self.denominator_columns(s, &rows);
        let mut all = den;
        all.extend(num);
        let red = Reduced::new(&all, &self.w[rows.clone()], self.ridge);
        drop(all);
        if !red.cond.is_finite() {
            return Err(Error::RankDeficient { cond: red.cond });
        }
        let ls = red.solve(&[]);
        let na = s.poles();
        let mut a = ls.theta[..na].to_vec();
        let mut c = ls.theta[na..].to_vec();
        let mut constrained = false;
        let least_squares_poles = poles_of(&a)?;
        if na > 0 && !in_region(&a, self.rho, self.zeta)? {
            constrained = true;
            let (ac, cc) = constrained_fit(&red, &a, self.rho, self.zeta)?;
            a = ac;
            c = cc[a.len()..].to_vec();
        }
        let (b, derivative_coefficients) = match s {
            Structure::Derivatives { .. } => (derivative_taps(&c, self.ts), c),
            _ => (c, Vec::new()),
        };
        let mut poles = poles_of(&a)?;
        poles.sort_by(|p, q| q.norm().total_cmp(&p.norm()));
        let max_pole_radius = poles.first().map_or(0.0, |z| z.norm());
        if !in_region(&a, self.rho, self.zeta)? {
            return Err(Error::Numerical(
                "the constrained feedforward fit left a pole outside its region",
            ));
        }
        let (from, _) = s.offsets();
        let sim = filter(&a, &b, from, self.x, rows.end);
        let num2: f64 = rows.clone().map(|t| (sim[t] - self.w[t]).powi(2)).sum();
        let den2: f64 = rows.clone().map(|t| self.w[t].powi(2)).sum();
        let fit_relative_residual = if den2 > 0.0 {
            (num2 / den2).sqrt()
        } else {
            num2.sqrt()
        };
        if !fit_relative_residual.is_finite() {
            return Err(Error::Numerical(
                "the fitted feedforward overflows on its own trial",
            ));
        }
        Ok(LearnedFeedforward {
            structure: s,
            data: self.data,
            ts: self.ts,
            a,
            b,
            taps_from: from,
            derivative_coefficients,
            poles,
            max_pole_radius,
            least_squares_poles,
            constrained,
            fit_relative_residual,
            conditioning: red.cond,
            rows: rows.len(),
        })
    }

    /// Fits `s` on the first 70 % of the usable rows, runs `F` over the trial
    /// and scores it on the rest.
    pub(super) fn assess(&self, s: Structure, max_cond: f64) -> Result<Candidate> {
        let rows = self.rows(s, self.first, self.end);
        let skip = |why: String, cond: f64| Candidate {
            structure: s,
            score: None,
            conditioning: cond,
            skipped: Some(why),
        };
        if rows.len() < 4 * s.parameters() + 10 {
            return Ok(skip(
                format!(
                    "{} usable samples for {} parameters",
                    rows.len(),
                    s.parameters()
                ),
                f64::NAN,
            ));
        }
        // The refit on every sample: its conditioning decides
        // identifiability, and it must reproduce the trial as a filter (an
        // IIR fit can match one-step equation errors yet drift).
        let (full, whole) = match self.fit(s, rows.start, rows.end) {
            Ok(f) => (f.conditioning, f.fit_relative_residual),
            Err(Error::RankDeficient { cond }) => (cond, f64::INFINITY),
            Err(e) => return Ok(skip(format!("{e}"), f64::NAN)),
        };
        if full.is_nan() || full > max_cond {
            return Ok(skip(
                format!("condition number {full:.3e} above {max_cond:.1e}"),
                full,
            ));
        }
        let cut = rows.start + (rows.len() * 7) / 10;
        let f = match self.fit(s, rows.start, cut) {
            Ok(f) => f,
            Err(e) => return Ok(skip(format!("{e}"), full)),
        };
        let sim = filter(&f.a, &f.b, f.taps_from, self.x, rows.end);
        let err: f64 = (cut..rows.end).map(|t| (sim[t] - self.w[t]).powi(2)).sum();
        let size: f64 = (cut..rows.end).map(|t| self.w[t].powi(2)).sum();
        let holdout = if size > 0.0 {
            (err / size).sqrt()
        } else {
            err.sqrt()
        };
        let score = holdout.max(whole);
        if !score.is_finite() {
            return Ok(skip("its hold-out simulation overflows".into(), full));
        }
        Ok(Candidate {
            structure: s,
            score: Some(score),
            conditioning: full,
            skipped: None,
        })
    }
}

/// Variable projection over reflection coefficients (module docs): the
/// denominator under the bound `rho` by construction, the damping ratio
/// `>= zeta` as a barrier (a point outside costs the most; the search starts
/// at all poles in 0, inside), the numerator by least squares.
/// Returns `(a, theta)` with `theta` every parameter.
fn constrained_fit(
    red: &Reduced,
    a_ls: &[f64],
    rho: f64,
    zeta: f64,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let na = a_ls.len();
    let to_a = |theta: &[f64]| -> Vec<f64> {
        let k: Vec<f64> = theta.iter().map(|t| t.sin()).collect();
        step_up(&k)
            .iter()
            .enumerate()
            .map(|(i, v)| v * rho.powi(i as i32 + 1))
            .collect()
    };
    let best: RefCell<Option<(f64, Vec<f64>)>> = RefCell::new(None);
    let held = red.holding(na);
    let cost = VarPro {
        reduced: &held,
        to_a: &to_a,
        best: &best,
        admissible: &|a: &[f64]| in_region(a, rho, zeta).unwrap_or(false),
    };
    let scaled: Vec<f64> = a_ls
        .iter()
        .enumerate()
        .map(|(i, v)| v / rho.powi(i as i32 + 1))
        .collect();
    let starts = [
        step_down(&scaled)
            .iter()
            .map(|k| k.asin())
            .collect::<Vec<_>>(),
        vec![0.0; na],
    ];
    for start in starts {
        let mut simplex = vec![start.clone()];
        for i in 0..na {
            let mut s = start.clone();
            s[i] += 0.2;
            simplex.push(s);
        }
        let Ok(solver) = NelderMead::new(simplex).with_sd_tolerance(1e-14) else {
            continue;
        };
        let _ = Executor::new(&cost, solver)
            .configure(|s| s.max_iters(4000))
            .run();
    }
    let Some((_, theta)) = best.into_inner() else {
        return Err(Error::Numerical(
            "the constrained feedforward search found no finite point",
        ));
    };
    let a = to_a(&theta);
    let ls = red.solve(&a);
    Ok((a, ls.theta))
}

struct VarPro<'a> {
    reduced: &'a Holding<'a>,
    to_a: &'a dyn Fn(&[f64]) -> Vec<f64>,
    best: &'a RefCell<Option<(f64, Vec<f64>)>>,
    admissible: &'a dyn Fn(&[f64]) -> bool,
}

impl CostFunction for &VarPro<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, theta: &Self::Param) -> std::result::Result<f64, argmin::core::Error> {
        if !theta.iter().all(|v| v.is_finite()) {
            return Ok(f64::MAX);
        }
        let a = (self.to_a)(theta);
        if !(self.admissible)(&a) {
            return Ok(f64::MAX);
        }
        let r = self.reduced.solve(&a);
        if !r.rss.is_finite() {
            return Ok(f64::MAX);
        }
        let mut best = self.best.borrow_mut();
        if best.as_ref().is_none_or(|(v, _)| r.rss < *v) {
            *best = Some((r.rss, theta.clone()));
        }
        Ok(r.rss)
    }
}

//! Analysis of a decentralised MIMO loop (issue 28, item 6): its poles,
//! the loop-at-a-time margins and disk margin of each axis, and the
//! singular values of the plant, the output sensitivity and the
//! complementary sensitivity against frequency.
//!
//! Loop at a time: axis `i` is broken at its input with every other loop
//! closed. Injecting `w` at `u_i`, `y = (I + G C_~i)^{-1} G e_i w`
//! (`C_~i` the diagonal controller with entry `i` zeroed) and the signal
//! returned to `u_i` is `-C_i y_i`, so the loop gain is
//! `L_i = C_i [(I + G C_~i)^{-1} G]_ii` and the loop is stable iff
//! `1 + L_i` has the Nyquist count of the joined poles. Its gain and phase
//! margins come from the SISO margin search
//! ([`crate::plant::freq::margins_of`]). The symmetric disk margin of
//! axis `i` (Seiler, Packard, Gahinet 2020) is
//! `alpha_i = 2 / max_omega |(1 - L_i) / (1 + L_i)|` on the margin grid:
//! the loop tolerates any simultaneous gain in
//! `[(2 - alpha) / (2 + alpha), (2 + alpha) / (2 - alpha)]` and phase
//! within `+/- 2 atan(alpha / 2)` at that input.
//!
//! With a full controller `C` (`m x p`) the loop is broken at input `i` of
//! `L_u = C G` (`m x m`): injecting `w` at `u_i` with the other inputs
//! closed, the plant's input is `(I + E_~i L_u)^{-1} e_i w` (`E_~i` the
//! identity with entry `i` zeroed) and the return is
//! `L_i = [L_u (I + E_~i L_u)^{-1}]_ii`; with a diagonal `C` it is the
//! loop above (the same cycle through `C_i`).

use super::DecentralisedLoop;
use crate::error::{Error, Result};
use crate::plant::freq::{grid, margins_of, Margins};
use faer::linalg::solvers::Solve;
use faer::{c64, Mat};

/// One axis's loop-at-a-time margins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisMargins {
    /// Gain and phase margins and `Ms` of `L_i`.
    pub margins: Margins,
    /// The symmetric disk margin `alpha` (module docs).
    pub disk_alpha: f64,
    /// The gain range the disk margin guarantees, `[low, high]`
    /// (`high` is infinite when `alpha >= 2`).
    pub disk_gain: [f64; 2],
    /// The phase the disk margin guarantees, degrees.
    pub disk_phase_deg: f64,
}

/// Singular values against frequency, largest first at each point.
#[derive(Debug, Clone, PartialEq)]
pub struct SingularValues {
    /// rad/s.
    pub omega: Vec<f64>,
    /// `sigma(G)`.
    pub plant: Vec<Vec<f64>>,
    /// `sigma(S_o)`, `S_o = (I + G C)^{-1}`.
    pub sensitivity: Vec<Vec<f64>>,
    /// `sigma(T_o)`, `T_o = I - S_o`.
    pub complementary: Vec<Vec<f64>>,
}

/// A plant's frequency response on the 4000-point margin grid.
#[derive(Debug, Clone)]
pub struct PlantGrid {
    omega: Vec<f64>,
    g: Vec<Mat<c64>>,
}

impl PlantGrid {
    /// `G(e^{j omega Ts})` of the loop's plant on the margin grid.
    pub fn new(lp: &DecentralisedLoop) -> Result<Self> {
        let omega = grid(lp.ts, 4000);
        let g = omega
            .iter()
            .map(|&w| lp.plant.frequency_response(w))
            .collect::<Result<_>>()?;
        Ok(Self { omega, g })
    }
}

fn identity(n: usize) -> Mat<c64> {
    Mat::from_fn(n, n, |i, j| c64::new(if i == j { 1.0 } else { 0.0 }, 0.0))
}

fn singular(m: &Mat<c64>) -> Result<Vec<f64>> {
    m.singular_values()
        .map_err(|_| Error::Numerical("the singular values did not converge"))
}

impl DecentralisedLoop {
    /// The joined loop's poles, largest modulus first.
    pub fn poles(&self) -> Result<Vec<c64>> {
        crate::plant::eigenvalues(self.joined.a())
    }

    /// `L_i(e^{j omega Ts})` of axis `i`, the loop broken at its input with
    /// the others closed (module docs).
    pub fn loop_at_a_time(&self, axis: usize, omega: f64) -> Result<c64> {
        if axis >= self.m {
            return Err(Error::InvalidParameter {
                name: "axis",
                reason: format!("{axis} is not one of the loop's {} axes", self.m),
            });
        }
        let g = self.plant.frequency_response(omega)?;
        Ok(self.loop_at_a_time_with(axis, &g, omega))
    }

    /// `L_i` from the plant's response `g` at `omega`: `c_i` times entry `i`
    /// of the solution of `(I + G C_~i) x = G e_i`.
    fn loop_at_a_time_with(&self, axis: usize, g: &Mat<c64>, omega: f64) -> c64 {
        let m = self.m;
        let Some(c) = self.controller.axis_responses(omega, self.ts) else {
            return self.full_loop_at_a_time(axis, g, omega);
        };
        let one = c64::new(1.0, 0.0);
        let entry = |r: usize, k: usize| {
            let eye = if r == k { one } else { c64::new(0.0, 0.0) };
            if k == axis {
                eye
            } else {
                eye + g[(r, k)] * c[k]
            }
        };
        if m <= crate::linalg::response::SMALL {
            return match crate::linalg::response::small_solve(m, entry, |r| g[(r, axis)]) {
                Some(x) => c[axis] * x[axis],
                None => c64::new(f64::NAN, f64::NAN),
            };
        }
        let a = Mat::from_fn(m, m, entry);
        let x = a.partial_piv_lu().solve(g.col(axis).as_mat());
        c[axis] * x[(axis, 0)]
    }

    /// `L_i` of a full controller (module docs).
    fn full_loop_at_a_time(&self, axis: usize, g: &Mat<c64>, omega: f64) -> c64 {
        let nan = c64::new(f64::NAN, f64::NAN);
        let Ok(k) = self.controller.response(omega, self.ts) else {
            return nan;
        };
        let m = self.m;
        let l_u = &k * g;
        let one = c64::new(1.0, 0.0);
        let zero = c64::new(0.0, 0.0);
        let entry = |r: usize, q: usize| {
            let eye = if r == q { one } else { zero };
            if r == axis {
                eye
            } else {
                eye + l_u[(r, q)]
            }
        };
        let rhs = |r: usize| if r == axis { one } else { zero };
        let w: Vec<c64> = if m <= crate::linalg::response::SMALL {
            match crate::linalg::response::small_solve(m, entry, rhs) {
                Some(x) => x[..m].to_vec(),
                None => return nan,
            }
        } else {
            let a = Mat::from_fn(m, m, entry);
            let b = Mat::from_fn(m, 1, |r, _| rhs(r));
            let x = a.partial_piv_lu().solve(b.as_ref());
            (0..m).map(|r| x[(r, 0)]).collect()
        };
        (0..m).map(|q| l_u[(axis, q)] * w[q]).sum()
    }

    /// Each axis's loop-at-a-time gain and phase margins, with the plant's
    /// response on the margin grid taken from `grid` (a search over many
    /// controllers on one plant computes it once).
    pub fn axis_crossovers(&self, grid: &PlantGrid) -> Result<Vec<Margins>> {
        (0..self.m)
            .map(|i| {
                margins_of(self.ts, |w| {
                    match grid.omega.binary_search_by(|x| x.total_cmp(&w)) {
                        Ok(k) => self.loop_at_a_time_with(i, &grid.g[k], w),
                        Err(_) => self
                            .loop_at_a_time(i, w)
                            .unwrap_or(c64::new(f64::NAN, f64::NAN)),
                    }
                })
            })
            .collect()
    }

    /// The loop-at-a-time margins and disk margin of every axis on the
    /// 4000-point margin grid up to `pi / Ts`.
    pub fn axis_margins(&self) -> Result<Vec<AxisMargins>> {
        (0..self.m)
            .map(|i| {
                let lg = |w: f64| {
                    self.loop_at_a_time(i, w)
                        .unwrap_or(c64::new(f64::NAN, f64::NAN))
                };
                let margins = margins_of(self.ts, lg)?;
                let peak = grid(self.ts, 4000)
                    .into_iter()
                    .map(|w| {
                        let l = lg(w);
                        let one = c64::new(1.0, 0.0);
                        ((one - l) / (one + l)).norm()
                    })
                    .fold(0.0, f64::max);
                let alpha = 2.0 / peak;
                let high = if alpha >= 2.0 {
                    f64::INFINITY
                } else {
                    (2.0 + alpha) / (2.0 - alpha)
                };
                Ok(AxisMargins {
                    margins,
                    disk_alpha: alpha,
                    disk_gain: [((2.0 - alpha) / (2.0 + alpha)).max(0.0), high],
                    disk_phase_deg: 2.0 * (alpha / 2.0).atan().to_degrees(),
                })
            })
            .collect()
    }

    /// Singular values of `G`, `S_o` and `T_o` on `omega` (rad/s).
    pub fn singular_values(&self, omega: &[f64]) -> Result<SingularValues> {
        let p = self.plant.outputs();
        let mut out = SingularValues {
            omega: omega.to_vec(),
            plant: Vec::with_capacity(omega.len()),
            sensitivity: Vec::with_capacity(omega.len()),
            complementary: Vec::with_capacity(omega.len()),
        };
        for &w in omega {
            let g = self.plant.frequency_response(w)?;
            let gc = match self.controller.axis_responses(w, self.ts) {
                Some(c) => Mat::from_fn(p, p, |r, k| g[(r, k)] * c[k]),
                None => &g * &self.controller.response(w, self.ts)?,
            };
            let s = (identity(p) + &gc).partial_piv_lu().solve(identity(p));
            let t = identity(p) - &s;
            out.plant.push(singular(&g)?);
            out.sensitivity.push(singular(&s)?);
            out.complementary.push(singular(&t)?);
        }
        Ok(out)
    }
}

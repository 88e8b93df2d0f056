//! A learned reference feedforward for several axes (issue 28, item 7):
//! the MIMO form of [`crate::fit::feedforward`]'s FIR with preview, fitted
//! from the learned trial's measured outputs to the inputs that were
//! applied (`u = G^{-1} y` holds at every sample whatever the feedback):
//!
//! `u_i(t) = sum_j sum_{k = -back..=ahead} b_ijk y~_j(t + k)`, `t = 0..N-1`,
//!
//! `y~` held at its end values outside `0..=N`. Each input is fitted on
//! **every** output, not its own alone: a coupled plant's inverse moves
//! cart 1 to keep cart 2 still, which a per-axis filter cannot say. Put
//! beside the PIDs, `u = F(y_d) + C (y_d - y)` is the learned 2-DOF
//! controller per axis; `F(y_d)` needs no relearning on a new reference.
//! Each input's fit is an ordinary least-squares problem (QR on unit-norm
//! columns), `O(N (p w)^2)` for `w = back + ahead + 1` taps.

use crate::error::{Error, Result};
use faer::linalg::solvers::SolveLstsq;
use faer::Mat;

/// Samples of past output in the default filter.
pub const BACK: usize = 2;
/// Samples of preview in the default filter (a ZOH position plant of
/// relative degree one needs its next two samples for an acceleration).
pub const AHEAD: usize = 3;

/// The fitted filter.
#[derive(Debug, Clone, PartialEq)]
pub struct MimoFir {
    /// Past samples.
    pub back: usize,
    /// Preview samples.
    pub ahead: usize,
    /// Outputs `p`.
    pub outputs: usize,
    /// Per input: `b_ijk`, output-major (`j`), then `k = -back..=ahead`.
    pub taps: Vec<Vec<f64>>,
    /// Per input: `||u_i - F_i(y)|| / ||u_i||` on the fitted trial.
    pub relative_residual: Vec<f64>,
}

fn held(x: &[Vec<f64>], t: isize, j: usize) -> f64 {
    let last = x.len() as isize - 1;
    x[t.clamp(0, last) as usize][j]
}

impl MimoFir {
    fn width(&self) -> usize {
        self.back + self.ahead + 1
    }

    fn row(&self, x: &[Vec<f64>], t: usize) -> Vec<f64> {
        let mut r = Vec::with_capacity(self.outputs * self.width());
        for j in 0..self.outputs {
            for k in -(self.back as isize)..=(self.ahead as isize) {
                r.push(held(x, t as isize + k, j));
            }
        }
        r
    }

    /// `F(x)`: `u(0..N-1)` for `x(0..N)`.
    pub fn apply(&self, x: &[Vec<f64>]) -> Result<Vec<Vec<f64>>> {
        if x.len() < 2 || x.iter().any(|v| v.len() != self.outputs) {
            return Err(Error::InvalidParameter {
                name: "reference",
                reason: format!("needs at least 2 samples of {} outputs each", self.outputs),
            });
        }
        Ok((0..x.len() - 1)
            .map(|t| {
                let r = self.row(x, t);
                self.taps
                    .iter()
                    .map(|b| b.iter().zip(&r).map(|(a, c)| a * c).sum())
                    .collect()
            })
            .collect())
    }
}

/// Fits [`MimoFir`] from `y(0..N)` to `u(0..N-1)` (module docs).
pub fn fit_mimo_fir(y: &[Vec<f64>], u: &[Vec<f64>], back: usize, ahead: usize) -> Result<MimoFir> {
    let p = y.first().map_or(0, Vec::len);
    let m = u.first().map_or(0, Vec::len);
    let n = u.len();
    let w = back + ahead + 1;
    if y.len() != n + 1 || p == 0 || m == 0 {
        return Err(Error::DimensionMismatch {
            what: "outputs y(0..N) for inputs u(0..N-1)",
            expected: n + 1,
            found: y.len(),
        });
    }
    if n < 2 * p * w {
        return Err(Error::InvalidParameter {
            name: "feedforward",
            reason: format!("{n} samples cannot fit {} taps per input", p * w),
        });
    }
    let mut f = MimoFir {
        back,
        ahead,
        outputs: p,
        taps: Vec::with_capacity(m),
        relative_residual: Vec::with_capacity(m),
    };
    let rows: Vec<Vec<f64>> = (0..n).map(|t| f.row(y, t)).collect();
    let cols = p * w;
    let norms: Vec<f64> = (0..cols)
        .map(|c| {
            rows.iter()
                .map(|r| r[c] * r[c])
                .sum::<f64>()
                .sqrt()
                .max(f64::MIN_POSITIVE)
        })
        .collect();
    let a = Mat::from_fn(n, cols, |t, c| rows[t][c] / norms[c]);
    let qr = a.qr();
    for col in (0..m).map(|i| u.iter().map(|v| v[i]).collect::<Vec<f64>>()) {
        let b = Mat::from_fn(n, 1, |t, _| col[t]);
        let theta = qr.solve_lstsq(&b);
        let taps: Vec<f64> = (0..cols).map(|c| theta[(c, 0)] / norms[c]).collect();
        if !taps.iter().all(|v| v.is_finite()) {
            return Err(Error::Numerical("the feedforward fit is not finite"));
        }
        let (mut res, mut tot) = (0.0, 0.0);
        for (r, ut) in rows.iter().zip(&col) {
            let fit: f64 = taps.iter().zip(r).map(|(x, y)| x * y).sum();
            res += (ut - fit).powi(2);
            tot += ut * ut;
        }
        f.relative_residual
            .push(if tot > 0.0 { (res / tot).sqrt() } else { 0.0 });
        f.taps.push(taps);
    }
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Inputs made by a known filter from two outputs are fitted back to
    /// its taps, and the filter applied to the outputs gives the inputs.
    #[test]
    fn a_known_filter_is_recovered_exactly() {
        let n = 300;
        // A rich excitation (a deterministic pseudo-random sequence), so every
        // tap is identifiable.
        let y: Vec<Vec<f64>> = (0..=n)
            .map(|t| {
                let r = |a: usize, b: usize| ((t * a + b) % 97) as f64 / 97.0 - 0.5;
                vec![r(31, 7), r(57, 3)]
            })
            .collect();
        let truth = MimoFir {
            back: 1,
            ahead: 2,
            outputs: 2,
            taps: vec![
                vec![0.5, -1.0, 2.0, 0.25, 0.1, 0.0, -0.3, 0.7],
                vec![0.0, 0.2, -0.4, 1.5, -2.0, 1.0, 0.0, 0.3],
            ],
            relative_residual: vec![0.0, 0.0],
        };
        let u = truth.apply(&y).unwrap();
        let f = fit_mimo_fir(&y, &u, 1, 2).unwrap();
        for (a, b) in f.taps.iter().flatten().zip(truth.taps.iter().flatten()) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        assert!(f.relative_residual.iter().all(|r| *r < 1e-10));
        let e = fit_mimo_fir(&y[..10], &u[..9], 1, 2).unwrap_err();
        assert!(
            e.to_string()
                .contains("9 samples cannot fit 8 taps per input"),
            "{e}"
        );
    }
}

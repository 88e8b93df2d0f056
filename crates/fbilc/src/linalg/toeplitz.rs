//! Lower-triangular Toeplitz operators: causal convolutions applied without
//! forming the matrix.

use crate::error::{check_finite, check_len, Error, Result};
use faer::Mat;

/// Rows of `T^T y` computed together by
/// [`LowerToeplitz::apply_transpose_unchecked`].
const ROWS: usize = 8;

/// `T = toeplitz(h)`, lower triangular: `(T u)_i = sum_{j <= i} h_{i-j} u_j`.
#[derive(Debug, Clone, PartialEq)]
pub struct LowerToeplitz {
    h: Vec<f64>,
}

impl LowerToeplitz {
    /// The operator whose first column is `h`.
    pub fn new(h: Vec<f64>) -> Self {
        Self { h }
    }

    /// Size `N`.
    pub fn n(&self) -> usize {
        self.h.len()
    }

    /// The first column.
    pub fn first_column(&self) -> &[f64] {
        &self.h
    }

    /// The operator whose first column is `h`, checked: every entry finite
    /// and within [`crate::error::MAX_MAGNITUDE`].
    pub fn checked(h: Vec<f64>) -> Result<Self> {
        check_finite("Toeplitz first column", &h)?;
        Ok(Self { h })
    }

    /// `T u` (causal convolution, `O(N^2)`); errors unless `u` has `N`
    /// finite entries.
    pub fn apply(&self, u: &[f64]) -> Result<Vec<f64>> {
        check_len("operand of G_d", u, self.n())?;
        check_finite("operand of G_d", u)?;
        Ok(self.apply_unchecked(u))
    }

    /// `T u` for an operand the caller has checked.
    pub(crate) fn apply_unchecked(&self, u: &[f64]) -> Vec<f64> {
        debug_assert_eq!(u.len(), self.n());
        // y = sum_j u_j h[. - j]: axpys over contiguous slices vectorise well.
        let n = u.len();
        let mut y = vec![0.0; n];
        for (j, &uj) in u.iter().enumerate() {
            if uj != 0.0 {
                for (yi, hi) in y[j..].iter_mut().zip(&self.h[..n - j]) {
                    *yi += hi * uj;
                }
            }
        }
        y
    }

    /// `T^T y` (anti-causal convolution); errors unless `y` has `N` finite
    /// entries.
    pub fn apply_transpose(&self, y: &[f64]) -> Result<Vec<f64>> {
        check_len("operand of G_d^T", y, self.n())?;
        check_finite("operand of G_d^T", y)?;
        Ok(self.apply_transpose_unchecked(y))
    }

    /// `T^T y` for an operand the caller has checked.
    ///
    /// `(T^T y)_j = sum_{i >= 0} y_{j+i} h_i`, each summed in increasing `i`
    /// from `-0.0` (as `Iterator::sum` does): the result is bit for bit that
    /// of one dot product per row. Rows are taken [`ROWS`] at a time so that
    /// the sums advance together (`y_{j..j+ROWS}` times one `h_i` per step, a
    /// vector operation) instead of each waiting on its own add latency.
    pub(crate) fn apply_transpose_unchecked(&self, y: &[f64]) -> Vec<f64> {
        debug_assert_eq!(y.len(), self.n());
        let n = self.n();
        let h = &self.h;
        let mut x = vec![0.0; n];
        let mut j = 0;
        while j + ROWS <= n {
            let mut acc = [-0.0f64; ROWS];
            // Terms every row of the block has: i < n - j - (ROWS - 1).
            let common = n - j - (ROWS - 1);
            for (i, &hi) in h[..common].iter().enumerate() {
                let yy: &[f64; ROWS] = y[j + i..j + i + ROWS].try_into().expect("ROWS long");
                for k in 0..ROWS {
                    acc[k] += yy[k] * hi;
                }
            }
            for (k, a) in acc.iter_mut().enumerate() {
                for i in common..n - j - k {
                    *a += y[j + k + i] * h[i];
                }
                x[j + k] = *a;
            }
            j += ROWS;
        }
        for (jj, xj) in x.iter_mut().enumerate().skip(j) {
            *xj = y[jj..].iter().zip(&h[..n - jj]).map(|(a, b)| a * b).sum();
        }
        x
    }

    /// `T^{-1} y` by forward substitution (`O(N^2)`); errors when the
    /// diagonal `h_0` is zero.
    pub fn solve(&self, y: &[f64]) -> Result<Vec<f64>> {
        check_len("right-hand side of T^-1 y", y, self.n())?;
        let h0 = self.h.first().copied().unwrap_or(0.0);
        if h0 == 0.0 {
            return Err(Error::ZeroFirstMarkov { g1: h0 });
        }
        let n = self.n();
        let mut x = vec![0.0; n];
        for i in 0..n {
            let acc: f64 = (0..i).map(|j| self.h[i - j] * x[j]).sum();
            x[i] = (y[i] - acc) / h0;
        }
        Ok(x)
    }

    /// `T^{-T} y` by back substitution (`O(N^2)`).
    pub fn solve_transpose(&self, y: &[f64]) -> Result<Vec<f64>> {
        check_len("right-hand side of T^-T y", y, self.n())?;
        let h0 = self.h.first().copied().unwrap_or(0.0);
        if h0 == 0.0 {
            return Err(Error::ZeroFirstMarkov { g1: h0 });
        }
        let n = self.n();
        let mut x = vec![0.0; n];
        for j in (0..n).rev() {
            let acc: f64 = (j + 1..n).map(|i| self.h[i - j] * x[i]).sum();
            x[j] = (y[j] - acc) / h0;
        }
        Ok(x)
    }

    /// The dense matrix.
    pub fn dense(&self) -> Mat<f64> {
        let h = &self.h;
        Mat::from_fn(
            self.n(),
            self.n(),
            |i, j| if i >= j { h[i - j] } else { 0.0 },
        )
    }

    /// Largest singular value: `sqrt(lambda_max(T^T T))` from a dense
    /// symmetric eigensolve, accurate to unit roundoff for the largest value
    /// and faster than a dense SVD here; `O(N^3)`.
    pub fn spectral_norm(&self) -> Result<f64> {
        let n = self.n();
        if n == 0 {
            return Ok(0.0);
        }
        let d = self.dense();
        let ev = (d.transpose() * &d)
            .self_adjoint_eigenvalues(faer::Side::Lower)
            .map_err(|_| Error::Numerical("eigenvalues of T^T T did not converge"))?;
        Ok(ev[n - 1].max(0.0).sqrt())
    }
}

/// `(h * x)(t) = sum_j h_j x(t - j)` over `x`'s samples (`O(len(x) len(h))`).
pub fn causal_convolution(h: &[f64], x: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; x.len()];
    for (j, &hj) in h.iter().enumerate().take(x.len()) {
        if hj != 0.0 {
            for (yi, xi) in y[j..].iter_mut().zip(x) {
                *yi += hj * xi;
            }
        }
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// The blocked `T^T y` is bit for bit one dot product per row, at every
    /// length around the block size (the tails) and with signed zeros.
    #[test]
    fn blocked_transpose_is_the_row_dot_products_bit_for_bit() {
        for n in [0usize, 1, 2, 7, 8, 9, 15, 16, 17, 31, 100, 257] {
            let h: Vec<f64> = (0..n)
                .map(|i| 0.93f64.powi(i as i32) * (0.37 * i as f64 + 0.2).sin())
                .collect();
            let mut y: Vec<f64> = (0..n).map(|i| (1.3 * i as f64).cos() * 1e3).collect();
            if n > 3 {
                y[n - 1] = -0.0;
                y[n - 3] = 0.0;
            }
            let want: Vec<f64> = (0..n)
                .map(|j| y[j..].iter().zip(&h[..n - j]).map(|(a, b)| a * b).sum())
                .collect();
            let got = LowerToeplitz::new(h).apply_transpose_unchecked(&y);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "n = {n}");
        }
    }

    /// Reference: numpy.linalg.norm(T, 2), tools/reference_values.py.
    #[test]
    fn spectral_norm_matches_numpy() {
        for (n, r, want) in [
            (300usize, 0.9f64, 5.46242144712784),
            (500, -0.7, 2.3723168648423285),
        ] {
            let h: Vec<f64> = (0..n)
                .map(|i| r.powi(i as i32) * (0.3 * i as f64).cos())
                .collect();
            let t = LowerToeplitz::new(h);
            assert_relative_eq!(t.spectral_norm().unwrap(), want, max_relative = 1e-12);
        }
    }

    #[test]
    fn triangular_solves_invert_the_operator() {
        let t = LowerToeplitz::new(vec![0.5, 0.2, -0.1, 0.05, 0.3]);
        let x = [1.0, -2.0, 0.5, 3.0, -1.0];
        for (a, b) in t.solve(&t.apply(&x).unwrap()).unwrap().iter().zip(&x) {
            assert_relative_eq!(*a, *b, epsilon = 1e-12);
        }
        let xt = t.solve_transpose(&t.apply_transpose(&x).unwrap()).unwrap();
        for (a, b) in xt.iter().zip(&x) {
            assert_relative_eq!(*a, *b, epsilon = 1e-12);
        }
    }

    #[test]
    fn operator_equals_dense_matrix() {
        let t = LowerToeplitz::new(vec![1.0, 0.5, -0.25, 0.125]);
        let u = [1.0, -2.0, 3.0, 0.5];
        let d = t.dense();
        for (i, (a, b)) in t
            .apply(&u)
            .unwrap()
            .iter()
            .zip(t.apply_transpose(&u).unwrap())
            .enumerate()
        {
            let row: f64 = (0..4).map(|j| d[(i, j)] * u[j]).sum();
            let col: f64 = (0..4).map(|j| d[(j, i)] * u[j]).sum();
            assert_relative_eq!(*a, row, epsilon = 1e-15);
            assert_relative_eq!(b, col, epsilon = 1e-15);
        }
    }
}

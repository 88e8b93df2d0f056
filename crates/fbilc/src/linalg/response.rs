//! The frequency response of a small state space, `C (zI - A)^{-1} B + D`
//! at a point `z` of the complex plane.

use faer::linalg::solvers::Solve;
use faer::{c64, Mat};

/// `C (zI - A)^{-1} B + D` (NaN when `zI - A` is singular on the small path).
pub fn response(a: &Mat<f64>, b: &[f64], c: &[f64], d: f64, z: c64) -> c64 {
    let n = b.len();
    if n <= SMALL {
        return small_response(a, b, c, d, z);
    }
    let m = Mat::<c64>::from_fn(n, n, |i, j| {
        let diag = if i == j { z } else { c64::new(0.0, 0.0) };
        diag - c64::new(a[(i, j)], 0.0)
    });
    let bm = Mat::<c64>::from_fn(n, 1, |i, _| c64::new(b[i], 0.0));
    let x = m.partial_piv_lu().solve(&bm);
    (0..n).fold(c64::new(d, 0.0), |acc, i| {
        acc + c64::new(c[i], 0.0) * x[(i, 0)]
    })
}

/// Orders solved on the stack by [`small_response`].
pub(crate) const SMALL: usize = 8;

/// `C (zI - A)^{-1} B + D` for `n <= SMALL` by Gaussian elimination with
/// partial pivoting on a stack array. The margins evaluate `H` thousands of
/// times per PID on plants of order 1-5, where a heap-allocated LU costs
/// more than the arithmetic; same algorithm as the LU path (tested equal).
fn small_response(a: &Mat<f64>, b: &[f64], c: &[f64], d: f64, z: c64) -> c64 {
    let n = b.len();
    let zero = c64::new(0.0, 0.0);
    let x = small_solve(
        n,
        |i, j| if i == j { z } else { zero } - c64::new(a[(i, j)], 0.0),
        |i| c64::new(b[i], 0.0),
    );
    match x {
        Some(x) => (0..n).fold(c64::new(d, 0.0), |acc, i| acc + c64::new(c[i], 0.0) * x[i]),
        None => c64::new(f64::NAN, f64::NAN),
    }
}

/// Solves `M x = r` for `n <= SMALL` (`M` and `r` given entrywise) by
/// Gaussian elimination with partial pivoting on a stack array; `None`
/// when a pivot is zero. For the many small complex solves of a frequency
/// sweep, where a heap-allocated LU costs more than the arithmetic.
pub(crate) fn small_solve(
    n: usize,
    entry: impl Fn(usize, usize) -> c64,
    rhs: impl Fn(usize) -> c64,
) -> Option<[c64; SMALL]> {
    assert!(n <= SMALL, "small_solve is for n <= {SMALL}");
    let zero = c64::new(0.0, 0.0);
    let mut m = [[zero; SMALL + 1]; SMALL];
    for (i, row) in m.iter_mut().enumerate().take(n) {
        for (j, v) in row.iter_mut().enumerate().take(n) {
            *v = entry(i, j);
        }
        row[n] = rhs(i);
    }
    for k in 0..n {
        let p = (k..n)
            .max_by(|&x, &y| m[x][k].norm().total_cmp(&m[y][k].norm()))
            .unwrap_or(k);
        m.swap(k, p);
        let pivot = m[k][k];
        if pivot == zero {
            return None;
        }
        let (top, rest) = m.split_at_mut(k + 1);
        let pivot_row = &top[k];
        for row in rest.iter_mut().take(n - k - 1) {
            let f = row[k] / pivot;
            if f != zero {
                for (v, p) in row[k..=n].iter_mut().zip(&pivot_row[k..=n]) {
                    *v -= f * p;
                }
            }
        }
    }
    let mut x = [zero; SMALL];
    for i in (0..n).rev() {
        let mut v = m[i][n];
        for j in i + 1..n {
            v -= m[i][j] * x[j];
        }
        x[i] = v / m[i][i];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stack solve equals faer's LU on plants of order 1 to 8.
    #[test]
    fn small_response_equals_the_lu_path() {
        for n in 1..=SMALL {
            let a = Mat::from_fn(n, n, |i, j| 0.3 * ((i * 7 + j * 3) as f64).sin() / n as f64);
            let b: Vec<f64> = (0..n).map(|i| (i as f64 + 1.0).cos()).collect();
            let c: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin() + 0.1).collect();
            for w in [0.1, 3.0, 250.0] {
                let z = c64::new(0.0, w * 0.01).exp();
                let m = Mat::<c64>::from_fn(n, n, |i, j| {
                    let d = if i == j { z } else { c64::new(0.0, 0.0) };
                    d - c64::new(a[(i, j)], 0.0)
                });
                let bm = Mat::<c64>::from_fn(n, 1, |i, _| c64::new(b[i], 0.0));
                let x = m.partial_piv_lu().solve(&bm);
                let want = (0..n).fold(c64::new(0.3, 0.0), |acc, i| {
                    acc + c64::new(c[i], 0.0) * x[(i, 0)]
                });
                let got = small_response(&a, &b, &c, 0.3, z);
                assert!(
                    (got - want).norm() <= 1e-13 * want.norm().max(1.0),
                    "n = {n}: {got} vs {want}"
                );
            }
        }
    }
}

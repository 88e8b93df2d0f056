//! Signal and polynomial helpers shared by the IFT variants: filters,
//! polynomial products and sums in `z^-1`, zeros.

use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::Mat;

/// `y = (num / den)(q) x` with `q = z^-1`, zero initial conditions.
pub(super) fn filter(num: &[f64], den: &[f64], x: &[f64]) -> Vec<f64> {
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

pub(super) fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut c = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            c[i + j] += x * y;
        }
    }
    c
}

pub(super) fn poly_add(a: &[f64], b: &[f64]) -> Vec<f64> {
    (0..a.len().max(b.len()))
        .map(|i| a.get(i).copied().unwrap_or(0.0) + b.get(i).copied().unwrap_or(0.0))
        .collect()
}

/// Largest modulus of the zeros in `z` of `p(q) = p0 + p1 q + ...`, `q = 1/z`
/// (roots of `p0 z^m + p1 z^{m-1} + ...`, from the companion matrix).
pub(super) fn max_zero_modulus(p: &[f64]) -> Result<f64> {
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
    Ok(crate::plant::eigenvalues(&comp)?[0].norm())
}

/// `(1 - q)^k`.
pub(super) fn diff_pow(k: usize) -> Vec<f64> {
    (0..k).fold(vec![1.0], |acc, _| poly_mul(&acc, &[1.0, -1.0]))
}

pub(super) fn solve_small(h: &[Vec<f64>], g: &[f64]) -> Result<Vec<f64>> {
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

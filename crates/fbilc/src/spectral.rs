//! Extreme eigenvalues of symmetric operators by Lanczos, for `beta` (4.27)
//! and `cond(G_d)` without an `O(N^3)` decomposition; and [`dense_norm2`],
//! the 2-norm of a dense matrix at half an SVD's cost, for the dense
//! conditions (4.26)/(4.28) and the dense `beta` of a non-scalar `R`.
//!
//! ## Method
//! Symmetric Lanczos with full reorthogonalisation (two Gram-Schmidt
//! passes against every earlier Lanczos vector), from a fixed start vector
//! (a seeded, deterministic one: the same numbers on every machine). After
//! every few steps the tridiagonal `T_k` is diagonalised (`k x k`, cheap) and
//! the largest Ritz value `theta` with its Ritz vector's last component `s`
//! gives the residual `r = beta_k |s|`.
//!
//! **Stopping rule and error bound**: stop when `bound <= tol * theta`,
//! where `bound = min(r, r^2 / (gap - r))` and `gap` is the distance from
//! `theta` to the next Ritz value. For a symmetric operator there is an
//! eigenvalue within `r` of `theta` (Parlett, *The Symmetric Eigenvalue
//! Problem*, Thm. 4.5.1), and within `r^2 / gap` when the rest of the
//! spectrum is `gap` away (Kato-Temple, Thm. 11.7.1, with the Ritz gap as
//! its estimate, trusted only after 30 steps once the Ritz value has not
//! moved by more than `tol` over three checks); Ritz values approach the largest eigenvalue from below, so
//! `lambda_max` is in `[theta, theta + bound]`. A Lanczos
//! breakdown (`beta_k = 0`) means an invariant subspace was found and
//! `theta` is exact. Not converging within the iteration cap is an error
//! that says how far it got.
//!
//! Why Lanczos: each step is one operator application (`O(N^2)` for the
//! dense Toeplitz products and triangular solves, `O(N n^2)` matrix-free on
//! the Riccati path) and the extreme eigenvalues converge first; LOBPCG
//! would need a preconditioner, and inverse iteration one solve per step with
//! slow convergence on the clustered spectra of `M = G^T Q G + R + S`, which
//! shift-invert Lanczos (the largest eigenvalue of `M^{-1}`) separates.
//!
//! ## Status
//! Measured on the paper's loop (N = 1000): the top of `M^{-1}` is
//! clustered near `1 / (r + s)` and that of `G^-1 G^-T` near `1 /
//! sigma_min^2` (the weakly observable low frequencies), and plain Lanczos
//! with full reorthogonalisation reaches only 9e-7 and 4e-5 relative
//! residual in 400 steps. `beta` and `cond(G_d)` therefore still use the
//! dense decompositions; a thick-restart or block Lanczos is the next step.
//! The solver here is correct (tested against full decompositions) and is
//! kept as the base for it.
//!
//! ## References
//! - C. Lanczos, J. Res. Nat. Bur. Standards 45, 1950.
//! - B. N. Parlett, *The Symmetric Eigenvalue Problem*, SIAM 1998, Ch. 13.

use crate::error::{Error, Result};

/// An extreme eigenvalue with its error bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extreme {
    /// The Ritz value: `lambda_max` is in `[value, value + bound]`.
    pub value: f64,
    /// The residual bound (see the module docs).
    pub bound: f64,
    /// Lanczos steps taken.
    pub iterations: usize,
}

/// Stopping settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LanczosOptions {
    /// Relative residual to stop at.
    pub tol: f64,
    /// Most steps (also the most stored vectors).
    pub max_iter: usize,
}

impl Default for LanczosOptions {
    fn default() -> Self {
        Self {
            tol: 1e-12,
            max_iter: 400,
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `||X||_2 = sigma_max(X)` of a dense matrix, as `sqrt(lambda_max(X^T X))`:
/// one product and a symmetric eigensolve (its tridiagonal reduction is
/// `4/3 N^3` flops against the `8/3 N^3` of an SVD's bidiagonal one), about
/// half the time of `singular_values()` at N = 1000. Squaring costs the
/// largest singular value no accuracy: its relative error stays a few
/// `eps` (equal to the SVD to 1.5e-15 on the paper's (4.26), and tested
/// against it), unlike the smallest, whose square is lost below
/// `eps sigma_max^2`.
pub fn dense_norm2(x: faer::MatRef<'_, f64>) -> Result<f64> {
    if x.ncols() == 0 || x.nrows() == 0 {
        return Ok(0.0);
    }
    let gram = x.transpose() * x;
    let ev = gram
        .self_adjoint_eigenvalues(faer::Side::Lower)
        .map_err(|_| Error::Numerical("eigenvalues of X^T X did not converge"))?;
    Ok(ev[ev.len() - 1].max(0.0).sqrt())
}

/// A symmetric operator: `op(x, y)` writes `y = A x`.
pub type Operator<'a> = dyn FnMut(&[f64], &mut [f64]) -> Result<()> + 'a;

/// The largest eigenvalue of the symmetric positive semidefinite operator
/// `op` of size `n`.
pub fn largest_eigenvalue(
    n: usize,
    op: &mut Operator<'_>,
    opts: LanczosOptions,
) -> Result<Extreme> {
    if n == 0 {
        return Err(Error::InvalidParameter {
            name: "operator size",
            reason: "Lanczos needs n >= 1".into(),
        });
    }
    // A fixed start with every component non-zero (a 64-bit LCG, seed 1).
    let mut state: u64 = 1;
    let mut q: Vec<f64> = (0..n)
        .map(|_| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            1.0 + ((state >> 11) as f64 / (1u64 << 53) as f64)
        })
        .collect();
    let norm = dot(&q, &q).sqrt();
    q.iter_mut().for_each(|v| *v /= norm);
    let max_iter = opts.max_iter.min(n).max(1);
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(max_iter);
    let (mut alpha, mut beta) = (Vec::new(), Vec::new());
    let mut w = vec![0.0; n];
    let mut history: Vec<f64> = Vec::new();
    let mut last = Extreme {
        value: 0.0,
        bound: f64::INFINITY,
        iterations: 0,
    };
    for k in 0..max_iter {
        op(&q, &mut w)?;
        if let Some(i) = w.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "Lanczos operator output",
                index: i,
                value: w[i],
            });
        }
        let a = dot(&q, &w);
        alpha.push(a);
        basis.push(q.clone());
        for _ in 0..2 {
            for b in &basis {
                let c = dot(b, &w);
                w.iter_mut().zip(b).for_each(|(x, y)| *x -= c * y);
            }
        }
        let b = dot(&w, &w).sqrt();
        let breakdown = b <= 1e-14 * a.abs().max(f64::MIN_POSITIVE);
        let check = breakdown || k + 1 == max_iter || k < 8 || (k + 1) % 4 == 0;
        if check {
            let (theta, s, gap) = ritz_largest(&alpha, &beta)?;
            let r = b * s.abs();
            // Kato-Temple: with the rest of the spectrum at least `gap`
            // below, the error is at most r^2 / (gap - r) (Parlett Thm.
            // 11.7.1). The Ritz gap only estimates the true gap, so this is
            // trusted once the Ritz value has stopped moving (three checks
            // within tol) after at least 30 steps.
            let steady = history.len() >= 3
                && history[history.len() - 3..]
                    .iter()
                    .all(|h: &f64| (h - theta).abs() <= opts.tol * theta.abs());
            history.push(theta);
            let kato = if gap > r {
                r * r / (gap - r)
            } else {
                f64::INFINITY
            };
            let bound = if breakdown {
                0.0
            } else if k >= 30 && steady {
                r.min(kato)
            } else {
                r
            };
            last = Extreme {
                value: theta,
                bound,
                iterations: k + 1,
            };
            if breakdown || bound <= opts.tol * theta.abs() {
                return Ok(last);
            }
        }
        beta.push(b);
        q.iter_mut().zip(&w).for_each(|(x, y)| *x = y / b);
    }
    Err(Error::NotConverged {
        what: "the largest eigenvalue",
        iterations: last.iterations,
        value: last.value,
        bound: last.bound,
    })
}

/// The largest eigenvalue of the tridiagonal `T` (diagonal `alpha`,
/// off-diagonal `beta`), the last component of its eigenvector, and the gap
/// to the next Ritz value.
fn ritz_largest(alpha: &[f64], beta: &[f64]) -> Result<(f64, f64, f64)> {
    let k = alpha.len();
    let t = faer::Mat::from_fn(k, k, |i, j| {
        if i == j {
            alpha[i]
        } else if i == j + 1 {
            beta[j]
        } else if j == i + 1 {
            beta[i]
        } else {
            0.0
        }
    });
    let eig = t
        .self_adjoint_eigen(faer::Side::Lower)
        .map_err(|_| Error::Numerical("eigenvalues of the Lanczos tridiagonal did not converge"))?;
    let s = eig.S();
    let u = eig.U();
    let theta = s[k - 1];
    let gap = if k > 1 {
        theta - s[k - 2]
    } else {
        f64::INFINITY
    };
    Ok((theta, u[(k - 1, k - 1)], gap))
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;
    use proptest::prelude::*;

    fn dense_op(m: &Mat<f64>) -> impl FnMut(&[f64], &mut [f64]) -> Result<()> + '_ {
        move |x, y| {
            for (i, yi) in y.iter_mut().enumerate() {
                *yi = (0..x.len()).map(|j| m[(i, j)] * x[j]).sum();
            }
            Ok(())
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// `dense_norm2` equals the SVD's largest singular value to 1e-13
        /// relative on random rectangular matrices, including ones whose
        /// top singular values are clustered and ones of rank one.
        #[test]
        fn dense_norm2_is_the_largest_singular_value(rows in 1usize..60, cols in 1usize..60, seed in 0u64..1000, shape in 0u8..3) {
            let mut st = seed.wrapping_mul(2654435761).wrapping_add(7);
            let mut rnd = || { st = st.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (st >> 11) as f64 / (1u64 << 53) as f64 - 0.5 };
            let x = match shape {
                0 => Mat::from_fn(rows, cols, |_, _| rnd()),
                // Rank one.
                1 => { let u: Vec<f64> = (0..rows).map(|_| rnd()).collect(); let v: Vec<f64> = (0..cols).map(|_| rnd()).collect(); Mat::from_fn(rows, cols, |i, j| u[i] * v[j]) }
                // Orthogonal-ish columns of nearly equal norm: a clustered top.
                _ => { let q = Mat::from_fn(rows, cols, |_, _| rnd()).qr().compute_thin_Q(); let k = q.ncols(); Mat::from_fn(rows, k, |i, j| q[(i, j)] * (1.0 + 1e-9 * j as f64)) }
            };
            let want = x.singular_values().unwrap()[0];
            let got = dense_norm2(x.as_ref()).unwrap();
            prop_assert!((got - want).abs() <= 1e-13 * want.max(1e-300), "{got} vs {want}");
        }

        /// Equal to a full eigendecomposition to 1e-8 relative on random SPD
        /// matrices, including a cluster at the top.
        #[test]
        fn matches_the_full_decomposition(n in 5usize..80, seed in 0u64..1000, cluster in any::<bool>()) {
            let mut st = seed.wrapping_mul(2654435761).wrapping_add(1);
            let mut rnd = || { st = st.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (st >> 11) as f64 / (1u64 << 53) as f64 - 0.5 };
            let b = Mat::from_fn(n, n, |_, _| rnd());
            let mut m = b.transpose() * &b;
            if cluster {
                // Top eigenvalues 10, 10 - 1e-9, 10 - 2e-9 via a rank-3 bump.
                let ev = m.self_adjoint_eigen(faer::Side::Lower).unwrap();
                let u = ev.U();
                for (c, lam) in [(n - 1, 10.0), (n - 2, 10.0 - 1e-9), (n - 3, 10.0 - 2e-9)] {
                    for i in 0..n { for j in 0..n { m[(i, j)] += (lam - ev.S()[c]) * u[(i, c)] * u[(j, c)]; } }
                }
            }
            let want = m.self_adjoint_eigenvalues(faer::Side::Lower).unwrap()[n - 1];
            let got = largest_eigenvalue(n, &mut dense_op(&m), LanczosOptions::default()).unwrap();
            prop_assert!((got.value - want).abs() <= 1e-8 * want, "{got:?} vs {want}");
            prop_assert!(got.value <= want * (1.0 + 1e-12) && want <= got.value + got.bound + 1e-12 * want);
        }
    }
}

//! The dense 2-norm at half an SVD's cost, for the dense conditions
//! (4.26)/(4.28) and the dense `beta` of a non-scalar `R`.
//!
//! Extreme eigenvalues of the lifted matrices at any trial length are
//! counted, not decomposed: [`crate::linalg::inertia`].

use crate::error::{Error, Result};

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

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;
    use proptest::prelude::*;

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

    }
}

//! Norm-optimal ILC (3.1)-(3.6), dense lifted backend.
//!
//! Each trial minimises (3.1)
//! `J_{k+1} = ||e_{k+1}||_Q^2 + ||u_{k+1} - u_k||_R^2 + ||u_{k+1}||_S^2`
//! over the predicted error `e_{k+1} = e_k - G_d (u_{k+1} - u_k)`, whose
//! stationarity condition (3.9) is
//! `M u_{k+1} = (G_d^T Q G_d + R) u_k + G_d^T Q e_k` with
//! `M = G_d^T Q G_d + R + S`. Written as an increment,
//! `u_{k+1} = u_k + M^{-1} (G_d^T Q e_k - S u_k)`,
//! which is (3.5)-(3.6) (`L_u = M^{-1}(M - S)`, `L_e = M^{-1} G_d^T Q`) without
//! forming either gain or any inverse: `M` is Cholesky-factored once in
//! [`DenseNoilc::new`] and each update is two triangular solves.
//!
//! The convergence factor of Theorem 4.1 is `beta = ||L_u - L_e G_d||_2`
//! (4.6), equal by (4.27) to `||M^{-1} R||_2`; see [`DenseNoilc::beta`].
//!
//! ## References
//! - N. Amann, D. H. Owens, E. Rogers, "Iterative learning control for
//!   discrete-time systems with exponential rate of convergence", IEE Proc.
//!   Control Theory Appl. 143(2), 1996 (norm-optimal ILC).
//! - The paper, Theorem 3.1 and Theorem 4.1.

use crate::error::{check_finite, check_len, Error, Result};
use crate::ilc::Learner;
use crate::ilc::LiftedSystem;
use crate::ilc::{NoilcWeights, Weight};
use crate::plant::ClosedLoop;
use faer::linalg::solvers::{Llt, Solve};
use faer::{Col, Mat, Side};

/// NOILC on the dense lifted model: `M` factored once by Cholesky.
#[derive(Debug)]
pub struct DenseNoilc {
    lifted: LiftedSystem,
    weights: NoilcWeights,
    /// `M`; only its lower triangle is meaningful when `Q` is scalar.
    m: Mat<f64>,
    llt: Llt<f64>,
}

impl DenseNoilc {
    /// Validates the weights, forms `M = G_d^T Q G_d + R + S` and factors it.
    pub fn new(lifted: LiftedSystem, weights: NoilcWeights) -> Result<Self> {
        let n = lifted.n();
        weights.validate(n)?;
        let mut m = match &weights.q {
            Weight::Scalar(q) => toeplitz_gram(lifted.markov(), *q),
            Weight::Diagonal(q) => {
                let g = lifted.dense();
                let qg = Mat::from_fn(n, n, |i, j| q[i] * g[(i, j)]);
                g.transpose() * qg
            }
            Weight::Dense(q) => {
                let g = lifted.dense();
                g.transpose() * (q * &g)
            }
        };
        weights.r.add_to(&mut m);
        weights.s.add_to(&mut m);
        for j in 0..n {
            for i in j..n {
                if !m[(i, j)].is_finite() {
                    return Err(Error::Numerical(
                        "G_d^T Q G_d + R + S overflowed: the weights or the model are mis-scaled",
                    ));
                }
            }
        }
        let llt = m.llt(Side::Lower).map_err(|_| Error::NotPositiveDefinite)?;
        Ok(Self {
            lifted,
            weights,
            m,
            llt,
        })
    }

    /// The learner for `loop_` tracking `y_d(0..N)`: lifts the loop
    /// ([`LiftedSystem::from_loop`], shifted by the relative degree `r`) and
    /// factors `M`; the weights are those of the lifted window (`N - r + 1`
    /// samples, see [`crate::ilc::backend::window_weights`]). The same face as
    /// [`crate::ilc::RiccatiNoilc::from_loop`].
    pub fn from_loop(loop_: &ClosedLoop, y_d: &[f64], weights: NoilcWeights) -> Result<Self> {
        Self::new(LiftedSystem::from_loop(loop_, y_d)?, weights)
    }

    /// The lifted model the learner uses.
    pub fn lifted(&self) -> &LiftedSystem {
        &self.lifted
    }

    /// `G_d^T Q G_d`, recovered from the stored `M` without a product.
    pub fn gtqg(&self) -> Mat<f64> {
        let n = self.n();
        let mut rs = self.weights.r.to_dense(n);
        self.weights.s.add_to(&mut rs);
        // M may hold only its lower triangle (see toeplitz_gram).
        Mat::from_fn(n, n, |i, j| {
            let (i, j) = if i >= j { (i, j) } else { (j, i) };
            self.m[(i, j)] - rs[(i, j)]
        })
    }

    /// `X <- M^{-1} X` for a block of right-hand sides; errors unless `X`
    /// has `N` rows.
    pub fn solve_in_place(&self, x: faer::MatMut<'_, f64>) -> Result<()> {
        if x.nrows() != self.n() {
            return Err(Error::DimensionMismatch {
                what: "right-hand sides of M^-1 X (rows)",
                expected: self.n(),
                found: x.nrows(),
            });
        }
        self.llt.solve_in_place(x);
        Ok(())
    }

    /// `M^{-1} x` using the stored factorisation; errors unless `x` has `N`
    /// finite entries.
    pub fn solve(&self, x: &[f64]) -> Result<Vec<f64>> {
        check_len("right-hand side of M^-1 x", x, self.n())?;
        check_finite("right-hand side of M^-1 x", x)?;
        Ok(self.solve_unchecked(x))
    }

    fn solve_unchecked(&self, x: &[f64]) -> Vec<f64> {
        let mut col = Col::from_fn(x.len(), |i| x[i]);
        self.llt.solve_in_place(col.as_mat_mut());
        col.iter().copied().collect()
    }

    /// The convergence factor `beta = ||(G_d^T Q G_d + R + S)^{-1} R||_2` of
    /// (4.6)/(4.27). `beta < 1` guarantees the geometric decay of Theorem 4.1.
    ///
    /// For `R = r I` this is `r / lambda_min(M)` (M is symmetric), from a
    /// symmetric eigenvalue solve; otherwise the largest singular value of
    /// `M^{-1} R`. Both are `O(N^3)`; [`crate::ilc::convergence`] counts
    /// `beta` at any `N` instead (scalar `R`).
    pub fn beta(&self) -> Result<f64> {
        let n = self.n();
        if let Some(r) = self.weights.r.as_scalar() {
            let ev = self
                .m
                .self_adjoint_eigenvalues(Side::Lower)
                .map_err(|_| Error::Numerical("eigenvalues of M did not converge"))?;
            return Ok(r / ev[0]);
        }
        let mut x = self.weights.r.to_dense(n);
        self.llt.solve_in_place(x.as_mut());
        crate::linalg::dense_norm2(x.as_ref())
    }
}

/// The lower triangle of `q G^T G` for the lower-triangular Toeplitz `G` of
/// `h`, in `O(N^2)` instead of a general `O(N^3)` product (the upper
/// triangle is left zero: Cholesky and the symmetric eigensolver read the
/// lower one). With `T = G^T G`, `T[i][j] = T[i+1][j+1] + h[N-1-i] h[N-1-j]`:
/// the two sums differ only by their last term. Columns are filled from the
/// last one backwards, each from the next, over contiguous slices.
pub fn toeplitz_gram(h: &[f64], q: f64) -> Mat<f64> {
    let n = h.len();
    let mut t = Mat::<f64>::zeros(n, n);
    for j in (0..n).rev() {
        let (left, right) = t.as_mut().split_at_col_mut(j + 1);
        let col = left
            .col_mut(j)
            .try_as_col_major_mut()
            .expect("contiguous")
            .as_slice_mut();
        let hj = q * h[n - 1 - j];
        if j + 1 < n {
            let next = right
                .col(0)
                .try_as_col_major()
                .expect("contiguous")
                .as_slice();
            for i in j..n - 1 {
                col[i] = next[i + 1] + hj * h[n - 1 - i];
            }
        } else {
            for i in j..n - 1 {
                col[i] = hj * h[n - 1 - i];
            }
        }
        col[n - 1] = hj * h[0];
    }
    t
}

impl Learner for DenseNoilc {
    fn n(&self) -> usize {
        self.lifted.n()
    }

    fn update(&self, u_ff: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        let n = self.n();
        check_len("feedforward u_ff", u_ff, n)?;
        check_len("lifted error e", e, n)?;
        check_finite("feedforward u_ff", u_ff)?;
        check_finite("lifted error e", e)?;
        let gtqe = self
            .lifted
            .apply_transpose_unchecked(&self.weights.q.apply_unchecked(e));
        let su = self.weights.s.apply_unchecked(u_ff);
        let rhs: Vec<f64> = gtqe.iter().zip(&su).map(|(a, b)| a - b).collect();
        let step = self.solve_unchecked(&rhs);
        let next: Vec<f64> = u_ff.iter().zip(&step).map(|(u, du)| u + du).collect();
        check_finite("NOILC update", &next)?;
        Ok(next)
    }

    fn weights(&self) -> &NoilcWeights {
        &self.weights
    }

    fn relative_degree(&self) -> usize {
        self.lifted.relative_degree()
    }
}

#[cfg(test)]
#[allow(clippy::excessive_precision)] // reference values pasted as printed
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn small_lifted() -> LiftedSystem {
        let n = 40;
        let markov: Vec<f64> = (0..n).map(|i| 0.3 * 0.9f64.powi(i) + 0.05).collect();
        let d: Vec<f64> = (0..n).map(|i| (i as f64 * 0.1).sin()).collect();
        LiftedSystem::from_parts(markov, d, 0.01).unwrap()
    }

    fn explicit_gains(l: &DenseNoilc) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let n = l.n();
        let g = l.lifted().dense();
        let q = l.weights().q.to_dense(n);
        let gtqg = g.transpose() * (&q * &g);
        let mut lu = &gtqg + l.weights().r.to_dense(n);
        l.llt.solve_in_place(lu.as_mut());
        let mut le = g.transpose() * &q;
        l.llt.solve_in_place(le.as_mut());
        (lu, le, g)
    }

    /// The increment form equals (3.5)-(3.6) with explicitly formed L_u, L_e.
    #[test]
    fn update_equals_theorem_3_1_gains() {
        let weights = NoilcWeights {
            q: Weight::Diagonal((0..40).map(|i| 1.0 + 0.01 * i as f64).collect()),
            r: Weight::Scalar(0.1),
            s: Weight::Scalar(0.01),
        };
        let l = DenseNoilc::new(small_lifted(), weights).unwrap();
        let (lu, le, _) = explicit_gains(&l);
        let u: Vec<f64> = (0..40).map(|i| (i as f64 * 0.3).cos()).collect();
        let e: Vec<f64> = (0..40).map(|i| (i as f64 * 0.2).sin()).collect();
        let next = l.update(&u, &e).unwrap();
        for i in 0..40 {
            let expect: f64 = (0..40).map(|j| lu[(i, j)] * u[j] + le[(i, j)] * e[j]).sum();
            assert_relative_eq!(next[i], expect, epsilon = 1e-10);
        }
    }

    #[test]
    fn toeplitz_gram_equals_the_dense_product() {
        let l = small_lifted();
        let g = l.dense();
        let direct = g.transpose() * &g;
        let fast = toeplitz_gram(l.markov(), 1.0);
        for j in 0..l.n() {
            for i in j..l.n() {
                assert_relative_eq!(
                    fast[(i, j)],
                    direct[(i, j)],
                    max_relative = 1e-12,
                    epsilon = 1e-14
                );
            }
        }
    }

    /// beta by (4.27) equals ||L_u - L_e G_d||_2 of (4.6), for scalar and
    /// non-scalar R.
    #[test]
    fn beta_two_ways() {
        for r in [
            Weight::Scalar(0.1),
            Weight::Diagonal((0..40).map(|i| 0.05 + 0.002 * i as f64).collect()),
        ] {
            let weights = NoilcWeights {
                q: Weight::Scalar(1.0),
                r,
                s: Weight::Scalar(0.01),
            };
            let l = DenseNoilc::new(small_lifted(), weights).unwrap();
            let (lu, le, g) = explicit_gains(&l);
            let direct = (&lu - &le * &g).singular_values().unwrap()[0];
            assert_relative_eq!(l.beta().unwrap(), direct, max_relative = 1e-9);
            assert!(l.beta().unwrap() < 1.0);
        }
    }

    #[test]
    fn singular_m_is_an_error() {
        let weights = NoilcWeights {
            q: Weight::Scalar(0.0),
            r: Weight::Scalar(0.0),
            s: Weight::Scalar(0.0),
        };
        let err = DenseNoilc::new(small_lifted(), weights).unwrap_err();
        assert_eq!(err, Error::NotPositiveDefinite);
    }

    #[test]
    fn update_checks_its_inputs() {
        let l = DenseNoilc::new(small_lifted(), NoilcWeights::paper()).unwrap();
        assert_eq!(
            l.update(&[0.0; 3], &[0.0; 40]).unwrap_err().to_string(),
            "feedforward u_ff: expected 40 entries, found 3"
        );
        let mut e = vec![0.0; 40];
        e[7] = f64::NAN;
        assert_eq!(
            l.update(&[0.0; 40], &e).unwrap_err().to_string(),
            "lifted error e: entry 7 is NaN, values must be finite"
        );
    }
}

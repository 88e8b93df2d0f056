//! Weighting matrices `Q`, `R`, `S` of the NOILC cost (3.1).
//!
//! A weight is a scalar times the identity, a per-sample diagonal, or a dense
//! symmetric matrix. All three must be positive semidefinite; the NOILC
//! update additionally needs `G_d^T Q G_d + R + S` positive definite.

use crate::error::{check_finite, check_len, Error, Result};
use faer::{Mat, Side};

/// Refuses non-zero entries below `1 / MAX_MAGNITUDE` in magnitude: with
/// them the products that form `M` underflow to subnormals, where the
/// eigen/Cholesky problem is meaningless (zero is fine).
fn check_tiny(name: &'static str, w: &[f64]) -> Result<()> {
    let tiny = 1.0 / crate::error::MAX_MAGNITUDE;
    match w.iter().position(|v| *v != 0.0 && v.abs() < tiny) {
        Some(i) => Err(Error::InvalidWeight {
            name,
            requirement: "zero or of magnitude at least 1e-150",
            detail: format!("entry {i} is {:e}", w[i]),
        }),
        None => Ok(()),
    }
}

/// One weighting matrix over the `N` lifted samples.
#[derive(Debug, Clone, PartialEq)]
pub enum Weight {
    /// `w I`.
    Scalar(f64),
    /// `diag(w_1..w_N)`: time-varying weights.
    Diagonal(Vec<f64>),
    /// A dense symmetric `N x N` matrix.
    Dense(Mat<f64>),
}

impl Weight {
    /// A dense weight from its rows; errors unless they form a square matrix.
    /// Symmetry and definiteness are checked by [`Weight::validate`].
    pub fn dense_from_rows(rows: &[Vec<f64>]) -> Result<Self> {
        let n = rows.len();
        for (i, r) in rows.iter().enumerate() {
            if r.len() != n {
                return Err(Error::InvalidWeight {
                    name: "dense weight",
                    requirement: "a square matrix",
                    detail: format!("row {i} has {} entries, expected {n}", r.len()),
                });
            }
        }
        Ok(Weight::Dense(Mat::from_fn(n, n, |i, j| rows[i][j])))
    }

    /// Checks size, finiteness, symmetry and positive semidefiniteness.
    pub fn validate(&self, name: &'static str, n: usize) -> Result<()> {
        let negative = |detail: String| Error::InvalidWeight {
            name,
            requirement: "positive semidefinite",
            detail,
        };
        match self {
            Weight::Scalar(w) => {
                check_finite(name, &[*w])?;
                if *w < 0.0 {
                    return Err(negative(format!("the scalar weight is {w}")));
                }
                check_tiny(name, &[*w])?;
            }
            Weight::Diagonal(w) => {
                check_len(name, w, n)?;
                check_finite(name, w)?;
                if let Some(i) = w.iter().position(|v| *v < 0.0) {
                    return Err(negative(format!("diagonal entry {i} is {}", w[i])));
                }
                check_tiny(name, w)?;
            }
            Weight::Dense(m) => {
                if m.nrows() != n || m.ncols() != n {
                    return Err(Error::InvalidWeight {
                        name,
                        requirement: "an N x N matrix",
                        detail: format!("N = {n}, got {} x {}", m.nrows(), m.ncols()),
                    });
                }
                let mut max = 0.0f64;
                for i in 0..n {
                    for j in 0..n {
                        let v = m[(i, j)];
                        if !v.is_finite() {
                            return Err(Error::NonFinite {
                                what: name,
                                index: i * n + j,
                                value: v,
                            });
                        }
                        max = max.max(v.abs());
                    }
                }
                for i in 0..n {
                    for j in 0..i {
                        if (m[(i, j)] - m[(j, i)]).abs() > 1e-12 * max {
                            return Err(Error::InvalidWeight {
                                name,
                                requirement: "symmetric",
                                detail: format!(
                                    "entry ({i}, {j}) = {} but ({j}, {i}) = {}",
                                    m[(i, j)],
                                    m[(j, i)]
                                ),
                            });
                        }
                    }
                }
                let ev = m
                    .self_adjoint_eigenvalues(Side::Lower)
                    .map_err(|_| Error::Numerical("eigenvalues of a weight did not converge"))?;
                let min = ev[0];
                if min < -1e-12 * max * n as f64 {
                    return Err(negative(format!("its smallest eigenvalue is {min:e}")));
                }
            }
        }
        Ok(())
    }

    /// The scalar `w` when the weight is `w I`.
    pub fn as_scalar(&self) -> Option<f64> {
        match self {
            Weight::Scalar(w) => Some(*w),
            _ => None,
        }
    }

    /// The diagonal when the weight is diagonal (scalar included).
    pub fn diagonal(&self, n: usize) -> Option<Vec<f64>> {
        match self {
            Weight::Scalar(w) => Some(vec![*w; n]),
            Weight::Diagonal(w) => Some(w.clone()),
            Weight::Dense(_) => None,
        }
    }

    /// Size of the weight: `Some(N)` for a diagonal or dense weight, `None`
    /// for `w I` (any size).
    pub fn size(&self) -> Option<usize> {
        match self {
            Weight::Scalar(_) => None,
            Weight::Diagonal(w) => Some(w.len()),
            Weight::Dense(m) => Some(m.nrows()),
        }
    }

    /// `W x`; errors when `x` does not have the weight's size.
    pub fn apply(&self, x: &[f64]) -> Result<Vec<f64>> {
        if let Some(n) = self.size() {
            check_len("operand of a weight", x, n)?;
        }
        Ok(self.apply_unchecked(x))
    }

    /// `W x` for an operand of the right size.
    pub(crate) fn apply_unchecked(&self, x: &[f64]) -> Vec<f64> {
        match self {
            Weight::Scalar(w) => x.iter().map(|v| w * v).collect(),
            Weight::Diagonal(w) => x.iter().zip(w).map(|(v, w)| w * v).collect(),
            Weight::Dense(m) => (0..x.len())
                .map(|i| (0..x.len()).map(|j| m[(i, j)] * x[j]).sum())
                .collect(),
        }
    }

    /// `x^T W x`; errors when `x` does not have the weight's size.
    pub fn quadratic(&self, x: &[f64]) -> Result<f64> {
        Ok(self.apply(x)?.iter().zip(x).map(|(a, b)| a * b).sum())
    }

    /// `m += W`.
    pub(crate) fn add_to(&self, m: &mut Mat<f64>) {
        let n = m.nrows();
        match self {
            Weight::Scalar(w) => (0..n).for_each(|i| m[(i, i)] += w),
            Weight::Diagonal(w) => (0..n).for_each(|i| m[(i, i)] += w[i]),
            Weight::Dense(d) => {
                for j in 0..n {
                    for i in 0..n {
                        m[(i, j)] += d[(i, j)];
                    }
                }
            }
        }
    }

    /// The weight on the `len` samples from `start` (the lifted window of a
    /// plant with relative degree `r > 1`, see [`crate::ilc::lifted`]): a scalar
    /// is unchanged, a diagonal or dense weight is cut to that window.
    /// Errors when the window does not fit.
    pub fn window(&self, start: usize, len: usize) -> Result<Weight> {
        if let Some(n) = self.size() {
            if start + len > n {
                return Err(Error::DimensionMismatch {
                    what: "weight window (start + length)",
                    expected: n,
                    found: start + len,
                });
            }
        }
        Ok(match self {
            Weight::Scalar(w) => Weight::Scalar(*w),
            Weight::Diagonal(w) => Weight::Diagonal(w[start..start + len].to_vec()),
            Weight::Dense(m) => {
                Weight::Dense(Mat::from_fn(len, len, |i, j| m[(start + i, start + j)]))
            }
        })
    }

    /// `W` as a dense matrix.
    pub fn to_dense(&self, n: usize) -> Mat<f64> {
        let mut m = Mat::zeros(n, n);
        self.add_to(&mut m);
        m
    }
}

/// The weights `Q`, `R`, `S` of (3.1).
#[derive(Debug, Clone, PartialEq)]
pub struct NoilcWeights {
    /// Error weight.
    pub q: Weight,
    /// Weight on the trial-to-trial change of the feedforward.
    pub r: Weight,
    /// Weight on the feedforward itself.
    pub s: Weight,
}

/// The default weights, the paper's (Section 5.2): `Q = I, R = 0.1 I,
/// S = 0.01 I`. The one definition: an experiment file without `[weights]`
/// (or without one of its keys) and the Python `Noilc` use these.
impl Default for NoilcWeights {
    fn default() -> Self {
        Self::paper()
    }
}

impl NoilcWeights {
    /// Section 5.2: `Q = I, R = 0.1 I, S = 0.01 I`.
    pub fn paper() -> Self {
        Self {
            q: Weight::Scalar(1.0),
            r: Weight::Scalar(0.1),
            s: Weight::Scalar(0.01),
        }
    }

    /// Validates all three for `n` lifted samples.
    pub fn validate(&self, n: usize) -> Result<()> {
        self.q.validate("Q", n)?;
        self.r.validate("R", n)?;
        self.s.validate("S", n)
    }

    /// The cost (3.1) of a feedforward `u` that produced the lifted error `e`,
    /// after the previous feedforward `u_prev`; errors unless the three have
    /// one length that fits the weights and every entry is finite.
    pub fn cost(&self, e: &[f64], u: &[f64], u_prev: &[f64]) -> Result<f64> {
        check_len("feedforward u_ff", u, e.len())?;
        check_len("previous feedforward u_prev", u_prev, e.len())?;
        check_finite("lifted error e", e)?;
        check_finite("feedforward u_ff", u)?;
        check_finite("previous feedforward u_prev", u_prev)?;
        let du: Vec<f64> = u.iter().zip(u_prev).map(|(a, b)| a - b).collect();
        Ok(self.q.quadratic(e)? + self.r.quadratic(&du)? + self.s.quadratic(u)?)
    }
}

#[cfg(test)]
#[allow(clippy::excessive_precision)] // reference values pasted as printed
mod tests {
    use super::*;

    #[test]
    fn weights_must_be_psd_and_sized() {
        assert_eq!(
            Weight::Scalar(-0.1)
                .validate("R", 3)
                .unwrap_err()
                .to_string(),
            "weight R is not positive semidefinite: the scalar weight is -0.1"
        );
        assert_eq!(
            Weight::Diagonal(vec![1.0, -2.0, 1.0])
                .validate("Q", 3)
                .unwrap_err()
                .to_string(),
            "weight Q is not positive semidefinite: diagonal entry 1 is -2"
        );
        assert_eq!(
            Weight::Diagonal(vec![1.0])
                .validate("Q", 3)
                .unwrap_err()
                .to_string(),
            "Q: expected 3 entries, found 1"
        );
        let asym = Mat::from_fn(2, 2, |i, j| if i == 0 && j == 1 { 1.0 } else { 0.0 });
        assert_eq!(
            Weight::Dense(asym)
                .validate("S", 2)
                .unwrap_err()
                .to_string(),
            "weight S is not symmetric: entry (1, 0) = 0 but (0, 1) = 1"
        );
        let indefinite = Mat::from_fn(2, 2, |i, j| if i == j { 1.0 } else { 2.0 });
        assert_eq!(
            Weight::Dense(indefinite)
                .validate("S", 2)
                .unwrap_err()
                .to_string(),
            "weight S is not positive semidefinite: its smallest eigenvalue is -1e0"
        );
        Weight::Dense(Mat::identity(2, 2)).validate("S", 2).unwrap();
    }

    #[test]
    fn apply_and_quadratic_agree_across_forms() {
        let x = [1.0, -2.0, 0.5];
        let forms = [
            Weight::Scalar(0.3),
            Weight::Diagonal(vec![0.3; 3]),
            Weight::Dense(Weight::Scalar(0.3).to_dense(3)),
        ];
        for w in &forms {
            assert!((w.quadratic(&x).unwrap() - 0.3 * 5.25).abs() < 1e-15);
            assert!(w.size().is_none() || w.quadratic(&x[..2]).is_err());
        }
    }
}

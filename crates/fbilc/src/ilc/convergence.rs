//! Convergence figures of a NOILC problem at any trial length: `beta`
//! (4.6)/(4.27), `rho(M^{-1} R)` and `cond(G_d)`, counted on the loop's
//! state space ([`crate::linalg::inertia`]) instead of decomposing the
//! dense lifted matrices; and the dense `||M^{-1} R||` of a non-scalar `R`
//! where the dense backend fits.
//!
//! `beta = ||(G^T Q G + R + S)^{-1} R||_2` is Theorem 4.1's factor: below 1
//! the update (3.5) is a contraction and the error converges geometrically.

use super::backend::NoilcLearner;
use super::learner::Learner;
use super::weights::NoilcWeights;
use crate::error::Result;
use crate::linalg::inertia::{Bracket, Diag, LiftedSs, TOL};
use crate::plant::ClosedLoop;

/// Largest `N` for which the dense `||M^{-1} R||` of a non-scalar `R` is
/// computed (an `O(N^3)` SVD).
pub const BETA_MAX_N: usize = 4000;

/// `beta` (4.6)/(4.27) and `cond(G_d)` of a lifted NOILC problem, each
/// with its bracket, or why it is missing.
#[derive(Debug, Clone)]
pub struct LoopSpectrum {
    /// `beta = r / lambda_min(G^T Q G + R + S)` for a scalar `R`.
    pub beta: std::result::Result<Bracket, String>,
    /// `cond(G_d) = sigma_max / sigma_min`.
    pub cond: std::result::Result<Bracket, String>,
}

/// The lifted `G_d` of a loop in state-space form, ready to be counted.
#[derive(Debug, Clone, PartialEq)]
pub struct CountedLoop {
    sys: LiftedSs,
}

impl CountedLoop {
    /// The lifted `G_d` of `loop_` over the window of [`crate::ilc::lifted`]:
    /// `N + 1 - r` samples for a reference of `N + 1`, shifted by the
    /// relative degree `r` (`z_t = y(t + r)` from `u_ff(t)`).
    pub fn from_loop(loop_: &ClosedLoop, y_d: &[f64]) -> Result<Self> {
        crate::error::check_reference_len(y_d)?;
        let n = y_d.len() - 1;
        let r = loop_.relative_degree(n)?;
        let sys = loop_.augmented().shifted(r);
        let ns = sys.b_ff.len();
        let a: Vec<f64> = (0..ns * ns).map(|k| sys.a[(k / ns, k % ns)]).collect();
        // y(t + 1) = c xi(t + 1) = (c A) xi(t) + (c B) u(t).
        let c: Vec<f64> = (0..ns)
            .map(|j| (0..ns).map(|m| sys.c[m] * a[m * ns + j]).sum())
            .collect();
        let d = sys.c.iter().zip(&sys.b_ff).map(|(c, b)| c * b).sum();
        Ok(Self {
            sys: LiftedSs {
                a,
                b: sys.b_ff.clone(),
                c,
                d,
                n: n + 1 - r,
            },
        })
    }

    /// The lifted system itself.
    pub fn system(&self) -> &LiftedSs {
        &self.sys
    }

    /// `beta` and `cond(G_d)` for the weights `w` by counting, to `tol`
    /// relative. `beta` needs a scalar `R` and diagonal `Q >= 0` and `S`
    /// (the norm `||M^{-1} R||` of a non-scalar `R` is not a single
    /// eigenvalue); `cond` needs nothing but `G_d`.
    pub fn spectrum(&self, w: &NoilcWeights, tol: f64) -> LoopSpectrum {
        // The searches are independent: run them side by side. The order
        // decides the split on two threads: this thread runs sigma_min (the
        // longest, through the inverse system) while another takes beta and
        // then sigma_max (`rayon::join` offers its second task, and
        // `extreme_singular_values` its sigma_max, to idle threads).
        let (cond, beta) = rayon::join(
            || self.sys.condition_number(tol).map_err(|e| e.to_string()),
            || self.beta(w, tol),
        );
        LoopSpectrum { beta, cond }
    }

    /// `beta = r / lambda_min(G^T Q G + R + S)` (4.6)/(4.27) for a scalar
    /// `R = r I` and diagonal `Q >= 0`, `S`, bracketed to `tol`; otherwise
    /// why it cannot be counted.
    pub fn beta(&self, w: &NoilcWeights, tol: f64) -> std::result::Result<Bracket, String> {
        let n = self.sys.n;
        match (w.r.as_scalar(), w.q.diagonal(n), w.s.diagonal(n)) {
            (Some(r), Some(q), Some(s)) => {
                let rho: Vec<f64> = s.iter().map(|s| r + s).collect();
                self.sys
                    .smallest(Diag::PerSample(&q), Diag::PerSample(&rho), tol)
                    .map(|b| Bracket {
                        lo: r / b.hi,
                        hi: r / b.lo,
                        sweeps: b.sweeps,
                    })
                    .map_err(|e| e.to_string())
            }
            (None, _, _) => {
                Err("R is not a scalar: beta = ||M^-1 R|| needs the dense backend".into())
            }
            _ => Err("Q or S is a dense matrix: beta needs the dense backend".into()),
        }
    }

    /// `rho(M^{-1} R)`, `M = G^T Q G + R + S`, for diagonal `Q, R, S >= 0`
    /// (per-sample), bracketed to `tol` relative.
    ///
    /// `M^{-1} R` is self-adjoint in the `M` inner product, so this is also
    /// its `M`-norm: `rho < 1` makes the update `u_{k+1} = M^{-1}(R u_k +
    /// ...)` (3.5) a contraction in `||.||_M` for any diagonal `R`. For
    /// `R = r I` it equals `beta = ||M^{-1} R||_2` (4.27).
    pub fn beta_m(&self, w: &NoilcWeights, tol: f64) -> Result<Bracket> {
        let n = self.sys.n;
        let dense = || crate::Error::InvalidWeight {
            name: "Q, R, S",
            requirement: "scalar or diagonal to be counted",
            detail: "a dense matrix weight needs the dense backend's SVD".into(),
        };
        let (q, r, s) = (
            w.q.diagonal(n).ok_or_else(dense)?,
            w.r.diagonal(n).ok_or_else(dense)?,
            w.s.diagonal(n).ok_or_else(dense)?,
        );
        self.sys.generalised_largest(&q, &r, &s, tol)
    }
}

/// `beta` (4.6)/(4.27): the counted value, or for a non-scalar `R` the
/// dense `||M^{-1} R||` (dense backend, `N <= BETA_MAX_N`), or `None`;
/// `notes` says which and why.
pub fn beta_or_dense(
    counted: std::result::Result<Bracket, String>,
    learner: &NoilcLearner,
    notes: &mut Vec<String>,
) -> Result<Option<f64>> {
    Ok(match (counted, learner.unconstrained()) {
        (Ok(b), _) => Some(b.value()),
        (Err(_), NoilcLearner::Dense(l)) if l.n() <= BETA_MAX_N => {
            notes.push("beta = ||M^-1 R|| from a dense SVD (R is not a scalar)".into());
            Some(l.beta()?)
        }
        (Err(why), _) => {
            notes.push(format!("beta not computed: {why}"));
            None
        }
    })
}

/// `beta` (4.6)/(4.27) of `learner` (its weights, on its lifted window) for
/// `nominal` tracking `y_d`, counted at any `N`, with notes on how or why
/// not.
pub fn convergence_factor(
    nominal: &ClosedLoop,
    y_d: &[f64],
    learner: &NoilcLearner,
) -> Result<(Option<f64>, Vec<String>)> {
    let counted = CountedLoop::from_loop(nominal, y_d)?.beta(learner.weights(), TOL);
    let mut notes = Vec::new();
    let beta = beta_or_dense(counted, learner, &mut notes)?;
    Ok((beta, notes))
}

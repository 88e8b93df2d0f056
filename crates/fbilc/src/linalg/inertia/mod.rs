//! Extreme eigenvalues of the lifted matrices by counting, not decomposing:
//! `beta` (4.6)/(4.27), `cond(G_d)` and their kin at any trial length, in
//! `O(N n^3)` time per count and `O(n^2)` memory.
//!
//! ## The count (Sylvester's law of inertia)
//! A lifted SISO system `z_t = C xi_t + D w_t`, `xi_{t+1} = A xi_t + B w_t`,
//! `xi_0 = 0`, `t = 0..N-1`, is the lower-triangular Toeplitz map `z = G w`.
//! For per-sample weights `q_t >= 0`, `rho_t` and a shift `lambda` the
//! quadratic form of `H(lambda) = G^T diag(q) G + diag(rho) - lambda I`,
//!
//! `f(w) = sum_t q_t z_t^2 + (rho_t - lambda) w_t^2`,
//!
//! is reduced by completing squares backwards in time. With
//! `V_t(xi) = xi^T P_t xi` for the terms from `t` on (`P_N = 0`):
//!
//! - pivot `d_t = rho_t - lambda + q_t D^2 + B^T P_{t+1} B`,
//! - `h_t = q_t D C^T + A^T P_{t+1} B`,
//! - `P_t = q_t C^T C + A^T P_{t+1} A - h_t h_t^T / d_t`,
//!
//! so `f = sum_t d_t (w_t + h_t^T xi_t / d_t)^2`. The new variables are a
//! unit lower-triangular transform of `w` (`xi_t` depends on `w_0..w_{t-1}`),
//! a congruence: by Sylvester's law `H(lambda)` has exactly as many negative
//! eigenvalues as there are negative pivots. That number is the count of
//! eigenvalues of `G^T Q G + diag(rho)` below `lambda`: the discrete Riccati
//! recursion of [`crate::ilc::riccati`] is a Sturm sequence for the lifted matrix.
//!
//! ## The search and its error bound
//! An eigenvalue with index `k` is bracketed by `[lo, hi]` with
//! `count(lo) <= k < count(hi)` and the bracket is shrunk by regula falsi on
//! the last pivot `d_0(lambda) = 1 / [H(lambda)^{-1}]_{00}`, which crosses
//! zero at the extreme eigenvalues (Illinois variant, with a bisection step
//! whenever the bracket fails to halve), until `hi - lo <= tol * |hi|`. The
//! result is the bracket itself: the eigenvalue of the counted matrix lies
//! in it. The count is subject to rounding like any Sturm count: it is
//! exact for a matrix within a few `eps ||H||` of the lifted one, the same
//! order as the backward error of a dense symmetric eigensolver.
//!
//! Why counting and not Lanczos: [`crate::linalg::norms`] measured Lanczos with
//! full reorthogonalisation on the paper's loop, and the extreme
//! eigenvalues of `M^{-1}` and `G^{-1} G^{-T}` are clustered (the weakly
//! observable low frequencies). After 400 steps the residuals were still
//! 9e-7 and 4e-5 relative. A count does not care about clusters, needs no
//! stored vectors, and gives a certified bracket.
//!
//! ## Singular values of `G`
//! `sigma_max(G)^2` is the largest eigenvalue of `G^T G` (`q = 1`,
//! `rho = 0`). `sigma_min(G)` is computed as `1 / sigma_max(G^{-1})`, where
//! the inverse is again a lifted system (`D != 0`:
//! `A - B C / D, B / D, -C / D, 1 / D`). Counting on `G^T G` directly would
//! resolve `sigma_min^2` only to `eps sigma_max^2`. A non-minimum-phase
//! loop has an unstable inverse, so the recursion grows like the inverse's
//! norm: when it overflows, `G` is singular to working precision (cond
//! above 1e16), and that is reported as such.
//!
//! ## References
//! - J. J. Sylvester (1852), the law of inertia; B. N. Parlett, *The
//!   Symmetric Eigenvalue Problem*, SIAM 1998, Sec. 3.3 (Sturm sequences by
//!   triangular factorisation, and their rounding errors).
//! - B. D. O. Anderson, J. B. Moore, *Optimal Control: Linear Quadratic
//!   Methods*, 1990, Ch. 2 (the backward Riccati recursion as completing the
//!   square).

mod search;
mod sweep;
#[cfg(test)]
mod tests;

use crate::error::{Error, Result};
use sweep::Early;

/// A lifted SISO system `z = G w` in state-space form (row-major `A`).
#[derive(Debug, Clone, PartialEq)]
pub struct LiftedSs {
    /// State matrix, `n x n` row-major.
    pub a: Vec<f64>,
    /// Input vector.
    pub b: Vec<f64>,
    /// Output vector.
    pub c: Vec<f64>,
    /// Feedthrough: the diagonal of `G`.
    pub d: f64,
    /// Lifted samples `N`.
    pub n: usize,
}

/// A per-sample diagonal weight.
#[derive(Debug, Clone, Copy)]
pub enum Diag<'a> {
    /// The same value on every sample.
    Scalar(f64),
    /// One value per sample.
    PerSample(&'a [f64]),
}

impl Diag<'_> {
    #[inline]
    fn at(&self, t: usize) -> f64 {
        match self {
            Diag::Scalar(v) => *v,
            Diag::PerSample(v) => v[t],
        }
    }

    fn max(&self) -> f64 {
        match self {
            Diag::Scalar(v) => *v,
            Diag::PerSample(v) => v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }

    fn min(&self) -> f64 {
        match self {
            Diag::Scalar(v) => *v,
            Diag::PerSample(v) => v.iter().copied().fold(f64::INFINITY, f64::min),
        }
    }
}

/// A bracketed eigenvalue: it lies in `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bracket {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Counts (backward sweeps) spent.
    pub sweeps: usize,
}

impl Bracket {
    /// The midpoint.
    pub fn value(&self) -> f64 {
        0.5 * (self.lo + self.hi)
    }

    /// `(hi - lo) / |value|`.
    pub fn relative_width(&self) -> f64 {
        (self.hi - self.lo) / self.value().abs().max(f64::MIN_POSITIVE)
    }
}

/// Default relative width of a bracket (far below the 1e-8 to which the
/// dense decompositions themselves agree with it).
pub const TOL: f64 = 1e-10;

impl LiftedSs {
    /// Number of states.
    pub fn states(&self) -> usize {
        self.b.len()
    }

    /// The inverse system `w = G^{-1} z` (needs `D != 0`).
    pub fn inverse(&self) -> Result<LiftedSs> {
        if self.d == 0.0 || !self.d.is_finite() {
            return Err(Error::Numerical(
                "G_d has a zero diagonal: it is singular (no inverse system)",
            ));
        }
        let ns = self.states();
        let a = (0..ns * ns)
            .map(|k| self.a[k] - self.b[k / ns] * self.c[k % ns] / self.d)
            .collect();
        Ok(LiftedSs {
            a,
            b: self.b.iter().map(|v| v / self.d).collect(),
            c: self.c.iter().map(|v| -v / self.d).collect(),
            d: 1.0 / self.d,
            n: self.n,
        })
    }

    /// The first `N` Markov parameters `g_0 = D, g_t = C A^{t-1} B`: the
    /// first column of `G`.
    pub fn markov(&self) -> Vec<f64> {
        let ns = self.states();
        let mut out = Vec::with_capacity(self.n);
        if self.n == 0 {
            return out;
        }
        out.push(self.d);
        let mut x = self.b.clone();
        let mut next = vec![0.0; ns];
        for _ in 1..self.n {
            out.push(self.c.iter().zip(&x).map(|(c, x)| c * x).sum());
            for (i, ni) in next.iter_mut().enumerate() {
                *ni = (0..ns).map(|m| self.a[i * ns + m] * x[m]).sum();
            }
            std::mem::swap(&mut x, &mut next);
        }
        out
    }

    /// The number of eigenvalues of `G^T diag(q) G + diag(rho)` below
    /// `lambda` (`None`: the recursion overflowed).
    pub fn count_below(&self, q: Diag<'_>, rho: Diag<'_>, lambda: f64) -> Option<usize> {
        self.sweep(q, rho, lambda, Early::Never)
            .map(|s| s.negatives)
    }

    /// The smallest eigenvalue of `G^T diag(q) G + diag(rho)` (`q >= 0`),
    /// bracketed to `tol` relative.
    pub fn smallest(&self, q: Diag<'_>, rho: Diag<'_>, tol: f64) -> Result<Bracket> {
        self.check(q)?;
        // G^T Q G >= 0: lambda_min >= min rho. The last diagonal entry of
        // the matrix, rho_{N-1} + q_{N-1} D^2, is a Rayleigh quotient: >= lambda_min.
        let last = self.n - 1;
        let lo = rho.min();
        let hi = rho.at(last) + q.at(last) * self.d * self.d;
        self.search(q, rho, 0, lo, hi, tol)
    }

    /// The largest eigenvalue of `G^T diag(q) G + diag(rho)` (`q >= 0`),
    /// bracketed to `tol` relative.
    pub fn largest(&self, q: Diag<'_>, rho: Diag<'_>, tol: f64) -> Result<Bracket> {
        self.check(q)?;
        let last = self.n - 1;
        let lo = rho.at(last) + q.at(last) * self.d * self.d;
        let l1 = self.impulse_l1();
        let hi = rho.max() + q.max() * l1 * l1;
        if !hi.is_finite() {
            return Err(Error::Numerical(
                "the impulse response overflowed: the lifted system is unstable beyond working precision",
            ));
        }
        // A strict upper bound (count(hi) = N), widened for rounding.
        let mut hi = hi * (1.0 + 1e-12) + f64::MIN_POSITIVE;
        let mut lo = lo;
        // On a long trial the spectrum's top is within O(1/N) of
        // q sup|H|^2 + rho: a cosine at the peak frequency is a Rayleigh
        // quotient that close below it, and, for a stable H, q_max sup|H|^2
        // + rho_max bounds every eigenvalue (G is a section of H's Toeplitz
        // operator). The peak is located on a grid, so the upper end is used
        // only after a count confirms it; a tight bracket saves most of the
        // bisection steps from the l1 bound.
        if let Some((theta, peak2)) = self.response_peak() {
            let rq = self.rayleigh_cosine(q, rho, theta);
            if rq.is_finite() && rq > lo && rq < hi {
                lo = rq;
            }
            let cand = (rho.max() + q.max() * peak2) * (1.0 + 1e-9) + f64::MIN_POSITIVE;
            if cand.is_finite() && cand > lo && cand < hi {
                let confirmed = self
                    .sweep(q, rho, cand, Early::FirstNonNegative)
                    .is_some_and(|s| s.negatives == self.n);
                if confirmed {
                    hi = cand;
                }
            }
        }
        self.search(q, rho, self.n - 1, lo, hi, tol)
    }

    /// The largest `mu` of the generalised problem `R x = mu M x`,
    /// `M = G^T diag(q) G + diag(r + s)`, for per-sample `q, r, s >= 0`,
    /// bracketed to `tol` relative: `rho(M^{-1} R)`.
    ///
    /// Counted: `mu M - R` is `mu (G^T Q G + diag(r + s - r / mu))`, whose
    /// negative eigenvalues are the `mu_i > mu` (a congruence with
    /// `mu I - M^{-1/2} R M^{-1/2}`). With `S >= 0`, `mu_max <= 1`.
    pub fn generalised_largest(
        &self,
        q: &[f64],
        r: &[f64],
        s: &[f64],
        tol: f64,
    ) -> Result<Bracket> {
        let n = self.n;
        crate::error::check_len("per-sample weight q", q, n)?;
        crate::error::check_len("per-sample weight r", r, n)?;
        crate::error::check_len("per-sample weight s", s, n)?;
        self.check(Diag::PerSample(q))?;
        if r.iter().chain(s).any(|v| *v < 0.0) {
            return Err(Error::InvalidWeight {
                name: "R, S",
                requirement: "non-negative",
                detail: "rho(M^-1 R) is counted for R, S >= 0".into(),
            });
        }
        // A lower bound: r_t / M_tt <= mu_max (a Rayleigh quotient), with
        // M_tt <= r_t + s_t + max(q) sum_k g_k^2.
        let energy: f64 = self.markov().iter().map(|g| g * g).sum();
        let qmax = Diag::PerSample(q).max();
        let lo0 = (0..n)
            .filter(|&t| r[t] > 0.0)
            .map(|t| r[t] / (r[t] + s[t] + qmax * energy))
            .fold(0.0f64, f64::max);
        if lo0 == 0.0 {
            return Ok(Bracket {
                lo: 0.0,
                hi: 0.0,
                sweeps: 0,
            });
        }
        let mut sweeps = 0;
        let mut above = |mu: f64| -> Result<bool> {
            // Is some mu_i > mu?
            sweeps += 1;
            let rho: Vec<f64> = (0..n).map(|t| r[t] + s[t] - r[t] / mu).collect();
            let sw = self
                .sweep(
                    Diag::PerSample(q),
                    Diag::PerSample(&rho),
                    0.0,
                    Early::FirstNegative,
                )
                .ok_or(Error::Numerical("the Riccati count overflowed"))?;
            Ok(sw.negatives > 0)
        };
        // mu_max <= 1 for S >= 0 (M - R = G^T Q G + S >= 0).
        let (mut lo, mut hi) = (lo0 * (1.0 - 1e-12), 1.0);
        while !above(lo)? {
            lo *= 0.5;
            if lo < 1e-300 {
                return Err(Error::Numerical("no lower bound for rho(M^-1 R)"));
            }
        }
        if above(hi)? {
            return Err(Error::Numerical(
                "rho(M^-1 R) > 1 although S >= 0: the count is inconsistent",
            ));
        }
        for _ in 0..200 {
            if hi - lo <= tol * hi {
                return Ok(Bracket { lo, hi, sweeps });
            }
            let mid = if hi > 4.0 * lo {
                (lo * hi).sqrt()
            } else {
                0.5 * (lo + hi)
            };
            if above(mid)? {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Err(Error::NotConverged {
            what: "rho(M^-1 R)",
            iterations: sweeps,
            value: 0.5 * (lo + hi),
            bound: hi - lo,
        })
    }

    /// The extreme singular values `(sigma_max, sigma_min)` of `G`, each
    /// bracketed to `tol` relative (`sigma_min` through the inverse system).
    pub fn extreme_singular_values(&self, tol: f64) -> Result<(Bracket, Bracket)> {
        let inv = self.inverse()?;
        // sigma_min first: it is the longer search, and this thread runs it
        // while sigma_max is offered to an idle thread (see `spectrum`).
        let (top_inv, top) = rayon::join(
            || inv.largest(Diag::Scalar(1.0), Diag::Scalar(0.0), tol),
            || self.largest(Diag::Scalar(1.0), Diag::Scalar(0.0), tol),
        );
        let top = top?;
        let top_inv = top_inv.map_err(|_| {
            Error::Numerical(
                "G_d is singular to working precision (cond > 1e16): its inverse system is unstable \
                 and the count overflowed",
            )
        })?;
        let smax = Bracket {
            lo: top.lo.sqrt(),
            hi: top.hi.sqrt(),
            sweeps: top.sweeps,
        };
        let smin = Bracket {
            lo: 1.0 / top_inv.hi.sqrt(),
            hi: 1.0 / top_inv.lo.sqrt(),
            sweeps: top_inv.sweeps,
        };
        Ok((smax, smin))
    }

    /// `cond(G) = sigma_max / sigma_min` with its bracket.
    pub fn condition_number(&self, tol: f64) -> Result<Bracket> {
        let (smax, smin) = self.extreme_singular_values(tol)?;
        Ok(Bracket {
            lo: smax.lo / smin.hi,
            hi: smax.hi / smin.lo,
            sweeps: smax.sweeps + smin.sweeps,
        })
    }
}

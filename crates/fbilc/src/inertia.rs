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
//! recursion of [`crate::riccati`] is a Sturm sequence for the lifted matrix.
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
//! Why counting and not Lanczos: [`crate::spectral`] measured Lanczos with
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

use crate::error::{Error, Result};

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

/// When a sweep may stop: the search only needs to know whether the count
/// is above its index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Early {
    /// Count every pivot.
    Never,
    /// At the first negative pivot (the smallest eigenvalue: count > 0).
    FirstNegative,
    /// At the first non-negative pivot (the largest: count < N).
    FirstNonNegative,
}

impl Early {
    /// The sweep's answer if it may stop at this pivot.
    #[inline]
    fn stop(self, piv: f64, negatives: usize) -> Option<Sweep> {
        match self {
            Early::FirstNegative if piv < 0.0 => Some(Sweep {
                negatives,
                d0: f64::NAN,
            }),
            // Below N: any count under the index of the largest.
            Early::FirstNonNegative if piv >= 0.0 => Some(Sweep {
                negatives: 0,
                d0: f64::NAN,
            }),
            _ => None,
        }
    }
}

/// What a sweep does after a pivot.
enum Step {
    /// The sweep's answer (an early stop, or the last pivot `d_0`).
    Done(Sweep),
    /// Go on with this pivot.
    Next(f64),
}

/// Counts pivot `piv` of step `t` and decides whether the sweep ends here.
#[inline]
fn step(early: Early, piv: f64, t: usize, negatives: &mut usize) -> Step {
    if piv < 0.0 {
        *negatives += 1;
    }
    if let Some(stop) = early.stop(piv, *negatives) {
        return Step::Done(stop);
    }
    if t == 0 {
        return Step::Done(Sweep {
            negatives: *negatives,
            d0: piv,
        });
    }
    Step::Next(piv)
}

/// The result of one backward sweep at a shift.
#[derive(Debug, Clone, Copy)]
struct Sweep {
    negatives: usize,
    d0: f64,
}

/// The pivot `shifted + qdd + btpb`. A zero pivot (the shift sits on an
/// eigenvalue of a trailing block) is replaced by `-eps` times the size of
/// its terms, as Sturm counts do (LAPACK's `dstebz`): it is counted as
/// negative and keeps the recursion finite.
#[inline]
fn pivot(shifted: f64, qdd: f64, btpb: f64) -> f64 {
    let p = shifted + qdd + btpb;
    let floor = f64::EPSILON * (shifted.abs() + qdd + btpb.abs());
    if p.abs() <= floor {
        -floor.max(f64::MIN_POSITIVE)
    } else {
        p
    }
}

/// `beta` (4.6)/(4.27) and `cond(G_d)` of a lifted NOILC problem, each
/// with its bracket, or why it is missing.
#[derive(Debug, Clone)]
pub struct LoopSpectrum {
    /// `beta = r / lambda_min(G^T Q G + R + S)` for a scalar `R`.
    pub beta: std::result::Result<Bracket, String>,
    /// `cond(G_d) = sigma_max / sigma_min`.
    pub cond: std::result::Result<Bracket, String>,
}

impl LiftedSs {
    /// The lifted `G_d` of `loop_` over the window of [`crate::lifted`]:
    /// `N + 1 - r` samples for a reference of `N + 1`, shifted by the
    /// relative degree `r` (`z_t = y(t + r)` from `u_ff(t)`).
    pub fn from_loop(loop_: &crate::closed_loop::ClosedLoop, y_d: &[f64]) -> Result<Self> {
        crate::error::check_reference_len(y_d)?;
        let n = y_d.len() - 1;
        let r = crate::lifted::relative_degree(loop_, n)?;
        let sys = loop_.augmented().shifted(r);
        let ns = sys.b_ff.len();
        let a: Vec<f64> = (0..ns * ns).map(|k| sys.a[(k / ns, k % ns)]).collect();
        // y(t + 1) = c xi(t + 1) = (c A) xi(t) + (c B) u(t).
        let c: Vec<f64> = (0..ns)
            .map(|j| (0..ns).map(|m| sys.c[m] * a[m * ns + j]).sum())
            .collect();
        let d = sys.c.iter().zip(&sys.b_ff).map(|(c, b)| c * b).sum();
        Ok(Self {
            a,
            b: sys.b_ff.clone(),
            c,
            d,
            n: n + 1 - r,
        })
    }

    /// `beta` and `cond(G_d)` for the weights `w` by counting (see the module
    /// docs), to `tol` relative. `beta` needs a scalar `R` and diagonal
    /// `Q >= 0` and `S` (the norm `||M^{-1} R||` of a non-scalar `R` is not a
    /// single eigenvalue); `cond` needs nothing but `G_d`.
    pub fn spectrum(&self, w: &crate::noilc::NoilcWeights, tol: f64) -> LoopSpectrum {
        // The three searches are independent: run them side by side. The
        // order decides the split on two threads: this thread runs
        // sigma_min (the longest, through the inverse system) while another
        // takes beta and then sigma_max (`rayon::join` offers its second
        // task, and `extreme_singular_values` its sigma_max, to idle threads).
        let (cond, beta) = rayon::join(
            || self.condition_number(tol).map_err(|e| e.to_string()),
            || self.beta(w, tol),
        );
        LoopSpectrum { beta, cond }
    }

    /// `beta = r / lambda_min(G^T Q G + R + S)` (4.6)/(4.27) for a scalar
    /// `R = r I` and diagonal `Q >= 0`, `S`, bracketed to `tol`; otherwise
    /// why it cannot be counted.
    pub fn beta(
        &self,
        w: &crate::noilc::NoilcWeights,
        tol: f64,
    ) -> std::result::Result<Bracket, String> {
        let n = self.n;
        match (w.r.as_scalar(), w.q.diagonal(n), w.s.diagonal(n)) {
            (Some(r), Some(q), Some(s)) => {
                let rho: Vec<f64> = s.iter().map(|s| r + s).collect();
                self.smallest(Diag::PerSample(&q), Diag::PerSample(&rho), tol)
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
    /// (per-sample), bracketed to `tol` relative: the largest `mu` of the
    /// generalised problem `R x = mu M x`.
    ///
    /// `M^{-1} R` is self-adjoint in the `M` inner product, so this is also
    /// its `M`-norm: `rho < 1` makes the update `u_{k+1} = M^{-1}(R u_k +
    /// ...)` (3.5) a contraction in `||.||_M` for any diagonal `R`. For
    /// `R = r I` it equals `beta = ||M^{-1} R||_2` (4.27). Counted: `mu M - R`
    /// is `mu (G^T Q G + diag(r + s - r / mu))`, whose negative eigenvalues
    /// are the `mu_i > mu` (a congruence with `mu I - M^{-1/2} R M^{-1/2}`).
    pub fn beta_m(&self, w: &crate::noilc::NoilcWeights, tol: f64) -> Result<Bracket> {
        let n = self.n;
        let dense = || Error::InvalidWeight {
            name: "Q, R, S",
            requirement: "scalar or diagonal to be counted",
            detail: "a dense matrix weight needs the dense backend's SVD".into(),
        };
        let (q, r, s) = (
            w.q.diagonal(n).ok_or_else(dense)?,
            w.r.diagonal(n).ok_or_else(dense)?,
            w.s.diagonal(n).ok_or_else(dense)?,
        );
        self.check(Diag::PerSample(&q))?;
        if r.iter().chain(&s).any(|v| *v < 0.0) {
            return Err(Error::InvalidWeight {
                name: "R, S",
                requirement: "non-negative",
                detail: "rho(M^-1 R) is counted for R, S >= 0".into(),
            });
        }
        // A lower bound: r_t / M_tt <= mu_max (a Rayleigh quotient), with
        // M_tt <= r_t + s_t + max(q) sum_k g_k^2.
        let energy: f64 = self.markov().iter().map(|g| g * g).sum();
        let qmax = Diag::PerSample(&q).max();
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
                    Diag::PerSample(&q),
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

    /// `sum_t |g_t|` over the first `N` Markov parameters (an upper bound of
    /// `||G||_2`: `||G||_2^2 <= ||G||_1 ||G||_inf` for a Toeplitz `G`).
    fn impulse_l1(&self) -> f64 {
        let ns = self.states();
        let mut x = self.b.clone();
        let mut next = vec![0.0; ns];
        let mut sum = self.d.abs();
        for _ in 1..self.n {
            sum += self.c.iter().zip(&x).map(|(c, x)| c * x).sum::<f64>().abs();
            for (i, ni) in next.iter_mut().enumerate() {
                *ni = (0..ns).map(|m| self.a[i * ns + m] * x[m]).sum();
            }
            std::mem::swap(&mut x, &mut next);
            if !sum.is_finite() {
                break;
            }
        }
        sum
    }

    /// One backward sweep at `lambda`: the number of negative pivots of
    /// `G^T diag(q) G + diag(rho) - lambda I` and the last pivot `d_0`.
    /// `None` if the recursion overflowed.
    fn sweep(&self, q: Diag<'_>, rho: Diag<'_>, lambda: f64, early: Early) -> Option<Sweep> {
        match self.states() {
            1 => self.sweep_n::<1>(q, rho, lambda, early),
            2 => self.sweep_n::<2>(q, rho, lambda, early),
            3 => self.sweep_n::<3>(q, rho, lambda, early),
            4 => self.sweep_n::<4>(q, rho, lambda, early),
            5 => self.sweep_n::<5>(q, rho, lambda, early),
            6 => self.sweep_n::<6>(q, rho, lambda, early),
            _ => self.sweep_dyn(q, rho, lambda, early),
        }
    }

    /// The sweep with the state dimension known at compile time (the
    /// matrices live in registers).
    fn sweep_n<const NS: usize>(
        &self,
        q: Diag<'_>,
        rho: Diag<'_>,
        lambda: f64,
        early: Early,
    ) -> Option<Sweep> {
        let mut a = [[0.0; NS]; NS];
        for (i, row) in a.iter_mut().enumerate() {
            row.copy_from_slice(&self.a[i * NS..(i + 1) * NS]);
        }
        let b: [f64; NS] = self.b.as_slice().try_into().ok()?;
        let c: [f64; NS] = self.c.as_slice().try_into().ok()?;
        let d = self.d;
        let mut p = [[0.0; NS]; NS];
        let mut negatives = 0;
        let mut d0 = f64::NAN;
        // With weights constant in time the recursion may reach its fixed
        // point (the stationary Riccati solution): every earlier step then
        // repeats the same pivot.
        let stationary = matches!((q, rho), (Diag::Scalar(_), Diag::Scalar(_)));
        for t in (0..self.n).rev() {
            let (qt, rt) = (q.at(t), rho.at(t));
            let mut pb = [0.0; NS];
            for i in 0..NS {
                pb[i] = (0..NS).map(|j| p[i][j] * b[j]).sum();
            }
            let btpb: f64 = (0..NS).map(|i| b[i] * pb[i]).sum();
            let piv = match step(
                early,
                pivot(rt - lambda, qt * d * d, btpb),
                t,
                &mut negatives,
            ) {
                Step::Done(sweep) => return Some(sweep),
                Step::Next(piv) => piv,
            };
            // h = q D C + A^T P B
            let mut h = [0.0; NS];
            for j in 0..NS {
                h[j] = qt * d * c[j] + (0..NS).map(|m| a[m][j] * pb[m]).sum::<f64>();
            }
            // P A
            let mut pa = [[0.0; NS]; NS];
            for i in 0..NS {
                for j in 0..NS {
                    pa[i][j] = (0..NS).map(|m| p[i][m] * a[m][j]).sum();
                }
            }
            let inv = 1.0 / piv;
            let (mut change, mut size) = (0.0f64, 0.0f64);
            for i in 0..NS {
                for j in i..NS {
                    let atpa: f64 = (0..NS).map(|m| a[m][i] * pa[m][j]).sum();
                    let v = qt * c[i] * c[j] + atpa - h[i] * h[j] * inv;
                    change = change.max((v - p[i][j]).abs());
                    size = size.max(v.abs());
                    p[i][j] = v;
                    p[j][i] = v;
                }
            }
            if !p[0][0].is_finite() || !p[NS - 1][NS - 1].is_finite() {
                return None;
            }
            if stationary && change <= 2.0 * f64::EPSILON * size {
                // Steps t-1..0 repeat this pivot.
                if piv < 0.0 {
                    negatives += t;
                }
                d0 = piv;
                break;
            }
        }
        Some(Sweep { negatives, d0 })
    }

    /// The same sweep for any state dimension.
    fn sweep_dyn(&self, q: Diag<'_>, rho: Diag<'_>, lambda: f64, early: Early) -> Option<Sweep> {
        let ns = self.states();
        let (a, b, c, d) = (&self.a, &self.b, &self.c, self.d);
        let mut p = vec![0.0; ns * ns];
        let mut pa = vec![0.0; ns * ns];
        let mut pb = vec![0.0; ns];
        let mut h = vec![0.0; ns];
        let mut negatives = 0;
        let d0 = f64::NAN; // n = 0: no pivot
        for t in (0..self.n).rev() {
            let (qt, rt) = (q.at(t), rho.at(t));
            for i in 0..ns {
                pb[i] = (0..ns).map(|j| p[i * ns + j] * b[j]).sum();
            }
            let btpb: f64 = b.iter().zip(&pb).map(|(x, y)| x * y).sum();
            let piv = match step(
                early,
                pivot(rt - lambda, qt * d * d, btpb),
                t,
                &mut negatives,
            ) {
                Step::Done(sweep) => return Some(sweep),
                Step::Next(piv) => piv,
            };
            for j in 0..ns {
                h[j] = qt * d * c[j] + (0..ns).map(|m| a[m * ns + j] * pb[m]).sum::<f64>();
            }
            for i in 0..ns {
                for j in 0..ns {
                    pa[i * ns + j] = (0..ns).map(|m| p[i * ns + m] * a[m * ns + j]).sum();
                }
            }
            let inv = 1.0 / piv;
            for i in 0..ns {
                for j in i..ns {
                    let atpa: f64 = (0..ns).map(|m| a[m * ns + i] * pa[m * ns + j]).sum();
                    let v = qt * c[i] * c[j] + atpa - h[i] * h[j] * inv;
                    p[i * ns + j] = v;
                    p[j * ns + i] = v;
                }
            }
            if !p.iter().all(|v| v.is_finite()) {
                return None;
            }
        }
        Some(Sweep { negatives, d0 })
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

    /// `(theta, |H(e^{j theta})|^2)` where the gain of `H(z) = D + C (zI -
    /// A)^{-1} B` peaks on `theta in [0, pi]`: a grid of 1025 angles, the
    /// peak refined by golden section between its neighbours. `None` when
    /// `H` is not finite somewhere on the grid (a pole on the circle).
    fn response_peak(&self) -> Option<(f64, f64)> {
        let ns = self.states();
        let a = faer::Mat::from_fn(ns, ns, |i, j| self.a[i * ns + j]);
        let sys =
            crate::model::DiscreteSs::from_parts(a, self.b.clone(), self.c.clone(), self.d, 1.0);
        let h2 = |theta: f64| crate::freq::plant_response(&sys, theta).norm_sqr();
        const POINTS: usize = 1024;
        let at = |k: usize| std::f64::consts::PI * k as f64 / POINTS as f64;
        let grid: Vec<f64> = (0..=POINTS).map(|k| h2(at(k))).collect();
        if grid.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let k = (0..=POINTS).fold(0, |b, k| if grid[k] > grid[b] { k } else { b });
        let (mut lo, mut hi) = (at(k.saturating_sub(1)), at((k + 1).min(POINTS)));
        let phi = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..40 {
            let c = hi - phi * (hi - lo);
            let d = lo + phi * (hi - lo);
            if h2(c) > h2(d) {
                hi = d;
            } else {
                lo = c;
            }
        }
        let mid = 0.5 * (lo + hi);
        let peak = h2(mid);
        Some(if peak > grid[k] {
            (mid, peak)
        } else {
            (at(k), grid[k])
        })
    }

    /// The Rayleigh quotient of `G^T diag(q) G + diag(rho)` at
    /// `x_t = cos(theta t)`, `t = 0..N`: one forward pass, `O(N n^2)`.
    fn rayleigh_cosine(&self, q: Diag<'_>, rho: Diag<'_>, theta: f64) -> f64 {
        let ns = self.states();
        let mut xi = vec![0.0; ns];
        let mut next = vec![0.0; ns];
        let (mut num, mut den) = (0.0, 0.0);
        for t in 0..self.n {
            let x = (theta * t as f64).cos();
            let y = self.d * x + self.c.iter().zip(&xi).map(|(c, v)| c * v).sum::<f64>();
            num += q.at(t) * y * y + rho.at(t) * x * x;
            den += x * x;
            for (i, ni) in next.iter_mut().enumerate() {
                *ni = (0..ns).map(|m| self.a[i * ns + m] * xi[m]).sum::<f64>() + self.b[i] * x;
            }
            std::mem::swap(&mut xi, &mut next);
        }
        num / den
    }

    fn check(&self, q: Diag<'_>) -> Result<()> {
        if self.n == 0 {
            return Err(Error::InvalidParameter {
                name: "trial length",
                reason: "N must be at least 1".into(),
            });
        }
        if q.min() < 0.0 {
            return Err(Error::InvalidWeight {
                name: "Q",
                requirement: "non-negative",
                detail: "the count needs G^T Q G >= 0".into(),
            });
        }
        Ok(())
    }

    /// Brackets the eigenvalue with index `k` (0 = smallest) from
    /// `lo <= lambda_k <= hi`.
    fn search(
        &self,
        q: Diag<'_>,
        rho: Diag<'_>,
        k: usize,
        mut lo: f64,
        mut hi: f64,
        tol: f64,
    ) -> Result<Bracket> {
        let overflow = || {
            Error::Numerical(
                "the Riccati count overflowed: the lifted matrix is singular to working precision",
            )
        };
        let mut sweeps = 0;
        let early = if k == 0 {
            Early::FirstNegative
        } else if k + 1 == self.n {
            Early::FirstNonNegative
        } else {
            Early::Never
        };
        let mut eval = |x: f64| {
            sweeps += 1;
            self.sweep(q, rho, x, early).ok_or_else(overflow)
        };
        // The lower end must have at most k eigenvalues below it, the
        // upper end more than k; widen a bound that is only a Rayleigh
        // quotient (it may sit exactly on the eigenvalue).
        // A bound from the weights can sit on the eigenvalue to rounding
        // (G^T G with rho = 0 at lambda = 0): step it down until the count
        // agrees.
        let mut s_lo = eval(lo)?;
        let mut step = (hi - lo).abs().max(lo.abs() * 1e-15).max(f64::MIN_POSITIVE);
        let mut lower = 0;
        while s_lo.negatives > k {
            lower += 1;
            if lower > 60 {
                return Err(Error::Numerical(
                    "the lower bound of the eigenvalue search is not one",
                ));
            }
            lo -= step;
            step *= 2.0;
            s_lo = eval(lo)?;
        }
        let mut s_hi = eval(hi)?;
        let mut widen = 0;
        while s_hi.negatives <= k {
            widen += 1;
            if widen > 60 {
                return Err(Error::Numerical(
                    "the upper bound of the eigenvalue search is not one",
                ));
            }
            let w = (hi - lo).abs().max(hi.abs() * 1e-15).max(f64::MIN_POSITIVE);
            if k == 0 && s_hi.negatives == 0 {
                // hi is a Rayleigh quotient: lambda_min <= hi, so lambda_min
                // == hi (to rounding) when nothing is below it.
                lo = hi;
                hi += w * 1e-3;
            } else {
                lo = hi;
                hi += w;
            }
            s_hi = eval(hi)?;
        }
        let (mut d_lo, mut d_hi) = (s_lo.d0, s_hi.d0);
        // Regula falsi on d_0 where it changes sign across the bracket,
        // Illinois-style; bisection otherwise or when the bracket stalls.
        let mut side = 0i8;
        let mut width = hi - lo;
        let mut stalls = 0;
        for _ in 0..400 {
            if hi - lo <= tol * hi.abs().max(lo.abs()) {
                return Ok(Bracket { lo, hi, sweeps });
            }
            let falsi = d_lo.is_finite() && d_hi.is_finite() && d_lo * d_hi < 0.0 && stalls < 2;
            // A bracket spanning more than a factor 4 of positive values is
            // halved geometrically (the bounds from the weights can be
            // orders of magnitude apart).
            let wide = lo > 0.0 && hi > 4.0 * lo;
            let mut x = if wide {
                (lo * hi).sqrt()
            } else if falsi {
                lo + d_lo * (hi - lo) / (d_lo - d_hi)
            } else {
                0.5 * (lo + hi)
            };
            if !(x > lo && x < hi) {
                x = 0.5 * (lo + hi);
            }
            let s = eval(x)?;
            if s.negatives <= k {
                lo = x;
                d_lo = s.d0;
                if side == -1 {
                    d_hi *= 0.5;
                }
                side = -1;
            } else {
                hi = x;
                d_hi = s.d0;
                if side == 1 {
                    d_lo *= 0.5;
                }
                side = 1;
            }
            if wide {
                width = hi - lo;
            } else if hi - lo > 0.5 * width {
                stalls += 1;
            } else {
                stalls = 0;
                width = hi - lo;
            }
            if stalls >= 2 {
                // One bisection step, then regula falsi again.
                width = hi - lo;
                let x = 0.5 * (lo + hi);
                let s = eval(x)?;
                if s.negatives <= k {
                    lo = x;
                    d_lo = s.d0;
                } else {
                    hi = x;
                    d_hi = s.d0;
                }
                stalls = 0;
                side = 0;
            }
        }
        Err(Error::NotConverged {
            what: "the eigenvalue bracket",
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

#[cfg(test)]
mod tests {
    use super::*;
    use faer::{Mat, Side};
    use proptest::prelude::*;

    /// The dense lifted `G` of `sys`.
    fn dense(sys: &LiftedSs) -> Mat<f64> {
        let ns = sys.states();
        let n = sys.n;
        let mut g = vec![sys.d];
        let mut x = sys.b.clone();
        for _ in 1..n {
            g.push(sys.c.iter().zip(&x).map(|(c, x)| c * x).sum());
            x = (0..ns)
                .map(|i| (0..ns).map(|m| sys.a[i * ns + m] * x[m]).sum())
                .collect();
        }
        Mat::from_fn(n, n, |i, j| if i >= j { g[i - j] } else { 0.0 })
    }

    /// A random stable system with `ns` states, poles of radius up to `rmax`.
    fn random_sys(ns: usize, n: usize, seed: u64, rmax: f64) -> LiftedSs {
        let mut st = seed.wrapping_mul(2654435761).wrapping_add(12345);
        let mut rnd = || {
            st = st
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (st >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut a: Vec<f64> = (0..ns * ns).map(|_| rnd()).collect();
        // Scale to spectral radius <= rmax via the Frobenius norm bound.
        let f = a.iter().map(|v| v * v).sum::<f64>().sqrt();
        a.iter_mut().for_each(|v| *v *= rmax / f.max(1e-12));
        LiftedSs {
            a,
            b: (0..ns).map(|_| rnd()).collect(),
            c: (0..ns).map(|_| rnd()).collect(),
            d: 0.5 + rnd(),
            n,
        }
    }

    #[test]
    fn the_count_is_the_number_of_eigenvalues_below() {
        let sys = random_sys(3, 60, 7, 0.9);
        let g = dense(&sys);
        let m = g.transpose() * &g;
        let ev = m.self_adjoint_eigenvalues(Side::Lower).unwrap();
        for k in [0, 1, 10, 30, 59] {
            for x in [ev[k] * (1.0 - 1e-6), ev[k] * (1.0 + 1e-6)] {
                let want = ev.iter().filter(|e| **e < x).count();
                let got = sys
                    .count_below(Diag::Scalar(1.0), Diag::Scalar(0.0), x)
                    .unwrap();
                assert_eq!(got, want, "k = {k}, x = {x}");
            }
        }
    }

    /// Counted beta and cond(G_d) of the paper's loop tracking `y_d`,
    /// asserted equal to the dense eigensolve and SVD to 1e-8 relative.
    fn paper_loop_matches_the_dense_path(y_d: &[f64]) -> (Bracket, Bracket) {
        use crate::closed_loop::ClosedLoop;
        use crate::experiment::paper_experiment;
        use crate::noilc::DenseNoilc;
        let exp = paper_experiment();
        let cl = ClosedLoop::new(exp.nominal.clone(), exp.pid).unwrap();
        let dense = DenseNoilc::from_loop(&cl, y_d, exp.weights.clone()).unwrap();
        let sp = LiftedSs::from_loop(&cl, y_d)
            .unwrap()
            .spectrum(&exp.weights, TOL);
        let (beta, cond) = (sp.beta.unwrap(), sp.cond.unwrap());
        let (want_beta, want_cond) = (
            dense.beta().unwrap(),
            dense.lifted().condition_number().unwrap(),
        );
        assert!(
            (beta.value() - want_beta).abs() <= 1e-8 * want_beta,
            "{beta:?} vs {want_beta}"
        );
        assert!(
            (cond.value() - want_cond).abs() <= 1e-8 * want_cond,
            "{cond:?} vs {want_cond}"
        );
        (beta, cond)
    }

    /// The paper's loop at N = 1000, whose extreme eigenvalues are
    /// clustered (Lanczos stalls there): beta and cond equal the dense
    /// eigensolve and SVD to 1e-8 relative, and beta numpy's value.
    #[test]
    fn the_papers_clustered_loop_matches_the_dense_path() {
        let exp = crate::experiment::paper_experiment();
        let y_d = exp.reference.sample(exp.nominal.ts()).unwrap();
        let (beta, cond) = paper_loop_matches_the_dense_path(&y_d);
        // Independent numpy value (tools/reference_values.py).
        assert!((beta.value() - 0.9079493161840612).abs() < 1e-9);
        assert!(beta.relative_width() <= 2.0 * TOL && cond.relative_width() <= 4.0 * TOL);
    }

    /// The same at N = 2000, the longest trial at which issue 15 asks the
    /// count to equal the full decomposition: the clusters at both ends of
    /// the spectrum tighten as N grows. Only the reference's length matters.
    #[test]
    fn the_papers_loop_at_n_2000_matches_the_dense_path() {
        paper_loop_matches_the_dense_path(&[0.0; 2001]);
    }

    /// rho(M^-1 R) for a time-varying diagonal R equals the largest
    /// generalised eigenvalue from a dense solve, and beta for a scalar R.
    #[test]
    fn beta_m_is_the_generalised_eigenvalue() {
        use crate::noilc::NoilcWeights;
        use crate::weights::Weight;
        let sys = random_sys(3, 120, 42, 0.9);
        let n = sys.n;
        let r: Vec<f64> = (0..n)
            .map(|t| 0.05 + 0.1 * (t as f64 * 0.1).sin().abs())
            .collect();
        let w = NoilcWeights {
            q: Weight::Scalar(1.0),
            r: Weight::Diagonal(r.clone()),
            s: Weight::Scalar(0.01),
        };
        let g = dense(&sys);
        let m =
            g.transpose() * &g + Mat::from_fn(n, n, |i, j| if i == j { r[i] + 0.01 } else { 0.0 });
        // M^{-1/2} R M^{-1/2} has the eigenvalues of M^-1 R: use R^{1/2} M^-1 R^{1/2}.
        let minv = m.self_adjoint_eigen(Side::Lower).unwrap();
        let (u, ev) = (minv.U(), minv.S());
        let minv = Mat::from_fn(n, n, |i, j| {
            (0..n).map(|k| u[(i, k)] * u[(j, k)] / ev[k]).sum::<f64>()
        });
        let k = Mat::from_fn(n, n, |i, j| r[i].sqrt() * minv[(i, j)] * r[j].sqrt());
        let want = k.self_adjoint_eigenvalues(Side::Lower).unwrap()[n - 1];
        let got = sys.beta_m(&w, TOL).unwrap();
        assert!(
            (got.value() - want).abs() <= 1e-8 * want,
            "{got:?} vs {want}"
        );
        let scalar = NoilcWeights::paper();
        let (bm, b) = (
            sys.beta_m(&scalar, TOL).unwrap(),
            sys.beta(&scalar, TOL).unwrap(),
        );
        assert!(
            (bm.value() - b.value()).abs() <= 1e-9 * b.value(),
            "{bm:?} vs {b:?}"
        );
    }

    #[test]
    fn a_zero_diagonal_has_no_inverse() {
        let mut sys = random_sys(2, 10, 1, 0.5);
        sys.d = 0.0;
        assert_eq!(
            sys.inverse().unwrap_err().to_string(),
            "numerical failure: G_d has a zero diagonal: it is singular (no inverse system)"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Equal to the dense decompositions to 1e-8 relative over random
        /// loops (with weights, and a spectrum clustered at the bottom when
        /// rho dominates).
        #[test]
        fn matches_the_dense_decompositions(ns in 1usize..7, n in 2usize..300, seed in 0u64..10_000, rmax in 0.2f64..0.99, rho in prop::sample::select(vec![0.0, 1e-3, 0.11, 10.0])) {
            let sys = random_sys(ns, n, seed, rmax);
            let g = dense(&sys);
            let sv = g.singular_values().unwrap();
            let (smax, smin) = (sv[0], sv[n - 1]);
            prop_assume!(smax / smin < 1e10);
            let (bmax, bmin) = sys.extreme_singular_values(TOL).unwrap();
            prop_assert!((bmax.value() - smax).abs() <= 1e-8 * smax, "{bmax:?} vs {smax}");
            // The SVD's own sigma_min is accurate to about eps cond(G)
            // relative: compare within 1e-8 or that.
            let rel = 1e-8 + 4.0 * f64::EPSILON * smax / smin;
            prop_assert!((bmin.value() - smin).abs() <= rel * smin, "{bmin:?} vs {smin}");
            let m = g.transpose() * &g + Mat::<f64>::identity(n, n) * rho;
            let ev = m.self_adjoint_eigenvalues(Side::Lower).unwrap();
            let lo = sys.smallest(Diag::Scalar(1.0), Diag::Scalar(rho), TOL).unwrap();
            let hi = sys.largest(Diag::Scalar(1.0), Diag::Scalar(rho), TOL).unwrap();
            // Both this count and the dense solver err by O(n eps ||M||)
            // (backward stable): compare within that.
            let slack = 1e-8 * ev[0] + 8.0 * n as f64 * f64::EPSILON * ev[n - 1];
            prop_assert!((lo.value() - ev[0]).abs() <= slack, "{lo:?} vs {} (svd min^2 {:e}, inverse-count min^2 {:e}, max {:e})", ev[0], smin * smin, bmin.value().powi(2), ev[n - 1]);
            prop_assert!((hi.value() - ev[n - 1]).abs() <= 1e-8 * ev[n - 1], "{hi:?} vs {}", ev[n - 1]);
        }
    }
}

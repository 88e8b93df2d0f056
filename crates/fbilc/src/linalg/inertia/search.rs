//! The bracket search on the count: a certified bracket shrunk by regula
//! falsi on the last pivot, with the starting bracket from the frequency
//! response.

use super::sweep::{Early, Sweep};
use super::{Bracket, Diag, LiftedSs};
use crate::error::{Error, Result};

impl LiftedSs {
    /// `(theta, |H(e^{j theta})|^2)` where the gain of `H(z) = D + C (zI -
    /// A)^{-1} B` peaks on `theta in [0, pi]`: a grid of 1025 angles, the
    /// peak refined by golden section between its neighbours. `None` when
    /// `H` is not finite somewhere on the grid (a pole on the circle).
    pub(super) fn response_peak(&self) -> Option<(f64, f64)> {
        let ns = self.states();
        let a = faer::Mat::from_fn(ns, ns, |i, j| self.a[i * ns + j]);
        let h2 = |theta: f64| {
            let z = faer::c64::new(0.0, theta).exp();
            crate::linalg::response(&a, &self.b, &self.c, self.d, z).norm_sqr()
        };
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
    pub(super) fn rayleigh_cosine(&self, q: Diag<'_>, rho: Diag<'_>, theta: f64) -> f64 {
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

    pub(super) fn check(&self, q: Diag<'_>) -> Result<()> {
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
    pub(super) fn search(
        &self,
        q: Diag<'_>,
        rho: Diag<'_>,
        k: usize,
        lo: f64,
        hi: f64,
        tol: f64,
    ) -> Result<Bracket> {
        let early = if k == 0 {
            Early::FirstNegative
        } else if k + 1 == self.n {
            Early::FirstNonNegative
        } else {
            Early::Never
        };
        let mut counter = Counter {
            sys: self,
            q,
            rho,
            early,
            sweeps: 0,
        };
        let ends = counter.establish(k, lo, hi)?;
        counter.shrink(k, ends, tol)
    }
}

/// Counts of one eigenvalue search: the weights, the early stop, and the
/// number of sweeps spent.
struct Counter<'a> {
    sys: &'a LiftedSs,
    q: Diag<'a>,
    rho: Diag<'a>,
    early: Early,
    sweeps: usize,
}

/// A bracket `[lo, hi]` with the last pivot `d_0` at each end.
struct Ends {
    lo: f64,
    hi: f64,
    d_lo: f64,
    d_hi: f64,
}

impl Counter<'_> {
    fn eval(&mut self, x: f64) -> Result<Sweep> {
        self.sweeps += 1;
        self.sys
            .sweep(self.q, self.rho, x, self.early)
            .ok_or(Error::Numerical(
                "the Riccati count overflowed: the lifted matrix is singular to working precision",
            ))
    }

    /// The bracket's ends made true: at most `k` eigenvalues below `lo`,
    /// more than `k` below `hi`, widening a bound that is only a Rayleigh
    /// quotient (it may sit exactly on the eigenvalue).
    fn establish(&mut self, k: usize, mut lo: f64, mut hi: f64) -> Result<Ends> {
        // A bound from the weights can sit on the eigenvalue to rounding
        // (G^T G with rho = 0 at lambda = 0): step it down until the count
        // agrees.
        let mut s_lo = self.eval(lo)?;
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
            s_lo = self.eval(lo)?;
        }
        let mut s_hi = self.eval(hi)?;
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
            s_hi = self.eval(hi)?;
        }
        Ok(Ends {
            lo,
            hi,
            d_lo: s_lo.d0,
            d_hi: s_hi.d0,
        })
    }

    /// Shrinks the bracket to `tol` relative: regula falsi on `d_0` where it
    /// changes sign across the bracket, Illinois-style; bisection otherwise
    /// or when the bracket stalls.
    fn shrink(&mut self, k: usize, ends: Ends, tol: f64) -> Result<Bracket> {
        let Ends {
            mut lo,
            mut hi,
            mut d_lo,
            mut d_hi,
        } = ends;
        let mut side = 0i8;
        let mut width = hi - lo;
        let mut stalls = 0;
        for _ in 0..400 {
            if hi - lo <= tol * hi.abs().max(lo.abs()) {
                return Ok(Bracket {
                    lo,
                    hi,
                    sweeps: self.sweeps,
                });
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
            let s = self.eval(x)?;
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
                let s = self.eval(x)?;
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
            iterations: self.sweeps,
            value: 0.5 * (lo + hi),
            bound: hi - lo,
        })
    }
}

//! The backward sweep: the Riccati recursion that completes squares in
//! time, counting negative pivots (see the module docs of
//! [`crate::linalg::inertia`]).

use super::{Diag, LiftedSs};

/// When a sweep may stop: the search only needs to know whether the count
/// is above its index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Early {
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
    pub(super) fn stop(self, piv: f64, negatives: usize) -> Option<Sweep> {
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
pub(super) enum Step {
    /// The sweep's answer (an early stop, or the last pivot `d_0`).
    Done(Sweep),
    /// Go on with this pivot.
    Next(f64),
}

/// Counts pivot `piv` of step `t` and decides whether the sweep ends here.
#[inline]
pub(super) fn step(early: Early, piv: f64, t: usize, negatives: &mut usize) -> Step {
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
pub(super) struct Sweep {
    pub(super) negatives: usize,
    pub(super) d0: f64,
}

/// The pivot `shifted + qdd + btpb`. A zero pivot (the shift sits on an
/// eigenvalue of a trailing block) is replaced by `-eps` times the size of
/// its terms, as Sturm counts do (LAPACK's `dstebz`): it is counted as
/// negative and keeps the recursion finite.
#[inline]
pub(super) fn pivot(shifted: f64, qdd: f64, btpb: f64) -> f64 {
    let p = shifted + qdd + btpb;
    let floor = f64::EPSILON * (shifted.abs() + qdd + btpb.abs());
    if p.abs() <= floor {
        -floor.max(f64::MIN_POSITIVE)
    } else {
        p
    }
}

impl LiftedSs {
    /// `sum_t |g_t|` over the first `N` Markov parameters (an upper bound of
    /// `||G||_2`: `||G||_2^2 <= ||G||_1 ||G||_inf` for a Toeplitz `G`).
    pub(super) fn impulse_l1(&self) -> f64 {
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
    pub(super) fn sweep(
        &self,
        q: Diag<'_>,
        rho: Diag<'_>,
        lambda: f64,
        early: Early,
    ) -> Option<Sweep> {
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
    pub(super) fn sweep_n<const NS: usize>(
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
    pub(super) fn sweep_dyn(
        &self,
        q: Diag<'_>,
        rho: Diag<'_>,
        lambda: f64,
        early: Early,
    ) -> Option<Sweep> {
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
}

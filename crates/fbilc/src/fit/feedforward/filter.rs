//! Running a fitted `F` as a filter, and the polynomial helpers of its
//! stable parameterisation (the Schur-Cohn step-up and step-down recursions).

use crate::error::Result;
use faer::{c64, Mat};

/// `x̃(k)`: `x` held at its end values outside `0..len`.
pub(super) fn held(x: &[f64], k: i64) -> f64 {
    x[k.clamp(0, x.len() as i64 - 1) as usize]
}

/// Runs `u(t) = −Σ a_i u(t−i) + Σ_j b_j x̃(t + from + j)` for `t = 0..len`,
/// from the steady state for `x(0)`.
pub(super) fn filter(a: &[f64], b: &[f64], from: i64, x: &[f64], len: usize) -> Vec<f64> {
    let den = 1.0 + a.iter().sum::<f64>();
    let u0 = if den.abs() > 1e-300 {
        x[0] * b.iter().sum::<f64>() / den
    } else {
        0.0
    };
    let mut u = Vec::with_capacity(len);
    for t in 0..len {
        let mut v = 0.0;
        for (j, bj) in b.iter().enumerate() {
            v += bj * held(x, t as i64 + from + j as i64);
        }
        for (i, ai) in a.iter().enumerate() {
            let k = t as i64 - 1 - i as i64;
            v -= ai * if k >= 0 { u[k as usize] } else { u0 };
        }
        u.push(v);
    }
    u
}

/// Taps of `Σ_k c_k ∇^k / Ts^k` ending at offset `preview`, as weights on
/// `x(t + preview − order ..= t + preview)`.
pub(super) fn derivative_taps(c: &[f64], ts: f64) -> Vec<f64> {
    let order = c.len() - 1;
    let mut taps = vec![0.0; order + 1];
    for (k, ck) in c.iter().enumerate() {
        // ∇^k x(s) = Σ_i (−1)^i C(k, i) x(s − i)
        let mut binom = 1.0;
        for i in 0..=k {
            let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
            taps[order - i] += ck * sign * binom / ts.powi(k as i32);
            binom = binom * (k - i) as f64 / (i + 1) as f64;
        }
    }
    taps
}

/// Poles of `1 + a_1 q⁻¹ + …`: roots of `z^n + a_1 z^{n−1} + …`.
pub(super) fn poles_of(a: &[f64]) -> Result<Vec<c64>> {
    if a.is_empty() {
        return Ok(Vec::new());
    }
    let n = a.len();
    let comp = Mat::from_fn(n, n, |i, j| {
        if i == 0 {
            -a[j]
        } else if i == j + 1 {
            1.0
        } else {
            0.0
        }
    });
    crate::plant::eigenvalues(&comp)
}

/// Step-up (Levinson) recursion: the monic polynomial with reflection
/// coefficients `k` (every root in `|z| <= 1` iff every `|k_i| <= 1`).
pub(super) fn step_up(k: &[f64]) -> Vec<f64> {
    let mut a: Vec<f64> = Vec::with_capacity(k.len());
    for (i, &ki) in k.iter().enumerate() {
        let prev = a.clone();
        for j in 0..i {
            a[j] = prev[j] + ki * prev[i - 1 - j];
        }
        a.push(ki);
    }
    a
}

/// Step-down recursion: reflection coefficients of `a`, clamped into
/// `[−0.999, 0.999]` where the polynomial has roots outside the unit circle.
pub(super) fn step_down(a: &[f64]) -> Vec<f64> {
    let n = a.len();
    let mut k = vec![0.0; n];
    let mut cur = a.to_vec();
    for i in (0..n).rev() {
        let ki = cur[i];
        if !(ki.is_finite() && ki.abs() < 0.999) {
            k[i] = ki.clamp(-0.999, 0.999);
            if !k[i].is_finite() {
                k[i] = 0.0;
            }
            return k; // lower coefficients stay 0
        }
        k[i] = ki;
        let d = 1.0 - ki * ki;
        let prev = cur.clone();
        for j in 0..i {
            cur[j] = (prev[j] - ki * prev[i - 1 - j]) / d;
        }
        cur.truncate(i);
    }
    k
}

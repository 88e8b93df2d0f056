//! The robustness filter `Q` of the classic ILC laws, applied zero-phase.
//!
//! A [`QFilter`] is a causal discrete filter `b(z) / a(z)` (coefficients in
//! powers of `z^-1`, `a[0] = 1`). [`QFilter::zero_phase`] runs it backward
//! in time, then forward, each pass from rest, as
//! IterativeLearningControl2.jl's `HeuristicILC` does (and as
//! `scipy.signal.lfilter` on the reversed signal, reversed, then
//! `lfilter` again): the result is filtered by `|Q(e^{j w})|^2` with no
//! phase lag.

use crate::error::{Error, Result};
use faer::c64;

/// `Q` of a heuristic law (`[learning] q_filter`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum QFilterSpec {
    /// No filtering (`Q = I`).
    None,
    /// The ZOH discretisation of `1 / (tau s + 1)`.
    FirstOrder {
        /// Time constant `tau`, s.
        tau: f64,
    },
    /// A digital Butterworth low-pass (bilinear transform with prewarping,
    /// as `scipy.signal.butter(order, cutoff_hz, fs = 1 / Ts)`).
    Butterworth {
        /// Order, 1 to 8.
        order: usize,
        /// Cut-off frequency, Hz, below Nyquist.
        cutoff_hz: f64,
    },
}

/// A discrete filter `b(z^-1) / a(z^-1)`, `a[0] = 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct QFilter {
    b: Vec<f64>,
    a: Vec<f64>,
}

impl QFilter {
    /// The filter of `spec` at sample time `ts`.
    pub fn new(spec: QFilterSpec, ts: f64) -> Result<Self> {
        if !(ts.is_finite() && ts > 0.0) {
            return Err(Error::InvalidParameter {
                name: "q_filter sample time",
                reason: format!("must be finite and above 0, got {ts}"),
            });
        }
        match spec {
            QFilterSpec::None => Ok(Self {
                b: vec![1.0],
                a: vec![1.0],
            }),
            QFilterSpec::FirstOrder { tau } => {
                if !(tau.is_finite() && tau > 0.0) {
                    return Err(Error::InvalidParameter {
                        name: "q_filter.tau",
                        reason: format!("must be finite and above 0, got {tau}"),
                    });
                }
                let alpha = (-ts / tau).exp();
                Ok(Self {
                    b: vec![0.0, 1.0 - alpha],
                    a: vec![1.0, -alpha],
                })
            }
            QFilterSpec::Butterworth { order, cutoff_hz } => butterworth(order, cutoff_hz, ts),
        }
    }

    /// Numerator coefficients (powers of `z^-1`).
    pub fn b(&self) -> &[f64] {
        &self.b
    }

    /// Denominator coefficients, `a[0] = 1`.
    pub fn a(&self) -> &[f64] {
        &self.a
    }

    /// Whether the filter is the identity.
    pub fn is_identity(&self) -> bool {
        self.b == [1.0] && self.a == [1.0]
    }

    /// The causal filter run over `x` from rest (`scipy.signal.lfilter`).
    pub fn filter(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; x.len()];
        for t in 0..x.len() {
            let mut v = 0.0;
            for (k, bk) in self.b.iter().enumerate() {
                if k <= t {
                    v += bk * x[t - k];
                }
            }
            for (k, ak) in self.a.iter().enumerate().skip(1) {
                if k <= t {
                    v -= ak * y[t - k];
                }
            }
            y[t] = v;
        }
        y
    }

    /// Backward in time, then forward, each pass from rest (module docs).
    pub fn zero_phase(&self, x: &[f64]) -> Vec<f64> {
        if self.is_identity() {
            return x.to_vec();
        }
        let mut rev: Vec<f64> = x.iter().rev().copied().collect();
        rev = self.filter(&rev);
        rev.reverse();
        self.filter(&rev)
    }

    /// `Q(e^{j omega Ts})`.
    pub fn response(&self, omega: f64, ts: f64) -> c64 {
        let zi = c64::new(0.0, -omega * ts).exp();
        let poly = |c: &[f64]| {
            c.iter()
                .rev()
                .fold(c64::new(0.0, 0.0), |acc, v| acc * zi + c64::new(*v, 0.0))
        };
        poly(&self.b) / poly(&self.a)
    }
}

/// `scipy.signal.butter(order, cutoff_hz, fs = 1 / ts)`: the analog
/// prototype's poles `-exp(j pi (2k - n + 1) / (2n))`, scaled to the
/// prewarped cut-off `2 fs tan(pi f_c / fs)`, mapped by the bilinear
/// transform, with `n` zeros at `z = -1` and unit gain at DC.
fn butterworth(order: usize, cutoff_hz: f64, ts: f64) -> Result<QFilter> {
    let fs = 1.0 / ts;
    if !(1..=8).contains(&order) {
        return Err(Error::InvalidParameter {
            name: "q_filter.order",
            reason: format!("1 to 8, got {order}"),
        });
    }
    if !(cutoff_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz < 0.5 * fs) {
        return Err(Error::InvalidParameter {
            name: "q_filter.cutoff_hz",
            reason: format!(
                "must lie in (0, {}) Hz, below the Nyquist frequency of Ts = {ts} s, got {cutoff_hz}",
                0.5 * fs
            ),
        });
    }
    let n = order as f64;
    let warped = 2.0 * fs * (std::f64::consts::PI * cutoff_hz / fs).tan();
    let fs2 = c64::new(2.0 * fs, 0.0);
    let mut k = c64::new(warped.powi(order as i32), 0.0);
    let poles: Vec<c64> = (0..order)
        .map(|i| {
            let m = -(n - 1.0) + 2.0 * i as f64;
            let p = -c64::new(0.0, std::f64::consts::PI * m / (2.0 * n)).exp() * warped;
            k /= fs2 - p;
            (fs2 + p) / (fs2 - p)
        })
        .collect();
    let a = real_poly(&poles);
    let zeros = vec![c64::new(-1.0, 0.0); order];
    let b: Vec<f64> = real_poly(&zeros).iter().map(|v| v * k.re).collect();
    Ok(QFilter { b, a })
}

/// The coefficients (highest power first, monic) of `prod (z - r)`, real
/// parts (the roots come in conjugate pairs).
fn real_poly(roots: &[c64]) -> Vec<f64> {
    let mut c = vec![c64::new(1.0, 0.0)];
    for r in roots {
        let mut next = vec![c64::new(0.0, 0.0); c.len() + 1];
        for (i, v) in c.iter().enumerate() {
            next[i] += v;
            next[i + 1] -= v * r;
        }
        c = next;
    }
    c.iter().map(|v| v.re).collect()
}

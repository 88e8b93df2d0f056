//! The weights of MIMO NOILC (3.1) (issue 28, item 4): `Q` over the outputs,
//! `R` and `S` over the inputs, each block-diagonal in time on the lifted,
//! time-major signals, `Q = blockdiag(Q_0, ..., Q_{N-1})`, one `p x p`
//! block `Q_t` per lifted output sample `y(t + 1)` and one `m x m` block
//! `R_t`, `S_t` per input sample `u(t)`, `t = 0..N-1` (the sample set of the
//! SISO per-sample weights, [`crate::ilc::Weight::Diagonal`]).
//!
//! A [`BlockWeight`] is one of
//! - a number `w` (`w I` on every channel and sample),
//! - one value per channel (`diag(w_1..w_c)`, every sample),
//! - one symmetric `c x c` matrix (every sample: weights that couple the
//!   channels, e.g. the error along a direction of the axes),
//! - one symmetric matrix per sample (`N` of them: time-varying weights,
//!   e.g. zero during a settling window).
//!
//! Every block must be symmetric and positive semidefinite; the learner
//! further needs `M = G^T Q G + R + S` positive definite (dense) or every
//! `R_t + S_t` positive definite (Riccati, constrained).
//!
//! A product `W_t x` skips the zero entries of `W_t`, so a diagonal weight
//! computes exactly the products `w_i x_i` a per-channel vector would.

use crate::error::{Error, Result};
use faer::{Mat, Side};

/// One weight over `c` channels and the `N` lifted samples (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct BlockWeight {
    channels: usize,
    /// Row-major `c x c` blocks: one (every sample) or `N`.
    blocks: Vec<f64>,
    /// `None`: one block for every sample.
    samples: Option<usize>,
    diagonal: bool,
}

/// The weights `Q`, `R`, `S` of (3.1).
#[derive(Debug, Clone, PartialEq)]
pub struct MimoWeights {
    /// Per output (`p x p` blocks).
    pub q: BlockWeight,
    /// Per input (`m x m` blocks).
    pub r: BlockWeight,
    /// Per input (`m x m` blocks).
    pub s: BlockWeight,
}

fn square(name: &'static str, rows: &[Vec<f64>], what: &str) -> Result<usize> {
    let c = rows.len();
    if c == 0 {
        return Err(Error::InvalidWeight {
            name,
            requirement: "a nonempty square matrix",
            detail: format!("{what} has no rows"),
        });
    }
    if let Some(i) = rows.iter().position(|r| r.len() != c) {
        return Err(Error::InvalidWeight {
            name,
            requirement: "a square matrix",
            detail: format!(
                "{what}: row {i} has {} entries, expected {c}",
                rows[i].len()
            ),
        });
    }
    Ok(c)
}

impl BlockWeight {
    /// `diag(w)`, the same on every sample.
    pub fn per_channel(w: &[f64]) -> Self {
        let c = w.len();
        let blocks = (0..c * c)
            .map(|k| if k / c == k % c { w[k / c] } else { 0.0 })
            .collect();
        Self {
            channels: c,
            blocks,
            samples: None,
            diagonal: true,
        }
    }

    /// One matrix (its rows), the same on every sample. Errors unless the
    /// rows form a nonempty square matrix (symmetry and definiteness:
    /// [`Self::validate`]).
    pub fn matrix(name: &'static str, rows: &[Vec<f64>]) -> Result<Self> {
        let c = square(name, rows, "the matrix")?;
        let blocks: Vec<f64> = rows.iter().flatten().copied().collect();
        Ok(Self {
            diagonal: is_diagonal(&blocks, c),
            channels: c,
            blocks,
            samples: None,
        })
    }

    /// One matrix per lifted sample (module docs), all of one size.
    pub fn per_sample(name: &'static str, blocks: &[Vec<Vec<f64>>]) -> Result<Self> {
        let first = blocks.first().ok_or(Error::InvalidWeight {
            name,
            requirement: "one matrix per sample",
            detail: "no matrices were given".into(),
        })?;
        let c = square(name, first, "the matrix of sample 0")?;
        let mut flat = Vec::with_capacity(blocks.len() * c * c);
        for (t, b) in blocks.iter().enumerate() {
            let ct = square(name, b, &format!("the matrix of sample {t}"))?;
            if ct != c {
                return Err(Error::InvalidWeight {
                    name,
                    requirement: "matrices of one size",
                    detail: format!("sample {t} is {ct} x {ct}, sample 0 is {c} x {c}"),
                });
            }
            flat.extend(b.iter().flatten());
        }
        Ok(Self {
            diagonal: flat.chunks_exact(c * c).all(|b| is_diagonal(b, c)),
            channels: c,
            blocks: flat,
            samples: Some(blocks.len()),
        })
    }

    /// One diagonal per lifted sample: `rows[t]` is `diag(W_t)`.
    pub fn per_sample_diagonal(name: &'static str, rows: &[Vec<f64>]) -> Result<Self> {
        let c = rows.first().map_or(0, Vec::len);
        if let Some(t) = rows.iter().position(|r| r.len() != c || c == 0) {
            return Err(Error::InvalidWeight {
                name,
                requirement: "one value per channel on every sample",
                detail: format!("sample {t} has {} values, sample 0 {c}", rows[t].len()),
            });
        }
        let blocks = rows
            .iter()
            .flat_map(|r| (0..c * c).map(move |k| if k / c == k % c { r[k / c] } else { 0.0 }))
            .collect();
        Ok(Self {
            channels: c,
            blocks,
            samples: Some(rows.len()),
            diagonal: true,
        })
    }

    /// Channels `c`.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// `Some(N)` for per-sample blocks, `None` for one block on every sample.
    pub fn samples(&self) -> Option<usize> {
        self.samples
    }

    /// Whether every block is diagonal.
    pub fn is_diagonal(&self) -> bool {
        self.diagonal
    }

    /// The one diagonal of a weight that is diagonal and the same on every
    /// sample.
    pub fn per_channel_values(&self) -> Option<Vec<f64>> {
        let c = self.channels;
        (self.diagonal && self.samples.is_none())
            .then(|| (0..c).map(|i| self.blocks[i * c + i]).collect())
    }

    /// The block `W_t`, row-major.
    pub fn block(&self, t: usize) -> &[f64] {
        let cc = self.channels * self.channels;
        match self.samples {
            None => &self.blocks[..cc],
            Some(_) => &self.blocks[t * cc..(t + 1) * cc],
        }
    }

    /// `out = W_t x`, skipping zero entries (module docs).
    pub fn apply(&self, t: usize, x: &[f64], out: &mut [f64]) {
        let c = self.channels;
        for (o, row) in out.iter_mut().zip(self.block(t).chunks_exact(c)) {
            let mut acc = 0.0;
            let mut first = true;
            for (w, v) in row.iter().zip(x) {
                if *w != 0.0 {
                    acc = if first { w * v } else { acc + w * v };
                    first = false;
                }
            }
            *o = acc;
        }
    }

    /// `x^T W_t x`.
    pub fn quadratic(&self, t: usize, x: &[f64]) -> f64 {
        let mut wx = vec![0.0; self.channels];
        self.apply(t, x, &mut wx);
        wx.iter().zip(x).map(|(a, b)| a * b).sum()
    }

    /// `sum_t x_t^T W_t x_t` over a time-major `x` (`c N`).
    pub fn lifted_quadratic(&self, x: &[f64]) -> f64 {
        x.chunks_exact(self.channels)
            .enumerate()
            .map(|(t, xt)| self.quadratic(t, xt))
            .sum()
    }

    /// Checks `channels` channels, `horizon` samples when per sample, finite
    /// symmetric positive semidefinite blocks; errors name the sample and
    /// the entry.
    pub fn validate(&self, name: &'static str, channels: usize, horizon: usize) -> Result<()> {
        let c = self.channels;
        if c != channels {
            return Err(Error::InvalidWeight {
                name,
                requirement: "one row and column per channel",
                detail: format!("{channels} channels, the weight has {c}"),
            });
        }
        if let Some(n) = self.samples.filter(|n| *n != horizon) {
            return Err(Error::InvalidWeight {
                name,
                requirement: "one matrix per lifted sample (N)",
                detail: format!("N = {horizon}, {n} were given"),
            });
        }
        let at = |t: usize| match self.samples {
            Some(_) => format!("sample {t}: "),
            None => String::new(),
        };
        let tiny = 1.0 / crate::error::MAX_MAGNITUDE;
        for (t, b) in self.blocks.chunks_exact(c * c).enumerate() {
            let bad = |requirement: &'static str, detail: String| Error::InvalidWeight {
                name,
                requirement,
                detail: format!("{}{detail}", at(t)),
            };
            if let Some(k) = b.iter().position(|v| !v.is_finite()) {
                return Err(bad(
                    "finite",
                    format!("entry ({}, {}) is {}", k / c, k % c, b[k]),
                ));
            }
            if let Some(k) = b.iter().position(|v| *v != 0.0 && v.abs() < tiny) {
                return Err(bad(
                    "zero or of magnitude at least 1e-150",
                    format!("entry ({}, {}) is {:e}", k / c, k % c, b[k]),
                ));
            }
            let max = b.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for i in 0..c {
                for j in 0..i {
                    if (b[i * c + j] - b[j * c + i]).abs() > 1e-12 * max {
                        return Err(bad(
                            "symmetric",
                            format!(
                                "entry ({i}, {j}) = {} but ({j}, {i}) = {}",
                                b[i * c + j],
                                b[j * c + i]
                            ),
                        ));
                    }
                }
            }
            if self.diagonal {
                if let Some(i) = (0..c).find(|&i| b[i * c + i] < 0.0) {
                    return Err(bad(
                        "positive semidefinite",
                        format!("diagonal entry {i} is {}", b[i * c + i]),
                    ));
                }
            } else {
                let m = Mat::from_fn(c, c, |i, j| b[i * c + j]);
                let ev = m
                    .self_adjoint_eigenvalues(Side::Lower)
                    .map_err(|_| Error::Numerical("eigenvalues of a weight did not converge"))?;
                if ev[0] < -1e-12 * max * c as f64 {
                    return Err(bad(
                        "positive semidefinite",
                        format!("its smallest eigenvalue is {:e}", ev[0]),
                    ));
                }
            }
        }
        Ok(())
    }
}

fn is_diagonal(b: &[f64], c: usize) -> bool {
    b.iter()
        .enumerate()
        .all(|(k, v)| k / c == k % c || *v == 0.0)
}

impl MimoWeights {
    /// One value per output in `q`, per input in `r` and `s`, every sample.
    pub fn per_axis(q: &[f64], r: &[f64], s: &[f64]) -> Self {
        Self {
            q: BlockWeight::per_channel(q),
            r: BlockWeight::per_channel(r),
            s: BlockWeight::per_channel(s),
        }
    }

    /// `p` outputs, `m` inputs, `horizon` lifted samples; every block
    /// symmetric positive semidefinite ([`BlockWeight::validate`]).
    pub fn validate(&self, p: usize, m: usize, horizon: usize) -> Result<()> {
        let (cq, cr, cs) = (self.q.channels, self.r.channels, self.s.channels);
        if cq != p || cr != m || cs != m {
            return Err(Error::InvalidParameter {
                name: "weights",
                reason: format!(
                    "q needs one weight per output and r, s one per input: the loop has {p} \
                     outputs and {m} inputs; got {cq}, {cr}, {cs}"
                ),
            });
        }
        // A negative per-axis value, named as it was given.
        for (w, name) in [(&self.q, "q"), (&self.r, "r"), (&self.s, "s")] {
            let Some(v) = w.per_channel_values() else {
                continue;
            };
            if let Some(i) = v.iter().position(|x| *x < 0.0) {
                return Err(Error::InvalidParameter {
                    name: "weights",
                    reason: format!("{name}[{i}] = {} is negative", v[i]),
                });
            }
        }
        self.q.validate("Q", p, horizon)?;
        self.r.validate("R", m, horizon)?;
        self.s.validate("S", m, horizon)
    }

    /// `rho_t = R_t + S_t` (`m x m`, row-major).
    pub fn rho(&self, t: usize) -> Vec<f64> {
        self.r
            .block(t)
            .iter()
            .zip(self.s.block(t))
            .map(|(a, b)| a + b)
            .collect()
    }

    /// Whether every weight is the same on every sample.
    pub fn is_constant(&self) -> bool {
        [&self.q, &self.r, &self.s]
            .iter()
            .all(|w| w.samples.is_none())
    }

    /// The cost (3.1) of a trial, time-major: `e` (`p N`) the lifted error,
    /// `du` (`m N`) the change of the feedforward, `u` (`m N`) the
    /// feedforward.
    pub fn cost(&self, e: &[f64], du: &[f64], u: &[f64]) -> f64 {
        self.q.lifted_quadratic(e) + self.r.lifted_quadratic(du) + self.s.lifted_quadratic(u)
    }
}

//! Linear-time MIMO NOILC: the update (3.5) of [`super::MimoNoilc`] by a
//! Riccati recursion on the loop's state space, never forming `G`
//! (issue 28, item 4). The SISO derivation of [`crate::ilc::RiccatiNoilc`]
//! with matrix gains: for the loop `xi(t+1) = A xi(t) + B du(t)`,
//! `y(t) = C xi(t)` (`n` states, `m` inputs, `p` outputs), the blocks
//! `Q_t` on `y(t)` and `R_t`, `S_t` on `u(t)` ([`super::weights`]: per axis,
//! one matrix or one per sample), `rho_t = R_t + S_t` and
//! `v(t) = -rho_t^{-1} S_t u_k(t)`, backwards from `P_N = C^T Q_N C`:
//!
//! - `Gamma_t = (rho_t + B^T P_{t+1} B)^{-1}` (`m x m`),
//!   `K_t = Gamma_t B^T P_{t+1} A` (`m x n`),
//! - `P_t = [t > 0] C^T Q_t C + A^T P_{t+1} A - (B^T P_{t+1} A)^T K_t`,
//! - `s_t = [t > 0] C^T Q_t e_k(t) + (A - B K_t)^T (s_{t+1} - P_{t+1} B v(t))`,
//! - `k_t = Gamma_t (B^T P_{t+1} B v(t) - B^T s_{t+1})`,
//!
//! and forwards from `xi(0) = 0`: `du(t) = -K_t xi(t) - k_t + v(t)`,
//! `xi(t+1) = A xi(t) + B du(t)`. `K_t`, `P_{t+1} B` and `Gamma_t` depend on
//! the model and the weights only: computed once in `O(N n^3)` time and
//! kept in `N (2 n m + m^2)` numbers (and the weights, when they vary per
//! sample); each update is two passes of `O(N n^2)`. Equal to the dense
//! update to 1e-9 (tested).

use super::{DecentralisedLoop, MimoLearner, MimoWeights};
use crate::error::{check_finite, Error, Result};
use faer::linalg::solvers::{DenseSolveCore, Llt};
use faer::{Mat, Side};

/// MIMO NOILC by Riccati recursion.
#[derive(Debug, Clone)]
pub struct MimoRiccati {
    /// `A` (`n x n`), `B` (`n x m`), `C` (`p x n`), row-major.
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    n: usize,
    m: usize,
    p: usize,
    horizon: usize,
    weights: MimoWeights,
    /// `rho_t^{-1}` (`m x m`, row-major, one or `N`) when some `rho_t` is
    /// not diagonal; `None`: `v(t)_i = -(S_t u_k(t))_i / rho_t[i, i]`.
    rho_inv: Option<Vec<f64>>,
    /// `K_t` (`m x n`), `P_{t+1} B` (`n x m`), `Gamma_t` (`m x m`) per `t`,
    /// row-major.
    k_gain: Vec<f64>,
    pb: Vec<f64>,
    gamma: Vec<f64>,
}

/// `out = M x` for a row-major `rows x cols` matrix.
fn mul(mat: &[f64], cols: usize, x: &[f64], out: &mut [f64]) {
    for (o, row) in out.iter_mut().zip(mat.chunks_exact(cols)) {
        *o = row.iter().zip(x).map(|(a, b)| a * b).sum();
    }
}

/// `out = M^T x` for a row-major `rows x cols` matrix.
fn mul_t(mat: &[f64], cols: usize, x: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    for (row, xi) in mat.chunks_exact(cols).zip(x) {
        for (o, a) in out.iter_mut().zip(row) {
            *o += a * xi;
        }
    }
}

fn row_major(x: &Mat<f64>) -> Vec<f64> {
    (0..x.nrows())
        .flat_map(|i| (0..x.ncols()).map(move |j| x[(i, j)]))
        .collect()
}

impl MimoRiccati {
    /// The recursion for `lp`'s feedforward model over `horizon` lifted
    /// samples (`u_ff(0..N-1)` to `y(1..N)`, the common one-sample shift of
    /// [`DecentralisedLoop::lifted`]) and the weights; every `R_t + S_t`
    /// positive definite.
    pub fn new(lp: &DecentralisedLoop, horizon: usize, weights: &MimoWeights) -> Result<Self> {
        let sys = lp.feedforward_system()?;
        let (n, m, p) = (sys.order(), sys.inputs(), sys.outputs());
        if horizon == 0 {
            return Err(Error::InvalidParameter {
                name: "trial length",
                reason: "N must be at least 1".into(),
            });
        }
        weights.validate(p, m, horizon)?;
        let rho_inv = rho_inverses(weights, m, horizon)?;
        let h1 = &sys.markov(2)?[1];
        let det = h1.determinant();
        if !(det.is_finite() && det.abs() > 1e-300) {
            return Err(super::singular_h1(det));
        }
        let (a, b, c) = (sys.a(), sys.b(), sys.c());
        // C^T Q_k C for the lifted sample k (y(k + 1)), skipping zero
        // entries of Q_k: a diagonal Q_k gives sum_o c_oi q_o c_oj.
        let ctqc = |k: usize| {
            let qk = weights.q.block(k);
            Mat::from_fn(n, n, |i, j| {
                (0..p)
                    .map(|o| {
                        (0..p)
                            .filter(|l| qk[o * p + l] != 0.0)
                            .map(|l| c[(o, i)] * qk[o * p + l] * c[(l, j)])
                            .sum::<f64>()
                    })
                    .sum()
            })
        };
        let constant_q = weights.q.samples().is_none().then(|| ctqc(0));
        let ctqc_at = |k: usize| match &constant_q {
            Some(x) => x.clone(),
            None => ctqc(k),
        };
        let mut k_gain = Vec::with_capacity(horizon * m * n);
        let mut pb_all = Vec::with_capacity(horizon * n * m);
        let mut gamma_all = Vec::with_capacity(horizon * m * m);
        let mut pm = ctqc_at(horizon - 1);
        // Filled backwards, reversed at the end.
        for t in (0..horizon).rev() {
            let pb = &pm * b;
            let mut btpb = b.transpose() * &pb;
            for (k, v) in weights.rho(t).iter().enumerate() {
                if *v != 0.0 {
                    btpb[(k / m, k % m)] += v;
                }
            }
            let gamma = Llt::new(btpb.as_ref(), Side::Lower)
                .map_err(|_| Error::Numerical("the Riccati recursion lost positive definiteness"))?
                .inverse();
            let btpa = pb.transpose() * a;
            let k = &gamma * &btpa;
            let mut next = a.transpose() * (&pm * a) - btpa.transpose() * &k;
            if t > 0 {
                next += ctqc_at(t - 1);
            }
            // Symmetrise against round-off drift.
            pm = Mat::from_fn(n, n, |i, j| 0.5 * (next[(i, j)] + next[(j, i)]));
            if !(0..n).all(|i| (0..n).all(|j| pm[(i, j)].is_finite())) {
                return Err(Error::Numerical("the Riccati recursion overflowed"));
            }
            // Stored in reverse time, blocks kept whole.
            k_gain.extend(row_major(&k).into_iter().rev());
            pb_all.extend(row_major(&pb).into_iter().rev());
            gamma_all.extend(row_major(&gamma).into_iter().rev());
        }
        k_gain.reverse();
        pb_all.reverse();
        gamma_all.reverse();
        Ok(Self {
            a: row_major(a),
            b: row_major(b),
            c: row_major(c),
            n,
            m,
            p,
            horizon,
            weights: weights.clone(),
            rho_inv,
            k_gain,
            pb: pb_all,
            gamma: gamma_all,
        })
    }

    /// Bytes held by the precomputed recursion.
    pub fn memory_bytes(&self) -> usize {
        let w = &self.weights;
        let per_sample = [&w.q, &w.r, &w.s]
            .iter()
            .filter_map(|x| x.samples().map(|k| k * x.channels() * x.channels()))
            .sum::<usize>();
        8 * (self.k_gain.len()
            + self.pb.len()
            + self.gamma.len()
            + per_sample
            + self.rho_inv.as_ref().map_or(0, Vec::len))
    }

    /// `v(t) = -rho_t^{-1} S_t u_k(t)` over the time-major `u` (module docs).
    fn shift(&self, u: &[f64]) -> Vec<f64> {
        let m = self.m;
        let mut su = vec![0.0; m];
        let mut v = Vec::with_capacity(u.len());
        for (t, ut) in u.chunks_exact(m).enumerate() {
            self.weights.s.apply(t, ut, &mut su);
            match &self.rho_inv {
                None => {
                    let rho = self.weights.rho(t);
                    v.extend((0..m).map(|i| -su[i] / rho[i * m + i]));
                }
                Some(inv) => {
                    let k = if inv.len() == m * m { 0 } else { t };
                    let block = &inv[k * m * m..(k + 1) * m * m];
                    v.extend(
                        block
                            .chunks_exact(m)
                            .map(|row| -row.iter().zip(&su).map(|(a, b)| a * b).sum::<f64>()),
                    );
                }
            }
        }
        v
    }

    /// Lifted samples `N`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
}

impl MimoLearner for MimoRiccati {
    fn update(&self, u: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        let (n, m, p, len) = (self.n, self.m, self.p, self.horizon);
        if u.len() != m * len || e.len() != p * len {
            return Err(Error::DimensionMismatch {
                what: "time-major u (m N) and e (p N)",
                expected: (m + p) * len,
                found: u.len() + e.len(),
            });
        }
        check_finite("feedforward u_ff", u)?;
        check_finite("lifted error e", e)?;
        let v = self.shift(u);
        // s_N = C^T Q_N e(N); Q_t weighs y(t), the lifted sample t - 1.
        let qe = |t: usize, out: &mut Vec<f64>| {
            self.weights
                .q
                .apply(t - 1, &e[(t - 1) * p..t * p], out.as_mut_slice());
        };
        let mut qet = vec![0.0; p];
        qe(len, &mut qet);
        let mut s = vec![0.0; n];
        mul_t(&self.c, n, &qet, &mut s);
        let (mut y, mut aty, mut cte) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let (mut bty, mut kty, mut pbv) = (vec![0.0; m], vec![0.0; n], vec![0.0; n]);
        let mut rhs = vec![0.0; m];
        let mut ff = vec![0.0; m * len];
        for t in (0..len).rev() {
            let pbt = &self.pb[t * n * m..(t + 1) * n * m];
            let kt = &self.k_gain[t * m * n..(t + 1) * m * n];
            let gt = &self.gamma[t * m * m..(t + 1) * m * m];
            let vt = &v[t * m..(t + 1) * m];
            // k_t = Gamma (B^T P B v - B^T s) = Gamma B^T (P B v - s).
            mul(pbt, m, vt, &mut pbv);
            for i in 0..n {
                y[i] = pbv[i] - s[i];
            }
            mul_t(&self.b, m, &y, &mut rhs);
            mul(gt, m, &rhs, &mut ff[t * m..(t + 1) * m]);
            // s_t = [t > 0] C^T Q e(t) + (A - B K)^T (s - P B v).
            for i in 0..n {
                y[i] = s[i] - pbv[i];
            }
            mul_t(&self.a, n, &y, &mut aty);
            mul_t(&self.b, m, &y, &mut bty);
            mul_t(kt, n, &bty, &mut kty);
            if t > 0 {
                qe(t, &mut qet);
                mul_t(&self.c, n, &qet, &mut cte);
            } else {
                cte.fill(0.0);
            }
            for i in 0..n {
                s[i] = cte[i] + aty[i] - kty[i];
            }
        }
        // Forward pass from xi(0) = 0.
        let (mut xi, mut next, mut kx, mut bdu) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; m], vec![0.0; n]);
        let mut out = Vec::with_capacity(m * len);
        let mut du = vec![0.0; m];
        for t in 0..len {
            let kt = &self.k_gain[t * m * n..(t + 1) * m * n];
            mul(kt, n, &xi, &mut kx);
            for i in 0..m {
                du[i] = -kx[i] - ff[t * m + i] + v[t * m + i];
            }
            mul(&self.a, n, &xi, &mut next);
            mul(&self.b, m, &du, &mut bdu);
            for i in 0..n {
                xi[i] = next[i] + bdu[i];
            }
            out.extend(du.iter().zip(&u[t * m..(t + 1) * m]).map(|(d, ui)| ui + d));
        }
        check_finite("NOILC update", &out)?;
        Ok(out)
    }
}

/// `rho_t^{-1}` when some `rho_t = R_t + S_t` is not diagonal (one block
/// when the weights are the same on every sample), after checking every
/// `rho_t` positive definite; errors name the input or the sample.
fn rho_inverses(w: &MimoWeights, m: usize, horizon: usize) -> Result<Option<Vec<f64>>> {
    let count = if w.r.samples().is_none() && w.s.samples().is_none() {
        1
    } else {
        horizon
    };
    let diagonal = w.r.is_diagonal() && w.s.is_diagonal();
    let mut inv = Vec::new();
    for t in 0..count {
        let rho = w.rho(t);
        let at = if count > 1 {
            format!("sample {t}: ")
        } else {
            String::new()
        };
        if diagonal {
            if let Some(i) = (0..m).find(|&i| rho[i * m + i] <= 0.0) {
                return Err(Error::InvalidWeight {
                    name: "R + S",
                    requirement: "positive on every input for the Riccati backend",
                    detail: format!("{at}r[{i}] + s[{i}] = {}", rho[i * m + i]),
                });
            }
            continue;
        }
        let mat = Mat::from_fn(m, m, |i, j| rho[i * m + j]);
        let llt = Llt::new(mat.as_ref(), Side::Lower).map_err(|_| Error::InvalidWeight {
            name: "R + S",
            requirement: "positive definite for the Riccati backend",
            detail: format!("{at}R_t + S_t is singular or indefinite"),
        })?;
        inv.extend(row_major(&llt.inverse()));
    }
    Ok((!diagonal).then_some(inv))
}

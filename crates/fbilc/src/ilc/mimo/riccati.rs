//! Linear-time MIMO NOILC: the update (3.5) of [`super::MimoNoilc`] by a
//! Riccati recursion on the loop's state space, never forming `G`
//! (issue 28, item 4). The SISO derivation of [`crate::ilc::RiccatiNoilc`]
//! with matrix gains: for the loop `xi(t+1) = A xi(t) + B du(t)`,
//! `y(t) = C xi(t)` (`n` states, `m` inputs, `p` outputs), per-output `Q`,
//! per-input `R`, `S` (diagonal), `v = -S u_k / (R + S)` and
//! `rho = R + S`, backwards from `P_N = C^T Q C`:
//!
//! - `Gamma_t = (rho + B^T P_{t+1} B)^{-1}` (`m x m`),
//!   `K_t = Gamma_t B^T P_{t+1} A` (`m x n`),
//! - `P_t = [t > 0] C^T Q C + A^T P_{t+1} A - (B^T P_{t+1} A)^T K_t`,
//! - `s_t = [t > 0] C^T Q e_k(t) + (A - B K_t)^T (s_{t+1} - P_{t+1} B v(t))`,
//! - `k_t = Gamma_t (B^T P_{t+1} B v(t) - B^T s_{t+1})`,
//!
//! and forwards from `xi(0) = 0`: `du(t) = -K_t xi(t) - k_t + v(t)`,
//! `xi(t+1) = A xi(t) + B du(t)`. `K_t`, `P_{t+1} B` and `Gamma_t` depend on
//! the model and the weights only: computed once in `O(N n^3)` time and
//! kept in `N (2 n m + m^2)` numbers; each update is two passes of
//! `O(N n^2)`. Equal to the dense update to 1e-9 (tested).

use super::{DecentralisedLoop, MimoLearner};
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
    q: Vec<f64>,
    r: Vec<f64>,
    s: Vec<f64>,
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
    /// The recursion for `lp`'s feedforward model over `n` lifted samples
    /// (`u_ff(0..N-1)` to `y(1..N)`, the common one-sample shift of
    /// [`DecentralisedLoop::lifted`]), `q` per output, `r` and `s` per
    /// input; `r + s > 0` on every input.
    pub fn new(
        lp: &DecentralisedLoop,
        horizon: usize,
        q: &[f64],
        r: &[f64],
        s: &[f64],
    ) -> Result<Self> {
        let sys = lp.feedforward_system()?;
        let (n, m, p) = (sys.order(), sys.inputs(), sys.outputs());
        if horizon == 0 {
            return Err(Error::InvalidParameter {
                name: "trial length",
                reason: "N must be at least 1".into(),
            });
        }
        super::check_weights(p, m, q, r, s)?;
        if let Some(i) = (0..m).find(|&i| r[i] + s[i] <= 0.0) {
            return Err(Error::InvalidWeight {
                name: "R + S",
                requirement: "positive on every input for the Riccati backend",
                detail: format!("r[{i}] + s[{i}] = 0"),
            });
        }
        let h1 = &sys.markov(2)?[1];
        let det = h1.determinant();
        if !(det.is_finite() && det.abs() > 1e-300) {
            return Err(super::singular_h1(det));
        }
        let (a, b, c) = (sys.a(), sys.b(), sys.c());
        let ctqc = Mat::from_fn(n, n, |i, j| {
            (0..p).map(|k| c[(k, i)] * q[k] * c[(k, j)]).sum()
        });
        let mut k_gain = Vec::with_capacity(horizon * m * n);
        let mut pb_all = Vec::with_capacity(horizon * n * m);
        let mut gamma_all = Vec::with_capacity(horizon * m * m);
        let mut pm = ctqc.clone();
        // Filled backwards, reversed at the end.
        for t in (0..horizon).rev() {
            let pb = &pm * b;
            let mut btpb = b.transpose() * &pb;
            for i in 0..m {
                btpb[(i, i)] += r[i] + s[i];
            }
            let gamma = Llt::new(btpb.as_ref(), Side::Lower)
                .map_err(|_| Error::Numerical("the Riccati recursion lost positive definiteness"))?
                .inverse();
            let btpa = pb.transpose() * a;
            let k = &gamma * &btpa;
            let mut next = a.transpose() * (&pm * a) - btpa.transpose() * &k;
            if t > 0 {
                next += &ctqc;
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
            q: q.to_vec(),
            r: r.to_vec(),
            s: s.to_vec(),
            k_gain,
            pb: pb_all,
            gamma: gamma_all,
        })
    }

    /// Bytes held by the precomputed recursion.
    pub fn memory_bytes(&self) -> usize {
        8 * (self.k_gain.len() + self.pb.len() + self.gamma.len())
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
        let v: Vec<f64> = u
            .iter()
            .enumerate()
            .map(|(i, ui)| {
                let j = i % m;
                -self.s[j] * ui / (self.r[j] + self.s[j])
            })
            .collect();
        // s_N = C^T Q e(N).
        let qe = |t: usize, out: &mut Vec<f64>| {
            out.clear();
            out.extend((0..p).map(|k| self.q[k] * e[(t - 1) * p + k]));
        };
        let mut qet = Vec::with_capacity(p);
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

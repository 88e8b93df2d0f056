//! Linear-time NOILC: the update (3.5) computed by a Riccati recursion on the
//! closed-loop state space, never forming `G_d` (Amann, Owens and Rogers 1996).
//!
//! ## Derivation
//! The closed loop from `u_ff` to `y` is `xi(t+1) = A xi(t) + B u(t)`,
//! `y(t) = C xi(t)` (plant plus PID states, [`crate::plant::AugmentedLoop`]),
//! so `G_d du` is the response `C xi(t)`, `t = 1..N`, to `du(0..N-1)` from
//! `xi(0) = 0`. With diagonal, possibly time-varying weights `q(t)`
//! (`t = 1..N`), `r(t)`, `s(t)` (`t = 0..N-1`), the cost (3.1) of the step
//! `du = u_{k+1} - u_k` is
//!
//! `sum_t q(t) (e_k(t) - C xi(t))^2 + sum_t [ r(t) du(t)^2 + s(t) (u_k(t) + du(t))^2 ]`.
//!
//! Completing the square in `du`,
//! `r du^2 + s (u + du)^2 = (r + s) (du - v)^2 + const`, `v = -s u / (r + s)`,
//! so with `w = du - v` and `rho = r + s` the problem is the LQ tracking problem
//!
//! `min sum_{t=1}^{N} q(t) (e_k(t) - C xi(t))^2 + sum_{t=0}^{N-1} rho(t) w(t)^2`,
//! `xi(t+1) = A xi(t) + B w(t) + B v(t)`, `xi(0) = 0`.
//!
//! Dynamic programming with `V_t(xi) = xi^T P_t xi - 2 xi^T s_t + const` gives,
//! backwards from `P_N = q(N) C^T C`, `s_N = q(N) C^T e_k(N)`:
//!
//! - `g_t = 1 / (rho(t) + B^T P_{t+1} B)`, `K_t = g_t B^T P_{t+1} A` (row),
//! - `P_t = q(t) C^T C + A^T P_{t+1} A - g_t (A^T P_{t+1} B)(B^T P_{t+1} A)`
//!   (with `q(0) = 0`: `y(0)` does not depend on the feedforward),
//! - `s_t = q(t) C^T e_k(t) + (A - B K_t)^T (s_{t+1} - P_{t+1} B v(t))`,
//! - `k_t = g_t (B^T P_{t+1} B v(t) - B^T s_{t+1})`,
//!
//! and forwards from `xi(0) = 0`: `w(t) = -K_t xi(t) - k_t`,
//! `du(t) = w(t) + v(t)`, `xi(t+1) = A xi(t) + B du(t)`.
//!
//! `P_t`, `K_t`, `g_t` and `P_{t+1} B` depend only on the model and the
//! weights: they are computed once ([`RiccatiNoilc::new`], `O(N n^3)` time,
//! `O(N n)` memory); each trial is one backward pass for `s_t`, `k_t` and one
//! forward pass, `O(N n^2)`. The result equals the dense update
//! `u_k + M^{-1}(G_d^T Q e_k - S u_k)` of [`crate::ilc::DenseNoilc`] (tested to
//! 1e-9 relative).
//!
//! ## References
//! - N. Amann, D. H. Owens, E. Rogers, "Iterative learning control for
//!   discrete-time systems with exponential rate of convergence", IEE Proc.
//!   Control Theory Appl. 143(2), 1996.
//! - B. D. O. Anderson, J. B. Moore, *Optimal Control: Linear Quadratic
//!   Methods*, Prentice Hall 1990, Ch. 2 and 4 (finite-horizon LQ tracking).

use crate::error::{check_finite, check_len, Error, Result};
use crate::ilc::Learner;
use crate::ilc::NoilcWeights;
use crate::plant::AugmentedLoop;

/// Per-sample diagonal weights of the linear-time backend.
#[derive(Debug, Clone, PartialEq)]
struct Diagonals {
    q: Vec<f64>,
    r: Vec<f64>,
    s: Vec<f64>,
}

/// NOILC by Riccati recursion; the same [`Learner`] face as the dense backend.
#[derive(Debug, Clone)]
pub struct RiccatiNoilc {
    a: Vec<f64>, // n x n, row-major
    b: Vec<f64>,
    c: Vec<f64>,
    n_states: usize,
    horizon: usize,
    /// The relative degree the window is shifted by.
    shift: usize,
    weights: NoilcWeights,
    diag: Diagonals,
    /// `K_t`, `t = 0..N-1`, rows of length n.
    k_gain: Vec<f64>,
    /// `P_{t+1} B`, `t = 0..N-1`.
    pb: Vec<f64>,
    /// `g_t`.
    g: Vec<f64>,
}

impl RiccatiNoilc {
    /// The learner for `loop_` tracking `y_d(0..N)` (only its length is
    /// used: the recursion depends on the model and the weights alone). The
    /// same face as [`crate::ilc::DenseNoilc::from_loop`].
    ///
    /// With relative degree `r > 1` the recursion runs on the shifted loop
    /// (output `C A^{r-1}`, [`crate::plant::AugmentedLoop::shifted`])
    /// over `N - r + 1` samples, the window of [`crate::ilc::lifted`]; the weights
    /// are those of that window.
    pub fn from_loop(
        loop_: &crate::plant::ClosedLoop,
        y_d: &[f64],
        weights: NoilcWeights,
    ) -> Result<Self> {
        crate::error::check_reference_len(y_d)?;
        let n = y_d.len() - 1;
        let r = loop_.relative_degree(n)?;
        let mut l = Self::new(&loop_.augmented().shifted(r), n + 1 - r, weights)?;
        l.shift = r;
        Ok(l)
    }

    /// Runs the Riccati recursion for the loop `sys` over `n` lifted samples.
    ///
    /// Errors unless every weight is a scalar or a diagonal (use the dense
    /// backend for matrix weights), and unless `r(t) + s(t) > 0` for all `t`.
    pub fn new(sys: &AugmentedLoop, n: usize, weights: NoilcWeights) -> Result<Self> {
        if n == 0 {
            return Err(Error::InvalidParameter {
                name: "trial length",
                reason: "N must be at least 1".into(),
            });
        }
        weights.validate(n)?;
        let diag = |w: &crate::ilc::Weight, name: &'static str| {
            w.diagonal(n).ok_or(Error::InvalidWeight {
                name,
                requirement: "diagonal for the Riccati backend",
                detail: "dense weights need the dense backend".into(),
            })
        };
        let diag = Diagonals {
            q: diag(&weights.q, "Q")?,
            r: diag(&weights.r, "R")?,
            s: diag(&weights.s, "S")?,
        };
        if let Some(t) = (0..n).find(|&t| diag.r[t] + diag.s[t] <= 0.0) {
            return Err(Error::InvalidWeight {
                name: "R + S",
                requirement: "positive on every sample for the Riccati backend",
                detail: format!("r({t}) + s({t}) = 0"),
            });
        }
        let ns = sys.b_ff.len();
        let a: Vec<f64> = (0..ns * ns).map(|k| sys.a[(k / ns, k % ns)]).collect();
        let (b, c) = (sys.b_ff.clone(), sys.c.clone());
        let mut k_gain = vec![0.0; n * ns];
        let mut pb = vec![0.0; n * ns];
        let mut g = vec![0.0; n];
        // P_N = q(N) C^T C; the lifted q(t), t = 1..N, is diag.q[t - 1].
        let mut p: Vec<f64> = (0..ns * ns)
            .map(|k| diag.q[n - 1] * c[k / ns] * c[k % ns])
            .collect();
        let mut pa = vec![0.0; ns * ns];
        let mut next = vec![0.0; ns * ns];
        for t in (0..n).rev() {
            // P_{t+1} is in p.
            let pbt: Vec<f64> = (0..ns)
                .map(|i| (0..ns).map(|j| p[i * ns + j] * b[j]).sum())
                .collect();
            let btpb: f64 = (0..ns).map(|i| b[i] * pbt[i]).sum();
            let gt = 1.0 / (diag.r[t] + diag.s[t] + btpb);
            // P A
            for i in 0..ns {
                for j in 0..ns {
                    pa[i * ns + j] = (0..ns).map(|m| p[i * ns + m] * a[m * ns + j]).sum();
                }
            }
            // B^T P A (row) = (P B)^T A since P is symmetric.
            let btpa: Vec<f64> = (0..ns)
                .map(|j| (0..ns).map(|m| pbt[m] * a[m * ns + j]).sum())
                .collect();
            for j in 0..ns {
                k_gain[t * ns + j] = gt * btpa[j];
            }
            pb[t * ns..(t + 1) * ns].copy_from_slice(&pbt);
            g[t] = gt;
            // P_t = q(t) C^T C + A^T P A - g (A^T P B)(B^T P A), q(0) = 0.
            let qt = if t == 0 { 0.0 } else { diag.q[t - 1] };
            for i in 0..ns {
                for j in i..ns {
                    let atpa: f64 = (0..ns).map(|m| a[m * ns + i] * pa[m * ns + j]).sum();
                    let v = qt * c[i] * c[j] + atpa - gt * btpa[i] * btpa[j];
                    next[i * ns + j] = v;
                    next[j * ns + i] = v;
                }
            }
            std::mem::swap(&mut p, &mut next);
            if !p.iter().all(|v| v.is_finite()) {
                return Err(Error::Numerical("the Riccati recursion overflowed"));
            }
        }
        Ok(Self {
            a,
            b,
            c,
            n_states: ns,
            horizon: n,
            shift: 1,
            weights,
            diag,
            k_gain,
            pb,
            g,
        })
    }

    /// Bytes held by the precomputed recursion (`O(N n)`).
    pub fn memory_bytes(&self) -> usize {
        8 * (self.k_gain.len() + self.pb.len() + self.g.len() + 3 * self.horizon)
    }
}

impl Learner for RiccatiNoilc {
    fn n(&self) -> usize {
        self.horizon
    }

    fn update(&self, u_ff: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        let (n, ns) = (self.horizon, self.n_states);
        check_len("feedforward u_ff", u_ff, n)?;
        check_len("lifted error e", e, n)?;
        check_finite("feedforward u_ff", u_ff)?;
        check_finite("lifted error e", e)?;
        let (a, b, c, d) = (&self.a, &self.b, &self.c, &self.diag);
        let v: Vec<f64> = (0..n)
            .map(|t| -d.s[t] * u_ff[t] / (d.r[t] + d.s[t]))
            .collect();
        // Backward pass: s_t and k_t. s_N = q(N) C^T e(N).
        let mut s: Vec<f64> = c.iter().map(|ci| d.q[n - 1] * ci * e[n - 1]).collect();
        let mut y = vec![0.0; ns];
        let mut ff = vec![0.0; n];
        for t in (0..n).rev() {
            let pbt = &self.pb[t * ns..(t + 1) * ns];
            let kt = &self.k_gain[t * ns..(t + 1) * ns];
            let btpb: f64 = b.iter().zip(pbt).map(|(x, y)| x * y).sum();
            let bts: f64 = b.iter().zip(&s).map(|(x, y)| x * y).sum();
            ff[t] = self.g[t] * (btpb * v[t] - bts);
            // s_t = q(t) C^T e(t) + (A - B K_t)^T (s_{t+1} - P_{t+1} B v(t)).
            for i in 0..ns {
                y[i] = s[i] - pbt[i] * v[t];
            }
            let bty: f64 = b.iter().zip(&y).map(|(x, y)| x * y).sum();
            let qe = if t == 0 { 0.0 } else { d.q[t - 1] * e[t - 1] };
            for (j, sj) in s.iter_mut().enumerate() {
                let aty: f64 = (0..ns).map(|m| a[m * ns + j] * y[m]).sum();
                *sj = qe * c[j] + aty - kt[j] * bty;
            }
        }
        // Forward pass from xi(0) = 0.
        let mut xi = vec![0.0; ns];
        let mut next = vec![0.0; ns];
        let mut out = Vec::with_capacity(n);
        for t in 0..n {
            let kt = &self.k_gain[t * ns..(t + 1) * ns];
            let w = -kt.iter().zip(&xi).map(|(k, x)| k * x).sum::<f64>() - ff[t];
            let du = w + v[t];
            for (i, ni) in next.iter_mut().enumerate() {
                *ni = (0..ns).map(|m| a[i * ns + m] * xi[m]).sum::<f64>() + b[i] * du;
            }
            std::mem::swap(&mut xi, &mut next);
            out.push(u_ff[t] + du);
        }
        check_finite("NOILC update", &out)?;
        Ok(out)
    }

    fn weights(&self) -> &NoilcWeights {
        &self.weights
    }

    fn relative_degree(&self) -> usize {
        self.shift
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ilc::DenseNoilc;
    use crate::ilc::LiftedSystem;
    use crate::ilc::Weight;
    use crate::plant::reference;
    use crate::plant::ClosedLoop;
    use crate::plant::PidGains;
    use crate::plant::{dc_motor, DiscreteSs};
    use proptest::prelude::*;

    fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
        let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
        a.iter()
            .zip(b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
            / scale
    }

    #[test]
    fn equals_dense_on_the_paper_example() {
        let y_d = reference::paper_known_task().sample(0.01).unwrap();
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let lifted = LiftedSystem::from_loop(&cl, &y_d).unwrap();
        let dense = DenseNoilc::new(lifted, NoilcWeights::paper()).unwrap();
        let ric = RiccatiNoilc::new(&cl.augmented(), 1000, NoilcWeights::paper()).unwrap();
        let mut u = vec![0.0; 1000];
        for _ in 0..3 {
            let rec = cl
                .simulate(&y_d, &u, &crate::plant::Disturbances::none())
                .unwrap();
            let a = dense.update(&u, rec.lifted_error()).unwrap();
            let b = ric.update(&u, rec.lifted_error()).unwrap();
            assert!(max_rel_diff(&a, &b) < 1e-9, "{}", max_rel_diff(&a, &b));
            u = a;
        }
    }

    #[test]
    fn matrix_weights_are_refused_with_a_pointer_to_dense() {
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let w = NoilcWeights {
            q: Weight::Dense(Weight::Scalar(1.0).to_dense(4)),
            ..NoilcWeights::paper()
        };
        let err = RiccatiNoilc::new(&cl.augmented(), 4, w).unwrap_err();
        assert_eq!(
            err.to_string(),
            "weight Q is not diagonal for the Riccati backend: dense weights need the dense backend"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Random stable plants, PID gains, time-varying weights and lengths.
        #[test]
        fn equals_dense_on_random_problems(
            p1 in -0.8f64..0.9, p2 in -0.5f64..0.9, b1 in 0.1f64..1.0, c2 in -1.0f64..1.0,
            kp in 0.0f64..0.5, ki in 0.0f64..0.5, kd in 0.0f64..0.05,
            n in 2usize..80,
            q0 in 0.1f64..3.0, r0 in 0.0f64..1.0, s0 in 0.001f64..0.5,
            vary in proptest::bool::ANY,
            seed in 0u64..1000,
        ) {
            let plant = DiscreteSs::new(&[vec![p1, 0.3], vec![0.0, p2]], vec![b1, 1.0], vec![1.0, c2], 0.0, 0.1).unwrap();
            let cl = ClosedLoop::new(plant, PidGains::new(kp, ki, kd)).unwrap();
            prop_assume!(cl.max_pole_radius().unwrap() < 1.0);
            let wave = |k: usize, f: f64| 1.0 + 0.5 * ((k as f64 + seed as f64) * f).sin();
            let (q, r, s) = if vary {
                (
                    Weight::Diagonal((0..n).map(|k| q0 * wave(k, 0.3)).collect()),
                    Weight::Diagonal((0..n).map(|k| r0 * wave(k, 0.7)).collect()),
                    Weight::Diagonal((0..n).map(|k| s0 * wave(k, 1.1)).collect()),
                )
            } else {
                (Weight::Scalar(q0), Weight::Scalar(r0), Weight::Scalar(s0))
            };
            let weights = NoilcWeights { q, r, s };
            let y_d: Vec<f64> = (0..=n).map(|t| ((t + seed as usize) as f64 * 0.2).sin()).collect();
            let lifted = match LiftedSystem::from_loop(&cl, &y_d) {
                Ok(l) => l,
                Err(Error::ZeroFirstMarkov { .. }) => return Ok(()),
                Err(e) => panic!("{e}"),
            };
            let dense = DenseNoilc::new(lifted, weights.clone()).unwrap();
            let ric = RiccatiNoilc::new(&cl.augmented(), n, weights).unwrap();
            let u: Vec<f64> = (0..n).map(|t| ((t * 7 + seed as usize) as f64 * 0.13).cos()).collect();
            let e: Vec<f64> = (0..n).map(|t| ((t * 3 + seed as usize) as f64 * 0.29).sin()).collect();
            let a = dense.update(&u, &e).unwrap();
            let b = ric.update(&u, &e).unwrap();
            prop_assert!(max_rel_diff(&a, &b) < 1e-9, "{}", max_rel_diff(&a, &b));
        }
    }
}

//! The lifted (trial-domain) model (2.7)-(2.14): `y_k = G_d u_k^ff + d`.
//!
//! `G_d` is the `N x N` lower-triangular Toeplitz matrix (2.12) of the Markov
//! parameters `g_1..g_N` of `G_c = H / (1 + H C)` (2.6)-(2.7), mapping
//! `u_ff(0..N-1)` to `y(1..N)`. `d` is the exogenous term: the closed-loop
//! response `y(1..N)` to the reference with `u_ff = 0` (the paper writes it
//! `G_r y_d`; computing it by simulation also keeps the `y_d(0)` term exact).
//!
//! [`LiftedSystem`] is an operator first ([`LiftedSystem::apply`],
//! [`LiftedSystem::apply_transpose`] by convolution, never forming the
//! matrix); [`LiftedSystem::dense`] builds (2.12) when a dense backend needs it.

use crate::error::{check_finite, check_len, check_reference_len, Error, Result};
use crate::linalg::LowerToeplitz;
use crate::plant::{ClosedLoop, Disturbances};
use faer::Mat;

/// `y = G_d u + d` over one trial of `N` lifted samples.
///
/// ## Relative degree
/// When the loop's first `r - 1` Markov parameters are zero (an input
/// delay, or a discrete plant of relative degree `r`), `G_d` of (2.12) is
/// singular: `u_ff(t)` first shows in `y(t + r)`. As the ILC literature does
/// (e.g. Owens 2016, Sec. 4.4; Bristow, Tharayil, Alleyne 2006), the lifted
/// window is shifted by the relative degree: the learner acts on
/// `u_ff(0..N-r)` against `y(r..N)`, `m = N - r + 1` samples, through the
/// Toeplitz matrix of `g_r, g_{r+1}, ..`, which is invertible again. The
/// last `r - 1` feedforward samples do not reach the output within the
/// trial; [`crate::ilc::Learner::full_feedforward`] holds the last learned
/// value over them.
#[derive(Debug, Clone, PartialEq)]
pub struct LiftedSystem {
    g: LowerToeplitz,
    d: Vec<f64>,
    ts: f64,
    r: usize,
}

impl LiftedSystem {
    /// The lifted model of `loop_` for the reference `y_d(0..N)`.
    ///
    /// Errors if `g_1 = 0` exactly (the lifted problem is then singular).
    pub fn from_loop(loop_: &ClosedLoop, y_d: &[f64]) -> Result<Self> {
        check_reference_len(y_d)?;
        let n = y_d.len() - 1;
        let r = loop_.relative_degree(n)?;
        let markov = loop_.augmented().shifted(r).markov_uff(n - r + 1);
        let free = loop_.simulate(y_d, &vec![0.0; n], &Disturbances::none())?;
        if let Some(t) = free.diverged_at {
            return Err(Error::Diverged {
                trial: 0,
                detail: format!("the loop's response to y_d alone left its bound at sample {t}"),
            });
        }
        check_finite("Markov parameters of G_d", &markov)?;
        check_finite("free response d", &free.y)?;
        Ok(Self {
            g: LowerToeplitz::new(markov),
            d: free.y[r..].to_vec(),
            ts: loop_.ts(),
            r,
        })
    }

    /// A lifted system from given Markov parameters `g_1..g_N` and `d(1..N)`.
    pub fn from_parts(markov: Vec<f64>, d: Vec<f64>, ts: f64) -> Result<Self> {
        crate::error::check_ts(ts)?;
        check_len("exogenous term d", &d, markov.len())?;
        check_finite("Markov parameters", &markov)?;
        check_finite("exogenous term d", &d)?;
        if markov.first().copied().unwrap_or(0.0) == 0.0 {
            return Err(Error::ZeroFirstMarkov {
                g1: markov.first().copied().unwrap_or(0.0),
            });
        }
        Ok(Self {
            g: LowerToeplitz::new(markov),
            d,
            ts,
            r: 1,
        })
    }

    /// A lifted model of the window shifted by `r` from its Markov
    /// parameters `g_r..g_N` alone (`d = 0`): a corrected or identified
    /// model ([`crate::ilc::identify`]). `g_r` may be zero (the learner's
    /// `R + S` keep its `M` positive definite).
    pub fn from_window(markov: Vec<f64>, r: usize, ts: f64) -> Result<Self> {
        crate::error::check_ts(ts)?;
        check_finite("Markov parameters", &markov)?;
        Ok(Self {
            d: vec![0.0; markov.len()],
            g: LowerToeplitz::new(markov),
            ts,
            r: r.max(1),
        })
    }

    /// Lifted samples `m = N - r + 1` (`N` when the relative degree is 1).
    pub fn n(&self) -> usize {
        self.g.n()
    }

    /// The relative degree `r` the window is shifted by (see the type docs).
    pub fn relative_degree(&self) -> usize {
        self.r
    }

    /// Sample time.
    pub fn ts(&self) -> f64 {
        self.ts
    }

    /// The leading Markov parameter `g_r`, the diagonal of `G_d` (`g_1` for
    /// relative degree 1).
    pub fn g1(&self) -> f64 {
        self.markov()[0]
    }

    /// Markov parameters `g_r..g_N`.
    pub fn markov(&self) -> &[f64] {
        self.g.first_column()
    }

    /// Exogenous term `d(r..N)` (2.13).
    pub fn d(&self) -> &[f64] {
        &self.d
    }

    /// `G_d` as a Toeplitz operator.
    pub fn operator(&self) -> &LowerToeplitz {
        &self.g
    }

    /// `G_d u` by causal convolution; errors unless `u` has `N` finite entries.
    pub fn apply(&self, u: &[f64]) -> Result<Vec<f64>> {
        self.g.apply(u)
    }

    /// `G_d^T y` by anti-causal convolution; errors unless `y` has `N` finite
    /// entries.
    pub fn apply_transpose(&self, y: &[f64]) -> Result<Vec<f64>> {
        self.g.apply_transpose(y)
    }

    /// `G_d^T y` for an operand the caller has checked.
    pub(crate) fn apply_transpose_unchecked(&self, y: &[f64]) -> Vec<f64> {
        self.g.apply_transpose_unchecked(y)
    }

    /// The predicted output `G_d u + d` (2.9).
    pub fn output(&self, u: &[f64]) -> Result<Vec<f64>> {
        Ok(self
            .apply(u)?
            .iter()
            .zip(&self.d)
            .map(|(a, b)| a + b)
            .collect())
    }

    /// The dense matrix (2.12).
    pub fn dense(&self) -> Mat<f64> {
        self.g.dense()
    }

    /// 2-norm condition number of `G_d`, from its singular values (a
    /// dense SVD, `O(N^3)`); [`crate::ilc::convergence::CountedLoop`] counts
    /// it at any `N`.
    pub fn condition_number(&self) -> Result<f64> {
        let sv = self
            .dense()
            .singular_values()
            .map_err(|_| Error::Numerical("SVD of G_d did not converge"))?;
        let (max, min) = (sv[0], sv[sv.len() - 1]);
        Ok(if min > 0.0 { max / min } else { f64::INFINITY })
    }
}

#[cfg(test)]
#[allow(clippy::excessive_precision)] // reference values pasted as printed
mod tests {
    use super::*;
    use crate::plant::PidGains;
    use crate::plant::{dc_motor, DiscreteSs};
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn paper_reference(n: usize, ts: f64) -> Vec<f64> {
        let t_end = n as f64 * ts;
        (0..=n)
            .map(|t| {
                let t = t as f64 * ts;
                1.25 * t * (t_end - t)
            })
            .collect()
    }

    /// Reference: numpy.linalg.cond of the dense Toeplitz matrix built from
    /// scipy's Markov parameters, tools/reference_values.py.
    #[test]
    fn paper_g1_and_condition_number_match_numpy() {
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let lifted = LiftedSystem::from_loop(&cl, &paper_reference(1000, 0.01)).unwrap();
        assert_relative_eq!(lifted.g1(), 0.0211, epsilon = 1e-15);
        assert_relative_eq!(
            lifted.condition_number().unwrap(),
            528.6494226224903,
            max_relative = 1e-8
        );
    }

    #[test]
    fn operator_equals_dense_matrix() {
        let lifted =
            LiftedSystem::from_parts(vec![1.0, 0.5, -0.25, 0.125], vec![0.0; 4], 1.0).unwrap();
        let u = [1.0, -2.0, 3.0, 0.5];
        let dense = lifted.dense();
        let gu = lifted.apply(&u).unwrap();
        let gtu = lifted.apply_transpose(&u).unwrap();
        for i in 0..4 {
            let row: f64 = (0..4).map(|j| dense[(i, j)] * u[j]).sum();
            let col: f64 = (0..4).map(|j| dense[(j, i)] * u[j]).sum();
            assert_relative_eq!(gu[i], row, epsilon = 1e-15);
            assert_relative_eq!(gtu[i], col, epsilon = 1e-15);
        }
    }

    /// A random stable plant: a real pole pair plus an integrator-free third state,
    /// with a PID gain small enough to keep the loop stable (checked, else skipped).
    fn stable_plant() -> impl Strategy<Value = (DiscreteSs, PidGains)> {
        (
            -0.9f64..0.95,
            -0.9f64..0.95,
            -0.5f64..0.5,
            0.05f64..1.0,
            -1.0f64..1.0,
            0.0f64..0.3,
            0.0f64..0.3,
            0.0f64..0.01,
        )
            .prop_map(|(p1, p2, c12, b1, c1, kp, ki, kd)| {
                let plant = DiscreteSs::new(
                    &[vec![p1, c12], vec![0.0, p2]],
                    vec![b1, 1.0],
                    vec![1.0, c1],
                    0.0,
                    0.1,
                )
                .unwrap();
                (plant, PidGains::new(kp, ki, kd))
            })
    }

    proptest! {
        /// The lifted model reproduces time-domain simulation: G_d u + d = y(1..N).
        #[test]
        fn lifted_model_equals_simulation(
            (plant, gains) in stable_plant(),
            u in proptest::collection::vec(-5.0f64..5.0, 1..60),
            amp in -3.0f64..3.0,
        ) {
            let cl = ClosedLoop::new(plant, gains).unwrap();
            prop_assume!(cl.max_pole_radius().unwrap() < 1.0);
            let n = u.len();
            let y_d: Vec<f64> = (0..=n).map(|t| amp * (0.2 * t as f64).sin()).collect();
            let lifted = match LiftedSystem::from_loop(&cl, &y_d) {
                Ok(l) => l,
                Err(Error::ZeroFirstMarkov { .. }) => return Ok(()),
                Err(e) => panic!("{e}"),
            };
            let sim = cl.simulate(&y_d, &u, &Disturbances::none()).unwrap();
            let pred = lifted.output(&u).unwrap();
            let scale = 1.0 + sim.y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (p, y) in pred.iter().zip(&sim.y[1..]) {
                prop_assert!((p - y).abs() <= 1e-10 * scale, "{p} vs {y}");
            }
        }
    }

    /// With an input delay the window shifts by the relative degree, and
    /// the shifted lifted model still equals the time-domain simulation;
    /// the Riccati backend equals the dense one on it.
    #[test]
    fn delayed_plant_lifts_on_the_shifted_window() {
        use crate::ilc::Learner;
        use crate::ilc::RiccatiNoilc;
        use crate::ilc::{DenseNoilc, NoilcWeights};
        let plant = dc_motor::printed_5_3().with_input_delay(3).unwrap();
        let cl = ClosedLoop::new(plant, PidGains::paper_initial()).unwrap();
        let n = 200;
        let y_d: Vec<f64> = (0..=n).map(|t| (t as f64 * 0.03).sin()).collect();
        assert_eq!(cl.relative_degree(n).unwrap(), 4);
        let lifted = LiftedSystem::from_loop(&cl, &y_d).unwrap();
        assert_eq!((lifted.relative_degree(), lifted.n()), (4, n - 3));
        let u: Vec<f64> = (0..n).map(|t| (t as f64 * 0.1).cos()).collect();
        let rec = cl.simulate(&y_d, &u, &Disturbances::none()).unwrap();
        let pred = lifted.output(&u[..n - 3]).unwrap();
        for (a, b) in pred.iter().zip(&rec.y[4..]) {
            assert_relative_eq!(*a, *b, max_relative = 1e-9, epsilon = 1e-12);
        }
        let dense = DenseNoilc::from_loop(&cl, &y_d, NoilcWeights::paper()).unwrap();
        let ric = RiccatiNoilc::from_loop(&cl, &y_d, NoilcWeights::paper()).unwrap();
        assert_eq!((dense.relative_degree(), ric.relative_degree()), (4, 4));
        let (a, b) = (
            dense.update_trial(&u, &rec.e).unwrap(),
            ric.update_trial(&u, &rec.e).unwrap(),
        );
        assert_eq!(a.len(), n);
        for (x, y) in a.iter().zip(&b) {
            assert_relative_eq!(*x, *y, max_relative = 1e-9, epsilon = 1e-12);
        }
        // The last r - 1 samples hold the last learned value.
        assert_eq!(a[n - 1], a[n - 4]);
    }

    /// NOILC with S = 0 decreases the windowed error norm on every trial
    /// (Theorem 3.1, monotone convergence), on a plant of relative degree 2.
    #[test]
    fn relative_degree_two_learns_monotonically() {
        use crate::ilc::Learner;
        use crate::ilc::Weight;
        use crate::ilc::{DenseNoilc, NoilcWeights};
        let plant = DiscreteSs::from_tf(&[0.4], &[1.0, -1.5, 0.7], 0.01).unwrap();
        let cl = ClosedLoop::new(plant, PidGains::new(0.3, 0.5, 0.0)).unwrap();
        cl.require_stable().unwrap();
        let n = 300;
        let y_d: Vec<f64> = (0..=n).map(|t| 1.0 - (-(t as f64) * 0.02).exp()).collect();
        let w = NoilcWeights {
            q: Weight::Scalar(1.0),
            r: Weight::Scalar(0.01),
            s: Weight::Scalar(0.0),
        };
        let learner = DenseNoilc::from_loop(&cl, &y_d, w).unwrap();
        assert_eq!(learner.relative_degree(), 2);
        let mut u = vec![0.0; n];
        let mut last = f64::INFINITY;
        for _ in 0..15 {
            let rec = cl.simulate(&y_d, &u, &Disturbances::none()).unwrap();
            let e = learner.window_error(&rec.e).unwrap();
            let norm = e.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!(norm <= last * (1.0 + 1e-12), "{norm} after {last}");
            last = norm;
            u = learner.update_trial(&u, &rec.e).unwrap();
        }
        assert!(last < 1e-3, "{last}");
    }
}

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

use crate::closed_loop::{ClosedLoop, Disturbances};
use crate::error::{check_finite, check_len, check_reference_len, Error, Result};
use crate::toeplitz::LowerToeplitz;
use faer::Mat;

/// `y = G_d u + d` over one trial of `N` lifted samples.
#[derive(Debug, Clone, PartialEq)]
pub struct LiftedSystem {
    g: LowerToeplitz,
    d: Vec<f64>,
    ts: f64,
}

impl LiftedSystem {
    /// The lifted model of `loop_` for the reference `y_d(0..N)`.
    ///
    /// Errors if `g_1 = 0` exactly (the lifted problem is then singular).
    pub fn from_loop(loop_: &ClosedLoop, y_d: &[f64]) -> Result<Self> {
        check_reference_len(y_d)?;
        let n = y_d.len() - 1;
        let markov = loop_.augmented().markov_uff(n);
        if markov[0] == 0.0 {
            return Err(Error::ZeroFirstMarkov { g1: markov[0] });
        }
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
            d: free.y[1..].to_vec(),
            ts: loop_.ts(),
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
        })
    }

    /// Trial length `N` (lifted samples).
    pub fn n(&self) -> usize {
        self.g.n()
    }

    /// Sample time.
    pub fn ts(&self) -> f64 {
        self.ts
    }

    /// `g_1`, the diagonal of `G_d`.
    pub fn g1(&self) -> f64 {
        self.markov()[0]
    }

    /// Markov parameters `g_1..g_N`.
    pub fn markov(&self) -> &[f64] {
        self.g.first_column()
    }

    /// Exogenous term `d(1..N)` (2.13).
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

    /// 2-norm condition number of `G_d`, from its singular values.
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
    use crate::model::{dc_motor, DiscreteSs};
    use crate::pid::PidGains;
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
}

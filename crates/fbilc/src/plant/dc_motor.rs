//! The DC-motor position servo of Section 5.1.
//!
//! States `x = [i_f, omega, angle]`, input the field voltage `V_f`, output the
//! angle. Two discrete forms exist and they differ:
//!
//! - [`printed_5_3`]: the matrices exactly as printed in (5.3). This is the
//!   model the paper's Section 5 results are computed on (it is the only one
//!   for which the reported RMSE of about 0.012 is reachable).
//! - [`table1_zoh`]: the continuous model (5.1) with Table 1's values,
//!   discretised by ZOH at `Ts = 0.01 s`. Its `A_d[0][0] = exp(-15 * 0.01) =
//!   0.8607`, not the printed 0.8187 (which is `exp(-20 * 0.01)`), and its
//!   `B_d` is orders of magnitude smaller: `B_d[2] = 4.0e-8` against the
//!   printed 0.0211. (5.3) is therefore not the ZOH of (5.1) with Table 1.

use super::model::{ContinuousSs, DiscreteSs};

/// The sample time of Section 5.1, seconds.
pub const PAPER_TS: f64 = 0.01;

/// Physical parameters of (5.1); [`Default`] gives Table 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parameters {
    /// Field winding resistance `R_f`, ohm.
    pub rf: f64,
    /// Field inductance `L_f`, H.
    pub lf: f64,
    /// Motor torque ratio `k_m`, Nm/A.
    pub km: f64,
    /// Load inertia `J`.
    pub j: f64,
    /// Friction ratio `f`.
    pub f: f64,
}

impl Default for Parameters {
    /// Table 1: `R_f = 15, L_f = 1, k_m = 0.5, J = 2, f = 2`.
    fn default() -> Self {
        Self {
            rf: 15.0,
            lf: 1.0,
            km: 0.5,
            j: 2.0,
            f: 2.0,
        }
    }
}

/// The continuous model (5.1).
pub fn continuous(p: &Parameters) -> crate::Result<ContinuousSs> {
    ContinuousSs::new(
        &[
            vec![-p.rf / p.lf, 0.0, 0.0],
            vec![p.km / p.j, -p.f / p.j, 0.0],
            vec![0.0, 1.0, 0.0],
        ],
        vec![1.0 / p.lf, 0.0, 0.0],
        vec![0.0, 0.0, 1.0],
        0.0,
    )
}

/// (5.1) with Table 1's values, discretised by ZOH at `ts`.
pub fn table1_zoh(ts: f64) -> crate::Result<DiscreteSs> {
    continuous(&Parameters::default())?.c2d_zoh(ts)
}

/// The discrete matrices exactly as printed in (5.3), `Ts = 0.01 s`.
pub fn printed_5_3() -> DiscreteSs {
    DiscreteSs::new(
        &[
            vec![0.8187, 0.0, 0.0],
            vec![0.4526, 0.9975, 0.0],
            vec![0.0023, 0.0100, 1.0],
        ],
        vec![0.0, 0.0197, 0.0211],
        vec![0.0, 0.0, 1.0],
        0.0,
        PAPER_TS,
    )
    .expect("the printed model is valid")
}

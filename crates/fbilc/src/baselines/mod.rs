//! Baselines of Section 5.3, reconstructed from the standard literature (the
//! paper's references \[28\], \[29\] are not reproduced in its text):
//!
//! - [`ultimate_gain`], [`zn_gains`]: Ziegler-Nichols from the ultimate gain
//!   of the discrete loop. `Ku` by bisection on a pure P gain until the
//!   closed-loop spectral radius reaches 1; `Tu = 2 pi Ts / |arg z_c|` from
//!   the critical pole; the classic table (P: `0.5 Ku`; PI: `0.45 Ku`,
//!   `Ti = Tu / 1.2`; PID: `0.6 Ku`, `Ti = Tu / 2`, `Td = Tu / 8`, i.e.
//!   `Ki = 1.2 Ku / Tu`, `Kd = 0.075 Ku Tu` in the parametrisation (2.2)).
//!   A critical pole at `z = -1` (`Tu = 2 Ts`) makes the rule meaningless and
//!   is an error, as is a plant with no finite ultimate gain.
//! - [`run_ift`]: iterative feedback tuning (Hjalmarsson, Gevers, Gunnarsson,
//!   Lequin 1998) of the PID from experiments only: cost
//!   `J = 1/(2N) sum (y - y_d)^2 + lambda u^2` over `t = 0..N`, a normal
//!   experiment and a gradient experiment (reference `y_d - y_1`) per
//!   iteration, gradient and Gauss-Newton Hessian through the filters
//!   `C^{-1} dC/drho`, and `rho <- rho - gamma R^{-1} g`. Guards: the zeros of
//!   `C` must lie inside the unit circle (the `C^{-1}` filter must be stable),
//!   and `gamma` is halved (up to 30 times) while an update would make the loop
//!   unstable or move a zero of `C` outside.
//! - [`run_dl_ift`]: "DL-IFT" read as 2-DOF IFT: `u = F r + C (r - y)` with the
//!   PID `C(rho_c)` and a velocity/acceleration feedforward
//!   `F(rho_f) = f_v (1 - z^-1)/Ts + f_a (1 - z^-1)^2/Ts^2`, updated together
//!   in one Gauss-Newton step from three experiments per iteration (normal;
//!   gradient with reference `y_1`; repeat of normal, which only matters with
//!   noise). With `C_r = F + C`, `C_y = C`:
//!   `dy/drho = C_r^{-1} (dC_r/drho y_3 - dC_y/drho y_2)`, likewise for `u`.
//!   A cascade (speed/position) reading would need the motor speed, which the
//!   paper's plant does not measure; it is not implemented.
//! - [`run_pid_ilc`]: norm-optimal PID-type ILC in the parameter-optimal style
//!   of Owens and Feng: `u_{k+1} = u_k + E_k theta_{k+1}` with
//!   `E_k = [e_k(t+1), Ts sum_{j<=t+1} e_k(j), (e_k(t+1) - e_k(t))/Ts]`
//!   (the one-step shift of (2.4), PID scaling of (3.12)), and
//!   `theta = [E^T (G^T Q G + R) E]^{-1} E^T G^T Q e_k` (`R` on the input
//!   change, the paper's setting `Q = 0.1 I, R = I`), or with a 3 x 3 `R` on
//!   theta: `theta = [E^T G^T Q G E + R_theta]^{-1} E^T G^T Q e_k`.
//!
//! ## References
//! - J. G. Ziegler, N. B. Nichols, "Optimum settings for automatic
//!   controllers", Trans. ASME 64, 1942; K. J. Åström, T. Hägglund, *PID
//!   Controllers*, 2nd ed., ISA 1995, Sec. 4.3.
//! - H. Hjalmarsson, M. Gevers, S. Gunnarsson, O. Lequin, "Iterative feedback
//!   tuning: theory and applications", IEEE Control Systems Magazine 18(4), 1998.
//! - D. H. Owens, K. Feng, "Parameter optimization in iterative learning
//!   control", Int. J. Control 76(11), 2003.

mod ift;
mod pid_ilc;
mod signals;
mod zn;

pub use ift::{dl_ift_feedforward, ift_gradient, run_dl_ift, run_ift, IftGradient, IftSettings};
pub use pid_ilc::{run_pid_ilc, PidIlcSettings};
pub use zn::{ultimate_gain, zn_gains, UltimateGain, ZnRule};

use crate::plant::PidGains;

/// The course of a tuning method, one entry per iteration (0 = initial).
#[derive(Debug, Clone, PartialEq)]
pub struct TuningResult {
    /// RMSE of the normal experiment per iteration.
    pub rmse: Vec<f64>,
    /// Cost `J` per iteration.
    pub cost: Vec<f64>,
    /// Cumulative plant experiments when each RMSE was measured.
    pub experiments: Vec<usize>,
    /// Final PID.
    pub gains: PidGains,
    /// Final feedforward `[f_v, f_a]` (DL-IFT only).
    pub feedforward: Option<[f64; 2]>,
}

#[cfg(test)]
mod tests {
    use super::ift::*;
    use super::*;
    use crate::error::Error;
    use crate::plant::dc_motor;
    use crate::plant::reference;
    use crate::plant::ClosedLoop;
    use crate::plant::DiscreteSs;
    use crate::plant::PidGains;
    use approx::assert_relative_eq;

    /// Closed form: H(z) = 1 / (z (z - 0.5)) under P control has the
    /// characteristic polynomial z^2 - 0.5 z + K, complex roots of modulus
    /// sqrt(K): Ku = 1, critical poles 0.25 +- j sqrt(1 - 0.0625), Tu = 2 pi Ts / acos(0.25).
    #[test]
    fn ultimate_gain_of_a_textbook_plant() {
        let plant = DiscreteSs::new(
            &[vec![0.5, 0.0], vec![1.0, 0.0]],
            vec![1.0, 0.0],
            vec![0.0, 1.0],
            0.0,
            0.1,
        )
        .unwrap();
        let u = ultimate_gain(&plant).unwrap();
        assert_relative_eq!(u.ku, 1.0, max_relative = 1e-9);
        assert_relative_eq!(
            u.tu,
            2.0 * std::f64::consts::PI * 0.1 / 0.25f64.acos(),
            max_relative = 1e-6
        );
        let g = zn_gains(&u, ZnRule::Pid);
        assert_relative_eq!(g.kp, 0.6, max_relative = 1e-9);
        assert_relative_eq!(g.ki, 1.2 / u.tu, max_relative = 1e-9);
        assert_relative_eq!(g.kd, 0.075 * u.tu, max_relative = 1e-9);
    }

    #[test]
    fn nyquist_critical_pole_is_refused() {
        // H = 1 / (z + 0.5): the P loop pole -0.5 - K crosses -1 at K = 0.5.
        let plant = DiscreteSs::new(&[vec![-0.5]], vec![1.0], vec![1.0], 0.0, 0.1).unwrap();
        let err = ultimate_gain(&plant).unwrap_err().to_string();
        assert!(err.contains("the critical pole sits at z = -1"), "{err}");
    }

    fn central_difference(
        plant: &ClosedLoop,
        g: PidGains,
        y_d: &[f64],
        lambda: f64,
        i: usize,
    ) -> f64 {
        let mut a = g.to_array();
        let h = 1e-6 * a[i].abs().max(1e-3);
        a[i] += h;
        let (yp, up) = experiment(plant, &[a[0], a[1], a[2], 0.0, 0.0], y_d).unwrap();
        a[i] -= 2.0 * h;
        let (ym, um) = experiment(plant, &[a[0], a[1], a[2], 0.0, 0.0], y_d).unwrap();
        (cost(&yp, &up, y_d, lambda) - cost(&ym, &um, y_d, lambda)) / (2.0 * h)
    }

    /// In noise-free simulation the IFT gradient is exact: it equals a central
    /// finite difference of J to 1e-6 relative.
    #[test]
    fn ift_gradient_equals_finite_differences() {
        let plant = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let y_d = reference::paper_known_task().sample(0.01).unwrap();
        for lambda in [0.0, 1e-3] {
            let g = PidGains::paper_initial();
            let est = ift_gradient(&plant, g, &y_d, lambda).unwrap();
            for i in 0..3 {
                let fd = central_difference(&plant, g, &y_d, lambda, i);
                assert_relative_eq!(est.gradient[i], fd, max_relative = 1e-6);
            }
        }
    }

    #[test]
    fn pid_ilc_error_never_increases() {
        let plant = dc_motor::printed_5_3();
        let y_d = reference::paper_known_task().sample(0.01).unwrap();
        let cl = ClosedLoop::new(plant, PidGains::paper_initial()).unwrap();
        for r_theta in [None, Some([1.0, 1.0, 1.0])] {
            let s = PidIlcSettings {
                q: 0.1,
                r: 1.0,
                r_theta,
                trials: 10,
            };
            let res = run_pid_ilc(&cl, &y_d, &s).unwrap();
            for w in res.cost.windows(2) {
                assert!(w[1] <= w[0] * (1.0 + 1e-12), "{:?}", res.cost);
            }
            assert!(res.rmse[10] < res.rmse[0]);
        }
    }

    #[test]
    fn ift_lowers_the_cost_and_counts_experiments() {
        let plant = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let y_d = reference::paper_known_task().sample(0.01).unwrap();
        let s = IftSettings {
            iterations: 5,
            gamma: 1.0,
            lambda: 0.0,
        };
        let ift = run_ift(&plant, &y_d, &s).unwrap();
        assert_eq!(ift.experiments, vec![2, 4, 6, 8, 10, 12]);
        assert!(ift.cost[5] < ift.cost[0]);
        let dl = run_dl_ift(&plant, &y_d, &s).unwrap();
        assert_eq!(dl.experiments[1], 6);
        assert!(dl.cost[5] < dl.cost[0]);
    }

    #[test]
    fn every_baseline_refuses_an_unstable_start() {
        let y_d = reference::paper_known_task().sample(0.01).unwrap();
        let bad = PidGains::new(-5.0, 0.0, 0.0);
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), bad).unwrap();
        let s = IftSettings {
            iterations: 2,
            gamma: 1.0,
            lambda: 0.0,
        };
        for r in [run_ift(&cl, &y_d, &s), run_dl_ift(&cl, &y_d, &s)] {
            assert!(matches!(r, Err(Error::UnstableLoop { .. })), "{r:?}");
        }
        let r = run_pid_ilc(
            &cl,
            &y_d,
            &PidIlcSettings {
                q: 0.1,
                r: 1.0,
                r_theta: None,
                trials: 2,
            },
        );
        assert!(matches!(r, Err(Error::UnstableLoop { .. })), "{r:?}");
    }
}

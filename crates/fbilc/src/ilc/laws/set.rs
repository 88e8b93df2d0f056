//! A law's convergence on a plant that is not a [`ClosedLoop`]: the
//! uncertain plants `G (I + w Lambda)` of (4.25) (issue 25, item 4).
//!
//! - [`frequency_condition_with`]: the long-trial factor of
//!   [`super::frequency_condition`] with the actual path's response given
//!   point by point (for a causal, LTI `Lambda`, `G(e^{jw}) (1 + w Lambda(e^{jw}))`).
//! - [`lifted_iteration_perturbed`]: [`super::lifted_iteration_on`] with the
//!   learned signal passed through a linear perturbation `P = I + w Lambda`
//!   before the plant (any `Lambda`, time-varying too): `T = Q (I - L G P)`,
//!   `I - beta G_model^T G P`, or for the model-free law, whose adjoint is the
//!   plant's own, `I - beta (G P)^T G P`.

use super::{convergence_of, gradient_factor_at, Convergence, Gradient, Heuristic, Law, Window};
use super::{path_response, LIFTED_ANALYSIS_MAX};
use crate::error::{Error, Result};
use crate::plant::ClosedLoop;
use faer::{c64, Mat};

/// The long-trial condition of `law` built on `model` at each `omega`, the
/// actual learned path's response being `plant_path(omega)`.
pub fn frequency_condition_with(
    model: &ClosedLoop,
    n: usize,
    law: &Law,
    omega: &[f64],
    plant_path: &dyn Fn(f64) -> c64,
) -> Result<Vec<f64>> {
    Ok(match law {
        Law::Heuristic { q, l } => {
            let h = Heuristic::new(model, n, *q, *l)?;
            omega
                .iter()
                .map(|w| h.frequency_factor_at(model, *w, plant_path(*w)))
                .collect()
        }
        Law::Gradient { step } => omega
            .iter()
            .map(|w| gradient_factor_at(path_response(model, *w), plant_path(*w), *step))
            .collect(),
        Law::ModelFree { step, .. } => omega
            .iter()
            .map(|w| {
                let g = plant_path(*w);
                gradient_factor_at(g, g, *step)
            })
            .collect(),
    })
}

/// The lifted convergence of `law` built on `model`, run on `plant` with
/// the learned signal `a(0..N-1)` perturbed by the linear, causal map
/// `perturb` (`a -> a + w Lambda a`); `frequency_sup` is `freq` (the caller's:
/// NaN when the perturbation has no frequency response). `n <=
/// LIFTED_ANALYSIS_MAX`.
pub fn lifted_iteration_perturbed(
    model: &ClosedLoop,
    plant: &ClosedLoop,
    n: usize,
    law: &Law,
    perturb: &dyn Fn(&[f64]) -> Result<Vec<f64>>,
    freq: f64,
) -> Result<Convergence> {
    if n > LIFTED_ANALYSIS_MAX {
        return Err(Error::InvalidParameter {
            name: "trial length for the lifted convergence analysis",
            reason: format!("N = {n} is above {LIFTED_ANALYSIS_MAX}"),
        });
    }
    let p = Window::new(plant, n)?;
    let m = p.m();
    // `G P` on the window, column by column: the causal perturbation of a
    // unit learned sample, then the plant (what reaches y(r..N) is
    // a(0..m-1), so the tail is not needed).
    let gp_col = |a_full: &[f64]| -> Result<Vec<f64>> {
        let pa = perturb(a_full)?;
        Ok(p.apply(&pa[..m]))
    };
    let t = match law {
        Law::Heuristic { q, l } => {
            let h = Heuristic::new(model, n, *q, *l)?;
            let mut t = Mat::<f64>::zeros(n, n);
            let mut a = vec![0.0; n];
            for j in 0..n {
                a.fill(0.0);
                a[j] = 1.0;
                let mut e = vec![0.0; n + 1];
                for (i, v) in gp_col(&a)?.iter().enumerate() {
                    e[p.r + i] = -v;
                }
                for (i, v) in h.update(&a, &e)?.iter().enumerate() {
                    t[(i, j)] = *v;
                }
            }
            t
        }
        Law::Gradient { step } | Law::ModelFree { step, .. } => {
            let g = Gradient::new(model, n, *step)?;
            if p.r != g.window.r {
                return Err(Error::InvalidParameter {
                    name: "actual loop",
                    reason: format!(
                        "its relative degree {} differs from the model's {}",
                        p.r, g.window.r
                    ),
                });
            }
            // G P on the window, dense: m x m.
            let mut gpm = Mat::<f64>::zeros(m, m);
            let mut a = vec![0.0; n];
            for j in 0..m {
                a.fill(0.0);
                a[j] = 1.0;
                for (i, v) in gp_col(&a)?.iter().enumerate() {
                    gpm[(i, j)] = *v;
                }
            }
            let adjoint_times = |y: &[f64]| -> Vec<f64> {
                match law {
                    Law::ModelFree { .. } => (0..m)
                        .map(|i| (0..m).map(|k| gpm[(k, i)] * y[k]).sum())
                        .collect(),
                    _ => g.window.apply_transpose(y),
                }
            };
            let mut t = Mat::<f64>::zeros(m, m);
            for j in 0..m {
                let col: Vec<f64> = (0..m).map(|i| gpm[(i, j)]).collect();
                for (i, v) in adjoint_times(&col).iter().enumerate() {
                    t[(i, j)] = if i == j { 1.0 } else { 0.0 } - step * v;
                }
            }
            t
        }
    };
    convergence_of(law, &t, freq)
}

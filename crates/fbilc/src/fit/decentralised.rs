//! Algorithm 2 per axis (issue 28, item 7, first part): the literal
//! least-squares PID (3.17) of each axis `i` of a decentralised loop, fitted
//! to that axis's total input `u_i(0..N)` and error `e_i(0..N)` alone, and
//! the MIMO loop those PIDs close on the plant (its spectral radius: the
//! per-axis fits can each look fine and the coupled loop still be unstable).

use crate::error::{Error, Result};
use crate::fit::{fit_pid, PidFit};
use crate::ilc::mimo::{DecentralisedLoop, MimoTrial};
use crate::plant::mimo::MimoSs;

/// The per-axis fits and the loop they close.
#[derive(Debug, Clone, PartialEq)]
pub struct DecentralisedFit {
    /// Axis by axis.
    pub axes: Vec<PidFit>,
    /// Largest closed-loop pole modulus of the plant under the fitted PIDs.
    pub max_pole_radius: f64,
}

/// Fits (3.17) on each axis of `trial` and closes the loop on `plant`
/// (discrete, sample time `ts`). Errors name the axis whose fit fails.
pub fn fit_decentralised(plant: &MimoSs, trial: &MimoTrial) -> Result<DecentralisedFit> {
    let ts = plant.ts().ok_or_else(|| Error::InvalidParameter {
        name: "plant",
        reason: "must be discrete: discretise it first (c2d_zoh)".into(),
    })?;
    let m = plant.inputs();
    let column = |s: &[Vec<f64>], i: usize| -> Vec<f64> { s.iter().map(|v| v[i]).collect() };
    let axes = (0..m)
        .map(|i| {
            fit_pid(&column(&trial.u, i), &column(&trial.e, i), ts).map_err(|e| {
                Error::InvalidParameter {
                    name: "decentralised fit",
                    reason: format!("axis {i}: {e}"),
                }
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let gains: Vec<_> = axes.iter().map(|f| f.gains).collect();
    let max_pole_radius = DecentralisedLoop::new(plant, &gains)?.max_pole_radius()?;
    Ok(DecentralisedFit {
        axes,
        max_pole_radius,
    })
}

//! `[comparison] laws`: every listed learning law on the same loop, the
//! same reference and the same trials, from the same initial feedforward
//! (docs/laws.md): each law's error norm per trial and the plant runs it
//! used (the model-free law runs the plant three times per update).

use super::settings::CheckedExperiment;
use crate::error::Result;
use crate::ilc::laws::{run_law, Law};
use crate::ilc::{run_ilc, NoilcLearner, SimulatedPlant};
use rayon::prelude::*;

/// One law's run in the comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct LawComparison {
    /// `noilc`, `heuristic`, `gradient` or `model_free`.
    pub law: &'static str,
    /// RMSE of the measured error per trial, `k = 0..=kappa`.
    pub rmse: Vec<f64>,
    /// `||e_k||_2` over the `N + 1` samples per trial.
    pub error_norm: Vec<f64>,
    /// Plant runs: one per trial, plus two per model-free update.
    pub plant_runs: usize,
}

/// Runs every law of `exp.law_comparison` (`None`: NOILC (3.5), plain,
/// with `learner`) on the actual loop; independent runs, in parallel,
/// collected in order.
pub fn compare_laws(exp: &CheckedExperiment, learner: &NoilcLearner) -> Result<Vec<LawComparison>> {
    let nominal = exp.nominal_loop().linear();
    exp.law_comparison
        .par_iter()
        .map(|law: &Option<Law>| {
            let mut plant = SimulatedPlant::new(exp.actual_loop().clone(), exp.y_d().to_vec())?;
            let u0 = exp.u0().to_vec();
            let (sol, plant_runs, name) = match law {
                None => {
                    let s = run_ilc(learner, &mut plant, u0, exp.trials, &mut ())?;
                    let runs = s.stats.len();
                    (s, runs, "noilc")
                }
                Some(l) => {
                    let (s, o) = run_law(
                        l,
                        learner,
                        &nominal,
                        exp.actual_loop(),
                        exp.y_d(),
                        &mut plant,
                        u0,
                        exp.trials,
                        &mut (),
                    )?;
                    (s, o.plant_runs, l.name())
                }
            };
            let samples = ((exp.n() + 1) as f64).sqrt();
            let rmse: Vec<f64> = sol.stats.iter().map(|s| s.rmse).collect();
            Ok(LawComparison {
                law: name,
                error_norm: rmse.iter().map(|r| r * samples).collect(),
                rmse,
                plant_runs,
            })
        })
        .collect()
}

//! Algorithm 1 with a classic law in place of NOILC's update (issue 25).
//!
//! The trials run as [`crate::ilc::run_ilc`]'s do, with the same records,
//! statistics and cost (3.1) (the experiment's Q, R, S, so the laws compare
//! with NOILC on one figure). The law acts on the whole trial's `u_ff` and
//! `e` (module docs of [`super`]); the last `r - 1` samples, which do not
//! reach the output within the trial, hold the last learned value as
//! NOILC's do. The model-free law's two extra rollouts per update run on
//! `actual` (the plant itself, in a simulation) and are counted.

use super::{model_free_update, Gradient, Heuristic, Law};
use crate::error::Result;
use crate::ilc::runner::run_trials;
use crate::ilc::{IlcSolution, Learner, NoilcLearner, Observer, TrialPlant, UpdateReport};
use crate::plant::{ClosedLoop, Disturbances};

/// What a law's run did beside its trials.
#[derive(Debug, Clone, PartialEq)]
pub struct LawOutcome {
    /// Plant runs: one per trial, plus two per model-free update.
    pub plant_runs: usize,
    /// What the law's construction noticed (e.g. a zero on the unit circle).
    pub notes: Vec<String>,
}

/// Runs trials `0..=kappa` on `plant` learning with `law` built on `model`
/// (`learner` gives the lifted window and the cost).
#[allow(clippy::too_many_arguments)] // the run's parts, each distinct
pub fn run_law<P: TrialPlant, O: Observer>(
    law: &Law,
    learner: &NoilcLearner,
    model: &ClosedLoop,
    actual: &ClosedLoop,
    y_d: &[f64],
    plant: &mut P,
    u0: Vec<f64>,
    kappa: usize,
    observer: &mut O,
) -> Result<(IlcSolution, LawOutcome)> {
    let n = learner.trial_len();
    let m = learner.n();
    let mut notes = Vec::new();
    let mut extra = 0usize;
    enum Built {
        Heuristic(Heuristic),
        Gradient(Gradient),
        ModelFree { alpha: f64, step: f64, r: usize },
    }
    let built = match law {
        Law::Heuristic { q, l } => {
            let h = Heuristic::new(model, n, *q, *l)?;
            notes.extend(h.notes.iter().cloned());
            Built::Heuristic(h)
        }
        Law::Gradient { step } => Built::Gradient(Gradient::new(model, n, *step)?),
        Law::ModelFree { alpha, step } => Built::ModelFree {
            alpha: *alpha,
            step: *step,
            r: learner.relative_degree(),
        },
    };
    let actual = actual.linear();
    let sol = run_trials(learner, plant, u0, kappa, observer, &mut |_, _, _, rec| {
        let a = &rec.u_ff[..n];
        let next = match &built {
            Built::Heuristic(h) => h.update(a, &rec.e)?,
            Built::Gradient(g) => g.update(a, &rec.e)?,
            Built::ModelFree { alpha, step, r } => {
                extra += 2;
                model_free_update(a, &rec.e, *r, *alpha, *step, |u| {
                    Ok(actual.simulate(y_d, u, &Disturbances::none())?.y)
                })?
            }
        };
        Ok((next[..m].to_vec(), UpdateReport::default()))
    })?;
    Ok((
        sol,
        LawOutcome {
            plant_runs: kappa + 1 + extra,
            notes,
        },
    ))
}

//! Algorithm 1 with a classic law in place of NOILC's update (issue 25).
//!
//! The trials run as [`crate::ilc::run_ilc`]'s do, with the same records,
//! statistics and cost (3.1) (the experiment's Q, R, S, so the laws compare
//! with NOILC on one figure). The law acts on the whole trial's `u_ff` and
//! `e` (module docs of [`super`]); the last `r - 1` samples, which do not
//! reach the output within the trial, hold the last learned value as
//! NOILC's do. The model-free law's two extra rollouts per update run on
//! `actual` (the plant itself, in a simulation) and are counted.

use super::{model_free_finish, model_free_probes, Gradient, Heuristic, Law};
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
    let mut extra = 0usize;
    let built = LawUpdater::new(law, model, n, learner.relative_degree())?;
    let notes = built.notes().to_vec();
    let actual = actual.linear();
    let sol = run_trials(learner, plant, u0, kappa, observer, &mut |_, _, _, rec| {
        let a = &rec.u_ff[..n];
        let next = match built.probes(a, &rec.e)? {
            None => built.update(a, &rec.e)?,
            Some([a_hat, probe]) => {
                extra += 2;
                let y_hat = actual.simulate(y_d, &a_hat, &Disturbances::none())?.y;
                let y_probe = actual.simulate(y_d, &probe, &Disturbances::none())?.y;
                built.finish(a, &y_hat, &y_probe)?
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

/// A law built on a model, for updates one trial at a time (a simulation's
/// or a rig's): the heuristic and gradient laws from the trial alone, the
/// model-free law from the trial and its two extra rollouts
/// ([`LawUpdater::probes`], then [`LawUpdater::finish`]).
#[derive(Debug, Clone)]
pub enum LawUpdater {
    /// `a+ = Q (a + L e)`.
    Heuristic(Heuristic),
    /// `a+ = a + step G^T e`.
    Gradient(Gradient),
    /// The adjoint by time reversal, with the window's relative degree.
    ModelFree {
        /// The probe's scale.
        alpha: f64,
        /// `beta`.
        step: f64,
        /// The relative degree of the learned path.
        r: usize,
    },
}

impl LawUpdater {
    /// Builds `law` on `model` for trials of `N = n` (`r`: the learned
    /// path's relative degree, for the model-free law).
    pub fn new(law: &Law, model: &ClosedLoop, n: usize, r: usize) -> Result<Self> {
        Ok(match law {
            Law::Heuristic { q, l } => Self::Heuristic(Heuristic::new(model, n, *q, *l)?),
            Law::Gradient { step } => Self::Gradient(Gradient::new(model, n, *step)?),
            Law::ModelFree { alpha, step } => Self::ModelFree {
                alpha: *alpha,
                step: *step,
                r,
            },
        })
    }

    /// What the construction noticed (a zero on the unit circle, ...).
    pub fn notes(&self) -> &[String] {
        match self {
            Self::Heuristic(h) => &h.notes,
            _ => &[],
        }
    }

    /// The model-free law's two rollout inputs after the trial `(a, e)`
    /// (`None` for a law that needs none).
    pub fn probes(&self, a: &[f64], e: &[f64]) -> Result<Option<[Vec<f64>; 2]>> {
        match self {
            Self::ModelFree { alpha, step, r } => {
                Ok(Some(model_free_probes(a, e, *r, *alpha, *step)?))
            }
            _ => Ok(None),
        }
    }

    /// The next `a` from the trial `(a, e)` (heuristic, gradient); an error
    /// for the model-free law, which needs its rollouts ([`LawUpdater::finish`]).
    pub fn update(&self, a: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        match self {
            Self::Heuristic(h) => h.update(a, e),
            Self::Gradient(g) => g.update(a, e),
            Self::ModelFree { .. } => Err(crate::error::Error::InvalidParameter {
                name: "law",
                reason: "the model-free law updates from its two extra rollouts".into(),
            }),
        }
    }

    /// The model-free law's next `a` from the outputs `y(0..N)` of its two
    /// rollouts (an error for the other laws).
    pub fn finish(&self, a: &[f64], y_hat: &[f64], y_probe: &[f64]) -> Result<Vec<f64>> {
        match self {
            Self::ModelFree { alpha, step, r } => {
                model_free_finish(a, *r, *alpha, *step, y_hat, y_probe)
            }
            _ => Err(crate::error::Error::InvalidParameter {
                name: "law",
                reason: format!("{} needs no rollouts", self.name()),
            }),
        }
    }

    /// `heuristic`, `gradient` or `model_free`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Heuristic(_) => "heuristic",
            Self::Gradient(_) => "gradient",
            Self::ModelFree { .. } => "model_free",
        }
    }
}

//! Algorithm 1: run `kappa` learning trials against an actual plant.
//!
//! The learner (built on a *nominal* model) and the plant that is run (the
//! *actual* system) are separate arguments, so model-mismatch studies need no
//! special code: build the learner from one model and run it on another.
//!
//! Trial indices: trial `k = 0` runs the initial feedforward `u_0^ff`; trials
//! `1..=kappa` each run the feedforward learned from the one before. A run of
//! `kappa` trials therefore has `kappa + 1` trial records and statistics.

use crate::error::{check_finite, check_reference_len, Error, Result};
use crate::ilc::{Learner, UpdateReport};
use crate::plant::{ClosedLoop, Disturbances, TrialRecord};

/// Something that runs one trial for a given feedforward: a simulated loop or
/// a driver for a real rig.
pub trait TrialPlant {
    /// Lifted trial length `N` (`u_ff` has `N` samples, records `N + 1`).
    fn n(&self) -> usize;

    /// Runs trial `trial` with feedforward `u_ff(0..N-1)`.
    fn run_trial(&mut self, trial: usize, u_ff: &[f64]) -> Result<TrialRecord>;
}

/// A simulated closed loop tracking a fixed reference, with optional per-trial
/// disturbances.
pub struct SimulatedPlant<'a> {
    loop_: ClosedLoop,
    y_d: Vec<f64>,
    disturbances: Box<dyn FnMut(usize) -> Disturbances + 'a>,
}

impl<'a> SimulatedPlant<'a> {
    /// The loop tracking `y_d(0..N)` with no disturbance.
    pub fn new(loop_: ClosedLoop, y_d: Vec<f64>) -> Result<Self> {
        check_finite("reference y_d", &y_d)?;
        check_reference_len(&y_d)?;
        Ok(Self {
            loop_,
            y_d,
            disturbances: Box::new(|_| Disturbances::none()),
        })
    }

    /// Sets the disturbances of each trial, as a function of the trial index.
    pub fn with_disturbances(mut self, f: impl FnMut(usize) -> Disturbances + 'a) -> Self {
        self.disturbances = Box::new(f);
        self
    }

    /// The loop being run.
    pub fn closed_loop(&self) -> &ClosedLoop {
        &self.loop_
    }
}

impl TrialPlant for SimulatedPlant<'_> {
    fn n(&self) -> usize {
        self.y_d.len() - 1
    }

    fn run_trial(&mut self, trial: usize, u_ff: &[f64]) -> Result<TrialRecord> {
        let dist = (self.disturbances)(trial);
        self.loop_.simulate(&self.y_d, u_ff, &dist)
    }
}

/// What an observer sees after each trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialStats {
    /// Trial index `k` (0 = initial).
    pub trial: usize,
    /// RMSE of the measured error over `t = 0..N` (Section 5.2).
    pub rmse: f64,
    /// RMSE of the true error `y_d - y` (equals `rmse` without noise).
    pub rmse_true: f64,
    /// `||u_k^ff||_2`.
    pub uff_norm: f64,
    /// The cost (3.1) of trial `k`, with `u_{-1}^ff = u_0^ff` for `k = 0`.
    pub cost: f64,
    /// `max |u(t)|` of the commanded total input ([`TrialRecord::max_abs_u`]).
    pub max_abs_u: f64,
    /// The fraction of samples the drive clipped ([`TrialRecord::saturated_fraction`]).
    pub saturated_fraction: f64,
    /// How the constrained update that produced this trial's feedforward
    /// was solved (`None`: trial 0, or an unconstrained learner).
    pub qp: Option<crate::ilc::QpReport>,
}

/// Sees every trial as it completes.
pub trait Observer {
    /// Called once per trial, in order.
    fn observe(&mut self, stats: &TrialStats, record: &TrialRecord);
}

impl Observer for () {
    fn observe(&mut self, _: &TrialStats, _: &TrialRecord) {}
}

impl<F: FnMut(&TrialStats, &TrialRecord)> Observer for F {
    fn observe(&mut self, stats: &TrialStats, record: &TrialRecord) {
        self(stats, record)
    }
}

/// The outcome of Algorithm 1.
#[derive(Debug, Clone, PartialEq)]
pub struct IlcSolution {
    /// Per-trial statistics, `k = 0..=kappa`.
    pub stats: Vec<TrialStats>,
    /// The record of trial 0 (initial feedforward).
    pub first: TrialRecord,
    /// The record of trial `kappa`: its `u` and `e` are Algorithm 1's outputs
    /// `u_kappa(t)`, `e_kappa(t)`.
    pub last: TrialRecord,
    /// The feedforward the learner proposes for trial `kappa + 1`.
    pub next_u_ff: Vec<f64>,
}

impl IlcSolution {
    /// RMSE per trial.
    pub fn rmse(&self) -> Vec<f64> {
        self.stats.iter().map(|s| s.rmse).collect()
    }
}

/// Runs Algorithm 1: trials `0..=kappa`, learning after each.
///
/// Stops with [`Error::Diverged`] if a trial leaves the divergence bound or a
/// value becomes non-finite, rather than returning NaNs.
pub fn run_ilc<L: Learner, P: TrialPlant, O: Observer>(
    learner: &L,
    plant: &mut P,
    u0: Vec<f64>,
    kappa: usize,
    observer: &mut O,
) -> Result<IlcSolution> {
    run_trials(learner, plant, u0, kappa, observer, &mut |_, u, e, _| {
        learner.update_reported(u, e)
    })
}

/// A learning step on the lifted window: trial index, learned feedforward,
/// lifted error and the trial's record in, the next learned feedforward and
/// its report out.
pub(crate) type Update<'a> =
    dyn FnMut(usize, &[f64], &[f64], &TrialRecord) -> Result<(Vec<f64>, UpdateReport)> + 'a;

/// [`run_ilc`] with the learning step given: `learner` supplies the
/// window, the cost and the full feedforward, `update` the step.
pub(crate) fn run_trials<L: Learner, P: TrialPlant, O: Observer>(
    learner: &L,
    plant: &mut P,
    u0: Vec<f64>,
    kappa: usize,
    observer: &mut O,
    update: &mut Update<'_>,
) -> Result<IlcSolution> {
    // The plant runs whole trials of N samples; the learner acts on the
    // lifted window (N - r + 1 samples for relative degree r).
    let n = learner.trial_len();
    if plant.n() != n {
        return Err(Error::DimensionMismatch {
            what: "plant trial length vs learner",
            expected: n,
            found: plant.n(),
        });
    }
    // N values, or a record's N + 1 (its u_ff(N) acts after the trial).
    let u0 = crate::error::feedforward_window(
        "initial feedforward u_0 (N values, or the N + 1 of a trial record)",
        &u0,
        n,
    )?
    .to_vec();
    check_finite("initial feedforward u_0", &u0)?;
    let mut stats = Vec::with_capacity(kappa + 1);
    let mut first = None;
    let mut u_prev = u0.clone();
    let mut u = u0;
    let mut qp = None;
    for k in 0..=kappa {
        let rec = plant.run_trial(k, &u)?;
        rec.check(n)?;
        if let Some(t) = rec.diverged_at {
            return Err(Error::Diverged {
                trial: k,
                detail: format!("the output left its bound at sample {t}"),
            });
        }
        let e = learner.window_error(&rec.e)?;
        let (u_l, u_prev_l) = (
            learner.window_feedforward(&u)?,
            learner.window_feedforward(&u_prev)?,
        );
        let s = TrialStats {
            trial: k,
            rmse: rec.rmse(),
            rmse_true: rec.rmse_true(),
            uff_norm: u.iter().map(|v| v * v).sum::<f64>().sqrt(),
            cost: learner.cost(e, u_l, u_prev_l).map_err(|err| match err {
                Error::NonFinite { .. } | Error::TooLarge { .. } => Error::Diverged {
                    trial: k,
                    detail: format!("the cost (3.1) cannot be formed ({err})"),
                },
                other => other,
            })?,
            max_abs_u: rec.max_abs_u(),
            saturated_fraction: rec.saturated_fraction(),
            qp: qp.take(),
        };
        if !(s.rmse.is_finite() && s.cost.is_finite() && s.rmse <= crate::error::MAX_MAGNITUDE) {
            return Err(Error::Diverged {
                trial: k,
                detail: format!("RMSE {} and cost {} are not finite", s.rmse, s.cost),
            });
        }
        observer.observe(&s, &rec);
        stats.push(s);
        let next = update(k, u_l, e, &rec)
            .and_then(|(next, report)| {
                qp = report.qp;
                learner.full_feedforward(&next)
            })
            .map_err(|err| match err {
                Error::NonFinite { .. } | Error::TooLarge { .. } => Error::Diverged {
                    trial: k,
                    detail: format!("the learning update is not finite ({err})"),
                },
                other => other,
            })?;
        u_prev = std::mem::replace(&mut u, next);
        if k == 0 {
            first = Some(rec);
        } else if k == kappa {
            return Ok(IlcSolution {
                stats,
                first: first.expect("trial 0 ran"),
                last: rec,
                next_u_ff: u,
            });
        }
    }
    // kappa == 0: the only trial is both first and last.
    let first = first.expect("trial 0 ran");
    Ok(IlcSolution {
        stats,
        last: first.clone(),
        first,
        next_u_ff: u,
    })
}

#[cfg(test)]
#[allow(clippy::excessive_precision)] // reference values pasted as printed
mod tests {
    use super::*;
    use crate::ilc::LiftedSystem;
    use crate::ilc::Weight;
    use crate::ilc::{DenseNoilc, NoilcWeights};
    use crate::plant::reference;
    use crate::plant::PidGains;
    use crate::plant::{dc_motor, DiscreteSs};
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    /// The paper's Section 5.2 run; reference RMSE per trial from an
    /// independent dense numpy/scipy implementation (cho_factor, lifted model
    /// from python-control), tools/reference_values.py.
    #[test]
    fn paper_run_matches_independent_numpy_implementation() {
        let ts = dc_motor::PAPER_TS;
        let y_d = reference::paper_known_task().sample(ts).unwrap();
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let lifted = LiftedSystem::from_loop(&cl, &y_d).unwrap();
        let learner = DenseNoilc::new(lifted, NoilcWeights::paper()).unwrap();
        assert_relative_eq!(
            learner.beta().unwrap(),
            0.9079493161840612,
            max_relative = 1e-9
        );
        let mut plant = SimulatedPlant::new(cl, y_d).unwrap();
        let sol = run_ilc(&learner, &mut plant, vec![0.0; 1000], 20, &mut ()).unwrap();
        let expected = [
            6.140629174730558,
            0.0921817924095918,
            0.02821853102229495,
            0.01989925587624633,
            0.01683989357805803,
        ];
        for (a, b) in sol.rmse().iter().zip(expected) {
            assert_relative_eq!(*a, b, max_relative = 1e-8);
        }
        assert_eq!(sol.stats.len(), 21);
        assert_relative_eq!(sol.rmse()[20], 0.01261752704550979, max_relative = 1e-6);
    }

    #[test]
    fn observer_sees_every_trial_in_order() {
        let y_d = reference::paper_known_task().sample(0.01).unwrap();
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let learner = DenseNoilc::new(
            LiftedSystem::from_loop(&cl, &y_d).unwrap(),
            NoilcWeights::paper(),
        )
        .unwrap();
        let mut plant = SimulatedPlant::new(cl, y_d).unwrap();
        let mut seen = Vec::new();
        let mut obs = |s: &TrialStats, _: &TrialRecord| seen.push(s.trial);
        run_ilc(&learner, &mut plant, vec![0.0; 1000], 3, &mut obs).unwrap();
        assert_eq!(seen, vec![0, 1, 2, 3]);
    }

    #[test]
    fn divergence_is_an_error_not_nan() {
        // Learner built for a model with the wrong sign: learning pushes the
        // wrong way and the error grows until the bound is hit.
        let y_d = reference::paper_known_task().sample(0.01).unwrap();
        let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
        let lifted = LiftedSystem::from_loop(&cl, &y_d).unwrap();
        let flipped = LiftedSystem::from_parts(
            lifted.markov().iter().map(|g| -g).collect(),
            lifted.d().to_vec(),
            0.01,
        )
        .unwrap();
        let weights = NoilcWeights {
            q: Weight::Scalar(1.0),
            r: Weight::Scalar(0.0),
            s: Weight::Scalar(1e-9),
        };
        let learner = DenseNoilc::new(flipped, weights).unwrap();
        let mut plant = SimulatedPlant::new(cl, y_d).unwrap();
        let err = run_ilc(&learner, &mut plant, vec![0.0; 1000], 200, &mut ()).unwrap_err();
        assert!(matches!(err, Error::Diverged { .. }), "{err:?}");
    }

    fn random_case() -> impl Strategy<Value = (DiscreteSs, PidGains, Vec<f64>, f64, f64)> {
        (
            -0.8f64..0.9,
            -0.8f64..0.9,
            0.1f64..1.0,
            0.0f64..0.5,
            0.0f64..0.5,
            proptest::collection::vec(-2.0f64..2.0, 5..40),
            0.01f64..2.0,
            0.001f64..1.0,
        )
            .prop_map(|(p1, p2, b1, kp, ki, yd, q, r)| {
                let plant = DiscreteSs::new(
                    &[vec![p1, 0.3], vec![0.0, p2]],
                    vec![b1, 1.0],
                    vec![1.0, 0.5],
                    0.0,
                    0.1,
                )
                .unwrap();
                (plant, PidGains::new(kp, ki, 0.0), yd, q, r)
            })
    }

    proptest! {
        /// Theorem 4.1 / Remark 4.2 with S = 0 on the nominal plant: NOILC is
        /// a descent method, ||e_{k+1}||_Q <= ||e_k||_Q on every trial.
        #[test]
        fn error_norm_never_increases_with_s_zero((plant, gains, y_d, q, r) in random_case()) {
            let cl = ClosedLoop::new(plant, gains).unwrap();
            prop_assume!(cl.max_pole_radius().unwrap() < 1.0);
            let lifted = LiftedSystem::from_loop(&cl, &y_d).unwrap();
            let n = lifted.n();
            let weights = NoilcWeights { q: Weight::Scalar(q), r: Weight::Scalar(r), s: Weight::Scalar(0.0) };
            let learner = DenseNoilc::new(lifted, weights).unwrap();
            let mut plant = SimulatedPlant::new(cl, y_d).unwrap();
            let mut norms = Vec::new();
            let mut obs = |_: &TrialStats, rec: &TrialRecord| {
                norms.push(rec.lifted_error().iter().map(|v| v * v).sum::<f64>().sqrt());
            };
            run_ilc(&learner, &mut plant, vec![0.0; n], 10, &mut obs).unwrap();
            for w in norms.windows(2) {
                prop_assert!(w[1] <= w[0] * (1.0 + 1e-9) + 1e-12, "{norms:?}");
            }
        }
    }
}

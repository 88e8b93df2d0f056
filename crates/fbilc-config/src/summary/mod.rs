//! `summary.json`: the documented contract users script against (docs/outputs.md,
//! "summary.json"). Field names here are that contract; add, never rename.

use fbilc::experiment::{ExperimentResult, LoopAnalysis, TaskOutcome};
use fbilc::ilc::Weight;
use serde::Serialize;
use std::collections::BTreeMap;

use crate::config::Loaded;
use pid::{constrained_summary, fit_constrained_summary};

#[derive(Serialize)]
pub struct Summary {
    pub fbilc_version: &'static str,
    pub experiment: String,
    pub description: String,
    pub settings: Settings,
    /// The drive's limits (`[actuator]`), null without them.
    pub actuator: Option<ActuatorSummary>,
    pub nominal: Nominal,
    pub learned_pid: LearnedPids,
    /// task name -> controller name -> outcome.
    pub tasks: BTreeMap<String, BTreeMap<String, TaskSummary>>,
    /// The Section 5.3 baselines, when the experiment runs them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub comparison: Option<BTreeMap<String, MethodSummary>>,
    /// Every controller run on the tasks: gains, poles, margins.
    pub controllers: BTreeMap<String, ControllerSummary>,
    /// The PID to deploy (docs/outputs.md, "Which PID is recommended");
    /// null for a loop that learns its feedforward only
    /// (`learned_pid.literal.error` says why).
    pub recommended_pid: Option<RecommendedPid>,
    /// The initial loop on the model: its controller, poles and margins.
    pub initial_loop: InitialLoop,
    /// Warnings per learned PID, by controller key.
    pub fit_warnings: BTreeMap<String, Vec<String>>,
    /// Every learned PID judged on the known task through the nominal
    /// model (no feedforward) beside the initial PID and the ILC.
    pub learned_pid_evaluation: BTreeMap<String, Evaluation>,
    /// The learned feedforward F (`enabled = false`: absent).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub learned_feedforward: Option<FeedforwardSummary>,
    /// The learned 2-DOF controller: the recommended PID plus F.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub learned_2dof: Option<TwoDofSummary>,
    /// Tasks on which the 2-DOF controller is worse than its PID alone.
    pub transfer_warnings: Vec<String>,
    /// `feedforward.csv`: where NOILC's terminal region was held and what
    /// that costs on the known task (docs/outputs.md).
    pub exported_feedforward: ExportSummary,
    /// What the guard saw and did per trial (absent: plain NOILC).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub learning_guard: Option<guard::GuardSummary>,
    /// The plant correction identified from the trials (absent: none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub identified_model: Option<guard::IdentifiedModelSummary>,
    /// The classic law's convergence and plant runs (absent: NOILC).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub convergence: Option<guard::LawSummary>,
    /// `[comparison] laws`: each law's `rmse` and `error_norm` per trial and
    /// its `plant_runs`, by law (absent: no comparison).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub law_comparison: Option<BTreeMap<&'static str, LawComparisonSummary>>,
    /// The plant identified from excitation trials (`model = "identified"`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub identified_plant: Option<guard::IdentifiedPlantSummary>,
    /// Robust convergence from `[measured_response]` (absent: none given).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_response: Option<studies::MeasuredResponseSummary>,
    /// `noise`, `step_disturbance`, `uncertainty` when the experiment has them.
    #[serde(flatten)]
    pub studies: StudiesSummary,
}

#[derive(Serialize)]
pub struct ExportSummary {
    /// First sample of NOILC's terminal region (null: none).
    pub terminal_from: Option<usize>,
    /// Its time, s.
    pub terminal_from_t: Option<f64>,
    /// Whether `feedforward.csv` holds the region at the value before it.
    pub held: bool,
    /// The value held (null when not held).
    pub held_value: Option<f64>,
    /// The share of the last learned sample's effect on y inside the trial.
    pub last_share: f64,
    /// Known-task RMSE through the nominal loop with the learned next
    /// feedforward and with the region held (null: diverged).
    pub known_task_rmse_learned: Option<f64>,
    pub known_task_rmse_held: Option<f64>,
    /// The same over a run that goes on after the trial (twenty times the
    /// region's length, at most one trial length) with the reference held at its
    /// end and each feedforward at its last sample (a drive that goes on).
    pub held_on_rmse_learned: Option<f64>,
    pub held_on_rmse_held: Option<f64>,
}

#[derive(Serialize)]
pub struct Evaluation {
    /// null when the loop diverged.
    pub known_task_rmse: Option<f64>,
    pub initial_pid_known_task_rmse: Option<f64>,
    pub ilc_final_rmse: f64,
}

#[derive(Serialize)]
pub struct DiscreteTf {
    /// `[b0, b1, b2]` of `C(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)`.
    pub num: Vec<f64>,
    /// `[1, -1]` for the PID (2.5); `[1, a1, a2]` for a filtered PID.
    pub den: Vec<f64>,
}

#[derive(Serialize)]
pub struct RecommendedPid {
    pub label: String,
    pub key: String,
    /// How the gains are read: `pid (2.5)`, or `pid_filtered (parallel,
    /// tf .., discretisation)` with the initial controller's filter.
    pub controller: String,
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// `kp / ki` (null when `ki = 0`).
    pub ti: Option<f64>,
    /// `kd / kp` (null when `kp = 0`).
    pub td: Option<f64>,
    pub max_pole_radius: f64,
    pub gain_margin: Option<f64>,
    pub phase_margin_deg: Option<f64>,
    pub sensitivity_peak: f64,
    pub known_task_rmse: Option<f64>,
    pub initial_pid_known_task_rmse: Option<f64>,
    pub ilc_final_rmse: f64,
    pub discrete_tf: DiscreteTf,
    pub difference_equation: String,
    pub warnings: Vec<String>,
}

/// The `recommended_pid` object (also printed by `fit-pid --json`): for a
/// filtered PID (the loop in `r.analysis.general`), its parallel gains with
/// the loop's `tf`, and its discrete transfer function and difference
/// equation from its state space.
pub fn recommended_pid(r: &fbilc::experiment::Recommendation, ts: f64) -> RecommendedPid {
    let g = r.gains;
    let filtered = r.analysis.general.as_deref().and_then(|l| {
        let family = l.pid_family().ok().flatten()?;
        let (num, den) = l.controller_ss().transfer_function().ok()?;
        Some((family.describe(), num, den))
    });
    let (controller, num, den, difference_equation) = match filtered {
        Some((controller, num, den)) => {
            let eq = filtered_difference_equation(&num, &den, ts);
            (controller, num, den, eq)
        }
        None => {
            let (num, den) = g.discrete_tf(ts);
            (
                "pid (2.5)".to_string(),
                num.to_vec(),
                den.to_vec(),
                g.difference_equation(ts),
            )
        }
    };
    let stable = r.analysis.stable();
    RecommendedPid {
        label: r.id.label(),
        key: r.id.key(),
        controller,
        kp: g.kp,
        ki: g.ki,
        kd: g.kd,
        ti: (g.ki != 0.0).then(|| g.kp / g.ki),
        td: (g.kp != 0.0).then(|| g.kd / g.kp),
        max_pole_radius: r.analysis.max_pole_radius,
        gain_margin: r.analysis.margins.gain_margin.filter(|_| stable),
        phase_margin_deg: r.analysis.margins.phase_margin_deg.filter(|_| stable),
        sensitivity_peak: r.analysis.margins.sensitivity_peak,
        known_task_rmse: r.known_task_rmse,
        initial_pid_known_task_rmse: r.initial_pid_known_task_rmse,
        ilc_final_rmse: r.ilc_final_rmse,
        discrete_tf: DiscreteTf { num, den },
        difference_equation,
        warnings: r.warnings.iter().map(warning_text).collect(),
    }
}

#[derive(Serialize)]
pub struct Settings {
    pub model: String,
    pub actual_model: Option<String>,
    pub ts: f64,
    pub n: usize,
    pub trials: usize,
    /// The PID (2.5)'s gains; null with another `[controller]`.
    pub pid: Option<Gains>,
    /// The feedback controller in words (`pid (2.5): ...`, `pid_filtered
    /// (series, continuous, tustin): ...`, `transfer_function (...)`).
    pub controller: String,
    /// `[loop]`: `feedback` (`sampled` | `continuous`) and `injection`
    /// (`input` | `reference`).
    #[serde(rename = "loop")]
    pub loop_form: LoopSummary,
    pub weights: BTreeMap<&'static str, String>,
}

/// `law_comparison`, by law (`None`: no comparison asked).
fn law_comparison(res: &ExperimentResult) -> Option<BTreeMap<&'static str, LawComparisonSummary>> {
    (!res.law_comparison.is_empty()).then(|| {
        res.law_comparison
            .iter()
            .map(|c| {
                (
                    c.law,
                    LawComparisonSummary {
                        rmse: c.rmse.clone(),
                        error_norm: c.error_norm.clone(),
                        plant_runs: c.plant_runs,
                    },
                )
            })
            .collect()
    })
}

/// One law of `[comparison] laws`.
#[derive(Serialize)]
pub struct LawComparisonSummary {
    pub rmse: Vec<f64>,
    pub error_norm: Vec<f64>,
    pub plant_runs: usize,
}

#[derive(Serialize)]
pub struct LoopSummary {
    pub feedback: &'static str,
    pub injection: &'static str,
}

/// The initial loop on the model ([`LoopAnalysis`]).
#[derive(Serialize)]
pub struct InitialLoop {
    pub controller: String,
    pub max_pole_radius: f64,
    pub gain_margin: Option<f64>,
    pub phase_margin_deg: Option<f64>,
    pub sensitivity_peak: Option<f64>,
}

fn initial_loop(a: &LoopAnalysis) -> InitialLoop {
    let stable = a.max_pole_radius < 1.0;
    InitialLoop {
        controller: a.controller.clone(),
        max_pole_radius: a.max_pole_radius,
        gain_margin: a.margins.and_then(|m| m.gain_margin).filter(|_| stable),
        phase_margin_deg: a
            .margins
            .and_then(|m| m.phase_margin_deg)
            .filter(|_| stable),
        sensitivity_peak: a.margins.map(|m| m.sensitivity_peak),
    }
}

#[derive(Serialize, Clone, Copy)]
pub struct Gains {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
}

#[derive(Serialize)]
pub struct Nominal {
    /// RMSE of the measured error per trial, k = 0..=kappa.
    pub rmse: Vec<f64>,
    /// `||e_k||_2` over all N + 1 samples per trial (the figure other
    /// toolkits report).
    pub error_norm: Vec<f64>,
    /// ||u_k^ff||_2 per trial.
    pub uff_norm: Vec<f64>,
    /// Cost (3.1) per trial.
    pub cost: Vec<f64>,
    /// By eigenvalue counting at any N on either backend (scalar R); null
    /// only when it could not be computed, with why in `spectral_notes`.
    pub beta: Option<f64>,
    pub beta_below_one: Option<bool>,
    /// rho(M^-1 R), the update's contraction factor in the M-norm: equal to
    /// beta for a scalar R, counted for a per-sample diagonal R.
    pub beta_m: Option<f64>,
    pub initial_max_pole_radius: f64,
    pub initial_poles: Vec<[f64; 2]>,
    pub g1: f64,
    /// The relative degree the lifted window is shifted by (1: no shift).
    pub relative_degree: usize,
    pub cond_gd: Option<f64>,
    /// Why `beta` or `cond_gd` is null, or how it was computed when not by
    /// counting (fbilc::linalg::inertia).
    pub spectral_notes: Vec<String>,
    /// `dense` or `riccati`.
    pub backend: &'static str,
    /// `none` or `exact` (`[learning] constraints`).
    pub constraints: &'static str,
    /// max_t |u(t)| of the commanded total input per trial (t = 0..N-1).
    pub max_abs_u: Vec<f64>,
    /// Per trial, the fraction of samples t = 0..N-1 the drive clipped (0
    /// without [actuator]).
    pub saturated_fraction: Vec<f64>,
    /// Per trial, how the constrained update that produced its feedforward
    /// was solved (null for trial 0; 0 iterations: the unconstrained update
    /// already kept the limits). Only with `constraints = "exact"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub qp: Option<QpSummary>,
}

#[derive(Serialize)]
pub struct QpSummary {
    pub iterations: Vec<Option<u32>>,
    pub primal_residual: Vec<Option<f64>>,
    pub dual_residual: Vec<Option<f64>>,
}

/// `actuator`: the drive's limits as configured (null without [actuator]).
#[derive(Serialize)]
pub struct ActuatorSummary {
    pub u_min: f64,
    pub u_max: f64,
    pub rate_max: Option<f64>,
    pub anti_windup: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tracking_time: Option<f64>,
}

pub fn actuator(a: Option<&fbilc::plant::Actuator>) -> Option<ActuatorSummary> {
    a.map(|a| ActuatorSummary {
        u_min: a.u_min,
        u_max: a.u_max,
        rate_max: a.rate_max,
        anti_windup: a.anti_windup.name(),
        tracking_time: match a.anti_windup {
            fbilc::plant::AntiWindup::BackCalculation { tracking_time } => Some(tracking_time),
            _ => None,
        },
    })
}

pub mod baselines;
pub mod feedforward;
pub mod guard;
pub mod mimo;
pub mod pid;
pub mod studies;

pub use baselines::{zn_summary, MethodSummary};
pub use feedforward::{
    feedforward_json, feedforward_summary, two_dof_summary, FeedforwardJson, FeedforwardSummary,
    TwoDofSummary,
};
pub use pid::{
    fit_summary, ConstrainedSummary, ControllerSummary, FitSummary, LearnedPids, MarginsSummary,
};
pub use studies::StudiesSummary;

/// A warning's text for users of experiment files: the library's, with the
/// experiment file's key where a warning is about one.
pub fn warning_text(w: &fbilc::Warning) -> String {
    match w {
        fbilc::Warning::NoConstrainedFit => "no constrained fit was asked for ([fit] method = \"literal\"): the recommendation is the initial PID".into(),
        other => other.to_string(),
    }
}

#[derive(Serialize)]
pub struct TaskSummary {
    /// RMSE over the whole run; null when diverged.
    pub rmse: Option<f64>,
    /// RMSE over the new part (after the last segment start); null when
    /// diverged or when the task has one segment.
    pub rmse_new: Option<f64>,
    pub diverged: bool,
    pub max_pole_radius: f64,
    /// Time (s) at which the output left its bound, if it did.
    pub diverged_at_s: Option<f64>,
}

pub fn poles(p: &[fbilc::c64]) -> Vec<[f64; 2]> {
    p.iter().map(|z| [z.re, z.im]).collect()
}

pub fn describe_weight(w: &Weight) -> String {
    match w {
        Weight::Scalar(s) => format!("{s} I"),
        Weight::Diagonal(d) => format!("diagonal ({} entries)", d.len()),
        Weight::Dense(m) => format!("dense {} x {}", m.nrows(), m.ncols()),
    }
}

pub fn task_summary(o: &TaskOutcome) -> TaskSummary {
    TaskSummary {
        rmse: o.rmse,
        rmse_new: o.rmse_new,
        diverged: o.diverged,
        max_pole_radius: o.max_pole_radius,
        diverged_at_s: o.record.diverged_at.map(|t| t as f64 * o.record.ts),
    }
}

pub fn nominal(
    a: &LoopAnalysis,
    res: &ExperimentResult,
    constraints: fbilc::ilc::Constraints,
) -> Nominal {
    let st = &res.solution.stats;
    let samples = (res.solution.last.e.len() as f64).sqrt();
    Nominal {
        rmse: st.iter().map(|s| s.rmse).collect(),
        error_norm: st.iter().map(|s| s.rmse * samples).collect(),
        uff_norm: st.iter().map(|s| s.uff_norm).collect(),
        cost: st.iter().map(|s| s.cost).collect(),
        beta: a.beta,
        beta_below_one: a.converges(),
        beta_m: a.beta_m,
        initial_max_pole_radius: a.max_pole_radius,
        initial_poles: poles(&a.poles),
        g1: a.g1,
        relative_degree: a.relative_degree,
        cond_gd: a.cond_gd,
        spectral_notes: a.notes.clone(),
        backend: a.backend.name(),
        constraints: constraints.name(),
        max_abs_u: st.iter().map(|s| s.max_abs_u).collect(),
        saturated_fraction: st.iter().map(|s| s.saturated_fraction).collect(),
        qp: (constraints == fbilc::ilc::Constraints::Exact).then(|| QpSummary {
            iterations: st.iter().map(|s| s.qp.map(|q| q.iterations)).collect(),
            primal_residual: st.iter().map(|s| s.qp.map(|q| q.primal_residual)).collect(),
            dual_residual: st.iter().map(|s| s.qp.map(|q| q.dual_residual)).collect(),
        }),
    }
}

pub fn build(loaded: &Loaded, res: &ExperimentResult, studies: StudiesSummary) -> Summary {
    let exp = &loaded.experiment;
    let g = exp.pid;
    let mut weights = BTreeMap::new();
    weights.insert("q", describe_weight(&exp.weights.q));
    weights.insert("r", describe_weight(&exp.weights.r));
    weights.insert("s", describe_weight(&exp.weights.s));
    let tasks = tasks(res);
    Summary {
        fbilc_version: env!("CARGO_PKG_VERSION"),
        experiment: loaded.name.clone(),
        description: loaded.description.clone(),
        settings: Settings {
            model: loaded.model_description.clone(),
            actual_model: loaded.actual_description.clone(),
            ts: exp.nominal.ts(),
            n: res.analysis.n,
            trials: exp.trials,
            pid: exp.is_paper_loop().then_some(Gains {
                kp: g.kp,
                ki: g.ki,
                kd: g.kd,
            }),
            controller: res.analysis.controller.clone(),
            loop_form: LoopSummary {
                feedback: if exp.loop_form.continuous.is_some() {
                    "continuous"
                } else {
                    "sampled"
                },
                injection: exp.loop_form.injection.name(),
            },
            weights,
        },
        actuator: actuator(exp.actuator.as_ref()),
        nominal: nominal(&res.analysis, res, exp.constraints),
        recommended_pid: res
            .recommended
            .as_ref()
            .map(|r| recommended_pid(r, exp.nominal.ts())),
        initial_loop: initial_loop(&res.analysis),
        learned_pid_evaluation: res
            .recommended
            .iter()
            .flat_map(|rec| {
                rec.evaluations.iter().map(|(id, r)| {
                    (
                        id.key(),
                        Evaluation {
                            known_task_rmse: *r,
                            initial_pid_known_task_rmse: rec.initial_pid_known_task_rmse,
                            ilc_final_rmse: rec.ilc_final_rmse,
                        },
                    )
                })
            })
            .collect(),
        fit_warnings: res
            .fit_warnings
            .iter()
            .map(|(id, w)| (id.key(), w.iter().map(warning_text).collect()))
            .collect(),
        learned_pid: LearnedPids {
            literal: fit_summary(&res.literal),
            constrained: exp
                .fit
                .constrained
                .as_ref()
                .zip(res.constrained.as_ref())
                .map(|(c, r)| fit_constrained_summary(c.rho_max, r)),
            constrained_variants: res
                .constrained_variants
                .iter()
                .map(|(c, r)| (c.label(), fit_constrained_summary(c.rho_max, r)))
                .collect(),
            model_based_reference: exp
                .fit
                .constrained
                .as_ref()
                .zip(res.model_based.as_ref())
                .map(|(c, r)| constrained_summary(c.rho_max, r, None)),
        },
        comparison: baselines::comparison(res),
        controllers: controllers(res),
        tasks,
        learned_feedforward: res.feedforward.as_ref().map(feedforward_summary),
        learned_2dof: res.two_dof.as_ref().map(two_dof_summary),
        transfer_warnings: res.transfer_warnings.iter().map(warning_text).collect(),
        exported_feedforward: ExportSummary {
            terminal_from: res.exported.terminal_from,
            terminal_from_t: res.exported.terminal_from.map(|k| k as f64 * exp.ts()),
            held: res.exported.held,
            held_value: res
                .exported
                .terminal_from
                .filter(|_| res.exported.held)
                .map(|k| res.exported.u_ff[k]),
            last_share: res.exported.last_share,
            known_task_rmse_learned: res.exported.rmse_learned,
            known_task_rmse_held: res.exported.rmse_held,
            held_on_rmse_learned: res.exported.rmse_held_on.0,
            held_on_rmse_held: res.exported.rmse_held_on.1,
        },
        learning_guard: res
            .guard
            .as_ref()
            .map(|g| guard::guard_summary(g, exp.ts())),
        identified_model: res.guard.as_ref().and_then(guard::identified_summary),
        convergence: res.law.as_ref().map(guard::law_summary),
        law_comparison: law_comparison(res),
        identified_plant: loaded
            .identified_plant
            .as_ref()
            .map(guard::identified_plant_summary),
        measured_response: loaded.measured.as_ref().map(studies::measured_summary),
        studies,
    }
}

/// `tasks`: task name -> controller key -> outcome, with NOILC relearned.
fn tasks(res: &ExperimentResult) -> BTreeMap<String, BTreeMap<String, TaskSummary>> {
    res.tasks
        .iter()
        .map(|t| {
            let mut per: BTreeMap<String, TaskSummary> = t
                .controllers
                .iter()
                .map(|(id, o)| (id.key(), task_summary(o)))
                .collect();
            if let Some(r) = &t.relearned {
                per.insert(
                    "relearned_ilc".into(),
                    match r {
                        Ok(r) => TaskSummary {
                            rmse: Some(r.rmse),
                            rmse_new: r.rmse_new,
                            diverged: false,
                            max_pole_radius: res.analysis.max_pole_radius,
                            diverged_at_s: None,
                        },
                        Err(_) => TaskSummary {
                            rmse: None,
                            rmse_new: None,
                            diverged: true,
                            max_pole_radius: res.analysis.max_pole_radius,
                            diverged_at_s: None,
                        },
                    },
                );
            }
            (t.name.clone(), per)
        })
        .collect()
}

/// `u_fb(t) = -a1 u_fb(t-1) - ... + b0 e(t) + ...` of a discrete `C(z)`.
fn filtered_difference_equation(num: &[f64], den: &[f64], ts: f64) -> String {
    let term = |s: &mut String, c: f64, what: String| {
        let sign = if c < 0.0 { '-' } else { '+' };
        if s.ends_with('=') {
            s.push_str(&format!(
                " {}{} {what}",
                if c < 0.0 { "-" } else { "" },
                c.abs()
            ));
        } else {
            s.push_str(&format!(" {sign} {} {what}", c.abs()));
        }
    };
    let mut s = "u_fb(t) =".to_string();
    for (k, a) in den.iter().enumerate().skip(1) {
        term(&mut s, -a, format!("u_fb(t-{k})"));
    }
    for (k, b) in num.iter().enumerate() {
        let e = if k == 0 {
            "e(t)".to_string()
        } else {
            format!("e(t-{k})")
        };
        term(&mut s, *b, e);
    }
    s.push_str(&format!(", from rest (Ts = {ts} s)"));
    s
}

/// `controllers`: every PID run on the tasks, by key (a loop without PID
/// gains has its controller in `initial_loop`).
fn controllers(res: &ExperimentResult) -> BTreeMap<String, ControllerSummary> {
    res.controllers
        .iter()
        .filter(|c| {
            c.general
                .as_ref()
                .is_none_or(|l| l.family_gains().is_some())
        })
        .map(|c| {
            (
                c.id.key(),
                ControllerSummary {
                    kp: c.gains.kp,
                    ki: c.gains.ki,
                    kd: c.gains.kd,
                    max_pole_radius: c.max_pole_radius,
                    stable: c.stable(),
                    poles: poles(&c.poles),
                    gain_margin: c.margins.gain_margin,
                    phase_crossover: c.margins.phase_crossover,
                    phase_margin_deg: c.margins.phase_margin_deg,
                    gain_crossover: c.margins.gain_crossover,
                    sensitivity_peak: c.margins.sensitivity_peak,
                },
            )
        })
        .collect()
}

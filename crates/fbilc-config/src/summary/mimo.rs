//! `summary.json` of an experiment with several axes (docs/mimo.md,
//! docs/outputs.md): the same top-level names as one axis where they mean
//! the same (`nominal.rmse`, `nominal.error_norm`, `tasks`), per-axis lists
//! and maps keyed by the output and input names where they do not.

use super::pid::MarginsSummary;
use crate::config::mimo::MimoLoaded;
use fbilc::experiment::mimo::MimoResult;
use fbilc::fit::decentralised::{ConstrainedDecentralised, DecentralisedFit};
use fbilc::fit::mimo_feedforward::MimoFir;
use fbilc::ilc::mimo::BlockWeight;
use fbilc::plant::PidGains;
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Serialize)]
pub struct MimoSummary {
    pub fbilc_version: &'static str,
    pub experiment: String,
    pub description: String,
    /// `mimo`: several axes (a SISO summary has no `kind`).
    pub kind: &'static str,
    pub settings: MimoSettings,
    pub nominal: MimoNominal,
    pub initial_loop: MimoLoop,
    pub learned_pid: MimoLearned,
    /// The learned reference feedforward `F` (every output to each input).
    pub learned_feedforward: MimoFeedforward,
    /// task name (`reference`: the learned task) -> controller -> errors.
    pub tasks: BTreeMap<String, BTreeMap<String, MimoTaskSummary>>,
    /// The `[noise]` study (absent without one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise: Option<MimoNoiseSummary>,
}

/// The learning run under sensor noise, over its runs (per trial: the mean,
/// min and max of the measured and of the true RMSE).
#[derive(Serialize)]
pub struct MimoNoiseSummary {
    /// Standard deviation by output name.
    pub std: BTreeMap<String, f64>,
    pub seed: u64,
    pub runs: usize,
    pub rmse: Vec<f64>,
    pub rmse_min: Vec<f64>,
    pub rmse_max: Vec<f64>,
    pub rmse_true: Vec<f64>,
    pub rmse_true_min: Vec<f64>,
    pub rmse_true_max: Vec<f64>,
    /// The last trial's true RMSE by output, mean over the runs.
    pub last_rmse_true_by_output: BTreeMap<String, f64>,
    /// The safeguard's returns to its best trial, per run.
    pub safeguard_returns: Vec<usize>,
    /// Run 0's noise estimate by output (null with the safeguard off).
    pub noise_estimate: Option<BTreeMap<String, f64>>,
}

impl MimoNoiseSummary {
    fn new(outs: &[String], r: &fbilc::robust::mimo_noise::MimoNoiseResult) -> Self {
        let by = |v: &[f64]| -> BTreeMap<String, f64> {
            outs.iter().cloned().zip(v.iter().copied()).collect()
        };
        Self {
            std: by(&r.study.std),
            seed: r.study.seed,
            runs: r.study.runs,
            rmse: r.band.mean.clone(),
            rmse_min: r.band.min.clone(),
            rmse_max: r.band.max.clone(),
            rmse_true: r.band_true.mean.clone(),
            rmse_true_min: r.band_true.min.clone(),
            rmse_true_max: r.band_true.max.clone(),
            last_rmse_true_by_output: by(&r.last_true_by_output),
            safeguard_returns: r.returns.clone(),
            noise_estimate: r.noise_estimate.as_deref().map(by),
        }
    }
}

#[derive(Serialize)]
pub struct MimoSettings {
    pub model: String,
    pub actual_model: Option<String>,
    pub outputs: Vec<String>,
    pub inputs: Vec<String>,
    pub ts: f64,
    pub n: usize,
    pub trials: usize,
    /// As configured (`auto`, `dense`, `riccati`).
    pub backend_setting: String,
    /// `[kp, ki, kd]` by input name when every axis has the PID (2.5).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pid: Option<BTreeMap<String, [f64; 3]>>,
    /// The feedback controller in words (inputs by name).
    pub controller: String,
    /// Per output.
    pub q: WeightSummary,
    /// Per input.
    pub r: WeightSummary,
    pub s: WeightSummary,
    /// `[actuator]` per input: `[u_min, u_max]` (null: no limits).
    pub actuator: Option<BTreeMap<String, [f64; 2]>>,
    /// `[actuator] rate_max` per input, per second (absent: no rate limits).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub actuator_rate_max: Option<BTreeMap<String, f64>>,
    /// Whether each update keeps the limits on the predicted trial.
    pub constraints: &'static str,
}

/// A weight as configured: one value per channel by name, one matrix (rows
/// and columns in the order of `outputs` or `inputs`), or one matrix per
/// lifted sample (their count and the largest entry).
#[derive(Serialize)]
#[serde(untagged)]
pub enum WeightSummary {
    PerAxis(BTreeMap<String, f64>),
    Matrix {
        matrix: Vec<Vec<f64>>,
    },
    PerSample {
        per_sample_matrices: usize,
        max_abs_entry: f64,
    },
}

impl WeightSummary {
    fn of(names: &[String], w: &BlockWeight) -> Self {
        let c = w.channels();
        if let Some(v) = w.per_channel_values() {
            return Self::PerAxis(by_name(names, &v));
        }
        match w.samples() {
            None => Self::Matrix {
                matrix: w.block(0).chunks_exact(c).map(<[f64]>::to_vec).collect(),
            },
            Some(n) => Self::PerSample {
                per_sample_matrices: n,
                max_abs_entry: (0..n)
                    .flat_map(|t| w.block(t).iter())
                    .fold(0.0, |a: f64, v| a.max(v.abs())),
            },
        }
    }
}

#[derive(Serialize)]
pub struct MimoNominal {
    /// `dense` or `riccati`.
    pub backend: &'static str,
    /// Per trial, over all outputs and samples:
    /// `sqrt(sum_i sum_t e_i(t)^2 / (p (N + 1)))`.
    pub rmse: Vec<f64>,
    /// Output name -> RMSE per trial.
    pub rmse_by_output: BTreeMap<String, Vec<f64>>,
    /// `||e_k||_2` over all outputs and samples per trial.
    pub error_norm: Vec<f64>,
    /// Input name -> the largest `|u|` the drive applied, per trial.
    pub max_abs_u_by_input: BTreeMap<String, Vec<f64>>,
    /// `||M^-1 R||_2` (dense, m N <= 2000; null otherwise, see `notes`).
    pub beta: Option<f64>,
    pub beta_below_one: Option<bool>,
    pub cond_gd: Option<f64>,
    pub notes: Vec<String>,
    /// How the relative degree is handled.
    pub shift: &'static str,
    /// `on` or `off`: never build on a trial worse than the best.
    pub safeguard: &'static str,
    /// The trial with the smallest RMSE (safeguard on; the fits learn
    /// from it).
    pub best_trial: Option<usize>,
    /// What the safeguard did.
    pub safeguard_notes: Vec<String>,
}

#[derive(Serialize)]
pub struct AxisMarginsSummary {
    #[serde(flatten)]
    pub margins: MarginsSummary,
    /// The symmetric disk margin alpha and what it guarantees.
    pub disk_margin: f64,
    pub disk_gain_margin: [Option<f64>; 2],
    pub disk_phase_margin_deg: f64,
}

impl From<&fbilc::ilc::mimo::analysis::AxisMargins> for AxisMarginsSummary {
    fn from(m: &fbilc::ilc::mimo::analysis::AxisMargins) -> Self {
        let finite = |v: f64| v.is_finite().then_some(v);
        Self {
            margins: (&m.margins).into(),
            disk_margin: m.disk_alpha,
            disk_gain_margin: [finite(m.disk_gain[0]), finite(m.disk_gain[1])],
            disk_phase_margin_deg: m.disk_phase_deg,
        }
    }
}

#[derive(Serialize)]
pub struct MimoLoop {
    pub max_pole_radius: f64,
    /// `[re, im]`, largest modulus first.
    pub poles: Vec<[f64; 2]>,
    /// Input name -> loop-at-a-time margins (the other loops closed).
    pub margins: BTreeMap<String, AxisMarginsSummary>,
}

impl MimoLoop {
    /// The loop's poles (largest modulus first) and its margins by input name.
    pub fn new(
        inputs: &[String],
        poles: &[fbilc::faer::c64],
        margins: &[fbilc::ilc::mimo::analysis::AxisMargins],
    ) -> Self {
        Self {
            max_pole_radius: poles.iter().map(|z| z.norm()).fold(0.0, f64::max),
            poles: poles.iter().map(|z| [z.re, z.im]).collect(),
            margins: inputs
                .iter()
                .cloned()
                .zip(margins.iter().map(Into::into))
                .collect(),
        }
    }
}

#[derive(Serialize)]
pub struct LiteralAxes {
    /// Input name -> `[kp, ki, kd]`, Algorithm 2 (3.17) on that axis alone.
    pub gains: Option<BTreeMap<String, [f64; 3]>>,
    pub relative_residual: Option<BTreeMap<String, f64>>,
    /// The MIMO loop these PIDs close (null without a fit).
    pub max_pole_radius: Option<f64>,
    pub stable: Option<bool>,
    pub error: Option<String>,
}

#[derive(Serialize)]
pub struct ConstrainedAxes {
    pub gains: Option<BTreeMap<String, [f64; 3]>>,
    /// The summed per-axis least-squares cost (3.16) over the literal
    /// fit's (1: the literal fit itself).
    pub cost_ratio: Option<f64>,
    /// Cost evaluations of the search (0: the literal fit kept the limits).
    pub evaluations: Option<usize>,
    pub max_pole_radius: Option<f64>,
    pub margins: Option<BTreeMap<String, AxisMarginsSummary>>,
    /// What was kept: `[max_pole_radius, min_gain_margin,
    /// min_phase_margin_deg]`, the requested limits loosened where the
    /// initial loop misses them.
    pub limits: [f64; 3],
    pub error: Option<String>,
}

#[derive(Serialize)]
pub struct MimoLearned {
    pub literal: LiteralAxes,
    pub constrained: ConstrainedAxes,
}

#[derive(Serialize)]
pub struct MimoFeedforward {
    /// `fir_preview`: `u_i(t) = sum_j sum_k b_ijk y_j(t + k)`.
    pub structure: &'static str,
    pub back: Option<usize>,
    pub ahead: Option<usize>,
    /// Input name -> its taps, output-major, `k = -back..=ahead`.
    pub taps: Option<BTreeMap<String, Vec<f64>>>,
    /// Input name -> `||u_i - F_i(y)|| / ||u_i||` on the learned trial.
    pub relative_residual: Option<BTreeMap<String, f64>>,
    pub error: Option<String>,
}

#[derive(Serialize)]
pub struct MimoTaskSummary {
    pub rmse: f64,
    pub rmse_by_output: BTreeMap<String, f64>,
}

fn by_name<T: Clone>(names: &[String], v: &[T]) -> BTreeMap<String, T> {
    names.iter().cloned().zip(v.iter().cloned()).collect()
}

fn gains_by(names: &[String], g: &[PidGains]) -> BTreeMap<String, [f64; 3]> {
    names
        .iter()
        .cloned()
        .zip(g.iter().map(|g| g.to_array()))
        .collect()
}

/// The literal and the constrained per-axis fits, inputs by name.
pub fn learned_pid(
    l: &MimoLoaded,
    literal: &Result<DecentralisedFit, String>,
    constrained: &Result<ConstrainedDecentralised, String>,
) -> MimoLearned {
    let (e, ins) = (&l.experiment, &l.inputs);
    let literal = match literal {
        Ok(f) => LiteralAxes {
            gains: Some(gains_by(
                ins,
                &f.axes.iter().map(|a| a.gains).collect::<Vec<_>>(),
            )),
            relative_residual: Some(by_name(
                ins,
                &f.axes
                    .iter()
                    .map(|a| a.relative_residual)
                    .collect::<Vec<_>>(),
            )),
            max_pole_radius: Some(f.max_pole_radius),
            stable: Some(f.max_pole_radius < 1.0),
            error: None,
        },
        Err(msg) => LiteralAxes {
            gains: None,
            relative_residual: None,
            max_pole_radius: None,
            stable: None,
            error: Some(msg.clone()),
        },
    };
    let lim = e.fit_limits;
    let limits = [
        lim.max_pole_radius,
        lim.min_gain_margin,
        lim.min_phase_margin_deg,
    ];
    let constrained = match constrained {
        Ok(c) => ConstrainedAxes {
            gains: Some(gains_by(ins, &c.gains)),
            cost_ratio: Some(c.cost_ratio),
            evaluations: Some(c.evaluations),
            max_pole_radius: Some(c.max_pole_radius),
            margins: Some(
                ins.iter()
                    .cloned()
                    .zip(c.margins.iter().map(Into::into))
                    .collect(),
            ),
            limits: [
                c.limits.max_pole_radius,
                c.limits.min_gain_margin,
                c.limits.min_phase_margin_deg,
            ],
            error: None,
        },
        Err(msg) => ConstrainedAxes {
            gains: None,
            cost_ratio: None,
            evaluations: None,
            max_pole_radius: None,
            margins: None,
            limits,
            error: Some(msg.clone()),
        },
    };
    MimoLearned {
        literal,
        constrained,
    }
}

/// The learned feedforward `F`, inputs by name.
pub fn learned_feedforward(l: &MimoLoaded, f: &Result<MimoFir, String>) -> MimoFeedforward {
    let ins = &l.inputs;
    match f {
        Ok(f) => MimoFeedforward {
            structure: "fir_preview",
            back: Some(f.back),
            ahead: Some(f.ahead),
            taps: Some(by_name(ins, &f.taps)),
            relative_residual: Some(by_name(ins, &f.relative_residual)),
            error: None,
        },
        Err(e) => MimoFeedforward {
            structure: "fir_preview",
            back: None,
            ahead: None,
            taps: None,
            relative_residual: None,
            error: Some(e.clone()),
        },
    }
}

impl MimoSummary {
    pub fn new(
        l: &MimoLoaded,
        res: &MimoResult,
        noise: Option<&fbilc::robust::mimo_noise::MimoNoiseResult>,
    ) -> Self {
        let e = &l.experiment;
        let (outs, ins) = (&l.outputs, &l.inputs);
        let by_output = (0..outs.len())
            .map(|i| {
                (
                    outs[i].clone(),
                    res.trials.iter().map(|t| t.rmse_by_output[i]).collect(),
                )
            })
            .collect();
        let a = &res.analysis;
        let mut tasks: BTreeMap<String, BTreeMap<String, MimoTaskSummary>> = BTreeMap::new();
        for t in &res.tasks {
            tasks.entry(t.task.clone()).or_default().insert(
                t.controller.to_string(),
                MimoTaskSummary {
                    rmse: t.errors.rmse,
                    rmse_by_output: by_name(outs, &t.errors.rmse_by_output),
                },
            );
        }
        Self {
            fbilc_version: env!("CARGO_PKG_VERSION"),
            experiment: l.name.clone(),
            description: l.description.clone(),
            kind: "mimo",
            settings: MimoSettings {
                model: l.model_description.clone(),
                actual_model: l.actual_description.clone(),
                outputs: outs.clone(),
                inputs: ins.clone(),
                ts: l.ts,
                n: e.reference.len() - 1,
                trials: e.trials,
                backend_setting: l.backend.clone(),
                pid: e.controller.pid_gains().map(|g| gains_by(ins, &g)),
                controller: l.controller_description.clone(),
                q: WeightSummary::of(outs, &e.weights.q),
                r: WeightSummary::of(ins, &e.weights.r),
                s: WeightSummary::of(ins, &e.weights.s),
                actuator: e.limits.as_ref().map(|l| {
                    ins.iter()
                        .enumerate()
                        .map(|(i, n)| (n.clone(), [l.u_min[i], l.u_max[i]]))
                        .collect()
                }),
                actuator_rate_max: e
                    .limits
                    .as_ref()
                    .and_then(|l| l.rate_max.as_ref())
                    .map(|r| by_name(ins, r)),
                constraints: if e.constrained { "exact" } else { "none" },
            },
            nominal: MimoNominal {
                backend: res.backend,
                rmse: res.trials.iter().map(|t| t.rmse).collect(),
                rmse_by_output: by_output,
                error_norm: res.trials.iter().map(|t| t.error_norm).collect(),
                max_abs_u_by_input: ins
                    .iter()
                    .enumerate()
                    .map(|(i, n)| {
                        (
                            n.clone(),
                            res.trials.iter().map(|t| t.max_abs_u[i]).collect(),
                        )
                    })
                    .collect(),
                beta: a.beta,
                beta_below_one: a.beta.map(|b| b < 1.0),
                cond_gd: a.cond_gd,
                notes: a.notes.clone(),
                shift: "common one-sample shift: u_ff(0..N-1) to y(1..N), H_1 = C B nonsingular",
                safeguard: if e.safeguard { "on" } else { "off" },
                best_trial: res.best_trial,
                safeguard_notes: res.safeguard_notes.clone(),
            },
            initial_loop: MimoLoop::new(ins, &a.poles, &a.margins),
            learned_pid: learned_pid(l, &res.literal, &res.constrained),
            learned_feedforward: learned_feedforward(l, &res.feedforward),
            tasks,
            noise: noise.map(|r| MimoNoiseSummary::new(outs, r)),
        }
    }
}

//! Experiment files with several axes (issue 28, docs/mimo.md): a MIMO
//! `[model]` (state space with `b` of `m` columns and `c` of `p` rows, or a
//! transfer-function matrix), `outputs`/`inputs` names, `[pid]` lists (one
//! entry per axis), references per output, per-axis weights.
//!
//! A file is MIMO when its `[model]` says so by shape or names, or its
//! `[pid]` gains are lists ([`is_mimo`]). The sections the MIMO pipeline
//! does not run are refused by name.

use super::model::Domain;
use super::reference::SegmentSpec;
use super::units::Units;
use super::values::{number, numbers};
use anyhow::{anyhow, bail, Context, Result};
use fbilc::experiment::mimo::{MimoBackend, MimoExperiment};
use fbilc::fit::decentralised::AxisLimits;
use fbilc::ilc::mimo::controller::MimoController;
use fbilc::ilc::mimo::{BlockWeight, MimoWeights, Signals};
use fbilc::plant::mimo::MimoSs;
use fbilc::plant::PidGains;
use fbilc::robust::mimo_noise::MimoNoiseStudy;
use serde::Deserialize;

/// The sections a MIMO file may have.
const SECTIONS: [&str; 14] = [
    "actuator",
    "noise",
    "controller",
    "name",
    "description",
    "model",
    "actual_model",
    "pid",
    "reference",
    "weights",
    "learning",
    "tasks",
    "fit",
    "units",
];

/// Rows of a TOML array of arrays (`None` when it is not one).
fn rows_of(v: Option<&toml::Value>) -> Option<&Vec<toml::Value>> {
    match v {
        Some(toml::Value::Array(r)) if r.iter().all(|x| x.is_array()) && !r.is_empty() => Some(r),
        _ => None,
    }
}

/// The number of outputs `[model]` implies, when it has several inputs or
/// outputs by its shape or names (`None`: a SISO model).
fn model_outputs(model: &toml::Table) -> Option<usize> {
    let names = |k: &str| match model.get(k) {
        Some(toml::Value::Array(a)) => a.len(),
        _ => 0,
    };
    let c_rows = rows_of(model.get("c")).map_or(0, Vec::len);
    let b_cols = rows_of(model.get("b")).map_or(0, |r| {
        r.iter()
            .filter_map(|x| x.as_array())
            .map(Vec::len)
            .max()
            .unwrap_or(0)
    });
    // A transfer-function matrix: num is an array of arrays of arrays.
    let tf_rows = rows_of(model.get("num"))
        .filter(|r| {
            r.iter()
                .all(|x| x.as_array().is_some_and(|e| e.iter().all(|y| y.is_array())))
        })
        .map_or(0, Vec::len);
    let tf_cols = rows_of(model.get("num"))
        .and_then(|r| r.first())
        .and_then(|x| x.as_array())
        .filter(|e| e.iter().all(|y| y.is_array()))
        .map_or(0, Vec::len);
    let p = names("outputs").max(c_rows).max(tf_rows);
    let m = names("inputs").max(b_cols).max(tf_cols);
    (p > 1 || m > 1 || tf_rows > 0).then_some(p.max(1))
}

/// Whether a resolved experiment has several axes (module docs).
pub fn is_mimo(table: &toml::Table) -> bool {
    let model = table.get("model").and_then(|m| m.as_table());
    let pid_lists = table
        .get("pid")
        .and_then(|p| p.as_table())
        .is_some_and(|p| {
            ["kp", "ki", "kd"]
                .iter()
                .any(|k| p.get(*k).is_some_and(|v| v.is_array()))
        });
    model.and_then(model_outputs).is_some() || pid_lists
}

/// The output names of a MIMO experiment (`outputs`, default `y0, y1, ..`),
/// or `None` for a SISO one: a MIMO reference file has a column per name.
/// Names that cannot head a column are refused here, before any file is
/// read by them.
pub fn output_names(table: &toml::Table) -> Result<Option<Vec<String>>> {
    let Some(model) = table.get("model").and_then(|m| m.as_table()) else {
        return Ok(None);
    };
    let Some(p) = model_outputs(model) else {
        return Ok(None);
    };
    match names_or_default(model.get("outputs"), p, "y") {
        Ok(n) => {
            check_names("model", "outputs", &n)?;
            Ok(Some(n))
        }
        // A malformed list is the model's to report, with its shape.
        Err(_) => Ok(None),
    }
}

/// Every name nonempty, without commas, quotes or line breaks (each heads a
/// CSV column) and used once.
fn check_names(section: &str, key: &str, names: &[String]) -> Result<()> {
    for (i, name) in names.iter().enumerate() {
        if name.is_empty() || name.contains([',', '"', '\n', '\r']) || names[..i].contains(name) {
            bail!(
                "{section}.{key}[{i}]: `{name}` must be a nonempty name without commas or \
                 quotes, used once"
            );
        }
    }
    Ok(())
}

fn names_or_default(v: Option<&toml::Value>, count: usize, stem: &str) -> Result<Vec<String>> {
    match v {
        None => Ok((0..count).map(|i| format!("{stem}{i}")).collect()),
        Some(toml::Value::Array(a)) => a
            .iter()
            .map(|x| {
                x.as_str()
                    .map(str::to_string)
                    .ok_or_else(|| anyhow!("expected names (strings), found {x}"))
            })
            .collect(),
        Some(other) => bail!("expected a list of names, found {other}"),
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MimoModelSpec {
    /// `continuous` (ZOH at `ts`), `discrete` or `transfer_function`.
    kind: String,
    a: Option<Vec<Vec<f64>>>,
    b: Option<Vec<Vec<f64>>>,
    c: Option<Vec<Vec<f64>>>,
    d: Option<Vec<Vec<f64>>>,
    num: Option<Vec<Vec<Vec<f64>>>>,
    den: Option<Vec<Vec<Vec<f64>>>>,
    #[serde(default)]
    domain: Domain,
    ts: f64,
    outputs: Option<Vec<String>>,
    inputs: Option<Vec<String>>,
}

/// The sampled plant, its description, and its output and input names.
type BuiltModel = (MimoSs, String, Vec<String>, Vec<String>);

impl MimoModelSpec {
    fn build(&self, section: &str) -> Result<BuiltModel> {
        let at = |e: fbilc::Error| anyhow!("{section}: {e}");
        let need = |k: &str, v: &Option<Vec<Vec<f64>>>| -> Result<Vec<Vec<f64>>> {
            v.clone()
                .ok_or_else(|| anyhow!("{section}.{k}: required with kind = \"{}\"", self.kind))
        };
        let ss = |ts: Option<f64>| -> Result<MimoSs> {
            let a = need("a", &self.a)?;
            let b = need("b", &self.b)?;
            let c = need("c", &self.c)?;
            let d = self
                .d
                .clone()
                .unwrap_or_else(|| vec![vec![0.0; b.first().map_or(0, Vec::len)]; c.len()]);
            MimoSs::new(&a, &b, &c, &d, ts).map_err(at)
        };
        let (plant, what) = match self.kind.as_str() {
            "continuous" => (
                ss(None)?.c2d_zoh(self.ts).map_err(at)?,
                format!("continuous state space, ZOH at Ts = {} s", self.ts),
            ),
            "discrete" => (
                ss(Some(self.ts))?,
                format!("discrete state space, Ts = {} s", self.ts),
            ),
            "transfer_function" => {
                let (Some(num), Some(den)) = (&self.num, &self.den) else {
                    bail!("{section}: num and den are required with kind = \"transfer_function\"");
                };
                for k in ["a", "b", "c", "d"] {
                    let given = match k {
                        "a" => self.a.is_some(),
                        "b" => self.b.is_some(),
                        "c" => self.c.is_some(),
                        _ => self.d.is_some(),
                    };
                    if given {
                        bail!("{section}.{k}: not used with kind = \"transfer_function\"");
                    }
                }
                match self.domain {
                    Domain::Continuous => (
                        MimoSs::from_tf_matrix(num, den, None)
                            .and_then(|p| p.c2d_zoh(self.ts))
                            .map_err(at)?,
                        format!(
                            "transfer-function matrix (continuous), ZOH at Ts = {} s",
                            self.ts
                        ),
                    ),
                    Domain::Discrete => (
                        MimoSs::from_tf_matrix(num, den, Some(self.ts)).map_err(at)?,
                        format!("transfer-function matrix (discrete), Ts = {} s", self.ts),
                    ),
                }
            }
            other => bail!(
                "{section}.kind: `{other}` is not a MIMO model; expected continuous, discrete or \
                 transfer_function"
            ),
        };
        let (m, p) = (plant.inputs(), plant.outputs());
        let names =
            |v: &Option<Vec<String>>, count: usize, stem: &str, key: &str| -> Result<Vec<String>> {
                let n = v
                    .clone()
                    .unwrap_or_else(|| (0..count).map(|i| format!("{stem}{i}")).collect());
                if n.len() != count {
                    bail!(
                        "{section}.{key}: {} names for the plant's {count} {key}",
                        n.len()
                    );
                }
                check_names(section, key, &n)?;
                Ok(n)
            };
        let outputs = names(&self.outputs, p, "y", "outputs")?;
        let inputs = names(&self.inputs, m, "u", "inputs")?;
        Ok((
            plant.clone(),
            format!("{what}, {m} inputs, {p} outputs, order {}", plant.order()),
            outputs,
            inputs,
        ))
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MimoPidSpec {
    kp: toml::Value,
    ki: toml::Value,
    kd: toml::Value,
}

/// A number (every axis) or one value per axis.
fn per_axis(key: &str, v: &toml::Value, count: usize) -> Result<Vec<f64>> {
    if let Some(x) = number(v) {
        return Ok(vec![x; count]);
    }
    let toml::Value::Array(items) = v else {
        bail!("{key}: expected a number or one number per axis, found {v}");
    };
    let values = numbers(key, items)?;
    if values.len() != count {
        bail!("{key}: {} values for {count} axes", values.len());
    }
    Ok(values)
}

/// A weight of (3.1) on `count` channels over `horizon` lifted samples: a
/// number (every channel), one number per channel, one `count x count`
/// matrix (every sample), `horizon` rows of one value per channel (a
/// diagonal per sample), or `horizon` matrices (one per lifted sample:
/// `y(t + 1)` for `q`, `u(t)` for `r` and `s`, `t = 0..N-1`).
fn block_weight(
    key: &'static str,
    v: &toml::Value,
    count: usize,
    horizon: usize,
) -> Result<BlockWeight> {
    let depth = |x: &toml::Value| match x {
        toml::Value::Array(a) => match a.first() {
            Some(toml::Value::Array(b)) => match b.first() {
                Some(toml::Value::Array(_)) => 3,
                _ => 2,
            },
            _ => 1,
        },
        _ => 0,
    };
    let rows = |field: &str, x: &toml::Value| -> Result<Vec<Vec<f64>>> {
        let toml::Value::Array(rows) = x else {
            bail!("{field}: expected a matrix (an array of rows), found {x}");
        };
        rows.iter()
            .enumerate()
            .map(|(i, r)| match r {
                toml::Value::Array(r) => numbers(&format!("{field}[{i}]"), r),
                other => bail!("{field}[{i}]: expected a row (an array of numbers), found {other}"),
            })
            .collect()
    };
    let w = match (depth(v), v) {
        (0 | 1, _) => BlockWeight::per_channel(&per_axis(key, v, count)?),
        (2, _) => {
            let rows = rows(key, v)?;
            // N rows of one value per channel: a diagonal per sample.
            if rows.len() == horizon && horizon != count {
                BlockWeight::per_sample_diagonal(key, &rows)?
            } else {
                BlockWeight::matrix(key, &rows)?
            }
        }
        (_, toml::Value::Array(items)) => {
            let blocks = items
                .iter()
                .enumerate()
                .map(|(t, b)| rows(&format!("{key}[{t}]"), b))
                .collect::<Result<Vec<_>>>()?;
            BlockWeight::per_sample(key, &blocks)?
        }
        _ => unreachable!("depth 3 is an array"),
    };
    w.validate(key, count, horizon)?;
    Ok(w)
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct MimoWeightsSpec {
    q: Option<toml::Value>,
    r: Option<toml::Value>,
    s: Option<toml::Value>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MimoLearningSpec {
    trials: usize,
    /// `exact` (default with `[actuator]`) or `none`.
    constraints: Option<String>,
    /// `on` (default) or `off`: never build on a trial worse than the best.
    safeguard: Option<String>,
    #[serde(default)]
    backend: Option<String>,
    memory_budget_mib: Option<u64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MimoActuatorSpec {
    u_min: toml::Value,
    u_max: toml::Value,
    /// Per second, a number (every input) or one per input.
    rate_max: Option<toml::Value>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct MimoFitSpec {
    max_pole_radius: Option<f64>,
    min_gain_margin: Option<f64>,
    min_phase_margin_deg: Option<f64>,
}

/// A SISO trajectory for one output (`[reference.x1]`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct OutputTrajectory {
    segments: Option<Vec<SegmentSpec>>,
    values: Option<Vec<f64>>,
}

/// A reference per output from `values = [[..], ..]` (one array per output,
/// what a file with a column per output is read into) or `[KEY.NAME]`
/// tables, one per output, each with `segments` (then `duration` in
/// `[KEY]`) or `values`.
fn trajectories(key: &str, t: &toml::Table, outputs: &[String], ts: f64) -> Result<Signals> {
    let allowed = ["values", "sample_time", "duration", "name"];
    for k in t.keys() {
        if !allowed.contains(&k.as_str()) && !outputs.contains(k) {
            bail!(
                "{key}.{k}: unknown key; expected values (one array per output), duration, \
                 sample_time, or a table per output ({})",
                outputs.join(", ")
            );
        }
    }
    let spacing = t.get("sample_time").and_then(number).unwrap_or(ts);
    if (spacing - ts).abs() > 1e-9 * ts {
        bail!("{key}.sample_time: {spacing} s, but the model samples at {ts} s (a MIMO reference is not resampled)");
    }
    let per_output: Vec<Vec<f64>> = if let Some(v) = t.get("values") {
        if let Some(o) = outputs.iter().find(|o| t.contains_key(*o)) {
            bail!("{key}: has both values and [{key}.{o}]; give one");
        }
        let rows = rows_of(Some(v)).ok_or_else(|| {
            anyhow!(
                "{key}.values: expected one array per output ({})",
                outputs.join(", ")
            )
        })?;
        if rows.len() != outputs.len() {
            bail!(
                "{key}.values: {} arrays for the {} outputs ({})",
                rows.len(),
                outputs.len(),
                outputs.join(", ")
            );
        }
        rows.iter()
            .enumerate()
            .map(|(i, r)| {
                numbers(
                    &format!("{key}.values[{i}]"),
                    r.as_array().map_or(&[][..], Vec::as_slice),
                )
            })
            .collect::<Result<_>>()?
    } else {
        outputs
            .iter()
            .map(|o| {
                let k = format!("{key}.{o}");
                let sub = t.get(o).ok_or_else(|| {
                    anyhow!("{key}: no reference for output `{o}`: give values (one array per output) or [{k}]")
                })?;
                let spec: OutputTrajectory = sub.clone().try_into().with_context(|| k.clone())?;
                let sample_time = spec.values.as_ref().map(|_| spacing);
                let traj = super::reference::TrajectorySpec {
                    duration: t.get("duration").and_then(number),
                    segments: spec.segments,
                    file: None,
                    values: spec.values,
                    sample_time,
                }
                .build(ts)
                .with_context(|| k.clone())?;
                traj.sample(ts).map_err(|e| anyhow!("{k}: {e}"))
            })
            .collect::<Result<_>>()?
    };
    let len = per_output[0].len();
    if let Some(i) = per_output.iter().position(|v| v.len() != len) {
        bail!(
            "{key}: output `{}` has {} samples, `{}` has {len}: every output needs one value per sample",
            outputs[i],
            per_output[i].len(),
            outputs[0]
        );
    }
    if len < 2 {
        bail!("{key}: a reference needs at least 2 samples (t = 0..N)");
    }
    Ok((0..len)
        .map(|t| per_output.iter().map(|v| v[t]).collect())
        .collect())
}

/// `[actuator]` per input and whether learning keeps it.
fn limits(
    v: Option<toml::Value>,
    constraints: Option<&str>,
    m: usize,
    ts: f64,
) -> Result<(Option<fbilc::ilc::mimo::constrained::InputLimits>, bool)> {
    let limits = match v {
        Some(v) => {
            let a: MimoActuatorSpec = v.try_into().context("[actuator]")?;
            let limits = fbilc::ilc::mimo::constrained::InputLimits {
                u_min: per_axis("actuator.u_min", &a.u_min, m)?,
                u_max: per_axis("actuator.u_max", &a.u_max, m)?,
                rate_max: a
                    .rate_max
                    .as_ref()
                    .map(|r| per_axis("actuator.rate_max", r, m))
                    .transpose()?,
            };
            limits
                .check_start(m, ts)
                .map_err(|e| anyhow!("[actuator]: {e}"))?;
            Some(limits)
        }
        None => None,
    };
    let constrained = match constraints {
        None | Some("exact") if limits.is_some() => true,
        None | Some("none") => false,
        Some("exact") => bail!("learning.constraints: \"exact\" keeps the [actuator] limits, and there is no [actuator]"),
        Some(other) => bail!("learning.constraints: `{other}`; expected exact or none"),
    };
    Ok((limits, constrained))
}

/// `[actual_model]`: the plant the trials run on, the model's shape.
fn actual_model(
    v: Option<&toml::Value>,
    plant: &MimoSs,
    ts: f64,
    names: (&[String], &[String]),
) -> Result<Option<(MimoSs, String)>> {
    Ok(match v.cloned() {
        Some(v) => {
            let spec: MimoModelSpec = v.try_into().context("[actual_model]")?;
            let (a, d, outputs, inputs) = spec.build("actual_model")?;
            // The same channels in the same order: names given here that
            // differ would read as a rewiring the run does not do.
            for (key, given, mine, model) in [
                ("outputs", &spec.outputs, outputs, names.0),
                ("inputs", &spec.inputs, inputs, names.1),
            ] {
                if given.is_some() && mine != model {
                    bail!(
                        "actual_model.{key}: {} must be the model's {key} {} in the same order \
                         (or be left out)",
                        mine.join(", "),
                        model.join(", ")
                    );
                }
            }
            if (a.inputs(), a.outputs()) != (plant.inputs(), plant.outputs()) || spec.ts != ts {
                bail!(
                    "[actual_model]: must have the model's {} inputs, {} outputs and Ts = {ts} s",
                    plant.inputs(),
                    plant.outputs()
                );
            }
            Some((a, d))
        }
        None => None,
    })
}

/// `[[tasks]]`: a name and a reference per output each.
fn tasks(v: Option<&toml::Value>, outputs: &[String], ts: f64) -> Result<Vec<(String, Signals)>> {
    let mut tasks = Vec::new();
    if let Some(v) = v {
        let toml::Value::Array(items) = v else {
            bail!("[[tasks]]: expected an array of tables");
        };
        for (i, item) in items.iter().enumerate() {
            let key = format!("tasks[{i}]");
            let t = item
                .as_table()
                .ok_or_else(|| anyhow!("{key}: expected a table"))?;
            let name = t
                .get("name")
                .and_then(|v| v.as_str())
                .ok_or_else(|| anyhow!("{key}.name: required"))?
                .to_string();
            if name == "reference" || tasks.iter().any(|(n, _): &(String, Signals)| *n == name) {
                bail!(
                    "{key}.name: `{name}` is used twice (or is the learned task's name, reference)"
                );
            }
            tasks.push((name, trajectories(&key, t, outputs, ts)?));
        }
    }
    Ok(tasks)
}

/// A loaded MIMO experiment: the library's settings and what the faces show.
#[derive(Debug, Clone)]
pub struct MimoLoaded {
    pub origin: String,
    pub name: String,
    pub description: String,
    pub model_description: String,
    /// What `[pid]` or `[controller]` gave, inputs by name.
    pub controller_description: String,
    pub actual_description: Option<String>,
    pub outputs: Vec<String>,
    pub inputs: Vec<String>,
    pub units: Units,
    pub ts: f64,
    pub task_names: Vec<String>,
    pub experiment: MimoExperiment,
    /// `[learning] backend` as written (`auto` by default).
    pub backend: String,
    /// The resolved experiment (`extends` applied, reference files
    /// inlined), as TOML: what the rig's state keeps.
    pub resolved: String,
    /// `[noise]`: the learning run repeated under sensor noise, after the
    /// nominal run ([`fbilc::robust::mimo_noise`]).
    pub noise: Option<MimoNoiseStudy>,
}

/// `[fit]`: what the constrained learned PIDs keep (defaults: [`AxisLimits`]'s).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MimoNoiseSpec {
    std: toml::Value,
    seed: u64,
    #[serde(default = "super::studies::default_runs")]
    runs: usize,
}

/// `[noise]`: `std` (a number or one per output), `seed`, `runs` (default
/// [`super::studies::DEFAULT_RUNS`]), the study of
/// [`fbilc::robust::mimo_noise`].
fn noise(v: Option<toml::Value>, p: usize) -> Result<Option<MimoNoiseStudy>> {
    let Some(v) = v else { return Ok(None) };
    let spec: MimoNoiseSpec = v.try_into().context("[noise]")?;
    let study = MimoNoiseStudy {
        std: per_axis("noise.std", &spec.std, p)?,
        seed: spec.seed,
        runs: spec.runs,
    };
    study.check(p).map_err(|e| anyhow!("[noise]: {e}"))?;
    Ok(Some(study))
}

fn fit_limits(v: Option<toml::Value>) -> Result<AxisLimits> {
    let fit: MimoFitSpec = match v {
        Some(v) => v.try_into().context("[fit]")?,
        None => MimoFitSpec::default(),
    };
    let d = AxisLimits::default();
    Ok(AxisLimits {
        max_pole_radius: fit.max_pole_radius.unwrap_or(d.max_pole_radius),
        min_gain_margin: fit.min_gain_margin.unwrap_or(d.min_gain_margin),
        min_phase_margin_deg: fit.min_phase_margin_deg.unwrap_or(d.min_phase_margin_deg),
    })
}

/// `[pid]` (one PID per axis) or `[controller]` (docs/mimo.md), and a line
/// describing it with the inputs by name.
fn feedback(
    pid: Option<toml::Value>,
    controller: Option<toml::Value>,
    outputs: &[String],
    inputs: &[String],
    ts: f64,
) -> Result<(MimoController, String)> {
    let m = inputs.len();
    Ok(match (pid, controller) {
        (Some(_), Some(_)) => bail!("[pid] and [controller]: give one of them"),
        (None, Some(c)) => super::mimo_controller::build(&c, outputs, inputs, ts)?,
        (pid, None) => {
            let pid: MimoPidSpec = pid
                .ok_or_else(|| {
                    anyhow!("[pid]: required (one kp, ki, kd per axis), or [controller]")
                })?
                .try_into()
                .context("[pid]")?;
            let (kp, ki, kd) = (
                per_axis("pid.kp", &pid.kp, m)?,
                per_axis("pid.ki", &pid.ki, m)?,
                per_axis("pid.kd", &pid.kd, m)?,
            );
            let pids: Vec<PidGains> = (0..m).map(|i| PidGains::new(kp[i], ki[i], kd[i])).collect();
            let described: Vec<String> = inputs
                .iter()
                .zip(&pids)
                .map(|(n, g)| format!("{n}: {}", fbilc::plant::Controller::Pid(*g).describe()))
                .collect();
            (MimoController::pids(&pids), described.join("; "))
        }
    })
}

/// Builds a MIMO experiment from its resolved table.
pub fn build(table: &toml::Table, origin: &str, default_name: &str) -> Result<MimoLoaded> {
    for k in table.keys() {
        if !SECTIONS.contains(&k.as_str()) {
            bail!(
                "[{k}]: not available with several axes yet; a MIMO experiment has {} \
                 (docs/mimo.md)",
                SECTIONS.join(", ")
            );
        }
    }
    let get = |k: &str| table.get(k).cloned();
    let text = |k: &str| table.get(k).and_then(|v| v.as_str()).map(str::to_string);
    let model: MimoModelSpec = get("model")
        .ok_or_else(|| anyhow!("[model]: required"))?
        .try_into()
        .context("[model]")?;
    let (plant, model_description, outputs, inputs) = model.build("model")?;
    let ts = model.ts;
    let actual = actual_model(table.get("actual_model"), &plant, ts, (&outputs, &inputs))?;
    let (m, p) = (plant.inputs(), plant.outputs());
    if m != p {
        bail!(
            "[model]: a loop with several axes needs as many inputs as outputs (one controller per \
             pair i -> i, and a lifted model NOILC can invert); the model has {m} inputs and {p} \
             outputs"
        );
    }
    let (controller, controller_description) =
        feedback(get("pid"), get("controller"), &outputs, &inputs, ts)?;
    let reference = match get("reference") {
        Some(toml::Value::Table(t)) => trajectories("reference", &t, &outputs, ts)?,
        _ => bail!("[reference]: required"),
    };
    let weights: MimoWeightsSpec = match get("weights") {
        Some(v) => v.try_into().context("[weights]")?,
        None => MimoWeightsSpec::default(),
    };
    let horizon = reference.len() - 1;
    let w = |key: &'static str, v: &Option<toml::Value>, count: usize, default: f64| match v {
        Some(v) => block_weight(key, v, count, horizon),
        None => Ok(BlockWeight::per_channel(&vec![default; count])),
    };
    // The paper's defaults (Q = I, R = 0.1 I, S = 0): docs/mimo.md.
    let weights = MimoWeights {
        q: w("weights.q", &weights.q, p, 1.0)?,
        r: w("weights.r", &weights.r, m, 0.1)?,
        s: w("weights.s", &weights.s, m, 0.0)?,
    };
    let learning: MimoLearningSpec = get("learning")
        .ok_or_else(|| anyhow!("[learning]: required (trials)"))?
        .try_into()
        .context("[learning]")?;
    let backend_name = learning.backend.clone().unwrap_or_else(|| "auto".into());
    let backend = match backend_name.as_str() {
        "auto" => MimoBackend::Auto,
        "dense" => MimoBackend::Dense,
        "riccati" => MimoBackend::Riccati,
        other => bail!("learning.backend: `{other}`; expected auto, dense or riccati"),
    };
    let budget = match learning.memory_budget_mib {
        Some(mib) => mib << 20,
        None => super::learning::physical_memory() / 2,
    };
    let fit_limits = fit_limits(get("fit"))?;
    let tasks = tasks(table.get("tasks"), &outputs, ts)?;
    let units: Units = match get("units") {
        Some(v) => v.try_into().context("[units]")?,
        None => Units::default(),
    };
    let (limits, constrained) = limits(get("actuator"), learning.constraints.as_deref(), m, ts)?;
    let safeguard = match learning.safeguard.as_deref() {
        None | Some("on") => true,
        Some("off") => false,
        Some(other) => bail!("learning.safeguard: `{other}`; expected on or off"),
    };
    let experiment = MimoExperiment {
        limits,
        constrained,
        safeguard,
        model: plant,
        actual: actual.as_ref().map(|a| a.0.clone()),
        controller,
        reference,
        trials: learning.trials,
        backend,
        weights,
        fit_limits,
        tasks,
        max_dense_entries: (budget / 8) as usize,
    };
    Ok(MimoLoaded {
        origin: origin.to_string(),
        name: text("name").unwrap_or_else(|| default_name.to_string()),
        description: text("description").unwrap_or_default(),
        model_description,
        controller_description,
        actual_description: actual.map(|a| a.1),
        outputs,
        inputs,
        units,
        ts,
        task_names: experiment.tasks.iter().map(|t| t.0.clone()).collect(),
        experiment,
        backend: backend_name,
        resolved: String::new(),
        noise: noise(get("noise"), p)?,
    })
}

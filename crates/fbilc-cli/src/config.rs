//! Experiment files (TOML) and their translation into the library's types.
//!
//! Every table rejects unknown keys, naming the key; every value is checked
//! once here or by the library, and errors name the file and the field.

use anyhow::{anyhow, bail, Context, Result};
use fbilc::constrained::{FitConstraints, FitOptions};
use fbilc::experiment::{Experiment, FitSettings, Task};
use fbilc::model::{dc_motor, ContinuousSs, DiscreteSs};
use fbilc::noilc::NoilcWeights;
use fbilc::pid::PidGains;
use fbilc::reference::{Shape, Trajectory};
use fbilc::robust;
use fbilc::weights::Weight;
use serde::Deserialize;
use std::path::Path;

/// The built-in Section 5.2 experiment, exactly as shipped in `configs/`.
pub const PAPER_NOMINAL: &str = include_str!("../../../configs/paper-nominal.toml");
/// The shipped robustness configs; `reproduce` takes each one's study section.
pub const PAPER_NOISE: &str = include_str!("../../../configs/paper-noise.toml");
pub const PAPER_STEP: &str = include_str!("../../../configs/paper-step.toml");
pub const PAPER_UNCERTAINTY: &str = include_str!("../../../configs/paper-uncertainty.toml");
pub const PAPER_COMPARISON: &str = include_str!("../../../configs/paper-comparison.toml");

/// A whole experiment file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentFile {
    /// Name shown in reports; defaults to the file stem.
    pub name: Option<String>,
    /// One-line description shown in reports.
    pub description: Option<String>,
    pub model: ModelSpec,
    /// The plant that is actually run, when it differs from `model`.
    pub actual_model: Option<ModelSpec>,
    pub pid: PidSpec,
    pub reference: TrajectorySpec,
    pub weights: WeightsSpec,
    pub learning: LearningSpec,
    #[serde(default)]
    pub tasks: Vec<TaskSpec>,
    /// Measurement-noise study (Fig. 7).
    pub noise: Option<NoiseSpec>,
    /// Step-disturbance study (Fig. 8).
    pub step_disturbance: Option<StepSpec>,
    /// Model-uncertainty study (Fig. 9).
    pub uncertainty: Option<UncertaintySpec>,
    /// How the learned PID is fitted.
    pub fit: Option<FitSpec>,
    /// The Section 5.3 baselines.
    pub comparison: Option<ComparisonSpec>,
}

#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct IftSpec {
    pub iterations: usize,
    pub gamma: f64,
    #[serde(default)]
    pub lambda: f64,
}

#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct PidIlcSpec {
    pub q: f64,
    pub r: f64,
    pub r_theta: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct ComparisonSpec {
    pub ift: IftSpec,
    pub dl_ift: IftSpec,
    pub pid_ilc: PidIlcSpec,
}

impl ComparisonSpec {
    pub fn build(&self) -> Result<fbilc::experiment::ComparisonSettings> {
        let ift = |name: &str, s: &IftSpec| -> Result<fbilc::baselines::IftSettings> {
            if !(s.gamma.is_finite() && s.gamma > 0.0) {
                bail!(
                    "comparison.{name}.gamma: must be finite and > 0, got {}",
                    s.gamma
                );
            }
            if !(s.lambda.is_finite() && s.lambda >= 0.0) {
                bail!(
                    "comparison.{name}.lambda: must be finite and >= 0, got {}",
                    s.lambda
                );
            }
            Ok(fbilc::baselines::IftSettings {
                iterations: s.iterations,
                gamma: s.gamma,
                lambda: s.lambda,
            })
        };
        let p = &self.pid_ilc;
        if !(p.q.is_finite() && p.q > 0.0) {
            bail!("comparison.pid_ilc.q: must be finite and > 0, got {}", p.q);
        }
        if !(p.r.is_finite() && p.r >= 0.0) {
            bail!("comparison.pid_ilc.r: must be finite and >= 0, got {}", p.r);
        }
        if let Some(rt) = p.r_theta {
            if rt.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
                bail!("comparison.pid_ilc.r_theta: entries must be finite and >= 0");
            }
        }
        Ok(fbilc::experiment::ComparisonSettings {
            ift: ift("ift", &self.ift)?,
            dl_ift: ift("dl_ift", &self.dl_ift)?,
            pid_ilc: fbilc::baselines::PidIlcSettings {
                q: p.q,
                r: p.r,
                r_theta: p.r_theta,
                trials: 0,
            },
        })
    }
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum FitMethod {
    Literal,
    Constrained,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct FitSpec {
    pub method: FitMethod,
    pub rho_max: Option<f64>,
    pub gain_margin_min: Option<f64>,
    pub phase_margin_min_deg: Option<f64>,
    pub ridge: Option<f64>,
    pub sample_weights: Option<Vec<f64>>,
    /// Further constraint sets to compare with the main one.
    #[serde(default)]
    pub compare: Vec<ConstraintSpec>,
    #[serde(default)]
    pub model_based_reference: bool,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    pub rho_max: f64,
    pub gain_margin_min: Option<f64>,
    pub phase_margin_min_deg: Option<f64>,
}

fn check_constraints(field: &str, c: &FitConstraints) -> Result<()> {
    if !(c.rho_max.is_finite() && c.rho_max > 0.0 && c.rho_max < 1.0) {
        bail!("{field}.rho_max: must lie in (0, 1), got {}", c.rho_max);
    }
    if let Some(g) = c.gain_margin_min {
        if !(g.is_finite() && g > 1.0) {
            bail!("{field}.gain_margin_min: must be finite and > 1, got {g}");
        }
    }
    if let Some(p) = c.phase_margin_min_deg {
        if !(p.is_finite() && p > 0.0 && p < 180.0) {
            bail!("{field}.phase_margin_min_deg: must lie in (0, 180), got {p}");
        }
    }
    Ok(())
}

impl FitSpec {
    pub fn build(&self) -> Result<FitSettings> {
        if self.method == FitMethod::Literal {
            let extra = [
                ("rho_max", self.rho_max.is_some()),
                ("gain_margin_min", self.gain_margin_min.is_some()),
                ("phase_margin_min_deg", self.phase_margin_min_deg.is_some()),
                ("ridge", self.ridge.is_some()),
                ("sample_weights", self.sample_weights.is_some()),
                ("compare", !self.compare.is_empty()),
                ("model_based_reference", self.model_based_reference),
            ];
            if let Some((k, _)) = extra.iter().find(|(_, set)| *set) {
                bail!("fit.{k} is only used with method = \"constrained\"");
            }
            return Ok(FitSettings::default());
        }
        let constraints = FitConstraints {
            rho_max: self.rho_max.unwrap_or(FitConstraints::default().rho_max),
            gain_margin_min: self.gain_margin_min,
            phase_margin_min_deg: self.phase_margin_min_deg,
        };
        check_constraints("fit", &constraints)?;
        let compare = self
            .compare
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let c = FitConstraints {
                    rho_max: c.rho_max,
                    gain_margin_min: c.gain_margin_min,
                    phase_margin_min_deg: c.phase_margin_min_deg,
                };
                check_constraints(&format!("fit.compare[{i}]"), &c).map(|_| c)
            })
            .collect::<Result<Vec<_>>>()?;
        let ridge = self.ridge.unwrap_or(0.0);
        if !(ridge.is_finite() && ridge >= 0.0) {
            bail!("fit.ridge: must be finite and >= 0, got {ridge}");
        }
        Ok(FitSettings {
            constrained: Some(constraints),
            options: FitOptions {
                ridge,
                sample_weights: self.sample_weights.clone(),
            },
            compare,
            model_based_reference: self.model_based_reference,
        })
    }
}

/// Monte Carlo runs when a study does not say.
pub const DEFAULT_RUNS: usize = 100;

fn default_runs() -> usize {
    DEFAULT_RUNS
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Standard deviation of Gaussian output noise.
    pub std: f64,
    /// Seed of the generator (ChaCha8).
    pub seed: u64,
    #[serde(default = "default_runs")]
    pub runs: usize,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum LocationSpec {
    Output,
    Input,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct StepSpec {
    pub trial: usize,
    pub start_time: f64,
    pub amplitude: f64,
    pub location: LocationSpec,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StructureSpec {
    Diagonal,
    Causal,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct UncertaintySpec {
    pub lambda_norm: f64,
    pub w_norm: f64,
    pub structure: StructureSpec,
    pub seed: u64,
    pub r_values: Vec<f64>,
    #[serde(default = "default_runs")]
    pub runs: usize,
}

/// The robustness studies of an experiment, in the library's types.
#[derive(Debug, Clone, Default)]
pub struct Studies {
    pub noise: Option<robust::NoiseStudy>,
    pub step: Option<robust::StepStudy>,
    pub uncertainty: Option<robust::UncertaintyStudy>,
}

impl Studies {
    fn from_specs(
        noise: Option<&NoiseSpec>,
        step: Option<&StepSpec>,
        unc: Option<&UncertaintySpec>,
    ) -> Result<Self> {
        let noise = noise.map(|n| robust::NoiseStudy {
            std: n.std,
            seed: n.seed,
            runs: n.runs,
        });
        if let Some(n) = &noise {
            if !(n.std.is_finite() && n.std >= 0.0) {
                bail!("noise.std: must be finite and >= 0, got {}", n.std);
            }
            if n.runs == 0 {
                bail!("noise.runs: must be at least 1");
            }
        }
        let step = step.map(|s| robust::StepStudy {
            trial: s.trial,
            start_time: s.start_time,
            amplitude: s.amplitude,
            location: match s.location {
                LocationSpec::Output => robust::DisturbanceLocation::Output,
                LocationSpec::Input => robust::DisturbanceLocation::Input,
            },
        });
        let uncertainty = match unc {
            None => None,
            Some(u) => {
                if !(u.lambda_norm.is_finite() && (0.0..=1.0).contains(&u.lambda_norm)) {
                    bail!("uncertainty.lambda_norm: must lie in [0, 1] (||Lambda|| <= 1, Section 4.3), got {}", u.lambda_norm);
                }
                if !(u.w_norm.is_finite() && u.w_norm >= 0.0) {
                    bail!(
                        "uncertainty.w_norm: must be finite and >= 0, got {}",
                        u.w_norm
                    );
                }
                if u.r_values.is_empty() || u.r_values.iter().any(|r| !(r.is_finite() && *r >= 0.0))
                {
                    bail!("uncertainty.r_values: give one or more finite values >= 0");
                }
                if u.runs == 0 {
                    bail!("uncertainty.runs: must be at least 1");
                }
                Some(robust::UncertaintyStudy {
                    lambda_norm: u.lambda_norm,
                    w_norm: u.w_norm,
                    structure: match u.structure {
                        StructureSpec::Diagonal => robust::UncertaintyStructure::Diagonal,
                        StructureSpec::Causal => robust::UncertaintyStructure::Causal,
                    },
                    seed: u.seed,
                    r_values: u.r_values.clone(),
                    runs: u.runs,
                })
            }
        };
        Ok(Self {
            noise,
            step,
            uncertainty,
        })
    }
}

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ModelSpec {
    /// `name = "dc_motor_printed_5_3" | "dc_motor_table1_zoh"`.
    Builtin { name: String },
    /// Discrete matrices and their sample time.
    Discrete {
        a: Vec<Vec<f64>>,
        b: Vec<f64>,
        c: Vec<f64>,
        #[serde(default)]
        d: f64,
        ts: f64,
    },
    /// Continuous matrices, discretised by ZOH at `ts`.
    Continuous {
        a: Vec<Vec<f64>>,
        b: Vec<f64>,
        c: Vec<f64>,
        #[serde(default)]
        d: f64,
        ts: f64,
    },
}

/// Names of the built-in models.
pub const BUILTIN_MODELS: [&str; 2] = ["dc_motor_printed_5_3", "dc_motor_table1_zoh"];

impl ModelSpec {
    pub fn build(&self) -> Result<(DiscreteSs, String)> {
        Ok(match self {
            ModelSpec::Builtin { name } => match name.as_str() {
                "dc_motor_printed_5_3" => (
                    dc_motor::printed_5_3(),
                    "DC motor, discrete matrices as printed in (5.3)".into(),
                ),
                "dc_motor_table1_zoh" => (
                    dc_motor::table1_zoh(dc_motor::PAPER_TS)?,
                    "DC motor (5.1) with Table 1 values, ZOH at Ts = 0.01 s".into(),
                ),
                other => bail!(
                    "unknown built-in model `{other}`; expected one of {}",
                    BUILTIN_MODELS.join(", ")
                ),
            },
            ModelSpec::Discrete { a, b, c, d, ts } => (
                DiscreteSs::new(a, b.clone(), c.clone(), *d, *ts)?,
                format!("user discrete model, order {}, Ts = {ts} s", b.len()),
            ),
            ModelSpec::Continuous { a, b, c, d, ts } => (
                ContinuousSs::new(a, b.clone(), c.clone(), *d)?.c2d_zoh(*ts)?,
                format!(
                    "user continuous model, order {}, ZOH at Ts = {ts} s",
                    b.len()
                ),
            ),
        })
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidSpec {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectorySpec {
    /// Seconds; `duration / Ts` must be a whole number.
    pub duration: f64,
    pub segments: Vec<SegmentSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentSpec {
    /// Start time in seconds (the first segment starts at 0).
    pub start: f64,
    pub shape: ShapeSpec,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapeSpec {
    Parabola { amplitude: f64, period: f64 },
    AbsSine { amplitude: f64, omega: f64 },
    PaperYr2,
    PiecewiseLinear { points: Vec<[f64; 2]> },
    Constant { value: f64 },
}

impl TrajectorySpec {
    pub fn build(&self) -> Result<Trajectory> {
        build_trajectory(self.duration, &self.segments)
    }
}

fn build_trajectory(duration: f64, segments: &[SegmentSpec]) -> Result<Trajectory> {
    let segments = segments
        .iter()
        .map(|s| {
            let shape = match &s.shape {
                ShapeSpec::Parabola { amplitude, period } => Shape::Parabola {
                    amplitude: *amplitude,
                    period: *period,
                },
                ShapeSpec::AbsSine { amplitude, omega } => Shape::AbsSine {
                    amplitude: *amplitude,
                    omega: *omega,
                },
                ShapeSpec::PaperYr2 => Shape::PaperYr2,
                ShapeSpec::PiecewiseLinear { points } => {
                    Shape::PiecewiseLinear(points.iter().map(|p| (p[0], p[1])).collect())
                }
                ShapeSpec::Constant { value } => Shape::Constant(*value),
            };
            (s.start, shape)
        })
        .collect();
    Ok(Trajectory::new(duration, segments)?)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightsSpec {
    /// A number (`w I`), an array (per-sample diagonal) or an array of arrays (dense).
    pub q: toml::Value,
    pub r: toml::Value,
    pub s: toml::Value,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearningSpec {
    /// `kappa`: learning trials after trial 0.
    pub trials: usize,
    /// Initial feedforward: a number (constant) or an array of N values; default 0.
    pub u0: Option<toml::Value>,
    /// `dense`, `riccati` or `auto` (default).
    #[serde(default)]
    pub backend: BackendSpec,
    /// Refuse the dense backend above this many MiB (default: half the physical memory).
    pub dense_memory_budget_mib: Option<u64>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum BackendSpec {
    Dense,
    Riccati,
    #[default]
    Auto,
}

/// Half of `MemTotal` from /proc/meminfo, or 8 GiB where that cannot be read.
pub fn default_dense_budget() -> u64 {
    let total_kib = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        t.lines()
            .find(|l| l.starts_with("MemTotal:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
    });
    total_kib.map_or(8 << 30, |k| k * 1024 / 2)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    pub name: String,
    pub duration: f64,
    pub segments: Vec<SegmentSpec>,
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn numbers(field: &str, v: &[toml::Value]) -> Result<Vec<f64>> {
    v.iter()
        .enumerate()
        .map(|(i, x)| {
            number(x).ok_or_else(|| anyhow!("{field}[{i}]: expected a number, found {x}"))
        })
        .collect()
}

/// A weight from a number, an array or an array of arrays.
pub fn weight(field: &str, v: &toml::Value) -> Result<Weight> {
    if let Some(w) = number(v) {
        return Ok(Weight::Scalar(w));
    }
    let toml::Value::Array(items) = v else {
        bail!("{field}: expected a number (w I), an array (diagonal) or an array of arrays (dense matrix), found {v}");
    };
    if items.iter().all(|x| matches!(x, toml::Value::Array(_))) && !items.is_empty() {
        let rows = items
            .iter()
            .enumerate()
            .map(|(i, row)| match row {
                toml::Value::Array(r) => numbers(&format!("{field}[{i}]"), r),
                _ => unreachable!(),
            })
            .collect::<Result<Vec<_>>>()?;
        return Weight::dense_from_rows(&rows).with_context(|| field.to_string());
    }
    Ok(Weight::Diagonal(numbers(field, items)?))
}

/// Everything the CLI needs besides the library's [`Experiment`].
pub struct Loaded {
    /// Where the experiment came from (a path, or the built-in config's name).
    pub origin: String,
    pub name: String,
    pub description: String,
    pub model_description: String,
    pub actual_description: Option<String>,
    pub experiment: Experiment,
    pub studies: Studies,
}

impl ExperimentFile {
    pub fn parse(text: &str, origin: &str) -> Result<Self> {
        toml::from_str(text).with_context(|| format!("{origin}: invalid experiment file"))
    }

    pub fn load(path: &Path) -> Result<Loaded> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read experiment file {}", path.display()))?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "experiment".into());
        let origin = path.display().to_string();
        Self::parse(&text, &origin)?
            .build(&stem, &origin)
            .with_context(|| format!("{origin}: invalid experiment"))
    }

    pub fn build(self, default_name: &str, origin: &str) -> Result<Loaded> {
        let studies = Studies::from_specs(
            self.noise.as_ref(),
            self.step_disturbance.as_ref(),
            self.uncertainty.as_ref(),
        )?;
        let comparison = self.comparison.as_ref().map(|c| c.build()).transpose()?;
        let fit = match &self.fit {
            Some(f) => f.build()?,
            None => FitSettings::default(),
        };
        let (nominal, model_description) = self.model.build().context("[model]")?;
        let (actual, actual_description) = match &self.actual_model {
            Some(m) => {
                let (a, d) = m.build().context("[actual_model]")?;
                (a, Some(d))
            }
            None => (nominal.clone(), None),
        };
        let pid = PidGains::new(self.pid.kp, self.pid.ki, self.pid.kd)
            .check()
            .context("[pid]")?;
        let reference = self.reference.build().context("[reference]")?;
        let n = reference.samples(nominal.ts()).context("[reference]")?;
        let weights = NoilcWeights {
            q: weight("weights.q", &self.weights.q)?,
            r: weight("weights.r", &self.weights.r)?,
            s: weight("weights.s", &self.weights.s)?,
        };
        weights.validate(n).context("[weights]")?;
        let u0 = match &self.learning.u0 {
            None => None,
            Some(v) => Some(match (number(v), v) {
                (Some(c), _) => vec![c; n],
                (None, toml::Value::Array(items)) => {
                    let u = numbers("learning.u0", items)?;
                    if u.len() != n {
                        bail!(
                            "learning.u0: expected {n} values (u_ff(0..N-1)), found {}",
                            u.len()
                        );
                    }
                    u
                }
                _ => bail!("learning.u0: expected a number or an array of {n} numbers, found {v}"),
            }),
        };
        let tasks = self
            .tasks
            .iter()
            .map(|t| {
                let trajectory = build_trajectory(t.duration, &t.segments)
                    .with_context(|| format!("task `{}`", t.name))?;
                trajectory
                    .samples(nominal.ts())
                    .with_context(|| format!("task `{}`", t.name))?;
                Ok(Task {
                    name: t.name.clone(),
                    trajectory,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut seen = std::collections::BTreeSet::new();
        for t in &tasks {
            if !seen.insert(t.name.as_str()) {
                bail!(
                    "two tasks are named `{}`; task names must be unique",
                    t.name
                );
            }
        }
        Ok(Loaded {
            origin: origin.to_string(),
            name: self.name.unwrap_or_else(|| default_name.to_string()),
            description: self.description.unwrap_or_default(),
            model_description,
            actual_description,
            studies,
            experiment: Experiment {
                nominal,
                actual,
                pid,
                reference,
                weights,
                trials: self.learning.trials,
                u0,
                tasks,
                fit,
                comparison,
                backend: match self.learning.backend {
                    BackendSpec::Dense => fbilc::experiment::Backend::Dense,
                    BackendSpec::Riccati => fbilc::experiment::Backend::Riccati,
                    BackendSpec::Auto => fbilc::experiment::Backend::Auto,
                },
                dense_memory_budget: Some(
                    self.learning
                        .dense_memory_budget_mib
                        .map_or_else(default_dense_budget, |m| m << 20),
                ),
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        /// Arbitrary bytes never panic the experiment parser.
        #[test]
        fn config_parser_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            let text = String::from_utf8_lossy(&bytes);
            if let Ok(f) = ExperimentFile::parse(&text, "fuzz") {
                let _ = f.build("fuzz", "fuzz");
            }
        }

        /// One byte of the shipped config replaced, or the file cut short,
        /// gives a config or an error, never a panic.
        #[test]
        fn mutated_paper_config_never_panics(pos in 0usize..4000, byte in 32u8..127, cut in 0usize..4000) {
            let mut text = PAPER_NOMINAL.as_bytes().to_vec();
            if pos < text.len() {
                text[pos] = byte;
            }
            text.truncate(cut.max(1).min(text.len()));
            let text = String::from_utf8_lossy(&text);
            if let Ok(f) = ExperimentFile::parse(&text, "fuzz") {
                let _ = f.build("fuzz", "fuzz");
            }
        }
    }
}

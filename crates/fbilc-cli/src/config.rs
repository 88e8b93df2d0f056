//! Experiment files (TOML) and their translation into the library's types.
//!
//! Every table rejects unknown keys, naming the key. Values are checked by
//! the library's own `check` methods (one place for every rule); this layer
//! only maps TOML onto the library's types and adds the TOML path to the
//! library's message (`fit.compare[1]: invalid gain_margin_min: ...`).
//!
//! ## `extends`
//! A file may start with `extends = "other.toml"` (a path relative to the
//! file; the shipped `paper-*.toml` names also resolve to the built-in
//! copies when a file is not on disk). The other file is read first and this
//! file's keys are laid over it: tables merge key by key, except a table
//! with a `kind` key (a model or a shape), which replaces the base's whole;
//! any other value (numbers, strings, arrays, arrays of tables such as
//! `[[tasks]]`) replaces the base's. Chains are followed up to 8 deep; a
//! cycle is an error.

use anyhow::{anyhow, bail, Context, Result};
use fbilc::constrained::{FitConstraints, FitOptions};
use fbilc::experiment::{Experiment, FitSettings, Task};
use fbilc::feedforward::{FeedforwardSettings, FitData, Structure};
use fbilc::model::{dc_motor, ContinuousSs, DiscreteSs};
use fbilc::noilc::NoilcWeights;
use fbilc::pid::PidGains;
use fbilc::reference::{Shape, Trajectory};
use fbilc::robust;
use fbilc::weights::Weight;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The built-in Section 5.2 experiment, exactly as shipped in `configs/`.
pub const PAPER_NOMINAL: &str = include_str!("../../../configs/paper-nominal.toml");
/// The shipped robustness configs; `reproduce` takes each one's study section.
pub const PAPER_NOISE: &str = include_str!("../../../configs/paper-noise.toml");
pub const PAPER_STEP: &str = include_str!("../../../configs/paper-step.toml");
pub const PAPER_UNCERTAINTY: &str = include_str!("../../../configs/paper-uncertainty.toml");
pub const PAPER_COMPARISON: &str = include_str!("../../../configs/paper-comparison.toml");

/// The shipped configs that `extends` finds without a file on disk.
const BUILTIN_FILES: [(&str, &str); 5] = [
    ("paper-nominal.toml", PAPER_NOMINAL),
    ("paper-noise.toml", PAPER_NOISE),
    ("paper-step.toml", PAPER_STEP),
    ("paper-uncertainty.toml", PAPER_UNCERTAINTY),
    ("paper-comparison.toml", PAPER_COMPARISON),
];

/// Lays `over` onto `base`: tables merge recursively, other values replace,
/// and a table with a `kind` (a model, a shape) replaces the base's whole.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) if !o.contains_key("kind") => {
                merge(b, o)
            }
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Parses `text` and applies its `extends` chain (see the module docs).
/// `dir` is the folder relative paths resolve in (`None`: built-ins only).
pub fn resolve(text: &str, origin: &str, dir: Option<&Path>) -> Result<toml::Table> {
    resolve_depth(text, origin, dir, &mut Vec::new())
}

fn resolve_depth(
    text: &str,
    origin: &str,
    dir: Option<&Path>,
    chain: &mut Vec<String>,
) -> Result<toml::Table> {
    let mut table: toml::Table =
        toml::from_str(text).with_context(|| format!("{origin}: invalid experiment file"))?;
    inline_files(&mut table, dir).with_context(|| format!("{origin}: a reference file"))?;
    let Some(ext) = table.remove("extends") else {
        return Ok(table);
    };
    let toml::Value::String(name) = ext else {
        bail!("{origin}: extends: expected a file name (a string), found {ext}");
    };
    if chain.len() >= 8 {
        bail!(
            "{origin}: extends: more than 8 files deep ({})",
            chain.join(" -> ")
        );
    }
    let on_disk = dir.map(|d| d.join(&name)).filter(|p| p.is_file());
    let (base_text, base_origin, base_dir) = match on_disk {
        Some(p) => {
            let t = crate::fsio::read_text(&p, "experiment file", crate::fsio::CONFIG_CAP)?;
            let d = crate::fsio::parent_of(&p).to_path_buf();
            (t, p.display().to_string(), Some(d))
        }
        None => match BUILTIN_FILES.iter().find(|(n, _)| *n == name) {
            Some((n, t)) => (t.to_string(), format!("configs/{n} (built in)"), None),
            None => bail!(
                "{origin}: extends: cannot find `{name}`{}",
                dir.map_or(String::new(), |d| format!(" in {}", d.display()))
            ),
        },
    };
    if chain.contains(&base_origin) {
        bail!(
            "{origin}: extends: `{name}` extends itself through {}",
            chain.join(" -> ")
        );
    }
    chain.push(base_origin.clone());
    let mut base = resolve_depth(&base_text, &base_origin, base_dir.as_deref(), chain)?;
    merge(&mut base, table);
    Ok(base)
}

/// The library's error with the TOML path in front: `path.key: reason` when
/// the library names a key of that table, else `path: message`.
pub fn at(path: &str, e: fbilc::Error) -> anyhow::Error {
    match &e {
        fbilc::Error::InvalidParameter { name, reason }
            if name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') =>
        {
            anyhow!("{path}.{name}: {reason}")
        }
        // A library error that names its own key (`actuator.u_min`).
        fbilc::Error::InvalidParameter { name, reason } if name.contains('.') => {
            anyhow!("{name}: {reason}")
        }
        _ => anyhow!("{path}: {e}"),
    }
}

/// A whole experiment file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentFile {
    /// Name shown in reports; defaults to the file stem.
    pub name: Option<String>,
    /// One-line description shown in reports.
    pub description: Option<String>,
    /// True for the shipped configs that reproduce the paper: the report
    /// then compares with the paper's claims.
    #[serde(default)]
    pub paper: bool,
    pub model: ModelSpec,
    /// The plant that is actually run, when it differs from `model`.
    pub actual_model: Option<ModelSpec>,
    pub pid: PidSpec,
    /// The drive's limits on the total input (none by default).
    pub actuator: Option<ActuatorSpec>,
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
    /// What actuator saturation does to learning (beyond the paper).
    pub saturation_study: Option<SaturationSpec>,
    /// How the learned PID is fitted.
    pub fit: Option<FitSpec>,
    /// The Section 5.3 baselines.
    pub comparison: Option<ComparisonSpec>,
    /// The learned feedforward F and the 2-DOF controller (on by default).
    pub feedforward: Option<FeedforwardSpec>,
    /// Units of the output, the input and time, used in every printout,
    /// CSV header comment and figure label.
    pub units: Option<Units>,
}

/// `[units]`: names of the output's, the input's and time's units.
#[derive(Debug, Deserialize, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Units {
    #[serde(default = "default_output_unit")]
    pub output: String,
    #[serde(default = "default_input_unit")]
    pub input: String,
    #[serde(default = "default_time_unit")]
    pub time: String,
}

fn default_output_unit() -> String {
    "output".into()
}
fn default_input_unit() -> String {
    "input".into()
}
fn default_time_unit() -> String {
    "s".into()
}

impl Default for Units {
    fn default() -> Self {
        Units {
            output: default_output_unit(),
            input: default_input_unit(),
            time: default_time_unit(),
        }
    }
}

impl Units {
    /// `y [rad]`-style axis label of the output.
    pub fn y(&self) -> String {
        format!("y [{}]", self.output)
    }
    /// `RMSE [rad]`.
    pub fn rmse(&self) -> String {
        format!("RMSE [{}]", self.output)
    }
    /// `t [s]`.
    pub fn t(&self) -> String {
        format!("t [{}]", self.time)
    }
    /// One CSV comment line naming the units of every column.
    pub fn csv_comment(&self) -> String {
        format!(
            "# units: t in {}; y_d, y, e in {}; u_ff, u_fb, u in {}",
            self.time, self.output, self.input
        )
    }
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
        let ift = |s: &IftSpec| fbilc::baselines::IftSettings {
            iterations: s.iterations,
            gamma: s.gamma,
            lambda: s.lambda,
        };
        let p = &self.pid_ilc;
        let settings = fbilc::experiment::ComparisonSettings {
            ift: ift(&self.ift),
            dl_ift: ift(&self.dl_ift),
            pid_ilc: fbilc::baselines::PidIlcSettings {
                q: p.q,
                r: p.r,
                r_theta: p.r_theta,
                trials: 0,
            },
        };
        settings.ift.check().map_err(|e| at("comparison.ift", e))?;
        settings
            .dl_ift
            .check()
            .map_err(|e| at("comparison.dl_ift", e))?;
        settings
            .pid_ilc
            .check()
            .map_err(|e| at("comparison.pid_ilc", e))?;
        Ok(settings)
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

/// `[feedforward]`: the learned feedforward F ([`fbilc::feedforward`]).
#[derive(Debug, Deserialize, Clone, Default)]
#[serde(deny_unknown_fields)]
pub struct FeedforwardSpec {
    /// false: no F and no 2-DOF controller.
    pub enabled: Option<bool>,
    /// `auto` (default: both, the better 2-DOF on the known task), `measured`
    /// (y to u) or `reference` (y_d to u_ff).
    pub data: Option<FfDataSpec>,
    /// `auto` (default), `fir`, `iir` or `derivatives`.
    pub structure: Option<FfStructureSpec>,
    pub poles: Option<usize>,
    pub past: Option<usize>,
    pub preview: Option<usize>,
    pub order: Option<usize>,
    pub max_preview: Option<usize>,
    pub ridge: Option<f64>,
    pub rho_max: Option<f64>,
    pub trim_start: Option<usize>,
    pub trim_end: Option<usize>,
    pub max_cond: Option<f64>,
    /// Also run NOILC on every varying task itself (default true).
    pub relearn_tasks: Option<bool>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum FfDataSpec {
    Auto,
    Measured,
    Reference,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum FfStructureSpec {
    Auto,
    Fir,
    Iir,
    Derivatives,
}

impl FeedforwardSpec {
    /// The library settings (`None` when disabled) and whether to relearn
    /// the tasks.
    pub fn build(&self) -> Result<(Option<FeedforwardSettings>, bool)> {
        let relearn = self.relearn_tasks.unwrap_or(true);
        if self.enabled == Some(false) {
            let set = [
                ("data", self.data.is_some()),
                ("structure", self.structure.is_some()),
                ("poles", self.poles.is_some()),
                ("past", self.past.is_some()),
                ("preview", self.preview.is_some()),
                ("order", self.order.is_some()),
                ("max_preview", self.max_preview.is_some()),
                ("ridge", self.ridge.is_some()),
                ("rho_max", self.rho_max.is_some()),
                ("trim_start", self.trim_start.is_some()),
                ("trim_end", self.trim_end.is_some()),
                ("max_cond", self.max_cond.is_some()),
            ];
            if let Some((k, _)) = set.iter().find(|(_, s)| *s) {
                bail!("feedforward.{k} is set but feedforward.enabled = false");
            }
            return Ok((None, relearn));
        }
        let d = FeedforwardSettings::default();
        let kind = self.structure.unwrap_or(FfStructureSpec::Auto);
        let unused = |keys: &[(&str, bool)]| -> Result<()> {
            if let Some((k, _)) = keys.iter().find(|(_, s)| *s) {
                bail!(
                    "feedforward.{k} does not apply to structure = \"{}\"",
                    match kind {
                        FfStructureSpec::Auto => "auto",
                        FfStructureSpec::Fir => "fir",
                        FfStructureSpec::Iir => "iir",
                        FfStructureSpec::Derivatives => "derivatives",
                    }
                );
            }
            Ok(())
        };
        let need = |k: &str, v: Option<usize>| -> Result<usize> {
            v.ok_or_else(|| anyhow!("feedforward.{k} is required with this structure"))
        };
        let structure = match kind {
            FfStructureSpec::Auto => {
                unused(&[
                    ("poles", self.poles.is_some()),
                    ("past", self.past.is_some()),
                    ("preview", self.preview.is_some()),
                    ("order", self.order.is_some()),
                ])?;
                None
            }
            FfStructureSpec::Fir => {
                unused(&[
                    ("poles", self.poles.is_some()),
                    ("order", self.order.is_some()),
                ])?;
                Some(Structure::Fir {
                    past: self.past.unwrap_or(0),
                    preview: need("preview", self.preview)?,
                })
            }
            FfStructureSpec::Iir => {
                unused(&[("order", self.order.is_some())])?;
                Some(Structure::Iir {
                    poles: need("poles", self.poles)?,
                    past: self.past.unwrap_or(0),
                    preview: need("preview", self.preview)?,
                })
            }
            FfStructureSpec::Derivatives => {
                unused(&[
                    ("poles", self.poles.is_some()),
                    ("past", self.past.is_some()),
                ])?;
                Some(Structure::Derivatives {
                    order: need("order", self.order)?,
                    preview: need("preview", self.preview)?,
                })
            }
        };
        if structure.is_some() && self.max_preview.is_some() {
            bail!("feedforward.max_preview is only used with structure = \"auto\"");
        }
        let s = FeedforwardSettings {
            data: match self.data.unwrap_or(FfDataSpec::Auto) {
                FfDataSpec::Auto => None,
                FfDataSpec::Measured => Some(FitData::Measured),
                FfDataSpec::Reference => Some(FitData::Reference),
            },
            structure,
            max_preview: self.max_preview,
            ridge: self.ridge.unwrap_or(d.ridge),
            rho_max: self.rho_max.unwrap_or(d.rho_max),
            trim_start: self.trim_start.unwrap_or(d.trim_start),
            trim_end: self.trim_end,
            max_cond: self.max_cond.unwrap_or(d.max_cond),
        };
        s.check().map_err(|e| at("feedforward", e))?;
        Ok((Some(s), relearn))
    }
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    pub rho_max: f64,
    pub gain_margin_min: Option<f64>,
    pub phase_margin_min_deg: Option<f64>,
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
        constraints.check().map_err(|e| at("fit", e))?;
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
                c.check()
                    .map(|_| c)
                    .map_err(|e| at(&format!("fit.compare[{i}]"), e))
            })
            .collect::<Result<Vec<_>>>()?;
        let options = FitOptions {
            ridge: self.ridge.unwrap_or(0.0),
            sample_weights: self.sample_weights.clone(),
        };
        options.check(None).map_err(|e| at("fit", e))?;
        Ok(FitSettings {
            constrained: Some(constraints),
            options,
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

/// `[saturation_study]`: `u_max` at `fraction` of the unconstrained peak input.
#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct SaturationSpec {
    #[serde(default = "default_fraction")]
    pub fraction: f64,
    pub tracking_time: Option<f64>,
}

fn default_fraction() -> f64 {
    0.7
}

/// The robustness studies of an experiment, in the library's types.
#[derive(Debug, Clone, Default)]
pub struct Studies {
    pub noise: Option<robust::NoiseStudy>,
    pub step: Option<robust::StepStudy>,
    pub uncertainty: Option<robust::UncertaintyStudy>,
    pub saturation: Option<robust::SaturationStudy>,
}

impl Studies {
    fn from_specs(
        noise: Option<&NoiseSpec>,
        step: Option<&StepSpec>,
        unc: Option<&UncertaintySpec>,
        sat: Option<&SaturationSpec>,
    ) -> Result<Self> {
        let saturation = sat.map(|s| robust::SaturationStudy {
            fraction: s.fraction,
            tracking_time: s.tracking_time,
        });
        if let Some(s) = &saturation {
            s.check().map_err(|e| at("saturation_study", e))?;
        }
        let noise = noise.map(|n| robust::NoiseStudy {
            std: n.std,
            seed: n.seed,
            runs: n.runs,
        });
        if let Some(n) = &noise {
            n.check().map_err(|e| at("noise", e))?;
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
        let uncertainty = unc.map(|u| robust::UncertaintyStudy {
            lambda_norm: u.lambda_norm,
            w_norm: u.w_norm,
            structure: match u.structure {
                StructureSpec::Diagonal => robust::UncertaintyStructure::Diagonal,
                StructureSpec::Causal => robust::UncertaintyStructure::Causal,
            },
            seed: u.seed,
            r_values: u.r_values.clone(),
            runs: u.runs,
        });
        if let Some(u) = &uncertainty {
            u.check().map_err(|e| at("uncertainty", e))?;
        }
        Ok(Self {
            noise,
            step,
            uncertainty,
            saturation,
        })
    }
}

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ModelSpec {
    /// `name = "dc_motor_printed_5_3" | "dc_motor_table1_zoh"`.
    Builtin { name: String },
    /// Discrete matrices and their sample time. `b` a flat vector or a
    /// column (`[[b1], [b2]]`), `c` flat or a row (`[[c1, c2]]`), `d` a
    /// number or `[[d]]`: the shapes python-control and MATLAB use.
    Discrete {
        a: toml::Value,
        b: toml::Value,
        c: toml::Value,
        d: Option<toml::Value>,
        ts: f64,
        /// An input delay of whole samples.
        #[serde(default)]
        delay_samples: usize,
    },
    /// Continuous matrices, discretised by ZOH at `ts`.
    Continuous {
        a: toml::Value,
        b: toml::Value,
        c: toml::Value,
        d: Option<toml::Value>,
        ts: f64,
        /// An input delay in seconds: a whole number of samples.
        #[serde(default)]
        input_delay: f64,
    },
    /// A strictly proper transfer function, coefficients highest power
    /// first (python-control `tf`, MATLAB `tf`).
    TransferFunction {
        num: Vec<f64>,
        den: Vec<f64>,
        ts: f64,
        /// `continuous` (default: s, discretised by ZOH at `ts`) or `discrete` (z).
        #[serde(default)]
        domain: Domain,
        /// Input delay in seconds (continuous): a whole number of samples.
        #[serde(default)]
        input_delay: f64,
        /// Input delay in samples (discrete).
        #[serde(default)]
        delay_samples: usize,
    },
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Domain {
    #[default]
    Continuous,
    Discrete,
}

/// Names of the built-in models.
pub const BUILTIN_MODELS: [&str; 2] = ["dc_motor_printed_5_3", "dc_motor_table1_zoh"];

/// The library's model error with the config key it concerns:
/// `[model].b: expected 2 entries, found 3`.
fn model_at(section: &str, e: fbilc::Error) -> anyhow::Error {
    let key = |what: &str| match what {
        "A" | "B" | "C" | "D" => Some(what.to_lowercase()),
        "num" | "den" => Some(what.to_string()),
        _ => None,
    };
    match &e {
        fbilc::Error::DimensionMismatch { what, .. }
        | fbilc::Error::NonFinite { what, .. }
        | fbilc::Error::TooLarge { what, .. } => match key(what) {
            Some(k) => anyhow!(
                "{section}.{k}: {}",
                e.to_string()
                    .split_once(": ")
                    .map_or(e.to_string(), |x| x.1.to_string())
            ),
            None => anyhow!("{section}: {e}"),
        },
        fbilc::Error::InvalidParameter { name, reason } => match key(name) {
            Some(k) => anyhow!("{section}.{k}: {reason}"),
            None => anyhow!("{section}: {e}"),
        },
        _ => anyhow!("{section}: {e}"),
    }
}

fn number_in(key: &str, v: &toml::Value) -> Result<f64> {
    number(v).ok_or_else(|| anyhow!("{key}: expected a number, found {v}"))
}

/// A SISO matrix argument: `a` (square, rows), `b` (column), `c` (row), `d` (scalar).
fn matrix_rows(key: &str, v: &toml::Value) -> Result<Vec<Vec<f64>>> {
    let toml::Value::Array(rows) = v else {
        bail!("{key}: expected an array of rows, found {v}");
    };
    rows.iter()
        .enumerate()
        .map(|(i, r)| match r {
            toml::Value::Array(cells) => numbers(&format!("{key}[{i}]"), cells),
            other => match number(other) {
                // A 1 x 1 A may be written [x].
                Some(x) if rows.len() == 1 => Ok(vec![x]),
                _ => bail!("{key}[{i}]: expected a row (an array of numbers), found {other}"),
            },
        })
        .collect()
}

fn column(key: &str, v: &toml::Value) -> Result<Vec<f64>> {
    let toml::Value::Array(items) = v else {
        return Ok(vec![number_in(key, v)?]);
    };
    if items.iter().all(|x| matches!(x, toml::Value::Array(_))) && !items.is_empty() {
        let rows = matrix_rows(key, v)?;
        if let Some(r) = rows.iter().find(|r| r.len() != 1) {
            bail!(
                "fbilc is SISO: `{key}` must have one column (found {})",
                r.len()
            );
        }
        return Ok(rows.into_iter().map(|r| r[0]).collect());
    }
    numbers(key, items)
}

fn row(key: &str, v: &toml::Value) -> Result<Vec<f64>> {
    let toml::Value::Array(items) = v else {
        return Ok(vec![number_in(key, v)?]);
    };
    if items.iter().all(|x| matches!(x, toml::Value::Array(_))) && !items.is_empty() {
        let rows = matrix_rows(key, v)?;
        if rows.len() != 1 {
            bail!(
                "fbilc is SISO: `{key}` must have one row (found {})",
                rows.len()
            );
        }
        return Ok(rows.into_iter().next().unwrap_or_default());
    }
    numbers(key, items)
}

fn scalar_d(key: &str, v: Option<&toml::Value>) -> Result<f64> {
    let Some(v) = v else { return Ok(0.0) };
    if let Some(x) = number(v) {
        return Ok(x);
    }
    let rows = matrix_rows(key, v)?;
    match rows.as_slice() {
        [r] if r.len() == 1 => Ok(r[0]),
        _ => bail!(
            "fbilc is SISO: `{key}` must be a number or 1 x 1 (found {} x {})",
            rows.len(),
            rows.first().map_or(0, Vec::len)
        ),
    }
}

/// `(A rows, B, C, D)`.
type SsParts = (Vec<Vec<f64>>, Vec<f64>, Vec<f64>, f64);

/// `A` rows, `B`, `C`, `D` of a SISO state space in any of the accepted shapes.
fn ss_parts(
    section: &str,
    a: &toml::Value,
    b: &toml::Value,
    c: &toml::Value,
    d: Option<&toml::Value>,
) -> Result<SsParts> {
    Ok((
        matrix_rows(&format!("{section}.a"), a)?,
        column(&format!("{section}.b"), b)?,
        row(&format!("{section}.c"), c)?,
        scalar_d(&format!("{section}.d"), d)?,
    ))
}

/// Samples of an input delay of `seconds` at `ts`: a whole number.
fn delay_in_samples(key: &str, seconds: f64, ts: f64) -> Result<usize> {
    if !(seconds.is_finite() && seconds >= 0.0) {
        bail!("{key}: must be finite and >= 0 seconds, got {seconds}");
    }
    let k = seconds / ts;
    if (k - k.round()).abs() > 1e-6 || k > 1e4 {
        bail!("{key}: {seconds} s is not a whole number (<= 10000) of samples of Ts = {ts} s");
    }
    Ok(k.round() as usize)
}

impl ModelSpec {
    /// The discrete plant and a description; `section` (`[model]`) names
    /// the keys in errors.
    pub fn build(&self, section: &str) -> Result<(DiscreteSs, String)> {
        let key = |k: &str| format!("{section}.{k}");
        let delayed = |p: DiscreteSs, k: usize| -> Result<(DiscreteSs, String)> {
            let note = if k > 0 {
                format!(", input delay {k} samples")
            } else {
                String::new()
            };
            Ok((
                p.with_input_delay(k).map_err(|e| model_at(section, e))?,
                note,
            ))
        };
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
                    "{section}.name: unknown built-in model `{other}`; expected one of {}",
                    BUILTIN_MODELS.join(", ")
                ),
            },
            ModelSpec::Discrete {
                a,
                b,
                c,
                d,
                ts,
                delay_samples,
            } => {
                let (a, b, c, d) = ss_parts(section, a, b, c, d.as_ref())?;
                let p = DiscreteSs::new(&a, b, c, d, *ts).map_err(|e| model_at(section, e))?;
                let order = p.order();
                let (p, note) = delayed(p, *delay_samples)?;
                (
                    p,
                    format!("user discrete model, order {order}, Ts = {ts} s{note}"),
                )
            }
            ModelSpec::Continuous {
                a,
                b,
                c,
                d,
                ts,
                input_delay,
            } => {
                let (a, b, c, d) = ss_parts(section, a, b, c, d.as_ref())?;
                let p = ContinuousSs::new(&a, b, c, d)
                    .and_then(|p| p.c2d_zoh(*ts))
                    .map_err(|e| model_at(section, e))?;
                let order = p.order();
                let (p, note) =
                    delayed(p, delay_in_samples(&key("input_delay"), *input_delay, *ts)?)?;
                (
                    p,
                    format!("user continuous model, order {order}, ZOH at Ts = {ts} s{note}"),
                )
            }
            ModelSpec::TransferFunction {
                num,
                den,
                ts,
                domain,
                input_delay,
                delay_samples,
            } => {
                let (p, what) = match domain {
                    Domain::Continuous => {
                        if *delay_samples != 0 {
                            bail!(
                                "{}: give a continuous plant's delay as input_delay (seconds)",
                                key("delay_samples")
                            );
                        }
                        (
                            ContinuousSs::from_tf(num, den)
                                .and_then(|p| p.c2d_zoh(*ts))
                                .map_err(|e| model_at(section, e))?,
                            "continuous, ZOH",
                        )
                    }
                    Domain::Discrete => {
                        if *input_delay != 0.0 {
                            bail!(
                                "{}: give a discrete plant's delay as delay_samples",
                                key("input_delay")
                            );
                        }
                        (
                            DiscreteSs::from_tf(num, den, *ts).map_err(|e| model_at(section, e))?,
                            "discrete",
                        )
                    }
                };
                let k = match domain {
                    Domain::Continuous => delay_in_samples(&key("input_delay"), *input_delay, *ts)?,
                    Domain::Discrete => *delay_samples,
                };
                let order = p.order();
                let (p, note) = delayed(p, k)?;
                (p, format!("transfer function {num:?} / {den:?} ({what}), order {order}, Ts = {ts} s{note}"))
            }
        })
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidSpec {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// `none` (default), `clamping` or `back_calculation`; acts only when
    /// the drive saturates ([actuator]).
    #[serde(default)]
    pub anti_windup: AntiWindupSpec,
    /// Seconds, for `back_calculation`.
    pub tracking_time: Option<f64>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum AntiWindupSpec {
    #[default]
    None,
    Clamping,
    BackCalculation,
}

/// `[actuator]`: limits of the applied total input `u = u_ff + u_fb`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorSpec {
    pub u_min: f64,
    pub u_max: f64,
    /// Per second, on `u(t) - u(t-1)`.
    pub rate_max: Option<f64>,
    /// How far a rig's logged input `u` may pass the limits before `learn`
    /// refuses the trial (default: 0.1 % of `u_max - u_min`).
    pub tolerance: Option<f64>,
}

impl PidSpec {
    /// The anti-windup, erroring on a tracking time that does not fit it.
    fn anti_windup(&self, gains: PidGains) -> Result<fbilc::actuator::AntiWindup> {
        use fbilc::actuator::AntiWindup;
        match (self.anti_windup, self.tracking_time) {
            (AntiWindupSpec::BackCalculation, Some(t)) => {
                Ok(AntiWindup::BackCalculation { tracking_time: t })
            }
            (AntiWindupSpec::BackCalculation, None) => {
                let hint = if gains.kp != 0.0 && gains.ki != 0.0 && gains.kd != 0.0 {
                    format!(
                        " (a common choice is sqrt(Ti Td) = sqrt(Kd / Ki) = {:.4} s)",
                        (gains.kd / gains.ki).abs().sqrt()
                    )
                } else {
                    String::new()
                };
                bail!("pid.tracking_time: required with anti_windup = \"back_calculation\"{hint}")
            }
            (_, Some(_)) => {
                bail!("pid.tracking_time: only used with anti_windup = \"back_calculation\"")
            }
            (AntiWindupSpec::None, None) => Ok(AntiWindup::None),
            (AntiWindupSpec::Clamping, None) => Ok(AntiWindup::Clamping),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectorySpec {
    /// Seconds; `duration / Ts` must be a whole number (with `segments`).
    pub duration: Option<f64>,
    pub segments: Option<Vec<SegmentSpec>>,
    /// A CSV file `t,y_d` (relative to the experiment file), rows t = 0..N;
    /// replaced by `values` and `sample_time` when the file is resolved.
    pub file: Option<String>,
    /// `y_d(0..N)`, one value per sample.
    pub values: Option<Vec<f64>>,
    /// The spacing of `values` in seconds (default: the model's Ts).
    pub sample_time: Option<f64>,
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
    /// The trajectory; `ts` is the model's sample time (the default spacing
    /// of `values`).
    pub fn build(&self, ts: f64) -> Result<Trajectory> {
        self.build_with(self.segments.as_deref(), ts)
    }

    fn build_with(&self, segments: Option<&[SegmentSpec]>, ts: f64) -> Result<Trajectory> {
        match (segments, &self.values, &self.file) {
            (Some(segments), None, None) => {
                let Some(duration) = self.duration else {
                    bail!("duration: required with segments");
                };
                if self.sample_time.is_some() {
                    bail!("sample_time: only used with values");
                }
                build_trajectory(duration, segments)
            }
            (None, Some(values), None) => {
                let spacing = self.sample_time.unwrap_or(ts);
                let t = Trajectory::from_samples(spacing, values.clone())
                    .map_err(|e| anyhow!("values: {e}"))?;
                if let Some(d) = self.duration {
                    if (d - t.duration()).abs() > 1e-9 * d.max(1.0) {
                        bail!(
                            "duration: {d} s, but the {} values span {} s",
                            values.len(),
                            t.duration()
                        );
                    }
                }
                Ok(t)
            }
            (None, None, Some(f)) => bail!("file: `{f}` was not resolved (internal)"),
            _ => bail!("give exactly one of segments (with duration), values or file"),
        }
    }
}

/// Replaces `file = "ref.csv"` in a reference table by `values` and
/// `sample_time` read from the CSV (header `t,y_d`, rows t = 0..N, evenly
/// spaced), so a resolved experiment (what a rig state stores) needs no file.
fn inline_reference_file(table: &mut toml::Table, key: &str, dir: Option<&Path>) -> Result<()> {
    let Some(toml::Value::String(name)) = table.get("file").cloned() else {
        return Ok(());
    };
    let path = match dir {
        Some(d) => d.join(&name),
        None => PathBuf::from(&name),
    };
    let cap = crate::trialcsv::byte_cap(fbilc::learn::MAX_SAMPLES);
    let text = crate::fsio::read_text(&path, "reference file", cap)
        .with_context(|| format!("{key}.file"))?;
    let origin = path.display().to_string();
    let csv = crate::trialcsv::parse(&text, &origin, &["t", "y_d"], &[], None)?;
    let (t, y) = (csv.column("t")?, csv.column("y_d")?);
    if t.len() < 2 {
        bail!("{origin}: a reference needs at least 2 rows (t = 0..N)");
    }
    let spacing = t[1] - t[0];
    if spacing.is_nan() || spacing <= 0.0 {
        bail!("{origin}: line {}: t must increase", csv.lines[1]);
    }
    csv.check_time(spacing, &origin)?;
    table.remove("file");
    table.insert(
        "values".into(),
        toml::Value::Array(y.iter().map(|v| toml::Value::Float(*v)).collect()),
    );
    table.insert("sample_time".into(), toml::Value::Float(spacing));
    Ok(())
}

/// Inlines the reference files of one file's tables (see
/// [`inline_reference_file`]), relative to that file's folder.
fn inline_files(table: &mut toml::Table, dir: Option<&Path>) -> Result<()> {
    if let Some(toml::Value::Table(r)) = table.get_mut("reference") {
        inline_reference_file(r, "reference", dir)?;
    }
    if let Some(toml::Value::Array(tasks)) = table.get_mut("tasks") {
        for (i, t) in tasks.iter_mut().enumerate() {
            if let toml::Value::Table(t) = t {
                inline_reference_file(t, &format!("tasks[{i}]"), dir)?;
            }
        }
    }
    Ok(())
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
    /// Refuse a learner (any backend) and its trial records above this many
    /// MiB (default: half the physical memory). The old name
    /// `dense_memory_budget_mib` is accepted.
    #[serde(alias = "dense_memory_budget_mib")]
    pub memory_budget_mib: Option<u64>,
    /// `none` (default) or `exact`: whether each update keeps the
    /// actuator's limits on the predicted trial (a QP).
    #[serde(default)]
    pub constraints: ConstraintsSpec,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintsSpec {
    #[default]
    None,
    Exact,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum BackendSpec {
    Dense,
    Riccati,
    #[default]
    Auto,
}

/// `MemTotal` from /proc/meminfo in bytes, or 16 GiB where that cannot be read.
pub fn physical_memory() -> u64 {
    let total_kib = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        t.lines()
            .find(|l| l.starts_with("MemTotal:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
    });
    total_kib.map_or(16 << 30, |k| k.saturating_mul(1024))
}

/// The memory budget when the experiment sets none: half the physical memory.
pub fn default_dense_budget() -> u64 {
    physical_memory() / 2
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    pub name: String,
    pub duration: Option<f64>,
    pub segments: Option<Vec<SegmentSpec>>,
    pub file: Option<String>,
    pub values: Option<Vec<f64>>,
    pub sample_time: Option<f64>,
}

impl TaskSpec {
    fn trajectory(&self, ts: f64) -> Result<Trajectory> {
        TrajectorySpec {
            duration: self.duration,
            segments: None,
            file: self.file.clone(),
            values: self.values.clone(),
            sample_time: self.sample_time,
        }
        .build_with(self.segments.as_deref(), ts)
    }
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
    /// The experiment reproduces the paper (`paper = true`).
    pub paper: bool,
    /// `[units]` (defaults: output, input, s).
    pub units: Units,
    pub description: String,
    pub model_description: String,
    pub actual_description: Option<String>,
    pub experiment: Experiment,
    pub studies: Studies,
    /// The experiment's resolved text (what a rig state stores).
    pub resolved: String,
    /// `[actuator] tolerance`: how far a logged input may pass the limits.
    pub log_tolerance: Option<f64>,
}

/// Parses, resolves and builds an experiment from its text; errors name
/// `origin`.
pub fn load_text(
    text: &str,
    origin: &str,
    dir: Option<&Path>,
    default_name: &str,
) -> Result<Loaded> {
    let (file, resolved) = ExperimentFile::parse_in(text, origin, dir)?;
    file.build(default_name, origin, resolved)
        .with_context(|| format!("{origin}: invalid experiment"))
}

impl ExperimentFile {
    /// Parses an experiment's text, applying `extends` (relative paths in
    /// `dir`; `None` finds only the built-in configs). Returns the file and
    /// its resolved text (TOML with the chain applied; the text itself when
    /// there is no `extends`).
    pub fn parse_in(text: &str, origin: &str, dir: Option<&Path>) -> Result<(Self, String)> {
        let table = resolve(text, origin, dir)?;
        let resolved = toml::to_string(&table)
            .with_context(|| format!("{origin}: cannot write the resolved experiment"))?;
        // Parse the file's own text when resolving changed nothing, so
        // errors keep its line and column.
        let unchanged = toml::from_str::<toml::Table>(text).is_ok_and(|t| t == table);
        let file = if unchanged {
            toml::from_str(text).with_context(|| format!("{origin}: invalid experiment file"))?
        } else {
            toml::from_str(&resolved).with_context(|| {
                format!("{origin}: invalid experiment file (lines of the experiment resolved from its `extends` chain and reference files)")
            })?
        };
        Ok((file, resolved))
    }

    /// [`ExperimentFile::parse_in`] without a folder (built-in bases only).
    #[cfg(test)]
    pub fn parse(text: &str, origin: &str) -> Result<Self> {
        Ok(Self::parse_in(text, origin, None)?.0)
    }

    /// Reads (bounded, regular files only), resolves and builds an experiment file.
    pub fn load(path: &Path) -> Result<Loaded> {
        let text = crate::fsio::read_text(path, "experiment file", crate::fsio::CONFIG_CAP)?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "experiment".into());
        let origin = path.display().to_string();
        load_text(&text, &origin, Some(crate::fsio::parent_of(path)), &stem)
    }

    pub fn build(self, default_name: &str, origin: &str, resolved: String) -> Result<Loaded> {
        let studies = Studies::from_specs(
            self.noise.as_ref(),
            self.step_disturbance.as_ref(),
            self.uncertainty.as_ref(),
            self.saturation_study.as_ref(),
        )?;
        let comparison = self.comparison.as_ref().map(|c| c.build()).transpose()?;
        // Without [fit], the constrained fit with margins (a learned PID
        // that is safe by default); the literal fit (3.17) is always computed.
        let fit = match &self.fit {
            Some(f) => f.build()?,
            None => FitSettings::recommended(),
        };
        let (nominal, model_description) = self.model.build("[model]")?;
        let (actual, actual_description) = match &self.actual_model {
            Some(m) => {
                let (a, d) = m.build("[actual_model]")?;
                (a, Some(d))
            }
            None => (nominal.clone(), None),
        };
        let pid = PidGains::new(self.pid.kp, self.pid.ki, self.pid.kd)
            .check()
            .context("[pid]")?;
        let anti_windup = self.pid.anti_windup(pid)?;
        let actuator = match &self.actuator {
            Some(a) => Some(
                fbilc::actuator::Actuator {
                    u_min: a.u_min,
                    u_max: a.u_max,
                    rate_max: a.rate_max,
                    anti_windup,
                }
                .check()
                .map_err(|e| at("actuator", e))?,
            ),
            None if anti_windup != fbilc::actuator::AntiWindup::None => bail!(
                "pid.anti_windup: \"{}\" needs the drive's limits: add an [actuator] section \
                 with u_min and u_max",
                anti_windup.name()
            ),
            None => None,
        };
        let constraints = match self.learning.constraints {
            ConstraintsSpec::None => fbilc::constrained_ilc::Constraints::None,
            ConstraintsSpec::Exact if actuator.is_none() => bail!(
                "learning.constraints: \"exact\" keeps the drive's limits: add an [actuator] \
                 section with u_min and u_max"
            ),
            ConstraintsSpec::Exact => fbilc::constrained_ilc::Constraints::Exact,
        };
        let log_tolerance = match (&self.actuator, &actuator) {
            (Some(spec), Some(a)) => {
                let tol = spec.tolerance.unwrap_or(1e-3 * (a.u_max - a.u_min));
                if !(tol.is_finite() && tol >= 0.0) {
                    bail!("actuator.tolerance: must be a finite number >= 0, got {tol}");
                }
                Some(tol)
            }
            _ => None,
        };
        let nominal = nominal
            .with_actuator(actuator)
            .map_err(|e| at("actuator", e))?;
        let actual = actual
            .with_actuator(actuator)
            .map_err(|e| at("actuator", e))?;
        let reference = self.reference.build(nominal.ts()).context("[reference]")?;
        let n = reference.samples(nominal.ts()).context("[reference]")?;
        let weights = NoilcWeights {
            q: weight("weights.q", &self.weights.q)?,
            r: weight("weights.r", &self.weights.r)?,
            s: weight("weights.s", &self.weights.s)?,
        };
        weights.validate(n).map_err(|e| at("weights", e))?;
        let u0 = match &self.learning.u0 {
            None => None,
            Some(v) => Some(match (number(v), v) {
                (Some(c), _) => {
                    fbilc::error::check_finite("initial feedforward u_0", &[c])
                        .map_err(|e| at("learning.u0", e))?;
                    vec![c; n]
                }
                (None, toml::Value::Array(items)) => {
                    let u = numbers("learning.u0", items)?;
                    if u.len() != n {
                        bail!(
                            "learning.u0: expected {n} values (u_ff(0..N-1)), found {}",
                            u.len()
                        );
                    }
                    fbilc::error::check_finite("initial feedforward u_0", &u)
                        .map_err(|e| at("learning.u0", e))?;
                    u
                }
                _ => bail!("learning.u0: expected a number or an array of {n} numbers, found {v}"),
            }),
        };
        fbilc::learn::check_trials(self.learning.trials).map_err(|e| at("learning", e))?;
        if let Some(step) = &studies.step {
            step.check(reference.duration(), self.learning.trials)
                .map_err(|e| at("step_disturbance", e))?;
        }
        // A budget above the machine's memory would let an allocation fail
        // (an abort, not an error): the budget is at most the physical memory.
        let memory_budget = match self.learning.memory_budget_mib {
            None => default_dense_budget(),
            Some(m) => match m.checked_mul(1 << 20) {
                Some(b) if m >= 1 => b.min(physical_memory()),
                _ => bail!(
                    "learning.memory_budget_mib: must lie in [1, {}] MiB, got {m}",
                    u64::MAX >> 20
                ),
            },
        };
        let tasks = self
            .tasks
            .iter()
            .map(|t| {
                let trajectory = t
                    .trajectory(nominal.ts())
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
        let (feedforward, relearn_tasks) = self.feedforward.clone().unwrap_or_default().build()?;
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
            paper: self.paper,
            units: self.units.clone().unwrap_or_default(),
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
                    BackendSpec::Dense => fbilc::learn::Backend::Dense,
                    BackendSpec::Riccati => fbilc::learn::Backend::Riccati,
                    BackendSpec::Auto => fbilc::learn::Backend::Auto,
                },
                memory_budget: Some(memory_budget),
                feedforward,
                relearn_tasks,
                constraints,
            },
            resolved,
            log_tolerance,
        })
    }
}

/// `configs/paper-nominal.toml` plus the study sections of the shipped
/// noise, step and uncertainty configs (all compiled into the binary).
pub fn paper_reproduction() -> Result<Loaded> {
    let builtin = |text: &str, name: &str| -> Result<Loaded> {
        let origin = format!("configs/{name}.toml (built in)");
        load_text(text, &origin, None, name)
    };
    let mut loaded = builtin(PAPER_NOMINAL, "paper-nominal")?;
    loaded.studies.noise = builtin(PAPER_NOISE, "paper-noise")?.studies.noise;
    loaded.studies.step = builtin(PAPER_STEP, "paper-step")?.studies.step;
    loaded.studies.uncertainty = builtin(PAPER_UNCERTAINTY, "paper-uncertainty")?
        .studies
        .uncertainty;
    loaded.experiment.comparison = builtin(PAPER_COMPARISON, "paper-comparison")?
        .experiment
        .comparison;
    // Beyond the paper: what a drive limit at 70 % of the peak input does.
    loaded.studies.saturation = Some(fbilc::robust::SaturationStudy::paper());
    Ok(loaded)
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
                let _ = f.build("fuzz", "fuzz", String::new());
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
                let _ = f.build("fuzz", "fuzz", String::new());
            }
        }
    }
}

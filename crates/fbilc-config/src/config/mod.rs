//! Experiment files (TOML) and their translation into the library's types.
//!
//! Every table rejects unknown keys, naming the key. This layer maps TOML
//! onto the library's settings and nothing more: every rule on a value lives
//! in the library's one check ([`fbilc::experiment::Experiment::check`],
//! [`fbilc::robust::Studies::check`]), whose errors name the field; this
//! layer names the TOML key for it ([`errors`]). The rules that are about
//! the file itself (a key that only applies with another, a section that
//! needs another) are checked here. `extends` chains and reference files
//! are resolved first ([`extends`], [`mod@reference`]).

pub mod controller;
pub mod errors;
pub mod extends;
pub mod fit;
pub mod identified;
pub mod learning;
pub mod mimo;
mod mimo_controller;
pub mod model;
pub mod reference;
pub mod studies;
pub mod units;
pub mod values;

pub use errors::{at, experiment_error};
pub use extends::{
    resolve, PAPER_COMPARISON, PAPER_NOISE, PAPER_NOMINAL, PAPER_STEP, PAPER_UNCERTAINTY,
};
pub use learning::{default_dense_budget, physical_memory};
pub use units::Units;
pub use values::weight;

use anyhow::{bail, Context, Result};
use fbilc::experiment::{CheckedExperiment, Experiment, FitSettings, Task};
use fbilc::ilc::{NoilcWeights, Weight};
use fbilc::plant::{DiscreteSs, PidGains};
use fbilc::robust;
use fit::{ComparisonSpec, FeedforwardSpec, FitSpec};
use learning::{ActuatorSpec, ConstraintsSpec, LearningSpec, PidSpec, WeightsSpec};
use model::ModelSpec;
use reference::{TaskSpec, TrajectorySpec};
use serde::Deserialize;
use std::path::Path;
pub use studies::MeasuredAnalysis;
use studies::{MeasuredResponseSpec, NoiseSpec, SaturationSpec, StepSpec, UncertaintySpec};
use values::{number, numbers};

/// The largest `[actuator] tolerance`, as a fraction of `u_max - u_min`.
pub const TOLERANCE_MAX: f64 = 0.1;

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
    /// The plant's model (absent only with `[learning] model = "identified"`).
    pub model: Option<ModelSpec>,
    /// The plant that is actually run, when it differs from `model`.
    pub actual_model: Option<ModelSpec>,
    /// The paper's PID (2.5) (or `[controller]`).
    pub pid: Option<PidSpec>,
    /// Any feedback controller (docs/laws.md).
    pub controller: Option<controller::ControllerSpec>,
    /// How the loop is closed.
    #[serde(rename = "loop", default)]
    pub loop_form: controller::LoopSpec,
    /// The drive's limits on the total input (none by default).
    pub actuator: Option<ActuatorSpec>,
    pub reference: TrajectorySpec,
    #[serde(default)]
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
    /// A measured frequency response with error bounds: robust convergence
    /// checked before trial 0 (docs/robust-learning.md).
    pub measured_response: Option<MeasuredResponseSpec>,
    /// How the learned PID is fitted.
    pub fit: Option<FitSpec>,
    /// The Section 5.3 baselines.
    pub comparison: Option<ComparisonSpec>,
    /// The learned feedforward F and the 2-DOF controller (on by default).
    pub feedforward: Option<FeedforwardSpec>,
    /// Units of the output, the input and time, used in every printout,
    /// CSV header comment and figure label.
    pub units: Option<Units>,
    /// The reference files inlined while resolving (not a key).
    #[serde(skip)]
    pub reference_files: extends::ReferenceFiles,
    /// A rig's excitation logs `(u(0..N), y(0..N))` for `model =
    /// "identified"` (not a key; [`identified`]).
    #[serde(skip)]
    pub excitation_logs: Option<Vec<(Vec<f64>, Vec<f64>)>>,
}

/// Why a loop other than the paper's learns no PID, for errors.
const GENERAL_LOOP: &str = "this loop (a [controller] other than kind = \"pid\" or \
    \"pid_filtered\", or [loop] feedback = \"continuous\" or injection = \"reference\") learns \
    its feedforward only (docs/laws.md)";

/// Everything the faces need besides the library's checked experiment.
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
    pub experiment: CheckedExperiment,
    pub studies: robust::Studies,
    /// The experiment's resolved text (what a rig state stores).
    pub resolved: String,
    /// `[actuator] tolerance`: how far a logged input may pass the limits.
    pub log_tolerance: Option<f64>,
    /// The tasks' names, in order (errors name a task by its name).
    pub task_names: Vec<String>,
    /// `[measured_response]`'s robust-convergence check.
    pub measured: Option<MeasuredAnalysis>,
    /// The plant identified from excitation trials (`model = "identified"`).
    pub identified_plant: Option<identified::IdentifiedPlant>,
}

/// An experiment with one axis (the paper's loop and its generalisations)
/// or several ([`mimo`]).
pub enum AnyLoaded {
    Siso(Box<Loaded>),
    Mimo(Box<mimo::MimoLoaded>),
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

/// Whether the experiment file at `path` has several axes (docs/mimo.md).
pub fn is_mimo_file(path: &Path) -> Result<bool> {
    let text = crate::read::read_text(path, "experiment file", crate::read::CONFIG_CAP)?;
    let origin = path.display().to_string();
    let (table, _) = resolve(&text, &origin, Some(crate::read::parent_of(path)))?;
    Ok(mimo::is_mimo(&table))
}

/// A MIMO experiment from its text (the rig's stored experiment), with
/// `extends` resolved in `dir` (`None`: built-in bases only); a SISO text
/// is refused.
pub fn load_mimo_text(
    text: &str,
    origin: &str,
    dir: Option<&Path>,
    default_name: &str,
) -> Result<mimo::MimoLoaded> {
    let (table, _) = resolve(text, origin, dir)?;
    if !mimo::is_mimo(&table) {
        bail!("{origin}: the experiment has one axis, not several");
    }
    mimo_from_table(&table, origin, default_name)
}

fn mimo_from_table(table: &toml::Table, origin: &str, name: &str) -> Result<mimo::MimoLoaded> {
    let mut loaded = mimo::build(table, origin, name)
        .with_context(|| format!("{origin}: invalid experiment"))?;
    loaded.resolved = toml::to_string(table)
        .with_context(|| format!("{origin}: cannot write the resolved experiment"))?;
    Ok(loaded)
}

impl ExperimentFile {
    /// Parses an experiment's text, applying `extends` (relative paths in
    /// `dir`; `None` finds only the built-in configs). Returns the file and
    /// its resolved text (TOML with the chain applied; the text itself when
    /// there is no `extends`).
    pub fn parse_in(text: &str, origin: &str, dir: Option<&Path>) -> Result<(Self, String)> {
        let (table, files) = resolve(text, origin, dir)?;
        if mimo::is_mimo(&table) {
            bail!(
                "{origin}: this experiment has several axes: `fbilc run` runs it and `fbilc \
                 init`, `learn`, `status`, `fit-pid` and `feedforward` learn it on a rig, \
                 `fit-pid --trial LOG --config` fits its PIDs on a log, `analyze` analyses it; \
                 this command takes one axis (docs/mimo.md)"
            );
        }
        let resolved = toml::to_string(&table)
            .with_context(|| format!("{origin}: cannot write the resolved experiment"))?;
        // Parse the file's own text when resolving changed nothing, so
        // errors keep its line and column.
        let unchanged = toml::from_str::<toml::Table>(text).is_ok_and(|t| t == table);
        let mut file: Self = if unchanged {
            toml::from_str(text).with_context(|| format!("{origin}: invalid experiment file"))?
        } else {
            toml::from_str(&resolved).with_context(|| {
                format!("{origin}: invalid experiment file (lines of the experiment resolved from its `extends` chain and reference files)")
            })?
        };
        file.reference_files = files;
        Ok((file, resolved))
    }

    /// [`ExperimentFile::parse_in`] without a folder (built-in bases only).
    #[cfg(test)]
    pub fn parse(text: &str, origin: &str) -> Result<Self> {
        Ok(Self::parse_in(text, origin, None)?.0)
    }

    /// Reads (bounded, regular files only), resolves and builds an experiment file.
    pub fn load(path: &Path) -> Result<Loaded> {
        let (file, resolved, origin, stem) = Self::read(path)?;
        file.build(&stem, &origin, resolved)
            .with_context(|| format!("{origin}: invalid experiment"))
    }

    /// Reads an experiment file with one axis or several (docs/mimo.md).
    pub fn load_any(path: &Path) -> Result<AnyLoaded> {
        let text = crate::read::read_text(path, "experiment file", crate::read::CONFIG_CAP)?;
        let origin = path.display().to_string();
        let dir = crate::read::parent_of(path);
        let (table, _) = resolve(&text, &origin, Some(dir))?;
        if mimo::is_mimo(&table) {
            let stem = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "experiment".into());
            return mimo_from_table(&table, &origin, &stem).map(|m| AnyLoaded::Mimo(Box::new(m)));
        }
        Self::load(path).map(|l| AnyLoaded::Siso(Box::new(l)))
    }

    /// An experiment file parsed and resolved but not built: the file, its
    /// resolved text, its origin (the path) and its default name (the stem).
    pub fn read(path: &Path) -> Result<(Self, String, String, String)> {
        let text = crate::read::read_text(path, "experiment file", crate::read::CONFIG_CAP)?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "experiment".into());
        let origin = path.display().to_string();
        let (file, resolved) = Self::parse_in(&text, &origin, Some(crate::read::parent_of(path)))?;
        Ok((file, resolved, origin, stem))
    }

    /// The PID (2.5)'s gains: `[pid]`, or `[controller]` with `kind =
    /// "pid"`. With another controller the experiment has no PID gains
    /// (the pipeline then reads the controller, never these zeros).
    pub fn pid_gains(&self) -> Result<PidGains> {
        match (&self.pid, &self.controller) {
            (Some(p), None) => Ok(PidGains::new(p.kp, p.ki, p.kd)),
            (None, Some(c)) => Ok(c.pid_gains().unwrap_or(PidGains::new(0.0, 0.0, 0.0))),
            (Some(_), Some(_)) => bail!(
                "[controller]: the experiment has both [pid] and [controller]; give one \
                 ([pid] is [controller] with kind = \"pid\")"
            ),
            (None, None) => bail!(
                "[pid]: missing; give the PID (2.5) as [pid] kp, ki, kd, or any controller as \
                 [controller] (docs/laws.md)"
            ),
        }
    }

    /// The loop beyond the paper's: the controller and the loop form.
    fn loop_parts(
        &self,
        ts: f64,
    ) -> Result<(
        Option<fbilc::plant::Controller>,
        fbilc::experiment::LoopForm,
    )> {
        let controller = match &self.controller {
            Some(c) => c.build(ts)?,
            None => None,
        };
        let continuous = match self.loop_form.feedback {
            controller::FeedbackSpec::Sampled => None,
            controller::FeedbackSpec::Continuous => {
                if self.identifies() {
                    bail!(
                        "loop.feedback: \"continuous\" needs the continuous plant, and \
                         learning.model = \"identified\" identifies a discrete one"
                    );
                }
                let nominal = controller::continuous_plant(self.model.as_ref(), "[model]")?;
                let actual = match &self.actual_model {
                    Some(m) => controller::continuous_plant(Some(m), "[actual_model]")?,
                    None => nominal.clone(),
                };
                Some(Box::new((nominal, actual)))
            }
        };
        if self.identifies() && (controller.is_some() || !self.loop_form.is_default()) {
            bail!(
                "learning.model: \"identified\" runs its excitation trials under the PID (2.5) \
                 in a sampled loop learning at the input; identify with [pid], then use the \
                 identified model with this controller"
            );
        }
        Ok((
            controller,
            fbilc::experiment::LoopForm {
                injection: self.loop_form.injection(),
                continuous,
            },
        ))
    }

    /// The drive's limits with the PID's anti-windup, and whether learning
    /// keeps them.
    fn drive(
        &self,
        pid: PidGains,
    ) -> Result<(Option<fbilc::plant::Actuator>, fbilc::ilc::Constraints)> {
        let anti_windup = match &self.pid {
            Some(p) => p.anti_windup(pid)?,
            None => fbilc::plant::AntiWindup::None,
        };
        let actuator = match &self.actuator {
            Some(a) => Some(fbilc::plant::Actuator {
                u_min: a.u_min,
                u_max: a.u_max,
                rate_max: a.rate_max,
                anti_windup,
            }),
            None if anti_windup != fbilc::plant::AntiWindup::None => bail!(
                "pid.anti_windup: \"{}\" needs the drive's limits: add an [actuator] section \
                 with u_min and u_max",
                anti_windup.name()
            ),
            None => None,
        };
        // With the drive's limits the default learning keeps them: a clipping
        // drive is not the linear loop NOILC's update and Theorem 4.1 assume.
        // A classic law has no constrained form: its default is none.
        let spec = self.learning.constraints.unwrap_or(
            if actuator.is_some() && self.learning.law == learning::LawSpec::Noilc {
                ConstraintsSpec::Exact
            } else {
                ConstraintsSpec::None
            },
        );
        let constraints = match spec {
            ConstraintsSpec::None => fbilc::ilc::Constraints::None,
            ConstraintsSpec::Exact if actuator.is_none() => bail!(
                "learning.constraints: \"exact\" keeps the drive's limits: add an [actuator] \
                 section with u_min and u_max"
            ),
            ConstraintsSpec::Exact => fbilc::ilc::Constraints::Exact,
        };
        Ok((actuator, constraints))
    }

    /// `[learning] u0`: a number (every sample) or `N` values.
    fn u0(&self, reference: &fbilc::plant::Trajectory, ts: f64) -> Result<Option<Vec<f64>>> {
        Ok(match &self.learning.u0 {
            None => None,
            Some(v) => Some(match (number(v), v) {
                (Some(c), _) => {
                    let n = reference.samples(ts).context("[reference]")?;
                    vec![c; n]
                }
                (None, toml::Value::Array(items)) => numbers("learning.u0", items)?,
                _ => bail!("learning.u0: expected a number or an array of numbers, found {v}"),
            }),
        })
    }

    /// `[learning] memory_budget_mib` in bytes (default: half the machine's
    /// memory). A budget above the machine's memory would let an allocation
    /// fail (an abort, not an error): it is at most the physical memory.
    fn memory_budget(&self) -> Result<u64> {
        Ok(match self.learning.memory_budget_mib {
            None => default_dense_budget(),
            Some(m) => match m.checked_mul(1 << 20) {
                Some(b) if m >= 1 => b.min(physical_memory()),
                _ => bail!(
                    "learning.memory_budget_mib: must lie in [1, {}] MiB, got {m}",
                    u64::MAX >> 20
                ),
            },
        })
    }

    /// [`experiment_error`], naming the reference file a reference's or a
    /// task's values were read from when the error concerns them.
    fn blame(&self, e: fbilc::Error, tasks: &[String]) -> anyhow::Error {
        let key = match &e {
            fbilc::Error::Setting { field, .. } => {
                field.split('.').next().unwrap_or("").to_string()
            }
            _ => String::new(),
        };
        let file = self.reference_files.iter().find(|(k, _)| *k == key);
        let err = experiment_error(e, tasks);
        match file {
            Some((_, path)) => err.context(format!("the values of {key} were read from {path}")),
            None => err,
        }
    }

    /// `shown`, with the file its values were read from, if any.
    fn section_of(&self, key: &str, shown: &str) -> String {
        match self.reference_files.iter().find(|(k, _)| k == key) {
            Some((_, path)) => format!("{shown} (values read from {path})"),
            None => shown.to_string(),
        }
    }

    /// The text that reaches outputs keeps [`crate::text`]'s rule.
    fn check_text(&self) -> Result<()> {
        use crate::text::{check_label, DESCRIPTION_MAX, LABEL_MAX, UNIT_MAX};
        if let Some(n) = &self.name {
            check_label("name", n, LABEL_MAX)?;
        }
        if let Some(d) = &self.description {
            check_label("description", d, DESCRIPTION_MAX)?;
        }
        if let Some(u) = &self.units {
            check_label("units.output", &u.output, UNIT_MAX)?;
            check_label("units.input", &u.input, UNIT_MAX)?;
            check_label("units.time", &u.time, UNIT_MAX)?;
        }
        Ok(())
    }

    /// The library's experiment and studies from this file, checked once
    /// ([`fbilc::experiment::Experiment::check`], [`robust::Studies::check`]),
    /// with every error named by its TOML key.
    /// `[weights]`, each key left out at [`NoilcWeights::default`].
    fn weights(&self) -> Result<NoilcWeights> {
        let default = NoilcWeights::default();
        let or_default = |key: &str, v: &Option<toml::Value>, d: Weight| match v {
            Some(v) => weight(key, v),
            None => Ok(d),
        };
        Ok(NoilcWeights {
            q: or_default("weights.q", &self.weights.q, default.q)?,
            r: or_default("weights.r", &self.weights.r, default.r)?,
            s: or_default("weights.s", &self.weights.s, default.s)?,
        })
    }

    /// The given model, or the identified one (`model = "identified"`):
    /// from the rig's excitation logs, or simulated on `[actual_model]`.
    fn nominal_model(&self) -> Result<(DiscreteSs, String, Option<identified::IdentifiedPlant>)> {
        let describe = |p: &identified::IdentifiedPlant| {
            format!(
                "identified from {} excitation trial(s) on {} (+-{} PRBS, seed {}): order {} \
                 realisation of {} taps (misfit {:.2e}), input delay {} samples",
                p.trials, p.source, p.amplitude, p.seed, p.order, p.taps.order, p.misfit, p.delay
            )
        };
        match (&self.model, self.identifies()) {
            (Some(_), true) => bail!(
                "learning.model = \"identified\" identifies the plant instead of [model]: remove \
                 [model], or use model = \"adaptive\" to correct it from the trials"
            ),
            (Some(m), false) => {
                let (p, d) = m.build("[model]")?;
                Ok((p, d, None))
            }
            (None, true) => {
                let (p, id) = match &self.excitation_logs {
                    Some(logs) => {
                        let plan = self.excitation_plan(None)?;
                        self.identify_from(&plan, logs, "the excitation logs")?
                    }
                    None => self.identify_in_simulation()?,
                };
                let d = describe(&id);
                Ok((p, d, Some(id)))
            }
            (None, false) => bail!(
                "[model]: missing; give the plant (docs/config.md), or [learning] model = \
                 \"identified\" to identify it from excitation trials"
            ),
        }
    }

    /// How far a rig's log may pass the (now checked) limits.
    fn log_tolerance(&self, experiment: &CheckedExperiment) -> Result<Option<f64>> {
        match (&self.actuator, &experiment.actuator) {
            (Some(spec), Some(a)) => {
                let range = a.u_max - a.u_min;
                let tol = spec.tolerance.unwrap_or(1e-3 * range);
                if !(tol >= 0.0 && tol <= TOLERANCE_MAX * range) {
                    bail!(
                        "actuator.tolerance: must lie in [0, {TOLERANCE_MAX} (u_max - u_min)] = \
                         [0, {}], got {tol:e}: a log past the limits by more is not this drive's",
                        TOLERANCE_MAX * range
                    );
                }
                Ok(Some(tol))
            }
            _ => Ok(None),
        }
    }

    /// `[feedforward]` (F and relearning), off by default on a loop that
    /// learns its feedforward only (no learned PID, `learns_pid` false);
    /// `[comparison]` only on the paper's loop.
    fn feedforward_settings(
        &self,
        controller: Option<&fbilc::plant::Controller>,
        comparison: bool,
    ) -> Result<(Option<fbilc::fit::feedforward::FeedforwardSettings>, bool)> {
        let paper_loop = controller.is_none() && self.loop_form.is_default();
        let learns_pid = self.loop_form.is_default()
            && controller.is_none_or(|c| fbilc::plant::PidFamily::gains_of(c).is_some());
        if !paper_loop && comparison {
            bail!(
                "[comparison]: the Section 5.3 baselines tune the PID (2.5), and {}",
                if learns_pid {
                    "this loop's controller is a filtered PID"
                } else {
                    GENERAL_LOOP
                }
            );
        }
        Ok(match &self.feedforward {
            // A loop that learns its feedforward only has no learned PID for
            // F to pair with: no 2-DOF controller by default.
            None if !learns_pid => (None, false),
            Some(f) if !learns_pid && f.enabled != Some(false) => bail!(
                "feedforward.enabled: the learned 2-DOF controller pairs F with a learned PID, \
                 and {}: set enabled = false or remove [feedforward]",
                GENERAL_LOOP
            ),
            f => f.clone().unwrap_or_default().build()?,
        })
    }

    /// `[comparison]`: the baselines (all three or none) and the laws.
    fn comparison_parts(
        &self,
    ) -> Result<(
        Option<fbilc::experiment::ComparisonSettings>,
        Vec<learning::LawSpec>,
    )> {
        match &self.comparison {
            Some(c) => Ok((c.build()?, c.laws.clone().unwrap_or_default())),
            None => Ok((None, Vec::new())),
        }
    }

    pub fn build(self, default_name: &str, origin: &str, resolved: String) -> Result<Loaded> {
        self.check_text()?;
        let studies = studies::studies(
            self.noise.as_ref(),
            self.step_disturbance.as_ref(),
            self.uncertainty.as_ref(),
            self.saturation_study.as_ref(),
        );
        let (comparison, compared) = self.comparison_parts()?;
        let compared = compared.as_slice();
        // Without [fit], the constrained fit with margins (a learned PID
        // that is safe by default); the literal fit (3.17) is always computed.
        let fit = match &self.fit {
            Some(f) => f.build()?,
            None => FitSettings::recommended(),
        };
        let (nominal, model_description, identified_plant) = self.nominal_model()?;
        let (actual, actual_description) = match &self.actual_model {
            Some(m) => {
                let (a, d) = m.build("[actual_model]")?;
                (a, Some(d))
            }
            None => (nominal.clone(), None),
        };
        let pid = self.pid_gains()?;
        let (controller, loop_form) = self.loop_parts(nominal.ts())?;
        let input_loop = loop_form.injection == fbilc::plant::closed_loop::Injection::Input
            && loop_form.continuous.is_none();
        let (actuator, constraints) = self.drive(pid)?;
        let reference = self
            .reference
            .build(nominal.ts())
            .with_context(|| self.section_of("reference", "[reference]"))?;
        let weights = self.weights()?;
        let u0 = self.u0(&reference, nominal.ts())?;
        let memory_budget = self.memory_budget()?;
        // The count and the names first: a task's trajectory may read a
        // file, and its errors name the task.
        fbilc::experiment::check_task_count(self.tasks.len()).map_err(|e| at("tasks", e))?;
        let tasks = self
            .tasks
            .iter()
            .enumerate()
            .map(|(i, t)| {
                fbilc::experiment::check_task_name(&t.name)
                    .map_err(|e| at(&format!("tasks[{i}]"), e))?;
                let trajectory = t.trajectory(nominal.ts()).with_context(|| {
                    self.section_of(&format!("tasks[{i}]"), &format!("task `{}`", t.name))
                })?;
                Ok(Task {
                    name: t.name.clone(),
                    trajectory,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let task_names: Vec<String> = tasks.iter().map(|t| t.name.clone()).collect();
        let (feedforward, relearn_tasks) =
            self.feedforward_settings(controller.as_ref(), comparison.is_some())?;
        let experiment = Experiment {
            nominal,
            actual,
            pid,
            actuator,
            reference,
            weights,
            trials: self.learning.trials,
            u0,
            tasks,
            fit,
            comparison,
            backend: self.learning.backend_choice(),
            memory_budget: Some(memory_budget),
            feedforward,
            relearn_tasks,
            constraints,
            guard: self.learning.guard(input_loop)?,
            law: self.learning.law(compared)?,
            law_comparison: self.learning.compared_laws(compared)?,
            controller,
            loop_form,
        }
        .check()
        .map_err(|e| self.blame(e, &task_names))?;
        let studies = studies
            .check(&experiment)
            .map_err(|e| self.blame(e, &task_names))?;
        let measured = self
            .measured_response
            .as_ref()
            .map(|m| m.analyse(&experiment))
            .transpose()?;
        let log_tolerance = self.log_tolerance(&experiment)?;
        let resolved = match &identified_plant {
            Some(p) => identified::with_model(&resolved, p)?,
            None => resolved,
        };
        Ok(Loaded {
            origin: origin.to_string(),
            // The file stem is a path's part: shown escaped if it breaks the rule.
            name: self
                .name
                .unwrap_or_else(|| crate::text::escape(default_name)),
            paper: self.paper,
            units: self.units.clone().unwrap_or_default(),
            description: self.description.unwrap_or_default(),
            model_description,
            actual_description,
            studies,
            experiment,
            log_tolerance,
            task_names,
            measured,
            resolved,
            identified_plant,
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
    let comparison = builtin(PAPER_COMPARISON, "paper-comparison")?
        .experiment
        .comparison;
    let mut exp = loaded.experiment.into_inner();
    exp.comparison = comparison;
    loaded.experiment = exp.check()?;
    // Beyond the paper: what a drive limit at 70 % of the peak input does.
    loaded.studies.saturation = Some(fbilc::robust::SaturationStudy::paper());
    loaded.studies = loaded.studies.check(&loaded.experiment)?;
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

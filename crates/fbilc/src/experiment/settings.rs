//! What an experiment is made of, and its one check.
//!
//! [`Experiment`] holds settings as a user writes them; [`Experiment::check`]
//! applies every rule once (sample times, trial lengths, weights, limits,
//! fits, baselines, tasks) and returns a [`CheckedExperiment`], the only
//! input the pipeline, the studies and the rig workflow take. An error names
//! the field it concerns by its path in these structs (`fit.compare[1]`,
//! `tasks[2]`, `actuator`), so a face can translate it to its own keys.

use crate::baselines::{IftSettings, PidIlcSettings};
use crate::error::{check_count, check_samples, check_trials};
use crate::error::{check_finite, check_len, Error, Result};
use crate::fit::feedforward::FeedforwardSettings;
use crate::fit::{FitConstraints, FitOptions};
use crate::ilc::{Backend, Constraints, NoilcWeights};
use crate::plant::closed_loop::Injection;
use crate::plant::{
    Actuator, ClosedLoop, ContinuousSs, Controller, DiscreteSs, PidGains, Trajectory,
};

/// A named reference to run controllers on without learning.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    /// Name used in reports and in the faces' file names (`known`,
    /// `varying_yr1`, ...): see [`check_task_name`].
    pub name: String,
    /// The reference.
    pub trajectory: Trajectory,
}

/// The longest task name, in characters.
pub const TASK_NAME_MAX: usize = 64;

/// The most tasks an experiment holds: each is a simulated run of every
/// controller (and, with relearning, a learning run), so thousands of them
/// are a batch job for a script, not one experiment.
pub const MAX_TASKS: usize = 100;

/// Errors unless an experiment's `n` tasks are at most [`MAX_TASKS`].
pub fn check_task_count(n: usize) -> Result<()> {
    check_count(
        "tasks",
        n,
        MAX_TASKS,
        "each task is a run of every controller",
    )
}

/// Errors unless `name` is a task name: 1 to [`TASK_NAME_MAX`] ASCII
/// letters, digits, `_`, `-` and `.`, starting with a letter, a digit or
/// `_`. A task name becomes part of file names (`fig6_NAME.csv`), so it can
/// never name a folder, climb out of one, hide a file or start an option.
pub fn check_task_name(name: &str) -> Result<()> {
    let invalid = |reason: String| {
        Err(Error::InvalidParameter {
            name: "name",
            reason,
        })
    };
    let allowed = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.');
    if name.is_empty() {
        return invalid("is empty; a task name is 1 to 64 of A-Z a-z 0-9 _ - .".into());
    }
    if name.chars().count() > TASK_NAME_MAX {
        return invalid(format!(
            "has {} characters, over the limit of {TASK_NAME_MAX}",
            name.chars().count()
        ));
    }
    if let Some((i, c)) = name.chars().enumerate().find(|(_, c)| !allowed(*c)) {
        return invalid(format!(
            "character {} is U+{:04X}; a task name is 1 to 64 of A-Z a-z 0-9 _ - . \
             (it is part of file names)",
            i + 1,
            c as u32
        ));
    }
    if name.starts_with(['-', '.']) {
        return invalid("starts with `-` or `.`; start it with a letter, a digit or `_`".into());
    }
    Ok(())
}

/// Everything Algorithm 1 and 2 need, plus the tasks to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// The model the learner lifts (2.9).
    pub nominal: DiscreteSs,
    /// The plant that is actually run (equal to `nominal` unless studying mismatch).
    pub actual: DiscreteSs,
    /// The initial PID. With a filtered-PID `controller`, [`Experiment::check`]
    /// sets it to that controller's parallel gains ([`crate::plant::PidFamily`]):
    /// the learned PIDs' starting point.
    pub pid: PidGains,
    /// The drive's limits and the PID's anti-windup, for every loop of the
    /// experiment (`None`: an unlimited drive).
    pub actuator: Option<Actuator>,
    /// The known task that is learned.
    pub reference: Trajectory,
    /// NOILC weights.
    pub weights: NoilcWeights,
    /// `kappa`, the number of learning trials after trial 0.
    pub trials: usize,
    /// `u_0^ff(0..N-1)`; `None` means zero.
    pub u0: Option<Vec<f64>>,
    /// Tasks on which the initial and learned PIDs are run.
    pub tasks: Vec<Task>,
    /// How the learned PID is fitted besides the literal (3.17).
    pub fit: FitSettings,
    /// The Section 5.3 baselines to run, if any.
    pub comparison: Option<ComparisonSettings>,
    /// The NOILC backend.
    pub backend: Backend,
    /// Refuse a learner or a study that would need more bytes than this
    /// (`None`: no limit).
    pub memory_budget: Option<u64>,
    /// The learned feedforward `F` and the 2-DOF controller, if wanted.
    pub feedforward: Option<FeedforwardSettings>,
    /// Also run NOILC on every task with a new part for `trials` trials
    /// (what relearning would reach; the upper reference for transfer).
    pub relearn_tasks: bool,
    /// Whether the updates keep the drive's limits (`actuator`,
    /// [`crate::ilc::constrained`]).
    pub constraints: Constraints,
    /// How learning guards against a wrong model and a noisy sensor
    /// ([`crate::ilc::guard`]; [`GuardSettings::paper`]: plain NOILC).
    pub guard: crate::ilc::guard::GuardSettings,
    /// A classic law in place of NOILC's update (`None`: NOILC (3.5);
    /// [`crate::ilc::laws`]). The guard and the constraints act on NOILC
    /// only.
    pub law: Option<crate::ilc::laws::Law>,
    /// The feedback controller when it is not the PID `pid` (`None`: the
    /// paper's PID (2.5) with `pid`'s gains).
    pub controller: Option<Controller>,
    /// How the loop is closed ([`LoopForm::default`]: the paper's sampled
    /// loop with the learned signal at the plant input).
    pub loop_form: LoopForm,
    /// Laws to run side by side on the same loop and trials (`None`: NOILC
    /// (3.5)); empty: no comparison ([`super::compare_laws`]).
    pub law_comparison: Vec<Option<crate::ilc::laws::Law>>,
}

/// How the loop is closed beyond the paper's.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LoopForm {
    /// Where the learned signal enters.
    pub injection: Injection,
    /// For a loop closed in continuous time, the continuous nominal and
    /// actual plants (`nominal` and `actual` are then their ZOH).
    pub continuous: Option<Box<(ContinuousSs, ContinuousSs)>>,
}

/// Which fits to compute after learning. The literal fit (3.17) is always
/// computed and reported as measured.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FitSettings {
    /// The stability-constrained fit ([`crate::fit::constrained`]), if wanted.
    pub constrained: Option<FitConstraints>,
    /// Ridge and sample weights of the constrained fit.
    pub options: FitOptions,
    /// Further constraint sets to compare (same options).
    pub compare: Vec<FitConstraints>,
    /// Also compute the model-based reference PID that minimises the known
    /// task's tracking RMSE directly under the same constraints.
    pub model_based_reference: bool,
}

impl FitSettings {
    /// The constraints fbilc recommends when an experiment names none:
    /// closed-loop spectral radius `<= 0.995`, gain margin `>= 2`, phase
    /// margin `>= 30` deg (a robust loop, not only a stable one: a radius
    /// bound alone can leave GM 1.01 and PM 1 deg).
    pub fn recommended() -> Self {
        Self {
            constrained: Some(FitConstraints {
                rho_max: 0.995,
                gain_margin_min: Some(2.0),
                phase_margin_min_deg: Some(30.0),
                ..FitConstraints::default()
            }),
            ..Self::default()
        }
    }
}

/// Settings of the Section 5.3 baselines ([`crate::baselines`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComparisonSettings {
    /// Iterative feedback tuning.
    pub ift: IftSettings,
    /// 2-DOF IFT.
    pub dl_ift: IftSettings,
    /// Norm-optimal PID-type ILC (its trials are the experiment's `trials`).
    pub pid_ilc: PidIlcSettings,
}

impl ComparisonSettings {
    /// Checks every method's settings; the error names the method's field
    /// (`ift`, `dl_ift`, `pid_ilc`).
    pub fn check(self) -> Result<Self> {
        Ok(Self {
            ift: self.ift.check().map_err(|e| e.in_field("ift"))?,
            dl_ift: self.dl_ift.check().map_err(|e| e.in_field("dl_ift"))?,
            pid_ilc: self.pid_ilc.check().map_err(|e| e.in_field("pid_ilc"))?,
        })
    }
}

/// An experiment whose every setting passed [`Experiment::check`], with
/// what the check derived once: the sampled reference, the initial
/// feedforward, and the nominal and actual loops behind the drive's limits.
/// Only `check` makes one, so nothing downstream checks again.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedExperiment {
    exp: Experiment,
    y_d: Vec<f64>,
    u0: Vec<f64>,
    nominal: ClosedLoop,
    actual: ClosedLoop,
}

impl std::ops::Deref for CheckedExperiment {
    type Target = Experiment;
    fn deref(&self) -> &Experiment {
        &self.exp
    }
}

impl CheckedExperiment {
    /// The settings.
    pub fn experiment(&self) -> &Experiment {
        &self.exp
    }

    /// The settings, to change and check again.
    pub fn into_inner(self) -> Experiment {
        self.exp
    }

    /// Sample time, seconds.
    pub fn ts(&self) -> f64 {
        self.exp.nominal.ts()
    }

    /// Trial length `N` (samples `t = 0..N`).
    pub fn n(&self) -> usize {
        self.y_d.len() - 1
    }

    /// The known task sampled, `y_d(0..N)`.
    pub fn y_d(&self) -> &[f64] {
        &self.y_d
    }

    /// The initial feedforward `u_0^ff(0..N-1)` (zero unless given).
    pub fn u0(&self) -> &[f64] {
        &self.u0
    }

    /// The nominal model under the initial PID, behind the drive's limits.
    pub fn nominal_loop(&self) -> &ClosedLoop {
        &self.nominal
    }

    /// The actual plant under the initial PID, behind the drive's limits.
    pub fn actual_loop(&self) -> &ClosedLoop {
        &self.actual
    }
}

impl Experiment {
    /// Checks every setting once, before any work: the plants share one
    /// sample time, the PID and the limits are valid (and the limits
    /// reachable from rest), the reference and every task sample to whole
    /// trials at it, `N` and the trial count are within
    /// [`crate::error::MAX_SAMPLES`] and [`crate::error::MAX_TRIALS`],
    /// the weights fit `N`, `u0` has `N` finite values, and the fit,
    /// baseline and feedforward settings are valid; constrained learning
    /// needs limits. Errors name the field ([`Error::Setting`]).
    pub fn check(self) -> Result<CheckedExperiment> {
        let ts = self.nominal.ts();
        self.actual
            .check_same_ts(ts)
            .map_err(|e| e.in_field("actual"))?;
        let pid = self.pid.check().map_err(|e| e.in_field("pid"))?;
        let actuator = self
            .actuator
            .map(|a| a.check().and_then(|a| a.check_start(ts).map(|_| a)))
            .transpose()
            .map_err(|e| e.in_field("actuator"))?;
        let n = self
            .reference
            .samples(ts)
            .and_then(|n| check_samples(n).map(|_| n))
            .map_err(|e| e.in_field("reference"))?;
        check_trials(self.trials).map_err(|e| e.in_field("trials"))?;
        // The learning run's records alone, before the reference is sampled.
        super::budget::check_records(n, self.memory_budget)?;
        self.weights
            .validate(n)
            .map_err(|e| e.in_field("weights"))?;
        let u0 = match &self.u0 {
            Some(u0) => {
                check_len("initial feedforward u_0", u0, n)
                    .and_then(|_| check_finite("initial feedforward u_0", u0))
                    .map_err(|e| e.in_field("u0"))?;
                u0.clone()
            }
            None => vec![0.0; n],
        };
        check_task_count(self.tasks.len()).map_err(|e| e.in_field("tasks"))?;
        let mut names = std::collections::BTreeSet::new();
        for (i, t) in self.tasks.iter().enumerate() {
            check_task_name(&t.name).map_err(|e| e.in_field(format!("tasks[{i}]")))?;
            if !names.insert(t.name.as_str()) {
                return Err(Error::InvalidParameter {
                    name: "name",
                    reason: format!(
                        "two tasks are named `{}`; task names must be unique",
                        t.name
                    ),
                }
                .in_field(format!("tasks[{i}]")));
            }
            t.trajectory
                .samples(ts)
                .and_then(|n| check_samples(n).map(|_| n))
                .map_err(|e| e.in_field(format!("tasks[{i}]")))?;
        }
        self.check_fit(n)?;
        if let Some(c) = self.comparison {
            c.check().map_err(|e| e.in_field("comparison"))?;
        }
        if let Some(f) = &self.feedforward {
            f.check().map_err(|e| e.in_field("feedforward"))?;
        }
        if self.constraints == Constraints::Exact && actuator.is_none() {
            return Err(Error::InvalidParameter {
                name: "constraints",
                reason: "Constraints::Exact keeps the drive's limits, and the experiment has none \
                         (Experiment::actuator is None)"
                    .into(),
            });
        }
        let y_d = self
            .reference
            .sample(ts)
            .map_err(|e| e.in_field("reference"))?;
        let (nominal, actual) = self.loops(pid, actuator)?;
        // A filtered PID's gains are the learned PIDs' starting point.
        let pid = if self.controller.is_some() {
            nominal.family_gains().unwrap_or(pid)
        } else {
            pid
        };
        if let Some(law) = &self.law {
            if self.constraints == Constraints::Exact {
                return Err(Error::InvalidParameter {
                    name: "constraints",
                    reason: format!(
                        "keeps the drive's limits in NOILC's update; law {} has no constrained \
                         form (use constraints none, or law noilc)",
                        law.name()
                    ),
                }
                .in_field("law"));
            }
            crate::ilc::laws::check_law(&nominal.linear(), n, law)
                .map_err(|e| e.in_field("law"))?;
        }
        for (i, law) in self.law_comparison.iter().enumerate() {
            if let Some(law) = law {
                crate::ilc::laws::check_law(&nominal.linear(), n, law)
                    .map_err(|e| e.in_field(format!("law_comparison[{i}]")))?;
            }
        }
        if let Some(a) = actuator.as_ref().filter(|a| a.rate_max.is_some()) {
            // Learning, constrained or not, needs a reference the rate limit
            // can follow.
            let rdeg = nominal
                .relative_degree(n)
                .map_err(|e| e.in_field("nominal"))?;
            crate::ilc::constrained::check_reachable(&self.nominal, a, &y_d, rdeg)
                .map_err(|e| e.in_field("actuator"))?;
        }
        let checked = CheckedExperiment {
            exp: Experiment {
                pid,
                actuator,
                ..self
            },
            y_d,
            u0,
            nominal,
            actual,
        };
        checked.check_budget()?;
        Ok(checked)
    }

    /// The nominal and actual loops behind the drive's limits; a loop other
    /// than the paper's is checked too ([`Experiment::check_general_loop`]).
    fn loops(&self, pid: PidGains, actuator: Option<Actuator>) -> Result<(ClosedLoop, ClosedLoop)> {
        let controller = self.controller.clone().unwrap_or(Controller::Pid(pid));
        let loop_of = |plant: &DiscreteSs, cont: Option<&ContinuousSs>, field: &str| {
            let l = ClosedLoop::with_controller(plant.clone(), controller.clone())
                .map_err(|e| e.in_field(field))?
                .with_injection(self.loop_form.injection);
            let l = match cont {
                Some(p) => l
                    .with_continuous_feedback(p.clone())
                    .map_err(|e| e.in_field(field))?,
                None => l,
            };
            l.with_actuator(actuator).map_err(|e| e.in_field(field))
        };
        let cont = self.loop_form.continuous.as_deref();
        let nominal = loop_of(&self.nominal, cont.map(|c| &c.0), "nominal")?;
        let actual = loop_of(&self.actual, cont.map(|c| &c.1), "actual")?;
        if !self.is_paper_loop() {
            self.check_general_loop(nominal.family_gains().is_some())?;
            nominal
                .linear()
                .require_stable()
                .map_err(|e| e.in_field("controller"))?;
        }
        Ok((nominal, actual))
    }

    /// Whether the loop is the paper's: its PID (2.5), sampled, learning at
    /// the plant input. Only such a loop has PID gains to learn (Algorithm
    /// 2) and to tune by the baselines.
    pub fn is_paper_loop(&self) -> bool {
        self.controller.is_none()
            && self.loop_form.injection == Injection::Input
            && self.loop_form.continuous.is_none()
    }

    /// Whether the loop learns a PID (Algorithm 2): the paper's PID or a
    /// filtered PID ([`crate::plant::PidFamily`]), sampled, learning at the
    /// plant input. Any other loop learns its feedforward only.
    pub fn learns_pid(&self) -> bool {
        self.loop_form.injection == Injection::Input
            && self.loop_form.continuous.is_none()
            && self
                .controller
                .as_ref()
                .is_none_or(|c| crate::plant::PidFamily::gains_of(c).is_some())
    }

    /// What a loop other than the paper's cannot run, refused by field
    /// (`learns_pid`: a filtered PID's loop, which learns its gains).
    fn check_general_loop(&self, learns_pid: bool) -> Result<()> {
        let refuse = |field: &'static str, what: &str| {
            Err(Error::InvalidParameter {
                name: field,
                reason: format!(
                    "{what}, which needs the paper's PID (2.5) in a sampled loop with the \
                     learned signal at the plant input; {}",
                    if learns_pid {
                        "this loop's controller is a filtered PID"
                    } else {
                        "this loop learns its feedforward only"
                    }
                ),
            })
        };
        if self.comparison.is_some() {
            return refuse("comparison", "the Section 5.3 baselines tune a PID's gains");
        }
        if learns_pid {
            return Ok(());
        }
        if self.feedforward.is_some() {
            return refuse(
                "feedforward",
                "the learned 2-DOF controller pairs the feedforward F with a learned PID",
            );
        }
        if self.relearn_tasks {
            return refuse("relearn_tasks", "relearning on tasks compares learned PIDs");
        }
        let general_injection =
            self.loop_form.injection != Injection::Input || self.loop_form.continuous.is_some();
        if general_injection && self.constraints == Constraints::Exact {
            return Err(Error::InvalidParameter {
                name: "constraints",
                reason: "the constrained update models the plant input as the learned signal \
                         plus a sampled controller's output; with reference injection or \
                         continuous feedback use constraints none"
                    .into(),
            });
        }
        if general_injection && self.guard.model != crate::ilc::guard::ModelMode::Given {
            return Err(Error::InvalidParameter {
                name: "model",
                reason: "the adaptive plant correction models P0 f / (1 + C P0 f), a sampled \
                         loop learning at the plant input; with reference injection or \
                         continuous feedback use model = \"given\""
                    .into(),
            });
        }
        Ok(())
    }

    fn check_fit(&self, n: usize) -> Result<()> {
        if let Some(c) = self.fit.constrained {
            c.check().map_err(|e| e.in_field("fit.constrained"))?;
            for (i, c) in self.fit.compare.iter().enumerate() {
                c.check()
                    .map_err(|e| e.in_field(format!("fit.compare[{i}]")))?;
            }
            let options = self.fit.options.clone().check();
            let options = options.and_then(|o| match &o.sample_weights {
                Some(w) => check_len("sample weights (j = 1..N)", w, n),
                None => Ok(()),
            });
            options.map_err(|e| e.in_field("fit.options"))?;
        }
        Ok(())
    }
}

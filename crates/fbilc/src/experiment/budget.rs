//! One memory budget for everything an experiment makes long.
//!
//! [`CheckedExperiment::memory_estimate`] adds up, before anything is
//! allocated, the bytes each part of [`super::run_experiment`] holds at
//! once: the learner and the learning run's records (Algorithm 1), the fits
//! of the learned trial (Algorithm 2), the baselines, and every task (each
//! controller's run, kept for the figures, and relearning on it). The
//! studies add theirs ([`crate::robust::Studies::memory_estimate`]) and a
//! face its output buffers ([`MemoryEstimate::add`]); [`MemoryEstimate::check`]
//! then refuses a run over `Experiment::memory_budget` with
//! [`Error::MemoryBudget`] naming the largest part.
//!
//! The counts are of the buffers the code allocates (signals of `N + 1`
//! doubles), summed although some phases end before others start, plus
//! [`BASE_BYTES`] for the process itself: an upper bound. A test runs the
//! command line at three trial lengths and checks that the estimate is at
//! least the measured peak resident memory and at most twice it
//! (`crates/fbilc-cli/tests/hostile/v2.rs`, `the_memory_estimate_bounds_the_peak`).

use super::settings::CheckedExperiment;
use crate::error::{Error, Result};
use crate::ilc::backend::{learner_bytes, run_bytes, RECORD_SIGNALS};
use crate::ilc::{Backend, Constraints};

/// The process itself: code, the thread pool's stacks, the allocator's
/// arenas (measured: 20 to 30 MiB for a run of a few hundred samples).
pub const BASE_BYTES: u64 = 40 << 20;

/// The fewest bytes any run holds per sample: its trial records
/// ([`run_bytes`]) and the smallest learner's gains. A face bounds what it
/// reads by it (a reference file's rows).
pub const MIN_BYTES_PER_SAMPLE: u64 = 256;

/// Bytes per sample the fits of the learned trial hold at once: the PID
/// regression (3 columns) and its QR, the constrained fit's weighted copy,
/// the feedforward fit's regressors (up to 16 columns for the longest
/// preview) and its hold-out simulations (two records).
const FIT_DOUBLES_PER_SAMPLE: u64 = 64;

/// Bytes per sample of the baselines (IFT and DL-IFT: gradient experiments
/// of three records each; PID-type ILC: its lifted run's records).
const BASELINE_RECORDS: u64 = 12;

/// Bytes of one trial record of `n + 1` samples (saturating).
pub fn record_bytes(n: usize) -> u64 {
    (n as u64 + 1).saturating_mul(RECORD_SIGNALS * 8)
}

/// Bytes of `k` signals of `n + 1` doubles (saturating).
pub fn signals_bytes(k: u64, n: usize) -> u64 {
    (n as u64 + 1).saturating_mul(k).saturating_mul(8)
}

/// The phases of a run, in order: a part of the estimate is held from one
/// phase to another ([`MemoryEstimate::add`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Phase {
    /// Algorithm 1: the learner and the trials.
    Learning,
    /// Algorithm 2: the fits of the learned trial.
    Fits,
    /// The baselines and the model-based reference.
    Baselines,
    /// Every controller on every task, and relearning on each.
    Tasks,
    /// The robustness studies.
    Studies,
    /// The faces' output files.
    Outputs,
}

/// One part of an estimate: what it is, its bytes, and the phases it is
/// held through (inclusive).
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    /// What it is, for messages.
    pub what: String,
    /// Bytes (saturating).
    pub bytes: u64,
    /// The first and the last phase it is held in.
    pub held: (Phase, Phase),
}

/// The bytes a run holds, part by part (see the module docs): the peak is
/// [`BASE_BYTES`] and the largest sum of the parts held in one phase.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MemoryEstimate {
    /// The parts, in the order they were added.
    pub parts: Vec<Part>,
}

impl MemoryEstimate {
    /// Adds a part held from phase `from` to phase `to`.
    pub fn add(&mut self, what: impl Into<String>, bytes: u64, from: Phase, to: Phase) {
        self.parts.push(Part {
            what: what.into(),
            bytes,
            held: (from, to),
        });
    }

    /// The bytes held in `phase`.
    pub fn in_phase(&self, phase: Phase) -> u64 {
        self.parts
            .iter()
            .filter(|p| p.held.0 <= phase && phase <= p.held.1)
            .fold(0u64, |a, p| a.saturating_add(p.bytes))
    }

    /// The peak: [`BASE_BYTES`] and the fullest phase (saturating).
    pub fn total(&self) -> u64 {
        use Phase::*;
        [Learning, Fits, Baselines, Tasks, Studies, Outputs]
            .iter()
            .map(|p| self.in_phase(*p))
            .max()
            .unwrap_or(0)
            .saturating_add(BASE_BYTES)
    }

    /// The largest part.
    pub fn largest(&self) -> Option<&Part> {
        self.parts.iter().max_by_key(|p| p.bytes)
    }

    /// Errors with [`Error::MemoryBudget`] when the total exceeds `budget`
    /// (`None`: no budget), naming the largest part.
    pub fn check(&self, budget: Option<u64>) -> Result<()> {
        match budget {
            Some(budget) if self.total() > budget => Err(Error::MemoryBudget {
                what: match self.largest() {
                    Some(p) => format!(
                        "the whole run (largest part: {}, {} MiB)",
                        p.what,
                        p.bytes >> 20
                    ),
                    None => "the whole run".into(),
                },
                bytes: self.total(),
                budget,
            }),
            _ => Ok(()),
        }
    }
}

/// Errors, naming `memory_budget`, when the learning run's records for `n`
/// samples alone exceed the budget: checked before the reference is
/// sampled.
pub fn check_records(n: usize, budget: Option<u64>) -> Result<()> {
    match budget {
        Some(budget) if run_bytes(n) > budget => Err(Error::MemoryBudget {
            what: format!("the learning run's records for N = {n} samples"),
            bytes: run_bytes(n),
            budget,
        }
        .in_field("memory_budget")),
        _ => Ok(()),
    }
}

impl CheckedExperiment {
    /// The learner first (its error names the way out: the Riccati
    /// backend), then everything the run holds; errors name
    /// `memory_budget`.
    pub(crate) fn check_budget(&self) -> Result<()> {
        crate::ilc::backend::check_learner_budget(
            self.backend,
            &self.weights,
            self.n(),
            self.nominal_loop().augmented().b_ff.len(),
            self.memory_budget,
        )
        .and_then(|_| self.memory_estimate().check(self.memory_budget))
        .map_err(|e| e.in_field("memory_budget"))
    }

    /// How many controllers run on every task: the initial PID, the literal
    /// fit, the constrained fit and its variants, the model-based
    /// reference, the 2-DOF controller and the baselines (an upper bound:
    /// a fit that fails runs nothing).
    pub fn task_controllers(&self) -> usize {
        let constrained = self
            .fit
            .constrained
            .map_or(0, |_| 1 + self.fit.compare.len());
        let model_based =
            usize::from(self.fit.constrained.is_some() && self.fit.model_based_reference);
        let two_dof = usize::from(self.feedforward.is_some());
        let baselines = if self.comparison.is_some() { 4 } else { 0 };
        2 + constrained + model_based + two_dof + baselines
    }

    /// The bytes [`super::run_experiment`] holds (see the module docs).
    pub fn memory_estimate(&self) -> MemoryEstimate {
        use Phase::*;
        let n = self.n();
        let states = self.nominal_loop().augmented().b_ff.len();
        let mut m = MemoryEstimate::default();
        m.add(
            format!("the learner for N = {n} samples"),
            learner_bytes(self.backend, &self.weights, n, states, self.constraints),
            Learning,
            Tasks,
        );
        // The solution keeps the first and the last record and the next
        // feedforward; the trial being run is one more record and the
        // runner's feedforwards and reference.
        m.add(
            format!("the learning run's first and last records (N = {n})"),
            record_bytes(n)
                .saturating_mul(2)
                .saturating_add(signals_bytes(1, n)),
            Learning,
            Outputs,
        );
        m.add(
            format!("the trial being run (N = {n})"),
            run_bytes(n).saturating_sub(record_bytes(n).saturating_mul(2)),
            Learning,
            Learning,
        );
        m.add(
            "the fits of the learned trial",
            signals_bytes(FIT_DOUBLES_PER_SAMPLE, n),
            Fits,
            Fits,
        );
        if self.comparison.is_some() || self.fit.model_based_reference {
            m.add(
                "the baselines and the model-based reference",
                record_bytes(n).saturating_mul(BASELINE_RECORDS),
                Baselines,
                Baselines,
            );
        }
        // The export (super::export): 2N Markov parameters, a reference and
        // two feedforwards of 2N samples, one record of 2N at a time; the
        // exported feedforward is kept for the outputs.
        m.add(
            format!("the exported feedforward's check (2N = {} samples)", 2 * n),
            record_bytes(2 * n).saturating_add(signals_bytes(4, 2 * n)),
            Tasks,
            Tasks,
        );
        m.add(
            "the exported feedforward",
            signals_bytes(1, n),
            Tasks,
            Outputs,
        );
        let controllers = self.task_controllers() as u64;
        let ts = self.ts();
        for t in &self.tasks {
            // Checked to sample within MAX_SAMPLES by Experiment::check.
            let nt = t.trajectory.samples(ts).unwrap_or(0);
            m.add(
                format!(
                    "task `{}` ({nt} samples, {controllers} controllers)",
                    t.name
                ),
                record_bytes(nt)
                    .saturating_add(signals_bytes(1, nt))
                    .saturating_mul(controllers)
                    .saturating_add(signals_bytes(1, nt)),
                Tasks,
                Outputs,
            );
            if self.relearn_tasks {
                // Relearning always takes the linear-time backend when it can.
                m.add(
                    format!("relearning on task `{}`", t.name),
                    learner_bytes(Backend::Auto, &self.weights, nt, states, Constraints::None)
                        .saturating_add(run_bytes(nt)),
                    Tasks,
                    Tasks,
                );
            }
        }
        m
    }
}

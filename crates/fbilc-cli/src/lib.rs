//! The library behind the `fbilc` command line: experiment files, the
//! between-trials rig workflow, `summary.json`, figures and the report.
//! The binary (`src/main.rs`) and the Python binding (`crates/fbilc-py`) are
//! thin faces over it; the numerics live in the `fbilc` crate.

#[macro_use]
pub mod out;
pub mod bench;
pub mod config;
pub mod figures;
pub mod fsio;
pub mod loop_figures;
pub mod plot;
pub mod report;
pub mod rig;
pub mod signals;
pub mod state;
pub mod studies;
pub mod summary;
pub mod trialcsv;

use anyhow::{Context, Result};

/// Runs an experiment file as `fbilc run` does (learning, fits, tasks and
/// its studies) and returns `summary.json`'s text, writing nothing.
pub fn summary_json(path: &std::path::Path) -> Result<String> {
    let loaded = config::ExperimentFile::load(path)?;
    let res = fbilc::experiment::run_experiment(&loaded.experiment, &mut ())
        .with_context(|| format!("{}: the learning run failed", loaded.origin))?;
    let study_results = studies::run(&loaded.experiment, &loaded.studies)
        .with_context(|| format!("{}: a robustness study failed", loaded.origin))?;
    let summary = summary::build(&loaded, &res, studies::summary(&study_results));
    Ok(serde_json::to_string_pretty(&summary)?)
}

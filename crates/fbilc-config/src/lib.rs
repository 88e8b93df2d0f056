//! fbilc's experiment files and the summary they produce, shared by the
//! command line (`crates/fbilc-cli`) and the Python binding
//! (`crates/fbilc-py`), so that neither re-implements the other and the
//! Python wheel carries no command-line machinery.
//!
//! - [`config`]: experiment files (TOML, `extends`, reference files) into
//!   the library's checked experiment and studies, errors named by key.
//! - [`summary`]: `summary.json`, the documented contract users script
//!   against.
//! - [`trialcsv`]: the CSV tables of references and logged trials.
//! - [`read`]: bounded reading of regular files.
//! - [`text`]: the rule for labels and names, and escaping for every sink.
//!
//! The numerics are the `fbilc` crate's; nothing here writes a file.

pub mod config;
pub mod read;
pub mod summary;
pub mod text;
pub mod trialcsv;

use anyhow::{Context, Result};

/// Runs an experiment file as `fbilc run` does (learning, fits, tasks and
/// its studies) and returns `summary.json`'s text, writing nothing.
pub fn summary_json(path: &std::path::Path) -> Result<String> {
    let loaded = config::ExperimentFile::load(path)?;
    let res = fbilc::experiment::run_experiment(&loaded.experiment, &mut ())
        .with_context(|| format!("{}: the learning run failed", loaded.origin))?;
    let studies = fbilc::robust::run_studies(&loaded.experiment, &loaded.studies, &())
        .map_err(|e| config::experiment_error(e, &loaded.task_names))
        .with_context(|| format!("{}: a robustness study failed", loaded.origin))?;
    let summary = summary::build(&loaded, &res, summary::studies::summary(&studies));
    Ok(serde_json::to_string_pretty(&summary)?)
}

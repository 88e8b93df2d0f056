//! `extends`: a file may start with `extends = "other.toml"` (a path
//! relative to the file; the shipped `paper-*.toml` names also resolve to the
//! built-in copies when a file is not on disk). The other file is read first
//! and this file's keys are laid over it: tables merge key by key, except a
//! table with a `kind` key (a model or a shape), which replaces the base's
//! whole; any other value (numbers, strings, arrays, arrays of tables such as
//! `[[tasks]]`) replaces the base's. Chains are followed up to 8 deep; a
//! cycle is an error.

use super::reference::inline_files;
use anyhow::{bail, Context, Result};
use std::path::Path;

/// The built-in Section 5.2 experiment, exactly as shipped in `configs/`.
pub const PAPER_NOMINAL: &str = include_str!("../../../../configs/paper-nominal.toml");
/// The shipped robustness configs; `reproduce` takes each one's study section.
pub const PAPER_NOISE: &str = include_str!("../../../../configs/paper-noise.toml");
pub const PAPER_STEP: &str = include_str!("../../../../configs/paper-step.toml");
pub const PAPER_UNCERTAINTY: &str = include_str!("../../../../configs/paper-uncertainty.toml");
pub const PAPER_COMPARISON: &str = include_str!("../../../../configs/paper-comparison.toml");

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

/// The reference files an experiment's chain inlined: `(key, path)` with
/// `key` the table (`reference`, `tasks[2]`), the files of a file before
/// those of its bases; errors about a reference name its file.
pub type ReferenceFiles = Vec<(String, String)>;

/// Parses `text` and applies its `extends` chain (see the module docs).
/// `dir` is the folder relative paths resolve in (`None`: built-ins only).
pub fn resolve(
    text: &str,
    origin: &str,
    dir: Option<&Path>,
) -> Result<(toml::Table, ReferenceFiles)> {
    let mut files = ReferenceFiles::new();
    // The budget the reference files are read within: the file's own
    // `[learning] memory_budget_mib` (the largest a base could set is the
    // machine's memory), else the default.
    let budget = toml::from_str::<toml::Table>(text)
        .ok()
        .and_then(|t| {
            t.get("learning")?
                .get("memory_budget_mib")?
                .as_integer()
                .and_then(|m| u64::try_from(m).ok())
        })
        .map_or(super::default_dense_budget(), |m| {
            m.saturating_mul(1 << 20).min(super::physical_memory())
        });
    let table = resolve_depth(text, origin, dir, &mut Vec::new(), &mut files, budget)?;
    Ok((table, files))
}

fn resolve_depth(
    text: &str,
    origin: &str,
    dir: Option<&Path>,
    chain: &mut Vec<String>,
    files: &mut ReferenceFiles,
    budget: u64,
) -> Result<toml::Table> {
    let mut table: toml::Table =
        toml::from_str(text).with_context(|| format!("{origin}: invalid experiment file"))?;
    inline_files(&mut table, dir, files, budget)
        .with_context(|| format!("{origin}: a reference file"))?;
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
    // Anything at the path is the user's file (a folder, a FIFO or a
    // symlink loop gets read_text's own error); only an absent one may be
    // a built-in base.
    let on_disk = dir
        .map(|d| d.join(&name))
        .filter(|p| std::fs::symlink_metadata(p).is_ok());
    let (base_text, base_origin, base_dir) = match on_disk {
        Some(p) => {
            let t = crate::read::read_text(&p, "experiment file", crate::read::CONFIG_CAP)?;
            let d = crate::read::parent_of(&p).to_path_buf();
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
    let mut base = resolve_depth(
        &base_text,
        &base_origin,
        base_dir.as_deref(),
        chain,
        files,
        budget,
    )?;
    merge(&mut base, table);
    Ok(base)
}

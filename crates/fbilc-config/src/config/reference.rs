//! `[reference]` and `[[tasks]]`: references from segments, values or a
//! CSV file (inlined as values when the experiment is read, so a resolved
//! experiment needs no file).

use anyhow::{anyhow, bail, Context, Result};
use fbilc::plant::{Shape, Trajectory};
use serde::Deserialize;
use std::path::{Path, PathBuf};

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
/// The most bytes a row of a reference file may take (`t,y_d` with two
/// numbers in full precision is under 50).
pub const REFERENCE_ROW_BYTES: u64 = 128;

/// The most rows a reference file may have for a run within `budget`
/// bytes: every sample of a run holds at least its trial records and the
/// learner's gains ([`fbilc::experiment::budget::MIN_BYTES_PER_SAMPLE`]).
pub fn max_reference_rows(budget: u64) -> usize {
    let rows = budget / fbilc::experiment::budget::MIN_BYTES_PER_SAMPLE;
    (rows.min(fbilc::error::MAX_SAMPLES as u64) as usize + 1).max(2)
}

/// The byte cap of a reference file of at most `rows` rows.
pub fn reference_byte_cap(rows: usize) -> u64 {
    (rows as u64)
        .saturating_mul(REFERENCE_ROW_BYTES)
        .saturating_add(64 << 10)
}

fn inline_reference_file(
    table: &mut toml::Table,
    key: &str,
    dir: Option<&Path>,
    files: &mut super::extends::ReferenceFiles,
    budget: u64,
    outputs: Option<&[String]>,
) -> Result<()> {
    let Some(file) = table.get("file").cloned() else {
        return Ok(());
    };
    let toml::Value::String(name) = file else {
        bail!("{key}.file: expected a file name (a string), found {file}");
    };
    for other in ["values", "segments", "sample_time"] {
        if table.contains_key(other) {
            bail!(
                "{key}: has both `file` and `{other}`; give exactly one of segments (with \
                 duration), values or file"
            );
        }
    }
    let path = match dir {
        Some(d) => d.join(&name),
        None => PathBuf::from(&name),
    };
    let origin = path.display().to_string();
    // Bounded before it is read, from its size: a run of more rows than
    // the memory budget can hold is refused without parsing them.
    let max_rows = max_reference_rows(budget);
    let cap = reference_byte_cap(max_rows);
    if let Ok(meta) = std::fs::metadata(&path) {
        if meta.is_file() && meta.len() > cap {
            bail!(
                "{key}.file: {origin} has {} bytes: over the {cap} bytes of the {max_rows} rows \
                 (at {REFERENCE_ROW_BYTES} bytes a row) that a run within the memory budget of \
                 {} MiB can hold",
                meta.len(),
                budget >> 20
            );
        }
    }
    let text = crate::read::read_text(&path, "reference file", cap)
        .with_context(|| format!("{key}.file"))?;
    // Several axes: a column per output, named as the model's outputs.
    let columns: Vec<&str> = match outputs {
        Some(names) => std::iter::once("t")
            .chain(names.iter().map(String::as_str))
            .collect(),
        None => vec!["t", "y_d"],
    };
    let csv =
        crate::trialcsv::parse(&text, &origin, &columns, &[], Some(max_rows)).map_err(|e| {
            // Only the row cap comes from the budget: say so with it.
            if e.to_string().contains("data rows expected") {
                e.context(format!(
                    "{key}.file: a run within the memory budget of {} MiB holds at most \
                     {max_rows} samples",
                    budget >> 20
                ))
            } else {
                e.context(format!("{key}.file"))
            }
        })?;
    let t = csv.column("t")?;
    if t.len() < 2 {
        bail!("{origin}: a reference needs at least 2 rows (t = 0..N)");
    }
    let spacing = t[1] - t[0];
    if spacing.is_nan() || spacing <= 0.0 {
        bail!("{origin}: line {}: t must increase", csv.lines[1]);
    }
    csv.check_time(spacing, &origin)?;
    table.remove("file");
    files.push((key.to_string(), origin.clone()));
    let array = |y: &[f64]| toml::Value::Array(y.iter().map(|v| toml::Value::Float(*v)).collect());
    let values = match outputs {
        Some(names) => toml::Value::Array(
            names
                .iter()
                .map(|n| csv.column(n).map(array))
                .collect::<Result<_>>()?,
        ),
        None => array(csv.column("y_d")?),
    };
    table.insert("values".into(), values);
    table.insert("sample_time".into(), toml::Value::Float(spacing));
    Ok(())
}

/// The largest measured frequency response read from a file, in rows.
pub const MAX_RESPONSE_ROWS: usize = 100_000;

/// `[measured_response] file`: the CSV's columns `f_hz, re, im, radius`
/// become the table's arrays (errors name the file and line).
fn inline_response_file(
    table: &mut toml::Table,
    dir: Option<&Path>,
    files: &mut super::extends::ReferenceFiles,
) -> Result<()> {
    let key = "measured_response";
    let Some(file) = table.get("file").cloned() else {
        return Ok(());
    };
    let toml::Value::String(name) = file else {
        bail!("{key}.file: expected a file name (a string), found {file}");
    };
    const COLUMNS: [&str; 4] = ["f_hz", "re", "im", "radius"];
    if let Some(other) = COLUMNS.iter().find(|c| table.contains_key(**c)) {
        bail!("{key}: has both `file` and `{other}`; give the file or the four arrays");
    }
    let path = match dir {
        Some(d) => d.join(&name),
        None => PathBuf::from(&name),
    };
    let origin = path.display().to_string();
    let cap = reference_byte_cap(MAX_RESPONSE_ROWS);
    let text = crate::read::read_text(&path, "measured response file", cap)
        .with_context(|| format!("{key}.file"))?;
    let csv = crate::trialcsv::parse(&text, &origin, &COLUMNS, &[], Some(MAX_RESPONSE_ROWS))
        .with_context(|| format!("{key}.file"))?;
    for c in COLUMNS {
        let values = csv.column(c)?;
        table.insert(
            c.into(),
            toml::Value::Array(values.iter().map(|v| toml::Value::Float(*v)).collect()),
        );
    }
    table.remove("file");
    files.push((key.to_string(), origin));
    Ok(())
}

/// Inlines the reference files of one file's tables (see
/// [`inline_reference_file`]), relative to that file's folder.
pub(super) fn inline_files(
    table: &mut toml::Table,
    dir: Option<&Path>,
    files: &mut super::extends::ReferenceFiles,
    budget: u64,
) -> Result<()> {
    let outputs = super::mimo::output_names(table)?;
    let outputs = outputs.as_deref();
    if let Some(toml::Value::Table(r)) = table.get_mut("reference") {
        inline_reference_file(r, "reference", dir, files, budget, outputs)?;
    }
    if let Some(toml::Value::Table(m)) = table.get_mut("measured_response") {
        inline_response_file(m, dir, files)?;
    }
    if let Some(toml::Value::Array(tasks)) = table.get_mut("tasks") {
        for (i, t) in tasks.iter_mut().enumerate() {
            if let toml::Value::Table(t) = t {
                inline_reference_file(t, &format!("tasks[{i}]"), dir, files, budget, outputs)?;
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
pub struct TaskSpec {
    pub name: String,
    pub duration: Option<f64>,
    pub segments: Option<Vec<SegmentSpec>>,
    pub file: Option<String>,
    pub values: Option<Vec<f64>>,
    pub sample_time: Option<f64>,
}

impl TaskSpec {
    pub(super) fn trajectory(&self, ts: f64) -> Result<Trajectory> {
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

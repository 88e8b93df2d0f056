//! The signals of a run, each written once: `signals.csv` (every signal of
//! the chosen trials), or above [`BINARY_ROWS`] rows `signals.npy` with the
//! small index `signals.index.csv`; and `feedforward.csv` (the learned
//! feedforward, in the format of the rig's `next_u_ff.csv`).
//!
//! ## Why `.npy` for long runs
//! A CSV of two trials of 10^6 samples is over 200 MB and most of the run's
//! time goes into formatting its numbers. `.npy` is numpy's own format: a
//! short text header and the raw little-endian `float64` values, read by
//! `numpy.load` in one call (and by pandas and polars from the array),
//! written here without any dependency. The array is stored column-major
//! (`fortran_order`), one signal after the other: columnar, like Parquet,
//! without Parquet's dependencies. The index CSV says which rows belong to
//! which trial and what each column is.

use anyhow::Result;
use fbilc::plant::TrialRecord;
use std::fmt::Write;
use std::path::Path;

use crate::config::Units;
use crate::fsio;

/// Above this many rows in all, the signals go to `signals.npy`.
pub const BINARY_ROWS: usize = 1_000_000;

/// Times `k Ts` written with the decimals the sample time has (at most 15),
/// so that `3.8` is written `3.80` at `Ts = 0.01`, never `3.8000000000000003`.
#[derive(Debug, Clone, Copy)]
pub struct TimeFormat {
    ts: f64,
    decimals: usize,
}

impl TimeFormat {
    /// The format for sample time `ts`: the fewest decimals that write `ts`
    /// itself exactly (to 1e-12 relative).
    pub fn new(ts: f64) -> Self {
        let decimals = (0..=15)
            .find(|&d| {
                let scaled = ts * 10f64.powi(d as i32);
                scaled.round() >= 1.0 && (scaled - scaled.round()).abs() <= 1e-9 * scaled
            })
            .unwrap_or(15);
        Self { ts, decimals }
    }

    /// `t = k Ts`.
    pub fn write(&self, out: &mut String, k: usize) {
        let _ = write!(out, "{:.*}", self.decimals, k as f64 * self.ts);
    }

    /// `t = k Ts` as a new string.
    pub fn format(&self, k: usize) -> String {
        let mut s = String::new();
        self.write(&mut s, k);
        s
    }
}

/// The signals of `trials`: `signals.csv`, or `signals.npy` and
/// `signals.index.csv` above [`BINARY_ROWS`] rows; returns the files written.
pub fn write_signals(
    dir: &Path,
    trials: &[(usize, &TrialRecord)],
    units: &Units,
    limited: bool,
) -> Result<Vec<String>> {
    let rows: usize = trials.iter().map(|(_, r)| r.len()).sum();
    if rows > BINARY_ROWS {
        write_npy(&dir.join("signals.npy"), trials, limited)?;
        write_index(&dir.join("signals.index.csv"), trials, units, limited)?;
        Ok(vec!["signals.npy".into(), "signals.index.csv".into()])
    } else {
        write_csv(&dir.join("signals.csv"), trials, units, limited)?;
        Ok(vec!["signals.csv".into()])
    }
}

/// The signals of a record, in the order of the files' columns.
fn columns(r: &TrialRecord, limited: bool) -> Vec<&[f64]> {
    let mut c: Vec<&[f64]> = vec![&r.y_d, &r.y, &r.e, &r.u_ff, &r.u_fb, &r.u];
    if limited {
        c.push(&r.u_applied);
    }
    c
}

fn names(limited: bool) -> &'static [&'static str] {
    if limited {
        &["y_d", "y", "e", "u_ff", "u_fb", "u", "u_applied"]
    } else {
        &["y_d", "y", "e", "u_ff", "u_fb", "u"]
    }
}

/// `signals.csv`: a units comment, then `trial,t,y_d,y,e,u_ff,u_fb,u` with
/// one row per sample `t = 0..N` of each trial, `u = u_ff + u_fb` exactly
/// as the controller commanded it. With actuator limits (`limited`) a last
/// column `u_applied` holds what the drive applied. Numbers in Rust's
/// shortest round-trip form.
fn write_csv(
    path: &Path,
    trials: &[(usize, &TrialRecord)],
    units: &Units,
    limited: bool,
) -> Result<()> {
    fsio::atomic_write_with(path, "output file", |out| {
        // One line at a time into a reused buffer, streamed to the file.
        let mut s = String::new();
        writeln!(s, "{}", units.csv_comment())?;
        s.push_str("trial,t,");
        s.push_str(&names(limited).join(","));
        s.push('\n');
        out.write_all(s.as_bytes())?;
        for (k, r) in trials {
            let time = TimeFormat::new(r.ts);
            let cols = columns(r, limited);
            for i in 0..r.len() {
                s.clear();
                write!(s, "{k},")?;
                time.write(&mut s, i);
                for c in &cols {
                    write!(s, ",{}", c[i])?;
                }
                s.push('\n');
                out.write_all(s.as_bytes())?;
            }
        }
        Ok(())
    })
}

/// `signals.npy`: `float64`, shape `(rows, columns)`, column-major; the
/// trials' rows one after the other, the columns of [`names`].
fn write_npy(path: &Path, trials: &[(usize, &TrialRecord)], limited: bool) -> Result<()> {
    let rows: usize = trials.iter().map(|(_, r)| r.len()).sum();
    let ncols = names(limited).len();
    fsio::atomic_write_with(path, "output file", |out| {
        out.write_all(&npy_header(rows, ncols))?;
        let mut buf = Vec::with_capacity(8 << 16);
        for c in 0..ncols {
            for (_, r) in trials {
                for v in columns(r, limited)[c] {
                    buf.extend_from_slice(&v.to_le_bytes());
                    if buf.len() >= 8 << 16 {
                        out.write_all(&buf)?;
                        buf.clear();
                    }
                }
            }
        }
        out.write_all(&buf)?;
        Ok(())
    })
}

/// The `.npy` format 1.0 header of a column-major `float64` array: magic,
/// version, the header's length and a Python dict literal, padded with
/// spaces and a newline to a multiple of 64 bytes.
pub fn npy_header(rows: usize, cols: usize) -> Vec<u8> {
    let dict = format!("{{'descr': '<f8', 'fortran_order': True, 'shape': ({rows}, {cols}), }}");
    let unpadded = 10 + dict.len() + 1;
    let total = unpadded.div_ceil(64) * 64;
    let mut h = b"\x93NUMPY\x01\x00".to_vec();
    h.extend_from_slice(&((total - 10) as u16).to_le_bytes());
    h.extend_from_slice(dict.as_bytes());
    h.resize(total - 1, b' ');
    h.push(b'\n');
    h
}

/// `signals.index.csv`: what `signals.npy` holds (a comment naming the
/// columns and their units), then `trial,first_row,rows,ts`: the rows of
/// each trial, `t = (row - first_row) ts`.
fn write_index(
    path: &Path,
    trials: &[(usize, &TrialRecord)],
    units: &Units,
    limited: bool,
) -> Result<()> {
    let mut s = String::new();
    writeln!(
        s,
        "# signals.npy: numpy .npy, float64, shape (rows, {}), column-major (numpy.load reads it); columns {}",
        names(limited).len(),
        names(limited).join(", ")
    )?;
    writeln!(s, "{}", units.csv_comment())?;
    s.push_str("trial,first_row,rows,ts\n");
    let mut first = 0;
    for (k, r) in trials {
        writeln!(s, "{k},{first},{},{}", r.len(), r.ts)?;
        first += r.len();
    }
    fsio::atomic_write(path, s.as_bytes(), "output file")
}

/// `feedforward.csv`: `# fbilc feedforward for trial K; experiment FP`, a
/// units comment, then `t,u_ff` for `t = 0..N-1`: what the learner proposes
/// for the trial after the run (`trial` = the run's trial count), to load on
/// a drive as the rig's `next_u_ff.csv` is.
pub fn write_feedforward(
    path: &Path,
    export: &fbilc::experiment::ExportedFeedforward,
    ts: f64,
    trial: usize,
    fingerprint: &str,
    units: &Units,
    actuator: Option<&fbilc::plant::Actuator>,
) -> Result<()> {
    let tag = format!("# fbilc feedforward for trial {trial}; experiment {fingerprint}");
    let notes: Vec<String> = [
        held_note(export, ts, units),
        limit_note(&export.u_ff, actuator, units).map(|n| format!("WARNING: {n}")),
    ]
    .into_iter()
    .flatten()
    .collect();
    write_uff(path, &tag, &notes, &export.u_ff, ts, units)
}

/// A feedforward that leaves the drive's limits, said in one line (`None`:
/// it keeps them, or there are none): the drive would clip it, so the trial
/// it is for is not the one it was learned for.
pub fn limit_note(
    u_ff: &[f64],
    actuator: Option<&fbilc::plant::Actuator>,
    units: &Units,
) -> Option<String> {
    let a = actuator?;
    let lo = u_ff.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = u_ff.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let tol = fbilc::plant::CLIP_TOL * a.u_max.abs().max(a.u_min.abs()).max(1.0);
    (hi > a.u_max + tol || lo < a.u_min - tol).then(|| {
        format!(
            "this feedforward reaches {lo:.6}..{hi:.6}{}, outside the drive's limits [{}, {}]: the drive clips \
             it before the PID adds anything; learn with [learning] constraints = \"exact\" to keep the limits",
            units.inp(),
            a.u_min,
            a.u_max
        )
    })
}

/// What the export did about NOILC's terminal region and why, one line
/// (`None`: the region is empty).
pub fn held_note(
    export: &fbilc::experiment::ExportedFeedforward,
    ts: f64,
    units: &Units,
) -> Option<String> {
    let k = export.terminal_from?;
    let time = TimeFormat::new(ts);
    let n = export.u_ff.len();
    let rmse = |v: Option<f64>| v.map_or("diverged".into(), |v| format!("{v:.4e}"));
    let what = if export.held {
        format!(
            "held at u_ff({}) = {:.6}{}",
            k - 1,
            export.u_ff[k],
            units.inp()
        )
    } else {
        "NOT held (holding did worse when the drive goes on): use them within the trial only".into()
    };
    Some(format!(
        "samples {k}..{} (t = {}..{} {}) {what}; the trial sees under a tenth of their effect on y ({:.4} of it \
         for the last learned sample), so NOILC cannot learn them: their learned values are its terminal effect; \
         RMSE through the model, learned against held: {} and {} on the known task, {} and {} when the reference \
         and the feedforward hold their last values after the trial",
        n - 1,
        time.format(k),
        time.format(n - 1),
        units.time,
        export.last_share,
        rmse(export.rmse_learned),
        rmse(export.rmse_held),
        rmse(export.rmse_held_on.0),
        rmse(export.rmse_held_on.1),
    ))
}

/// `fbilc feedforward`'s output: `F(y_d)` for a new reference, in the
/// format of the next-trial feedforward file (header `t,u_ff`, rows
/// `0..M-1`).
pub fn write_reference_feedforward(
    path: &Path,
    u_ff: &[f64],
    ts: f64,
    reference: &str,
    checksum: &str,
    units: &Units,
) -> Result<()> {
    // The reference is a path as the user typed it: one line, whatever it holds.
    let reference = fbilc_config::text::escape(reference);
    let tag =
        format!("# fbilc learned feedforward F(y_d) for reference {reference}; state {checksum}");
    write_uff(path, &tag, &[], u_ff, ts, units)
}

/// `t,u_ff` rows for `t = 0..N-1` after the given lines (each ending in a
/// newline).
pub fn uff_text(head: &str, u_ff: &[f64], ts: f64) -> String {
    let time = TimeFormat::new(ts);
    let mut s = String::with_capacity(u_ff.len() * 28 + head.len() + 16);
    s.push_str(head);
    s.push_str("t,u_ff\n");
    for (k, v) in u_ff.iter().enumerate() {
        time.write(&mut s, k);
        let _ = writeln!(s, ",{v}");
    }
    s
}

/// A feedforward file: the first line `tag`, the units, one comment line
/// per note, `t,u_ff` and rows.
fn write_uff(
    path: &Path,
    tag: &str,
    notes: &[String],
    u_ff: &[f64],
    ts: f64,
    units: &Units,
) -> Result<()> {
    let mut head = format!("{tag}\n{}\n", units.uff_comment());
    for n in notes {
        head.push_str(&format!("# {n}\n"));
    }
    fsio::atomic_write(path, uff_text(&head, u_ff, ts).as_bytes(), "output file")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_have_the_sample_times_decimals() {
        let t = TimeFormat::new(0.01);
        assert_eq!(t.format(380), "3.80");
        assert_eq!(t.format(0), "0.00");
        assert_eq!(TimeFormat::new(0.0125).format(3), "0.0375");
        assert_eq!(TimeFormat::new(2.0).format(7), "14");
        assert_eq!(TimeFormat::new(1e-9).format(3), "0.000000003");
    }

    /// The header numpy expects: magic, version 1.0, a length that makes
    /// the data start at a multiple of 64 bytes, the dict, a newline.
    #[test]
    fn npy_header_is_numpys() {
        let h = npy_header(2_000_002, 6);
        assert_eq!(&h[..8], b"\x93NUMPY\x01\x00");
        assert_eq!(h.len() % 64, 0);
        let len = u16::from_le_bytes([h[8], h[9]]) as usize;
        assert_eq!(len + 10, h.len());
        let text = std::str::from_utf8(&h[10..]).unwrap();
        assert!(
            text.starts_with("{'descr': '<f8', 'fortran_order': True, 'shape': (2000002, 6), }")
        );
        assert!(text.ends_with('\n'));
    }
}

//! The signals of a run as CSV, for plotting elsewhere and for a drive:
//! `signals.csv` (every signal of the chosen trials) and `feedforward.csv`
//! (the learned feedforward, in the format of the rig's `next_u_ff.csv`).

use anyhow::Result;
use fbilc::plant::TrialRecord;
use std::fmt::Write;
use std::path::Path;

use crate::config::Units;
use crate::fsio;

/// `signals.csv`: a units comment, then `trial,t,y_d,y,e,u_ff,u_fb,u` with
/// one row per sample `t = 0..N` of each trial, `u = u_ff + u_fb` exactly
/// as the controller commanded it. With actuator limits (`limited`) a last
/// column `u_applied` holds what the drive applied. Numbers in Rust's
/// shortest round-trip form.
pub fn write_signals(
    path: &Path,
    trials: &[(usize, &TrialRecord)],
    units: &Units,
    limited: bool,
) -> Result<()> {
    fsio::atomic_write_with(path, "output file", |out| {
        // One line at a time into a reused buffer, streamed to the file.
        let mut s = String::new();
        writeln!(s, "{}", units.csv_comment())?;
        s.push_str("trial,t,y_d,y,e,u_ff,u_fb,u");
        s.push_str(if limited { ",u_applied\n" } else { "\n" });
        out.write_all(s.as_bytes())?;
        for (k, r) in trials {
            for i in 0..r.len() {
                s.clear();
                write!(
                    s,
                    "{k},{},{},{},{},{},{},{}",
                    i as f64 * r.ts,
                    r.y_d[i],
                    r.y[i],
                    r.e[i],
                    r.u_ff[i],
                    r.u_fb[i],
                    r.u[i]
                )?;
                if limited {
                    write!(s, ",{}", r.u_applied[i])?;
                }
                s.push('\n');
                out.write_all(s.as_bytes())?;
            }
        }
        Ok(())
    })
}

/// `feedforward.csv`: `# fbilc feedforward for trial K; experiment FP`, a
/// units comment, then `t,u_ff` for `t = 0..N-1`: what the learner proposes
/// for the trial after the run (`trial` = the run's trial count), to load on
/// a drive as the rig's `next_u_ff.csv` is.
pub fn write_feedforward(
    path: &Path,
    u_ff: &[f64],
    ts: f64,
    trial: usize,
    fingerprint: &str,
    units: &Units,
) -> Result<()> {
    let tag = format!("# fbilc feedforward for trial {trial}; experiment {fingerprint}");
    write_uff(path, &tag, u_ff, ts, units)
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
    let tag =
        format!("# fbilc learned feedforward F(y_d) for reference {reference}; state {checksum}");
    write_uff(path, &tag, u_ff, ts, units)
}

/// A feedforward file: the first line `tag`, the units, `t,u_ff` and rows.
fn write_uff(path: &Path, tag: &str, u_ff: &[f64], ts: f64, units: &Units) -> Result<()> {
    let mut s = String::new();
    writeln!(s, "{tag}")?;
    writeln!(s, "# units: t in {}; u_ff in {}", units.time, units.input)?;
    s.push_str("t,u_ff\n");
    for (k, v) in u_ff.iter().enumerate() {
        writeln!(s, "{},{v}", k as f64 * ts)?;
    }
    fsio::atomic_write(path, s.as_bytes(), "output file")
}

//! Figures: the data as CSV and the plot as SVG, numbered as in the paper
//! on the paper's configs ([`unnumber`] takes the numbers off a user's).
//! Every figure's CSV holds what the figure draws: a long signal is reduced
//! to the extremes of each pixel column ([`crate::plot::envelope`]); the
//! signals themselves are written once, by [`crate::signals`].
//!
//! - [`learning`]: Fig. 4 (tracking before and after learning), Fig. 5
//!   (RMSE per trial);
//! - [`trials`]: the inputs of chosen trials and the error map over trials;
//! - [`tasks`]: every controller on every task (Fig. 6), the baselines
//!   (Fig. 10, 11);
//! - [`loops`]: poles, Bode and Nyquist plots of every controller's loop.

use anyhow::Result;
use fbilc::experiment::{ControllerId, ExperimentResult};

use std::path::Path;

use crate::plot::{self, Dash, Panel, Series};

pub mod convergence;
pub mod learning;
pub mod loops;
pub mod tasks;
pub mod trials;

pub use convergence::{fig_convergence, fig_laws};
pub use learning::{fig4, fig5, fig_model_check, fig_plant_correction};
pub use loops::{fig_bode, fig_nyquist, fig_poles};
pub use tasks::{fig10, fig11, fig6};
pub use trials::{fig_errors, fig_inputs, input_trials, ErrorMap};

/// A figure: its SVG text and the files written for it.
pub struct Figure {
    pub id: String,
    pub caption: String,
    pub svg: String,
    pub files: Vec<String>,
}

/// Writes a CSV with a header and rows of optional numbers (empty cell for none).
pub fn write_csv(
    path: &Path,
    header: &[&str],
    rows: impl Iterator<Item = Vec<Option<f64>>>,
) -> Result<()> {
    crate::fsio::atomic_write_with(path, "output file", |out| {
        let mut w = csv::Writer::from_writer(out);
        w.write_record(header)?;
        // Each number by [`csv_number`] (an empty cell for none), formatted
        // into one reused buffer, not a String per cell (a long trial has
        // millions), and streamed to the file.
        let mut buf = String::new();
        for row in rows {
            for v in row {
                buf.clear();
                if let Some(x) = v {
                    csv_number(&mut buf, x);
                }
                w.write_field(&buf)?;
            }
            w.write_record(None::<&[u8]>)?;
        }
        w.flush()?;
        Ok(())
    })
}

/// One number of a figure's CSV: a whole number (a trial, an index, an
/// exact zero) as an integer, anything else as `{:.12e}` (twelve
/// significant digits, so that `k Ts` never shows a float's last bits).
pub fn csv_number(buf: &mut String, x: f64) {
    use std::fmt::Write as _;
    if x == x.trunc() && x.abs() < 1e15 {
        let _ = write!(buf, "{}", x as i64);
    } else {
        let _ = write!(buf, "{x:.12e}");
    }
}

/// Writes the columns of a figure over the samples `0..len` as a CSV: the
/// rows [`plot::envelope`] keeps for every column but the first (the x
/// axis), each number by [`csv_number`].
pub fn write_reduced(
    path: &Path,
    header: &[&str],
    len: usize,
    columns: &[&dyn Fn(usize) -> Option<f64>],
) -> Result<()> {
    let rows = plot::envelope(len, plot::COLUMNS, &columns[1..]);
    write_csv(
        path,
        header,
        rows.into_iter()
            .map(|i| columns.iter().map(|c| c(i)).collect::<Vec<_>>()),
    )
}

/// Writes an SVG figure atomically into `dir`.
pub fn write_svg(dir: &Path, name: &str, svg: &str) -> Result<()> {
    crate::fsio::atomic_write(&dir.join(name), svg.as_bytes(), "output file")
}

pub(crate) fn series_of(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    t.iter().copied().zip(y.iter().copied()).collect()
}

/// One look per controller, the same in every figure: a colour of the
/// Okabe-Ito palette and a line style. The constrained-fit variants take
/// the looks of `VARIANTS` in the order the experiment lists them.
pub fn style_of(id: &ControllerId, res: &ExperimentResult) -> (plotters::style::RGBColor, Dash) {
    use ControllerId as C;
    const VARIANTS: [(plotters::style::RGBColor, Dash); 5] = [
        (plot::SKY, Dash::Dashed),
        (plot::OLIVE, Dash::Dashed),
        (plot::SKY, Dash::Dotted),
        (plot::OLIVE, Dash::Dotted),
        (plot::BROWN, Dash::Dotted),
    ];
    match id {
        C::InitialPid => (plot::GREY, Dash::Solid),
        C::LearnedLiteral => (plot::RED, Dash::Dotted),
        C::LearnedConstrained => (plot::BLUE, Dash::Solid),
        C::LearnedConstrainedVariant(c) => {
            let i = res
                .constrained_variants
                .iter()
                .position(|(v, _)| v == c)
                .unwrap_or(0);
            VARIANTS[i % VARIANTS.len()]
        }
        C::ModelBasedBest => (plot::GREEN, Dash::Dashed),
        C::ZieglerNichols => (plot::ORANGE, Dash::Dotted),
        C::Ift => (plot::BROWN, Dash::Dashed),
        C::DlIft => (plot::PURPLE, Dash::Solid),
        C::DlIftWithFeedforward => (plot::PURPLE, Dash::Dashed),
        C::Learned2Dof => (plot::ORANGE, Dash::Solid),
    }
}

/// Gives every series of `panel` a distinct look: a series whose look is
/// taken already gets the first free one of [`plot::nth_style`].
/// Markers are told apart by colour alone, lines by colour and style;
/// unlisted markers keep the colour of the line they annotate.
pub fn make_distinct(panel: &mut Panel) {
    let mut used: Vec<(plotters::style::RGBColor, Dash, bool)> = Vec::new();
    for s in panel.series.iter_mut().filter(|s| s.in_legend) {
        let look = |s: &Series| {
            (
                s.color,
                if s.points_only { Dash::Solid } else { s.dash },
                s.points_only,
            )
        };
        let mut k = 0;
        while used.contains(&look(s)) && k < 30 {
            (s.color, s.dash) = plot::nth_style(k);
            k += 1;
        }
        used.push(look(s));
    }
}

/// `"Fig. 10a: RMSE"` → `Some("RMSE")`: the text after a paper figure
/// number ending in `end` (`':'` in titles, `'.'` in captions).
fn strip_number(text: &str, end: char) -> Option<&str> {
    let rest = text.strip_prefix("Fig. ")?;
    let digits = rest.find(|c: char| !c.is_ascii_digit())?;
    if digits == 0 {
        return None;
    }
    let mut rest = &rest[digits..];
    if rest.starts_with(|c: char| c.is_ascii_lowercase()) {
        rest = &rest[1..];
    }
    Some(rest.strip_prefix(end)?.trim_start())
}

/// Takes the paper's figure numbers out of a figure made for a run of the
/// user's own (its titles and caption), and rewrites its SVG file in `dir`:
/// "Fig. 4" means the paper's Fig. 4 only on the paper's configs.
pub fn unnumber(dir: &Path, fig: &mut Figure) -> Result<()> {
    if let Some(rest) = strip_number(&fig.caption, '.') {
        let mut c = rest.chars();
        fig.caption = c
            .next()
            .map(|f| f.to_uppercase().chain(c).collect())
            .unwrap_or_default();
    }
    let mut changed = false;
    let lines: Vec<String> = fig
        .svg
        .lines()
        .map(|l| match strip_number(l.trim(), ':') {
            Some(rest) => {
                changed = true;
                rest.to_string()
            }
            None => l.to_string(),
        })
        .collect();
    if changed {
        fig.svg = lines.join("\n") + "\n";
        if let Some(name) = fig.files.iter().find(|f| f.ends_with(".svg")) {
            write_svg(dir, name, &fig.svg)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_numbers_come_off_titles_and_captions() {
        assert_eq!(
            strip_number("Fig. 10a: RMSE per trial", ':'),
            Some("RMSE per trial")
        );
        assert_eq!(strip_number("Fig. 4: tracking", ':'), Some("tracking"));
        assert_eq!(
            strip_number("Fig. 4. Desired trajectory", '.'),
            Some("Desired trajectory")
        );
        assert_eq!(strip_number("Fig. 4: tracking", '.'), None);
        assert_eq!(strip_number("Figure 4: x", ':'), None);
        assert_eq!(strip_number("Fig. x: x", ':'), None);
    }

    #[test]
    fn whole_numbers_are_written_as_integers() {
        let cell = |x: f64| {
            let mut s = String::new();
            csv_number(&mut s, x);
            s
        };
        assert_eq!(cell(1.0), "1");
        assert_eq!(cell(-0.0), "0");
        assert_eq!(cell(120.0), "120");
        assert_eq!(cell(3.0 * 0.1), "3.000000000000e-1");
        assert_eq!(cell(2.5e15), "2.500000000000e15");
        assert_eq!(cell(f64::INFINITY), "inf");
    }
}

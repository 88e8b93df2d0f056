//! Inside the trials: the inputs of chosen trials and the tracking error
//! over trials and time.

use super::{series_of, write_csv, write_reduced, write_svg, Figure};
use crate::config::Units;
use crate::plot::{self, Panel, Series};
use anyhow::Result;
use std::path::Path;

/// The trials whose inputs the inputs figure shows: 0, 1, 5 and the last.
pub fn input_trials(trials: usize) -> Vec<usize> {
    let mut v: Vec<usize> = [0, 1, 5, trials]
        .into_iter()
        .filter(|k| *k <= trials)
        .collect();
    v.dedup();
    v
}

/// The inputs an ILC user looks at first: the feedforward `u_ff`, the
/// feedback `u_fb` and the total `u = u_ff + u_fb` of trials 0, 1, 5 and the
/// last, one panel each; behind a limited drive also the input it applied,
/// with the limits drawn on the commanded and the applied input.
pub fn fig_inputs(
    dir: &Path,
    records: &[(usize, fbilc::plant::TrialRecord)],
    units: &Units,
    actuator: Option<&fbilc::plant::Actuator>,
) -> Result<Option<Figure>> {
    if records.is_empty() {
        return Ok(None);
    }
    type Pick = fn(&fbilc::plant::TrialRecord) -> &Vec<f64>;
    // (column, title, signal, whether the drive's limits bound it)
    let mut shown: Vec<(&str, &str, Pick, bool)> = vec![
        ("u_ff", "u_ff", |r| &r.u_ff, false),
        ("u_fb", "u_fb", |r| &r.u_fb, false),
        ("u", "u commanded", |r| &r.u, true),
    ];
    if actuator.is_some() {
        shown.push((
            "u_applied",
            "u applied by the drive",
            |r| &r.u_applied,
            true,
        ));
    }
    let len = records.iter().map(|(_, r)| r.len()).max().unwrap_or(0);
    let mut header = vec!["t".to_string()];
    for (k, _) in records {
        for (s, ..) in &shown {
            header.push(format!("{s}_trial{k}"));
        }
    }
    let href: Vec<&str> = header.iter().map(String::as_str).collect();
    let ts = records[0].1.ts;
    let time = |i: usize| Some(i as f64 * ts);
    let signals: Vec<Box<dyn Fn(usize) -> Option<f64> + '_>> = records
        .iter()
        .flat_map(|(_, r)| shown.iter().map(move |(_, _, pick, _)| pick(r)))
        .map(|v| Box::new(move |i: usize| v.get(i).copied()) as Box<dyn Fn(usize) -> Option<f64>>)
        .collect();
    let mut columns: Vec<&dyn Fn(usize) -> Option<f64>> = vec![&time];
    columns.extend(signals.iter().map(|f| f.as_ref()));
    write_reduced(&dir.join("inputs.csv"), &href, len, &columns)?;
    let t_end = len.saturating_sub(1) as f64 * ts;
    let limits = |bounded: bool| -> Vec<Series> {
        let Some(a) = actuator.filter(|_| bounded) else {
            return Vec::new();
        };
        [a.u_max, a.u_min]
            .into_iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(i, v)| {
                let s = Series::line(
                    format!("limits [{}, {}]", a.u_min, a.u_max),
                    vec![(0.0, v), (t_end, v)],
                    plot::RED,
                )
                .styled(plot::Dash::Dotted);
                if i == 0 {
                    s
                } else {
                    s.unlisted()
                }
            })
            .collect()
    };
    let panels: Vec<Panel> = shown
        .iter()
        .map(|&(name, title, pick, bounded)| {
            let mut series: Vec<Series> = records
                .iter()
                .enumerate()
                .map(|(i, (k, r))| {
                    let (c, d) = plot::nth_style(i + 1);
                    Series::line(format!("trial {k}"), series_of(&r.time(), pick(r)), c).styled(d)
                })
                .collect();
            series.extend(limits(bounded));
            Panel {
                title: title.into(),
                x_label: units.t(),
                y_label: units.input_label(name),
                series,
                ..Default::default()
            }
        })
        .collect();
    let svg = plot::render(&panels, 1, (1000, 340))?;
    write_svg(dir, "inputs.svg", &svg)?;
    let which: Vec<String> = records.iter().map(|(k, _)| k.to_string()).collect();
    let drive = match actuator {
        Some(a) => format!(
            " Behind the limited drive the last panel is the input it applied (u clipped to [{}, {}]{}); \
             the dotted red lines are the limits.",
            a.u_min,
            a.u_max,
            match a.rate_max {
                Some(r) => format!(", steps at most {r}/s"),
                None => String::new(),
            }
        ),
        None => String::new(),
    };
    Ok(Some(Figure {
        id: "inputs".into(),
        caption: format!(
            "Inputs of trials {}: the learned feedforward u_ff, the PID's feedback u_fb and the total input \
             u = u_ff + u_fb the controller commands. As learning converges the feedback fades and the feedforward \
             carries the task.{drive}",
            which.join(", ")
        ),
        svg,
        files: vec!["inputs.csv".into(), "inputs.svg".into()],
    }))
}

/// The tracking error of every trial, binned for the heat map: per trial,
/// the largest |e| in each of at most [`ErrorMap::BINS`] time bins (the
/// peak is what a heat map must not hide), collected as the trials run.
pub struct ErrorMap {
    ts: f64,
    len: usize,
    /// `(trial, peak |e| per bin, RMSE)`.
    rows: Vec<(usize, Vec<f64>, f64)>,
}

impl ErrorMap {
    /// Time bins of the heat map (fewer when the trial is shorter).
    pub const BINS: usize = 240;
    /// Trials shown; a longer run keeps every k-th trial and the last.
    pub const ROWS: usize = 120;

    pub fn new() -> Self {
        Self {
            ts: 0.0,
            len: 0,
            rows: Vec::new(),
        }
    }

    fn bins(&self) -> usize {
        self.len.clamp(1, Self::BINS)
    }

    /// Adds one trial's record.
    pub fn push(&mut self, trial: usize, r: &fbilc::plant::TrialRecord, rmse: f64) {
        if self.rows.is_empty() {
            self.ts = r.ts;
            self.len = r.len();
        }
        let bins = self.bins();
        let mut peak = vec![0.0f64; bins];
        for (i, e) in r.e.iter().enumerate().take(self.len) {
            let j = i * bins / self.len;
            peak[j] = peak[j].max(if e.is_finite() {
                e.abs()
            } else {
                f64::INFINITY
            });
        }
        self.rows.push((trial, peak, rmse));
    }

    /// Time-bin edges, s.
    fn edges(&self) -> Vec<f64> {
        let bins = self.bins();
        (0..=bins)
            .map(|j| (j * self.len).div_ceil(bins) as f64 * self.ts)
            .collect()
    }

    /// The rows shown: all, or every k-th and the last beyond [`Self::ROWS`].
    fn shown(&self) -> Vec<&(usize, Vec<f64>, f64)> {
        let step = self.rows.len().div_ceil(Self::ROWS).max(1);
        let mut v: Vec<_> = self.rows.iter().step_by(step).collect();
        if let Some(last) = self.rows.last() {
            if !std::ptr::eq(*v.last().expect("non-empty"), last) {
                v.push(last);
            }
        }
        v
    }
}

impl Default for ErrorMap {
    fn default() -> Self {
        Self::new()
    }
}

/// The error over trials and time: a heat map of |e(t)| (trial x time,
/// log colour scale) beside the RMSE per trial.
pub fn fig_errors(dir: &Path, map: &ErrorMap, units: &Units) -> Result<Option<Figure>> {
    if map.rows.is_empty() {
        return Ok(None);
    }
    let edges = map.edges();
    let shown = map.shown();
    let mut header = vec!["t_from".to_string(), "t_to".to_string()];
    header.extend(shown.iter().map(|(k, _, _)| format!("peak_abs_e_trial{k}")));
    let href: Vec<&str> = header.iter().map(String::as_str).collect();
    write_csv(
        &dir.join("errors.csv"),
        &href,
        (0..edges.len() - 1).map(|j| {
            let mut row = vec![Some(edges[j]), Some(edges[j + 1])];
            row.extend(shown.iter().map(|(_, p, _)| Some(p[j])));
            row
        }),
    )?;
    let heat = plot::Heat {
        x_edges: edges,
        rows: shown.iter().map(|(k, _, _)| *k as f64).collect(),
        values: shown.iter().map(|(_, p, _)| p.clone()).collect(),
        label: units.output_label("peak |e|"),
    };
    let rmse: Vec<(f64, f64)> = map.rows.iter().map(|(k, _, r)| (*k as f64, *r)).collect();
    let svg = plot::render(
        &[
            Panel {
                title: "|e(t)| per trial".into(),
                x_label: units.t(),
                y_label: "trial k".into(),
                heat: Some(heat),
                ..Default::default()
            },
            Panel {
                title: "RMSE per trial".into(),
                x_label: "trial k".into(),
                y_label: units.rmse(),
                series: vec![Series::line("RMSE", rmse, plot::BLUE).with_markers()],
                log_y: true,
                ..Default::default()
            },
        ],
        2,
        (760, 480),
    )?;
    write_svg(dir, "errors.svg", &svg)?;
    let bins = map.bins();
    Ok(Some(Figure {
        id: "errors".into(),
        caption: format!(
            "The tracking error over trials and time: left, the largest |e| in each of {bins} time bins of every{} \
             trial on a log colour scale (a peak of one sample shows; a cell at the bottom of the scale is at or \
             below it); right, the RMSE of each trial. errors.csv holds the binned peaks; signals.csv written \
             with --all-trials holds every sample.",
            if shown.len() < map.rows.len() { " shown" } else { "" }
        ),
        svg,
        files: vec!["errors.csv".into(), "errors.svg".into()],
    }))
}

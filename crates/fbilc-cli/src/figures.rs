//! Figures 4-6: the data as CSV and the plot as SVG, numbered as in the paper.

use anyhow::Result;
use fbilc::experiment::{ControllerId, ExperimentResult, TaskResult};

use crate::config::Units;
use std::path::Path;

use crate::plot::{self, Dash, Panel, Series};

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
        // Each number as `{:.12e}` (an empty cell for none), formatted into
        // one reused buffer, not a String per cell (a long trial has
        // millions), and streamed to the file.
        let mut buf = String::new();
        for row in rows {
            for v in row {
                buf.clear();
                if let Some(x) = v {
                    use std::fmt::Write as _;
                    write!(buf, "{x:.12e}")?;
                }
                w.write_field(&buf)?;
            }
            w.write_record(None::<&[u8]>)?;
        }
        w.flush()?;
        Ok(())
    })
}

/// Writes an SVG figure atomically into `dir`.
pub fn write_svg(dir: &Path, name: &str, svg: &str) -> Result<()> {
    crate::fsio::atomic_write(&dir.join(name), svg.as_bytes(), "output file")
}

fn series_of(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    t.iter().copied().zip(y.iter().copied()).collect()
}

/// Fig. 4: desired trajectory and the output before and after learning.
pub fn fig4(dir: &Path, res: &ExperimentResult, units: &Units) -> Result<Figure> {
    let (first, last) = (&res.solution.first, &res.solution.last);
    let t = first.time();
    let kappa = res.solution.stats.len() - 1;
    write_csv(
        &dir.join("fig4.csv"),
        &["t", "y_d", "y_initial", "y_final"],
        (0..t.len()).map(|i| {
            vec![
                Some(t[i]),
                Some(first.y_d[i]),
                Some(first.y[i]),
                last.y.get(i).copied(),
            ]
        }),
    )?;
    let svg = plot::render(
        &[Panel {
            title: "Fig. 4: tracking before and after learning".into(),
            x_label: units.t(),
            y_label: units.y(),
            series: vec![
                Series::line("initial PID (trial 0)", series_of(&t, &first.y), plot::GREY).dashed(),
                Series::line(
                    format!("PID + ILC (trial {kappa})"),
                    series_of(&t, &last.y),
                    plot::BLUE,
                ),
                Series::reference("y_d", series_of(&t, &first.y_d)),
            ],
            log_y: false,
            y_range: None,
            x_range: None,
            ..Default::default()
        }],
        1,
        (800, 500),
    )?;
    write_svg(dir, "fig4.svg", &svg)?;
    Ok(Figure {
        id: "fig4".into(),
        caption: format!(
            "Fig. 4. Desired trajectory, the output of the initial PID loop (trial 0) and the output after {kappa} learning trials."
        ),
        svg,
        files: vec!["fig4.csv".into(), "fig4.svg".into()],
    })
}

/// Fig. 5: RMSE per trial.
pub fn fig5(dir: &Path, res: &ExperimentResult, units: &Units) -> Result<Figure> {
    let st = &res.solution.stats;
    write_csv(
        &dir.join("fig5.csv"),
        &["trial", "rmse", "rmse_true", "uff_norm", "cost"],
        st.iter().map(|s| {
            vec![
                Some(s.trial as f64),
                Some(s.rmse),
                Some(s.rmse_true),
                Some(s.uff_norm),
                Some(s.cost),
            ]
        }),
    )?;
    let pts: Vec<(f64, f64)> = st.iter().map(|s| (s.trial as f64, s.rmse)).collect();
    let svg = plot::render(
        &[Panel {
            title: "Fig. 5: RMSE per trial".into(),
            x_label: "trial k".into(),
            y_label: units.rmse(),
            series: vec![Series::line("feedback-based ILC", pts, plot::BLUE).with_markers()],
            log_y: true,
            y_range: None,
            x_range: None,
            ..Default::default()
        }],
        1,
        (800, 500),
    )?;
    write_svg(dir, "fig5.svg", &svg)?;
    Ok(Figure {
        id: "fig5".into(),
        caption: "Fig. 5. RMSE of the tracking error over t = 0..N per trial (log scale).".into(),
        svg,
        files: vec!["fig5.csv".into(), "fig5.svg".into()],
    })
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

fn task_panel(task: &TaskResult, res: &ExperimentResult, units: &Units) -> Panel {
    let rec0 = longest_record(task);
    let t = rec0.time();
    let mut series = Vec::new();
    for (id, o) in &task.controllers {
        let mut label = id.label();
        let (color, dash) = style_of(id, res);
        let mut s = Series::line(
            String::new(),
            series_of(&o.record.time(), &o.record.y),
            color,
        )
        .styled(dash);
        if o.diverged {
            match o.record.diverged_at {
                Some(k) => label.push_str(&format!(
                    " — diverged at t = {:.2} {}",
                    k as f64 * o.record.ts,
                    units.time
                )),
                None => label.push_str(&format!(" — unstable, max |z| = {:.3}", o.max_pole_radius)),
            }
            s = s.diverged();
        }
        s.name = label;
        series.push(s);
    }
    series.push(Series::reference("y_d", series_of(&t, &rec0.y_d)));
    let mut panel = Panel {
        title: format!("task {}", task.name),
        x_label: units.t(),
        y_label: units.y(),
        series,
        log_y: false,
        y_range: None,
        x_range: None,
        ..Default::default()
    };
    make_distinct(&mut panel);
    panel
}

/// The longest record of a task: its whole reference (a diverged run's
/// record is truncated).
fn longest_record(task: &TaskResult) -> &fbilc::plant::TrialRecord {
    task.controllers
        .iter()
        .map(|(_, o)| &o.record)
        .max_by_key(|r| r.len())
        .expect("a task has controllers")
}

/// The tasks of a run in words, from its own settings: names, durations and
/// where each new part starts.
fn describe_tasks(res: &ExperimentResult, units: &Units) -> String {
    res.tasks
        .iter()
        .map(|t| {
            let rec = longest_record(t);
            let end = (rec.len().saturating_sub(1)) as f64 * rec.ts;
            match t.new_from {
                Some(k) => format!(
                    "{} over [0, {end}] {u}, new part from t = {} {u}",
                    t.name,
                    k.saturating_sub(1) as f64 * rec.ts,
                    u = units.time
                ),
                None => format!("{} over [0, {end}] {}", t.name, units.time),
            }
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Fig. 6: every controller on every task (the learned PID beside the initial one).
pub fn fig6(dir: &Path, res: &ExperimentResult, units: &Units) -> Result<Option<Figure>> {
    if res.tasks.is_empty() {
        return Ok(None);
    }
    let mut files = Vec::new();
    for task in &res.tasks {
        let name = format!("fig6_{}.csv", task.name);
        let len = task.controllers[0].1.record.y_d.len();
        let rec0 = &task.controllers[0].1.record;
        let t = rec0.time();
        let mut header: Vec<String> = vec!["t".into(), "y_d".into()];
        header.extend(
            task.controllers
                .iter()
                .map(|(id, _)| format!("y_{}", id.key())),
        );
        let header_ref: Vec<&str> = header.iter().map(String::as_str).collect();
        write_csv(
            &dir.join(&name),
            &header_ref,
            (0..len).map(|i| {
                let mut row = vec![Some(t[i]), Some(rec0.y_d[i])];
                row.extend(
                    task.controllers
                        .iter()
                        .map(|(_, o)| o.record.y.get(i).copied()),
                );
                row
            }),
        )?;
        files.push(name);
    }
    let panels: Vec<Panel> = res
        .tasks
        .iter()
        .map(|t| task_panel(t, res, units))
        .collect();
    let svg = plot::render(&panels, 1, (1100, 430))?;
    write_svg(dir, "fig6.svg", &svg)?;
    files.push("fig6.svg".into());
    Ok(Some(Figure {
        id: "fig6".into(),
        caption: format!(
            "Fig. 6. Every controller on every task, with no learning: {}. A diverged run is drawn up to \
             where it left its bound, marked with a cross; its CSV column is empty after that sample.",
            describe_tasks(res, units)
        ),
        svg,
        files,
    }))
}

/// Fig. 10: RMSE per trial (iteration) of the proposed method and the
/// learning baselines, and RMSE against plant experiments.
pub fn fig10(dir: &Path, res: &ExperimentResult, units: &Units) -> Result<Option<Figure>> {
    let Some(c) = &res.comparison else {
        return Ok(None);
    };
    let proposed = fbilc::baselines::TuningResult {
        rmse: res.solution.rmse(),
        cost: Vec::new(),
        experiments: (1..=res.solution.stats.len()).collect(),
        gains: res.controllers[0].gains,
        feedforward: None,
    };
    let methods: Vec<(&str, &fbilc::baselines::TuningResult)> = [
        ("proposed (PID + NOILC)", Ok(&proposed)),
        ("norm-optimal PID-type ILC", c.pid_ilc.as_ref()),
        ("IFT", c.ift.as_ref()),
        ("DL-IFT (2-DOF IFT)", c.dl_ift.as_ref()),
    ]
    .into_iter()
    .filter_map(|(n, r)| r.ok().map(|r| (n, r)))
    .collect();
    let longest = methods.iter().map(|(_, m)| m.rmse.len()).max().unwrap_or(0);
    let mut header = vec!["index".to_string()];
    for (n, _) in &methods {
        let key = n.split_whitespace().next().unwrap_or(n).to_lowercase();
        header.push(format!("rmse_{key}"));
        header.push(format!("experiments_{key}"));
    }
    let href: Vec<&str> = header.iter().map(String::as_str).collect();
    write_csv(
        &dir.join("fig10.csv"),
        &href,
        (0..longest).map(|k| {
            let mut row = vec![Some(k as f64)];
            for (_, m) in &methods {
                row.push(m.rmse.get(k).copied());
                row.push(m.experiments.get(k).map(|e| *e as f64));
            }
            row
        }),
    )?;
    // IFT and DL-IFT keep their controllers' looks (figures::style_of);
    // the two ILCs are learning curves, not PIDs: blue (the proposed
    // method, as its constrained fit) and olive.
    let look = |n: &str| match n {
        "IFT" => style_of(&ControllerId::Ift, res),
        "DL-IFT (2-DOF IFT)" => style_of(&ControllerId::DlIft, res),
        "norm-optimal PID-type ILC" => (plot::OLIVE, Dash::Solid),
        _ => (plot::BLUE, Dash::Solid),
    };
    let curve = |n: &str, pts: Vec<(f64, f64)>| {
        let (c, d) = look(n);
        Series::line(n, pts, c).styled(d).with_markers()
    };
    let per_trial = methods
        .iter()
        .map(|(n, m)| {
            curve(
                n,
                m.rmse
                    .iter()
                    .enumerate()
                    .map(|(k, r)| (k as f64, *r))
                    .collect(),
            )
        })
        .collect();
    let per_exp = methods
        .iter()
        .map(|(n, m)| {
            curve(
                n,
                m.experiments
                    .iter()
                    .zip(&m.rmse)
                    .map(|(e, r)| (*e as f64, *r))
                    .collect(),
            )
        })
        .collect();
    let svg = plot::render(
        &[
            Panel {
                title: "Fig. 10a: RMSE per trial / iteration".into(),
                x_label: "trial or iteration".into(),
                y_label: units.rmse(),
                series: per_trial,
                log_y: true,
                y_range: None,
                x_range: None,
                ..Default::default()
            },
            Panel {
                title: "Fig. 10b: RMSE against plant experiments".into(),
                x_label: "experiments on the plant".into(),
                y_label: units.rmse(),
                series: per_exp,
                log_y: true,
                y_range: None,
                x_range: None,
                ..Default::default()
            },
        ],
        2,
        (760, 500),
    )?;
    write_svg(dir, "fig10.svg", &svg)?;
    Ok(Some(Figure {
        id: "fig10".into(),
        caption: "Fig. 10. The proposed method against norm-optimal PID-type ILC, IFT and DL-IFT on the known task, \
                  all from the same initial PID: RMSE per trial (iteration), and against the number of plant \
                  experiments (IFT uses 2 per iteration, DL-IFT 3, the ILCs 1 per trial)."
            .into(),
        svg,
        files: vec!["fig10.csv".into(), "fig10.svg".into()],
    }))
}

/// Fig. 11: the PIDs of the proposed method and of the baselines on the
/// varying task with y_r2 (5.4) (data in `fig6_varying_yr2.csv`).
pub fn fig11(dir: &Path, res: &ExperimentResult, units: &Units) -> Result<Option<Figure>> {
    if res.comparison.is_none() {
        return Ok(None);
    }
    // The paper's Fig. 11 is its last varying task (y_r2): take the last
    // task with a new part, else the last task.
    let Some(task) = res
        .tasks
        .iter()
        .rev()
        .find(|t| t.new_from.is_some())
        .or(res.tasks.last())
    else {
        return Ok(None);
    };
    let keep = |id: &ControllerId| {
        matches!(
            id,
            ControllerId::LearnedLiteral
                | ControllerId::LearnedConstrained
                | ControllerId::Learned2Dof
        ) || id.is_baseline()
    };
    let filtered = fbilc::experiment::TaskResult {
        name: task.name.clone(),
        new_from: task.new_from,
        controllers: task
            .controllers
            .iter()
            .filter(|(id, _)| keep(id))
            .cloned()
            .collect(),
        relearned: None,
    };
    if filtered.controllers.is_empty() {
        return Ok(None);
    }
    let mut panel = task_panel(&filtered, res, units);
    panel.title = format!("Fig. 11: PIDs of the compared methods, task {}", task.name);
    let svg = plot::render(&[panel], 1, (1100, 560))?;
    write_svg(dir, "fig11.svg", &svg)?;
    Ok(Some(Figure {
        id: "fig11".into(),
        caption: format!(
            "Fig. 11. The learned PIDs (literal and constrained fits), the learned 2-DOF controller (recommended PID + \
             learned feedforward F), Ziegler-Nichols (where defined), IFT, and DL-IFT with and without its feedforward on \
             the task {}{}. Data in fig6_{}.csv; RMSE over the whole run and the new part in the task table.",
            task.name,
            task.new_from.map_or(String::new(), |k| format!(
                " (its new part starts at t = {} {})",
                k.saturating_sub(1) as f64 * task.controllers[0].1.record.ts,
                units.time
            )),
            task.name
        ),
        svg,
        files: vec!["fig11.svg".into(), format!("fig6_{}.csv", task.name)],
    }))
}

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
/// last, one panel each.
pub fn fig_inputs(
    dir: &Path,
    records: &[(usize, fbilc::plant::TrialRecord)],
    units: &Units,
) -> Result<Option<Figure>> {
    if records.is_empty() {
        return Ok(None);
    }
    let len = records.iter().map(|(_, r)| r.len()).max().unwrap_or(0);
    let mut header = vec!["t".to_string()];
    for (k, _) in records {
        for s in ["u_ff", "u_fb", "u"] {
            header.push(format!("{s}_trial{k}"));
        }
    }
    let href: Vec<&str> = header.iter().map(String::as_str).collect();
    let ts = records[0].1.ts;
    write_csv(
        &dir.join("inputs.csv"),
        &href,
        (0..len).map(|i| {
            let mut row = vec![Some(i as f64 * ts)];
            for (_, r) in records {
                for v in [&r.u_ff, &r.u_fb, &r.u] {
                    row.push(v.get(i).copied());
                }
            }
            row
        }),
    )?;
    let panel = |title: &str, pick: fn(&fbilc::plant::TrialRecord) -> &Vec<f64>| {
        let series = records
            .iter()
            .enumerate()
            .map(|(i, (k, r))| {
                let (c, d) = plot::nth_style(i + 1);
                Series::line(format!("trial {k}"), series_of(&r.time(), pick(r)), c).styled(d)
            })
            .collect();
        Panel {
            title: title.into(),
            x_label: units.t(),
            y_label: format!("{title} [{}]", units.input),
            series,
            log_y: false,
            y_range: None,
            x_range: None,
            ..Default::default()
        }
    };
    let svg = plot::render(
        &[
            panel("u_ff", |r| &r.u_ff),
            panel("u_fb", |r| &r.u_fb),
            panel("u", |r| &r.u),
        ],
        1,
        (1000, 340),
    )?;
    write_svg(dir, "inputs.svg", &svg)?;
    let which: Vec<String> = records.iter().map(|(k, _)| k.to_string()).collect();
    Ok(Some(Figure {
        id: "inputs".into(),
        caption: format!(
            "Inputs of trials {}: the learned feedforward u_ff, the PID's feedback u_fb and the total input \
             u = u_ff + u_fb the drive applies. As learning converges the feedback fades and the feedforward \
             carries the task.",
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
        label: format!("peak |e| [{}]", units.output),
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
}

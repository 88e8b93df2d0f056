//! Controllers on tasks without learning: every controller on every task
//! (Fig. 6), and the baselines against the proposed method (Fig. 10, 11).

use super::{make_distinct, series_of, style_of, write_csv, write_reduced, write_svg, Figure};
use crate::config::Units;
use crate::plot::{self, Dash, Panel, Series};
use anyhow::Result;
use fbilc::experiment::{ControllerId, ExperimentResult, TaskResult};
use std::path::Path;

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
        let name = task_csv(&task.name);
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
        let time = |i: usize| Some(t[i]);
        let y_d = |i: usize| Some(rec0.y_d[i]);
        let outputs: Vec<Box<dyn Fn(usize) -> Option<f64> + '_>> = task
            .controllers
            .iter()
            .map(|(_, o)| {
                Box::new(move |i: usize| o.record.y.get(i).copied())
                    as Box<dyn Fn(usize) -> Option<f64>>
            })
            .collect();
        let mut columns: Vec<&dyn Fn(usize) -> Option<f64>> = vec![&time, &y_d];
        columns.extend(outputs.iter().map(|f| f.as_ref()));
        write_reduced(&dir.join(&name), &header_ref, len, &columns)?;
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
        files: vec!["fig11.svg".into(), task_csv(&task.name)],
    }))
}

/// The CSV of one task's Fig. 6 panel, `fig6_NAME.csv`.
pub fn task_csv(name: &str) -> String {
    format!("fig6_{name}.csv")
}

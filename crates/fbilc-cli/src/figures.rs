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

fn cell(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.12e}")).unwrap_or_default()
}

/// Writes a CSV with a header and rows of optional numbers (empty cell for none).
pub fn write_csv(
    path: &Path,
    header: &[&str],
    rows: impl Iterator<Item = Vec<Option<f64>>>,
) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header)?;
    for row in rows {
        w.write_record(row.into_iter().map(cell))?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    crate::fsio::atomic_write(path, &bytes, "output file")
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

/// The controllers' closed-loop poles (z-plane with the unit circle) and the
/// Bode magnitude and phase of their loops `H C`.
pub fn fig_controllers(
    dir: &Path,
    res: &ExperimentResult,
    plant: &fbilc::model::DiscreteSs,
) -> Result<Option<Figure>> {
    if res.controllers.is_empty() {
        return Ok(None);
    }
    write_csv(
        &dir.join("poles.csv"),
        &["controller_index", "re", "im", "modulus"],
        res.controllers.iter().enumerate().flat_map(|(i, c)| {
            c.poles
                .iter()
                .map(move |z| vec![Some(i as f64), Some(z.re), Some(z.im), Some(z.norm())])
        }),
    )?;
    let circle: Vec<(f64, f64)> = (0..=360)
        .map(|k| {
            let a = (k as f64).to_radians();
            (a.cos(), a.sin())
        })
        .collect();
    let mut pole_series = vec![Series::line("|z| = 1", circle, plot::GREY).dashed()];
    // A 2-DOF controller closes the same loop as its PID: drawn once.
    let loops: Vec<&fbilc::experiment::ControllerAnalysis> = res
        .controllers
        .iter()
        .filter(|c| {
            !matches!(
                c.id,
                ControllerId::Learned2Dof | ControllerId::DlIftWithFeedforward
            )
        })
        .collect();
    for c in &loops {
        let outside = c.poles.iter().filter(|z| z.norm() > 1.5).count();
        let mut label = format!("{} (max |z| = {:.4})", c.id.label(), c.max_pole_radius);
        if outside > 0 {
            label.push_str(&format!(", {outside} off the plot"));
        }
        pole_series.push(Series::points(
            label,
            c.poles.iter().map(|z| (z.re, z.im)).collect(),
            style_of(&c.id, res).0,
        ));
    }
    let omega = fbilc::freq::grid(plant.ts(), 600);
    let bodes: Vec<fbilc::freq::Bode> = res
        .controllers
        .iter()
        .map(|c| fbilc::freq::bode(plant, c.gains, &omega))
        .collect();
    let mut header = vec!["omega".to_string()];
    for c in &res.controllers {
        header.push(format!("mag_db_{}", c.id.key()));
        header.push(format!("phase_deg_{}", c.id.key()));
    }
    let href: Vec<&str> = header.iter().map(String::as_str).collect();
    write_csv(
        &dir.join("bode.csv"),
        &href,
        (0..omega.len()).map(|k| {
            let mut row = vec![Some(omega[k])];
            for b in &bodes {
                row.push(Some(20.0 * b.magnitude[k].log10()));
                row.push(Some(b.phase_deg[k]));
            }
            row
        }),
    )?;
    let lw: Vec<f64> = omega.iter().map(|w| w.log10()).collect();
    let mag = bodes
        .iter()
        .zip(&res.controllers)
        .filter(|(_, c)| loops.iter().any(|l| l.id == c.id))
        .map(|(b, c)| {
            let (color, dash) = style_of(&c.id, res);
            Series::line(
                c.id.label(),
                lw.iter()
                    .zip(&b.magnitude)
                    .map(|(x, m)| (*x, 20.0 * m.log10()))
                    .collect(),
                color,
            )
            .styled(dash)
        })
        .collect();
    let mut poles_panel = Panel {
        title: "closed-loop poles (z-plane)".into(),
        x_label: "Re z".into(),
        y_label: "Im z".into(),
        series: pole_series,
        log_y: false,
        y_range: Some((-1.5, 1.5)),
        x_range: Some((-1.5, 1.5)),
    };
    make_distinct(&mut poles_panel);
    let svg = plot::render(
        &[
            poles_panel,
            Panel {
                title: "loop gain |H C| on the unit circle".into(),
                x_label: "log10 omega [rad/s]".into(),
                y_label: "dB".into(),
                series: mag,
                log_y: false,
                y_range: Some((-80.0, 80.0)),
                x_range: None,
            },
        ],
        1,
        (1200, 640),
    )?;
    write_svg(dir, "controllers.svg", &svg)?;
    Ok(Some(Figure {
        id: "controllers".into(),
        caption: "The controllers compared: closed-loop poles with the unit circle (poles beyond |z| = 1.5 are \
                  counted in the legend) and the Bode magnitude of the loop H C. Poles per controller in \
                  poles.csv (controller_index in the order of the table), magnitude and phase in bode.csv."
            .into(),
        svg,
        files: vec!["poles.csv".into(), "bode.csv".into(), "controllers.svg".into()],
    }))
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
fn make_distinct(panel: &mut Panel) {
    let mut used: Vec<(plotters::style::RGBColor, Dash)> = Vec::new();
    for s in &mut panel.series {
        let mut k = 0;
        while used.contains(&(s.color, s.dash)) && k < 30 {
            (s.color, s.dash) = plot::nth_style(k);
            k += 1;
        }
        used.push((s.color, s.dash));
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
    };
    make_distinct(&mut panel);
    panel
}

/// The longest record of a task: its whole reference (a diverged run's
/// record is truncated).
fn longest_record(task: &TaskResult) -> &fbilc::closed_loop::TrialRecord {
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
    let per_trial = methods
        .iter()
        .enumerate()
        .map(|(i, (n, m))| {
            Series::line(
                *n,
                m.rmse
                    .iter()
                    .enumerate()
                    .map(|(k, r)| (k as f64, *r))
                    .collect(),
                plot::nth_style(i + 1).0,
            )
            .styled(plot::nth_style(i + 1).1)
            .with_markers()
        })
        .collect();
    let per_exp = methods
        .iter()
        .enumerate()
        .map(|(i, (n, m))| {
            Series::line(
                *n,
                m.experiments
                    .iter()
                    .zip(&m.rmse)
                    .map(|(e, r)| (*e as f64, *r))
                    .collect(),
                plot::nth_style(i + 1).0,
            )
            .styled(plot::nth_style(i + 1).1)
            .with_markers()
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
            },
            Panel {
                title: "Fig. 10b: RMSE against plant experiments".into(),
                x_label: "experiments on the plant".into(),
                y_label: units.rmse(),
                series: per_exp,
                log_y: true,
                y_range: None,
                x_range: None,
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
    records: &[(usize, fbilc::closed_loop::TrialRecord)],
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
    let panel = |title: &str, pick: fn(&fbilc::closed_loop::TrialRecord) -> &Vec<f64>| {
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

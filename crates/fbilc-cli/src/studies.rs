//! The robustness studies (Figures 7-9): run them, write their CSV/SVG and
//! their `summary.json` sections.

use anyhow::{Context, Result};
use fbilc::experiment::Experiment;
use fbilc::robust::{
    self, Band, DisturbanceLocation, NoiseResult, StepResult, UncertaintyRun, UncertaintyStructure,
};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::Path;

use crate::config::Studies;
use crate::figures::{write_csv, Figure};
use crate::plot::{self, Panel, Series};
use crate::summary::{task_summary, TaskSummary};

/// A progress bar on stderr when it is a terminal, silent otherwise.
fn progress(len: usize, what: &str) -> ProgressBar {
    let pb = if std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(len as u64), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    pb.set_style(
        ProgressStyle::with_template("  {msg:<28} [{bar:30}] {pos}/{len} runs ({elapsed})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

pub struct StudyResults {
    pub noise: Option<(robust::NoiseStudy, NoiseResult)>,
    pub step: Option<(robust::StepStudy, StepResult)>,
    pub uncertainty: Option<(robust::UncertaintyStudy, Vec<UncertaintyRun>)>,
}

pub fn run(exp: &Experiment, studies: &Studies) -> Result<StudyResults> {
    let noise = match &studies.noise {
        None => None,
        Some(s) => {
            let pb = progress(s.runs, "noise (Fig. 7)");
            let r = robust::run_noise(exp, s, &|| pb.inc(1)).context("noise study")?;
            pb.finish_and_clear();
            Some((*s, r))
        }
    };
    let step = match &studies.step {
        None => None,
        Some(s) => Some((
            *s,
            robust::run_step(exp, s).context("step-disturbance study")?,
        )),
    };
    let uncertainty = match &studies.uncertainty {
        None => None,
        Some(s) => {
            let pb = progress(s.runs * s.r_values.len(), "uncertainty (Fig. 9)");
            let r = robust::run_uncertainty(exp, s, &|| pb.inc(1)).context("uncertainty study")?;
            pb.finish_and_clear();
            Some((s.clone(), r))
        }
    };
    Ok(StudyResults {
        noise,
        step,
        uncertainty,
    })
}

pub fn print(res: &StudyResults) {
    if let Some((s, r)) = &res.noise {
        let b = r.band.clone();
        let k = b.mean.len() - 1;
        say!(
            "  noise std {} over {} runs: final RMSE mean {:.5} (min {:.5}, max {:.5}); true error {:.5}",
            s.std,
            r.rmse.len(),
            b.mean[k],
            b.min[k],
            b.max[k],
            r.band_true.clone().mean[k]
        );
    }
    if let Some((s, r)) = &res.step {
        let rm: Vec<String> = r
            .records
            .iter()
            .map(|(k, rec)| format!("trial {k}: {:.5}", rec.rmse()))
            .collect();
        say!(
            "  step of {} at t = {} s in trial {}: RMSE {}",
            s.amplitude,
            s.start_time,
            s.trial,
            rm.join(", ")
        );
    }
    if let Some((s, runs)) = &res.uncertainty {
        for u in runs {
            let b = u.band.clone();
            say!(
                "  uncertainty ||Lambda|| = {}, ||W|| = {}, R = {} I: (4.26) = {}, final RMSE mean {:.5} (max {:.5})",
                s.lambda_norm,
                s.w_norm,
                u.r,
                u.conditions
                    .as_ref()
                    .map_or("not computed".into(), |c| format!("{:.5}", c.c426)),
                b.mean[b.mean.len() - 1],
                b.max[b.max.len() - 1]
            );
        }
    }
}

fn band_series(name: &str, b: &Band, color: plotters::style::RGBColor) -> Series {
    let pts = b
        .mean
        .iter()
        .enumerate()
        .map(|(k, m)| (k as f64, *m))
        .collect();
    let band = (0..b.mean.len())
        .map(|k| (k as f64, b.min[k], b.max[k]))
        .collect();
    Series::line(name, pts, color)
        .with_markers()
        .with_band(band)
}

fn band_rows(b: &Band) -> impl Iterator<Item = [Option<f64>; 3]> + '_ {
    (0..b.mean.len()).map(move |k| [Some(b.mean[k]), Some(b.min[k]), Some(b.max[k])])
}

fn pts(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    t.iter().copied().zip(y.iter().copied()).collect()
}

fn y_range(y: &[f64]) -> (f64, f64) {
    let (lo, hi) = y
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let pad = 0.3 * (hi - lo).max(1.0);
    (lo - pad, hi + pad)
}

fn write(dir: &Path, name: &str, svg: &str) -> Result<()> {
    crate::figures::write_svg(dir, name, svg)
}

pub fn figures(dir: &Path, res: &StudyResults) -> Result<Vec<Figure>> {
    let mut out = Vec::new();
    if let Some((s, r)) = &res.noise {
        let (m, t) = (r.band.clone(), r.band_true.clone());
        write_csv(
            &dir.join("fig7_rmse.csv"),
            &[
                "trial",
                "rmse_mean",
                "rmse_min",
                "rmse_max",
                "rmse_true_mean",
                "rmse_true_min",
                "rmse_true_max",
                "rmse_run0",
            ],
            band_rows(&m)
                .zip(band_rows(&t))
                .enumerate()
                .map(|(k, (a, b))| {
                    let mut row = vec![Some(k as f64)];
                    row.extend(a);
                    row.extend(b);
                    row.push(Some(r.rmse[0][k]));
                    row
                }),
        )?;
        let last = &r.run0.last;
        let time = last.time();
        let learned = r.learned_pid.as_ref();
        write_csv(
            &dir.join("fig7_outputs.csv"),
            &[
                "t",
                "y_d",
                "y_ilc_measured",
                "y_ilc_true",
                "y_initial_pid",
                "y_learned_literal",
            ],
            (0..time.len()).map(|i| {
                vec![
                    Some(time[i]),
                    Some(last.y_d[i]),
                    Some(last.y_measured[i]),
                    Some(last.y[i]),
                    r.initial_pid.record.y.get(i).copied(),
                    learned.and_then(|o| o.record.y.get(i).copied()),
                ]
            }),
        )?;
        let mut outputs = vec![
            Series::line("y_d", pts(&time, &last.y_d), plot::RED),
            Series::line(
                "PID + ILC, measured (last trial)",
                pts(&time, &last.y_measured),
                plot::GREY,
            ),
            Series::line("PID + ILC, true output", pts(&time, &last.y), plot::BLUE),
            Series::line(
                "initial PID, true output",
                pts(&time, &r.initial_pid.record.y),
                plot::ORANGE,
            )
            .dashed(),
        ];
        if let Some(o) = learned {
            let label = if o.diverged {
                "learned PID (literal), diverged"
            } else {
                "learned PID (literal)"
            };
            outputs.push(
                Series::line(label, pts(&o.record.time(), &o.record.y), plot::GREEN).dashed(),
            );
        }
        let svg = plot::render(
            &[
                Panel {
                    title: format!(
                        "Fig. 7a: RMSE with noise std {} ({} runs)",
                        s.std,
                        r.rmse.len()
                    ),
                    x_label: "trial k".into(),
                    y_label: "RMSE".into(),
                    series: vec![
                        band_series("measured error", &m, plot::GREY),
                        band_series("true error", &t, plot::BLUE),
                    ],
                    log_y: true,
                    y_range: None,
                    x_range: None,
                },
                Panel {
                    title: "Fig. 7b: outputs under noise (run 0)".into(),
                    x_label: "t [s]".into(),
                    y_label: "angle".into(),
                    series: outputs,
                    log_y: false,
                    y_range: Some(y_range(&last.y_d)),
                    x_range: None,
                },
            ],
            2,
            (760, 480),
        )?;
        write(dir, "fig7.svg", &svg)?;
        out.push(Figure {
            id: "fig7".into(),
            caption: format!(
                "Fig. 7. Gaussian measurement noise of std {} on every trial. (a) RMSE of the measured and of the true \
                 error per trial: mean over {} seeded runs with the min-max band. (b) Run 0: the last learning trial \
                 (measured and true output), and the initial and learned PIDs under noise.",
                s.std,
                r.rmse.len()
            ),
            svg,
            files: vec!["fig7_rmse.csv".into(), "fig7_outputs.csv".into(), "fig7.svg".into()],
        });
    }
    if let Some((s, r)) = &res.step {
        let time = r.records[0].1.time();
        let mut header = vec!["t".to_string(), "y_d".to_string()];
        header.extend(r.records.iter().map(|(k, _)| format!("y_trial{k}")));
        let href: Vec<&str> = header.iter().map(String::as_str).collect();
        write_csv(
            &dir.join("fig8.csv"),
            &href,
            (0..time.len()).map(|i| {
                let mut row = vec![Some(time[i]), Some(r.records[0].1.y_d[i])];
                row.extend(r.records.iter().map(|(_, rec)| rec.y.get(i).copied()));
                row
            }),
        )?;
        write_csv(
            &dir.join("fig8_rmse.csv"),
            &["trial", "rmse"],
            r.stats
                .iter()
                .map(|st| vec![Some(st.trial as f64), Some(st.rmse)]),
        )?;
        let colors = [plot::ORANGE, plot::GREEN, plot::BLUE];
        let mut series = vec![Series::line(
            "y_d",
            pts(&time, &r.records[0].1.y_d),
            plot::RED,
        )];
        for (i, (k, rec)) in r.records.iter().enumerate() {
            series.push(
                Series::line(format!("trial {k}"), pts(&time, &rec.y), colors[i % 3]).dashed(),
            );
        }
        let rmse_pts = r
            .stats
            .iter()
            .map(|st| (st.trial as f64, st.rmse))
            .collect();
        let svg = plot::render(
            &[
                Panel {
                    title: format!(
                        "Fig. 8a: outputs of trials {}-{}",
                        s.trial,
                        s.trial + r.records.len() - 1
                    ),
                    x_label: "t [s]".into(),
                    y_label: "angle".into(),
                    series,
                    log_y: false,
                    y_range: None,
                    x_range: None,
                },
                Panel {
                    title: "Fig. 8b: RMSE per trial".into(),
                    x_label: "trial k".into(),
                    y_label: "RMSE".into(),
                    series: vec![
                        Series::line("step in one trial", rmse_pts, plot::BLUE).with_markers()
                    ],
                    log_y: true,
                    y_range: None,
                    x_range: None,
                },
            ],
            2,
            (760, 480),
        )?;
        write(dir, "fig8.svg", &svg)?;
        out.push(Figure {
            id: "fig8".into(),
            caption: format!(
                "Fig. 8. A step of {} at the plant {} from t = {} s in trial {} only: the outputs of that trial and the \
                 two after it, and the RMSE per trial.",
                s.amplitude,
                match s.location {
                    DisturbanceLocation::Output => "output",
                    DisturbanceLocation::Input => "input",
                },
                s.start_time,
                s.trial
            ),
            svg,
            files: vec!["fig8.csv".into(), "fig8_rmse.csv".into(), "fig8.svg".into()],
        });
    }
    if let Some((s, runs)) = &res.uncertainty {
        let bands: Vec<Band> = runs.iter().map(|u| u.band.clone()).collect();
        let mut header = vec!["trial".to_string()];
        for u in runs {
            for stat in ["mean", "min", "max"] {
                header.push(format!("rmse_{stat}_r{}", u.r));
            }
        }
        let href: Vec<&str> = header.iter().map(String::as_str).collect();
        write_csv(
            &dir.join("fig9.csv"),
            &href,
            (0..bands[0].mean.len()).map(|k| {
                let mut row = vec![Some(k as f64)];
                for b in &bands {
                    row.extend([Some(b.mean[k]), Some(b.min[k]), Some(b.max[k])]);
                }
                row
            }),
        )?;
        let colors = [
            plot::BLUE,
            plot::ORANGE,
            plot::GREEN,
            plot::PURPLE,
            plot::GREY,
        ];
        let series = runs
            .iter()
            .zip(&bands)
            .enumerate()
            .map(|(i, (u, b))| band_series(&format!("R = {} I", u.r), b, colors[i % colors.len()]))
            .collect();
        let svg = plot::render(
            &[Panel {
                title: format!(
                    "Fig. 9: RMSE under model uncertainty ({} runs per R)",
                    s.runs
                ),
                x_label: "trial k".into(),
                y_label: "RMSE".into(),
                series,
                log_y: true,
                y_range: None,
                x_range: None,
            }],
            1,
            (820, 520),
        )?;
        write(dir, "fig9.svg", &svg)?;
        out.push(Figure {
            id: "fig9".into(),
            caption: format!(
                "Fig. 9. RMSE per trial on the uncertain plant G_d (I + W Lambda), ||Lambda|| = {}, ||W|| = {}, {} Lambda, \
                 for each R: mean over {} seeded draws of Lambda with the min-max band. The learner uses the nominal model.",
                s.lambda_norm,
                s.w_norm,
                structure_name(s.structure),
                s.runs
            ),
            svg,
            files: vec!["fig9.csv".into(), "fig9.svg".into()],
        });
    }
    Ok(out)
}

fn structure_name(s: UncertaintyStructure) -> &'static str {
    match s {
        UncertaintyStructure::Diagonal => "diagonal",
        UncertaintyStructure::Causal => "causal",
    }
}

#[derive(Serialize)]
pub struct NoiseSummary {
    pub std: f64,
    pub seed: u64,
    pub runs: usize,
    /// Mean over runs of the measured-error RMSE, per trial.
    pub rmse: Vec<f64>,
    pub rmse_min: Vec<f64>,
    pub rmse_max: Vec<f64>,
    /// Mean over runs of the true-error RMSE, per trial.
    pub rmse_true: Vec<f64>,
    pub learned_pid_literal: crate::summary::FitSummary,
    /// The initial and learned PIDs on the known task with noise (run 0's generator).
    pub known_task: BTreeMap<String, TaskSummary>,
}

#[derive(Serialize)]
pub struct StepSummary {
    pub trial: usize,
    pub start_time: f64,
    pub amplitude: f64,
    pub location: &'static str,
    pub rmse: Vec<f64>,
    /// RMSE of the disturbed trial and the two after it, keyed by trial.
    pub rmse_trials: BTreeMap<String, f64>,
}

#[derive(Serialize)]
pub struct UncertaintySummary {
    pub lambda_norm: f64,
    pub w_norm: f64,
    pub structure: &'static str,
    pub seed: u64,
    pub runs: usize,
    /// ||L_u - L_e G_Lambda|| (4.26) for run 0's Lambda, keyed by R.
    pub condition_4_26: BTreeMap<String, Option<f64>>,
    pub holds_4_26: BTreeMap<String, Option<bool>>,
    /// (4.28), independent of R; null if G^T Q G + S is singular.
    pub condition_4_28: Option<f64>,
    pub holds_4_28: Option<bool>,
    pub beta_by_r: BTreeMap<String, Option<f64>>,
    /// Mean RMSE per trial over the draws, keyed by R.
    pub rmse_by_r: BTreeMap<String, Vec<f64>>,
    pub rmse_min_by_r: BTreeMap<String, Vec<f64>>,
    pub rmse_max_by_r: BTreeMap<String, Vec<f64>>,
}

#[derive(Serialize, Default)]
pub struct StudiesSummary {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_disturbance: Option<StepSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintySummary>,
}

fn r_key(r: f64) -> String {
    format!("{r}")
}

pub fn summary(res: &StudyResults) -> StudiesSummary {
    let noise = res.noise.as_ref().map(|(s, r)| {
        let b = r.band.clone();
        let mut known_task = BTreeMap::new();
        known_task.insert("initial_pid".to_string(), task_summary(&r.initial_pid));
        if let Some(o) = &r.learned_pid {
            known_task.insert("learned_literal".to_string(), task_summary(o));
        }
        NoiseSummary {
            std: s.std,
            seed: s.seed,
            runs: s.runs,
            rmse: b.mean,
            rmse_min: b.min,
            rmse_max: b.max,
            rmse_true: r.band_true.clone().mean,
            learned_pid_literal: crate::summary::fit_summary(&r.learned),
            known_task,
        }
    });
    let step_disturbance = res.step.as_ref().map(|(s, r)| StepSummary {
        trial: s.trial,
        start_time: s.start_time,
        amplitude: s.amplitude,
        location: match s.location {
            DisturbanceLocation::Output => "output",
            DisturbanceLocation::Input => "input",
        },
        rmse: r.stats.iter().map(|st| st.rmse).collect(),
        rmse_trials: r
            .records
            .iter()
            .map(|(k, rec)| (k.to_string(), rec.rmse()))
            .collect(),
    });
    let uncertainty = res.uncertainty.as_ref().map(|(s, runs)| {
        let c428 = runs
            .first()
            .and_then(|u| u.conditions.as_ref())
            .and_then(|c| c.c428);
        UncertaintySummary {
            lambda_norm: s.lambda_norm,
            w_norm: s.w_norm,
            structure: structure_name(s.structure),
            seed: s.seed,
            runs: s.runs,
            condition_4_26: runs
                .iter()
                .map(|u| (r_key(u.r), u.conditions.as_ref().map(|c| c.c426)))
                .collect(),
            holds_4_26: runs
                .iter()
                .map(|u| (r_key(u.r), u.conditions.as_ref().map(|c| c.c426 < 1.0)))
                .collect(),
            condition_4_28: c428,
            holds_4_28: c428.map(|c| c < 1.0),
            beta_by_r: runs.iter().map(|u| (r_key(u.r), u.beta)).collect(),
            rmse_by_r: runs
                .iter()
                .map(|u| (r_key(u.r), u.band.clone().mean))
                .collect(),
            rmse_min_by_r: runs
                .iter()
                .map(|u| (r_key(u.r), u.band.clone().min))
                .collect(),
            rmse_max_by_r: runs
                .iter()
                .map(|u| (r_key(u.r), u.band.clone().max))
                .collect(),
        }
    });
    StudiesSummary {
        noise,
        step_disturbance,
        uncertainty,
    }
}

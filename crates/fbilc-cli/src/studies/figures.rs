//! CSV and SVG of the robustness studies (Figures 7-9).

use crate::config::Units;
use crate::summary::studies::structure_name;
use anyhow::Result;
use fbilc::robust::StudyResults;
use fbilc::robust::{Band, DisturbanceLocation};
use std::path::Path;

use crate::figures::{write_csv, Figure};
use crate::plot::{self, Panel, Series};

pub(crate) fn band_series(name: &str, b: &Band, color: plotters::style::RGBColor) -> Series {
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

/// The columns of [`noise_band_rows`].
pub(crate) const NOISE_BAND_HEADER: [&str; 7] = [
    "trial",
    "rmse_mean",
    "rmse_min",
    "rmse_max",
    "rmse_true_mean",
    "rmse_true_min",
    "rmse_true_max",
];

/// Per trial: `k`, then the mean, min and max of the measured RMSE `m` and
/// of the true RMSE `t` (a noise study's CSV, one axis or several).
pub(crate) fn noise_band_rows<'a>(
    m: &'a Band,
    t: &'a Band,
) -> impl Iterator<Item = Vec<Option<f64>>> + 'a {
    band_rows(m)
        .zip(band_rows(t))
        .enumerate()
        .map(|(k, (a, b))| {
            let mut row = vec![Some(k as f64)];
            row.extend(a);
            row.extend(b);
            row
        })
}

fn pts(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    t.iter().copied().zip(y.iter().copied()).collect()
}

fn write(dir: &Path, name: &str, svg: &str) -> Result<()> {
    crate::figures::write_svg(dir, name, svg)
}

/// The figures of every study that ran.
pub fn figures(dir: &Path, res: &StudyResults, units: &Units) -> Result<Vec<Figure>> {
    let mut out = Vec::new();
    if let Some((s, r)) = &res.noise {
        out.push(fig7(dir, s, r, units)?);
    }
    if let Some((s, r)) = &res.step {
        out.push(fig8(dir, s, r, units)?);
    }
    if let Some((s, runs)) = &res.uncertainty {
        out.push(fig9(dir, s, runs, units)?);
    }
    if let Some(l) = res.law_uncertainty.as_ref().filter(|l| !l.omega.is_empty()) {
        out.push(fig_law_uncertainty(dir, l)?);
    }
    if let Some((s, r)) = &res.saturation {
        out.push(fig_saturation(dir, s, r, units)?);
    }
    Ok(out)
}

/// The data of Fig. 7: the RMSE bands per trial, and the outputs of run 0.
fn fig7_csv(dir: &Path, r: &fbilc::robust::NoiseResult) -> Result<()> {
    let (m, t) = (&r.band, &r.band_true);
    let mut header = NOISE_BAND_HEADER.to_vec();
    header.push("rmse_run0");
    write_csv(
        &dir.join("fig7_rmse.csv"),
        &header,
        noise_band_rows(m, t).enumerate().map(|(k, mut row)| {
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
    Ok(())
}

fn fig7(
    dir: &Path,
    s: &fbilc::robust::NoiseStudy,
    r: &fbilc::robust::NoiseResult,
    units: &Units,
) -> Result<Figure> {
    let (m, t) = (r.band.clone(), r.band_true.clone());
    fig7_csv(dir, r)?;
    let last = &r.run0.last;
    let time = last.time();
    let learned = r.learned_pid.as_ref();
    let mut outputs = vec![
        Series::reference("y_d", pts(&time, &last.y_d)),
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
        let s = Series::line(
            "learned PID (literal)",
            pts(&o.record.time(), &o.record.y),
            plot::GREEN,
        )
        .dashed();
        outputs.push(if o.diverged {
            let mut s = s.diverged();
            s.name = match o.record.diverged_at {
                Some(k) => format!(
                    "learned PID (literal) — diverged at t = {:.2} s",
                    k as f64 * o.record.ts
                ),
                None => "learned PID (literal) — unstable".into(),
            };
            s
        } else {
            s
        });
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
                y_label: units.rmse(),
                series: vec![
                    band_series("measured error", &m, plot::GREY),
                    band_series("true error", &t, plot::BLUE),
                ],
                log_y: true,
                y_range: None,
                x_range: None,
                ..Default::default()
            },
            Panel {
                title: "Fig. 7b: outputs under noise (run 0)".into(),
                x_label: units.t(),
                y_label: units.y(),
                series: outputs,
                log_y: false,
                y_range: None,
                x_range: None,
                ..Default::default()
            },
        ],
        2,
        (760, 480),
    )?;
    write(dir, "fig7.svg", &svg)?;
    Ok(Figure {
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
    })
}

fn fig8(
    dir: &Path,
    s: &fbilc::robust::StepStudy,
    r: &fbilc::robust::StepResult,
    units: &Units,
) -> Result<Figure> {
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
    let mut series = vec![Series::reference("y_d", pts(&time, &r.records[0].1.y_d))];
    for (i, (k, rec)) in r.records.iter().enumerate() {
        series.push(Series::line(format!("trial {k}"), pts(&time, &rec.y), colors[i % 3]).dashed());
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
                x_label: units.t(),
                y_label: units.y(),
                series,
                log_y: false,
                y_range: None,
                x_range: None,
                ..Default::default()
            },
            Panel {
                title: "Fig. 8b: RMSE per trial".into(),
                x_label: "trial k".into(),
                y_label: units.rmse(),
                series: vec![Series::line("step in one trial", rmse_pts, plot::BLUE).with_markers()],
                log_y: true,
                y_range: None,
                x_range: None,
                ..Default::default()
            },
        ],
        2,
        (760, 480),
    )?;
    write(dir, "fig8.svg", &svg)?;
    Ok(Figure {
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
    })
}

fn fig9(
    dir: &Path,
    s: &fbilc::robust::UncertaintyStudy,
    runs: &[fbilc::robust::UncertaintyRun],
    units: &Units,
) -> Result<Figure> {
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
    let series = runs
        .iter()
        .zip(&bands)
        .enumerate()
        .map(|(i, (u, b))| {
            let (c, d) = plot::nth_style(i + 1);
            band_series(&format!("R = {} I", u.r), b, c).styled(d)
        })
        .collect();
    let svg = plot::render(
        &[Panel {
            title: format!(
                "Fig. 9: RMSE under model uncertainty ({} runs per R)",
                s.runs
            ),
            x_label: "trial k".into(),
            y_label: units.rmse(),
            series,
            log_y: true,
            y_range: None,
            x_range: None,
            ..Default::default()
        }],
        1,
        (820, 520),
    )?;
    write(dir, "fig9.svg", &svg)?;
    Ok(Figure {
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
    })
}

fn fig_saturation(
    dir: &Path,
    st: &fbilc::robust::SaturationStudy,
    r: &fbilc::robust::SaturationResult,
    units: &Units,
) -> Result<Figure> {
    let trials = r.cases.iter().map(|c| c.rmse.len()).max().unwrap_or(0);
    let mut header = vec!["trial".to_string()];
    for c in &r.cases {
        header.push(format!("rmse_{}", c.key));
        header.push(format!("max_abs_u_{}", c.key));
        header.push(format!("saturated_fraction_{}", c.key));
    }
    let href: Vec<&str> = header.iter().map(String::as_str).collect();
    write_csv(
        &dir.join("saturation.csv"),
        &href,
        (0..trials).map(|k| {
            let mut row = vec![Some(k as f64)];
            for c in &r.cases {
                row.push(c.rmse.get(k).copied());
                row.push(c.max_abs_u.get(k).copied());
                row.push(c.saturated_fraction.get(k).copied());
            }
            row
        }),
    )?;
    let per_trial = |v: &[f64]| v.iter().enumerate().map(|(k, y)| (k as f64, *y)).collect();
    // The clipped cases can lie on one another: each has its own stroke.
    let style = |i: usize, name: String, v: &[f64]| {
        let (color, _) = plot::nth_style(i);
        let dash = [
            plot::Dash::Solid,
            plot::Dash::Solid,
            plot::Dash::Dashed,
            plot::Dash::Dotted,
        ]
        .get(i)
        .copied()
        .unwrap_or(plot::Dash::Solid);
        Series::line(name, per_trial(v), color)
            .styled(dash)
            .with_markers()
    };
    let rmse: Vec<Series> = r
        .cases
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let name = match (&c.diverged, c.stalled_at) {
                (Some(_), _) => format!("{} — diverged", c.label),
                _ => c.label.to_string(),
            };
            style(i, name, &c.rmse)
        })
        .collect();
    let mut inputs: Vec<Series> = r
        .cases
        .iter()
        .enumerate()
        .map(|(i, c)| style(i, c.label.to_string(), &c.max_abs_u))
        .collect();
    inputs.push(Series::reference(
        format!("limit u_max = {:.4}", r.limits.u_max),
        vec![
            (0.0, r.limits.u_max),
            ((trials.max(2) - 1) as f64, r.limits.u_max),
        ],
    ));
    let svg = plot::render(
        &[
            Panel {
                title: format!(
                    "Saturation (a): RMSE per trial, |u| <= {:.0} % of the peak input",
                    st.fraction * 100.0
                ),
                x_label: "trial k".into(),
                y_label: units.rmse(),
                series: rmse,
                log_y: true,
                ..Default::default()
            },
            Panel {
                title: "Saturation (b): largest commanded |u| per trial".into(),
                x_label: "trial k".into(),
                y_label: units.input_label("max |u|"),
                series: inputs,
                log_y: false,
                ..Default::default()
            },
        ],
        2,
        (760, 480),
    )?;
    write(dir, "saturation.svg", &svg)?;
    Ok(Figure {
        id: "saturation".into(),
        caption: format!(
            "Actuator saturation (beyond the paper). The drive limits the total input to |u| <= {:.4}{}, {:.0} % \
             of the peak input {:.4} that unconstrained learning needs. (a) RMSE per trial of unconstrained NOILC \
             behind the clipping drive (no anti-windup, clamping, back-calculation with T_t = {:.3} s) and of \
             constrained NOILC, against learning without a limit. (b) The largest input each commands per \
             trial: unconstrained learning keeps asking for more than the drive gives; the constrained learner \
             stays at the limit.",
            r.limits.u_max,
            units.inp(),
            st.fraction * 100.0,
            r.peak_input,
            r.tracking_time
        ),
        svg,
        files: vec!["saturation.csv".into(), "saturation.svg".into()],
    })
}

/// `convergence_uncertainty.svg`: a classic law's long-trial condition over
/// the uncertainty study's causal draws, the band from the least to the
/// greatest value at each frequency, with the line at 1 (docs/laws.md).
fn fig_law_uncertainty(dir: &Path, l: &fbilc::robust::LawSetConvergence) -> Result<Figure> {
    write_csv(
        &dir.join("convergence_uncertainty.csv"),
        &[
            "omega",
            "min_over_draws",
            "max_over_draws",
            "without_uncertainty",
        ],
        (0..l.omega.len()).map(|k| {
            vec![
                Some(l.omega[k]),
                Some(l.band_min[k]),
                Some(l.band_max[k]),
                Some(l.unperturbed[k]),
            ]
        }),
    )?;
    let band = (0..l.omega.len())
        .map(|k| (l.omega[k], l.band_min[k], l.band_max[k]))
        .collect();
    let (first, last) = (l.omega[0], l.omega[l.omega.len() - 1]);
    let series = vec![
        Series::line(
            format!("greatest over the {} draws", l.draws),
            pts(&l.omega, &l.band_max),
            plot::ORANGE,
        )
        .with_band(band),
        Series::line(
            "the actual loop without uncertainty",
            pts(&l.omega, &l.unperturbed),
            plot::BLUE,
        )
        .styled(plot::Dash::Dotted),
        Series::line(
            "1: contraction below",
            vec![(first, 1.0), (last, 1.0)],
            plot::GREY,
        )
        .dashed(),
    ];
    let svg = plot::render(
        &[Panel {
            title: format!(
                "law {}: the long-trial condition over the uncertainty set",
                l.law
            ),
            x_label: "ω [rad/s]".into(),
            y_label: "convergence factor".into(),
            series,
            log_x: true,
            ..Default::default()
        }],
        1,
        (800, 420),
    )?;
    write(dir, "convergence_uncertainty.svg", &svg)?;
    let sup = l.frequency_sup.iter().copied().fold(0.0, f64::max);
    Ok(Figure {
        id: "convergence_uncertainty".into(),
        caption: format!(
            "Law {}: its long-trial condition on each of the {} drawn plants G (I + W Lambda) of \
             the uncertainty study (causal Lambda), least to greatest at each frequency (the \
             greatest sup {sup:.4}); {} of {} draws shown monotone (summary.json \
             studies.uncertainty.law_convergence).",
            l.law, l.draws, l.monotone_draws, l.draws
        ),
        svg,
        files: vec![
            "convergence_uncertainty.csv".into(),
            "convergence_uncertainty.svg".into(),
        ],
    })
}

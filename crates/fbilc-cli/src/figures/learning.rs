//! The learning itself: Fig. 4 (tracking before and after learning) and
//! Fig. 5 (RMSE per trial).

use super::{series_of, write_csv, write_reduced, write_svg, Figure};
use crate::config::Units;
use crate::plot::{self, Panel, Series};
use anyhow::Result;
use fbilc::experiment::ExperimentResult;
use std::path::Path;

/// Fig. 4: desired trajectory and the output before and after learning.
pub fn fig4(dir: &Path, res: &ExperimentResult, units: &Units) -> Result<Figure> {
    let (first, last) = (&res.solution.first, &res.solution.last);
    let t = first.time();
    let kappa = res.solution.stats.len() - 1;
    write_reduced(
        &dir.join("fig4.csv"),
        &["t", "y_d", "y_initial", "y_final"],
        t.len(),
        &[
            &|i| Some(t[i]),
            &|i| Some(first.y_d[i]),
            &|i| Some(first.y[i]),
            &|i| last.y.get(i).copied(),
        ],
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

/// The learning guard's model check (docs/robust-learning.md): the last
/// trial pair's measured error change against the given model's
/// prediction, and the relative mismatch per trial with the warning level.
pub fn fig_model_check(
    dir: &Path,
    res: &ExperimentResult,
    units: &Units,
) -> Result<Option<Figure>> {
    let Some(g) = &res.guard else {
        return Ok(None);
    };
    let Some(last) = g
        .checks
        .iter()
        .rev()
        .find(|c| c.predicted.is_some() && c.measured.is_some())
    else {
        return Ok(None);
    };
    let (pred, meas) = (
        last.predicted.as_deref().unwrap_or_default(),
        last.measured.as_deref().unwrap_or_default(),
    );
    let ts = res.solution.first.ts;
    let r = res.analysis.relative_degree;
    let t: Vec<f64> = (0..pred.len()).map(|i| (i + r) as f64 * ts).collect();
    write_reduced(
        &dir.join("model_check.csv"),
        &["t", "de_predicted", "de_measured"],
        t.len(),
        &[&|i| Some(t[i]), &|i| Some(pred[i]), &|i| Some(meas[i])],
    )?;
    let mismatch: Vec<(f64, f64)> = g
        .checks
        .iter()
        .filter_map(|c| c.given.map(|m| (c.trial as f64, m.mismatch.max(1e-300))))
        .collect();
    let k = mismatch.len();
    // A decade below the lowest point and the warning level, so the log
    // axis carries labels on both sides of the line.
    let lo = mismatch
        .iter()
        .map(|p| p.1)
        .fold(fbilc::ilc::guard::MISMATCH_WARN, f64::min);
    let hi = mismatch.iter().map(|p| p.1).fold(1.0, f64::max);
    let level = vec![
        (1.0, fbilc::ilc::guard::MISMATCH_WARN),
        (k.max(2) as f64, fbilc::ilc::guard::MISMATCH_WARN),
    ];
    let svg = plot::render(
        &[
            Panel {
                title: format!(
                    "Error change from trial {} to {}: measured and predicted by the given model",
                    last.trial - 1,
                    last.trial
                ),
                x_label: units.t(),
                y_label: units.output_label("error change"),
                series: vec![
                    Series::line(
                        "predicted -G (a_k - a_{k-1})",
                        series_of(&t, pred),
                        plot::GREY,
                    )
                    .dashed(),
                    Series::line("measured e_k - e_{k-1}", series_of(&t, meas), plot::BLUE),
                ],
                ..Default::default()
            },
            Panel {
                title: "Model mismatch per trial (relative)".into(),
                x_label: "trial k".into(),
                y_label: "||measured - predicted|| / ||predicted||".into(),
                series: vec![
                    Series::line("model mismatch", mismatch, plot::RED).with_markers(),
                    Series::line("warning level", level, plot::GREY).dashed(),
                ],
                log_y: true,
                y_range: Some((lo / 10.0, hi * 2.0)),
                ..Default::default()
            },
        ],
        1,
        (800, 420),
    )?;
    write_svg(dir, "model_check.svg", &svg)?;
    Ok(Some(Figure {
        id: "model_check".into(),
        caption: format!(
            "The learning guard's model check. Top: the error change of the last trial pair, \
             measured and as the given model predicts it for the applied change of feedforward. \
             Bottom: the relative mismatch per trial; above the dashed line (and above what the \
             noise explains) a trial warns. {}",
            crate::summary::guard::guard_status(g)
        ),
        svg,
        files: vec!["model_check.csv".into(), "model_check.svg".into()],
    }))
}

/// The plant the guard corrected from the trials beside the given one (and
/// the plant actually run, when the experiment simulates one that differs):
/// `P0 f` against `P0`, magnitude and phase on a log-frequency axis.
pub fn fig_plant_correction(
    dir: &Path,
    res: &ExperimentResult,
    given: &fbilc::plant::DiscreteSs,
    actual: &fbilc::plant::DiscreteSs,
) -> Result<Option<Figure>> {
    use fbilc::c64;
    let Some(id) = res
        .guard
        .as_ref()
        .and_then(|g| g.checks.iter().rev().find_map(|c| c.identified.as_ref()))
    else {
        return Ok(None);
    };
    let (omega, p0, pc, pa) = plant_curves(&id.markov, given, actual);
    let db = |z: &c64| 20.0 * z.norm().max(1e-300).log10();
    let phase = unwrapped_phase_deg;
    let (ph0, phc) = (phase(&p0), phase(&pc));
    let pha = pa.as_deref().map(phase);
    write_csv(
        &dir.join("plant_correction.csv"),
        &[
            "omega",
            "given_db",
            "given_deg",
            "corrected_db",
            "corrected_deg",
        ],
        (0..omega.len()).map(|k| {
            vec![
                Some(omega[k]),
                Some(db(&p0[k])),
                Some(ph0[k]),
                Some(db(&pc[k])),
                Some(phc[k]),
            ]
        }),
    )?;
    let pts = |y: Vec<f64>| omega.iter().copied().zip(y).collect::<Vec<_>>();
    let mut mag = vec![
        Series::line(
            "given model P0",
            pts(p0.iter().map(db).collect()),
            plot::GREY,
        )
        .dashed(),
        Series::line(
            "corrected P0 f (from the trials)",
            pts(pc.iter().map(db).collect()),
            plot::BLUE,
        ),
    ];
    let mut ph = vec![
        Series::line("given model P0", pts(ph0), plot::GREY).dashed(),
        Series::line("corrected P0 f (from the trials)", pts(phc), plot::BLUE),
    ];
    if let (Some(pa), Some(pha)) = (&pa, pha) {
        mag.push(
            Series::line(
                "plant actually run (simulation)",
                pts(pa.iter().map(db).collect()),
                plot::ORANGE,
            )
            .styled(crate::plot::Dash::Dotted),
        );
        ph.push(
            Series::line("plant actually run (simulation)", pts(pha), plot::ORANGE)
                .styled(crate::plot::Dash::Dotted),
        );
    }
    let svg = plot::render(
        &[
            Panel {
                title: "plant magnitude: given and corrected from the trials".into(),
                x_label: "ω [rad/s]".into(),
                y_label: "|P| [dB]".into(),
                series: mag,
                log_x: true,
                ..Default::default()
            },
            Panel {
                title: "plant phase".into(),
                x_label: "ω [rad/s]".into(),
                y_label: "arg P [deg]".into(),
                series: ph,
                log_x: true,
                ..Default::default()
            },
        ],
        1,
        (800, 420),
    )?;
    write_svg(dir, "plant_correction.svg", &svg)?;
    Ok(Some(Figure {
        id: "plant_correction".into(),
        caption: format!(
            "The plant corrected from {} trial pairs (P = P0 f, f of {} taps; it explains {:.4} % \
             of the measured output changes, the given model {:.4} %) beside the given model{}.",
            id.pairs,
            id.order,
            100.0 * id.fit,
            100.0 * id.prior_fit,
            if pa.is_some() {
                " and the plant the simulation actually ran"
            } else {
                ""
            }
        ),
        svg,
        files: vec!["plant_correction.csv".into(), "plant_correction.svg".into()],
    }))
}

/// The frequency grid and the given, corrected (`P0 f`) and actual plants'
/// responses on it (the actual one only when it differs from the given).
#[allow(clippy::type_complexity)]
fn plant_curves(
    f: &[f64],
    given: &fbilc::plant::DiscreteSs,
    actual: &fbilc::plant::DiscreteSs,
) -> (
    Vec<f64>,
    Vec<fbilc::c64>,
    Vec<fbilc::c64>,
    Option<Vec<fbilc::c64>>,
) {
    use fbilc::c64;
    use fbilc::plant::freq;
    let ts = given.ts();
    let omega = freq::grid(ts, 400);
    let f_of = |w: f64| -> c64 {
        f.iter()
            .enumerate()
            .map(|(k, f)| c64::from_polar(*f, -w * ts * k as f64))
            .sum()
    };
    let p0: Vec<c64> = omega
        .iter()
        .map(|&w| freq::plant_response(given, w))
        .collect();
    let pc: Vec<c64> = omega.iter().zip(&p0).map(|(&w, p)| p * f_of(w)).collect();
    let pa = (actual != given).then(|| {
        omega
            .iter()
            .map(|&w| freq::plant_response(actual, w))
            .collect()
    });
    (omega, p0, pc, pa)
}

/// The phase of a response along a grid, unwrapped, in degrees.
fn unwrapped_phase_deg(zs: &[fbilc::c64]) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::with_capacity(zs.len());
    for z in zs {
        let mut p = z.arg().to_degrees();
        if let Some(prev) = out.last() {
            p += 360.0 * ((prev - p) / 360.0).round();
        }
        out.push(p);
    }
    out
}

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

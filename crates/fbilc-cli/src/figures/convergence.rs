//! `convergence.svg`: a classic law's long-trial condition against
//! frequency (docs/laws.md), on the model and on the actual loop, with the
//! line at 1 below which the iteration contracts.

use super::{write_csv, write_svg, Figure};
use crate::plot::{self, Panel, Series};
use anyhow::Result;
use fbilc::experiment::{CheckedExperiment, ExperimentResult};
use fbilc::ilc::laws::frequency_condition;
use std::path::Path;

/// The figure of the law the run learned with (`None`: NOILC).
pub fn fig_convergence(
    dir: &Path,
    res: &ExperimentResult,
    exp: &CheckedExperiment,
) -> Result<Option<Figure>> {
    let Some(l) = &res.law else {
        return Ok(None);
    };
    let (model, actual) = (exp.nominal_loop().linear(), exp.actual_loop().linear());
    let omega = fbilc::plant::freq::grid(exp.ts(), 600);
    let on_model = frequency_condition(&model, &model, exp.n(), &l.law, &omega)?;
    let differs = exp.actual != exp.nominal
        || exp
            .loop_form
            .continuous
            .as_ref()
            .is_some_and(|c| c.0 != c.1);
    let on_actual = differs
        .then(|| frequency_condition(&model, &actual, exp.n(), &l.law, &omega))
        .transpose()?;
    let mut header = vec!["omega", "model"];
    if on_actual.is_some() {
        header.push("actual");
    }
    write_csv(
        &dir.join("convergence.csv"),
        &header,
        (0..omega.len()).map(|k| {
            let mut row = vec![Some(omega[k]), Some(on_model[k])];
            if let Some(a) = &on_actual {
                row.push(Some(a[k]));
            }
            row
        }),
    )?;
    let pts = |y: &[f64]| {
        omega
            .iter()
            .copied()
            .zip(y.iter().copied())
            .collect::<Vec<_>>()
    };
    let factor = match l.law {
        fbilc::ilc::laws::Law::Heuristic { .. } => "|Q|² |1 − L G|",
        _ => "|1 − β conj(G) G|",
    };
    let mut series = vec![
        Series::line(format!("{factor} on the model"), pts(&on_model), plot::BLUE),
        Series::line(
            "1: contraction below",
            vec![(omega[0], 1.0), (omega[omega.len() - 1], 1.0)],
            plot::GREY,
        )
        .dashed(),
    ];
    if let Some(a) = &on_actual {
        series.push(
            Series::line(format!("{factor} on the actual loop"), pts(a), plot::ORANGE)
                .styled(plot::Dash::Dotted),
        );
    }
    let svg = plot::render(
        &[Panel {
            title: format!("law {}: the long-trial convergence condition", l.law.name()),
            x_label: "ω [rad/s]".into(),
            y_label: factor.into(),
            series,
            log_x: true,
            ..Default::default()
        }],
        1,
        (800, 420),
    )?;
    write_svg(dir, "convergence.svg", &svg)?;
    let sup = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    Ok(Some(Figure {
        id: "convergence".into(),
        caption: format!(
            "Law {}: {factor} against frequency on the model (sup {:.4}){}; below the line at 1 \
             at every frequency, the iteration contracts on long trials (the lifted norm and \
             spectral radius are in summary.json convergence).",
            l.law.name(),
            sup(&on_model),
            on_actual.as_deref().map_or(String::new(), |a| format!(
                " and on the actual loop (sup {:.4})",
                sup(a)
            ))
        ),
        svg,
        files: vec!["convergence.csv".into(), "convergence.svg".into()],
    }))
}

/// `laws.svg`: `[comparison] laws`, each law's error norm per trial on the
/// same loop and trials, with the plant runs it used.
pub fn fig_laws(dir: &Path, res: &ExperimentResult) -> Result<Option<Figure>> {
    if res.law_comparison.is_empty() {
        return Ok(None);
    }
    let mut header = vec!["trial".to_string()];
    header.extend(
        res.law_comparison
            .iter()
            .map(|c| format!("error_norm_{}", c.law)),
    );
    let href: Vec<&str> = header.iter().map(String::as_str).collect();
    let trials = res.law_comparison[0].error_norm.len();
    write_csv(
        &dir.join("laws.csv"),
        &href,
        (0..trials).map(|k| {
            std::iter::once(Some(k as f64))
                .chain(
                    res.law_comparison
                        .iter()
                        .map(|c| c.error_norm.get(k).copied()),
                )
                .collect()
        }),
    )?;
    let colors = [plot::BLUE, plot::ORANGE, plot::GREEN, plot::SKY, plot::GREY];
    let series = res
        .law_comparison
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let s = Series::line(
                format!("{} ({} plant runs)", c.law, c.plant_runs),
                c.error_norm
                    .iter()
                    .enumerate()
                    .map(|(k, v)| (k as f64, *v))
                    .collect(),
                colors[i % colors.len()],
            );
            // The model-free law follows the gradient law's curve on a
            // linear plant: dashed, so both show.
            if c.law == "model_free" {
                s.dashed()
            } else {
                s
            }
        })
        .collect();
    let svg = plot::render(
        &[Panel {
            title: "the learning laws on the same loop and trials".into(),
            x_label: "trial".into(),
            y_label: "‖e‖₂ over the trial".into(),
            series,
            log_y: true,
            ..Default::default()
        }],
        1,
        (800, 420),
    )?;
    write_svg(dir, "laws.svg", &svg)?;
    Ok(Some(Figure {
        id: "laws".into(),
        caption: format!(
            "[comparison] laws: the error norm ||e||_2 per trial of {} on the same loop, \
             reference and trials from the same initial feedforward; the legend gives the plant \
             runs each used (the model-free law runs the plant three times per update).",
            res.law_comparison
                .iter()
                .map(|c| c.law)
                .collect::<Vec<_>>()
                .join(", ")
        ),
        svg,
        files: vec!["laws.csv".into(), "laws.svg".into()],
    }))
}

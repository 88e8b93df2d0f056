//! `fbilc run`'s `[noise]` study on several axes (docs/mimo.md): its lines
//! on the terminal and `noise.svg` / `noise.csv`, the measured and the true
//! RMSE per trial over the runs ([`fbilc::robust::mimo_noise`]).

use crate::config::mimo::MimoLoaded;
use crate::figures::{write_csv, write_svg};
use crate::plot::{self, Panel};
use crate::studies::figures::{band_series, noise_band_rows, NOISE_BAND_HEADER};
use anyhow::Result;
use fbilc::robust::mimo_noise::MimoNoiseResult;
use std::path::Path;

/// Names by output with values, `x1 2.000e-3, x2 4.000e-3`.
fn by_output(l: &MimoLoaded, v: &[f64]) -> String {
    let r: Vec<String> = l
        .outputs
        .iter()
        .zip(v)
        .map(|(o, x)| format!("{o} {x:.3e}"))
        .collect();
    r.join(", ")
}

/// The standard deviations as configured, `x1 0.002, x2 0.004`.
fn stds(l: &MimoLoaded, v: &[f64]) -> String {
    let r: Vec<String> = l
        .outputs
        .iter()
        .zip(v)
        .map(|(o, x)| format!("{o} {x}{}", l.units.out()))
        .collect();
    r.join(", ")
}

/// The study in a few lines.
pub fn print(l: &MimoLoaded, r: &MimoNoiseResult) {
    let s = &r.study;
    let last = r.band_true.mean.len() - 1;
    say!(
        "  noise study: std {} (seed {}, {} runs; the PIDs act on the measured outputs)",
        stds(l, &s.std),
        s.seed,
        s.runs
    );
    say!(
        "    true RMSE, mean over the runs: trial 0 {:.4e}, trial {last} {:.4e} ({:.4e}..{:.4e}; by output {})",
        r.band_true.mean[0],
        r.band_true.mean[last],
        r.band_true.min[last],
        r.band_true.max[last],
        by_output(l, &r.last_true_by_output)
    );
    say!(
        "    measured RMSE: trial 0 {:.4e}, trial {last} {:.4e}",
        r.band.mean[0],
        r.band.mean[last]
    );
    let total: usize = r.returns.iter().sum();
    let most = r.returns.iter().copied().max().unwrap_or(0);
    match &r.noise_estimate {
        Some(est) => say!(
            "    safeguard: {total} return(s) over the runs (at most {most} in one); run 0's noise estimate {}",
            by_output(l, est)
        ),
        None => say!("    safeguard: off"),
    }
}

/// `noise.svg` (the measured and true RMSE bands) and `noise.csv`.
pub fn figure(l: &MimoLoaded, r: &MimoNoiseResult, out: &Path) -> Result<()> {
    let mut p = Panel {
        title: format!(
            "RMSE under sensor noise (std {}; {} runs)",
            stds(l, &r.study.std),
            r.study.runs
        ),
        x_label: "trial k".into(),
        y_label: l.units.rmse(),
        series: vec![
            band_series("measured error", &r.band, plot::GREY),
            band_series("true error", &r.band_true, plot::BLUE),
        ],
        ..Panel::default()
    };
    p.log_y = true;
    write_svg(out, "noise.svg", &plot::render(&[p], 1, (800, 480))?)?;
    write_csv(
        &out.join("noise.csv"),
        &NOISE_BAND_HEADER,
        noise_band_rows(&r.band, &r.band_true),
    )
}

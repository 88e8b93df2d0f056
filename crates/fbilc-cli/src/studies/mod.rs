//! The robustness studies (Figures 7-9): running them (here), their figures
//! ([`figures`]) and their `summary.json` sections ([`summary`]).

mod figures;
mod summary;

pub use figures::figures;
pub use summary::{summary, StudiesSummary};

use anyhow::{Context, Result};
use fbilc::experiment::Experiment;
use fbilc::robust::{self, NoiseResult, SaturationResult, StepResult, UncertaintyRun};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;

use crate::config::Studies;

/// A progress bar in `multi` (on stderr when it is a terminal, silent
/// otherwise).
fn progress(multi: &MultiProgress, len: usize, what: &str) -> ProgressBar {
    let pb = multi.add(ProgressBar::new(len as u64));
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
    pub saturation: Option<(robust::SaturationStudy, SaturationResult)>,
}

pub fn run(exp: &Experiment, studies: &Studies) -> Result<StudyResults> {
    // The studies are independent: they run side by side (each is parallel
    // inside too), their bars stacked in one display, and their errors are
    // reported in this order.
    let multi = MultiProgress::with_draw_target(if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    });
    let noise = || -> Result<_> {
        match &studies.noise {
            None => Ok(None),
            Some(s) => {
                let pb = progress(&multi, s.runs, "noise (Fig. 7)");
                let r = robust::run_noise(exp, s, &|| pb.inc(1)).context("noise study")?;
                pb.finish_and_clear();
                Ok(Some((*s, r)))
            }
        }
    };
    let step = || -> Result<_> {
        match &studies.step {
            None => Ok(None),
            Some(s) => Ok(Some((
                *s,
                robust::run_step(exp, s).context("step-disturbance study")?,
            ))),
        }
    };
    let uncertainty = || -> Result<_> {
        match &studies.uncertainty {
            None => Ok(None),
            Some(s) => {
                let pb = progress(&multi, s.runs * s.r_values.len(), "uncertainty (Fig. 9)");
                let r =
                    robust::run_uncertainty(exp, s, &|| pb.inc(1)).context("uncertainty study")?;
                pb.finish_and_clear();
                Ok(Some((s.clone(), r)))
            }
        }
    };
    let saturation = || -> Result<_> {
        match &studies.saturation {
            None => Ok(None),
            Some(s) => Ok(Some((
                *s,
                robust::run_saturation(exp, s).context("saturation study")?,
            ))),
        }
    };
    // The saturation study first in its pair: its constrained case is the
    // longest sequential run.
    let ((noise, step), (saturation, uncertainty)) = rayon::join(
        || rayon::join(noise, step),
        || rayon::join(saturation, uncertainty),
    );
    Ok(StudyResults {
        noise: noise?,
        step: step?,
        uncertainty: uncertainty?,
        saturation: saturation?,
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
    if let Some((s, r)) = &res.saturation {
        say!(
            "  saturation: |u| <= {:.4} ({:.0} % of the peak input {:.4} of unconstrained learning)",
            r.limits.u_max,
            100.0 * s.fraction,
            r.peak_input
        );
        for c in &r.cases {
            let largest = c.max_abs_u.iter().copied().fold(0.0f64, f64::max);
            match &c.diverged {
                Some(d) => say!("    {:<32} diverged: {d}", c.label),
                None => say!(
                    "    {:<32} final RMSE {:.5}, largest commanded |u| {largest:.4}, stops improving at trial {}",
                    c.label,
                    c.rmse.last().copied().unwrap_or(f64::NAN),
                    c.stalled_at.map_or("-".into(), |k| k.to_string())
                ),
            }
        }
    }
}

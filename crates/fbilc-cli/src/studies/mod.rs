//! The robustness studies (Figures 7-9) on the terminal: their progress
//! bars and printout, and their figures ([`figures`]). Running them is the
//! library's ([`fbilc::robust::run_studies`]), their `summary.json`
//! sections `fbilc-config`'s.

pub(crate) mod figures;

pub use figures::figures;

use anyhow::{Context, Result};
use fbilc::robust::{run_studies, Study, StudyProgress, StudyResults};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::HashMap;
use std::io::IsTerminal;
use std::sync::Mutex;

use crate::config::Loaded;

/// Progress bars for the Monte Carlo studies, stacked in one display (on
/// stderr when it is a terminal, silent otherwise).
struct Bars {
    multi: MultiProgress,
    bars: Mutex<HashMap<Study, ProgressBar>>,
}

impl Bars {
    fn new() -> Self {
        let multi = MultiProgress::with_draw_target(if std::io::stderr().is_terminal() {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        });
        Self {
            multi,
            bars: Mutex::new(HashMap::new()),
        }
    }

    fn bar(&self, study: Study, total: usize) -> ProgressBar {
        let mut bars = self.bars.lock().unwrap_or_else(|p| p.into_inner());
        bars.entry(study)
            .or_insert_with(|| {
                let pb = self.multi.add(ProgressBar::new(total as u64));
                pb.set_style(
                    ProgressStyle::with_template(
                        "  {msg:<28} [{bar:30}] {pos}/{len} runs ({elapsed})",
                    )
                    .expect("valid template")
                    .progress_chars("=> "),
                );
                pb.set_message(match study {
                    Study::Noise => "noise (Fig. 7)",
                    Study::Uncertainty => "uncertainty (Fig. 9)",
                    Study::Step => "step disturbance (Fig. 8)",
                    Study::Saturation => "saturation",
                });
                pb
            })
            .clone()
    }
}

impl StudyProgress for Bars {
    fn run_done(&self, study: Study, total: usize) {
        self.bar(study, total).inc(1);
    }

    fn finished(&self, study: Study) {
        let bars = self.bars.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(pb) = bars.get(&study) {
            pb.finish_and_clear();
        }
    }
}

/// Runs the experiment's studies with progress bars; errors name the
/// study's section.
pub fn run(loaded: &Loaded) -> Result<StudyResults> {
    run_studies(&loaded.experiment, &loaded.studies, &Bars::new())
        .map_err(|e| crate::config::experiment_error(e, &loaded.task_names))
        .with_context(|| format!("{}: a robustness study failed", loaded.origin))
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
    if let Some(l) = &res.law_uncertainty {
        let max = |v: &mut dyn Iterator<Item = f64>| v.fold(f64::NAN, f64::max);
        say!(
            "  law {} over the {} drawn plants: {} of {} shown monotone; sup_w of its condition up to {}, ||T||_2 up to {}",
            l.law,
            l.draws,
            l.monotone_draws,
            l.draws,
            Some(max(&mut l.frequency_sup.iter().copied()))
                .filter(|v| v.is_finite())
                .map_or("not computed (diagonal Lambda)".into(), |v| format!("{v:.5}")),
            Some(max(&mut l.lifted.iter().map(|c| c.lifted_norm)))
                .filter(|v| v.is_finite())
                .map_or("not computed (N > 2000)".into(), |v| format!("{v:.5}")),
        );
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

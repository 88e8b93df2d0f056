//! The summary card at the top of the report.

use super::{esc, fmt_opt, fmt_radius, margin_cells, row, stability};
use crate::config::Loaded;
use fbilc::experiment::ExperimentResult;
use std::fmt::Write;

/// The summary card: what was run, how well learning tracked, whether
/// convergence is guaranteed, the controller to deploy and every warning.
pub(super) fn summary_card(h: &mut String, loaded: &Loaded, res: &ExperimentResult) {
    let exp = &loaded.experiment;
    let a = &res.analysis;
    let rmse = res.solution.rmse();
    let (first, last) = (rmse[0], *rmse.last().expect("trial 0"));
    let out_unit = loaded.units.out();
    h.push_str("<section class=\"card\" id=\"summary\"><h2>Summary</h2>\n<table>\n");
    let mut kv = |k: &str, v: String| row(h, &[k.to_string(), v]);
    kv(
        "run",
        format!(
            "{}: {} trials of N = {} samples (Ts = {} {}) on {}",
            loaded.name,
            exp.trials,
            a.n,
            exp.nominal.ts(),
            loaded.units.time,
            loaded.model_description
        ),
    );
    kv(
        "RMSE",
        format!(
            "{}{out_unit} in trial 0, {}{out_unit} in trial {} ({:.1}x lower)",
            fmt_opt(Some(first)),
            fmt_opt(Some(last)),
            rmse.len() - 1,
            first / last
        ),
    );
    kv(
        "convergence (beta, (4.6))",
        crate::print::convergence_claim(res),
    );
    if let Some(l) = &res.law {
        kv("learning law", crate::summary::guard::law_status(l));
    }
    if let Some(m) = &loaded.measured {
        kv(
            "robust convergence (measured response)",
            crate::summary::studies::measured_status(m),
        );
    }
    let Some(r) = &res.recommended else {
        kv("feedback controller", res.analysis.controller.clone());
        kv(
            "learned controller",
            fbilc::experiment::run::FEEDFORWARD_ONLY.to_string(),
        );
        h.push_str("</table>\n");
        h.push_str("</section>\n");
        return;
    };
    kv(
        "recommended PID",
        format!(
            "{}: {}{}",
            r.id.label(),
            fbilc_config::text::gains_text(r.gains, 5),
            match res.analysis.pid_family.as_deref() {
                Some(f) if f != "pid (2.5)" => format!(" as {f}"),
                _ => String::new(),
            }
        ),
    );
    kv("its loop", {
        let [gm, pm, ms] = margin_cells(&r.analysis);
        format!(
            "largest pole |z| = {} ({}), gain margin {gm}, phase margin {pm} deg, Ms {ms}",
            fmt_radius(r.analysis.max_pole_radius),
            stability(r.analysis.max_pole_radius),
        )
    });
    kv(
        "known task without feedforward",
        format!(
            "RMSE {}{out_unit} (initial PID {}{out_unit})",
            fmt_opt(r.known_task_rmse),
            fmt_opt(r.initial_pid_known_task_rmse)
        ),
    );
    if let Some(two) = &res.two_dof {
        kv(
            "learned 2-DOF (PID + F)",
            format!(
                "known-task RMSE {}{out_unit} through the model",
                fmt_opt(two.known_task_rmse)
            ),
        );
    }
    h.push_str("</table>\n");
    let mut warnings: Vec<String> = r
        .warnings
        .iter()
        .chain(&res.transfer_warnings)
        .map(crate::summary::warning_text)
        .collect();
    if let Some(Ok(f)) = &res.feedforward {
        warnings.extend(f.warnings.iter().map(|w| w.to_string()));
    }
    if let Some(g) = &res.guard {
        warnings.extend(crate::summary::guard::guard_warning(
            g,
            res.solution.first.ts,
        ));
    }
    if warnings.is_empty() {
        h.push_str("<p>No warnings.</p>\n");
    } else {
        h.push_str("<p><b>Warnings</b></p><ul class=\"warn\">\n");
        for w in warnings {
            let _ = writeln!(h, "<li>{}</li>", esc(&w));
        }
        h.push_str("</ul>\n");
    }
    h.push_str("</section>\n");
}

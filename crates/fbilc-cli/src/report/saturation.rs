//! The saturation study's section of the report.

use super::{esc, fmt_opt, fmt_radius, row, stability};
use std::fmt::Write;

/// The saturation study's section: what each case reached, where it
/// stopped improving, and the PIDs fitted to its last trial.
pub(super) fn saturation_section(
    h: &mut String,
    r: &fbilc::robust::SaturationResult,
    units: &crate::config::Units,
) {
    let _ = writeln!(
        h,
        "<h2 id=\"saturation\">Actuator saturation (beyond the paper)</h2>\n<p>The paper's method assumes the \
         drive applies whatever the controller asks. Here the drive clips the total input to |u| &le; {:.4}{} \
         ({:.0} % of the peak {:.4} that unconstrained learning needs). Unconstrained NOILC behind the clipping \
         drive learns from trials whose input was not what it planned; a PID anti-windup protects the PID's \
         integral, not the feedforward, which keeps growing. Constrained NOILC solves each update as a QP that \
         keeps the limit on the predicted trial.</p>",
        r.limits.u_max,
        esc(&units.inp()),
        100.0 * r.limits.u_max / r.peak_input,
        r.peak_input
    );
    h.push_str("<table>\n");
    row(
        h,
        &[
            "case".into(),
            "final RMSE".into(),
            "best RMSE".into(),
            "stops improving at".into(),
            "largest commanded |u|".into(),
            "clipped samples (last trial)".into(),
            "literal fit (3.17)".into(),
            "constrained fit".into(),
        ],
    );
    let fit = |f: &fbilc::robust::SaturatedFit| match (&f.gains, f.max_pole_radius) {
        (Ok(g), Some(rho)) => format!(
            "Kp {:.4}, Ki {:.4}, Kd {:.4}; |z| {} ({})",
            g[0],
            g[1],
            g[2],
            fmt_radius(rho),
            stability(rho)
        ),
        (Err(e), _) => esc(e),
        _ => "—".into(),
    };
    for c in &r.cases {
        let best = c.rmse.iter().copied().fold(f64::INFINITY, f64::min);
        row(
            h,
            &[
                esc(c.label),
                match &c.diverged {
                    Some(d) => format!("diverged: {}", esc(d)),
                    None => fmt_opt(c.rmse.last().copied()),
                },
                fmt_opt(Some(best)),
                c.stalled_at.map_or("—".into(), |k| format!("trial {k}")),
                fmt_opt(c.max_abs_u.iter().copied().reduce(f64::max)),
                format!(
                    "{:.1} %",
                    100.0 * c.saturated_fraction.last().copied().unwrap_or(0.0)
                ),
                fit(&c.literal),
                fit(&c.constrained),
            ],
        );
    }
    h.push_str("</table>\n");
}

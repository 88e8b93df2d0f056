//! `report.html`: one self-contained page (inline SVG, inline CSS) with the
//! figures, the paper-vs-this-run table and the task table.

use fbilc::experiment::ExperimentResult;
use std::fmt::Write;

use crate::config::Loaded;
use crate::figures::Figure;
use fbilc::robust::StudyResults;

mod card;
pub mod paper;
mod saturation;
#[cfg(test)]
mod tests;

use card::summary_card;
pub use paper::paper_rows;
use saturation::saturation_section;

pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Four decimals, or four significant digits below 1e-3 (an RMSE of 1e-12
/// is not "0.0000").
fn fmt_opt(v: Option<f64>) -> String {
    v.map_or("—".into(), |x| {
        if x != 0.0 && x.abs() < 1e-3 {
            format!("{x:.3e}")
        } else {
            format!("{x:.4}")
        }
    })
}

/// A pole radius with the precision that matters: `1 − 4.1e-9` near the
/// unit circle, eight decimals elsewhere.
pub fn fmt_radius(r: f64) -> String {
    let d = 1.0 - r;
    if d != 0.0 && d.abs() < 1e-4 {
        format!("1 {} {:.1e}", if d > 0.0 { "−" } else { "+" }, d.abs())
    } else {
        format!("{r:.8}")
    }
}

/// `yes`, `marginal` (within 1e-6 of the unit circle) or `no`.
pub fn stability(r: f64) -> &'static str {
    if (1.0 - r).abs() <= 1e-6 {
        "marginal"
    } else if r < 1.0 {
        "yes"
    } else {
        "no"
    }
}

/// Gain margin, phase margin and Ms of a loop as printed; "—" for an
/// unstable loop, whose margins mean nothing.
fn margin_cells(c: &fbilc::experiment::ControllerAnalysis) -> [String; 3] {
    if !c.stable() {
        return ["—".into(), "—".into(), "—".into()];
    }
    [
        fmt_opt(c.margins.gain_margin),
        fmt_opt(c.margins.phase_margin_deg),
        format!("{:.4}", c.margins.sensitivity_peak),
    ]
}

/// One table row; every cell is plain text and is escaped here.
fn row(out: &mut String, cells: &[String]) {
    out.push_str("<tr>");
    for c in cells {
        let _ = write!(out, "<td>{}</td>", esc(c));
    }
    out.push_str("</tr>\n");
}

/// The page's style: readable on screen, A4 landscape in print (the wide
/// figures keep their text legible), no script anywhere.
pub(crate) const STYLE: &str = "body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em;color:#222;line-height:1.4}\
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 8px;text-align:left;vertical-align:top}\
th{background:#eee}figure{margin:1.5em 0}figcaption{font-size:0.95em;color:#444;max-width:1000px}\
.svg svg{max-width:100%;height:auto}code{background:#f4f4f4;padding:0 3px}\
.card{border:2px solid #0072B2;border-radius:6px;padding:0.5em 1.2em;margin:1em 0;background:#f7fbfe}\
.card table{margin:0.5em 0}.card td:first-child{font-weight:bold;white-space:nowrap}.warn{color:#a33}\
nav ol{columns:2;max-width:900px}\
@page{size:A4 landscape;margin:12mm}\
@media print{body{max-width:none;margin:0;padding:0;font-size:10pt}nav{break-after:page}\
figure,.card,tr{break-inside:avoid}h2,h3{break-after:avoid}h2{break-before:page}.card h2,nav h2{break-before:auto}\
.svg svg{max-width:100%;max-height:165mm;width:auto;height:auto}a{color:inherit;text-decoration:none}}";

/// The report's sections in the paper's order, as `(anchor, title)`.
fn sections(loaded: &Loaded, figures: &[Figure]) -> Vec<(&'static str, String)> {
    let has = |ids: &[&str]| figures.iter().any(|f| ids.contains(&f.id.as_str()));
    let known = [
        "fig4",
        "fig5",
        "inputs",
        "errors",
        "poles",
        "bode",
        "nyquist",
        "fig6",
        "fig7",
        "fig8",
        "fig9",
        "fig10",
        "fig11",
        "saturation",
    ];
    let mut v = vec![
        ("summary", "Summary".to_string()),
        ("settings", "Settings (Section 5.1)".into()),
    ];
    if loaded.paper {
        v.push(("paper", "Paper vs this run".into()));
    }
    v.push(("learning", "Learning (Section 5.2, Figs. 4-5)".into()));
    v.push((
        "controllers",
        "Learned controllers (Section 5.2, Fig. 6)".into(),
    ));
    if has(&["fig7", "fig8", "fig9"]) {
        v.push(("robustness", "Robustness (Section 5.2, Figs. 7-9)".into()));
    }
    if has(&["saturation"]) {
        v.push((
            "saturation",
            "Actuator saturation (beyond the paper)".into(),
        ));
    }
    if has(&["fig10", "fig11"]) {
        v.push(("comparison", "Comparison (Section 5.3, Figs. 10-11)".into()));
    }
    if figures.iter().any(|f| !known.contains(&f.id.as_str())) {
        v.push(("other", "Other figures".into()));
    }
    v
}

/// Places the figures named `ids` not placed yet, in the run's order.
fn place(h: &mut String, figures: &[Figure], placed: &mut [bool], ids: &[&str]) {
    for (f, done) in figures.iter().zip(placed.iter_mut()) {
        if !*done && ids.contains(&f.id.as_str()) {
            figure(h, f);
            *done = true;
        }
    }
}

/// One figure with its caption and its data files.
fn figure(h: &mut String, f: &Figure) {
    let _ = writeln!(
        h,
        "<figure id=\"{}\"><div class=\"svg\">{}</div><figcaption>{} Data: {}.</figcaption></figure>",
        f.id,
        f.svg.trim_start_matches(|c| c != '<'),
        esc(&f.caption),
        f.files
            .iter()
            .map(|x| format!("<code>{}</code>", esc(x)))
            .collect::<Vec<_>>()
            .join(", ")
    );
}

pub fn render(
    loaded: &Loaded,
    res: &ExperimentResult,
    studies: &StudyResults,
    figures: &[Figure],
) -> String {
    let mut h = String::new();
    let title = format!("fbilc report: {}", esc(&loaded.name));
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{title}</title>\n<style>{STYLE}</style></head><body>\n\
         <h1>{title}</h1>\n<p>{}</p>\n",
        esc(&loaded.description)
    );
    summary_card(&mut h, loaded, res);
    let sections = sections(loaded, figures);
    h.push_str("<nav><h2>Contents</h2><ol>\n");
    for (id, name) in &sections {
        let _ = writeln!(h, "<li><a href=\"#{id}\">{}</a></li>", esc(name));
    }
    h.push_str("</ol></nav>\n");
    let mut placed = vec![false; figures.len()];
    settings_section(&mut h, loaded, res);
    if loaded.paper {
        h.push_str("<h2 id=\"paper\">Paper vs this run</h2>\n<table>\n<tr><th>quantity</th><th>paper</th><th>this run</th><th>verdict</th></tr>\n");
        for r in paper_rows(loaded, res, studies) {
            row(&mut h, &r);
        }
        h.push_str("</table>\n");
    }
    h.push_str(
        "<h2 id=\"learning\">Learning (Section 5.2, Figs. 4-5)</h2>\n<p>The PID loop with NOILC's feedforward, \
         trial by trial: the outputs, the RMSE, the inputs the drive applied and the error over trials and time.</p>\n",
    );
    place(
        &mut h,
        figures,
        &mut placed,
        &["fig4", "fig5", "inputs", "errors"],
    );
    h.push_str(
        "<h2 id=\"controllers\">Learned controllers (Section 5.2, Fig. 6)</h2>\n<p>The PIDs fitted to the converged \
         trial (Algorithm 2), the baselines' PIDs, their loops and every controller on every task.</p>\n",
    );
    controller_table(&mut h, res);
    two_dof_section(&mut h, res);
    place(&mut h, figures, &mut placed, &["poles", "bode", "nyquist"]);
    task_table(&mut h, res);
    place(&mut h, figures, &mut placed, &["fig6"]);
    let robust = ["fig7", "fig8", "fig9"];
    if figures.iter().any(|f| robust.contains(&f.id.as_str())) {
        h.push_str(
            "<h2 id=\"robustness\">Robustness (Section 5.2, Figs. 7-9)</h2>\n<p>Measurement noise, a step \
             disturbance during a trial, and model uncertainty, each over seeded runs.</p>\n",
        );
        place(&mut h, figures, &mut placed, &robust);
    }
    if let Some((_, r)) = &studies.saturation {
        saturation_section(&mut h, r, &loaded.units);
        place(&mut h, figures, &mut placed, &["saturation"]);
    }
    let comparison = ["fig10", "fig11"];
    if figures.iter().any(|f| comparison.contains(&f.id.as_str())) {
        h.push_str(
            "<h2 id=\"comparison\">Comparison (Section 5.3, Figs. 10-11)</h2>\n<p>The proposed method against \
             norm-optimal PID-type ILC, IFT and DL-IFT from the same initial PID.</p>\n",
        );
        place(&mut h, figures, &mut placed, &comparison);
    }
    let rest: Vec<&str> = figures
        .iter()
        .zip(&placed)
        .filter(|(_, p)| !**p)
        .map(|(f, _)| f.id.as_str())
        .collect();
    if !rest.is_empty() {
        h.push_str("<h2 id=\"other\">Other figures</h2>\n");
        place(&mut h, figures, &mut placed, &rest);
    }
    h.push_str("<p>Generated by fbilc ");
    h.push_str(env!("CARGO_PKG_VERSION"));
    h.push_str("; every number on this page is computed by the run, none is copied from the paper except in the column \"paper\".</p>\n</body></html>\n");
    h
}

/// The settings table.
fn settings_section(h: &mut String, loaded: &Loaded, res: &ExperimentResult) {
    let exp = &loaded.experiment;
    let a = &res.analysis;
    h.push_str("<h2 id=\"settings\">Settings (Section 5.1)</h2>\n<table>\n");
    row(
        h,
        &["model (learner)".into(), loaded.model_description.clone()],
    );
    if let Some(d) = &loaded.actual_description {
        row(h, &["actual plant".into(), d.clone()]);
    }
    row(
        h,
        &[
            "Ts, N".into(),
            format!("{} s, {} lifted samples", exp.nominal.ts(), a.n),
        ],
    );
    if exp.is_paper_loop() {
        row(
            h,
            &[
                "initial PID".into(),
                format!(
                    "Kp = {}, Ki = {}, Kd = {}",
                    exp.pid.kp, exp.pid.ki, exp.pid.kd
                ),
            ],
        );
    } else {
        let form = &exp.loop_form;
        row(
            h,
            &[
                "feedback controller".into(),
                format!(
                    "{}; {} feedback, learned signal at the {}",
                    a.controller,
                    if form.continuous.is_some() {
                        "continuous"
                    } else {
                        "sampled"
                    },
                    form.injection.name()
                ),
            ],
        );
    }
    row(
        h,
        &[
            "weights".into(),
            format!(
                "Q = {}, R = {}, S = {}",
                crate::summary::describe_weight(&exp.weights.q),
                crate::summary::describe_weight(&exp.weights.r),
                crate::summary::describe_weight(&exp.weights.s)
            ),
        ],
    );
    row(
        h,
        &[
            "trials".into(),
            format!("kappa = {} (trials 0..={})", exp.trials, exp.trials),
        ],
    );
    row(
        h,
        &[
            "lifted model".into(),
            format!(
                "g_1 = {:.6e}, cond(G_d) = {}, beta = {} (backend {})",
                a.g1,
                a.cond_gd
                    .map_or("not computed".into(), |c| format!("{c:.4e}")),
                a.beta.map_or("not computed".into(), |b| format!("{b:.6}")),
                a.backend.name()
            ),
        ],
    );
    h.push_str("</table>\n");
}

/// Every controller's loop on the actual plant.
fn controller_table(h: &mut String, res: &ExperimentResult) {
    if res.controllers.iter().any(|c| c.general.is_none()) {
        h.push_str("<h3>Controllers</h3>\n<p>Every PID run on the tasks, analysed on the actual plant. \
            Margins follow python-control's convention (the crossing closest to instability; a gain margin below 1 \
            is a lower gain margin of a conditionally stable loop). <code>model_based_best</code> is a model-based \
            reference (it minimises the known task's RMSE by simulation under the same constraint), not a learned PID.</p>\n\
            <table>\n<tr><th>controller</th><th>Kp</th><th>Ki</th><th>Kd</th><th>largest pole |z|</th><th>stable</th>\
            <th>gain margin</th><th>phase margin [deg]</th><th>Ms</th></tr>\n");
        for c in res.controllers.iter().filter(|c| c.general.is_none()) {
            row(
                h,
                &[
                    c.id.label(),
                    fbilc_config::text::gain_text(c.gains.kp, 5),
                    fbilc_config::text::gain_text(c.gains.ki, 5),
                    fbilc_config::text::gain_text(c.gains.kd, 5),
                    fmt_radius(c.max_pole_radius),
                    stability(c.max_pole_radius).into(),
                ]
                .into_iter()
                .chain(margin_cells(c))
                .collect::<Vec<_>>(),
            );
        }
        h.push_str("</table>\n");
    }
}

/// The learned 2-DOF controller: F's structure, coefficients, poles and fit.
fn two_dof_section(h: &mut String, res: &ExperimentResult) {
    match (&res.feedforward, &res.two_dof) {
        (Some(Ok(f)), Some(two)) => {
            let ff = &f.feedforward;
            let _ = write!(
                h,
                "<h3>Learned 2-DOF controller</h3>\n<p>The recommended PID <code>{}</code> with a reference \
                 feedforward F fitted to the learned trial's own data (no model; docs/transfer.md): \
                 <code>u = F(y_d) + C (y_d − y)</code>.</p>\n<table>\n",
                esc(&two.pid_id.key())
            );
            let poles = ff
                .poles
                .iter()
                .map(|z| format!("{:.6}{:+.6}i", z.re, z.im))
                .collect::<Vec<_>>()
                .join(", ");
            for (k, v) in [
                ("structure".to_string(), ff.structure.describe()),
                ("data".into(), ff.data.key().into()),
                ("a (denominator)".into(), format!("{:?}", ff.a)),
                (
                    format!("b (taps on y_d(t{:+}..))", ff.taps_from),
                    format!("{:?}", ff.b),
                ),
                (
                    "poles of F".into(),
                    if poles.is_empty() {
                        "none (FIR)".into()
                    } else {
                        poles
                    },
                ),
                (
                    "largest pole |z|, least damping".into(),
                    if ff.poles.is_empty() {
                        "no poles".into()
                    } else {
                        format!("{:.6}, {:.3}", ff.max_pole_radius, ff.min_damping())
                    },
                ),
                (
                    "pole region needed".into(),
                    if ff.constrained {
                        "yes".into()
                    } else {
                        "no".into()
                    },
                ),
                (
                    "relative residual on the trial".into(),
                    format!("{:.3e}", ff.fit_relative_residual),
                ),
                ("conditioning".into(), format!("{:.3e}", ff.conditioning)),
                (
                    "known-task RMSE (model)".into(),
                    fmt_opt(two.known_task_rmse),
                ),
            ] {
                row(h, &[k, v]);
            }
            h.push_str("</table>\n");
            let texts = f.warnings.iter().map(|w| w.to_string()).chain(
                res.transfer_warnings
                    .iter()
                    .map(crate::summary::warning_text),
            );
            for w in texts {
                let _ = writeln!(h, "<p><b>warning:</b> {}</p>", esc(&w));
            }
        }
        (Some(Err(e)), _) => {
            let _ = writeln!(
                h,
                "<h3>Learned 2-DOF controller</h3>\n<p>No learned feedforward: {}</p>",
                esc(&e.to_string())
            );
        }
        _ => {}
    }
}

/// Every controller on every task, and NOILC relearned on each.
fn task_table(h: &mut String, res: &ExperimentResult) {
    // No tasks, no section: an empty table says nothing.
    if res
        .tasks
        .iter()
        .all(|t| t.relearned.is_none() && t.controllers.is_empty())
    {
        return;
    }
    let a = &res.analysis;
    h.push_str("<h3>Tasks</h3>\n<p>Every controller run on every task: a PID alone with no feedforward (3.21), \
        the 2-DOF controllers with their feedforward on the task's reference, and NOILC relearned on the task itself \
        (what relearning would reach).</p>\n<table>\n<tr><th>task</th><th>controller</th><th>RMSE (whole run)</th><th>RMSE (new part)</th><th>largest pole |z|</th><th>diverged</th></tr>\n");
    for t in &res.tasks {
        if let Some(r) = &t.relearned {
            let (rmse, new, div) = match r {
                Ok(r) => (Some(r.rmse), r.rmse_new, "no"),
                Err(_) => (None, None, "yes"),
            };
            row(
                h,
                &[
                    t.name.clone(),
                    "NOILC relearned on this task".into(),
                    fmt_opt(rmse),
                    fmt_opt(new),
                    format!("{:.4}", a.max_pole_radius),
                    div.into(),
                ],
            );
        }
        for (id, o) in &t.controllers {
            row(
                h,
                &[
                    t.name.clone(),
                    id.label(),
                    fmt_opt(o.rmse),
                    fmt_opt(o.rmse_new),
                    format!("{:.4}", o.max_pole_radius),
                    if o.diverged {
                        "yes".into()
                    } else {
                        "no".into()
                    },
                ],
            );
        }
    }
    h.push_str("</table>\n");
}

//! `report.html`: one self-contained page (inline SVG, inline CSS) with the
//! figures, the paper-vs-this-run table and the task table.

use fbilc::experiment::{ControllerId, ExperimentResult};
use fbilc::plant::dc_motor;
use std::fmt::Write;

use crate::config::Loaded;
use crate::figures::Figure;
use fbilc::robust::StudyResults;

/// What the paper reports for Section 5.2, quoted for comparison.
pub mod paper {
    /// "stable convergence of the RMSE to a constant value of about 0.012".
    pub const FINAL_RMSE: f64 = 0.012;
    /// Trials of Section 5.2.
    pub const TRIALS: usize = 20;
}

pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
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

/// The table "paper vs this run": each row a quantity, the paper's claim, the
/// measured value and whether they agree. Only meaningful for the paper's
/// experiments (their names start with `paper`).
pub fn paper_rows(
    loaded: &Loaded,
    res: &ExperimentResult,
    studies: &StudyResults,
) -> Vec<[String; 4]> {
    let rmse = res.solution.rmse();
    let last = *rmse.last().expect("at least trial 0");
    let within = |x: f64, y: f64, rel: f64| (x - y).abs() <= rel * y.abs();
    let mut rows = vec![];
    rows.push([
        format!("RMSE after {} trials (Fig. 5)", rmse.len() - 1),
        format!("about {}", paper::FINAL_RMSE),
        format!("{last:.5}"),
        if rmse.len() - 1 == paper::TRIALS && within(last, paper::FINAL_RMSE, 0.1) {
            "agrees (within 10%)".into()
        } else {
            "differs".into()
        },
    ]);
    rows.push([
        "RMSE of the initial PID loop (trial 0)".into(),
        "not reported".into(),
        format!("{:.4}", rmse[0]),
        "—".into(),
    ]);
    let a = &res.analysis;
    rows.push([
        "Initial loop stable, largest pole |z| (4.5)".into(),
        "stable (stated)".into(),
        format!("{:.6}", a.max_pole_radius),
        if a.max_pole_radius < 1.0 {
            "agrees".into()
        } else {
            "differs".into()
        },
    ]);
    rows.push([
        "Convergence factor beta (4.6)/(4.27)".into(),
        "beta < 1 required".into(),
        a.beta.map_or("not computed".into(), |b| format!("{b:.6}")),
        if a.beta.is_some_and(|b| b < 1.0) {
            "agrees".into()
        } else {
            "differs".into()
        },
    ]);
    let g = loaded.experiment.pid;
    rows.push([
        "Initial PID gains".into(),
        "Kp = 0.2, Ki = 0.1, Kd = 0.05 \"from Ziegler-Nichols\"".into(),
        format!("used as given: Kp = {}, Ki = {}, Kd = {}", g.kp, g.ki, g.kd),
        "no ZN table gives these (they imply Ti/Td = 8; ZN gives 4)".into(),
    ]);
    match &res.literal {
        Ok(l) => rows.push([
            "Learned PID of Algorithm 2 (3.17)".into(),
            "tracks new tasks well (Fig. 6)".into(),
            format!(
                "Kp = {:.4}, Ki = {:.4}, Kd = {:.4}; largest pole |z| = {:.4}",
                l.fit.gains.kp, l.fit.gains.ki, l.fit.gains.kd, l.max_pole_radius
            ),
            if l.stable {
                "stable loop".into()
            } else {
                "differs: the literal fit closes an unstable loop and diverges on every task".into()
            },
        ]),
        Err(e) => rows.push([
            "Learned PID of Algorithm 2 (3.17)".into(),
            "tracks new tasks well (Fig. 6)".into(),
            e.to_string(),
            "differs".into(),
        ]),
    }
    if let Some((s, r)) = &studies.noise {
        let b = r.band.clone();
        let bt = r.band_true.clone();
        let k = b.mean.len() - 1;
        rows.push([
            format!("Noise std {} (Fig. 7): learning", s.std),
            "\"the final output trajectory is able to follow the desired trajectory\"".into(),
            format!(
                "final RMSE of the measured error {:.4} (the noise alone is {}), of the true error {:.4}; mean of {} runs",
                b.mean[k], s.std, bt.mean[k], r.rmse.len()
            ),
            if bt.mean[k] < 0.5 * s.std { "agrees".into() } else { "differs".into() },
        ]);
        let learned = r.learned_pid.as_ref();
        rows.push([
            "Noise: learned PID".into(),
            "\"suppresses random disturbances well\"".into(),
            match learned {
                Some(o) if !o.diverged => format!("RMSE {:.4}", o.rmse.unwrap_or(f64::NAN)),
                Some(o) => format!("diverged (largest pole |z| = {:.3})", o.max_pole_radius),
                None => "the fit failed".into(),
            },
            match learned {
                Some(o) if !o.diverged => "stable".into(),
                _ => "differs: the literal fit from noisy data is unstable".into(),
            },
        ]);
    }
    if let Some((s, r)) = &studies.step {
        let rm = |k: usize| r.stats.get(k).map_or(f64::NAN, |st| st.rmse);
        rows.push([
            format!(
                "Step {} at t = {} s in trial {} (Fig. 8)",
                s.amplitude, s.start_time, s.trial
            ),
            "compensated within the trial; output converges again in later trials".into(),
            format!(
                "RMSE trial {}: {:.4}, {}: {:.4}, {}: {:.4}, {}: {:.4}; last trial {:.4}",
                s.trial.saturating_sub(1),
                rm(s.trial.saturating_sub(1)),
                s.trial,
                rm(s.trial),
                s.trial + 1,
                rm(s.trial + 1),
                s.trial + 2,
                rm(s.trial + 2),
                rm(r.stats.len() - 1)
            ),
            "see Fig. 8".into(),
        ]);
    }
    if let Some((s, runs)) = &studies.uncertainty {
        let c: Vec<String> = runs
            .iter()
            .map(|u| match &u.conditions {
                Some(c) => format!(
                    "R = {}: {:.4}{}",
                    u.r,
                    c.c426,
                    if c.c426 < 1.0 { "" } else { " (fails)" }
                ),
                None => format!("R = {}: not computed (dense matrices over budget)", u.r),
            })
            .collect();
        rows.push([
            format!(
                "Uncertainty ||Lambda|| = {}, ||W|| = {}: condition (4.26)",
                s.lambda_norm, s.w_norm
            ),
            "satisfied".into(),
            c.join("; "),
            if runs
                .iter()
                .all(|u| u.conditions.as_ref().is_some_and(|c| c.c426 < 1.0))
            {
                "agrees".into()
            } else {
                "differs".into()
            },
        ]);
        let c428 = runs
            .first()
            .and_then(|u| u.conditions.as_ref())
            .and_then(|c| c.c428);
        rows.push([
            "Uncertainty: sufficient condition (4.28)".into(),
            "derived for R = r I".into(),
            c428.map_or("undefined (G^T Q G + S singular)".into(), |c| {
                format!("{c:.4}")
            }),
            match c428 {
                Some(c) if c < 1.0 => "holds".into(),
                Some(_) => "does not hold".into(),
                None => "—".into(),
            },
        ]);
        let finals: Vec<String> = runs
            .iter()
            .map(|u| {
                let b = u.band.clone();
                format!("R = {}: {:.4}", u.r, b.mean[b.mean.len() - 1])
            })
            .collect();
        rows.push([
            "Uncertainty: final RMSE per R (Fig. 9)".into(),
            "\"slightly degraded\"; R changes the speed, not the convergence".into(),
            finals.join("; "),
            "see Fig. 9".into(),
        ]);
    }
    if let Some(Ok(f)) = &res.constrained {
        let per_task: Vec<String> = res
            .tasks
            .iter()
            .map(|t| {
                let v = t
                    .controllers
                    .iter()
                    .find(|(id, _)| *id == ControllerId::LearnedConstrained)
                    .and_then(|(_, o)| o.rmse_new.or(o.rmse));
                let part = if t.new_from.is_some() {
                    " new part"
                } else {
                    ""
                };
                format!("{}{part} {}", t.name, fmt_opt(v))
            })
            .collect();
        rows.push([
            "Stable learned PID (constrained fit, this project)".into(),
            "—".into(),
            format!(
                "Kp = {:.4}, Ki = {:.4}, Kd = {:.4}; largest pole |z| = {:.4}; RMSE {}",
                f.pid.gains.kp,
                f.pid.gains.ki,
                f.pid.gains.kd,
                f.pid.max_pole_radius,
                per_task.join(", ")
            ),
            "stable by construction; compare with the initial PID in the task table".into(),
        ]);
    }
    if let Some(c) = &res.comparison {
        let last = |r: &Result<fbilc::baselines::TuningResult, fbilc::Error>| match r {
            Ok(t) => format!(
                "{:.4} after {} experiments",
                t.rmse.last().copied().unwrap_or(f64::NAN),
                t.experiments.last().copied().unwrap_or(0)
            ),
            Err(e) => e.to_string(),
        };
        let proposed = res.solution.rmse();
        rows.push([
            "Fig. 10: final RMSE on the known task".into(),
            "proposed converges faster than DL-IFT and PID-type ILC, with lower error".into(),
            format!(
                "proposed {:.4} after {} experiments; PID-type ILC {}; DL-IFT {}; IFT {}",
                proposed.last().copied().unwrap_or(f64::NAN),
                proposed.len(),
                last(&c.pid_ilc),
                last(&c.dl_ift),
                last(&c.ift)
            ),
            "see Fig. 10".into(),
        ]);
        rows.push([
            "Ziegler-Nichols PID on (5.3)".into(),
            "used as a comparison in Fig. 11".into(),
            match &c.zn {
                Ok((u, g)) => format!(
                    "Ku = {:.4}, Tu = {:.4} s: Kp = {:.4}, Ki = {:.4}, Kd = {:.4}",
                    u.ku, u.tu, g.kp, g.ki, g.kd
                ),
                Err(e) => e.to_string(),
            },
            if c.zn.is_ok() {
                "computed".into()
            } else {
                "differs: not defined on this model".into()
            },
        ]);
    }
    let printed = dc_motor::printed_5_3();
    if let Ok(zoh) = dc_motor::table1_zoh(dc_motor::PAPER_TS) {
        rows.push([
            "Model (5.3) = ZOH of (5.1) with Table 1 at Ts = 0.01 s".into(),
            format!(
                "A_d[0][0] = {}, B_d[2] = {}",
                printed.a()[(0, 0)],
                printed.b()[2]
            ),
            format!(
                "ZOH gives A_d[0][0] = {:.4}, B_d[2] = {:.3e}",
                zoh.a()[(0, 0)],
                zoh.b()[2]
            ),
            "differs: both models are shipped (configs/paper-table1-zoh.toml)".into(),
        ]);
    }
    rows
}

/// The page's style: readable on screen, A4 landscape in print (the wide
/// figures keep their text legible), no script anywhere.
const STYLE: &str = "body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em;color:#222;line-height:1.4}\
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

/// The saturation study's section: what each case reached, where it
/// stopped improving, and the PIDs fitted to its last trial.
fn saturation_section(
    h: &mut String,
    r: &fbilc::robust::SaturationResult,
    units: &crate::config::Units,
) {
    let _ = writeln!(
        h,
        "<h2 id=\"saturation\">Actuator saturation (beyond the paper)</h2>\n<p>The paper's method assumes the \
         drive applies whatever the controller asks. Here the drive clips the total input to |u| &le; {:.4} {} \
         ({:.0} % of the peak {:.4} that unconstrained learning needs). Unconstrained NOILC behind the clipping \
         drive learns from trials whose input was not what it planned; a PID anti-windup protects the PID's \
         integral, not the feedforward, which keeps growing. Constrained NOILC solves each update as a QP that \
         keeps the limit on the predicted trial.</p>",
        r.limits.u_max,
        esc(&units.input),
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

/// The summary card: what was run, how well learning tracked, whether
/// convergence is guaranteed, the controller to deploy and every warning.
fn summary_card(h: &mut String, loaded: &Loaded, res: &ExperimentResult) {
    let exp = &loaded.experiment;
    let a = &res.analysis;
    let rmse = res.solution.rmse();
    let (first, last) = (rmse[0], *rmse.last().expect("trial 0"));
    let out_unit = &loaded.units.output;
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
            "{} {out_unit} in trial 0, {} {out_unit} in trial {} ({:.1}x lower)",
            fmt_opt(Some(first)),
            fmt_opt(Some(last)),
            rmse.len() - 1,
            first / last
        ),
    );
    kv(
        "convergence (beta, (4.6))",
        match a.beta {
            Some(b) if b < 1.0 => {
                format!("beta = {b:.6} < 1: Theorem 4.1 guarantees monotone convergence")
            }
            Some(b) => format!("beta = {b:.6} >= 1: Theorem 4.1 does not apply"),
            None => format!(
                "not computed (N = {} above the dense limit; backend {})",
                a.n,
                a.backend.name()
            ),
        },
    );
    let r = &res.recommended;
    kv(
        "recommended PID",
        format!(
            "{}: Kp = {:.5}, Ki = {:.5}, Kd = {:.5}",
            r.id.label(),
            r.gains.kp,
            r.gains.ki,
            r.gains.kd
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
            "RMSE {} {out_unit} (initial PID {} {out_unit})",
            fmt_opt(r.known_task_rmse),
            fmt_opt(r.initial_pid_known_task_rmse)
        ),
    );
    if let Some(two) = &res.two_dof {
        kv(
            "learned 2-DOF (PID + F)",
            format!(
                "known-task RMSE {} {out_unit} through the model",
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
    let exp = &loaded.experiment;
    let a = &res.analysis;
    h.push_str("<h2 id=\"settings\">Settings (Section 5.1)</h2>\n<table>\n");
    row(
        &mut h,
        &["model (learner)".into(), loaded.model_description.clone()],
    );
    if let Some(d) = &loaded.actual_description {
        row(&mut h, &["actual plant".into(), d.clone()]);
    }
    row(
        &mut h,
        &[
            "Ts, N".into(),
            format!("{} s, {} lifted samples", exp.nominal.ts(), a.n),
        ],
    );
    row(
        &mut h,
        &[
            "initial PID".into(),
            format!(
                "Kp = {}, Ki = {}, Kd = {}",
                exp.pid.kp, exp.pid.ki, exp.pid.kd
            ),
        ],
    );
    row(
        &mut h,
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
        &mut h,
        &[
            "trials".into(),
            format!("kappa = {} (trials 0..={})", exp.trials, exp.trials),
        ],
    );
    row(
        &mut h,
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
    if !res.controllers.is_empty() {
        h.push_str("<h3>Controllers</h3>\n<p>Every PID run on the tasks, analysed on the actual plant. \
            Margins follow python-control's convention (the crossing closest to instability; a gain margin below 1 \
            is a lower gain margin of a conditionally stable loop). <code>model_based_best</code> is a model-based \
            reference (it minimises the known task's RMSE by simulation under the same constraint), not a learned PID.</p>\n\
            <table>\n<tr><th>controller</th><th>Kp</th><th>Ki</th><th>Kd</th><th>largest pole |z|</th><th>stable</th>\
            <th>gain margin</th><th>phase margin [deg]</th><th>Ms</th></tr>\n");
        for c in &res.controllers {
            row(
                &mut h,
                &[
                    c.id.label(),
                    format!("{:.5}", c.gains.kp),
                    format!("{:.5}", c.gains.ki),
                    format!("{:.5}", c.gains.kd),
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
                    "largest pole |z|".into(),
                    format!("{:.6}", ff.max_pole_radius),
                ),
                (
                    "stability bound active".into(),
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
                row(&mut h, &[k, v]);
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
    place(&mut h, figures, &mut placed, &["poles", "bode", "nyquist"]);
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
                &mut h,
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
                &mut h,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pole_radii_near_the_unit_circle_keep_their_distance() {
        assert_eq!(fmt_radius(0.99999999588), "1 − 4.1e-9");
        assert_eq!(stability(0.99999999588), "marginal");
        assert_eq!(fmt_radius(1.00002), "1 + 2.0e-5");
        assert_eq!(fmt_radius(0.9887270652), "0.98872707");
        assert_eq!(stability(0.9887), "yes");
        assert_eq!(stability(9.66), "no");
        assert_eq!(fmt_opt(Some(1.2e-12)), "1.200e-12");
    }
}

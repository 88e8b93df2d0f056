//! `report.html` of a MIMO run: one self-contained page (inline SVG, the
//! SISO report's CSS) with the loop, the learning per output, the learned
//! controllers and every controller on every task (docs/mimo.md).

use crate::config::mimo::MimoLoaded;
use crate::report::{esc, STYLE};
use fbilc::experiment::mimo::MimoResult;
use std::fmt::Write as _;

fn num(x: f64) -> String {
    if x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e5) {
        format!("{x:.3e}")
    } else {
        format!("{x:.4}")
    }
}

/// A factor near 1 with the digits that matter: `1 − 5.0e-12`.
fn near_one(x: Option<f64>) -> String {
    match x {
        Some(v) if v > 0.999 && v < 1.0 => format!("1 − {:.1e}", 1.0 - v),
        other => opt(other),
    }
}

/// `s` with its first letter upper-case.
fn sentence(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map_or(String::new(), |f| f.to_uppercase().chain(c).collect())
}

fn opt(x: Option<f64>) -> String {
    x.map_or("—".into(), num)
}

/// The page's head: the title, the experiment in words, its weights and limits.
fn head(l: &MimoLoaded, res: &MimoResult) -> String {
    let (outs, ins) = (&l.outputs, &l.inputs);
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>{STYLE}</style></head><body>\n<h1>{t}</h1>\n<p>{d}</p>\n<p>Model: {m}{a}. Outputs {o}; inputs {i}; N = {n}; backend {b}.</p>\n",
        t = esc(&l.name),
        d = esc(&l.description),
        m = esc(&l.model_description),
        a = l.actual_description.as_ref().map_or(String::new(), |a| format!("; trials on the actual plant: {}", esc(a))),
        o = esc(&outs.join(", ")),
        i = esc(&ins.join(", ")),
        n = l.experiment.reference.len() - 1,
        b = res.backend,
    );
    let _ = writeln!(
        h,
        "<p>{}.{}</p>",
        esc(&sentence(&crate::mimo::weights_text(l))),
        crate::mimo::limits_text(l).map_or(String::new(), |t| format!(" {}.", esc(&sentence(&t))))
    );
    h
}

/// The page; `figures` are `(caption, svg)` pairs in order.
pub fn render(l: &MimoLoaded, res: &MimoResult, figures: &[(&str, String)]) -> String {
    let (outs, ins) = (&l.outputs, &l.inputs);
    let mut h = head(l, res);
    let an = &res.analysis;
    let _ = write!(
        h,
        "<h2>Initial loop</h2>\n<p>Controller: {}. Largest pole modulus {}; beta {}; cond(G_d) {}.</p>\n<table><tr><th>input</th><th>PID (kp, ki, kd)</th><th>GM</th><th>PM [deg]</th><th>Ms</th><th>disk margin</th><th>disk phase [deg]</th></tr>\n",
        esc(&l.controller_description),
        near_one(Some(an.max_pole_radius)),
        near_one(an.beta),
        opt(an.cond_gd)
    );
    let pids = l.experiment.controller.pid_gains();
    for (i, (name, m)) in ins.iter().zip(&an.margins).enumerate() {
        let gains = match &pids {
            Some(g) => format!("{}, {}, {}", num(g[i].kp), num(g[i].ki), num(g[i].kd)),
            None => "-".into(),
        };
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{gains}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(name),
            opt(m.margins.gain_margin),
            opt(m.margins.phase_margin_deg),
            num(m.margins.sensitivity_peak),
            num(m.disk_alpha),
            num(m.disk_phase_deg)
        );
    }
    h.push_str("</table>\n<h2>Learning: RMSE per trial</h2>\n<table><tr><th>trial</th><th>all outputs</th>");
    for o in outs {
        let _ = write!(h, "<th>{}</th>", esc(o));
    }
    h.push_str("</tr>\n");
    for (k, t) in res.trials.iter().enumerate() {
        let _ = write!(h, "<tr><td>{k}</td><td>{}</td>", num(t.rmse));
        for v in &t.rmse_by_output {
            let _ = write!(h, "<td>{}</td>", num(*v));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n<h2>Learned controllers</h2>\n<ul>\n");
    match &res.literal {
        Ok(f) => {
            let _ = writeln!(
                h,
                "<li>Literal (3.17) per axis: the MIMO loop's largest pole modulus {}{}.</li>",
                num(f.max_pole_radius),
                if f.max_pole_radius >= 1.0 {
                    " (<b>unstable</b>)"
                } else {
                    ""
                }
            );
        }
        Err(e) => {
            let _ = writeln!(h, "<li>Literal: none ({}).</li>", esc(e));
        }
    }
    match &res.constrained {
        Ok(c) => {
            let g: Vec<String> = ins
                .iter()
                .zip(&c.gains)
                .map(|(n, g)| format!("{} ({}, {}, {})", esc(n), num(g.kp), num(g.ki), num(g.kd)))
                .collect();
            let _ = writeln!(
                h,
                "<li>Constrained (|z| &le; {}, GM &ge; {}, PM &ge; {} deg): {}; |z| {}.</li>",
                num(c.limits.max_pole_radius),
                num(c.limits.min_gain_margin),
                num(c.limits.min_phase_margin_deg),
                g.join(", "),
                num(c.max_pole_radius)
            );
        }
        Err(e) => {
            let _ = writeln!(h, "<li>Constrained: none ({}).</li>", esc(e));
        }
    }
    if let Err(e) = &res.feedforward {
        let _ = writeln!(h, "<li>Learned feedforward: none ({}).</li>", esc(e));
    }
    h.push_str("</ul>\n<h2>Every controller on every task</h2>\n<table><tr><th>task</th><th>controller</th><th>RMSE</th></tr>\n");
    for t in &res.tasks {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&t.task),
            t.controller,
            num(t.errors.rmse)
        );
    }
    h.push_str("</table>\n");
    for (caption, svg) in figures {
        let _ = writeln!(
            h,
            "<figure>{svg}<figcaption>{}</figcaption></figure>",
            esc(caption)
        );
    }
    h.push_str("</body></html>\n");
    h
}

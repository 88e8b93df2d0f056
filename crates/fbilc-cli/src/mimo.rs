//! `fbilc run` on an experiment with several axes (docs/mimo.md): the
//! trials, the terminal summary, `summary.json`, `signals.csv` with a column
//! per channel, `feedforward.csv` with a column per input, and the figures
//! per axis (tracking, RMSE per trial, inputs, singular values).

use crate::config::mimo::MimoLoaded;
use crate::figures::{series_of, write_csv, write_svg};
use crate::plot::{self, Panel, Series};
use crate::run::RunOptions;
use crate::summary::mimo::MimoSummary;
use crate::{fsio, signals::TimeFormat};
use anyhow::{Context, Result};
use fbilc::experiment::mimo::MimoResult;
use fbilc::ilc::mimo::MimoTrial;
use fbilc::robust::mimo_noise::MimoNoiseResult;
use std::fmt::Write as _;
use std::path::Path;

/// Every file a MIMO run writes.
pub const MIMO_OUTPUTS: &[&str] = &[
    "summary.json",
    "report.html",
    "signals.csv",
    "feedforward.csv",
    "tracking.svg",
    "tracking.csv",
    "rmse.svg",
    "rmse.csv",
    "inputs.svg",
    "singular_values.svg",
    "singular_values.csv",
    "noise.svg",
    "noise.csv",
];

fn gains(g: &fbilc::plant::PidGains) -> String {
    format!("Kp {:.6}, Ki {:.6}, Kd {:.6}", g.kp, g.ki, g.kd)
}

/// The literal and the constrained learned PIDs per axis, in words.
pub(crate) fn print_learned_pids(
    ins: &[String],
    literal: &std::result::Result<fbilc::fit::decentralised::DecentralisedFit, String>,
    constrained: &std::result::Result<fbilc::fit::decentralised::ConstrainedDecentralised, String>,
) {
    match literal {
        Ok(f) => {
            say!(
                "  learned PIDs, literal (3.17) per axis: MIMO loop |z| max {:.4}{}",
                f.max_pole_radius,
                if f.max_pole_radius >= 1.0 {
                    " UNSTABLE"
                } else {
                    ""
                }
            );
            for (name, ax) in ins.iter().zip(&f.axes) {
                say!(
                    "    {name}: {} (relative residual {:.3})",
                    gains(&ax.gains),
                    ax.relative_residual
                );
            }
        }
        Err(e) => say!("  learned PIDs, literal: none ({e})"),
    }
    match constrained {
        Ok(c) => {
            say!(
                "  learned PIDs, constrained (|z| <= {:.4}, GM >= {:.2}, PM >= {:.1} deg; cost {:.3}x the literal fit's, {} evaluations): |z| max {:.4}",
                c.limits.max_pole_radius,
                c.limits.min_gain_margin,
                c.limits.min_phase_margin_deg,
                c.cost_ratio,
                c.evaluations,
                c.max_pole_radius
            );
            for ((name, g), m) in ins.iter().zip(&c.gains).zip(&c.margins) {
                say!(
                    "    {name}: {}; {}",
                    gains(g),
                    crate::print::margins_text(&m.margins)
                );
            }
        }
        Err(e) => say!("  learned PIDs, constrained: none ({e})"),
    }
}

/// The drive's limits per input and what learning does with them, in
/// words (none without `[actuator]`).
pub fn limits_text(loaded: &MimoLoaded) -> Option<String> {
    let l = loaded.experiment.limits.as_ref()?;
    let u = loaded.units.inp();
    let r: Vec<String> = loaded
        .inputs
        .iter()
        .enumerate()
        .map(|(i, n)| match &l.rate_max {
            None => format!("{n} [{}, {}]{u}", l.u_min[i], l.u_max[i]),
            Some(r) => format!("{n} [{}, {}]{u} at {}{u}/s", l.u_min[i], l.u_max[i], r[i]),
        })
        .collect();
    Some(format!(
        "actuator limits: {}; learning {}",
        r.join(", "),
        if loaded.experiment.constrained {
            "keeps them on the predicted trial (constrained NOILC)"
        } else {
            "ignores them (the drive clips)"
        }
    ))
}

/// The weights in words: per axis by name, one matrix, or per sample.
pub fn weights_text(loaded: &MimoLoaded) -> String {
    let w = &loaded.experiment.weights;
    let one = |name: &str, x: &fbilc::ilc::mimo::BlockWeight, names: &[String]| {
        let c = x.channels();
        let body = match (x.per_channel_values(), x.samples()) {
            (Some(v), _) => names
                .iter()
                .zip(&v)
                .map(|(n, v)| format!("{n} {v}"))
                .collect::<Vec<_>>()
                .join(", "),
            (None, None) => format!(
                "the matrix {:?}",
                x.block(0).chunks_exact(c).collect::<Vec<_>>()
            ),
            (None, Some(n)) => format!("{n} matrices, one per lifted sample"),
        };
        format!("{name}: {body}")
    };
    format!(
        "weights {}; {}; {}",
        one("Q", &w.q, &loaded.outputs),
        one("R", &w.r, &loaded.inputs),
        one("S", &w.s, &loaded.inputs)
    )
}

/// Runs a MIMO experiment and writes its outputs into `args.out`.
pub fn run_and_write(mut loaded: MimoLoaded, args: &RunOptions) -> Result<()> {
    if let Some(k) = args.trials {
        loaded.experiment.trials = k;
    }
    anyhow::ensure!(
        args.runs.is_none(),
        "--runs: a MIMO experiment has no Monte Carlo studies"
    );
    let names: Vec<String> = MIMO_OUTPUTS.iter().map(|s| s.to_string()).collect();
    crate::run::preflight(&args.out, &names)?;
    let (outs, ins) = (&loaded.outputs, &loaded.inputs);
    say!("fbilc: {}", loaded.name);
    say!("  model: {}", loaded.model_description);
    say!("  controller: {}", loaded.controller_description);
    if let Some(a) = &loaded.actual_description {
        say!("  actual plant: {a}");
    }
    say!(
        "  {} axes: outputs {}, inputs {}; N = {}, {} trials",
        ins.len(),
        outs.join(", "),
        ins.join(", "),
        loaded.experiment.reference.len() - 1,
        loaded.experiment.trials
    );
    say!("  {}", weights_text(&loaded));
    if let Some(text) = limits_text(&loaded) {
        say!("  {text}");
    }
    let res = loaded.experiment.run().context("the MIMO experiment")?;
    let a = &res.analysis;
    say!(
        "  initial loop: largest pole modulus {:.4}; backend {}",
        a.max_pole_radius,
        res.backend
    );
    for (name, m) in ins.iter().zip(&a.margins) {
        say!(
            "    {name}: loop-at-a-time GM {}, PM {}, disk margin {:.3} (gain {:.3}..{}, phase {:.1} deg)",
            m.margins.gain_margin.map_or("none".into(), |g| format!("{g:.3}")),
            m.margins.phase_margin_deg.map_or("none".into(), |p| format!("{p:.1} deg")),
            m.disk_alpha,
            m.disk_gain[0],
            if m.disk_gain[1].is_finite() { format!("{:.3}", m.disk_gain[1]) } else { "inf".into() },
            m.disk_phase_deg
        );
    }
    match (a.beta, a.cond_gd) {
        (Some(b), Some(c)) => {
            say!("  beta = {b:.10} (< 1: monotone convergence), cond(G_d) = {c:.3e}")
        }
        _ => {
            for n in &a.notes {
                say!("  {n}");
            }
        }
    }
    for (k, t) in res.trials.iter().enumerate() {
        let by: Vec<String> = outs
            .iter()
            .zip(&t.rmse_by_output)
            .map(|(o, v)| format!("{o} {v:.4e}"))
            .collect();
        say!("  trial {k:>3}: RMSE {:.4e} ({})", t.rmse, by.join(", "));
    }
    for note in &res.safeguard_notes {
        say!("  safeguard: {note}");
    }
    if let Some(b) = res.best_trial {
        say!("  best trial {b} (the learned controllers are fitted on it)");
    }
    print_learned(ins, &res);
    for t in &res.tasks {
        say!(
            "  task {:<12} {:<20} RMSE {:.4e}",
            t.task,
            t.controller,
            t.errors.rmse
        );
    }
    let noise = match &loaded.noise {
        Some(study) => {
            let r = fbilc::robust::mimo_noise::run_mimo_noise(&loaded.experiment, study)
                .context("the [noise] study")?;
            crate::mimo_noise::print(&loaded, &r);
            Some(r)
        }
        None => None,
    };
    write_outputs(&loaded, &res, noise.as_ref(), &args.out)
}

/// The learned PIDs and feedforward, as the terminal shows them.
fn print_learned(ins: &[String], res: &MimoResult) {
    print_learned_pids(ins, &res.literal, &res.constrained);
    match &res.feedforward {
        Ok(f) => {
            let r: Vec<String> = ins
                .iter()
                .zip(&f.relative_residual)
                .map(|(n, v)| format!("{n} {v:.2e}"))
                .collect();
            say!(
                "  learned feedforward F: FIR from every output, {} past and {} preview samples; relative residual {}",
                f.back,
                f.ahead,
                r.join(", ")
            );
        }
        Err(e) => say!("  learned feedforward F: none ({e})"),
    }
}

fn write_outputs(
    l: &MimoLoaded,
    res: &MimoResult,
    noise: Option<&MimoNoiseResult>,
    out: &Path,
) -> Result<()> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let summary = MimoSummary::new(l, res, noise);
    let json = serde_json::to_string_pretty(&summary)?;
    fsio::atomic_write(
        &out.join("summary.json"),
        (json + "\n").as_bytes(),
        "output file",
    )?;
    write_signals(l, res, out)?;
    write_feedforward(l, res, out)?;
    write_figures(l, res, out)?;
    if let Some(r) = noise {
        crate::mimo_noise::figure(l, r, out)?;
    }
    // The report embeds the figures just written.
    let mut figs = Vec::new();
    let noise_caption = noise.map(|_| {
        (
            "noise.svg",
            "RMSE per trial under sensor noise: the mean over the runs with the min-max band, of \
             the measured error and of the true error y_d - y.",
        )
    });
    for (file, caption) in [
        ("tracking.svg", "Each output before and after learning."),
        (
            "rmse.svg",
            "RMSE per trial, over all outputs and per output.",
        ),
        (
            "inputs.svg",
            "Each input in trial 0 and the last trial, and the learned feedforward.",
        ),
        (
            "singular_values.svg",
            "Singular values of G, S_o and T_o of the initial loop.",
        ),
    ]
    .into_iter()
    .chain(noise_caption)
    {
        let svg = std::fs::read_to_string(out.join(file))
            .with_context(|| format!("cannot read back {}", out.join(file).display()))?;
        figs.push((caption, svg));
    }
    fsio::atomic_write(
        &out.join("report.html"),
        crate::mimo_report::render(l, res, &figs).as_bytes(),
        "output file",
    )?;
    say!(
        "  wrote {}/summary.json, report.html, signals.csv, feedforward.csv, tracking, rmse, inputs, singular_values{} (.csv, .svg)",
        out.display(),
        if noise.is_some() { ", noise" } else { "" }
    );
    Ok(())
}

/// `trial,t`, then `y_d_O, y_O, e_O` per output and `u_ff_I, u_fb_I, u_I`
/// per input, for trial 0 and the last trial (`u_ff(N)` held at `u_ff(N-1)`).
fn write_signals(l: &MimoLoaded, res: &MimoResult, out: &Path) -> Result<()> {
    let mut header = vec!["trial".to_string(), "t".into()];
    for o in &l.outputs {
        header.extend([format!("y_d_{o}"), format!("y_{o}"), format!("e_{o}")]);
    }
    for i in &l.inputs {
        header.extend([format!("u_ff_{i}"), format!("u_fb_{i}"), format!("u_{i}")]);
    }
    let tf = TimeFormat::new(l.ts);
    let mut text = format!("{}\n{}\n", l.units.csv_comment(), header.join(","));
    let m = l.inputs.len();
    let zero = vec![vec![0.0; m]; res.u_ff.len()];
    let kappa = res.trials.len() - 1;
    let rows: Vec<(usize, &MimoTrial, &Vec<Vec<f64>>)> = if kappa == 0 {
        vec![(0, &res.first, &zero)]
    } else {
        vec![(0, &res.first, &zero), (kappa, &res.last, &res.u_ff)]
    };
    let y_d = &l.experiment.reference;
    for (k, trial, uff) in rows {
        for t in 0..trial.y.len() {
            let _ = write!(text, "{k},");
            tf.write(&mut text, t);
            for ((r, y), e) in y_d[t].iter().zip(&trial.y[t]).zip(&trial.e[t]) {
                let _ = write!(text, ",{r},{y},{e}");
            }
            let ff = &uff[t.min(uff.len() - 1)];
            for (f, u) in ff.iter().zip(&trial.u[t]) {
                let _ = write!(text, ",{f},{},{u}", u - f);
            }
            text.push('\n');
        }
    }
    fsio::atomic_write(&out.join("signals.csv"), text.as_bytes(), "output file")
}

/// `t,u_ff_I...`: the feedforward the last trial ran, `t = 0..N-1`.
fn write_feedforward(l: &MimoLoaded, res: &MimoResult, out: &Path) -> Result<()> {
    let tf = TimeFormat::new(l.ts);
    let cols: Vec<String> = l.inputs.iter().map(|i| format!("u_ff_{i}")).collect();
    let mut text = format!("{}\nt,{}\n", l.units.uff_comment(), cols.join(","));
    for (t, row) in res.u_ff.iter().enumerate() {
        tf.write(&mut text, t);
        for v in row {
            let _ = write!(text, ",{v}");
        }
        text.push('\n');
    }
    fsio::atomic_write(&out.join("feedforward.csv"), text.as_bytes(), "output file")
}

fn panel(title: String, x: String, y: String, series: Vec<Series>) -> Panel {
    Panel {
        title,
        x_label: x,
        y_label: y,
        series,
        ..Default::default()
    }
}

fn write_figures(l: &MimoLoaded, res: &MimoResult, out: &Path) -> Result<()> {
    let outs = &l.outputs;
    let kappa = res.trials.len() - 1;
    let t: Vec<f64> = (0..res.first.y.len()).map(|k| k as f64 * l.ts).collect();
    let col = |s: &[Vec<f64>], i: usize| -> Vec<f64> { s.iter().map(|v| v[i]).collect() };
    let y_d = &l.experiment.reference;
    // Tracking: one panel per output.
    let panels: Vec<Panel> = (0..outs.len())
        .map(|o| {
            panel(
                format!("output {}: tracking before and after learning", outs[o]),
                l.units.t(),
                l.units.output_label(&outs[o]),
                vec![
                    Series::line(
                        "initial PIDs (trial 0)",
                        series_of(&t, &col(&res.first.y, o)),
                        plot::GREY,
                    )
                    .dashed(),
                    Series::line(
                        format!("PIDs + ILC (trial {kappa})"),
                        series_of(&t, &col(&res.last.y, o)),
                        plot::BLUE,
                    ),
                    Series::reference("y_d", series_of(&t, &col(y_d, o))),
                ],
            )
        })
        .collect();
    write_svg(
        out,
        "tracking.svg",
        &plot::render(&panels, outs.len().min(2), (700, 420))?,
    )?;
    let mut header = vec!["t".to_string()];
    for o in outs {
        header.extend([
            format!("y_d_{o}"),
            format!("y_{o}_trial0"),
            format!("y_{o}_trial{kappa}"),
        ]);
    }
    let href: Vec<&str> = header.iter().map(String::as_str).collect();
    write_csv(
        &out.join("tracking.csv"),
        &href,
        (0..t.len()).map(|k| {
            let mut row = vec![Some(t[k])];
            for ((r, a), b) in y_d[k].iter().zip(&res.first.y[k]).zip(&res.last.y[k]) {
                row.extend([Some(*r), Some(*a), Some(*b)]);
            }
            row
        }),
    )?;
    rmse_figure(l, res, out)?;
    inputs_figure(l, res, out, &t)?;
    singular_value_figure(l, out)
}

/// RMSE per trial, all outputs and each.
fn rmse_figure(l: &MimoLoaded, res: &MimoResult, out: &Path) -> Result<()> {
    let outs = &l.outputs;
    let trial_pts = |f: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
        (0..res.trials.len()).map(|k| (k as f64, f(k))).collect()
    };
    let mut series = vec![Series::line(
        "all outputs",
        trial_pts(&|k| res.trials[k].rmse),
        plotters::style::BLACK,
    )
    .with_markers()];
    for (o, name) in outs.iter().enumerate() {
        let (color, dash) = plot::nth_style(o);
        series.push(
            Series::line(
                name.clone(),
                trial_pts(&|k| res.trials[k].rmse_by_output[o]),
                color,
            )
            .styled(dash)
            .with_markers(),
        );
    }
    let mut p = panel(
        "RMSE per trial".into(),
        "trial k".into(),
        l.units.rmse(),
        series,
    );
    p.log_y = true;
    write_svg(out, "rmse.svg", &plot::render(&[p], 1, (800, 480))?)?;
    let mut header = vec!["trial".to_string(), "rmse".into()];
    header.extend(outs.iter().map(|o| format!("rmse_{o}")));
    let href: Vec<&str> = header.iter().map(String::as_str).collect();
    write_csv(
        &out.join("rmse.csv"),
        &href,
        res.trials.iter().enumerate().map(|(k, tr)| {
            let mut row = vec![Some(k as f64), Some(tr.rmse)];
            row.extend(tr.rmse_by_output.iter().map(|v| Some(*v)));
            row
        }),
    )?;
    Ok(())
}

/// One panel per input: the learned feedforward and the total input.
fn inputs_figure(l: &MimoLoaded, res: &MimoResult, out: &Path, t: &[f64]) -> Result<()> {
    let ins = &l.inputs;
    let kappa = res.trials.len() - 1;
    let col = |s: &[Vec<f64>], i: usize| -> Vec<f64> { s.iter().map(|v| v[i]).collect() };
    let tu: Vec<f64> = t[..res.u_ff.len()].to_vec();
    let panels: Vec<Panel> = (0..ins.len())
        .map(|i| {
            panel(
                format!("input {}", ins[i]),
                l.units.t(),
                l.units.input_label(&ins[i]),
                {
                    let mut series = vec![
                        Series::line("u trial 0", series_of(t, &col(&res.first.u, i)), plot::GREY)
                            .dashed(),
                        Series::line(
                            format!("u trial {kappa}"),
                            series_of(t, &col(&res.last.u, i)),
                            plot::BLUE,
                        ),
                        Series::line(
                            format!("u_ff trial {kappa}"),
                            series_of(&tu, &col(&res.u_ff, i)),
                            plot::ORANGE,
                        )
                        .styled(plot::Dash::Dotted),
                    ];
                    // The drive's limits, drawn across the trial.
                    if let Some(lim) = &l.experiment.limits {
                        let ends = |v: f64| vec![(0.0, v), (t[t.len() - 1], v)];
                        series.push(Series::line("limits", ends(lim.u_max[i]), plot::RED).dashed());
                        series.push(
                            Series::line("u_min", ends(lim.u_min[i]), plot::RED)
                                .dashed()
                                .unlisted(),
                        );
                    }
                    series
                },
            )
        })
        .collect();
    write_svg(
        out,
        "inputs.svg",
        &plot::render(&panels, ins.len().min(2), (700, 420))?,
    )
}

/// Singular values of G, S_o and T_o of the initial loop (largest and
/// smallest), on 400 points up to the Nyquist frequency.
fn singular_value_figure(l: &MimoLoaded, out: &Path) -> Result<()> {
    let e = &l.experiment;
    let lp = fbilc::ilc::mimo::DecentralisedLoop::with_controller(&e.model, e.controller.clone())?;
    let omega = fbilc::plant::freq::grid(l.ts, 400);
    let sv = lp.singular_values(&omega)?;
    let db = |v: f64| 20.0 * v.max(1e-300).log10();
    let pts = |s: &[Vec<f64>], last: bool| -> Vec<(f64, f64)> {
        omega
            .iter()
            .zip(s)
            .map(|(w, v)| (*w, db(if last { v[v.len() - 1] } else { v[0] })))
            .collect()
    };
    let mk = |name: &str, s: &[Vec<f64>], color| {
        [
            Series::line(format!("{name} max"), pts(s, false), color),
            Series::line(format!("{name} min"), pts(s, true), color).dashed(),
        ]
    };
    let mut series = Vec::new();
    series.extend(mk("sigma(G)", &sv.plant, plot::GREY));
    series.extend(mk("sigma(S_o)", &sv.sensitivity, plot::RED));
    series.extend(mk("sigma(T_o)", &sv.complementary, plot::BLUE));
    let mut p = panel(
        "Singular values of the initial loop".into(),
        "omega [rad/s]".into(),
        "sigma [dB]".into(),
        series,
    );
    p.log_x = true;
    write_svg(
        out,
        "singular_values.svg",
        &plot::render(&[p], 1, (900, 520))?,
    )?;
    write_csv(
        &out.join("singular_values.csv"),
        &[
            "omega", "g_max", "g_min", "s_max", "s_min", "t_max", "t_min",
        ],
        (0..omega.len()).map(|k| {
            let ends = |v: &Vec<f64>| [Some(v[0]), Some(v[v.len() - 1])];
            let mut row = vec![Some(omega[k])];
            row.extend(ends(&sv.plant[k]));
            row.extend(ends(&sv.sensitivity[k]));
            row.extend(ends(&sv.complementary[k]));
            row
        }),
    )
}

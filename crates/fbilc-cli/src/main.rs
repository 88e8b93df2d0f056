//! The `fbilc` command line: a thin face over the `fbilc` library.
//!
//! Owns configs, CSV/JSON/SVG/HTML output, the terminal summary and exit
//! codes (0 success, 1 any error, 2 bad command-line usage).

use fbilc_cli::out;
use fbilc_cli::{
    bench, config, figures, fsio, loop_figures, report, rig, say, signals, state, studies, summary,
    warn,
};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use fbilc::experiment::{prepare, run_experiment, ExperimentResult};
use fbilc::ilc::TrialStats;
use fbilc::plant::ClosedLoop;
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;

use config::{ExperimentFile, Loaded};

#[derive(Parser)]
#[command(
    name = "fbilc",
    version,
    about = "Feedback-based iterative learning control: PID + norm-optimal ILC, and the learned PID"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Options shared by `reproduce` and `run`.
#[derive(clap::Args)]
struct RunArgs {
    /// Output folder for figures (CSV + SVG), summary.json and report.html.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Override the number of learning trials kappa (the paper uses 20).
    #[arg(long)]
    trials: Option<usize>,
    /// Override the Monte Carlo runs of the noise and uncertainty studies.
    #[arg(long)]
    runs: Option<usize>,
    /// Write every trial's signals to signals.csv (default: trial 0 and the last).
    #[arg(long)]
    all_trials: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Reproduce Sections 5.2-5.3 of the paper with its settings (configs/paper-*.toml).
    Reproduce {
        #[command(flatten)]
        run: RunArgs,
    },
    /// Run the whole pipeline from an experiment file.
    Run {
        /// The experiment file (TOML), e.g. configs/paper-nominal.toml.
        config: PathBuf,
        #[command(flatten)]
        run: RunArgs,
    },
    /// Time the NOILC backends on the paper's motor loop with N samples.
    Bench {
        /// `dense` or `riccati`.
        #[arg(long, default_value = "riccati")]
        backend: String,
        /// Lifted trial length N (not with --suite). With --constrained, a
        /// comma-separated list (default 1000).
        #[arg(long, required_unless_present_any = ["suite", "constrained"], value_delimiter = ',')]
        n: Vec<usize>,
        /// Learning trials to time.
        #[arg(long, default_value_t = 5)]
        trials: usize,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Run both backends and report the largest relative difference of their updates.
        #[arg(long)]
        compare: bool,
        /// Every figure of docs/performance.md in one run, against its target.
        #[arg(long, conflicts_with_all = ["n", "compare"])]
        suite: bool,
        /// With --suite: the JSON of `python3 tools/bench_numpy.py 4000 --json`,
        /// for the speed-up against numpy.
        #[arg(long, requires = "suite")]
        peer: Option<PathBuf>,
        /// One constrained NOILC update (issue 13) with |u| at 70 % of the
        /// unconstrained peak input.
        #[arg(long, conflicts_with_all = ["suite", "compare"])]
        constrained: bool,
    },
    /// Create a learner state for a rig from an experiment file.
    Init {
        /// The experiment file (TOML).
        #[arg(long)]
        config: PathBuf,
        /// The state folder.
        #[arg(long)]
        state: PathBuf,
        /// Overwrite an existing state.
        #[arg(long)]
        force: bool,
    },
    /// Read one measured trial, update the feedforward, write the next one.
    Learn {
        #[arg(long)]
        state: PathBuf,
        /// Trial CSV: columns t, y and optionally u_ff, y_d; rows t = 0..N.
        #[arg(long)]
        trial: PathBuf,
        /// Where to write the next feedforward (default STATE/next_u_ff.csv):
        /// a regular file or a new path, outside STATE, never the trial file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Refuse unless the state was written for this experiment file.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Learn from a trial whose content was already learned from.
        #[arg(long)]
        again: bool,
    },
    /// Trials so far, RMSE per trial, beta and the feedforward's norm.
    Status {
        #[arg(long)]
        state: PathBuf,
        #[arg(long)]
        json: bool,
        /// Refuse unless the state was written for this experiment file.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Algorithm 2 from logged data: from a state's last trial, or a CSV with columns e and u.
    FitPid {
        #[arg(long, conflicts_with = "trial")]
        state: Option<PathBuf>,
        /// CSV with columns e and u (and optionally t), rows t = 0..N.
        #[arg(long)]
        trial: Option<PathBuf>,
        /// Sample time of --trial, seconds.
        #[arg(long)]
        ts: Option<f64>,
        /// The experiment file (the plant, to check stability) with --trial.
        #[arg(long)]
        config: Option<PathBuf>,
        /// `literal` (3.17) or `constrained` (default: constrained when the
        /// experiment has a constrained [fit] section, with its constraints).
        #[arg(long)]
        method: Option<String>,
        /// Print one JSON object: the literal fit and the recommended PID
        /// (the `recommended_pid` object of summary.json).
        #[arg(long)]
        json: bool,
    },
    /// The learned feedforward F of a state's last trial applied to a new
    /// reference: writes u_ff = F(y_d) (header t,u_ff, rows 0..M-1) and
    /// prints the PID to run beside it (the learned 2-DOF controller).
    Feedforward {
        #[arg(long)]
        state: PathBuf,
        /// CSV with a column y_d (and optionally t), rows t = 0..M, any M >= 1.
        #[arg(long)]
        reference: PathBuf,
        /// Where to write u_ff (not inside the state folder).
        #[arg(long)]
        out: PathBuf,
        /// Check that the state was created from this experiment file.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Print one JSON object {pid, feedforward, rows, ...}.
        #[arg(long)]
        json: bool,
    },
    /// Analyse the initial loop and the lifted problem without running trials.
    Analyze {
        /// The experiment file (TOML).
        config: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Reproduce { run } => {
            config::paper_reproduction().and_then(|loaded| run_and_write(loaded, &run))
        }
        Command::Run { config, run } => {
            ExperimentFile::load(&config).and_then(|loaded| run_and_write(loaded, &run))
        }
        Command::Bench {
            backend,
            n,
            trials,
            json,
            compare,
            suite,
            peer,
            constrained,
        } => match (suite, constrained, n.as_slice()) {
            (true, _, _) => bench::suite(json, peer.as_deref()),
            (_, true, []) => bench::constrained(&[1000], json),
            (_, true, ns) => bench::constrained(ns, json),
            (false, false, [n]) => bench::bench(&backend, *n, trials, json, compare),
            (false, false, []) => Err(anyhow::anyhow!("--n is required without --suite")),
            (false, false, _) => Err(anyhow::anyhow!(
                "--n: one trial length, or use --constrained for a list"
            )),
        },
        Command::Init {
            config,
            state,
            force,
        } => rig::init(&config, &state, force),
        Command::Learn {
            state,
            trial,
            out,
            config,
            again,
        } => rig::learn(&state, &trial, out.as_deref(), config.as_deref(), again),
        Command::Status {
            state,
            json,
            config,
        } => rig::status(&state, json, config.as_deref()),
        Command::FitPid {
            state,
            trial,
            ts,
            config,
            method,
            json,
        } => rig::fit_pid_cmd(
            state.as_deref(),
            trial.as_deref(),
            ts,
            config.as_deref(),
            method.as_deref(),
            json,
        ),
        Command::Feedforward {
            state,
            reference,
            out,
            config,
            json,
        } => rig::feedforward_cmd(&state, &reference, &out, config.as_deref(), json),
        Command::Analyze { config, json } => {
            ExperimentFile::load(&config).and_then(|l| analyze(&l, json))
        }
    };
    match result {
        Ok(()) => match out::stdout_error() {
            None => ExitCode::SUCCESS,
            Some(e) => {
                warn!("error: {e}");
                ExitCode::FAILURE
            }
        },
        Err(e) => {
            warn!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run_and_write(mut loaded: Loaded, args: &RunArgs) -> Result<()> {
    let (trials, runs, out) = (args.trials, args.runs, args.out.as_path());
    // An override is checked before any work, so a bad one fails at once.
    if let Some(k) = trials {
        let mut exp = loaded.experiment.clone().into_inner();
        exp.trials = k;
        loaded.experiment = exp.check().map_err(|e| match e {
            fbilc::Error::Setting { source, .. } => config::at("--trials", *source),
            other => config::at("--trials", other),
        })?;
    }
    if let Some(r) = runs {
        anyhow::ensure!(r >= 1, "--runs must be at least 1");
        if let Some(n) = &mut loaded.studies.noise {
            n.runs = r;
        }
        if let Some(u) = &mut loaded.studies.uncertainty {
            u.runs = r;
        }
    }
    if trials.is_some() || runs.is_some() {
        loaded.studies = loaded
            .studies
            .clone()
            .check(&loaded.experiment)
            .map_err(|e| config::experiment_error(e, &loaded.task_names))
            .context("with the command line's --trials and --runs")?;
    }
    let exp = &loaded.experiment;
    say!("fbilc: {}", loaded.name);
    say!("  model: {}", loaded.model_description);
    if let Some(a) = &loaded.actual_description {
        say!("  actual plant: {a}");
    }
    say!(
        "  PID: Kp = {}, Ki = {}, Kd = {}",
        exp.pid.kp,
        exp.pid.ki,
        exp.pid.kd
    );
    let mut all_records: Vec<(usize, fbilc::plant::TrialRecord)> = Vec::new();
    let shown = figures::input_trials(exp.trials);
    let mut input_records: Vec<(usize, fbilc::plant::TrialRecord)> = Vec::new();
    let mut errors = figures::ErrorMap::new();
    let unit = loaded.units.output.clone();
    let mut progress = |s: &TrialStats, r: &fbilc::plant::TrialRecord| {
        say!(
            "  trial {:>3}: RMSE = {:.6e} {unit}   ||u_ff|| = {:.4e}   J = {:.4e}",
            s.trial,
            s.rmse,
            s.uff_norm,
            s.cost
        );
        if args.all_trials {
            all_records.push((s.trial, r.clone()));
        }
        if shown.contains(&s.trial) {
            input_records.push((s.trial, r.clone()));
        }
        errors.push(s.trial, r, s.rmse);
    };
    let res = run_experiment(exp, &mut progress)
        .with_context(|| format!("{}: the learning run failed", loaded.origin))?;
    print_analysis(&res, &loaded.units);
    print_limits(&loaded.experiment, &res);
    let study_results = studies::run(&loaded)?;
    studies::print(&study_results);
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let units = &loaded.units;
    let records: Vec<(usize, &fbilc::plant::TrialRecord)> = if args.all_trials {
        all_records.iter().map(|(k, r)| (*k, r)).collect()
    } else {
        let last = res.solution.stats.len() - 1;
        let mut v = vec![(0, &res.solution.first)];
        if last > 0 {
            v.push((last, &res.solution.last));
        }
        v
    };
    let limited = exp.actuator.is_some();
    // Every output file is independent of the others: the writers run in
    // parallel (each file is still written atomically), and the figures are
    // collected in this order.
    type Writer<'a> = Box<dyn Fn() -> Result<Vec<figures::Figure>> + Sync + 'a>;
    let fingerprint = fbilc_fingerprint(&loaded);
    let writers: Vec<Writer> = vec![
        Box::new(|| {
            signals::write_signals(&out.join("signals.csv"), &records, units, limited)?;
            Ok(Vec::new())
        }),
        Box::new(|| {
            signals::write_feedforward(
                &out.join("feedforward.csv"),
                &res.solution.next_u_ff,
                exp.nominal.ts(),
                res.solution.stats.len(),
                &fingerprint,
                units,
            )?;
            Ok(Vec::new())
        }),
        Box::new(|| Ok(vec![figures::fig4(out, &res, units)?])),
        Box::new(|| Ok(vec![figures::fig5(out, &res, units)?])),
        Box::new(|| {
            Ok(figures::fig_inputs(out, &input_records, units)?
                .into_iter()
                .collect())
        }),
        Box::new(|| {
            Ok(figures::fig_errors(out, &errors, units)?
                .into_iter()
                .collect())
        }),
        Box::new(|| Ok(figures::fig6(out, &res, units)?.into_iter().collect())),
        Box::new(|| Ok(loop_figures::fig_poles(out, &res)?.into_iter().collect())),
        Box::new(|| {
            Ok(loop_figures::fig_bode(out, &res, &exp.actual)?
                .into_iter()
                .collect())
        }),
        Box::new(|| {
            Ok(loop_figures::fig_nyquist(out, &res, &exp.actual)?
                .into_iter()
                .collect())
        }),
        Box::new(|| Ok(figures::fig10(out, &res, units)?.into_iter().collect())),
        Box::new(|| Ok(figures::fig11(out, &res, units)?.into_iter().collect())),
        Box::new(|| studies::figures(out, &study_results, units)),
    ];
    let written: Vec<Result<Vec<figures::Figure>>> = {
        use rayon::prelude::*;
        writers.par_iter().map(|w| w()).collect()
    };
    let mut figs = Vec::new();
    for w in written {
        figs.extend(w?);
    }
    if !loaded.paper {
        for f in &mut figs {
            figures::unnumber(out, f)?;
        }
    }
    let summary = summary::build(&loaded, &res, summary::studies::summary(&study_results));
    let json = serde_json::to_string_pretty(&summary)?;
    fsio::atomic_write(
        &out.join("summary.json"),
        (json + "\n").as_bytes(),
        "output file",
    )?;
    fsio::atomic_write(
        &out.join("report.html"),
        report::render(&loaded, &res, &study_results, &figs).as_bytes(),
        "output file",
    )?;
    let ids: Vec<&str> = figs.iter().map(|f| f.id.as_str()).collect();
    say!(
        "  wrote {}/summary.json, report.html, signals.csv, feedforward.csv and {} (.csv, .svg)",
        out.display(),
        ids.join(", ")
    );
    Ok(())
}

fn fbilc_fingerprint(loaded: &Loaded) -> String {
    state::fingerprint(&loaded.resolved)
}

/// The drive's limits and what learning did with them, when there are any.
fn print_limits(exp: &fbilc::experiment::Experiment, res: &ExperimentResult) {
    let Some(a) = exp.actuator.as_ref() else {
        return;
    };
    let st = &res.solution.stats;
    let most = st
        .iter()
        .map(|s| s.saturated_fraction)
        .fold(0.0f64, f64::max);
    say!(
        "  actuator: u in [{}, {}]{}, anti-windup {}; learning constraints {}; the drive clipped {:.2} % of trial 0's samples, at most {:.2} % of a trial's, {:.2} % of the last",
        a.u_min,
        a.u_max,
        a.rate_max.map_or(String::new(), |r| format!(", |du/dt| <= {r}/s")),
        a.anti_windup.name(),
        exp.constraints.name(),
        100.0 * st.first().map_or(0.0, |s| s.saturated_fraction),
        100.0 * most,
        100.0 * st.last().map_or(0.0, |s| s.saturated_fraction),
    );
    let iters: Vec<u32> = st
        .iter()
        .filter_map(|s| s.qp.map(|q| q.iterations))
        .collect();
    if !iters.is_empty() {
        let solved = iters.iter().filter(|&&k| k > 0).count();
        say!(
            "  constrained updates: {solved} of {} needed the QP (the rest kept the limits unconstrained), {} interior-point iterations at most",
            iters.len(),
            iters.iter().max().copied().unwrap_or(0)
        );
    }
}

fn print_analysis(res: &ExperimentResult, units: &config::Units) {
    let unit = &units.output;
    let a = &res.analysis;
    if a.relative_degree > 1 {
        say!(
            "  relative degree r = {}: g_1..g_{} are zero (a delay or a discrete relative degree); the learner acts on u_ff(0..N-{}) against y({}..N)",
            a.relative_degree,
            a.relative_degree - 1,
            a.relative_degree,
            a.relative_degree
        );
    }
    say!(
        "  initial loop: largest pole |z| = {:.6} (stable); leading Markov parameter g_{} = {:.6e}; cond(G_d) = {}; backend {}",
        a.max_pole_radius,
        a.relative_degree,
        a.g1,
        a.cond_gd.map_or("not computed".into(), |c| format!("{c:.4e}")),
        a.backend.name()
    );
    match a.beta {
        Some(b) => say!("  convergence factor beta (4.27) = {b:.6}"),
        None => say!("  convergence factor beta (4.27): not computed"),
    }
    for note in &a.notes {
        say!("  note: {note}");
    }
    if let Some(b) = a.beta.filter(|b| *b >= 1.0) {
        warn!(
            "warning: beta = {b:.6} >= 1: Theorem 4.1 does not guarantee convergence; increase S or decrease R"
        );
    }
    match &res.literal {
        Ok(l) => say!(
            "  learned PID (literal fit 3.17): Kp = {:.6}, Ki = {:.6}, Kd = {:.6}; largest pole |z| = {:.6} -> {}",
            l.fit.gains.kp,
            l.fit.gains.ki,
            l.fit.gains.kd,
            l.max_pole_radius,
            if l.stable { "stable" } else { "UNSTABLE" }
        ),
        Err(e) => say!("  learned PID (literal fit 3.17) failed: {e}"),
    }
    match &res.constrained {
        Some(Ok(f)) => say!(
            "  learned PID (constrained fit): Kp = {:.6}, Ki = {:.6}, Kd = {:.6}; largest pole |z| = {:.6} -> {}",
            f.pid.gains.kp,
            f.pid.gains.ki,
            f.pid.gains.kd,
            f.pid.max_pole_radius,
            if f.pid.max_pole_radius < 1.0 { "stable" } else { "UNSTABLE" }
        ),
        Some(Err(e)) => say!("  learned PID (constrained fit) failed: {e}"),
        None => {}
    }
    let r = &res.recommended;
    say!(
        "  recommended PID: {} — Kp = {:.6}, Ki = {:.6}, Kd = {:.6}; largest pole |z| = {:.6}; known-task RMSE {} {unit} (initial PID {}, ILC final trial {:.4e})",
        r.id.label(),
        r.gains.kp,
        r.gains.ki,
        r.gains.kd,
        r.analysis.max_pole_radius,
        r.known_task_rmse.map_or("diverged".into(), |v| format!("{v:.4e}")),
        r.initial_pid_known_task_rmse.map_or("diverged".into(), |v| format!("{v:.4e}")),
        r.ilc_final_rmse
    );
    for w in &r.warnings {
        warn!("warning: {w}");
    }
    match (&res.feedforward, &res.two_dof) {
        (Some(Ok(f)), Some(two)) => {
            let ff = &f.feedforward;
            say!(
                "  learned feedforward F: {} from {} data, largest pole |z| = {:.6}, relative residual {:.3e}; 2-DOF (PID {} + F) known-task RMSE {} {unit}",
                ff.structure.describe(),
                ff.data.key(),
                ff.max_pole_radius,
                ff.fit_relative_residual,
                two.pid_id.key(),
                two.known_task_rmse.map_or("diverged".into(), |v| format!("{v:.4e}"))
            );
            for w in &f.warnings {
                warn!("warning: {w}");
            }
        }
        (Some(Err(e)), _) => say!("  learned feedforward F failed: {e}"),
        _ => {}
    }
    for w in &res.transfer_warnings {
        warn!("warning: {w}");
    }
    for t in &res.tasks {
        for (id, o) in &t.controllers {
            let rmse = o
                .rmse
                .map_or("diverged".to_string(), |r| format!("RMSE {r:.6} {unit}"));
            let new = o
                .rmse_new
                .map_or(String::new(), |r| format!(", new part {r:.6} {unit}"));
            say!("  task {:<14} {:<16} {rmse}{new}", t.name, id.key());
        }
        match &t.relearned {
            Some(Ok(r)) => {
                let new = r
                    .rmse_new
                    .map_or(String::new(), |v| format!(", new part {v:.6} {unit}"));
                say!(
                    "  task {:<14} {:<16} RMSE {:.6} {unit}{new} (NOILC run on this task itself)",
                    t.name,
                    "relearned_ilc",
                    r.rmse
                );
            }
            Some(Err(e)) => say!("  task {:<14} relearned_ilc     failed: {e}", t.name),
            None => {}
        }
    }
}

#[derive(Serialize)]
struct AnalyzeJson {
    ad: Vec<Vec<f64>>,
    bd: Vec<f64>,
    cd: Vec<f64>,
    ts: f64,
    poles: Vec<[f64; 2]>,
    max_pole_radius: f64,
    stable: bool,
    g1: Option<f64>,
    cond_gd: Option<f64>,
    beta: Option<f64>,
    n: usize,
}

fn analyze(loaded: &Loaded, json: bool) -> Result<()> {
    let exp = &loaded.experiment;
    let origin = &loaded.origin;
    let cl = ClosedLoop::new(exp.nominal.clone(), exp.pid)
        .with_context(|| format!("{origin}: [pid]"))?;
    let poles = cl.poles()?;
    let max_pole_radius = poles.first().map_or(0.0, |z| z.norm());
    let stable = max_pole_radius < 1.0;
    let lifted = if stable {
        Some(
            prepare(exp)
                .with_context(|| format!("{origin}: cannot lift the problem"))?
                .1,
        )
    } else {
        None
    };
    let out = AnalyzeJson {
        ad: exp.nominal.a_rows(),
        bd: exp.nominal.b().to_vec(),
        cd: exp.nominal.c().to_vec(),
        ts: exp.nominal.ts(),
        poles: summary::poles(&poles),
        max_pole_radius,
        stable,
        g1: lifted.as_ref().map(|a| a.g1),
        cond_gd: lifted.as_ref().and_then(|a| a.cond_gd),
        beta: lifted.as_ref().and_then(|a| a.beta),
        n: exp.reference.samples(exp.nominal.ts())?,
    };
    if json {
        say!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    say!("{}: {}", loaded.name, loaded.model_description);
    say!("  Ts = {} s, N = {}", out.ts, out.n);
    for (i, r) in out.ad.iter().enumerate() {
        say!("  A_d[{i}] = {r:?}   B_d[{i}] = {:e}", out.bd[i]);
    }
    say!("  C_d = {:?}", out.cd);
    say!("  closed-loop poles (roots of (4.4)):");
    for p in &poles {
        say!("    {:+.9} {:+.9}i   |z| = {:.9}", p.re, p.im, p.norm());
    }
    say!(
        "  largest |z| = {max_pole_radius:.9} ({})",
        if stable {
            "stable"
        } else {
            "UNSTABLE: learning is refused"
        }
    );
    if let Some(a) = &lifted {
        say!(
            "  g1 = {:.6e}, cond(G_d) = {}, beta = {} (backend {})",
            a.g1,
            a.cond_gd
                .map_or("not computed".into(), |c| format!("{c:.6e}")),
            a.beta.map_or("not computed".into(), |b| format!("{b:.9}")),
            a.backend.name()
        );
        if let Some(b) = a.beta.filter(|b| *b >= 1.0) {
            warn!("warning: beta = {b:.6} >= 1: Theorem 4.1 does not guarantee convergence");
        }
    }
    Ok(())
}

//! `fbilc run` and `fbilc reproduce`: the pipeline on an experiment, its
//! terminal summary and every output file.

use crate::config::{self, Loaded};
use crate::{figures, fsio, report, signals, state, studies, summary};
use anyhow::{Context, Result};
use fbilc::experiment::{run_experiment, ExperimentResult};
use fbilc::ilc::TrialStats;
use fbilc::plant::TrialRecord;
use std::path::PathBuf;

/// Options shared by `reproduce` and `run`.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Override of the learning trials.
    pub trials: Option<usize>,
    /// Override of the Monte Carlo runs.
    pub runs: Option<usize>,
    /// Write every trial's signals.
    pub all_trials: bool,
}

/// The command line's `--trials` and `--runs` laid over the experiment,
/// checked before any work so that a bad one fails at once.
fn apply_overrides(loaded: &mut Loaded, args: &RunOptions) -> Result<()> {
    if let Some(k) = args.trials {
        let mut exp = loaded.experiment.clone().into_inner();
        exp.trials = k;
        loaded.experiment = exp.check().map_err(|e| match e {
            fbilc::Error::Setting { source, .. } => config::at("--trials", *source),
            other => config::at("--trials", other),
        })?;
    }
    if let Some(r) = args.runs {
        anyhow::ensure!(r >= 1, "--runs must be at least 1");
        if let Some(n) = &mut loaded.studies.noise {
            n.runs = r;
        }
        if let Some(u) = &mut loaded.studies.uncertainty {
            u.runs = r;
        }
    }
    if args.trials.is_some() || args.runs.is_some() {
        loaded.studies = loaded
            .studies
            .clone()
            .check(&loaded.experiment)
            .map_err(|e| config::experiment_error(e, &loaded.task_names))
            .context("with the command line's --trials and --runs")?;
    }
    Ok(())
}

/// The files `run` and `reproduce` may write into `--out` besides the
/// tasks' (`fig6_NAME.csv`, [`planned_outputs`]).
pub const FIXED_OUTPUTS: &[&str] = &[
    "summary.json",
    "report.html",
    "signals.csv",
    "signals.npy",
    "signals.index.csv",
    "feedforward.csv",
    "fig4.csv",
    "fig4.svg",
    "fig5.csv",
    "fig5.svg",
    "model_check.csv",
    "model_check.svg",
    "plant_correction.csv",
    "plant_correction.svg",
    "convergence.csv",
    "convergence.svg",
    "laws.csv",
    "laws.svg",
    "fig6.svg",
    "fig7.svg",
    "fig7_rmse.csv",
    "fig7_outputs.csv",
    "fig8.svg",
    "fig8.csv",
    "fig8_rmse.csv",
    "fig9.svg",
    "fig9.csv",
    "fig10.svg",
    "fig10.csv",
    "fig11.svg",
    "inputs.svg",
    "inputs.csv",
    "errors.svg",
    "errors.csv",
    "poles.svg",
    "poles.csv",
    "bode.svg",
    "bode.csv",
    "nyquist.svg",
    "nyquist.csv",
    "saturation.svg",
    "saturation.csv",
];

/// Every file the run of `loaded` may write into its output folder, by
/// name: [`FIXED_OUTPUTS`] and one `fig6_NAME.csv` per task (a task name is
/// never a path: [`fbilc::experiment::check_task_name`]).
pub fn planned_outputs(loaded: &Loaded) -> Vec<String> {
    let mut names: Vec<String> = FIXED_OUTPUTS.iter().map(|s| s.to_string()).collect();
    names.extend(
        loaded
            .experiment
            .tasks
            .iter()
            .map(|t| figures::tasks::task_csv(&t.name)),
    );
    names
}

/// Bytes per sample of the output files' text held in memory while written
/// (`feedforward.csv` is formatted whole, about 30 bytes a row).
const OUTPUT_BYTES_PER_SAMPLE: u64 = 64;

/// The memory the whole command holds: the experiment's and the studies'
/// estimate ([`fbilc::robust::Studies::memory_estimate`]) and what `run`
/// keeps for its files: the records of the trials whose inputs are drawn,
/// every trial's with `--all-trials`, and the output text.
pub fn memory_estimate(loaded: &Loaded, all_trials: bool) -> fbilc::experiment::MemoryEstimate {
    use fbilc::experiment::budget::{record_bytes, Phase};
    let exp = &loaded.experiment;
    let n = exp.n();
    let mut m = loaded.studies.memory_estimate(exp);
    let shown = figures::input_trials(exp.trials).len() as u64;
    let kept = if all_trials { exp.trials as u64 + 1 } else { 0 } + shown;
    m.add(
        format!("the {kept} trial records kept for the output files"),
        record_bytes(n).saturating_mul(kept),
        Phase::Learning,
        Phase::Outputs,
    );
    m.add(
        "the output files' text",
        (n as u64 + 1).saturating_mul(OUTPUT_BYTES_PER_SAMPLE),
        Phase::Outputs,
        Phase::Outputs,
    );
    m
}

/// Checks, before any work, that every planned output can be written: the
/// output folder is absent or a folder, and each file in it is absent or a
/// regular file, named by one plain file name (no folder, not hidden). A
/// run that would fail at its end for one of these fails at once, having
/// written nothing.
pub fn preflight(out: &std::path::Path, names: &[String]) -> Result<()> {
    match std::fs::metadata(out) {
        Ok(m) if m.is_dir() => {}
        Ok(m) => anyhow::bail!(
            "output folder {} is {}, not a folder (remove it or choose another --out)",
            out.display(),
            fsio::kind(&m)
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => {
            return Err(e)
                .with_context(|| format!("cannot inspect output folder {}", out.display()))
        }
    }
    for name in names {
        let plain = std::path::Path::new(name).file_name() == Some(std::ffi::OsStr::new(name));
        anyhow::ensure!(
            plain && !name.starts_with('.'),
            "internal: output {name:?} is not a plain file name"
        );
        fsio::check_write_target(&out.join(name), "output file")?;
    }
    Ok(())
}

/// What the run keeps of its trials for the output files, as they happen.
struct Kept {
    all: Vec<(usize, TrialRecord)>,
    inputs: Vec<(usize, TrialRecord)>,
    errors: figures::ErrorMap,
}

/// Runs the experiment (printing each trial), its studies, and writes every
/// output file into `args.out`.
pub fn run_and_write(mut loaded: Loaded, args: &RunOptions) -> Result<()> {
    apply_overrides(&mut loaded, args)?;
    let memory = memory_estimate(&loaded, args.all_trials);
    memory
        .check(loaded.experiment.memory_budget)
        .map_err(|e| config::at("learning.memory_budget_mib", e))?;
    preflight(&args.out, &planned_outputs(&loaded))?;
    let exp = &loaded.experiment;
    say!("fbilc: {}", loaded.name);
    say!("  model: {}", loaded.model_description);
    if let Some(a) = &loaded.actual_description {
        say!("  actual plant: {a}");
    }
    if exp.is_paper_loop() {
        say!(
            "  PID: Kp = {}, Ki = {}, Kd = {}",
            exp.pid.kp,
            exp.pid.ki,
            exp.pid.kd
        );
    } else {
        let form = &exp.loop_form;
        say!(
            "  controller: {}; loop: {} feedback, learned signal at the {}",
            exp.nominal_loop().controller().describe(),
            if form.continuous.is_some() {
                "continuous"
            } else {
                "sampled"
            },
            match form.injection {
                fbilc::plant::closed_loop::Injection::Input => "plant input",
                fbilc::plant::closed_loop::Injection::Reference => "setpoint",
            }
        );
    }
    say!(
        "  memory: at most about {} MiB (estimate; budget {})",
        memory.total().div_ceil(1 << 20),
        exp.memory_budget
            .map_or("none".into(), |b| format!("{} MiB", b >> 20))
    );
    let shown = figures::input_trials(exp.trials);
    let mut kept = Kept {
        all: Vec::new(),
        inputs: Vec::new(),
        errors: figures::ErrorMap::new(),
    };
    let unit = loaded.units.out();
    let mut progress = |s: &TrialStats, r: &TrialRecord| {
        say!(
            "  trial {:>3}: RMSE = {:.6e}{unit}   ||u_ff|| = {:.4e}   J = {:.4e}",
            s.trial,
            s.rmse,
            s.uff_norm,
            s.cost
        );
        if args.all_trials {
            kept.all.push((s.trial, r.clone()));
        }
        if shown.contains(&s.trial) {
            kept.inputs.push((s.trial, r.clone()));
        }
        kept.errors.push(s.trial, r, s.rmse);
    };
    let res = run_experiment(exp, &mut progress)
        .with_context(|| format!("{}: the learning run failed", loaded.origin))?;
    crate::print::analysis(&res, &loaded.units);
    if let Some(m) = &loaded.measured {
        say!("  {}", crate::summary::studies::measured_status(m));
    }
    if let Some(l) = &res.law {
        say!("  {}", crate::summary::guard::law_status(l));
        for n in &l.outcome.notes {
            say!("  note: {n}");
        }
    }
    crate::print::limits(&loaded.experiment, &res);
    if let Some(note) = signals::held_note(&res.exported, loaded.experiment.ts(), &loaded.units) {
        say!("  feedforward.csv: {note}");
    }
    let actuator = loaded.experiment.actuator.as_ref();
    if let Some(note) = signals::limit_note(&res.exported.u_ff, actuator, &loaded.units) {
        warn!("warning: feedforward.csv: {note}");
    }
    let study_results = studies::run(&loaded)?;
    studies::print(&study_results);
    write_outputs(&loaded, &res, &study_results, &kept, args)
}

/// Every output file: the signals, the feedforward, the figures (written in
/// parallel, each atomically), `summary.json` and `report.html`.
fn write_outputs(
    loaded: &Loaded,
    res: &ExperimentResult,
    study_results: &fbilc::robust::StudyResults,
    kept: &Kept,
    args: &RunOptions,
) -> Result<()> {
    let out = args.out.as_path();
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let mut figs = write_files(loaded, res, study_results, kept, args)?;
    if !loaded.paper {
        for f in &mut figs {
            figures::unnumber(out, f)?;
        }
    }
    let summary = summary::build(loaded, res, summary::studies::summary(study_results));
    let json = serde_json::to_string_pretty(&summary)?;
    fsio::atomic_write(
        &out.join("summary.json"),
        (json + "\n").as_bytes(),
        "output file",
    )?;
    fsio::atomic_write(
        &out.join("report.html"),
        report::render(loaded, res, study_results, &figs).as_bytes(),
        "output file",
    )?;
    let ids: Vec<&str> = figs.iter().map(|f| f.id.as_str()).collect();
    say!(
        "  wrote {}/summary.json, report.html, the signals, feedforward.csv and {} (.csv, .svg)",
        out.display(),
        ids.join(", ")
    );
    Ok(())
}

/// The signals, the feedforward and the figures, each file independent of
/// the others: the writers run in parallel and the figures are collected in
/// this order.
fn write_files(
    loaded: &Loaded,
    res: &ExperimentResult,
    study_results: &fbilc::robust::StudyResults,
    kept: &Kept,
    args: &RunOptions,
) -> Result<Vec<figures::Figure>> {
    let (exp, units, out) = (&loaded.experiment, &loaded.units, args.out.as_path());
    let records: Vec<(usize, &TrialRecord)> = if args.all_trials {
        kept.all.iter().map(|(k, r)| (*k, r)).collect()
    } else {
        let last = res.solution.stats.len() - 1;
        let mut v = vec![(0, &res.solution.first)];
        if last > 0 {
            v.push((last, &res.solution.last));
        }
        v
    };
    let limited = exp.actuator.is_some();
    type Writer<'a> = Box<dyn Fn() -> Result<Vec<figures::Figure>> + Sync + 'a>;
    let fingerprint = state::fingerprint(&loaded.resolved);
    let writers: Vec<Writer> = vec![
        Box::new(|| {
            signals::write_signals(out, &records, units, limited)?;
            Ok(Vec::new())
        }),
        Box::new(|| {
            signals::write_feedforward(
                &out.join("feedforward.csv"),
                &res.exported,
                exp.ts(),
                res.solution.stats.len(),
                &fingerprint,
                units,
                exp.actuator.as_ref(),
            )?;
            Ok(Vec::new())
        }),
        Box::new(|| Ok(vec![figures::fig4(out, res, units)?])),
        Box::new(|| Ok(vec![figures::fig5(out, res, units)?])),
        Box::new(|| {
            Ok(figures::fig_model_check(out, res, units)?
                .into_iter()
                .collect())
        }),
        Box::new(|| {
            Ok(figures::fig_convergence(out, res, exp)?
                .into_iter()
                .collect())
        }),
        Box::new(|| Ok(figures::fig_laws(out, res)?.into_iter().collect())),
        Box::new(|| {
            Ok(
                figures::fig_plant_correction(out, res, &exp.nominal, &exp.actual)?
                    .into_iter()
                    .collect(),
            )
        }),
        Box::new(|| {
            Ok(
                figures::fig_inputs(out, &kept.inputs, units, exp.actuator.as_ref())?
                    .into_iter()
                    .collect(),
            )
        }),
        Box::new(|| {
            Ok(figures::fig_errors(out, &kept.errors, units)?
                .into_iter()
                .collect())
        }),
        Box::new(|| Ok(figures::fig6(out, res, units)?.into_iter().collect())),
        Box::new(|| Ok(figures::fig_poles(out, res)?.into_iter().collect())),
        Box::new(|| {
            Ok(figures::fig_bode(out, res, &exp.actual)?
                .into_iter()
                .collect())
        }),
        Box::new(|| {
            Ok(figures::fig_nyquist(out, res, &exp.actual)?
                .into_iter()
                .collect())
        }),
        Box::new(|| Ok(figures::fig10(out, res, units)?.into_iter().collect())),
        Box::new(|| Ok(figures::fig11(out, res, units)?.into_iter().collect())),
        Box::new(|| studies::figures(out, study_results, units)),
    ];
    let written: Vec<Result<Vec<figures::Figure>>> = {
        use rayon::prelude::*;
        writers.par_iter().map(|w| w()).collect()
    };
    let mut figs = Vec::new();
    for w in written {
        figs.extend(w?);
    }
    Ok(figs)
}

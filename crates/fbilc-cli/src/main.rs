//! The `fbilc` command line: a thin face over the `fbilc` library.
//!
//! Owns configs, CSV/JSON/SVG/HTML output, the terminal summary and exit
//! codes (0 success, 1 any error, 2 bad command-line usage).

use fbilc_cli::out;
use fbilc_cli::{analyze, bench, config, rig, run, warn};

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

use config::ExperimentFile;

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

impl RunArgs {
    fn options(&self) -> run::RunOptions {
        run::RunOptions {
            out: self.out.clone(),
            trials: self.trials,
            runs: self.runs,
            all_trials: self.all_trials,
        }
    }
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
        /// One update of each learning law (comma-separated: noilc_dense,
        /// noilc_riccati, heuristic, gradient, model_free, or all) at each
        /// --n (a comma-separated list).
        #[arg(long, value_delimiter = ',', conflicts_with_all = ["suite", "compare", "constrained"])]
        law: Vec<String>,
        /// MIMO NOILC on two axes (issue 28): the dense and Riccati
        /// backends' set-up and update at each --n (a comma-separated list).
        #[arg(long, conflicts_with_all = ["suite", "compare", "constrained", "law"])]
        mimo: bool,
        /// With --mimo: coupled weight matrices that vary with the sample
        /// (`Q_t`, `R_t`, one per lifted sample) instead of one per axis.
        #[arg(long, requires = "mimo")]
        per_sample_weights: bool,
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
        /// With `[learning] model = "identified"` and no `[model]`: the log
        /// (t, y, optionally u) of each excitation trial a first `init`
        /// wrote, in order; the plant is identified from them.
        #[arg(long)]
        excitation: Vec<PathBuf>,
    },
    /// Read one measured trial, update the feedforward, write the next one.
    Learn {
        #[arg(long)]
        state: PathBuf,
        /// Trial CSV: columns t, y and optionally u_ff, y_d, u; rows t = 0..N.
        #[arg(long, required_unless_present = "extra")]
        trial: Option<PathBuf>,
        /// The model-free law's two extra runs' logs (columns as --trial), in
        /// the order `learn` wrote their inputs (STATE/extra_1_u_ff.csv, then
        /// extra_2_u_ff.csv).
        #[arg(long, num_args = 2, value_names = ["LOG1", "LOG2"], conflicts_with_all = ["trial", "again", "accept_implausible"])]
        extra: Option<Vec<PathBuf>>,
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
        /// Learn from a trial the model finds implausible (an output 1000
        /// times the predicted one, or moving against it).
        #[arg(long)]
        accept_implausible: bool,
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
        Command::Reproduce { run } => config::paper_reproduction()
            .and_then(|loaded| run::run_and_write(loaded, &run.options())),
        Command::Run { config, run } => {
            ExperimentFile::load_any(&config).and_then(|loaded| match loaded {
                config::AnyLoaded::Siso(l) => run::run_and_write(*l, &run.options()),
                config::AnyLoaded::Mimo(l) => fbilc_cli::mimo::run_and_write(*l, &run.options()),
            })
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
            law,
            mimo,
            per_sample_weights,
        } => match (suite, constrained, n.as_slice()) {
            _ if mimo => fbilc_cli::bench_mimo::mimo(&n, json, per_sample_weights),
            _ if !law.is_empty() => bench::bench_laws(&law, &n, json),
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
            excitation,
        } => rig::init(&config, &state, force, &excitation),
        Command::Learn {
            state,
            trial,
            extra,
            out,
            config,
            again,
            accept_implausible,
        } => match (trial, extra) {
            (_, Some(logs)) => rig::learn_extra(&state, &logs, out.as_deref(), config.as_deref()),
            (Some(trial), None) => rig::learn(
                &state,
                &trial,
                out.as_deref(),
                config.as_deref(),
                again,
                accept_implausible,
            ),
            (None, None) => Err(anyhow::anyhow!(
                "learn: give --trial TRIAL.csv, or --extra LOG1 LOG2"
            )),
        },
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
            ExperimentFile::load_any(&config).and_then(|loaded| match loaded {
                config::AnyLoaded::Siso(l) => analyze::analyze(&l, json),
                config::AnyLoaded::Mimo(l) => analyze::analyze_mimo(&l, json),
            })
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

//! `fbilc fit-pid --state` and `fbilc feedforward --state` on a state with
//! several axes (docs/mimo.md): the controllers `fbilc run` learns
//! ([`fbilc::experiment::mimo::MimoExperiment::learn_controllers`]: the
//! literal and the constrained PIDs per axis, the learned feedforward `F`
//! from every output) from the state's last trial.

use super::mimo::{columns_csv, flatten, loaded_from, rows};
use super::*;
use crate::config::mimo::MimoLoaded;
use fbilc::experiment::mimo::LearnedControllers;
use fbilc::ilc::mimo::{DecentralisedLoop, MimoTrial};

/// The last trial and what it teaches, with the warning when it is not
/// the best trial so far.
fn learned(dir: &Path, state: &State) -> Result<(MimoLoaded, LearnedControllers, Vec<String>)> {
    let loaded = loaded_from(state, dir)?;
    let c = state.channels.as_ref().expect("a state with several axes");
    let (Some(u), Some(e)) = (&state.last_u, &state.last_e) else {
        bail!(
            "state {} has no trial yet: run `fbilc learn` first",
            dir.display()
        );
    };
    let (p, m) = (c.outputs.len(), c.inputs.len());
    let y: Vec<f64> = state.y_d.iter().zip(e).map(|(r, e)| r - e).collect();
    let on = MimoTrial {
        y: rows(&y, p),
        e: rows(e, p),
        u: rows(u, m),
    };
    let learned = learned_on(&loaded, &on)?;
    let mut warnings = Vec::new();
    let rmse: Vec<f64> = state.history.iter().map(|h| h.rmse).collect();
    let last = rmse.len() - 1;
    if let Some(b) = (0..rmse.len()).min_by(|&a, &b| rmse[a].total_cmp(&rmse[b])) {
        if b != last {
            warnings.push(format!(
                "learned from the last trial, {last} (RMSE {:.4e}); trial {b} tracked better \
                 ({:.4e})",
                rmse[last], rmse[b]
            ));
        }
    }
    Ok((loaded, learned, warnings))
}

/// What `run` learns from the trial `on` of `loaded`'s experiment.
fn learned_on(loaded: &MimoLoaded, on: &MimoTrial) -> Result<LearnedControllers> {
    let exp = &loaded.experiment;
    let (n, m) = (exp.reference.len() - 1, loaded.inputs.len());
    let model_loop = DecentralisedLoop::with_controller(&exp.model, exp.controller.clone())?;
    // The model under the initial controller alone: where the PIDs nearest a
    // non-PID controller are fitted (run fits them on its trial 0).
    let first = model_loop.simulate(&exp.reference, &vec![vec![0.0; m]; n])?;
    Ok(exp.learn_controllers(&model_loop, on, &first))
}

/// `fbilc fit-pid --trial LOG --config MIMO.toml`: the PIDs per axis `run`
/// learns, fitted on one logged trial of the experiment (its reference,
/// N and Ts). The log has the rig's columns: `t`, `y_<output>` and the
/// applied `u_<input>` or the feedforward `u_ff_<input>` that ran (the
/// controller's input is then recomputed from the error, as `learn` does).
pub(super) fn fit_pid_trial(trial: &Path, loaded: MimoLoaded, json: bool) -> Result<()> {
    let origin = trial.display().to_string();
    let state = super::mimo::fresh_state(&loaded, None);
    let c = state.channels.clone().expect("a state with several axes");
    let (n, p, m) = (state.n, c.outputs.len(), c.inputs.len());
    let table = super::mimo::read_trial(trial, &origin, &state, &c)?;
    let has = |prefix: &str| table.get(&format!("{prefix}{}", c.inputs[0])).is_some();
    if !has("u_") && !has("u_ff_") {
        bail!(
            "{origin}: fitting PIDs needs the input: log the applied u_{} (or the feedforward \
             u_ff_{} that ran) for every input",
            c.inputs[0],
            c.inputs[0]
        );
    }
    let y = super::mimo::interleave(&table, "y_", &c.outputs, n + 1);
    let y_d = rows(&state.y_d, p);
    let e: Vec<f64> = state.y_d.iter().zip(&y).map(|(r, v)| r - v).collect();
    let u = if has("u_") {
        super::mimo::interleave(&table, "u_", &c.inputs, n + 1)
    } else {
        let u_ff = super::mimo::interleave(&table, "u_ff_", &c.inputs, n);
        let exp = &loaded.experiment;
        let lp = DecentralisedLoop::with_controller(&exp.model, exp.controller.clone())?;
        let rec = lp
            .record_from_measured(&y_d, rows(&y, p), &rows(&u_ff, m))
            .with_context(|| format!("{origin}: the error is out of range"))?;
        flatten(&rec.u)
    };
    let on = MimoTrial {
        y: rows(&y, p),
        e: rows(&e, p),
        u: rows(&u, m),
    };
    let learned = learned_on(&loaded, &on)?;
    show_fit(&loaded, &learned, FitSource::File(origin), Vec::new(), json)
}

/// Where the fitted trial came from.
enum FitSource {
    /// The state's trial.
    Trial(usize),
    /// A logged trial's file.
    File(String),
}

/// The learned PIDs, as JSON or in words, with the warnings.
fn show_fit(
    loaded: &MimoLoaded,
    learned: &LearnedControllers,
    source: FitSource,
    warnings: Vec<String>,
    json: bool,
) -> Result<()> {
    let (trial, trial_file, from) = match source {
        FitSource::Trial(k) => (Some(k), None, format!("trial {k}")),
        FitSource::File(f) => (None, Some(f.clone()), f),
    };
    if json {
        let out = FitJson {
            kind: "mimo",
            trial,
            trial_file,
            initial: loaded.controller_description.clone(),
            learned_pid: crate::summary::mimo::learned_pid(
                loaded,
                &learned.literal,
                &learned.constrained,
            ),
            warnings,
        };
        say!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    say!(
        "learned PIDs per axis from {from} (initial: {})",
        loaded.controller_description
    );
    crate::mimo::print_learned_pids(&loaded.inputs, &learned.literal, &learned.constrained);
    for w in &warnings {
        warn!("warning: {w}");
    }
    Ok(())
}

#[derive(Serialize)]
struct FitJson {
    kind: &'static str,
    /// The state's trial the PIDs are fitted on.
    #[serde(skip_serializing_if = "Option::is_none")]
    trial: Option<usize>,
    /// The logged trial they are fitted on (`--trial`).
    #[serde(skip_serializing_if = "Option::is_none")]
    trial_file: Option<String>,
    /// The initial controller, in words.
    initial: String,
    learned_pid: crate::summary::mimo::MimoLearned,
    warnings: Vec<String>,
}

/// `fbilc fit-pid --state` with several axes.
pub(super) fn fit_pid(dir: &Path, state: &State, json: bool) -> Result<()> {
    let (loaded, learned, warnings) = learned(dir, state)?;
    let trial = state.history.len() - 1;
    show_fit(&loaded, &learned, FitSource::Trial(trial), warnings, json)
}

#[derive(Serialize)]
struct FeedforwardJson {
    kind: &'static str,
    /// The controller to run beside the feedforward (the initial one).
    controller: String,
    feedforward: crate::summary::mimo::MimoFeedforward,
    /// Data rows written (`u_ff(0..M-1)`).
    rows: usize,
    out: String,
    warnings: Vec<String>,
}

/// `fbilc feedforward --state` with several axes: `F` of the last trial on
/// a new reference (`t` optional, a column per output by name), written as
/// `t,u_ff_<input>,..` for the initial controller to run beside.
pub(super) fn feedforward(
    dir: &Path,
    state: &State,
    reference: &Path,
    out: &Path,
    json: bool,
) -> Result<()> {
    let (loaded, learned, warnings) = learned(dir, state)?;
    let f = match &learned.feedforward {
        Ok(f) => f,
        Err(e) => bail!("no learned feedforward could be fitted to the last trial: {e}"),
    };
    let origin = reference.display().to_string();
    let cap = trialcsv::byte_cap(fbilc::error::MAX_SAMPLES);
    let text = fsio::read_text(reference, "reference file", cap)?;
    let outputs: Vec<&str> = loaded.outputs.iter().map(String::as_str).collect();
    let table = trialcsv::parse(
        &text,
        &origin,
        &outputs,
        &["t"],
        Some(fbilc::error::MAX_SAMPLES + 1),
    )?;
    if table.get("t").is_some() {
        table.check_time(state.ts, &origin)?;
    }
    if table.rows < 2 {
        bail!(
            "{origin}: the reference needs at least 2 rows (t = 0 and one more), found {}",
            table.rows
        );
    }
    let y_d: Vec<Vec<f64>> = (0..table.rows)
        .map(|k| {
            outputs
                .iter()
                .map(|o| table.column(o).map(|c| c[k]))
                .collect()
        })
        .collect::<Result<_>>()?;
    let abs = check_output(out, dir, reference, "reference file", None)?;
    let u_ff = f
        .apply(&y_d)
        .with_context(|| format!("{origin}: the reference"))?;
    let names: Vec<String> = loaded.inputs.iter().map(|i| format!("u_ff_{i}")).collect();
    let head = format!(
        "# fbilc learned feedforward F for {origin}; state {}\n",
        crate::state::short(&state.checksums.all)
    );
    let csv = columns_csv(&head, &names, &flatten(&u_ff), state.ts);
    fsio::atomic_write(&abs, csv.as_bytes(), "--out")?;
    crate::out::commit();
    if json {
        let out = FeedforwardJson {
            kind: "mimo",
            controller: loaded.controller_description.clone(),
            feedforward: crate::summary::mimo::learned_feedforward(&loaded, &learned.feedforward),
            rows: u_ff.len(),
            out: abs.display().to_string(),
            warnings,
        };
        say!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    say!(
        "learned feedforward F: FIR from every output, {} past and {} preview samples",
        f.back,
        f.ahead
    );
    say!(
        "wrote {} rows of u_ff = F(y_d) to {}",
        u_ff.len(),
        abs.display()
    );
    say!(
        "run it beside the initial controller: {}",
        loaded.controller_description
    );
    for w in &warnings {
        warn!("warning: {w}");
    }
    Ok(())
}

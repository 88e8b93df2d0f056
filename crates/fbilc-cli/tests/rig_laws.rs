//! The rig workflow on the loop a user has (issue 25): a filtered PID
//! learning at the setpoint of a closed drive, and the classic laws with the
//! model-free law's extra runs (`learn --extra`), each driven from an
//! external simulator of the actual plant and compared with `fbilc run` of
//! the same experiment.

mod common;

use common::*;
use fbilc::plant::Disturbances;
use serde_json::Value;
use std::path::Path;

fn example(name: &str) -> std::path::PathBuf {
    repo_root().join(format!("configs/examples/{name}.toml"))
}

/// The RMSE per trial of `fbilc run` of `cfg`.
fn run_rmse(cfg: &Path) -> Vec<f64> {
    let dir = tempfile::tempdir().unwrap();
    let o = fbilc(&["run", s(cfg), "--out", s(dir.path())]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    v["nominal"]["rmse"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn status(state: &Path) -> Value {
    let o = fbilc(&["status", "--state", s(state), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// A run's log: `t, y, u_ff` (the input it was given).
fn log_text(y: &[f64], u_ff: &[f64], ts: f64) -> String {
    let mut t = String::from("t,y,u_ff\n");
    for (k, v) in y.iter().enumerate() {
        t.push_str(&format!(
            "{},{v},{}\n",
            k as f64 * ts,
            u_ff[k.min(u_ff.len() - 1)]
        ));
    }
    t
}

/// The values of an input file the rig wrote (after its tag and header).
fn input_values(path: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(2)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect()
}

/// `init`, then `trials + 1` trials (each with the model-free law's extra
/// runs when `learn` asks for them) on the experiment's actual loop;
/// returns the state's RMSE per trial and the extra runs made.
fn drive(cfg: &Path, work: &Path, trials: usize) -> (Vec<f64>, usize) {
    let loaded = fbilc_config::config::ExperimentFile::load(cfg).unwrap();
    let exp = &loaded.experiment;
    let (y_d, ts, plant) = (exp.y_d().to_vec(), exp.ts(), exp.actual_loop());
    let state = work.join("state");
    let o = fbilc(&["init", "--config", s(cfg), "--state", s(&state)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let next = state.join("next_u_ff.csv");
    let mut extra = 0;
    for k in 0..=trials {
        let u = input_values(&next);
        let y = plant.simulate(&y_d, &u, &Disturbances::none()).unwrap().y;
        let trial = work.join(format!("trial{k}.csv"));
        std::fs::write(&trial, log_text(&y, &u, ts)).unwrap();
        let o = fbilc(&["learn", "--state", s(&state), "--trial", s(&trial)]);
        assert!(o.status.success(), "trial {k}: {}", stderr(&o));
        let st = status(&state);
        if st["next_run"] == "extra_runs" {
            assert_eq!(st["feedforward"], "awaiting_extra_runs");
            // Another trial now is refused, naming the runs to make.
            let o = fbilc(&["learn", "--state", s(&state), "--trial", s(&trial)]);
            assert!(!o.status.success());
            assert!(
                stderr(&o).contains("awaits its two extra runs"),
                "{}",
                stderr(&o)
            );
            let mut logs = Vec::new();
            for i in 0..2 {
                let file = st["pending_extra"]["files"][i].as_str().unwrap();
                let input = input_values(Path::new(file));
                let y = plant
                    .simulate(&y_d, &input, &Disturbances::none())
                    .unwrap()
                    .y;
                let log = work.join(format!("extra{k}_{i}.csv"));
                std::fs::write(&log, log_text(&y, &input, ts)).unwrap();
                logs.push(log);
            }
            // In the wrong order, the logged inputs name the mix-up.
            let o = fbilc(&[
                "learn",
                "--state",
                s(&state),
                "--extra",
                s(&logs[1]),
                s(&logs[0]),
            ]);
            assert!(!o.status.success());
            assert!(
                stderr(&o).contains("is not of that extra run"),
                "{}",
                stderr(&o)
            );
            // One log given twice (without its u_ff column) is named.
            let bare = work.join("bare.csv");
            let text = std::fs::read_to_string(&logs[0]).unwrap();
            let bare_text: String = text
                .lines()
                .map(|l| l.rsplit_once(',').unwrap().0.to_string() + "\n")
                .collect();
            std::fs::write(&bare, bare_text).unwrap();
            let o = fbilc(&["learn", "--state", s(&state), "--extra", s(&bare), s(&bare)]);
            assert!(!o.status.success());
            assert!(
                stderr(&o).contains("logged the same output"),
                "{}",
                stderr(&o)
            );
            let o = fbilc(&[
                "learn",
                "--state",
                s(&state),
                "--extra",
                s(&logs[0]),
                s(&logs[1]),
            ]);
            assert!(o.status.success(), "extra runs {k}: {}", stderr(&o));
            extra += 2;
        }
    }
    let st = status(&state);
    let rmse = st["rmse"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    (rmse, extra)
}

fn with_trials(cfg: &Path, work: &Path, trials: usize, extra: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(cfg).unwrap();
    let dir = cfg.parent().unwrap().display().to_string();
    let text = text
        .replace("trials = 30", &format!("trials = {trials}"))
        .replace("trials = 10", &format!("trials = {trials}"))
        .replace("file = \"", &format!("file = \"{dir}/"));
    let path = work.join("experiment.toml");
    std::fs::write(&path, format!("{text}\n{extra}")).unwrap();
    path
}

fn same(rig: &[f64], run: &[f64], what: &str) {
    assert_eq!(rig.len(), run.len(), "{what}");
    for (k, (a, b)) in rig.iter().zip(run).enumerate() {
        assert!(
            (a - b).abs() <= 1e-9 * b,
            "{what}, trial {k}: rig {a} vs run {b}"
        );
    }
}

/// Each classic law on the rig learns the trials `fbilc run` learns.
#[test]
fn the_laws_on_the_rig_learn_as_the_run_does() {
    for (name, trials) in [
        ("laws-heuristic-inverse", 4),
        ("laws-gradient", 4),
        ("laws-model-free", 3),
    ] {
        let work = tempfile::tempdir().unwrap();
        let cfg = with_trials(&example(name), work.path(), trials, "");
        let (rig, extra) = drive(&cfg, work.path(), trials);
        same(&rig, &run_rmse(&cfg), name);
        let want = if name == "laws-model-free" {
            2 * (trials + 1)
        } else {
            0
        };
        assert_eq!(extra, want, "{name}");
        let st = status(&work.path().join("state"));
        assert_eq!(
            st["law"],
            name.trim_start_matches("laws-")
                .replace('-', "_")
                .replace("_inverse", "")
        );
        assert!(rig.last().unwrap() < &rig[0], "{name}: {rig:?}");
        let best = st["best_trial"].as_u64().unwrap() as usize;
        assert!(rig.iter().all(|r| *r >= rig[best]), "{name}: {rig:?}");
    }
}

/// A standard-form filtered PID with the learned signal at the setpoint
/// (configs/examples/reference-injection.toml): the rig rebuilds each
/// trial from the log with the drive's controller and learns what `run`
/// learns; `fit-pid` says the loop learns its feedforward only.
#[test]
fn a_general_loop_on_the_rig_learns_as_the_run_does() {
    let work = tempfile::tempdir().unwrap();
    let cfg = with_trials(&example("reference-injection"), work.path(), 4, "");
    let (rig, _) = drive(&cfg, work.path(), 4);
    same(&rig, &run_rmse(&cfg), "reference injection");
    let state = work.path().join("state");
    let o = fbilc(&["fit-pid", "--state", s(&state)]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("only the feedforward is learned on this loop"),
        "{}",
        stderr(&o)
    );
    // No extra runs are pending for NOILC.
    let o = fbilc(&["learn", "--state", s(&state), "--extra", s(&cfg), s(&cfg)]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("no extra runs are pending"),
        "{}",
        stderr(&o)
    );
}

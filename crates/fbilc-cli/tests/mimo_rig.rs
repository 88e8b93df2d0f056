//! The rig workflow on several axes (issue 28, docs/mimo.md): `init`,
//! `learn` and `status` with a trial log column per output and a
//! feedforward column per input. The rig is the actual plant simulated by
//! the library; what the state learns must be `fbilc run`'s trials bit for
//! bit (dense, Riccati, and constrained through a safeguard revert), and
//! bad logs and states are named.

mod common;

use common::*;
use fbilc::ilc::mimo::{DecentralisedLoop, Signals};
use fbilc_cli::config::{AnyLoaded, ExperimentFile};
use serde_json::Value;
use std::path::Path;

/// Two carts on a spring, N = 150 at Ts = 0.02, learned on a plant whose
/// first cart is 20 % heavier than the model's.
fn carts(learning: &str, extra: &str) -> String {
    format!(
        r#"
name = "carts"
[model]
kind = "continuous"
a = [[0, 1, 0, 0], [-2, -0.1, 2, 0], [0, 0, 0, 1], [4, 0, -4, -0.2]]
b = [[0, 0], [1, 0], [0, 0], [0, 2]]
c = [[1, 0, 0, 0], [0, 0, 1, 0]]
ts = 0.02
outputs = ["x1", "x2"]
inputs = ["f1", "f2"]
[actual_model]
kind = "continuous"
a = [[0, 1, 0, 0], [-1.6667, -0.0833, 1.6667, 0], [0, 0, 0, 1], [4, 0, -4, -0.2]]
b = [[0, 0], [0.8333, 0], [0, 0], [0, 2]]
c = [[1, 0, 0, 0], [0, 0, 1, 0]]
ts = 0.02
[pid]
kp = [20.0, 10.0]
ki = [5.0, 2.0]
kd = [4.0, 2.0]
[weights]
q = [1.0, 2.0]
r = 1e-3
s = [0.0, 1e-4]
[reference]
duration = 3.0
x1 = {{ segments = [{{ start = 0.0, shape = {{ kind = "abs_sine", amplitude = 0.3, omega = 0.8 }} }}] }}
x2 = {{ segments = [{{ start = 0.0, shape = {{ kind = "parabola", amplitude = 0.2, period = 3.0 }} }}] }}
[learning]
{learning}
{extra}
"#
    )
}

/// The feedforward file's tag, its columns and its values per sample.
fn read_mimo_feedforward(path: &Path) -> (String, Vec<String>, Signals) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let tag = lines.next().unwrap().to_string();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap()).collect())
        .collect();
    (tag, header, rows)
}

/// `t,y_x1,y_x2[,u_ff_f1,u_ff_f2][,u_f1,u_f2]` of a trial.
fn log_text(ts: f64, y: &Signals, u_ff: Option<&Signals>, u: Option<&Signals>) -> String {
    let mut text = String::from("t,y_x1,y_x2");
    if u_ff.is_some() {
        text.push_str(",u_ff_f1,u_ff_f2");
    }
    if u.is_some() {
        text.push_str(",u_f1,u_f2");
    }
    text.push('\n');
    for (k, yk) in y.iter().enumerate() {
        text.push_str(&format!("{},{},{}", k as f64 * ts, yk[0], yk[1]));
        if let Some(f) = u_ff {
            let f = &f[k.min(f.len() - 1)];
            text.push_str(&format!(",{},{}", f[0], f[1]));
        }
        if let Some(u) = u {
            text.push_str(&format!(",{},{}", u[k][0], u[k][1]));
        }
        text.push('\n');
    }
    text
}

/// The rig: the config's actual plant under its PIDs (behind its limits).
struct Rig {
    lp: DecentralisedLoop,
    reference: Signals,
    limits: Option<fbilc::ilc::mimo::constrained::InputLimits>,
    ts: f64,
}

impl Rig {
    fn of(config: &Path) -> Rig {
        let AnyLoaded::Mimo(l) = ExperimentFile::load_any(config).unwrap() else {
            panic!("a MIMO config")
        };
        let e = &l.experiment;
        let plant = e.actual.as_ref().unwrap_or(&e.model);
        Rig {
            lp: DecentralisedLoop::with_controller(plant, e.controller.clone()).unwrap(),
            reference: e.reference.clone(),
            limits: e.limits.clone(),
            ts: l.ts,
        }
    }

    fn trial(&self, u_ff: &Signals) -> fbilc::ilc::mimo::MimoTrial {
        match &self.limits {
            Some(l) => self.lp.simulate_limited(&self.reference, u_ff, l).unwrap(),
            None => self.lp.simulate(&self.reference, u_ff).unwrap(),
        }
    }
}

fn status_json(state: &Path) -> Value {
    let o = fbilc(&["status", "--state", s(state), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&stdout(&o)).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Runs `trials` trials on the rig through init/learn and the same through
/// `fbilc run`: the RMSEs per trial and the feedforward for the next trial
/// are equal bit for bit. Returns the state folder.
fn rig_equals_run(dir: &Path, config: &Path, trials: usize, log_u_ff: bool) -> std::path::PathBuf {
    let state = dir.join("state");
    let o = fbilc(&["init", "--config", s(config), "--state", s(&state)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rig = Rig::of(config);
    let ff = state.join("next_u_ff.csv");
    for k in 0..trials {
        let (tag, header, u_ff) = read_mimo_feedforward(&ff);
        assert!(tag.starts_with(&format!("# fbilc feedforward for trial {k}; state ")));
        assert_eq!(header, ["t", "u_ff_f1", "u_ff_f2"]);
        let rec = rig.trial(&u_ff);
        let log = dir.join(format!("trial{k}.csv"));
        let text = log_text(rig.ts, &rec.y, log_u_ff.then_some(&u_ff), Some(&rec.u));
        std::fs::write(&log, text).unwrap();
        let o = fbilc(&["learn", "--state", s(&state), "--trial", s(&log)]);
        assert!(o.status.success(), "trial {k}: {}", stderr(&o));
    }
    let out = dir.join("run");
    let t = trials.to_string();
    let o = fbilc(&["run", s(config), "--trials", &t, "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let run_rmse = floats(&summary["nominal"]["rmse"]);
    let st = status_json(&state);
    assert_eq!(floats(&st["rmse"]), run_rmse[..trials].to_vec());
    for o in ["x1", "x2"] {
        assert_eq!(
            floats(&st["rmse_by_output"][o]),
            floats(&summary["nominal"]["rmse_by_output"][o])[..trials].to_vec()
        );
    }
    assert_eq!(st["feedforward"], "agrees");
    // run's feedforward.csv is what its last trial ran: the rig's next.
    let text = std::fs::read_to_string(out.join("feedforward.csv")).unwrap();
    let run_ff: Signals = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(read_mimo_feedforward(&ff).2, run_ff);
    state
}

#[test]
fn the_rig_learns_runs_trials_bit_for_bit_on_both_backends() {
    let dir = tempfile::tempdir().unwrap();
    for (name, backend, log_u_ff) in [("dense", "dense", true), ("riccati", "riccati", false)] {
        let sub = dir.path().join(name);
        std::fs::create_dir(&sub).unwrap();
        let cfg = sub.join("carts.toml");
        let learning = format!("trials = 4\nbackend = \"{backend}\"");
        std::fs::write(&cfg, carts(&learning, "")).unwrap();
        let state = rig_equals_run(&sub, &cfg, 4, log_u_ff);
        let st = status_json(&state);
        assert_eq!(st["backend"], backend);
        assert_eq!(st["kind"], "mimo");
        assert_eq!(st["next_trial"], 4);
        let rmse = floats(&st["rmse"]);
        assert!(rmse[3] < 0.2 * rmse[0], "{rmse:?}");
        // The logs had the applied inputs and no limits: no saturation.
        assert!(floats(&st["saturated_fraction"]).iter().all(|&f| f == 0.0));
        if backend == "dense" {
            learned_controllers_are_runs(&sub, &cfg, &state);
        }
    }
}

/// The rig's `fit-pid` and `feedforward` on its last trial (trial 3) are
/// what `fbilc run --trials 3` learns from the same trial (its best).
fn learned_controllers_are_runs(dir: &Path, cfg: &Path, state: &Path) {
    let out = dir.join("run3");
    let o = fbilc(&["run", s(cfg), "--trials", "3", "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["nominal"]["best_trial"], 3);
    let o = fbilc(&["fit-pid", "--state", s(state), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let fit: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(fit["trial"], 3);
    for part in ["literal", "constrained"] {
        for axis in ["f1", "f2"] {
            let (a, b) = (
                floats(&fit["learned_pid"][part]["gains"][axis]),
                floats(&summary["learned_pid"][part]["gains"][axis]),
            );
            for (x, y) in a.iter().zip(&b) {
                assert!(
                    (x - y).abs() <= 1e-9 * y.abs().max(1.0),
                    "{part} {axis}: {a:?} vs {b:?}"
                );
            }
        }
    }
    // The same trial's log through `fit-pid --trial --config`: the same
    // PIDs, from the applied inputs or from the feedforward that ran (the
    // PIDs' inputs recomputed from the error).
    let log = dir.join("trial3.csv");
    let full = std::fs::read_to_string(&log).unwrap();
    let keep = |drop: &[&str]| -> String {
        let head: Vec<&str> = full.lines().next().unwrap().split(',').collect();
        let kept: Vec<usize> = (0..head.len())
            .filter(|&i| !drop.contains(&head[i]))
            .collect();
        full.lines()
            .map(|l| {
                let c: Vec<&str> = l.split(',').collect();
                kept.iter().map(|&i| c[i]).collect::<Vec<_>>().join(",") + "\n"
            })
            .collect()
    };
    let only_ff = dir.join("trial3-ff.csv");
    std::fs::write(&only_ff, keep(&["u_f1", "u_f2"])).unwrap();
    let only_y = dir.join("trial3-y.csv");
    std::fs::write(&only_y, keep(&["u_f1", "u_f2", "u_ff_f1", "u_ff_f2"])).unwrap();
    for (log, exact) in [(&log, true), (&only_ff, false)] {
        let o = fbilc(&["fit-pid", "--trial", s(log), "--config", s(cfg), "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let by_log: Value = serde_json::from_str(&stdout(&o)).unwrap();
        assert_eq!(by_log["trial_file"], s(log));
        if exact {
            assert_eq!(by_log["learned_pid"], fit["learned_pid"]);
        }
        for part in ["literal", "constrained"] {
            for axis in ["f1", "f2"] {
                let (a, b) = (
                    floats(&by_log["learned_pid"][part]["gains"][axis]),
                    floats(&fit["learned_pid"][part]["gains"][axis]),
                );
                for (x, y) in a.iter().zip(&b) {
                    assert!((x - y).abs() <= 1e-9 * y.abs().max(1.0), "{a:?} vs {b:?}");
                }
            }
        }
    }
    let o = fbilc(&["fit-pid", "--trial", s(&only_y), "--config", s(cfg)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("fitting PIDs needs the input: log the applied u_f1"),
        "{}",
        stderr(&o)
    );
    let o = fbilc(&[
        "fit-pid",
        "--trial",
        s(&log),
        "--config",
        s(cfg),
        "--ts",
        "0.01",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("--ts 0.01 differs from the experiment's Ts = 0.02 s"),
        "{}",
        stderr(&o)
    );
    let reference = dir.join("new.csv");
    let mut text = String::from("t,x1,x2\n");
    for k in 0..=100 {
        let t = k as f64 * 0.02;
        text.push_str(&format!("{t},{},{}\n", 0.1 * t * t, -0.05 * t));
    }
    std::fs::write(&reference, text).unwrap();
    let ff = dir.join("new_u_ff.csv");
    let o = fbilc(&[
        "feedforward",
        "--state",
        s(state),
        "--reference",
        s(&reference),
        "--out",
        s(&ff),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let got: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(got["rows"], 100);
    for axis in ["f1", "f2"] {
        let (a, b) = (
            floats(&got["feedforward"]["taps"][axis]),
            floats(&summary["learned_feedforward"]["taps"][axis]),
        );
        let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-9 * scale, "F {axis}: {x} vs {y}");
        }
    }
    let (tag, header, rows) = read_mimo_feedforward(&ff);
    assert!(
        tag.starts_with("# fbilc learned feedforward F for "),
        "{tag}"
    );
    assert_eq!(header, ["t", "u_ff_f1", "u_ff_f2"]);
    assert_eq!(rows.len(), 100);
}

#[test]
fn the_rig_keeps_the_limits_and_the_safeguard_through_a_revert() {
    // The limited example reverts after trial 3 (docs/mimo.md): the state's
    // safeguard must take run's steps.
    let dir = tempfile::tempdir().unwrap();
    let cfg = repo_root().join("configs/examples/two-carts-limited.toml");
    let state = rig_equals_run(dir.path(), &cfg, 5, false);
    let st = status_json(&state);
    assert_eq!(st["backend"], "constrained");
    assert_eq!(st["safeguard"]["reverts"], 1);
    assert_eq!(st["safeguard"]["best_trial"], 4);
    assert_eq!(st["safeguard"]["step"], 0.5);
    // The noise estimate per output, kept with the safeguard: tiny on these
    // noise-free trials.
    for o in ["x1", "x2"] {
        let sigma = st["safeguard"]["noise_sigma"][o].as_f64().unwrap();
        assert!(sigma > 0.0 && sigma < 1e-4, "{o}: {sigma}");
    }
    let notes = st["safeguard"]["notes"][0].as_str().unwrap();
    assert!(notes.starts_with("trial 3: RMSE"), "{notes}");
    // The applied inputs sat at the 1.5 N limits on part of every trial.
    assert!(floats(&st["saturated_fraction"]).iter().all(|&f| f > 0.1));
}

#[test]
fn mimo_logs_and_states_are_checked_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("carts.toml");
    let limits = "[actuator]\nu_min = [-50.0, -50.0]\nu_max = [50.0, 50.0]\nrate_max = 500.0";
    std::fs::write(&cfg, carts("trials = 3", limits)).unwrap();
    let state = dir.path().join("state");
    let o = fbilc(&["init", "--config", s(&cfg), "--state", s(&state)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("log each trial as t,y_x1,y_x2"),
        "{}",
        stdout(&o)
    );
    let reference = std::fs::read_to_string(state.join("reference.csv")).unwrap();
    assert!(reference.starts_with("t,x1,x2\n0.00,0,0\n"), "{reference}");
    let rig = Rig::of(&cfg);
    let (_, _, u_ff) = read_mimo_feedforward(&state.join("next_u_ff.csv"));
    let rec = rig.trial(&u_ff);
    let good = log_text(rig.ts, &rec.y, Some(&u_ff), Some(&rec.u));
    let learn = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        fbilc(&["learn", "--state", s(&state), "--trial", s(&p)])
    };
    let before = snapshot(&state);
    let only_f1: String = good
        .lines()
        .map(|l| {
            let mut c: Vec<&str> = l.split(',').collect();
            c.remove(4);
            c.join(",") + "\n"
        })
        .collect();
    let no_x2 = good.replacen("y_x2", "y_x3", 1);
    let mut past = good.lines().map(str::to_string).collect::<Vec<_>>();
    let cells: Vec<&str> = past[11].split(',').collect();
    past[11] = format!(
        "{},{},{},{},{},60.0,{}",
        cells[0], cells[1], cells[2], cells[3], cells[4], cells[6]
    );
    let past = past.join("\n") + "\n";
    // Within the box, but 20 above the sample before: past 500/s * 0.02 s.
    let mut jump = good.lines().map(str::to_string).collect::<Vec<_>>();
    let cells: Vec<&str> = jump[11].split(',').collect();
    let before_u: f64 = jump[10].split(',').nth(5).unwrap().parse().unwrap();
    jump[11] = format!(
        "{},{},{},{},{},{},{}",
        cells[0],
        cells[1],
        cells[2],
        cells[3],
        cells[4],
        before_u + 20.0,
        cells[6]
    );
    let jump = jump.join("\n") + "\n";
    let short: String = good.lines().take(50).map(|l| format!("{l}\n")).collect();
    for (name, text, want) in [
        (
            "partial",
            only_f1.as_str(),
            "has `u_ff_f1` but not u_ff_f2: log the column for every input or for none",
        ),
        ("no-x2", no_x2.as_str(), "y_x2"),
        (
            "past",
            past.as_str(),
            "line 12: the logged input u_f1 = 60 is outside [actuator] [-50, 50]",
        ),
        (
            "jump",
            jump.as_str(),
            "line 12: the logged input u_f1 moves by 20",
        ),
        (
            "short",
            short.as_str(),
            "49 data rows, expected N + 1 = 151",
        ),
    ] {
        let o = learn(name, text);
        assert!(!o.status.success(), "{name}");
        assert!(stderr(&o).contains(want), "{name}: {}", stderr(&o));
        assert_eq!(snapshot(&state), before, "{name} changed the state");
    }
    let o = learn("good.csv", &good);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = learn("again.csv", &good);
    assert!(
        stderr(&o).contains("already learned from as trial 0"),
        "{}",
        stderr(&o)
    );
    // A crash between the feedforward's write and the state's: the file is
    // one trial ahead; learning the same trial again writes the same pair.
    let after = snapshot(&state);
    std::fs::write(
        state.join("state.json"),
        &before.iter().find(|(n, _)| n == "state.json").unwrap().1,
    )
    .unwrap();
    assert_eq!(status_json(&state)["feedforward"], "ahead_of_state");
    let o = learn("good.csv", &good);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(snapshot(&state), after);
    // An edited state is refused by its part.
    let text = std::fs::read_to_string(state.join("state.json")).unwrap();
    std::fs::write(state.join("state.json"), text.replace("\"x2\"", "\"x9\"")).unwrap();
    let o = fbilc(&["status", "--state", s(&state)]);
    assert!(
        stderr(&o).contains("the reference (ts, n, y_d, channels) does not match its checksum"),
        "{}",
        stderr(&o)
    );
    std::fs::write(state.join("state.json"), &text).unwrap();
    let o = fbilc(&["learn", "--state", s(&state), "--extra", "a.csv", "b.csv"]);
    assert!(
        stderr(&o)
            .contains("this state has several axes: the model-free law's extra runs take one axis"),
        "{}",
        stderr(&o)
    );
    let o = fbilc(&[
        "init",
        "--config",
        s(&cfg),
        "--state",
        s(&dir.path().join("x")),
        "--excitation",
        "a.csv",
    ]);
    assert!(
        stderr(&o).contains("--excitation: identifying the plant"),
        "{}",
        stderr(&o)
    );
    let o = fbilc(&[
        "learn",
        "--state",
        s(&state),
        "--trial",
        s(&dir.path().join("good.csv")),
        "--config",
        s(&paper_config()),
    ]);
    assert!(
        stderr(&o).contains("the state was written by a different config"),
        "{}",
        stderr(&o)
    );
}

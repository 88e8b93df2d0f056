//! The rig on a plant that is not its model (issue 26): `init`, then `learn`
//! trial after trial from the logged output only, the trials simulated on
//! the true plant by the library. The model is `1/(s^2 + 2 s + 1)` at
//! Ts = 0.01 s under the PID (2, 1, 0.1); the true plant has 0.2 s of delay
//! nobody modelled. With the defaults (adaptive model, safeguard on) the
//! learn calls warn, name the delay, and the true error ends at its best.

mod common;

use common::*;
use fbilc::prelude::*;
use serde_json::Value;

const N: usize = 500;

fn s_curve() -> Vec<f64> {
    (0..=N)
        .map(|k| {
            let x = (k as f64 * 0.01 / 3.0).min(1.0);
            x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
        })
        .collect()
}

fn config(extra: &str) -> String {
    let values: Vec<String> = s_curve().iter().map(|v| format!("{v:.17e}")).collect();
    format!(
        "name = \"rig-robust\"\n\
         [model]\nkind = \"transfer_function\"\nnum = [1.0]\nden = [1.0, 2.0, 1.0]\nts = 0.01\ndomain = \"continuous\"\n\
         [pid]\nkp = 2.0\nki = 1.0\nkd = 0.1\n\
         [reference]\nvalues = [{}]\n\
         [weights]\nq = 1.0\nr = 0.01\ns = 0.0\n\
         [learning]\ntrials = 10\n{extra}",
        values.join(", ")
    )
}

fn true_loop(delay: usize) -> ClosedLoop {
    let p = ContinuousSs::from_tf(&[1.0], &[1.0, 2.0, 1.0])
        .unwrap()
        .c2d_zoh(0.01)
        .unwrap()
        .with_input_delay(delay)
        .unwrap();
    ClosedLoop::new(p, PidGains::new(2.0, 1.0, 0.1)).unwrap()
}

/// Runs `trials` rig trials; returns the true RMSE per trial and every
/// learn call's stderr and stdout.
fn drive(dir: &std::path::Path, cfg: &str, delay: usize, trials: usize) -> (Vec<f64>, String) {
    let cfg_path = dir.join("exp.toml");
    std::fs::write(&cfg_path, cfg).unwrap();
    let state = dir.join("state");
    let out = fbilc(&["init", "--config", s(&cfg_path), "--state", s(&state)]);
    assert!(out.status.success(), "{}", stderr(&out));
    learn_loop(dir, &state, delay, trials)
}

/// `trials` rig trials from the state's first feedforward on the plant
/// behind `delay` samples: the true RMSE per trial and what learn said.
fn learn_loop(
    dir: &std::path::Path,
    state: &std::path::Path,
    delay: usize,
    trials: usize,
) -> (Vec<f64>, String) {
    let cl = true_loop(delay);
    let y_d = s_curve();
    let next = state.join("next_u_ff.csv");
    let mut u = read_feedforward(&next);
    let (mut rmse, mut said) = (Vec::new(), String::new());
    for k in 0..trials {
        let rec = cl.simulate(&y_d, &u, &Disturbances::none()).unwrap();
        rmse.push(rec.rmse_true());
        let trial = dir.join(format!("trial{k}.csv"));
        let mut text = String::from("t,y\n");
        for (i, y) in rec.y.iter().enumerate() {
            text.push_str(&format!("{:.2},{y:.17e}\n", i as f64 * 0.01));
        }
        std::fs::write(&trial, text).unwrap();
        let out = fbilc(&["learn", "--state", s(state), "--trial", s(&trial)]);
        assert!(out.status.success(), "trial {k}: {}", stderr(&out));
        said.push_str(&stdout(&out));
        said.push_str(&stderr(&out));
        u = read_feedforward(&next);
    }
    (rmse, said)
}

fn best(x: &[f64]) -> f64 {
    x.iter().copied().fold(f64::INFINITY, f64::min)
}

#[test]
fn the_rig_names_an_unmodelled_delay_and_ends_at_its_best() {
    let work = tempfile::tempdir().unwrap();
    let (rmse, said) = drive(work.path(), &config(""), 20, 40);
    assert!(
        said.contains(
            "warning: trial 1: the measured error change differs from the given model's prediction"
        ),
        "{said}"
    );
    assert!(said.contains("a delay or phase error"), "{said}");
    assert!(
        said.contains("model: the plant corrected from 1 trial pair(s)"),
        "{said}"
    );
    let last = *rmse.last().unwrap();
    assert!(last <= 1.1 * best(&rmse), "{rmse:?}");
    // The state keeps the guard; status reports it.
    let out = fbilc(&["status", "--state", s(&work.path().join("state")), "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let st: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(st["guard"]["model"], "adaptive");
    assert!(st["guard"]["identified_pairs"].as_u64().unwrap() >= 1);
    assert!(st["model_mismatch"][0].is_null());
    assert!(st["model_mismatch"][1].as_f64().unwrap() > 0.2);
}

#[test]
fn the_rig_is_quiet_on_the_exact_model() {
    let work = tempfile::tempdir().unwrap();
    let (rmse, said) = drive(work.path(), &config(""), 0, 12);
    assert!(!said.contains("warning"), "{said}");
    assert!(!said.contains("safeguard:"), "{said}");
    assert!(rmse[11] < 0.01 * rmse[0], "{rmse:?}");
}

/// The same delay with the paper's plain NOILC (`model = "given"`,
/// `safeguard = "off"`, `noise_gain = "constant"`) next to the guard with the given model: the guard
/// returns to its best trial; the plain learner says nothing.
#[test]
fn the_safeguard_reverts_on_the_rig_and_plain_noilc_stays_silent() {
    let work = tempfile::tempdir().unwrap();
    let (_, said) = drive(
        work.path(),
        &config("model = \"given\"\nsafeguard = \"off\"\nnoise_gain = \"constant\"\n"),
        20,
        6,
    );
    assert!(!said.contains("model check"), "{said}");
    let work = tempfile::tempdir().unwrap();
    let (_, said) = drive(work.path(), &config("model = \"given\"\n"), 20, 6);
    assert!(said.contains("model check:"), "{said}");
    assert!(!said.contains("model: the plant corrected"), "{said}");
}

/// A log the model finds implausible is refused with a message, the state
/// unchanged, unless `--accept-implausible`.
#[test]
fn an_implausible_log_is_refused_unless_accepted() {
    let work = tempfile::tempdir().unwrap();
    let dir = work.path();
    let cfg_path = dir.join("exp.toml");
    std::fs::write(&cfg_path, config("")).unwrap();
    let state = dir.join("state");
    assert!(
        fbilc(&["init", "--config", s(&cfg_path), "--state", s(&state)])
            .status
            .success()
    );
    let rec = true_loop(0)
        .simulate(&s_curve(), &vec![0.0; N], &Disturbances::none())
        .unwrap();
    let write = |name: &str, f: &dyn Fn(f64) -> f64| {
        let path = dir.join(name);
        let mut text = String::from("t,y\n");
        for (i, y) in rec.y.iter().enumerate() {
            text.push_str(&format!("{:.2},{:.17e}\n", i as f64 * 0.01, f(*y)));
        }
        std::fs::write(&path, text).unwrap();
        path
    };
    let before = snapshot(&state);
    let flipped = write("flipped.csv", &|y| -y);
    let out = fbilc(&["learn", "--state", s(&state), "--trial", s(&flipped)]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("the measured output moves against the model's prediction (correlation -1.00): a sign flip"),
        "{}",
        stderr(&out)
    );
    let huge = write("huge.csv", &|y| 5000.0 * y);
    let out = fbilc(&["learn", "--state", s(&state), "--trial", s(&huge)]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("times the model's prediction"),
        "{}",
        stderr(&out)
    );
    assert!(
        stderr(&out).contains("nothing was learned from it"),
        "{}",
        stderr(&out)
    );
    assert_eq!(snapshot(&state), before);
    let out = fbilc(&[
        "learn",
        "--state",
        s(&state),
        "--trial",
        s(&flipped),
        "--accept-implausible",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// The shipped example of a wrong model: `run` warns and names the delay,
/// corrects the plant, and draws the model check and the corrected plant
/// (figures that pass the SVG checks of every figure).
#[test]
fn the_wrong_model_example_warns_and_draws_its_correction() {
    let out = tempfile::tempdir().unwrap();
    let cfg = repo_root().join("configs/examples/wrong-model.toml");
    let o = fbilc(&["run", s(&cfg), "--out", s(out.path())]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("warning: the given model is wrong on 30 of 30 trial pairs"),
        "{err}"
    );
    assert!(err.contains("a delay or phase error"), "{err}");
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["learning_guard"]["corrects_model"], true);
    assert!(summary["identified_model"]["fit"].as_f64().unwrap() > 0.9999);
    assert!(summary["identified_model"]["given_fit"].as_f64().unwrap() < 0.8);
    for f in ["model_check.svg", "plant_correction.svg"] {
        assert!(out.path().join(f).exists(), "{f}");
    }
    assert!(common::svg::check_dir(out.path()) >= 8);
}

/// `[measured_response]` (issue 26, item 5): the example's measured plant
/// (1.3x gain, 30 ms delay, 5 % disks) is checked before trial 0 and given
/// a robust choice of R; the same points inline give the same numbers; a
/// point above Nyquist, a file beside arrays and time-varying weights are
/// refused by key; with S = 0 the 30 ms delay's phase past 90 degrees near
/// 10 Hz leaves no R that guarantees it.
#[test]
fn a_measured_response_is_checked_before_trial_0() {
    let work = tempfile::tempdir().unwrap();
    let example = repo_root().join("configs/examples/measured-response.toml");
    let run = |cfg: &std::path::Path, out: &str| -> (std::process::Output, Option<Value>) {
        let dir = work.path().join(out);
        let o = fbilc(&["run", s(cfg), "--out", s(&dir)]);
        let summary = std::fs::read_to_string(dir.join("summary.json"))
            .ok()
            .map(|t| serde_json::from_str::<Value>(&t).unwrap());
        (o, summary)
    };
    let (o, sum) = run(&example, "file");
    assert!(o.status.success(), "{}", stderr(&o));
    let m = sum.unwrap()["measured_response"].clone();
    assert_eq!(m["points"], 60);
    assert_eq!(m["holds"], true);
    assert!(m["condition"].as_f64().unwrap() < 1.0);
    let choice = m["robust_choice"]["condition"].as_f64().unwrap();
    assert!(choice <= m["condition"].as_f64().unwrap());
    assert!(stdout(&o).contains("monotone convergence guaranteed for R = 0.001"));

    // The same points inline, then the refusals, each naming its key.
    let text = std::fs::read_to_string(&example).unwrap();
    let csv = std::fs::read_to_string(repo_root().join("configs/examples/measured-response.csv"))
        .unwrap();
    let cols: Vec<Vec<String>> = (0..4)
        .map(|c| {
            csv.lines()
                .skip(1)
                .map(|l| l.split(',').nth(c).unwrap().to_string())
                .collect()
        })
        .collect();
    let inline = format!(
        "f_hz = [{}]\nre = [{}]\nim = [{}]\nradius = [{}]\n",
        cols[0].join(", "),
        cols[1].join(", "),
        cols[2].join(", "),
        cols[3].join(", ")
    );
    let write = |name: &str, body: String| {
        let p = work.path().join(name);
        let body = body.replace(
            "file = \"s-curve.csv\"",
            &format!(
                "file = {:?}",
                s(&repo_root().join("configs/examples/s-curve.csv"))
            ),
        );
        std::fs::write(&p, body).unwrap();
        p
    };
    let p = write(
        "inline.toml",
        text.replace("file = \"measured-response.csv\"\n", &inline),
    );
    let (o, sum) = run(&p, "inline");
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(sum.unwrap()["measured_response"], m);

    let p = write(
        "both.toml",
        text.replace(
            "file = \"measured-response.csv\"\n",
            "file = \"measured-response.csv\"\nf_hz = [1.0]\n",
        ),
    );
    let (o, _) = run(&p, "both");
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("measured_response: has both `file` and `f_hz`"),
        "{}",
        stderr(&o)
    );
    let p = write(
        "nyquist.toml",
        text.replace(
            "file = \"measured-response.csv\"\n",
            "f_hz = [1.0, 60.0]\nre = [1.0, 0.1]\nim = [0.0, 0.0]\nradius = [0.0, 0.0]\n",
        ),
    );
    let (o, _) = run(&p, "nyquist");
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains(
            "measured_response: invalid measured response f_hz: point 1 is 60 Hz, at or above \
             the Nyquist frequency 50 Hz of Ts = 0.01 s"
        ),
        "{}",
        stderr(&o)
    );
    let p = write(
        "no-s.toml",
        text.replace("s = 1e-4\n", "s = 0.0\n").replace(
            "measured-response.csv",
            s(&repo_root().join("configs/examples/measured-response.csv")),
        ),
    );
    let (o, sum) = run(&p, "no-s");
    assert!(o.status.success(), "{}", stderr(&o));
    let m = sum.unwrap()["measured_response"].clone();
    assert_eq!(m["holds"], false);
    assert!(m["robust_choice"].is_null());
    assert!(stdout(&o).contains("no R of the 37 checked guarantees it"));
}

/// `model = "identified"` on the rig (issue 26, item 3): no `[model]`;
/// `init` designs two excitation trials and writes them; their logs (t, y
/// only) from the plant behind 0.2 s of delay give the plant, delay
/// included; learning then tracks within 2x of NOILC on the true plant.
#[test]
fn the_rig_identifies_the_plant_from_excitation_trials_it_designs() {
    let work = tempfile::tempdir().unwrap();
    let dir = work.path();
    let values: Vec<String> = s_curve().iter().map(|v| format!("{v:.17e}")).collect();
    let cfg = format!(
        "name = \"rig-identified\"\n\
         [pid]\nkp = 2.0\nki = 1.0\nkd = 0.1\n\
         [reference]\nvalues = [{}]\nsample_time = 0.01\n\
         [weights]\nq = 1.0\nr = 0.01\ns = 0.0\n\
         [learning]\ntrials = 10\nmodel = \"identified\"\nexcitation_amplitude = 0.5\n",
        values.join(", ")
    );
    let cfg_path = dir.join("exp.toml");
    std::fs::write(&cfg_path, &cfg).unwrap();
    let state = dir.join("state");
    let out = fbilc(&["init", "--config", s(&cfg_path), "--state", s(&state)]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out).contains("fbilc designed 2 excitation trial(s), a +-0.5 PRBS feedforward"),
        "{}",
        stdout(&out)
    );
    assert!(!state.join("state.json").exists());
    let cl = true_loop(20);
    let mut logs = Vec::new();
    for k in 0..2 {
        let text = std::fs::read_to_string(state.join(format!("excitation_{k}.csv"))).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("t,u_ff"));
        let u_ff: Vec<f64> = lines
            .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
            .collect();
        assert_eq!(u_ff.len(), N);
        assert!(u_ff.iter().all(|v| v.abs() == 0.5));
        let rec = cl
            .simulate(&s_curve(), &u_ff, &Disturbances::none())
            .unwrap();
        let log = dir.join(format!("excitation_log_{k}.csv"));
        let mut text = String::from("t,y\n");
        for (i, y) in rec.y.iter().enumerate() {
            text.push_str(&format!("{:.2},{y:.17e}\n", i as f64 * 0.01));
        }
        std::fs::write(&log, text).unwrap();
        logs.push(log);
    }
    // One log for a plan of two is refused, naming the option.
    let out = fbilc(&[
        "init",
        "--config",
        s(&cfg_path),
        "--state",
        s(&state),
        "--excitation",
        s(&logs[0]),
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("--excitation: 1 log(s) given, the plan has 2 excitation trial(s)"),
        "{}",
        stderr(&out)
    );
    let out = fbilc(&[
        "init",
        "--config",
        s(&cfg_path),
        "--state",
        s(&state),
        "--excitation",
        s(&logs[0]),
        "--excitation",
        s(&logs[1]),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let said = stdout(&out);
    assert!(
        said.contains("identified the plant from 2 excitation log(s)"),
        "{said}"
    );
    assert!(said.contains("an input delay of 20 samples"), "{said}");
    let identified = std::fs::read_to_string(state.join("identified.toml")).unwrap();
    assert!(identified.contains("delay_samples = 20"), "{identified}");
    assert!(identified.contains("model = \"adaptive\""), "{identified}");
    let (rmse, _) = learn_loop(dir, &state, 20, 30);
    // NOILC that knows the true plant, the same weights and trials.
    let learner = fbilc::ilc::build_learner(
        fbilc::ilc::Backend::Dense,
        &cl,
        &s_curve(),
        &fbilc::ilc::NoilcWeights {
            q: fbilc::ilc::Weight::Scalar(1.0),
            r: fbilc::ilc::Weight::Scalar(0.01),
            s: fbilc::ilc::Weight::Scalar(0.0),
        },
        None,
    )
    .unwrap();
    let mut sim = fbilc::ilc::SimulatedPlant::new(cl.clone(), s_curve()).unwrap();
    let truth = fbilc::ilc::run_ilc(&learner, &mut sim, vec![0.0; N], 29, &mut ()).unwrap();
    let (fin, t_fin) = (rmse[29], truth.stats[29].rmse_true);
    println!("identified rig: trial 0 {:.3e}, final {fin:.3e}, best {:.3e}, true-model NOILC {t_fin:.3e}", rmse[0], best(&rmse));
    assert!(fin <= 1.1 * best(&rmse), "{rmse:?}");
    assert!(fin <= 2.0 * t_fin, "{fin} vs {t_fin}");
    // --excitation on an experiment with a [model] is refused.
    let given = dir.join("given.toml");
    std::fs::write(&given, config("")).unwrap();
    let out = fbilc(&[
        "init",
        "--config",
        s(&given),
        "--state",
        s(&dir.join("other")),
        "--excitation",
        s(&logs[0]),
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out)
            .contains("--excitation: only for [learning] model = \"identified\" without [model]"),
        "{}",
        stderr(&out)
    );
}

/// `model = "identified"`'s refusals, each naming its key.
#[test]
fn identified_mode_refuses_what_it_cannot_do() {
    let work = tempfile::tempdir().unwrap();
    let with_model = config("model = \"identified\"\nexcitation_amplitude = 0.5\n");
    let no_model = with_model
        .replace(
            "[model]\nkind = \"transfer_function\"\nnum = [1.0]\nden = [1.0, 2.0, 1.0]\nts = 0.01\ndomain = \"continuous\"\n",
            "",
        )
        .replace("[reference]\nvalues", "[reference]\nsample_time = 0.01\nvalues");
    let cases = [
        (
            with_model.clone(),
            "learning.model = \"identified\" identifies the plant instead of [model]",
        ),
        (
            no_model.clone(),
            "learning.model = \"identified\" without [model]: a simulation needs [actual_model]",
        ),
        (
            config("").replace(
                "[model]\nkind = \"transfer_function\"\nnum = [1.0]\nden = [1.0, 2.0, 1.0]\nts = 0.01\ndomain = \"continuous\"\n",
                "",
            ),
            "[model]: missing; give the plant (docs/config.md), or [learning] model = \"identified\"",
        ),
        (
            format!(
                "{}excitation_trials = 3\n[actual_model]\nkind = \"transfer_function\"\nnum = [1.0]\nden = [1.0, 2.0, 1.0]\nts = 0.01\ndomain = \"continuous\"\n",
                no_model
            ),
            "learning.excitation_trials: 1 or 2, got 3",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let p = work.path().join(format!("c{i}.toml"));
        std::fs::write(&p, text).unwrap();
        let out = fbilc(&["run", s(&p), "--out", s(&work.path().join(format!("o{i}")))]);
        assert!(!out.status.success(), "case {i}");
        assert!(stderr(&out).contains(want), "case {i}: {}", stderr(&out));
    }
}

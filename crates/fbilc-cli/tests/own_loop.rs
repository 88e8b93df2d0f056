//! A user's own loop: transfer-function and python-control-shaped plants,
//! delays, references from CSV files and arrays, units, the signals and the
//! feedforward written for a drive, and the recommended PID.

mod common;

use common::*;
use serde_json::Value;
use std::fs;
use std::path::Path;

/// Runs `config` into `out`; every file written is one the run planned
/// and checked before any work ([`fbilc_cli::run::preflight`]).
fn run(config: &Path, out: &Path) -> Value {
    let o = fbilc(&["run", s(config), "--out", s(out)]);
    assert!(o.status.success(), "{}: {}", config.display(), stderr(&o));
    let loaded = fbilc_cli::config::ExperimentFile::load(config).unwrap();
    let planned = fbilc_cli::run::planned_outputs(&loaded);
    for e in fs::read_dir(out).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(
            planned.contains(&name),
            "{}: {name} not planned",
            config.display()
        );
    }
    serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// The README's worked example, exactly the shipped file.
#[test]
fn readme_example_runs_and_gives_a_safe_pid_and_a_drive_ready_feedforward() {
    let out = tempfile::tempdir().unwrap();
    let s_ = run(
        &repo_root().join("configs/examples/tf-s-curve.toml"),
        out.path(),
    );
    let r = &s_["recommended_pid"];
    assert!(r["max_pole_radius"].as_f64().unwrap() < 1.0, "{r}");
    let gm = r["gain_margin"].as_f64().unwrap();
    assert!(gm.ln().abs() >= 2f64.ln() - 1e-9, "{r}");
    assert!(
        r["phase_margin_deg"].as_f64().unwrap() >= 30.0 - 1e-9,
        "{r}"
    );
    assert!(
        r["known_task_rmse"].as_f64().unwrap() < r["initial_pid_known_task_rmse"].as_f64().unwrap()
    );
    assert_eq!(r["key"], "learned_constrained");
    // A user's own run's figures read back: ranges and looks (issue 14);
    // the last two are the learning guard's model check and corrected plant.
    assert_eq!(common::svg::check_dir(out.path()), 8);
    // The paper's figure numbers are the paper's: not on a user's run.
    let report = fs::read_to_string(out.path().join("report.html")).unwrap();
    assert!(
        !report.contains("Fig. 4"),
        "paper numbering in a user's report"
    );
    assert!(!fs::read_to_string(out.path().join("fig5.svg"))
        .unwrap()
        .contains("Fig. 5"));
    let ev = &s_["learned_pid_evaluation"];
    assert!(
        ev["learned_literal"]["known_task_rmse"].is_null(),
        "the literal fit diverges: {ev}"
    );
    assert_eq!(
        ev["learned_constrained"]["known_task_rmse"],
        r["known_task_rmse"]
    );
    // The literal fit is still reported, and its instability is a warning.
    assert_eq!(s_["learned_pid"]["literal"]["stable"], false);
    assert!(r["warnings"]
        .to_string()
        .contains("literal fit (3.17) is unstable"));
    // C(z) in z^-1 as the PID (2.5) implements it.
    let (kp, ki, kd) = (
        r["kp"].as_f64().unwrap(),
        r["ki"].as_f64().unwrap(),
        r["kd"].as_f64().unwrap(),
    );
    let num = &r["discrete_tf"]["num"];
    assert!((num[0].as_f64().unwrap() - (kp + ki * 0.01 + kd / 0.01)).abs() < 1e-9);
    assert!((num[2].as_f64().unwrap() - kd / 0.01).abs() < 1e-9);
    // signals.csv: u = u_ff + u_fb exactly, trials 0 and 10, N + 1 rows each.
    let text = fs::read_to_string(out.path().join("signals.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("# units: t in s; y_d, y, e in m; u_ff, u_fb, u in N")
    );
    assert_eq!(lines.next(), Some("trial,t,y_d,y,e,u_ff,u_fb,u"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 2 * 401);
    for r in &rows {
        assert_eq!(r[7], r[5] + r[6], "u = u_ff + u_fb");
        assert_eq!(r[4], r[2] - r[3], "e = y_d - y");
    }
    assert_eq!(rows[401][0], 10.0);
    // feedforward.csv loads like the rig's next_u_ff.csv: N rows t = 0..N-1.
    let ff = fs::read_to_string(out.path().join("feedforward.csv")).unwrap();
    assert!(ff.starts_with("# fbilc feedforward for trial 11; experiment "));
    assert_eq!(ff.lines().filter(|l| !l.starts_with('#')).count(), 1 + 400);
    // NOILC's terminal effect is not exported as a feedforward: the last
    // samples, of which the trial sees under a tenth of the effect, are
    // held at the value before them, because that serves a drive that goes
    // on holding y_d = 1 (measured through the model both ways).
    let x = &s_["exported_feedforward"];
    let from = x["terminal_from"].as_u64().unwrap() as usize;
    assert!((300..400).contains(&from), "{x}");
    assert_eq!(x["held"], true);
    let num = |k: &str| x[k].as_f64().unwrap();
    assert!(
        num("held_on_rmse_held") < 0.5 * num("held_on_rmse_learned"),
        "{x}"
    );
    assert!(num("known_task_rmse_held") < 0.01, "{x}");
    let u: Vec<f64> = ff
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split_once(',').unwrap().1.parse().unwrap())
        .collect();
    assert!(u[from..].iter().all(|v| *v == u[from - 1]));
    assert_eq!(num("held_value"), u[from - 1]);
    assert!(
        (u[from - 1] - 1.0).abs() < 0.2,
        "holding y = 1 needs u = 1: {}",
        u[from - 1]
    );
    let note = ff.lines().nth(2).unwrap();
    assert!(
        note.starts_with(&format!("# samples {from}..399 (t = ")),
        "{note}"
    );
    assert!(
        ff.lines().any(|l| l.starts_with("3.80,")),
        "t = k Ts written as 3.80"
    );
    // The units reach the figures.
    let svg = fs::read_to_string(out.path().join("fig4.svg")).unwrap();
    assert!(svg.contains("y [m]"), "units in the figure labels");
}

#[test]
fn shipped_examples_run() {
    for (f, r) in [("delay.toml", 6), ("state-space-python-control.toml", 1)] {
        let out = tempfile::tempdir().unwrap();
        let v = run(&repo_root().join("configs/examples").join(f), out.path());
        assert_eq!(v["nominal"]["relative_degree"], r, "{f}");
        let rmse = v["nominal"]["rmse"].as_array().unwrap();
        let (first, last) = (
            rmse[0].as_f64().unwrap(),
            rmse[rmse.len() - 1].as_f64().unwrap(),
        );
        assert!(last < 0.1 * first, "{f}: {first} -> {last}");
        assert!(v["recommended_pid"]["max_pole_radius"].as_f64().unwrap() < 1.0);
    }
}

/// A drive that can only heat, up to 0.9 %, at 50 %/s, behind a delay
/// (relative degree 6): trial 0 is the PI's own doing; every learned trial
/// keeps the limits, over the whole trial, so the drive clips nothing.
#[test]
fn limited_drive_example_keeps_its_limits() {
    let out = tempfile::tempdir().unwrap();
    let v = run(
        &repo_root().join("configs/examples/limited-drive.toml"),
        out.path(),
    );
    let a = &v["actuator"];
    assert_eq!(
        (
            a["u_min"].as_f64(),
            a["u_max"].as_f64(),
            a["rate_max"].as_f64()
        ),
        (Some(0.0), Some(0.9), Some(50.0))
    );
    assert_eq!(a["anti_windup"], "clamping");
    let n = &v["nominal"];
    assert_eq!(n["constraints"], "exact");
    assert_eq!(n["relative_degree"], 6);
    let trials = n["rmse"].as_array().unwrap().len();
    let qp = &n["qp"];
    assert!(qp["iterations"][0].is_null(), "trial 0 is not learned");
    for k in 1..trials {
        assert!(
            n["max_abs_u"][k].as_f64().unwrap() <= 0.9 * (1.0 + 1e-9),
            "trial {k}"
        );
        assert_eq!(n["saturated_fraction"][k].as_f64(), Some(0.0), "trial {k}");
        assert!(qp["iterations"][k].as_u64().is_some(), "trial {k}");
        assert!(
            qp["primal_residual"][k].as_f64().unwrap() < 1e-8,
            "trial {k}"
        );
    }
    let rmse = |k: usize| n["rmse"][k].as_f64().unwrap();
    assert!(rmse(trials - 1) < 0.5 * rmse(0));
    let signals = fs::read_to_string(out.path().join("signals.csv")).unwrap();
    assert!(signals.lines().nth(1).unwrap().ends_with(",u,u_applied"));
    // The saturation study: the constrained learner's commands keep its
    // limit after trial 0 and it tracks at least as well as clipping.
    let sat = &v["saturation_study"];
    let u_max = sat["u_max"].as_f64().unwrap();
    let con = &sat["cases"]["constrained"];
    for k in 1..trials {
        assert!(
            con["max_abs_u"][k].as_f64().unwrap() <= u_max * (1.0 + 1e-9),
            "trial {k}"
        );
    }
    for c in [
        "clipped_none",
        "clipped_clamping",
        "clipped_back_calculation",
    ] {
        let f = |k: &str| sat["cases"][k]["final_rmse"].as_f64().unwrap();
        assert!(f("constrained") <= f(c), "{c}");
    }
    // The model check; no corrected plant (the constrained learner keeps
    // the given model).
    assert_eq!(common::svg::check_dir(out.path()), 7);
}

/// Each bad model or reference is an error naming its key, file, line or
/// column, with exit code 1.
#[test]
fn bad_models_and_references_name_their_key() {
    let dir = tempfile::tempdir().unwrap();
    let base =
        fs::read_to_string(repo_root().join("configs/examples/state-space-python-control.toml"))
            .unwrap();
    let tf = fs::read_to_string(repo_root().join("configs/examples/tf-s-curve.toml")).unwrap();
    fs::copy(
        repo_root().join("configs/examples/s-curve.csv"),
        dir.path().join("s-curve.csv"),
    )
    .unwrap();
    let cases: Vec<(&str, String, &str)> = vec![
        ("MIMO b", base.replace("b = [[0.0], [1.0]]", "b = [[0.0, 1.0], [1.0, 0.0]]"), "model: invalid D: must be 1 x 2"),
        ("MIMO c", base.replace("c = [[1.0, 0.0]]", "c = [[1.0, 0.0], [0.0, 1.0]]"), "model: invalid D: must be 2 x 1"),
        ("MIMO d", base.replace("d = [[0.0]]", "d = [[0.0, 0.0]]"), "`[model].d` must be a number or 1 x 1 (found 1 x 2): the plant of a single-axis experiment"),
        ("b too long", base.replace("b = [[0.0], [1.0]]", "b = [0.0, 1.0, 2.0]"), "[model].b: expected 2 entries, found 3"),
        ("c too short", base.replace("c = [[1.0, 0.0]]", "c = [1.0]"), "[model].c: expected 2 entries, found 1"),
        ("A not square", base.replace("a = [[0.0, 1.0], [-4.0, -0.8]]", "a = [[0.0, 1.0], [-4.0]]"), "[model].a: must be square"),
        ("D not zero", base.replace("d = [[0.0]]", "d = [[0.5]]"), "direct feedthrough D = 0.5"),
        ("not strictly proper", tf.replace("num = [1.0]", "num = [1.0, 0.0, 0.0]"), "[model].num: the numerator has degree 2 and the denominator 2: the plant is not strictly proper"),
        ("zero denominator", tf.replace("den = [1.0, 2.0, 1.0]", "den = [0.0]"), "[model].den: the denominator is zero"),
        ("NaN coefficient", tf.replace("num = [1.0]", "num = [nan]"), "[model].num: entry 0 is NaN"),
        ("fractional delay", tf.replace("domain = \"continuous\"", "domain = \"continuous\"\ninput_delay = 0.015"), "[model].input_delay: 0.015 s is not a whole number"),
        ("delay_samples on a continuous tf", tf.replace("domain = \"continuous\"", "domain = \"continuous\"\ndelay_samples = 2"), "give a continuous plant's delay as input_delay"),
        ("missing reference file", tf.replace("file = \"s-curve.csv\"\n\n[weights]", "file = \"nope.csv\"\n\n[weights]"), "cannot read reference file"),
        ("values and segments", base.replace("values = [", "duration = 2.0\nsegments = []\nvalues = ["), "give exactly one of segments (with duration), values or file"),
        ("values of NaN", base.replace("values = [0.0, 0.0,", "values = [0.0, nan,"), "values: reference samples: entry 1 is NaN"),
        ("values one sample", base.replace("values = [0.0, 0.0, 0.01", "values = [0.0]\nignored = [0.0, 0.01"), "unknown field `ignored`"),
        ("duration disagrees", base.replace("values = [", "duration = 5.0\nvalues = ["), "duration: 5 s, but the 41 values span 2 s"),
        ("unknown unit key", tf.replace("input = \"N\"", "input = \"N\"\nforce = \"N\""), "unknown field `force`"),
    ];
    for (name, text, needle) in cases {
        let p = dir.path().join("exp.toml");
        fs::write(&p, &text).unwrap();
        let o = fbilc(&["analyze", s(&p)]);
        assert_eq!(o.status.code(), Some(1), "{name}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(err.contains(needle), "{name}: expected `{needle}` in {err}");
        assert!(!err.contains("panicked"), "{name}");
    }
    // A reference CSV with a bad cell: the file, line and column are named.
    fs::write(dir.path().join("bad.csv"), "t,y_d\n0,0\n0.01,x\n").unwrap();
    let p = dir.path().join("exp.toml");
    fs::write(
        &p,
        tf.replace(
            "file = \"s-curve.csv\"\n\n[weights]",
            "file = \"bad.csv\"\n\n[weights]",
        ),
    )
    .unwrap();
    let o = fbilc(&["analyze", s(&p)]);
    assert!(
        stderr(&o).contains("bad.csv: line 3, column `y_d`: `x` is not a number"),
        "{}",
        stderr(&o)
    );
    // Samples spaced unlike the model's Ts.
    fs::write(dir.path().join("slow.csv"), "t,y_d\n0,0\n0.02,1\n0.04,1\n").unwrap();
    fs::write(
        &p,
        tf.replace(
            "file = \"s-curve.csv\"\n\n[weights]",
            "file = \"slow.csv\"\n\n[weights]",
        ),
    )
    .unwrap();
    let o = fbilc(&["analyze", s(&p)]);
    assert!(
        stderr(&o).contains("they are spaced by 0.02 s, but the model's sample time is 0.01 s"),
        "{}",
        stderr(&o)
    );
}

/// A rig state stores the reference file's samples, so the state does not
/// depend on the file afterwards; fit-pid --json prints recommended_pid.
#[test]
fn rig_state_inlines_the_reference_file_and_fit_pid_recommends() {
    let dir = tempfile::tempdir().unwrap();
    for f in ["tf-s-curve.toml", "s-curve.csv"] {
        fs::copy(
            repo_root().join("configs/examples").join(f),
            dir.path().join(f),
        )
        .unwrap();
    }
    let state = dir.path().join("state");
    let o = fbilc(&[
        "init",
        "--config",
        s(&dir.path().join("tf-s-curve.toml")),
        "--state",
        s(&state),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    fs::remove_file(dir.path().join("s-curve.csv")).unwrap();
    let reference = fs::read_to_string(state.join("reference.csv")).unwrap();
    assert_eq!(reference.lines().count(), 402);
    // One trial from the loop with zero feedforward, from signals of `run`.
    let out = dir.path().join("o");
    fs::copy(
        repo_root().join("configs/examples/s-curve.csv"),
        dir.path().join("s-curve.csv"),
    )
    .unwrap();
    run(&dir.path().join("tf-s-curve.toml"), &out);
    let sig = fs::read_to_string(out.join("signals.csv")).unwrap();
    let mut trial = String::from("t,y\n");
    for l in sig.lines().skip(2).take(401) {
        let c: Vec<&str> = l.split(',').collect();
        trial.push_str(&format!("{},{}\n", c[1], c[3]));
    }
    let tp = dir.path().join("trial0.csv");
    fs::write(&tp, trial).unwrap();
    fs::remove_file(dir.path().join("s-curve.csv")).unwrap();
    let o = fbilc(&["learn", "--state", s(&state), "--trial", s(&tp)]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The units of [units] in learn's and status's printouts.
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(text.contains("trial 0: RMSE = 2.944348e-1 m; "), "{text}");
    let o = fbilc(&["status", "--state", s(&state)]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(text.contains(", Ts = 0.01 s, "), "{text}");
    assert!(
        text.contains("RMSE = 2.944348e-1 m   ||u_ff|| = 0.0000e0 N"),
        "{text}"
    );
    // fit-pid prints the margins of the fitted loop and flags a negative
    // gain beside its value.
    let o = fbilc(&["fit-pid", "--state", s(&state)]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(text.contains("margins: gain margin "), "{text}");
    assert!(text.contains("phase margin "), "{text}");
    let o = fbilc(&["fit-pid", "--state", s(&state), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["recommended_pid"]["kp"].is_number(), "{v}");
    assert!(v["recommended_pid"]["gain_margin"].is_number(), "{v}");
    assert!(v["recommended_pid"]["difference_equation"]
        .as_str()
        .unwrap()
        .starts_with("u_fb(t) = "));
    assert!(v["literal"]["kp"].is_number());
}

/// The README shows the example file exactly as shipped.
#[test]
fn readme_shows_the_example_file_verbatim() {
    let readme = fs::read_to_string(repo_root().join("README.md")).unwrap();
    let file = fs::read_to_string(repo_root().join("configs/examples/tf-s-curve.toml")).unwrap();
    assert!(
        readme.contains(&format!("```toml\n{file}```")),
        "README.md must show configs/examples/tf-s-curve.toml verbatim"
    );
}

/// Unconstrained learning behind the limited drive: the feedforward it
/// exports leaves the limits, and neither the file nor the printout lets
/// that pass in silence; beta is printed without Theorem 4.1's claim.
#[test]
fn a_feedforward_outside_the_limits_is_exported_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("unconstrained.toml");
    let base = repo_root().join("configs/examples/limited-drive.toml");
    fs::write(
        &cfg,
        format!(
            "extends = {:?}\nname = \"unconstrained\"\n[learning]\ntrials = 15\nconstraints = \"none\"\n",
            base.to_str().unwrap()
        ),
    )
    .unwrap();
    let out = dir.path().join("o");
    let o = fbilc(&["run", s(&cfg), "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ff = fs::read_to_string(out.join("feedforward.csv")).unwrap();
    let line = ff
        .lines()
        .find(|l| l.starts_with("# WARNING: this feedforward reaches "))
        .unwrap_or_else(|| panic!("{ff}"));
    assert!(
        line.contains("outside the drive's limits [0, 0.9]"),
        "{line}"
    );
    assert!(stderr(&o).contains("warning: feedforward.csv: this feedforward reaches "));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("the drive clipped the input in 15 trial(s): Theorem 4.1 is for a linear loop and proves nothing here"),
        "{text}"
    );
}

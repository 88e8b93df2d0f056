//! The between-trials workflow: init -> learn x 20 -> status -> fit-pid,
//! driven from an external simulator, against `fbilc run`; bad inputs; crash
//! and lock safety.

mod common;

use common::*;
use fbilc::prelude::*;
use serde_json::Value;
use std::process::Command;

/// `fbilc learn` of trial `k` into `next`, which must succeed.
fn learn_into(
    state: &std::path::Path,
    trial: &std::path::Path,
    next: &std::path::Path,
    k: usize,
) -> std::process::Output {
    let out = fbilc(&[
        "learn",
        "--state",
        s(state),
        "--trial",
        s(trial),
        "--out",
        s(next),
    ]);
    assert!(out.status.success(), "trial {k}: {}", stderr(&out));
    out
}

#[test]
fn rig_workflow_reproduces_the_in_process_run() {
    let work = tempfile::tempdir().unwrap();
    let state = work.path().join("state");
    init_state(&state);
    let next = work.path().join("next.csv");
    let mut u = vec![0.0; 1000];
    for k in 0..=20 {
        let rec = simulate(&u);
        let trial = work.path().join(format!("trial{k}.csv"));
        write_trial(&trial, &rec, k > 0, k % 2 == 0);
        learn_into(&state, &trial, &next, k);
        u = read_feedforward(&next);
        assert_eq!(u.len(), 1000);
    }
    let out = fbilc(&["status", "--state", s(&state), "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let st: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(st["trials"], 21);
    let run_dir = tempfile::tempdir().unwrap();
    let out = fbilc(&["run", s(&paper_config()), "--out", s(run_dir.path())]);
    assert!(out.status.success());
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.path().join("summary.json")).unwrap(),
    )
    .unwrap();
    for k in 0..=20 {
        let (a, b) = (
            st["rmse"][k].as_f64().unwrap(),
            summary["nominal"]["rmse"][k].as_f64().unwrap(),
        );
        assert!((a - b).abs() <= 1e-9 * b, "trial {k}: {a} vs {b}");
    }
    assert!(
        (st["beta"].as_f64().unwrap() - summary["nominal"]["beta"].as_f64().unwrap()).abs() < 1e-12
    );
    let text =
        String::from_utf8_lossy(&fbilc(&["status", "--state", s(&state)]).stdout).into_owned();
    assert!(text.contains("RMSE per trial (log scale): █"), "{text}");
    // Algorithm 2 from the state's last trial: the literal fit, as `run` reports it.
    let out = fbilc(&["fit-pid", "--state", s(&state), "--method", "literal"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    let kp = summary["learned_pid"]["literal"]["kp"].as_f64().unwrap();
    assert!(text.contains(&format!("Kp = {kp:.6}")), "{text} vs {kp}");
    assert!(text.contains("UNSTABLE"));
    // Without --method, the stored [fit] section's constrained fit, as `run` reports it.
    let out = fbilc(&["fit-pid", "--state", s(&state)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(": stable"), "{text}");
    assert!(
        text.contains("spectral radius <= 0.995; the experiment's [fit]"),
        "{text}"
    );
    let kp = summary["learned_pid"]["constrained"]["kp"]
        .as_f64()
        .unwrap();
    assert!(text.contains(&format!("Kp = {kp:.9}")), "{text} vs {kp}");
    learned_feedforward_on_new_references(work.path(), &state, &summary);
}

/// `fbilc feedforward`: F of the state's last trial on references longer
/// and shorter than the known task equals F as `run` reports it, applied
/// in the library; `fit-pid --json` carries F.
fn learned_feedforward_on_new_references(
    work: &std::path::Path,
    state: &std::path::Path,
    summary: &Value,
) {
    let two = &summary["learned_2dof"];
    let coef = &two["feedforward"]["coefficients"];
    let nums = |v: &Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let f = fbilc::fit::feedforward::LearnedFeedforward {
        structure: fbilc::fit::feedforward::Structure::Fir {
            past: 0,
            preview: 0,
        },
        data: fbilc::fit::feedforward::FitData::Measured,
        ts: 0.01,
        a: nums(&coef["a"]),
        b: nums(&coef["b"]),
        taps_from: coef["taps_from"].as_i64().unwrap(),
        derivative_coefficients: Vec::new(),
        poles: Vec::new(),
        max_pole_radius: 0.0,
        least_squares_poles: Vec::new(),
        constrained: false,
        fit_relative_residual: 0.0,
        conditioning: 1.0,
        rows: 0,
    };
    for (name, y_d) in [
        ("long", reference::paper_varying_yr2().sample(0.01).unwrap()),
        (
            "short",
            (0..50)
                .map(|t| (t as f64 * 0.01).powi(2))
                .collect::<Vec<_>>(),
        ),
    ] {
        let r = work.join(format!("{name}.csv"));
        let mut text = String::from("t,y_d\n");
        for (k, v) in y_d.iter().enumerate() {
            text.push_str(&format!("{},{v}\n", k as f64 * 0.01));
        }
        std::fs::write(&r, text).unwrap();
        let out_csv = work.join(format!("{name}_uff.csv"));
        let out = fbilc(&[
            "feedforward",
            "--state",
            s(state),
            "--reference",
            s(&r),
            "--out",
            s(&out_csv),
            "--json",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let j: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(j["rows"], y_d.len() - 1);
        for g in ["kp", "ki", "kd"] {
            let (a, b) = (
                j["pid"][g].as_f64().unwrap(),
                two["pid"][g].as_f64().unwrap(),
            );
            assert!((a - b).abs() <= 1e-6 * b.abs(), "{g}: {a} vs {b}");
        }
        let text = std::fs::read_to_string(&out_csv).unwrap();
        let mut lines = text.lines().filter(|l| !l.starts_with('#'));
        assert_eq!(lines.next(), Some("t,u_ff"));
        let got: Vec<f64> = lines
            .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
            .collect();
        let want = f.apply(&y_d).unwrap();
        assert_eq!(got.len(), want.len());
        let scale = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!((g - w).abs() <= 1e-6 * scale, "{name} row {k}: {g} vs {w}");
        }
        assert!(
            text.starts_with("# fbilc learned feedforward F(y_d) for reference "),
            "{text}"
        );
    }
    // Bad uses name what is wrong.
    let refuse = |reference: &std::path::Path, out: &std::path::Path, needle: &str| {
        let o = fbilc(&[
            "feedforward",
            "--state",
            s(state),
            "--reference",
            s(reference),
            "--out",
            s(out),
        ]);
        assert_eq!(o.status.code(), Some(1), "{needle}");
        assert!(stderr(&o).contains(needle), "{needle}: {}", stderr(&o));
    };
    let r = work.join("long.csv");
    refuse(&r, &state.join("x.csv"), "is inside the state folder");
    refuse(&r, &r, "is the reference file itself");
    let one = work.join("one.csv");
    std::fs::write(&one, "t,y_d\n0,1\n").unwrap();
    refuse(&one, &work.join("o.csv"), "at least 2 rows");
    let nan = work.join("nan.csv");
    std::fs::write(&nan, "t,y_d\n0,1\n0.01,nan\n").unwrap();
    refuse(&nan, &work.join("o.csv"), "nan.csv");
    let out = fbilc(&["fit-pid", "--state", s(state), "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        j["learned_feedforward"]["max_pole_radius"]
            .as_f64()
            .unwrap()
            < 0.995
    );
    assert_eq!(j["learned_2dof"]["pid_key"], two["pid_key"]);
}

#[test]
fn failed_write_leaves_the_state_intact() {
    let work = tempfile::tempdir().unwrap();
    let state = work.path().join("state");
    init_state(&state);
    let trial = work.path().join("t.csv");
    write_trial(&trial, &simulate(&vec![0.0; 1000]), false, false);
    let before = std::fs::read(state.join("state.json")).unwrap();
    let out = fbilc_env(
        &["learn", "--state", s(&state), "--trial", s(&trial)],
        &[("FBILC_FAIL_BEFORE_RENAME", "1")],
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("injected failure before renaming"),
        "{}",
        stderr(&out)
    );
    assert_eq!(
        std::fs::read(state.join("state.json")).unwrap(),
        before,
        "old state intact"
    );
    let leftovers: Vec<String> = std::fs::read_dir(&state)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("fbilc-tmp"))
        .collect();
    assert!(
        leftovers.is_empty(),
        "temporary files removed: {leftovers:?}"
    );
    let out = fbilc(&["learn", "--state", s(&state), "--trial", s(&trial)]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_ne!(std::fs::read(state.join("state.json")).unwrap(), before);
}

#[test]
fn concurrent_learns_one_wins_nothing_lost() {
    let work = tempfile::tempdir().unwrap();
    let state = work.path().join("state");
    init_state(&state);
    let trial = work.path().join("t.csv");
    write_trial(&trial, &simulate(&vec![0.0; 1000]), false, false);
    // A held lock refuses a second process; it is an OS lock, so it dies
    // with its holder (here: when `held` is dropped).
    let held = std::fs::OpenOptions::new()
        .write(true)
        .open(state.join("lock"))
        .unwrap();
    held.try_lock().unwrap();
    let before = snapshot(&state);
    let out = fbilc(&["learn", "--state", s(&state), "--trial", s(&trial)]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("is locked by another fbilc process"),
        "{}",
        stderr(&out)
    );
    assert_eq!(snapshot(&state), before);
    drop(held);
    // Two processes at once: every success is recorded, every failure is the lock.
    let spawn = || {
        Command::new(env!("CARGO_BIN_EXE_fbilc"))
            .args([
                "learn",
                "--state",
                s(&state),
                "--trial",
                s(&trial),
                "--out",
                s(&work.path().join("n.csv")),
            ])
            .output()
    };
    let (a, b) = std::thread::scope(|sc| {
        let ha = sc.spawn(spawn);
        let hb = sc.spawn(spawn);
        (ha.join().unwrap().unwrap(), hb.join().unwrap().unwrap())
    });
    let mut wins = 0;
    for o in [&a, &b] {
        if o.status.success() {
            wins += 1;
        } else {
            // Locked out, or (when they ran one after the other) refused as
            // the same trial fed twice.
            assert!(
                stderr(o).contains("is locked by another fbilc process")
                    || stderr(o).contains("was already learned from as trial 0"),
                "{}",
                stderr(o)
            );
        }
    }
    assert_eq!(wins, 1);
    let st: Value =
        serde_json::from_slice(&fbilc(&["status", "--state", s(&state), "--json"]).stdout).unwrap();
    assert_eq!(st["trials"], wins);
}

/// Each bad input is a clear error with exit code 1 that names the file, line,
/// column or key, and leaves the state folder byte for byte as it was.
#[test]
fn bad_inputs_are_clear_errors_and_leave_the_state_unchanged() {
    let work = tempfile::tempdir().unwrap();
    let state = work.path().join("state");
    init_state(&state);
    let good = work.path().join("good.csv");
    write_trial(&good, &simulate(&vec![0.0; 1000]), true, true);
    let good_text = std::fs::read_to_string(&good).unwrap();
    let lines: Vec<&str> = good_text.lines().collect();
    let with_line = |i: usize, new: &str| {
        let mut l = lines.clone();
        l[i] = new;
        l.join("\n") + "\n"
    };
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "missing column",
            good_text.replace("t,y,u_ff,y_d", "t,u_ff,y_d"),
            "line 1: missing column `y`",
        ),
        (
            "extra column",
            good_text.replace("t,y,u_ff,y_d", "t,y,u_ff,y_d,z"),
            "line 1: unknown column `z`",
        ),
        (
            "duplicate column",
            good_text.replace("t,y,u_ff,y_d", "t,y,y,y_d"),
            "line 1: column `y` appears twice",
        ),
        (
            "non-numeric",
            with_line(5, "0.04,abc,0,5"),
            "line 6, column `y`: `abc` is not a number",
        ),
        (
            "NaN",
            with_line(7, "0.06,NaN,0,0"),
            "line 8, column `y`: NaN is not finite",
        ),
        (
            "infinite",
            with_line(7, "0.06,inf,0,0"),
            "line 8, column `y`: inf is not finite",
        ),
        (
            "infinite u_ff",
            with_line(9, "0.08,1,-inf,0"),
            "line 10, column `u_ff`: -inf is not finite",
        ),
        (
            "missing cell",
            with_line(3, "0.02,1,0"),
            "line 4: 3 cells, expected 4",
        ),
        (
            "too few rows",
            lines[..1000].join("\n") + "\n",
            "999 data rows, expected N + 1 = 1001",
        ),
        (
            "too many rows",
            good_text.clone() + "10.01,0,0,0\n",
            "line 1003: more than the 1001 data rows expected",
        ),
        (
            "uneven time",
            with_line(3, &lines[3].replacen("0.02", "0.025", 1)),
            "line 4: t = 0.025",
        ),
        (
            "time offset",
            good_text.replacen("\n0,", "\n0.5,", 1),
            "line 2: t = 0.5",
        ),
        ("empty file", String::new(), "the file is empty"),
        (
            "header only",
            "t,y\n".into(),
            "no data rows after the header",
        ),
        (
            "other reference",
            with_line(500, &format!("{},{},0,99", 4.99, 1.0)),
            "line 501: y_d = 99 differs from the state's reference",
        ),
    ];
    let before = snapshot(&state);
    let mut checked = 0;
    for (what, text, needle) in &cases {
        let p = work.path().join("bad.csv");
        std::fs::write(&p, text).unwrap();
        let out = fbilc(&["learn", "--state", s(&state), "--trial", s(&p)]);
        assert_eq!(out.status.code(), Some(1), "{what}");
        let err = stderr(&out);
        assert!(err.contains(needle), "{what}: expected `{needle}` in {err}");
        assert!(err.contains("bad.csv"), "{what}: names the file: {err}");
        assert!(!err.contains("panicked"), "{what}: {err}");
        assert_eq!(snapshot(&state), before, "{what}: state unchanged");
        checked += 1;
    }
    // Files that are not there.
    let out = fbilc(&["learn", "--state", s(&state), "--trial", "no/such.csv"]);
    assert!(stderr(&out).contains("cannot read trial file no/such.csv"));
    let out = fbilc(&[
        "learn",
        "--state",
        s(&work.path().join("nostate")),
        "--trial",
        s(&good),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("state.json"), "{}", stderr(&out));
    checked += 2;
    // Broken state files, each in a copy of the state.
    let state_text = std::fs::read_to_string(state.join("state.json")).unwrap();
    let broken: Vec<(&str, String, &str)> = vec![
        (
            "truncated state",
            state_text[..state_text.len() / 2].to_string(),
            "not valid JSON (truncated or corrupted?)",
        ),
        ("empty state", String::new(), "the state file is empty"),
        (
            "format version",
            state_text.replacen("\"format_version\":2", "\"format_version\":3", 1),
            "state format version 3 is not supported",
        ),
        (
            "edited config",
            state_text.replacen("kp = 0.2", "kp = 0.3", 1),
            "the experiment does not match its checksum",
        ),
        ("not a state", "{\"hello\": 1}".into(), "not an fbilc state"),
    ];
    for (what, text, needle) in &broken {
        let copy = work.path().join(format!("copy-{}", what.replace(' ', "-")));
        std::fs::create_dir_all(&copy).unwrap();
        std::fs::write(copy.join("state.json"), text).unwrap();
        let before = snapshot(&copy);
        let out = fbilc(&["learn", "--state", s(&copy), "--trial", s(&good)]);
        assert_eq!(out.status.code(), Some(1), "{what}");
        assert!(
            stderr(&out).contains(needle),
            "{what}: expected `{needle}` in {}",
            stderr(&out)
        );
        assert_eq!(snapshot(&copy), before, "{what}");
        checked += 1;
    }
    // A config that is not the state's.
    let out = fbilc(&[
        "learn",
        "--state",
        s(&state),
        "--trial",
        s(&good),
        "--config",
        "configs/paper-table1-zoh.toml",
    ]);
    assert!(
        stderr(&out).contains("the state was written by a different config"),
        "{}",
        stderr(&out)
    );
    assert_eq!(snapshot(&state), before);
    checked += 1;
    // init refuses to overwrite, and bad experiments never touch an existing state.
    let out = fbilc(&["init", "--config", s(&paper_config()), "--state", s(&state)]);
    assert!(
        stderr(&out).contains("already holds a learner state; use --force"),
        "{}",
        stderr(&out)
    );
    checked += 1;
    let paper = std::fs::read_to_string(paper_config()).unwrap();
    let bad_configs: Vec<(&str, String, &str)> = vec![
        ("weights not PSD", paper.replace("r = 0.1", "r = -0.1"), "weight R is not positive semidefinite"),
        ("unstable loop", paper.replace("kp = 0.2", "kp = -5.0"), "unstable: largest pole |z|"),
        ("unknown key", paper.replace("[pid]\n", "[pid]\ngain = 1\n"), "unknown field `gain`"),
        ("dense too large", paper.replace("backend = \"dense\"", "backend = \"dense\"\nmemory_budget_mib = 1"), "use the Riccati backend"),
        (
            "no response to the feedforward",
            paper.replace("kind = \"builtin\"\nname = \"dc_motor_printed_5_3\"", "kind = \"discrete\"\na = [[0.5, 0.0], [0.0, 0.5]]\nb = [1.0, 0.0]\nc = [0.0, 1.0]\nts = 0.01"),
            "does not respond to the feedforward within the trial's 1000 samples",
        ),
        (
            "tiny g1",
            paper.replace("kind = \"builtin\"\nname = \"dc_motor_printed_5_3\"", "kind = \"discrete\"\na = [[0.5, 0.0], [0.1, 0.5]]\nb = [1.0, 1e-13]\nc = [0.0, 1.0]\nts = 0.01"),
            "is tiny against max |g_i|",
        ),
    ];
    for (what, text, needle) in &bad_configs {
        let p = work.path().join("bad.toml");
        std::fs::write(&p, text).unwrap();
        let out = fbilc(&["init", "--config", s(&p), "--state", s(&state), "--force"]);
        assert_eq!(out.status.code(), Some(1), "{what}");
        assert!(
            stderr(&out).contains(needle),
            "{what}: expected `{needle}` in {}",
            stderr(&out)
        );
        assert_eq!(snapshot(&state), before, "{what}");
        checked += 1;
    }
    // fit-pid from a logged CSV.
    let p = work.path().join("fit.csv");
    std::fs::write(&p, "e,u\n0,1\n1,oops\n").unwrap();
    let out = fbilc(&["fit-pid", "--trial", s(&p), "--ts", "0.01"]);
    assert!(
        stderr(&out).contains("line 3, column `u`: `oops` is not a number"),
        "{}",
        stderr(&out)
    );
    let out = fbilc(&["fit-pid", "--trial", s(&p)]);
    assert_eq!(out.status.code(), Some(1));
    checked += 2;
    assert!(checked >= 25, "{checked} cases");
}

#[test]
fn fit_pid_from_a_logged_csv() {
    let work = tempfile::tempdir().unwrap();
    let g = PidGains::new(1.5, 0.7, 0.02);
    let mut pid = Pid::new(g, 0.01).unwrap();
    let mut text = String::from("e,u\n");
    for t in 0..400 {
        let e = (t as f64 * 0.05).sin() + 0.3 * (t as f64 * 0.011).cos();
        text.push_str(&format!("{e},{}\n", pid.step(e)));
    }
    let p = work.path().join("log.csv");
    std::fs::write(&p, text).unwrap();
    let out = fbilc(&[
        "fit-pid",
        "--trial",
        s(&p),
        "--ts",
        "0.01",
        "--config",
        "configs/paper-nominal.toml",
        "--method",
        "literal",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let t = String::from_utf8_lossy(&out.stdout);
    assert!(
        t.contains("Kp = 1.500000000, Ki = 0.700000000, Kd = 0.020000000"),
        "{t}"
    );
    assert!(t.contains("largest |z|"));
}

/// A trial log with the applied input `u`.
fn trial_with_u(rec: &TrialRecord, u: &[f64]) -> String {
    let mut text = String::from("t,y,u_ff,u\n");
    for (k, uk) in u.iter().enumerate().take(rec.len()) {
        text.push_str(&format!(
            "{},{},{},{uk}\n",
            k as f64 * 0.01,
            rec.y[k],
            rec.u_ff[k],
        ));
    }
    text
}

/// With `[actuator]` and `constraints = "exact"` the rig's next feedforward
/// keeps the limits on the predicted trial, `learn` and `status` report the
/// saturated fraction of the logged input, and a log that breaks the limits
/// is refused with its line.
#[test]
fn rig_with_actuator_limits() {
    let work = tempfile::tempdir().unwrap();
    let config = work.path().join("limited.toml");
    std::fs::write(
        &config,
        format!(
            "extends = {:?}\nname = \"limited\"\npaper = false\n[actuator]\nu_min = -3.6\nu_max = 3.6\n\
             [learning]\ntrials = 3\nconstraints = \"exact\"\n",
            paper_config().display().to_string()
        ),
    )
    .unwrap();
    let state = work.path().join("state");
    let out = fbilc(&["init", "--config", s(&config), "--state", s(&state)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let limits = fbilc::plant::Actuator::new(-3.6, 3.6).unwrap();
    let y_d = reference::paper_known_task().sample(0.01).unwrap();
    let drive = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial())
        .and_then(|l| l.with_actuator(Some(limits)))
        .unwrap();
    let next = work.path().join("next.csv");
    let mut u_ff = vec![0.0; 1000];
    for k in 0..3 {
        let rec = drive.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
        // The learner's plan keeps the limits: the drive clips nothing.
        assert_eq!(rec.saturated_fraction(), 0.0, "trial {k}");
        let trial = work.path().join(format!("trial{k}.csv"));
        std::fs::write(&trial, trial_with_u(&rec, &rec.u_applied)).unwrap();
        let out = learn_into(&state, &trial, &next, k);
        assert!(
            stdout(&out).contains("the drive saturated on"),
            "{}",
            stdout(&out)
        );
        u_ff = read_feedforward(&next);
    }
    let out = fbilc(&["status", "--state", s(&state), "--json"]);
    let st: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(st["constraints"], "exact");
    let sat = st["saturated_fraction"].as_array().unwrap();
    assert_eq!(sat.len(), 3);
    assert_eq!(
        sat[0].as_f64(),
        Some(0.0),
        "trial 0 stays inside the limits"
    );
    assert!(sat[2].as_f64().unwrap() > 0.0, "learning rides the limit");
    // A log whose input passes u_max: the drive and the config disagree.
    let rec = drive.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
    let mut u = rec.u_applied.clone();
    u[500] = 4.0;
    let bad = work.path().join("bad.csv");
    std::fs::write(&bad, trial_with_u(&rec, &u)).unwrap();
    let before = snapshot(&state);
    let out = fbilc(&["learn", "--state", s(&state), "--trial", s(&bad)]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains(
            "bad.csv: line 502: the logged input u = 4 is above u_max = 3.6 by 4.000e-1, more than [actuator] tolerance = 7.200e-3: the drive and the config disagree about the limits"
        ),
        "{}",
        stderr(&out)
    );
    assert_eq!(snapshot(&state), before, "a refused trial changes nothing");
}

/// Without `[actuator]` a logged `u` still shows where the drive applied
/// something else than `u_ff + C e`.
#[test]
fn logged_input_without_limits_shows_clipping() {
    let work = tempfile::tempdir().unwrap();
    let state = work.path().join("state");
    init_state(&state);
    let rec = simulate(&vec![0.0; 1000]);
    let mut u = rec.u.clone();
    for v in u.iter_mut().take(100) {
        *v = v.min(0.5);
    }
    let clipped = rec.u[..100].iter().filter(|&&v| v > 0.5).count();
    let trial = work.path().join("t.csv");
    std::fs::write(&trial, trial_with_u(&rec, &u)).unwrap();
    let out = fbilc(&["learn", "--state", s(&state), "--trial", s(&trial)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = fbilc(&["status", "--state", s(&state), "--json"]);
    let st: Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = st["saturated_fraction"][0].as_f64().unwrap();
    assert!(clipped > 0);
    assert_eq!(f, clipped as f64 / 1000.0);
}

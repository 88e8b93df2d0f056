//! End-to-end tests of the `fbilc` binary.

mod common;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fbilc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fbilc"))
        .args(args)
        .current_dir(repo_root())
        .output()
        .expect("the binary runs")
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Every entry of `dir` is a regular file named in `planned`.
fn assert_only_planned(dir: &Path, planned: &[String]) {
    for e in std::fs::read_dir(dir).unwrap() {
        let e = e.unwrap();
        let name = e.file_name().to_string_lossy().into_owned();
        assert!(
            planned.contains(&name),
            "{name} was written but not planned"
        );
        assert!(
            e.file_type().unwrap().is_file(),
            "{name} is not a regular file"
        );
    }
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn reproduce_writes_every_artifact_with_the_measured_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let out = fbilc(&["reproduce", "--out", dir.path().to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    for f in [
        "fig4.csv",
        "fig4.svg",
        "fig5.csv",
        "fig5.svg",
        "fig6.svg",
        "fig6_known.csv",
        "fig6_varying_yr1.csv",
        "fig6_varying_yr2.csv",
        "fig7.svg",
        "fig7_rmse.csv",
        "fig7_outputs.csv",
        "fig8.svg",
        "fig8.csv",
        "fig8_rmse.csv",
        "fig9.svg",
        "fig9.csv",
        "poles.svg",
        "bode.svg",
        "nyquist.svg",
        "nyquist.csv",
        "errors.svg",
        "errors.csv",
        "fig10.svg",
        "fig10.csv",
        "fig11.svg",
        "inputs.svg",
        "inputs.csv",
        "poles.csv",
        "bode.csv",
        "summary.json",
        "report.html",
    ] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
    // Every file written is one the run planned and checked before any work.
    let loaded = fbilc_cli::config::paper_reproduction().unwrap();
    assert_only_planned(dir.path(), &fbilc_cli::run::planned_outputs(&loaded));
    // Issue 14: the y-axis of every task figure covers its reference (0 to
    // 60 on y_r2), whatever a diverged controller does: the tick labels of
    // fig11 and fig6 span it.
    for (f, lo, hi) in [("fig11.svg", 0.0, 60.0), ("fig6.svg", 0.0, 60.0)] {
        let svg = std::fs::read_to_string(dir.path().join(f)).unwrap();
        let ticks: Vec<f64> = svg
            .split("</text>")
            .filter_map(|t| t.rsplit('>').next()?.trim().parse().ok())
            .collect();
        let (min, max) = ticks
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
        assert!(min <= lo && max >= hi, "{f}: ticks {min}..{max}");
    }
    // Every figure read back from its SVG: ranges cover every series that
    // did not diverge, no two series look alike.
    assert_eq!(common::svg::check_dir(dir.path()), 12);
    let s = read_json(&dir.path().join("summary.json"));
    let rmse = s["nominal"]["rmse"].as_array().unwrap();
    assert_eq!(rmse.len(), 21, "trials 0..=20");
    let last = rmse[20].as_f64().unwrap();
    // Independent numpy implementation (tools/reference_values.py): 0.01261752704550979.
    assert!((last - 0.012617527).abs() < 1e-8, "{last}");
    assert!((s["nominal"]["beta"].as_f64().unwrap() - 0.9079493161840612).abs() < 1e-9);
    assert!(
        (s["nominal"]["initial_max_pole_radius"].as_f64().unwrap() - 0.998580482681783).abs()
            < 1e-9
    );
    let lit = &s["learned_pid"]["literal"];
    assert_eq!(lit["stable"], Value::Bool(false));
    assert!((lit["kp"].as_f64().unwrap() - 105.71289633279547).abs() < 1e-3);
    for task in ["known", "varying_yr1", "varying_yr2"] {
        let t = &s["tasks"][task];
        assert_eq!(t["initial_pid"]["diverged"], Value::Bool(false), "{task}");
        assert!(t["initial_pid"]["rmse"].as_f64().unwrap() > 0.0);
        assert_eq!(
            t["learned_literal"]["diverged"],
            Value::Bool(true),
            "{task}"
        );
        assert_eq!(t["learned_literal"]["rmse"], Value::Null);
    }
    let report = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(report.contains("Paper vs this run"));
    // The summary card and the contents come first, the sections follow
    // the paper's order, and nothing needs a script.
    let at = |s: &str| report.find(s).unwrap_or_else(|| panic!("{s} missing"));
    assert!(at("id=\"summary\"") < at("<nav>"));
    assert!(at("<nav>") < at("id=\"settings\""));
    assert!(at("id=\"fig5\"") < at("id=\"fig6\""));
    assert!(at("id=\"fig6\"") < at("id=\"fig7\""));
    assert!(at("id=\"fig9\"") < at("id=\"fig10\""));
    assert!(!report.contains("<script"));
    assert!(report.contains("@page{size:A4"));
    assert_eq!(
        report.matches("<svg").count(),
        14,
        "figures 4-11, inputs, errors, poles, Bode, Nyquist and saturation"
    );
    // No [actuator]: nothing clipped, no limits reported.
    assert_eq!(s["actuator"], Value::Null);
    assert_eq!(s["nominal"]["constraints"], "none");
    assert!(s["nominal"]["saturated_fraction"]
        .as_array()
        .unwrap()
        .iter()
        .all(|v| v.as_f64() == Some(0.0)));
    assert!(s["nominal"].get("qp").is_none());
    // Saturation at 70 % of the peak input: the clipped learners ask the
    // drive for ever more, the constrained one keeps the limit and tracks
    // better than any of them.
    let sat = &s["saturation_study"];
    let u_max = sat["u_max"].as_f64().unwrap();
    assert!((u_max - 0.7 * sat["peak_input"].as_f64().unwrap()).abs() < 1e-12);
    let case = |k: &str| &sat["cases"][k];
    let final_rmse = |k: &str| case(k)["final_rmse"].as_f64().unwrap();
    let largest = |k: &str| {
        case(k)["max_abs_u"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .fold(0.0, f64::max)
    };
    assert!(largest("constrained") <= u_max * (1.0 + 1e-9));
    for k in [
        "clipped_none",
        "clipped_clamping",
        "clipped_back_calculation",
    ] {
        assert!(largest(k) > 2.0 * u_max, "{k}");
        assert!(final_rmse("constrained") < final_rmse(k), "{k}");
    }
    assert!(final_rmse("unlimited") < final_rmse("constrained"));
    assert!(report.contains("id=\"saturation\""));
    // Section 5.3: every method's course, ZN not defined on (5.3) (critical pole at z = -1).
    let cmp = &s["comparison"];
    for m in ["proposed", "pid_type_ilc", "ift", "dl_ift"] {
        assert!(cmp[m]["rmse"].as_array().unwrap().len() > 1, "{m}");
    }
    assert_eq!(cmp["ift"]["experiments"][1], 4);
    assert_eq!(cmp["dl_ift"]["experiments"][1], 6);
    assert!(cmp["zn"]["error"]
        .as_str()
        .unwrap()
        .contains("critical pole sits at z = -1"));
    assert!(cmp["zn_dc_motor_table1_zoh"]["ku"].as_f64().unwrap() > 0.0);
    let final_proposed = cmp["proposed"]["rmse"][20].as_f64().unwrap();
    for m in ["pid_type_ilc", "dl_ift"] {
        let r = cmp[m]["rmse"].as_array().unwrap();
        assert!(final_proposed < r[r.len() - 1].as_f64().unwrap(), "{m}");
    }
    assert!(s["tasks"]["varying_yr2"]["dl_ift_pid"]["rmse"]
        .as_f64()
        .is_some());
    // The stability-constrained fit: stable with the stated radius, better
    // than the initial PID on every task, and the model-based reference is at
    // least as good on the known task as every learned PID.
    let c = &s["learned_pid"]["constrained"];
    assert_eq!(c["stable"], Value::Bool(true));
    assert!(c["max_pole_radius"].as_f64().unwrap() <= 0.995);
    let ctrl = &s["controllers"]["learned_constrained"];
    assert!(
        (ctrl["max_pole_radius"].as_f64().unwrap() - c["max_pole_radius"].as_f64().unwrap()).abs()
            < 1e-12
    );
    let margins = &s["learned_pid"]["constrained_variants"]["rho0.995_gm2_pm30"];
    assert!(margins["phase_margin_deg"].as_f64().unwrap() >= 30.0 - 1e-9);
    let gm = margins["gain_margin"].as_f64().unwrap();
    assert!(gm.ln().abs() >= 2f64.ln() - 1e-12, "{gm}");
    for task in ["known", "varying_yr1", "varying_yr2"] {
        let t = &s["tasks"][task];
        let init = t["initial_pid"]["rmse"].as_f64().unwrap();
        let learned = t["learned_constrained"]["rmse"].as_f64().unwrap();
        assert!(learned < init, "{task}: {learned} vs {init}");
    }
    let best = s["learned_pid"]["model_based_reference"]["objective"]
        .as_f64()
        .unwrap();
    for (name, o) in s["tasks"]["known"].as_object().unwrap() {
        // Every PID alone (the 2-DOF controllers carry a feedforward).
        if name.ends_with("_2dof") {
            continue;
        }
        if let Some(r) = o["rmse"].as_f64() {
            assert!(best <= r + 1e-12, "{name}: {r} < model-based {best}");
        }
    }
    // Issue 12: the learned 2-DOF controller (recommended PID + F) transfers.
    let ff = &s["learned_feedforward"];
    assert!(ff["max_pole_radius"].as_f64().unwrap() <= 0.995);
    assert!(ff["candidates"].as_array().unwrap().len() > 10);
    let two = &s["learned_2dof"];
    for g in ["kp", "ki", "kd"] {
        assert_eq!(two["pid"][g], s["recommended_pid"][g]);
    }
    assert_eq!(two["feedforward"]["coefficients"], ff["coefficients"]);
    for task in ["varying_yr1", "varying_yr2"] {
        let t = &s["tasks"][task];
        let new = t["learned_2dof"]["rmse_new"].as_f64().unwrap();
        assert!(new <= 0.01, "{task}: {new}");
        let relearned = &t["relearned_ilc"];
        assert_eq!(relearned["diverged"], Value::Bool(false));
        assert!(relearned["rmse_new"].as_f64().unwrap() > 0.0);
        assert!(
            t["dl_ift_2dof"]["rmse"].is_f64() || t["dl_ift_2dof"]["diverged"] == Value::Bool(true)
        );
    }
    assert!(s["tasks"]["known"].get("relearned_ilc").is_none());
    // Section 5.2's robustness studies, from the shipped configs.
    let noise = &s["noise"];
    assert_eq!(noise["runs"], 100);
    assert_eq!(noise["rmse"].as_array().unwrap().len(), 21);
    let final_noisy = noise["rmse"][20].as_f64().unwrap();
    assert!(
        final_noisy > 0.19 && final_noisy < 0.22,
        "the noise itself dominates: {final_noisy}"
    );
    assert!(noise["rmse_true"][20].as_f64().unwrap() < 0.1);
    let step = &s["step_disturbance"];
    assert_eq!(step["trial"], 10);
    let rmse10 = step["rmse_trials"]["10"].as_f64().unwrap();
    assert!(rmse10 > 10.0 * step["rmse"][9].as_f64().unwrap());
    assert!(step["rmse_trials"]["12"].as_f64().unwrap() < 0.1 * rmse10);
    let unc = &s["uncertainty"];
    for r in ["0.01", "0.1", "1"] {
        assert_eq!(unc["holds_4_26"][r], Value::Bool(true), "R = {r}");
        assert_eq!(unc["rmse_by_r"][r].as_array().unwrap().len(), 21);
    }
    assert!(unc["condition_4_28"].as_f64().unwrap() < 1.0);
    let fig8 = std::fs::read_to_string(dir.path().join("fig8.csv")).unwrap();
    assert!(fig8.starts_with("t,y_d,y_trial10,y_trial11,y_trial12\n"));
    assert!(!report.contains("NaN"));
    let fig6 = std::fs::read_to_string(dir.path().join("fig6_varying_yr2.csv")).unwrap();
    assert!(fig6.starts_with("t,y_d,y_initial_pid,y_learned_literal,y_learned_constrained,"));
    assert_eq!(fig6.lines().count(), 2002);
    assert!(!fig6.contains("NaN") && !fig6.contains("inf"));
}

#[test]
fn shortened_reproduce_runs_the_requested_trials() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let out = fbilc(&["reproduce", "--trials", "12", "--runs", "2", "--out", d]);
    assert!(out.status.success(), "{}", stderr(&out));
    let s = read_json(&dir.path().join("summary.json"));
    assert_eq!(s["nominal"]["rmse"].as_array().unwrap().len(), 13);
    assert_eq!(s["noise"]["runs"], 2);
    assert_eq!(s["uncertainty"]["runs"], 2);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("trial   3: RMSE = 1.989926e-2"), "{stdout}");
    // The paper's loop is linear and its updates unconstrained: the claim.
    assert!(
        stdout.contains("convergence factor beta (4.27) = 0.907949 < 1: Theorem 4.1 guarantees monotone convergence"),
        "{stdout}"
    );
    // Behind a limited drive with limit-keeping updates, the number without it.
    let lim = fbilc(&[
        "run",
        repo_root()
            .join("configs/examples/limited-drive.toml")
            .to_str()
            .unwrap(),
        "--out",
        dir.path().join("lim").to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&lim.stdout);
    assert!(
        text.contains("convergence factor beta (4.27) = 0.990198 for the unconstrained update; the updates kept the drive's limits (a QP), which Theorem 4.1 does not cover"),
        "{text}"
    );
    // The step study needs its trial (10) and two more inside the run.
    let out = fbilc(&["reproduce", "--trials", "3", "--out", d]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("step_disturbance.trial: the run has trials 0..=3, got 10"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn run_equals_reproduce_for_the_shipped_paper_config() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let out = fbilc(&[
        "reproduce",
        "--trials",
        "12",
        "--runs",
        "1",
        "--out",
        a.path().to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = fbilc(&[
        "run",
        "configs/paper-nominal.toml",
        "--trials",
        "12",
        "--out",
        b.path().to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let (ra, rb) = (
        read_json(&a.path().join("summary.json")),
        read_json(&b.path().join("summary.json")),
    );
    for key in ["settings", "nominal", "learned_pid"] {
        assert_eq!(ra[key], rb[key], "{key}");
    }
    // reproduce adds the Section 5.3 controllers; the others are the same.
    for (task, per) in rb["tasks"].as_object().unwrap() {
        for (name, outcome) in per.as_object().unwrap() {
            assert_eq!(&ra["tasks"][task][name], outcome, "{task}/{name}");
        }
    }
    assert!(
        rb.get("noise").is_none(),
        "the nominal config has no studies"
    );
}

#[test]
fn table1_zoh_config_runs_and_reports_its_own_model() {
    let dir = tempfile::tempdir().unwrap();
    let out = fbilc(&[
        "run",
        "configs/paper-table1-zoh.toml",
        "--trials",
        "2",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let s = read_json(&dir.path().join("summary.json"));
    // g_1 = C B_d = B_d[2] of the ZOH model (python-control c2d): 4.004897918684500e-08.
    assert!((s["nominal"]["g1"].as_f64().unwrap() / 4.0048979186845e-8 - 1.0).abs() < 1e-10);
}

#[test]
fn analyze_json_has_the_documented_keys() {
    let out = fbilc(&["analyze", "configs/paper-nominal.toml", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "ad",
        "bd",
        "cd",
        "ts",
        "poles",
        "max_pole_radius",
        "g1",
        "cond_gd",
        "beta",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["poles"].as_array().unwrap().len(), 5);
    assert!((v["cond_gd"].as_f64().unwrap() - 528.6494226224903).abs() < 1e-5);
    assert_eq!(v["ad"][1][0].as_f64(), Some(0.4526));
}

fn write_config(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("exp.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn paper_config() -> String {
    std::fs::read_to_string(repo_root().join("configs/paper-nominal.toml")).unwrap()
}

/// Each bad experiment file fails with exit code 1 and a message naming the problem.
#[test]
fn bad_experiment_files_are_clear_errors() {
    let cases: Vec<(String, &str)> = vec![
        (
            paper_config().replace("[pid]\n", "[pid]\nkq = 1.0\n"),
            "unknown field `kq`",
        ),
        (
            paper_config().replace("trials = 20", "trials = 20\nspeed = 1"),
            "unknown field `speed`",
        ),
        (
            paper_config().replace("kp = 0.2", "kp = -5.0"),
            "unstable: largest pole |z|",
        ),
        (
            paper_config().replace("r = 0.1", "r = -0.1"),
            "weight R is not positive semidefinite",
        ),
        (
            paper_config().replace("r = 0.1", "r = \"big\""),
            "weights.r: expected a number",
        ),
        (
            paper_config().replace(
                "duration = 10.0\nsegments = [{ start = 0.0, shape = { kind = \"parabola\"",
                "duration = 10.005\nsegments = [{ start = 0.0, shape = { kind = \"parabola\"",
            ),
            "is not a whole number",
        ),
        (
            paper_config().replace("name = \"dc_motor_printed_5_3\"", "name = \"nope\""),
            "unknown built-in model `nope`",
        ),
        (
            paper_config().replace("u0 = 0.0", "u0 = [1.0, 2.0]"),
            "learning.u0: initial feedforward u_0: expected 1000 entries, found 2",
        ),
        (
            paper_config().replace("kind = \"abs_sine\"", "kind = \"square\""),
            "unknown variant `square`",
        ),
        ("this is not toml".into(), "invalid experiment file"),
        (
            format!("{}\n[comparison]\nift = {{ iterations = 2, gamma = -1.0 }}\ndl_ift = {{ iterations = 2, gamma = 1.0 }}\npid_ilc = {{ q = 0.1, r = 1.0 }}\n", paper_config()),
            "comparison.ift.gamma: must be finite and > 0, got -1",
        ),
        (paper_config().replace("rho_max = 0.995\ncompare", "rho_max = 1.5\ncompare"), "fit.rho_max: must lie in (0, 1), got 1.5"),
        (paper_config().replace("method = \"constrained\"", "method = \"literal\""), "fit.rho_max is only used with method = \"constrained\""),
        (paper_config().replace("{ rho_max = 0.98 }", "{ rho_max = 0.98, gain_margin_min = 0.5 }"), "fit.compare[1].gain_margin_min: must be finite and > 1, got 0.5"),
        (format!("{}\n[noise]\nstd = -0.2\nseed = 1\n", paper_config()), "noise.std: must be finite and >= 0, got -0.2"),
        (
            format!("{}\n[uncertainty]\nlambda_norm = 1.5\nw_norm = 0.5\nstructure = \"causal\"\nseed = 1\nr_values = [0.1]\n", paper_config()),
            "uncertainty.lambda_norm: must lie in [0, 1]",
        ),
        (
            format!("{}\n[uncertainty]\nlambda_norm = 0.5\nw_norm = 0.5\nstructure = \"round\"\nseed = 1\nr_values = [0.1]\n", paper_config()),
            "unknown variant `round`",
        ),
        (
            format!("{}\n[step_disturbance]\ntrial = 10\nstart_time = 12.0\namplitude = 1.0\nlocation = \"output\"\n", paper_config()),
            "step_disturbance.start_time: must lie inside the trial [0, 10] s, got 12",
        ),
        (
            format!("{}\n[step_disturbance]\ntrial = 30\nstart_time = 3.0\namplitude = 1.0\nlocation = \"output\"\n", paper_config()),
            "step_disturbance.trial: the run has trials 0..=20, got 30",
        ),
        (format!("{}\n[feedforward]\nrho_max = 1.0\n", paper_config()), "feedforward.rho_max: must be in (0, 1) (the feedforward F must be stable), got 1"),
        (format!("{}\n[feedforward]\nzeta_min = 1.5\n", paper_config()), "feedforward.zeta_min: must be in [0, 1] (the least damping ratio of a pole of F), got 1.5"),
        (paper_config().replace("method = \"constrained\"\nrho_max = 0.995", "method = \"literal\"\nnonnegative_gains = true"), "fit.nonnegative_gains is only used with method = \"constrained\""),
        (format!("{}\n[feedforward]\nstructure = \"iir\"\npreview = 1\n", paper_config()), "feedforward.poles is required with this structure"),
        (format!("{}\n[feedforward]\nstructure = \"fir\"\npreview = 1\norder = 2\n", paper_config()), "feedforward.order does not apply to structure = \"fir\""),
        (format!("{}\n[feedforward]\nstructure = \"derivatives\"\norder = 7\npreview = 1\n", paper_config()), "feedforward.order: must be 1 (velocity) to 4 (snap) for the derivative basis, got 7"),
        (format!("{}\n[feedforward]\nenabled = false\ndata = \"measured\"\n", paper_config()), "feedforward.data is set but feedforward.enabled = false"),
        (format!("{}\n[feedforward]\ndata = \"guess\"\n", paper_config()), "unknown variant `guess`"),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (text, needle) in cases {
        let p = write_config(dir.path(), &text);
        let out = fbilc(&[
            "run",
            p.to_str().unwrap(),
            "--out",
            dir.path().join("o").to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(1), "{needle}: {}", stderr(&out));
        let err = stderr(&out);
        assert!(err.contains(needle), "expected `{needle}` in: {err}");
        assert!(err.contains("exp.toml"), "the file is named: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn missing_file_is_a_clear_error() {
    let out = fbilc(&["analyze", "no/such/file.toml"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("cannot read experiment file no/such/file.toml"));
}

/// Each shipped study config (paper-nominal.toml plus one section, by
/// `extends`) run on its own gives the numbers `reproduce` gives for it.
#[test]
fn shipped_study_configs_run_as_reproduce_does() {
    let all = tempfile::tempdir().unwrap();
    let out = fbilc(&[
        "reproduce",
        "--runs",
        "2",
        "--out",
        all.path().to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let r = read_json(&all.path().join("summary.json"));
    for (cfg, key) in [
        ("configs/paper-step.toml", "step_disturbance"),
        ("configs/paper-noise.toml", "noise"),
        ("configs/paper-uncertainty.toml", "uncertainty"),
        ("configs/paper-comparison.toml", "comparison"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let out = fbilc(&[
            "run",
            cfg,
            "--runs",
            "2",
            "--out",
            dir.path().to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{cfg}: {}", stderr(&out));
        let s = read_json(&dir.path().join("summary.json"));
        assert!(s.get(key).is_some(), "{cfg} has {key}");
        assert_eq!(s[key], r[key], "{cfg}: {key} as in reproduce");
        assert_eq!(s["nominal"], r["nominal"], "{cfg}: nominal as in reproduce");
        assert_eq!(s["learned_pid"], r["learned_pid"], "{cfg}");
    }
}

#[test]
fn input_step_is_rejected_by_the_feedback_and_learned_away() {
    let text = std::fs::read_to_string(repo_root().join("configs/paper-step.toml"))
        .unwrap()
        .replace("location = \"output\"", "location = \"input\"");
    let dir = tempfile::tempdir().unwrap();
    let p = write_config(dir.path(), &text);
    let out = fbilc(&[
        "run",
        p.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let s = read_json(&dir.path().join("summary.json"));
    let step = &s["step_disturbance"];
    assert_eq!(step["location"], "input");
    let r = |k: &str| step["rmse_trials"][k].as_f64().unwrap();
    assert!(r("10") > step["rmse"][9].as_f64().unwrap());
    assert!(r("12") < r("10"));
}

#[test]
fn bench_compare_reports_matching_backends() {
    let out = fbilc(&[
        "bench",
        "--compare",
        "--n",
        "300",
        "--trials",
        "2",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["max_rel_diff"].as_f64().unwrap() < 1e-9, "{v}");
    for b in ["dense", "riccati"] {
        for key in ["backend", "n", "setup_s", "update_s", "total_s"] {
            assert!(v[b].get(key).is_some(), "{b}.{key}");
        }
    }
    let out = fbilc(&["bench", "--backend", "riccati", "--n", "500", "--json"]);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["backend"], "riccati");
    assert_eq!(v["n"], 500);
}

#[test]
fn dense_backend_over_budget_names_the_riccati_backend() {
    let text = paper_config().replace(
        "backend = \"dense\"",
        "backend = \"dense\"\nmemory_budget_mib = 1",
    );
    let dir = tempfile::tempdir().unwrap();
    let p = write_config(dir.path(), &text);
    let out = fbilc(&[
        "run",
        p.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(
        err.contains("the dense NOILC backend needs about 32224224 bytes for N = 1000"),
        "{err}"
    );
    assert!(err.contains("use the Riccati backend"), "{err}");
}

#[test]
fn riccati_backend_reproduces_the_dense_run() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let ric = paper_config().replace("backend = \"dense\"", "backend = \"riccati\"");
    let p = write_config(b.path(), &ric);
    assert!(fbilc(&[
        "run",
        "configs/paper-nominal.toml",
        "--trials",
        "5",
        "--out",
        a.path().to_str().unwrap()
    ])
    .status
    .success());
    let out = fbilc(&[
        "run",
        p.to_str().unwrap(),
        "--trials",
        "5",
        "--out",
        b.path().to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let (sa, sb) = (
        read_json(&a.path().join("summary.json")),
        read_json(&b.path().join("summary.json")),
    );
    assert_eq!(sb["nominal"]["backend"], "riccati");
    // beta and cond(G_d) are counted on either backend (issue 15): the same.
    for key in ["beta", "cond_gd"] {
        let (x, y) = (
            sa["nominal"][key].as_f64().unwrap(),
            sb["nominal"][key].as_f64().unwrap(),
        );
        assert_eq!(x, y, "{key}");
    }
    for k in 0..6 {
        let (x, y) = (
            sa["nominal"]["rmse"][k].as_f64().unwrap(),
            sb["nominal"]["rmse"][k].as_f64().unwrap(),
        );
        assert!((x - y).abs() <= 1e-9 * x, "trial {k}: {x} vs {y}");
    }
}

/// N = 10^6 end to end (learning, fits, the task): anything N x N would need 8 TB.
#[test]
fn long_trial_runs_in_linear_memory() {
    let dir = tempfile::tempdir().unwrap();
    let out = fbilc(&[
        "run",
        "configs/long-trial.toml",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let s = read_json(&dir.path().join("summary.json"));
    assert_eq!(s["settings"]["n"], 1_000_000);
    // beta and cond(G_d) at N = 10^6 by counting (issue 15).
    let beta = s["nominal"]["beta"].as_f64().unwrap();
    assert!(beta > 0.0 && beta < 1.0, "{beta}");
    assert!(s["nominal"]["cond_gd"].as_f64().unwrap() >= 1.0);
    let rmse = s["nominal"]["rmse"].as_array().unwrap();
    assert_eq!(rmse.len(), 21);
    assert!(rmse[20].as_f64().unwrap() < 0.01 * rmse[0].as_f64().unwrap());
    let c = &s["learned_pid"]["constrained"];
    assert_eq!(c["stable"], Value::Bool(true), "{c}");
    assert!(c["phase_margin_deg"].as_f64().unwrap() >= 30.0 - 1e-9);
    let known = &s["tasks"]["known"];
    assert!(
        known["learned_constrained"]["rmse"].as_f64().unwrap()
            < known["initial_pid"]["rmse"].as_f64().unwrap()
    );
}

/// The figure checker itself: it sees a clipped line and two legend
/// entries that look alike, and passes a correct figure.
#[test]
fn the_figure_checker_sees_clipping_and_look_alikes() {
    use fbilc_cli::plot::{render, Panel, Series, BLUE, RED};
    let panel = |y_range| Panel {
        title: "t".into(),
        x_label: "x".into(),
        y_label: "y".into(),
        series: vec![
            Series::line("a", vec![(0.0, 0.0), (1.0, 5.0), (2.0, 1.0)], BLUE),
            Series::line("b", vec![(0.0, 1.0), (2.0, 2.0)], RED).dashed(),
        ],
        y_range,
        ..Default::default()
    };
    let good = render(&[panel(None)], 1, (600, 400)).unwrap();
    assert_eq!(common::svg::check("good", &good), Vec::<String>::new());
    let clipped = render(&[panel(Some((0.0, 2.0)))], 1, (600, 400)).unwrap();
    let p = common::svg::check("clipped", &clipped);
    assert_eq!(p.len(), 1, "{p:?}");
    assert!(
        p[0].starts_with("clipped panel 0: a #0072B2 line reaches the frame's edge"),
        "{p:?}"
    );
    // Recolour b's dashes blue: the legend now has two blue dashed... no:
    // one blue solid and one blue dashed (distinct); make b solid blue too.
    let alike = good.replace("#D55E00", "#0072B2");
    let legend = common::svg::parse(&alike).legend(0);
    assert_eq!(legend.len(), 2, "{legend:?}");
    let solid_b = render(
        &[Panel {
            series: vec![
                Series::line("a", vec![(0.0, 0.0), (2.0, 1.0)], BLUE),
                Series::line("b", vec![(0.0, 1.0), (2.0, 2.0)], RED),
            ],
            ..panel(None)
        }],
        1,
        (600, 400),
    )
    .unwrap()
    .replace("#D55E00", "#0072B2");
    let p = common::svg::check("alike", &solid_b);
    assert_eq!(
        p,
        vec!["alike panel 0: `a` and `b` look alike (#0072B2 Solid)".to_string()]
    );
}

/// `fbilc bench`: --n or --suite, and a --peer file that is not the numpy
/// script's JSON is refused before anything is measured.
#[test]
fn bench_arguments_are_checked() {
    let o = fbilc(&["bench"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--n"), "{}", stderr(&o));
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("peer.json");
    std::fs::write(&bad, "{\"n\": 1000}").unwrap();
    let o = fbilc(&["bench", "--suite", "--peer", bad.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("measured at n = 1000, the suite compares at 4000"),
        "{}",
        stderr(&o)
    );
    let o = fbilc(&["bench", "--suite", "--peer", "/nonexistent/peer.json"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("--peer /nonexistent/peer.json"),
        "{}",
        stderr(&o)
    );
}

/// A per-sample R: beta = ||M^-1 R||_2 comes from the dense SVD (dense
/// backend) or is null with why (Riccati); rho(M^-1 R), the M-norm
/// contraction factor, is counted on both and never exceeds the 2-norm.
#[test]
fn a_time_varying_r_gets_its_contraction_factor_counted() {
    let r: Vec<String> = (0..1000)
        .map(|t| if t < 500 { "0.1".into() } else { "0.3".into() })
        .collect();
    let text = paper_config().replace("r = 0.1", &format!("r = [{}]", r.join(", ")));
    let mut nominal = Vec::new();
    for backend in ["dense", "riccati"] {
        let dir = tempfile::tempdir().unwrap();
        let cfg = text.replace("backend = \"dense\"", &format!("backend = \"{backend}\""));
        let p = write_config(dir.path(), &cfg);
        let out = fbilc(&[
            "run",
            p.to_str().unwrap(),
            "--trials",
            "2",
            "--out",
            dir.path().join("out").to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{backend}: {}", stderr(&out));
        let s = read_json(&dir.path().join("out/summary.json"));
        nominal.push(s["nominal"].clone());
    }
    let (d, r) = (&nominal[0], &nominal[1]);
    let (bm_d, bm_r) = (d["beta_m"].as_f64().unwrap(), r["beta_m"].as_f64().unwrap());
    assert!((bm_d - bm_r).abs() <= 1e-12 * bm_d, "{bm_d} vs {bm_r}");
    assert!(bm_d > 0.9 && bm_d < 1.0, "{bm_d}");
    let beta_dense = d["beta"].as_f64().unwrap();
    assert!(
        beta_dense >= bm_d * (1.0 - 1e-9),
        "||M^-1 R|| {beta_dense} < rho {bm_d}"
    );
    assert_eq!(r["beta"], Value::Null);
    let notes = r["spectral_notes"].to_string();
    assert!(notes.contains("R is not a scalar"), "{notes}");
}

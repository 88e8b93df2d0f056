//! `fbilc run` on experiments with several axes (issue 28, docs/mimo.md):
//! the outputs per channel, the two backends equal through the file, the
//! reference file with a column per output, the transfer-function matrix
//! equal to the state space it came from, and the refusals by key.

mod common;

use common::*;
use serde_json::Value;
use std::path::Path;

/// Two carts on a spring, N = 200 at Ts = 0.02, a reference per output.
fn carts(extra: &str, learning: &str) -> String {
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
[pid]
kp = [20.0, 10.0]
ki = [5.0, 2.0]
kd = [4.0, 2.0]
[weights]
q = [1.0, 2.0]
r = 1e-3
{extra}
[learning]
{learning}
"#
    )
}

const REFERENCE: &str = r#"
[reference]
duration = 4.0
x1 = { segments = [{ start = 0.0, shape = { kind = "abs_sine", amplitude = 0.3, omega = 0.8 } }] }
x2 = { segments = [{ start = 0.0, shape = { kind = "parabola", amplitude = 0.2, period = 4.0 } }] }
"#;

fn run_text(dir: &Path, name: &str, text: &str) -> (std::process::Output, std::path::PathBuf) {
    let cfg = dir.join(format!("{name}.toml"));
    std::fs::write(&cfg, text).unwrap();
    let out = dir.join(format!("{name}-out"));
    (fbilc(&["run", s(&cfg), "--out", s(&out)]), out)
}

fn summary(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn a_mimo_run_writes_every_channel_and_both_backends_agree() {
    let work = tempfile::tempdir().unwrap();
    let mut by_backend = Vec::new();
    for backend in ["dense", "riccati"] {
        let text = carts(REFERENCE, &format!("trials = 4\nbackend = \"{backend}\""));
        let (o, out) = run_text(work.path(), backend, &text);
        assert!(o.status.success(), "{backend}: {}", stderr(&o));
        let sm = summary(&out);
        assert_eq!(sm["kind"], "mimo");
        assert_eq!(sm["nominal"]["backend"], backend);
        let rmse = floats(&sm["nominal"]["rmse"]);
        let x1 = floats(&sm["nominal"]["rmse_by_output"]["x1"]);
        let x2 = floats(&sm["nominal"]["rmse_by_output"]["x2"]);
        assert_eq!((rmse.len(), x1.len(), x2.len()), (5, 5, 5));
        // The RMSE over all outputs is the root mean of the per-output ones.
        for k in 0..5 {
            let want = ((x1[k] * x1[k] + x2[k] * x2[k]) / 2.0).sqrt();
            assert!((rmse[k] - want).abs() <= 1e-12 * want, "{k}");
        }
        // NOILC on the model itself: the error decreases every trial.
        assert!(rmse.windows(2).all(|w| w[1] < w[0]), "{rmse:?}");
        // The learned feedforward from every output to each input, and the
        // 2-DOF controller on the known task beside the initial PIDs alone.
        assert_eq!(
            sm["learned_feedforward"]["taps"]["f1"]
                .as_array()
                .unwrap()
                .len(),
            2 * 6
        );
        let known = &sm["tasks"]["reference"];
        let pid_alone = known["initial"]["rmse"].as_f64().unwrap();
        assert!((pid_alone - rmse[0]).abs() <= 1e-12 * pid_alone);
        assert!(known["two_dof_initial"]["rmse"].as_f64().unwrap() < pid_alone);
        let margins = &sm["initial_loop"]["margins"];
        assert!(margins["f1"]["disk_margin"].as_f64().unwrap() > 0.0);
        assert!(margins["f2"]["phase_margin_deg"].as_f64().is_some());
        let signals = std::fs::read_to_string(out.join("signals.csv")).unwrap();
        let header = signals.lines().find(|l| !l.starts_with('#')).unwrap();
        assert_eq!(
            header,
            "trial,t,y_d_x1,y_x1,e_x1,y_d_x2,y_x2,e_x2,u_ff_f1,u_fb_f1,u_f1,u_ff_f2,u_fb_f2,u_f2"
        );
        // Trial 0 and trial 4, t = 0..200 each.
        assert_eq!(
            signals.lines().filter(|l| !l.starts_with('#')).count(),
            1 + 2 * 201
        );
        let ff = std::fs::read_to_string(out.join("feedforward.csv")).unwrap();
        assert_eq!(ff.lines().nth(1), Some("t,u_ff_f1,u_ff_f2"));
        assert_eq!(ff.lines().count(), 2 + 200);
        for f in [
            "tracking.svg",
            "rmse.svg",
            "inputs.svg",
            "singular_values.svg",
        ] {
            let svg = std::fs::read_to_string(out.join(f)).unwrap();
            assert!(svg.starts_with("<svg") && svg.contains("</svg>"), "{f}");
        }
        let report = std::fs::read_to_string(out.join("report.html")).unwrap();
        assert_eq!(
            report.matches("<svg").count(),
            4,
            "the report embeds the four figures"
        );
        assert!(report.contains("<th>x1</th><th>x2</th>"));
        by_backend.push(rmse);
    }
    for (a, b) in by_backend[0].iter().zip(&by_backend[1]) {
        assert!((a - b).abs() <= 1e-9 * a, "dense {a} vs riccati {b}");
    }
}

#[test]
fn a_reference_file_has_a_column_per_output_and_a_tf_matrix_is_its_state_space() {
    let work = tempfile::tempdir().unwrap();
    let mut csv = String::from("t,x1,x2\n");
    for k in 0..=150 {
        let t = k as f64 * 0.02;
        csv.push_str(&format!(
            "{t:.2},{},{}\n",
            0.2 * (t * 0.9).sin(),
            -0.1 * t / 3.0
        ));
    }
    std::fs::write(work.path().join("ref.csv"), &csv).unwrap();
    let (o, out) = run_text(
        work.path(),
        "file",
        &carts("[reference]\nfile = \"ref.csv\"", "trials = 2"),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let from_ss = floats(&summary(&out)["nominal"]["rmse"]);
    // The same plant as a transfer-function matrix (x1 and x2 from f1 and
    // f2): num/den from the state space by hand, (s I - A)^-1 B.
    let tf = r#"
name = "carts"
[model]
kind = "transfer_function"
# den = s (s^3 + 0.3 s^2 + 6.02 s + 0.8), the characteristic polynomial of A (scipy ss2tf)
num = [[[1, 0.2, 4], [4]], [[4], [2, 0.2, 4]]]
den = [[[1, 0.3, 6.02, 0.8, 0], [1, 0.3, 6.02, 0.8, 0]], [[1, 0.3, 6.02, 0.8, 0], [1, 0.3, 6.02, 0.8, 0]]]
ts = 0.02
outputs = ["x1", "x2"]
inputs = ["f1", "f2"]
[pid]
kp = [20.0, 10.0]
ki = [5.0, 2.0]
kd = [4.0, 2.0]
[weights]
q = [1.0, 2.0]
r = 1e-3
[reference]
file = "ref.csv"
[learning]
trials = 2
"#;
    let (o, out) = run_text(work.path(), "tf", tf);
    assert!(o.status.success(), "{}", stderr(&o));
    let sm = summary(&out);
    assert!(sm["settings"]["model"].as_str().unwrap().contains(
        "transfer-function matrix (continuous), ZOH at Ts = 0.02 s, 2 inputs, 2 outputs, order 4"
    ));
    for (a, b) in from_ss.iter().zip(floats(&sm["nominal"]["rmse"])) {
        assert!(
            (a - b).abs() <= 1e-7 * a,
            "state space {a} vs tf matrix {b}"
        );
    }
    // A reference file without a column per output is named with its column.
    std::fs::write(work.path().join("bad.csv"), "t,x1,y\n0,0,0\n0.02,0,0\n").unwrap();
    let (o, _) = run_text(
        work.path(),
        "badfile",
        &carts("[reference]\nfile = \"bad.csv\"", "trials = 1"),
    );
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("bad.csv: line 1: unknown column `y`; expected t, x1, x2"),
        "{e}"
    );
}

#[test]
fn mimo_files_are_refused_by_key() {
    let work = tempfile::tempdir().unwrap();
    // A reference file read by column names: a name that cannot head a
    // column is the model's error, before the file is read.
    let ref_csv = work.path().join("ref.csv");
    std::fs::write(&ref_csv, "t,x1,x2\n0,0,0\n0.02,0.1,0\n0.04,0.2,0\n").unwrap();
    let file_ref = format!("[reference]\nfile = {:?}", s(&ref_csv));
    // The two carts with the second cart's damping negative (+30 in A):
    // unstable under the PIDs, so trial 0 leaves every bound.
    let unstable_actual = "[actual_model]\nkind = \"continuous\"\n\
        a = [[0, 1, 0, 0], [-2, -0.1, 2, 0], [0, 0, 0, 1], [4, 0, -4, 30]]\n\
        b = [[0, 0], [1, 0], [0, 0], [0, 2]]\nc = [[1, 0, 0, 0], [0, 0, 1, 0]]\nts = 0.02\n";
    let cases: [(&str, String, &str); 12] = [
        (
            "dupname",
            carts(&file_ref, "trials = 1")
                .replace("outputs = [\"x1\", \"x2\"]", "outputs = [\"x1\", \"x1\"]"),
            "model.outputs[1]: `x1` must be a nonempty name without commas or quotes, used once",
        ),
        (
            "actualnames",
            carts(
                &format!("{REFERENCE}\n{unstable_actual}outputs = [\"x2\", \"x1\"]"),
                "trials = 1",
            ),
            "actual_model.outputs: x2, x1 must be the model's outputs x1, x2 in the same order",
        ),
        (
            "diverges",
            carts(&format!("{REFERENCE}\n{unstable_actual}"), "trials = 1"),
            "learning diverged at trial 0: output 1 is",
        ),
        (
            "trials",
            carts(REFERENCE, "trials = 100000000000"),
            "trials = 100000000000 is over the limit of 1000000",
        ),
        (
            "refnan",
            carts("[reference]\nvalues = [[0, 0.1, nan], [0, 0, 0]]", "trials = 1"),
            "invalid reference: reference: sample 2, output 0 is NaN: values must be finite",
        ),
        (
            "pidlen",
            carts(REFERENCE, "trials = 1").replace("kp = [20.0, 10.0]", "kp = [20.0]"),
            "pid.kp: 1 values for 2 axes",
        ),
        (
            "section",
            carts(&format!("{REFERENCE}\n[comparison]\nift = true"), "trials = 1"),
            "[comparison]: not available with several axes yet",
        ),
        (
            "refcount",
            carts("[reference]\nvalues = [[0, 1, 2]]", "trials = 1"),
            "reference.values: 1 arrays for the 2 outputs (x1, x2)",
        ),
        (
            "names",
            carts(REFERENCE, "trials = 1")
                .replace("outputs = [\"x1\", \"x2\"]", "outputs = [\"x1\"]"),
            "model.outputs: 1 names for the plant's 2 outputs",
        ),
        (
            "backend",
            carts(REFERENCE, "trials = 1\nbackend = \"fast\""),
            "learning.backend: `fast`; expected auto, dense or riccati",
        ),
        (
            "exact",
            carts(REFERENCE, "trials = 1\nconstraints = \"exact\""),
            "learning.constraints: \"exact\" keeps the [actuator] limits, and there is no [actuator]",
        ),
        (
            "limits",
            carts(
                &format!("{REFERENCE}\n[actuator]\nu_min = [-1, 2]\nu_max = [1, 1]"),
                "trials = 1",
            ),
            "[actuator]: invalid limits: input 1: u_min = 2 must be below u_max = 1",
        ),
    ];
    for (name, text, want) in cases {
        let (o, _) = run_text(work.path(), name, &text);
        assert_eq!(o.status.code(), Some(1), "{name}");
        let e = stderr(&o);
        assert!(e.contains(want), "{name}: {e}");
    }
    // fit-pid on a logged trial of several axes reads the rig's columns
    // (tests/mimo_rig.rs fits on one), and names a log that has others.
    let cfg = work.path().join("rig.toml");
    std::fs::write(&cfg, carts(REFERENCE, "trials = 1")).unwrap();
    let log = work.path().join("log.csv");
    std::fs::write(&log, "e,u\n0,0\n1,1\n").unwrap();
    let o = fbilc(&[
        "fit-pid",
        "--trial",
        s(&log),
        "--ts",
        "0.02",
        "--config",
        s(&cfg),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains(
            "log.csv: line 1: unknown column `e`; expected t, y_x1, y_x2 and optionally \
             u_ff_f1, u_ff_f2, u_f1, u_f2, y_d_x1, y_d_x2"
        ),
        "{}",
        stderr(&o)
    );
}

/// `fbilc analyze` on several axes is `run`'s analysis of the initial loop:
/// the same poles and margins by input, and `beta`, `cond(G_d)`.
#[test]
fn analyze_gives_runs_initial_loop() {
    let work = tempfile::tempdir().unwrap();
    let (o, out) = run_text(work.path(), "carts", &carts(REFERENCE, "trials = 1"));
    assert!(o.status.success(), "{}", stderr(&o));
    let sm = summary(&out);
    let o = fbilc(&["analyze", s(&work.path().join("carts.toml")), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let an: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(an["kind"], "mimo");
    assert_eq!(an["initial_loop"], sm["initial_loop"]);
    assert_eq!(an["beta"], sm["nominal"]["beta"]);
    assert_eq!(an["cond_gd"], sm["nominal"]["cond_gd"]);
    assert_eq!(an["stable"], true);
    assert_eq!(an["n"], 200);
}

/// Behind per-input limits on the model itself, constrained MIMO NOILC
/// never asks for more than the drive gives and its error never grows;
/// with `constraints = "none"` the drive clips what the learner asks for.
#[test]
fn limits_per_input_are_kept_by_constrained_learning() {
    let work = tempfile::tempdir().unwrap();
    let actuator = format!("{REFERENCE}\n[actuator]\nu_min = [-0.6, -0.5]\nu_max = [0.6, 0.5]");
    let (o, out) = run_text(work.path(), "limited", &carts(&actuator, "trials = 4"));
    assert!(o.status.success(), "{}", stderr(&o));
    let sm = summary(&out);
    assert_eq!(sm["nominal"]["backend"], "constrained");
    assert_eq!(sm["settings"]["constraints"], "exact");
    assert_eq!(
        sm["settings"]["actuator"]["f2"],
        serde_json::json!([-0.5, 0.5])
    );
    // The cost the QP minimises bounds the Q-weighted error (q = [1, 2]):
    // it never grows once the trials are linear (trial 0 saturates the drive,
    // which the model does not know; from trial 1 on the predicted inputs
    // are within the limits).
    let x1 = floats(&sm["nominal"]["rmse_by_output"]["x1"]);
    let x2 = floats(&sm["nominal"]["rmse_by_output"]["x2"]);
    let weighted: Vec<f64> = x1
        .iter()
        .zip(&x2)
        .map(|(a, b)| a * a + 2.0 * b * b)
        .collect();
    assert!(weighted[1] < weighted[0], "{weighted:?}");
    assert!(
        weighted[1..]
            .windows(2)
            .all(|w| w[1] <= w[0] * (1.0 + 1e-6)),
        "{weighted:?}"
    );
    for (name, lim) in [("f1", 0.6), ("f2", 0.5)] {
        let u = floats(&sm["nominal"]["max_abs_u_by_input"][name]);
        assert!(u.iter().all(|v| *v <= lim + 1e-12), "{name}: {u:?}");
        // The limits are active: the unconstrained loop needs more.
        assert!(u.iter().any(|v| *v > lim - 1e-6), "{name}: {u:?}");
    }
    let (o, out) = run_text(
        work.path(),
        "clipped",
        &carts(&actuator, "trials = 4\nconstraints = \"none\""),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let sm = summary(&out);
    assert_eq!(sm["settings"]["constraints"], "none");
    assert_ne!(sm["nominal"]["backend"], "constrained");
    // Rate limits per input: every trial's applied input (signals.csv)
    // keeps them, the learned ones too, and they are active.
    let rated = format!("{actuator}\nrate_max = [3.0, 2.0]");
    let (o, out) = run_text(work.path(), "rated", &carts(&rated, "trials = 4"));
    assert!(o.status.success(), "{}", stderr(&o));
    let sm = summary(&out);
    assert_eq!(sm["settings"]["actuator_rate_max"]["f2"], 2.0);
    let report = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        report.contains("Actuator limits: f1 [-0.6, 0.6] at 3/s, f2 [-0.5, 0.5] at 2/s;"),
        "{report}"
    );
    let x1 = floats(&sm["nominal"]["rmse_by_output"]["x1"]);
    assert!(x1[4] < x1[0], "{x1:?}");
    let text = std::fs::read_to_string(out.join("signals.csv")).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    for (name, step) in [("u_f1", 3.0 * 0.02), ("u_f2", 2.0 * 0.02)] {
        let (c, trial) = (col(name), col("trial"));
        let mut steepest = 0.0f64;
        for w in rows.windows(2) {
            let prev = if w[1][trial] == w[0][trial] {
                w[0][c]
            } else {
                0.0
            };
            steepest = steepest.max((w[1][c] - prev).abs());
        }
        assert!(
            steepest <= step * (1.0 + 1e-9),
            "{name}: {steepest} > {step}"
        );
        assert!(
            steepest >= step * (1.0 - 1e-6),
            "{name}: {steepest} never at {step}"
        );
    }
    let (o, _) = run_text(
        work.path(),
        "rate0",
        &carts(&format!("{actuator}\nrate_max = [3.0, 0.0]"), "trials = 1"),
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains(
            "[actuator]: invalid limits: input 1: invalid rate_max: 0 must be a positive finite \
             number (per second)"
        ),
        "{}",
        stderr(&o)
    );
}

const PIDS: &str = "[pid]\nkp = [20.0, 10.0]\nki = [5.0, 2.0]\nkd = [4.0, 2.0]\n";

/// The PID (2.5) `u = kp e + ki Ts sum(e) + kd (e - e_prev) / Ts` as a
/// discrete transfer function: `((kp + ki Ts + kd / Ts) z^2 - (kp + 2 kd / Ts) z
/// + kd / Ts) / (z^2 - z)` (worked by hand from `fbilc::plant::Pid::step`).
fn pid_tf(kp: f64, ki: f64, kd: f64, ts: f64) -> String {
    format!(
        "[{}, {}, {}]",
        kp + ki * ts + kd / ts,
        -(kp + 2.0 * kd / ts),
        kd / ts
    )
}

/// A controller per axis (`[controller.f1]`, any one-axis kind) and a full
/// MIMO LTI controller: the PIDs given either way run `[pid]`'s trials (the
/// full one through its own state space, join and loop-at-a-time formula);
/// a coupled full controller and mixed kinds per axis run and learn.
#[test]
fn controllers_per_axis_and_a_full_mimo_controller() {
    let work = tempfile::tempdir().unwrap();
    let base = carts(REFERENCE, "trials = 3");
    let (o, out) = run_text(work.path(), "pid", &base);
    assert!(o.status.success(), "{}", stderr(&o));
    let want = summary(&out);
    let per_axis = "[controller.f1]\nkind = \"pid\"\nkp = 20.0\nki = 5.0\nkd = 4.0\n\
                    [controller.f2]\nkind = \"pid\"\nkp = 10.0\nki = 2.0\nkd = 2.0\n";
    let (f1, f2) = (pid_tf(20.0, 5.0, 4.0, 0.02), pid_tf(10.0, 2.0, 2.0, 0.02));
    let full = format!(
        "[controller]\nkind = \"transfer_function\"\ndomain = \"discrete\"\n\
         num = [[{f1}, [0.0]], [[0.0], {f2}]]\nden = [[[1.0, -1.0, 0.0], [1.0]], [[1.0], [1.0, -1.0, 0.0]]]\n"
    );
    for (name, section, tol) in [
        ("per-axis", per_axis.to_string(), 0.0),
        ("full", full, 1e-9),
    ] {
        let (o, out) = run_text(work.path(), name, &base.replace(PIDS, &section));
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let got = summary(&out);
        for key in ["rmse", "error_norm"] {
            let (a, b) = (floats(&got["nominal"][key]), floats(&want["nominal"][key]));
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() <= tol * y, "{name} {key}: {x} vs {y}");
            }
        }
        for axis in ["f1", "f2"] {
            for key in ["gain_margin", "phase_margin_deg", "disk_margin"] {
                let a = got["initial_loop"]["margins"][axis][key].as_f64().unwrap();
                let b = want["initial_loop"]["margins"][axis][key].as_f64().unwrap();
                assert!((a - b).abs() <= 1e-6 * b, "{name} {axis} {key}: {a} vs {b}");
            }
        }
        if name == "full" {
            assert!(got["settings"].get("pid").is_none());
            let c = got["settings"]["controller"].as_str().unwrap();
            assert!(
                c.starts_with("a full MIMO transfer-function controller (discrete"),
                "{c}"
            );
        }
    }
    // A decoupling cross term: the loop-at-a-time margins change, learning
    // still converges; mixed kinds per axis (filtered PID in series form,
    // a continuous transfer function) too, their PIDs fitted from trial 0.
    let coupled = format!(
        "[controller]\nkind = \"transfer_function\"\ndomain = \"discrete\"\n\
         num = [[{f1}, [-5.0]], [[2.0], {f2}]]\nden = [[[1.0, -1.0, 0.0], [1.0]], [[1.0], [1.0, -1.0, 0.0]]]\n"
    );
    let mixed = "[controller.f1]\nkind = \"pid_filtered\"\nkp = 20.0\nki = 5.0\nkd = 4.0\ntf = 0.05\n\
                 [controller.f2]\nkind = \"transfer_function\"\nnum = [2.0, 10.0, 2.0]\nden = [0.02, 1.0, 0.0]\n";
    for (name, section) in [("coupled", coupled.as_str()), ("mixed", mixed)] {
        let (o, out) = run_text(work.path(), name, &base.replace(PIDS, section));
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let got = summary(&out);
        let rmse = floats(&got["nominal"]["rmse"]);
        assert!(rmse[3] < 0.5 * rmse[0], "{name}: {rmse:?}");
        let a = got["initial_loop"]["margins"]["f1"]["phase_margin_deg"]
            .as_f64()
            .unwrap();
        let b = want["initial_loop"]["margins"]["f1"]["phase_margin_deg"]
            .as_f64()
            .unwrap();
        assert!(
            (a - b).abs() > 1e-3,
            "{name}: the margins did not change ({a})"
        );
        let known = &got["tasks"]["reference"]["initial"]["rmse"];
        assert!(
            (known.as_f64().unwrap() - rmse[0]).abs() <= 1e-12 * rmse[0],
            "{name}"
        );
    }
    let cases = [
        ("both", format!("{base}\n[controller.f1]\nkind = \"pid\"\nkp = 1.0\nki = 0.0\nkd = 0.0\n"), "[pid] and [controller]: give one of them"),
        ("unknown", base.replace(PIDS, &per_axis.replace("[controller.f2]", "[controller.f3]")), "[controller.f3]: `f3` is not an input"),
        ("missing", base.replace(PIDS, &per_axis[..per_axis.find("[controller.f2]").unwrap()]), "[controller.f2]: required: one controller per input"),
        ("shape", base.replace(PIDS, "[controller]\nkind = \"state_space\"\ndomain = \"discrete\"\na = [[0.5]]\nb = [[1.0, 0.0]]\nc = [[1.0]]\n"), "[controller]: a full controller maps the 2 errors to the 2 inputs"),
        ("method", base.replace(PIDS, "[controller]\nkind = \"state_space\"\ndiscretisation = \"backward_euler\"\na = [[-1.0]]\nb = [[1.0, 0.0]]\nc = [[1.0], [0.0]]\n"), "a full MIMO controller is discretised by tustin (default) or zoh"),
    ];
    for (name, text, want) in cases {
        let (o, _) = run_text(work.path(), name, &text);
        assert_eq!(o.status.code(), Some(1), "{name}");
        assert!(stderr(&o).contains(want), "{name}: {}", stderr(&o));
    }
    // A coupling strong enough to destabilise the loop: run and the rig's
    // init refuse it by name.
    let wild = base.replace(PIDS, &coupled.replace("[-5.0]", "[-4000.0]"));
    let (o, _) = run_text(work.path(), "wild", &wild);
    let want = "invalid controller: the initial loop (the model under its controller) is unstable";
    assert!(stderr(&o).contains(want), "{}", stderr(&o));
    let cfg = work.path().join("wild.toml");
    let o = fbilc(&[
        "init",
        "--config",
        s(&cfg),
        "--state",
        s(&work.path().join("st")),
    ]);
    assert!(stderr(&o).contains(want), "{}", stderr(&o));
}

/// `[weights]` as matrices (issue 28, item 4): a diagonal matrix is the
/// per-axis list bit for bit; coupled and per-sample matrices run the same
/// trials on both backends (1e-9) and are named in `summary.json`; a
/// matrix that is not symmetric, or the wrong count of per-sample matrices,
/// is refused by key.
#[test]
fn weights_as_matrices_and_per_sample() {
    let work = tempfile::tempdir().unwrap();
    let with = |weights: &str, backend: &str| {
        carts(REFERENCE, &format!("trials = 3\nbackend = \"{backend}\""))
            .replace("q = [1.0, 2.0]\nr = 1e-3", weights)
    };
    let rmse = |name: &str, text: &str| {
        let (o, out) = run_text(work.path(), name, text);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let sm = summary(&out);
        (floats(&sm["nominal"]["rmse"]), sm)
    };
    let (list, _) = rmse("list", &with("q = [1.0, 2.0]\nr = 1e-3", "dense"));
    let (diag, sm) = rmse(
        "diag",
        &with("q = [[1.0, 0.0], [0.0, 2.0]]\nr = 1e-3", "dense"),
    );
    assert_eq!(list, diag);
    assert_eq!(sm["settings"]["q"]["x2"], 2.0);
    // Coupled Q and R, every sample.
    let coupled = "q = [[1.0, 0.4], [0.4, 2.0]]\nr = [[1e-3, 4e-4], [4e-4, 1e-3]]\ns = 1e-5";
    let (dense, sm) = rmse("coupled-dense", &with(coupled, "dense"));
    let (ric, _) = rmse("coupled-riccati", &with(coupled, "riccati"));
    let report =
        std::fs::read_to_string(work.path().join("coupled-dense-out/report.html")).unwrap();
    assert!(
        report.contains("<p>Weights Q: the matrix [[1.0, 0.4], [0.4, 2.0]]; R: the matrix"),
        "{report}"
    );
    assert_eq!(sm["settings"]["q"]["matrix"][0][1], 0.4);
    assert!(dense[3] < 0.5 * dense[0], "{dense:?}");
    assert_ne!(dense, list);
    for (a, b) in dense.iter().zip(&ric) {
        assert!(
            (a - b).abs() <= 1e-9 * a.abs().max(1e-12),
            "{dense:?} vs {ric:?}"
        );
    }
    // One matrix per lifted sample (N = 200): no error weight over the
    // first second, then a coupled one.
    let blocks: Vec<String> = (0..200)
        .map(|t| match t < 50 {
            true => "[[0.0, 0.0], [0.0, 0.0]]".to_string(),
            false => format!("[[1.0, {0}], [{0}, 1.0]]", 0.002 * t as f64),
        })
        .collect();
    let per_sample = format!("q = [{}]\nr = 1e-3", blocks.join(", "));
    let (dense, sm) = rmse("tv-dense", &with(&per_sample, "dense"));
    let (ric, _) = rmse("tv-riccati", &with(&per_sample, "riccati"));
    assert_eq!(sm["settings"]["q"]["per_sample_matrices"], 200);
    for (a, b) in dense.iter().zip(&ric) {
        assert!(
            (a - b).abs() <= 1e-9 * a.abs().max(1e-12),
            "{dense:?} vs {ric:?}"
        );
    }
    assert_ne!(dense, list);
    // N rows of one value per output: a diagonal per sample, here the
    // list's on every sample.
    let rows = vec!["[1.0, 2.0]"; 200].join(", ");
    let (diag_rows, sm) = rmse("rows", &with(&format!("q = [{rows}]\nr = 1e-3"), "dense"));
    assert_eq!(diag_rows, list);
    assert_eq!(sm["settings"]["q"]["per_sample_matrices"], 200);
    // Refusals.
    let cases = [
        (
            "skew",
            "q = [[1.0, 0.4], [0.3, 2.0]]",
            "weight weights.q is not symmetric: entry (1, 0) = 0.3 but (0, 1) = 0.4",
        ),
        (
            "count",
            "q = [[[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]]",
            "weight weights.q is not one matrix per lifted sample (N): N = 200, 2 were given",
        ),
        (
            "shape",
            "q = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
            "weight weights.q is not one row and column per channel: 2 channels, the weight has 3",
        ),
        (
            "indefinite",
            "q = 1.0\nr = [[1e-3, 2e-3], [2e-3, 1e-3]]",
            "weight weights.r is not positive semidefinite: its smallest eigenvalue is -1e-3",
        ),
    ];
    for (name, w, want) in cases {
        let (o, _) = run_text(work.path(), name, &with(w, "dense"));
        assert_eq!(o.status.code(), Some(1), "{name}");
        assert!(stderr(&o).contains(want), "{name}: {}", stderr(&o));
    }
}

/// `[noise]` on several axes: the learning run repeated under seeded sensor
/// noise per output, in `summary.json` (`noise`), `noise.csv`/`noise.svg`,
/// the report and the terminal; the library's tests
/// (`crates/fbilc/tests/mimo_noise.rs`) check the numbers. Bad settings are
/// named by key.
#[test]
fn a_noise_study_on_several_axes() {
    let work = tempfile::tempdir().unwrap();
    let noise = "[noise]\nstd = [1e-3, 2e-3]\nseed = 3\nruns = 3";
    let (o, out) = run_text(
        work.path(),
        "noisy",
        &carts(&format!("{REFERENCE}\n{noise}"), "trials = 3"),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("noise study: std x1 0.001, x2 0.002 (seed 3, 3 runs"));
    let v = summary(&out);
    let n = &v["noise"];
    assert_eq!(n["std"]["x2"], 2e-3);
    assert_eq!((n["seed"].as_u64(), n["runs"].as_u64()), (Some(3), Some(3)));
    for key in [
        "rmse",
        "rmse_min",
        "rmse_max",
        "rmse_true",
        "rmse_true_min",
        "rmse_true_max",
    ] {
        assert_eq!(floats(&n[key]).len(), 4, "{key}");
    }
    let (lo, mean, hi) = (
        floats(&n["rmse_true_min"]),
        floats(&n["rmse_true"]),
        floats(&n["rmse_true_max"]),
    );
    assert!((0..4).all(|k| lo[k] <= mean[k] && mean[k] <= hi[k]));
    assert_eq!(n["safeguard_returns"].as_array().unwrap().len(), 3);
    assert!(n["noise_estimate"]["x1"].as_f64().unwrap() > 0.0);
    assert!(n["last_rmse_true_by_output"]["x2"].as_f64().unwrap() > 0.0);
    let csv = std::fs::read_to_string(out.join("noise.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
    assert!(csv.starts_with("trial,rmse_mean,rmse_min,rmse_max,rmse_true_mean"));
    assert!(std::fs::read_to_string(out.join("report.html"))
        .unwrap()
        .contains("under sensor noise"));
    // Without [noise] the summary has no `noise` and no files are written.
    let (o, quiet) = run_text(work.path(), "quiet", &carts(REFERENCE, "trials = 1"));
    assert!(o.status.success());
    assert!(summary(&quiet).get("noise").is_none());
    assert!(!quiet.join("noise.svg").exists());
    for (name, section, want) in [
        (
            "noseed",
            "[noise]\nstd = 1e-3",
            "[noise]: missing field `seed`",
        ),
        (
            "stdlen",
            "[noise]\nstd = [1e-3, 1e-3, 1e-3]\nseed = 1",
            "noise.std: 3 values for 2 axes",
        ),
        (
            "stdneg",
            "[noise]\nstd = -1e-3\nseed = 1",
            "[noise]: invalid noise std: output 0: must be finite and >= 0",
        ),
        (
            "runs",
            "[noise]\nstd = 1e-3\nseed = 1\nruns = 0",
            "[noise]: ",
        ),
    ] {
        let (o, _) = run_text(
            work.path(),
            name,
            &carts(&format!("{REFERENCE}\n{section}"), "trials = 1"),
        );
        assert_eq!(o.status.code(), Some(1), "{name}");
        assert!(stderr(&o).contains(want), "{name}: {}", stderr(&o));
    }
}

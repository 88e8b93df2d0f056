//! `[controller]` and `[loop]` through `fbilc run` (issue 25): the
//! IterativeLearningControl2.jl benchmark loop, the paper's PID written as
//! any of its equivalent forms, and the keys' refusals.

mod common;

use common::*;
use serde_json::Value;

fn run_text(text: &str, dir: &std::path::Path, name: &str) -> std::process::Output {
    let cfg = dir.join(format!("{name}.toml"));
    std::fs::write(&cfg, text).unwrap();
    fbilc(&["run", s(&cfg), "--out", s(&dir.join(name))])
}

fn summary(dir: &std::path::Path, name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join(name).join("summary.json")).unwrap())
        .unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

/// The loop of tf-s-curve.toml with `controller` in place of its `[pid]`.
fn s_curve(controller: &str) -> String {
    let base = std::fs::read_to_string(repo_root().join("configs/examples/tf-s-curve.toml"))
        .unwrap()
        .replace("file = \"s-curve.csv\"", "file = \"S\"");
    let base = base.replace(
        "file = \"S\"",
        &format!(
            "file = \"{}\"",
            repo_root().join("configs/examples/s-curve.csv").display()
        ),
    );
    let cut = base.find("[pid]").unwrap();
    let end = base[cut..].find("\n\n").unwrap() + cut;
    format!("{}{controller}{}", &base[..cut], &base[end..])
}

#[test]
fn the_benchmark_loop_learns_at_the_setpoint_with_its_convergence() {
    let work = tempfile::tempdir().unwrap();
    let cfg = repo_root().join("configs/examples/ilc2-benchmark-heuristic.toml");
    let out = work.path().join("h");
    let o = fbilc(&["run", s(&cfg), "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let h: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(h["settings"]["loop"]["feedback"], "continuous");
    assert_eq!(h["settings"]["loop"]["injection"], "reference");
    assert!(h["settings"]["pid"].is_null());
    assert!(h["recommended_pid"].is_null());
    assert!(h["learned_pid"]["literal"]["error"]
        .as_str()
        .unwrap()
        .contains("only the feedforward is learned"));
    // L = 0.5 G^-1 on the model: T = Q (1 - 0.5), |Q| <= 1 with Q(1) = 1.
    let c = &h["convergence"];
    assert!((f(&c["frequency_sup"]) - 0.5).abs() <= 1e-6, "{c}");
    assert!((f(&c["lifted_norm"]) - 0.5).abs() <= 1e-3, "{c}");
    // ILC2's own test: the error norm decreases on every iteration, on the
    // actual plant (50 % more load inertia than the model).
    let norms: Vec<f64> = h["nominal"]["error_norm"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    assert!(norms.windows(2).all(|w| w[1] < w[0]), "{norms:?}");
    assert!(norms[5] < 0.25 * norms[0], "{norms:?}");
    // The initial loop's margins come from the continuous L(jw) = P C.
    assert!(f(&h["initial_loop"]["phase_margin_deg"]) > 30.0);
}

/// The paper's PID written as `[controller] kind = "pid"`, and as the
/// discrete parallel filtered PID with tf = 0 (the same controller), learn
/// the same trials as `[pid]`.
#[test]
fn the_papers_pid_in_every_form_learns_the_same() {
    let work = tempfile::tempdir().unwrap();
    let pid = "[pid]\nkp = 2.0\nki = 1.0\nkd = 0.1";
    let as_kind = "[controller]\nkind = \"pid\"\nkp = 2.0\nki = 1.0\nkd = 0.1";
    let filtered = "[controller]\nkind = \"pid_filtered\"\nkp = 2.0\nki = 1.0\nkd = 0.1\n\
                    tf = 0.0\ndomain = \"discrete\"";
    let mut rmse = Vec::new();
    for (name, c) in [("pid", pid), ("kind", as_kind), ("filtered", filtered)] {
        let o = run_text(&s_curve(c), work.path(), name);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let v = summary(work.path(), name);
        let r: Vec<f64> = v["nominal"]["rmse"]
            .as_array()
            .unwrap()
            .iter()
            .map(f)
            .collect();
        rmse.push(r);
    }
    assert_eq!(rmse[0], rmse[1], "kind = \"pid\" is [pid] bit for bit");
    for (a, b) in rmse[0].iter().zip(&rmse[2]) {
        assert!((a - b).abs() <= 1e-9 * a, "{a} vs {b}");
    }
    // The filtered PID's family with tf = 0 in discrete time is (2.5): its
    // literal learned PID is the paper's, through the basis responses.
    let (p, q) = (
        summary(work.path(), "pid"),
        summary(work.path(), "filtered"),
    );
    for k in ["kp", "ki", "kd"] {
        let (a, b) = (
            f(&p["learned_pid"]["literal"][k]),
            f(&q["learned_pid"]["literal"][k]),
        );
        assert!((a - b).abs() <= 1e-7 * (1.0 + a.abs()), "{k}: {a} vs {b}");
    }
    assert_eq!(p["recommended_pid"]["controller"], "pid (2.5)");
    assert_eq!(
        q["recommended_pid"]["controller"],
        "pid_filtered (parallel, tf 0, discrete)"
    );
}

/// Algorithm 2 on a filtered PID's loop (configs/examples/filtered-pid-two-mass.toml):
/// the learned PIDs keep the initial controller's tf and discretisation, the
/// recommended one meets the [fit] constraints on the actual plant, its
/// discrete transfer function is the filtered PID's, and the learned 2-DOF
/// controller pairs it with F. The baselines stay refused by key.
#[test]
fn a_filtered_pid_learns_its_gains_with_the_same_filter() {
    let work = tempfile::tempdir().unwrap();
    let cfg = repo_root().join("configs/examples/filtered-pid-two-mass.toml");
    let o = fbilc(&["run", s(&cfg), "--out", s(&work.path().join("fp"))]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("learned PIDs: pid_filtered (parallel, tf 0.02, tustin)"),
        "{}",
        stdout(&o)
    );
    let v = summary(work.path(), "fp");
    let r = &v["recommended_pid"];
    assert_eq!(r["controller"], "pid_filtered (parallel, tf 0.02, tustin)");
    assert_eq!(r["key"], "learned_constrained");
    assert!(f(&r["max_pole_radius"]) < 1.0);
    let c = &v["controllers"]["learned_constrained"];
    assert!(f(&c["max_pole_radius"]) <= 0.995, "{c}");
    assert!(f(&c["gain_margin"]).ln().abs() >= 2f64.ln() - 1e-9, "{c}");
    assert!(f(&c["phase_margin_deg"]) >= 30.0 - 1e-6, "{c}");
    // Tustin's filter pole (2 tf - Ts) / (2 tf + Ts) = 1/3 beside the integrator.
    let den: Vec<f64> = r["discrete_tf"]["den"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    assert_eq!(den.len(), 3);
    assert!(
        (den[1] + 4.0 / 3.0).abs() < 1e-12 && (den[2] - 1.0 / 3.0).abs() < 1e-12,
        "{den:?}"
    );
    // The integrator's residue at z = 1: C(z) (1 - z^-1) -> num(1) / (1 - 1/3),
    // which for Tustin's ki (Ts / 2) (1 + z^-1) / (1 - z^-1) is ki Ts.
    let num: Vec<f64> = r["discrete_tf"]["num"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    let at_one = num.iter().sum::<f64>() / (1.0 - 1.0 / 3.0);
    assert!(
        (at_one - f(&r["ki"]) * 0.02).abs() < 1e-9 * (1.0 + at_one.abs()),
        "{num:?}"
    );
    assert!(v["learned_2dof"].is_object(), "{}", v["learned_2dof"]);
    let text = std::fs::read_to_string(&cfg).unwrap();
    let with_baselines = format!(
        "{}\n[comparison]\nift = {{ iterations = 2, gamma = 1.0, lambda = 0.0 }}\ndl_ift = {{ iterations = 2, gamma = 1.0, lambda = 0.0 }}\npid_ilc = {{ q = 0.1, r = 1.0 }}\n",
        text.replace("file = \"ilc2-benchmark.csv\"", &format!(
            "file = \"{}\"",
            repo_root().join("configs/examples/ilc2-benchmark.csv").display()
        ))
    );
    let o = run_text(&with_baselines, work.path(), "baselines");
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("this loop's controller is a filtered PID"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn bad_controllers_and_loops_are_refused_by_key() {
    let work = tempfile::tempdir().unwrap();
    let cases = [
        (
            "improper",
            "[controller]\nkind = \"pid_filtered\"\nkp = 1.0\nki = 1.0\nkd = 0.1",
            "controller.tf: is 0: the derivative is unfiltered",
        ),
        (
            "improper_tf",
            "[controller]\nkind = \"transfer_function\"\nnum = [1.0, 0.0, 0.0]\nden = [1.0, 1.0]",
            "controller.num: the controller is improper: the numerator has degree 2",
        ),
        (
            "unstable",
            "[controller]\nkind = \"transfer_function\"\nnum = [-5.0]\nden = [1.0]",
            "[controller]: the closed loop with this feedback controller is unstable",
        ),
        (
            "both",
            "[pid]\nkp = 1.0\nki = 0.0\nkd = 0.0\n\n[controller]\nkind = \"pid\"\nkp = 1.0\n\
             ki = 0.0\nkd = 0.0",
            "[controller]: the experiment has both [pid] and [controller]",
        ),
        (
            "continuous_pid",
            "[pid]\nkp = 2.0\nki = 1.0\nkd = 0.1\n\n[loop]\nfeedback = \"continuous\"",
            "loop.feedback: continuous feedback needs a controller given in continuous time",
        ),
        (
            "discretised_discrete",
            "[controller]\nkind = \"transfer_function\"\nnum = [1.0]\nden = [1.0]\n\
             domain = \"discrete\"\ndiscretisation = \"zoh\"",
            "controller.discretisation: a discrete controller is not discretised",
        ),
        (
            "ss_shape",
            "[controller]\nkind = \"state_space\"\na = [[0.5]]\nb = [1.0, 2.0]\nc = [1.0]",
            "controller.a: A must be n x n with B and C of n entries",
        ),
        (
            "comparison",
            "[controller]\nkind = \"transfer_function\"\nnum = [2.0]\nden = [1.0]\n\n\
             [comparison]\nift = { iterations = 2, gamma = 1.0, lambda = 0.0 }\n\
             dl_ift = { iterations = 2, gamma = 1.0, lambda = 0.0 }\n\
             pid_ilc = { q = 0.1, r = 1.0 }",
            "[comparison]: the Section 5.3 baselines tune the PID (2.5)",
        ),
        (
            "baselines_apart",
            "[pid]\nkp = 2.0\nki = 1.0\nkd = 0.1\n\n[comparison]\n\
             ift = { iterations = 2, gamma = 1.0, lambda = 0.0 }",
            "comparison: the Section 5.3 baselines run together",
        ),
        (
            "zero_controller",
            "[controller]\nkind = \"transfer_function\"\nnum = []\nden = [1.0]",
            "controller.num: the numerator is zero: the controller gives no feedback",
        ),
        (
            "law_twice",
            "[pid]\nkp = 2.0\nki = 1.0\nkd = 0.1\n\n[comparison]\nlaws = [\"noilc\", \"noilc\"]",
            "comparison.laws[1]: \"noilc\" is listed twice",
        ),
        (
            "law_keys",
            "[pid]\nkp = 2.0\nki = 1.0\nkd = 0.1\n\n[comparison]\nlaws = [\"gradient\"]",
            "learning.step: required with law = Gradient (for [comparison] laws)",
        ),
    ];
    for (name, controller, want) in cases {
        let o = run_text(&s_curve(controller), work.path(), name);
        assert!(!o.status.success(), "{name} ran");
        let e = stderr(&o);
        assert!(e.contains(want), "{name}: {e}");
        assert!(!e.contains("panicked"), "{name}: {e}");
    }
}

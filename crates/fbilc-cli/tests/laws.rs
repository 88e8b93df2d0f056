//! `[learning] law` through `fbilc run` (issue 25): the examples' laws,
//! their convergence before trial 0 against closed forms, the model-free
//! law equal to the gradient law on a linear plant with three times the
//! plant runs, and the keys' refusals.

mod common;

use common::*;
use serde_json::Value;

fn run(name: &str, dir: &std::path::Path) -> Value {
    let cfg = repo_root().join(format!("configs/examples/{name}.toml"));
    let out_dir = dir.join(name);
    let o = fbilc(&["run", s(&cfg), "--out", s(&out_dir)]);
    assert!(o.status.success(), "{name}: {}", stderr(&o));
    serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[test]
fn the_laws_run_and_report_their_convergence() {
    let work = tempfile::tempdir().unwrap();
    // L G = g on the window: T = Q (1 - g), |Q| <= 1 with |Q(1)| = 1.
    let h = run("laws-heuristic-inverse", work.path());
    let c = &h["convergence"];
    assert_eq!(c["law"], "heuristic");
    assert!((f(&c["lifted_norm"]) - 0.2).abs() <= 1e-6, "{c}");
    assert!((f(&c["frequency_sup"]) - 0.2).abs() <= 1e-9, "{c}");
    assert_eq!(c["monotone"], true);
    assert_eq!(c["plant_runs"], 31);
    assert!(c["notes"][0]
        .as_str()
        .unwrap()
        .contains("zero on the unit circle"));
    let rmse = h["nominal"]["rmse"].as_array().unwrap();
    assert!(f(&rmse[30]) < 2e-3 * f(&rmse[0]), "{rmse:?}");
    // error_norm is ||e||_2 over the N + 1 samples.
    let n1 = (h["nominal"]["error_norm"][0].as_f64().unwrap() / f(&rmse[0])).powi(2);
    assert!((n1 - 401.0).abs() < 1e-6, "{n1}");
    assert!(h.get("learning_guard").is_none());

    let g = run("laws-gradient", work.path());
    let m = run("laws-model-free", work.path());
    assert_eq!(g["convergence"]["plant_runs"], 31);
    assert_eq!(m["convergence"]["plant_runs"], 93);
    let (gr, mr) = (
        g["nominal"]["rmse"].as_array().unwrap(),
        m["nominal"]["rmse"].as_array().unwrap(),
    );
    for (a, b) in gr.iter().zip(mr) {
        assert!((f(a) - f(b)).abs() <= 1e-9 * f(a), "{a} vs {b}");
    }
    // The gradient's slow directions: a norm within 1e-6 of 1 proves no rate.
    assert_eq!(g["convergence"]["monotone"], false);
}

#[test]
fn the_law_keys_are_checked() {
    let work = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(repo_root().join("configs/examples/laws-gradient.toml"))
        .unwrap()
        .replace(
            "file = \"s-curve.csv\"",
            &format!(
                "file = {:?}",
                s(&repo_root().join("configs/examples/s-curve.csv"))
            ),
        );
    let cases = [
        (
            base.replace("law = \"gradient\"\nstep = 10.0", "law = \"gradient\""),
            "learning.step: required with law = Gradient",
        ),
        (
            base.replace("law = \"gradient\"", "law = \"noilc\""),
            "learning.step: only used with law = \"gradient\" or \"model_free\"",
        ),
        (
            base.replace("law = \"gradient\"\nstep = 10.0", "law = \"heuristic\""),
            "learning.l_filter: required with law = \"heuristic\"",
        ),
        (
            base.replace("step = 10.0", "step = -1.0"),
            "learning.step: must be finite and above 0, got -1",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let p = work.path().join(format!("c{i}.toml"));
        std::fs::write(&p, text).unwrap();
        let o = fbilc(&["run", s(&p), "--out", s(&work.path().join(format!("o{i}")))]);
        assert!(!o.status.success(), "case {i}");
        assert!(stderr(&o).contains(want), "case {i}: {}", stderr(&o));
    }
}

/// `[comparison] laws`: every law on the same loop and trials, the
/// model-free law on the gradient law's curve with three times the plant runs.
#[test]
fn the_laws_compare_on_one_loop() {
    let work = tempfile::tempdir().unwrap();
    let v = run("laws-comparison", work.path());
    let c = &v["law_comparison"];
    let norms = |k: &str| -> Vec<f64> {
        c[k]["error_norm"]
            .as_array()
            .unwrap()
            .iter()
            .map(f)
            .collect()
    };
    let (g, m) = (norms("gradient"), norms("model_free"));
    for (a, b) in g.iter().zip(&m) {
        assert!((a - b).abs() <= 1e-9 * a, "{a} vs {b}");
    }
    assert_eq!(c["gradient"]["plant_runs"], 31);
    assert_eq!(c["model_free"]["plant_runs"], 93);
    // The same trial 0 for every law, and NOILC's entry is the run's own.
    let noilc = norms("noilc");
    assert_eq!(noilc[0], norms("heuristic")[0]);
    let main: Vec<f64> = v["nominal"]["error_norm"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    assert!(
        (noilc[30] - main[30]).abs() <= 1e-9 * main[30],
        "{noilc:?} vs {main:?}"
    );
    assert!(work.path().join("laws-comparison/laws.svg").exists());
}

/// `configs/examples/laws-uncertainty.toml`: the heuristic law over the 20
/// drawn plants of its `[uncertainty]` study. On each causal draw the lifted
/// norm of the 400-sample trial matches the long-trial frequency supremum
/// (two independent computations: a dense SVD of the iteration matrix and
/// the condition on the unit circle), every draw converges monotonically,
/// and the band is drawn.
#[test]
fn the_law_converges_over_the_uncertainty_set() {
    let dir = tempfile::tempdir().unwrap();
    let v = run("laws-uncertainty", dir.path());
    let l = &v["uncertainty"]["law_convergence"];
    assert_eq!(l["law"], "heuristic");
    assert_eq!(l["draws"], 20);
    let sup: Vec<f64> = l["frequency_sup"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    let norm: Vec<f64> = l["lifted_norm"].as_array().unwrap().iter().map(f).collect();
    assert_eq!((sup.len(), norm.len()), (20, 20));
    // Where the stationary factor is small (0.03) the trial's edges (Q runs
    // from rest at both ends) add up to 0.02; elsewhere they agree to 1e-4.
    for (a, b) in norm.iter().zip(&sup) {
        assert!((a - b).abs() < 0.02, "{a} vs {b}");
    }
    assert!(
        norm.iter()
            .zip(&sup)
            .filter(|(a, b)| (*a - *b).abs() < 1e-4)
            .count()
            >= 15
    );
    // The nominal factor is 1 - 0.8 = 0.2; the draws spread it.
    assert!(
        sup.iter().any(|s| *s > 0.3) && f(&l["frequency_sup_max"]) < 1.0,
        "{sup:?}"
    );
    assert_eq!(l["monotone_draws"], 20);
    let out = dir.path().join("laws-uncertainty");
    let csv = std::fs::read_to_string(out.join("convergence_uncertainty.csv")).unwrap();
    assert!(csv.starts_with("omega,min_over_draws,max_over_draws,without_uncertainty"));
    assert!(out.join("convergence_uncertainty.svg").exists());
}

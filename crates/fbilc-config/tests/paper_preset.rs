//! `fbilc::experiment::paper_experiment()` is `configs/paper-nominal.toml`:
//! the same settings, and the same summary.json.

use fbilc::experiment::{paper_experiment, run_experiment};
use fbilc_config::config::{load_text, PAPER_NOMINAL};
use fbilc_config::summary;

#[test]
fn the_library_preset_is_the_shipped_paper_config() {
    let mut loaded = load_text(PAPER_NOMINAL, "paper-nominal.toml", None, "paper-nominal").unwrap();
    let mut preset = paper_experiment();
    // The config's budget is the machine's; the library's has none. The
    // config writes u0 = 0.0, the library leaves it out (zero).
    preset.memory_budget = loaded.experiment.memory_budget;
    assert_eq!(loaded.experiment.u0, Some(vec![0.0; 1000]));
    preset.u0 = Some(vec![0.0; 1000]);
    let preset = preset.check().unwrap();
    assert_eq!(preset, loaded.experiment, "the settings differ");
    let from_config = run_experiment(&loaded.experiment, &mut ()).unwrap();
    let from_preset = run_experiment(&preset, &mut ()).unwrap();
    let empty = fbilc::robust::StudyResults {
        noise: None,
        step: None,
        uncertainty: None,
        law_uncertainty: None,
        saturation: None,
    };
    let json = |loaded: &fbilc_config::config::Loaded, res| {
        serde_json::to_string(&summary::build(
            loaded,
            res,
            summary::studies::summary(&empty),
        ))
        .unwrap()
    };
    let a = json(&loaded, &from_config);
    loaded.experiment = preset;
    let b = json(&loaded, &from_preset);
    assert_eq!(a, b);
    // And the preset recommends a learned PID, as the config does.
    assert!(a.contains("\"key\":\"learned_constrained"), "{a}");
}

//! The experiment of Section 5.2 with the paper's settings, as shipped in
//! `configs/paper-nominal.toml` (a test compares their summaries).

use super::settings::{Experiment, FitSettings, Task};
use crate::fit::feedforward::FeedforwardSettings;
use crate::fit::FitConstraints;
use crate::ilc::{Backend, Constraints, NoilcWeights};
use crate::plant::{dc_motor, reference, PidGains};

/// The experiment of Section 5.2 with the paper's settings: model (5.3),
/// `Ts = 0.01 s`, the parabola over 10 s, initial PID (0.2, 0.1, 0.05),
/// `Q = I, R = 0.1 I, S = 0.01 I`, 20 trials, `u_0^ff = 0`, the dense
/// backend, and the known and two varying tasks. Algorithm 2 is fitted
/// literally (3.17) and under a closed-loop spectral radius `<= 0.995`,
/// compared with radii 0.99 and 0.98 and with margins (GM 2, PM 30 deg),
/// beside the model-based reference PID.
pub fn paper_experiment() -> Experiment {
    let plant = dc_motor::printed_5_3();
    let rho = |rho_max| FitConstraints {
        rho_max,
        ..FitConstraints::default()
    };
    Experiment {
        nominal: plant.clone(),
        actual: plant,
        pid: PidGains::paper_initial(),
        actuator: None,
        reference: reference::paper_known_task(),
        weights: NoilcWeights::paper(),
        trials: 20,
        u0: None,
        fit: FitSettings {
            constrained: Some(rho(0.995)),
            compare: vec![
                rho(0.99),
                rho(0.98),
                FitConstraints {
                    rho_max: 0.995,
                    gain_margin_min: Some(2.0),
                    phase_margin_min_deg: Some(30.0),
                    ..FitConstraints::default()
                },
            ],
            model_based_reference: true,
            ..FitSettings::default()
        },
        comparison: None,
        backend: Backend::Dense,
        memory_budget: None,
        feedforward: Some(FeedforwardSettings::default()),
        relearn_tasks: true,
        constraints: Constraints::None,
        guard: crate::ilc::guard::GuardSettings::paper(),
        law: None,
        controller: None,
        loop_form: Default::default(),
        law_comparison: Vec::new(),
        tasks: vec![
            Task {
                name: "known".into(),
                trajectory: reference::paper_known_task(),
            },
            Task {
                name: "varying_yr1".into(),
                trajectory: reference::paper_varying_yr1(),
            },
            Task {
                name: "varying_yr2".into(),
                trajectory: reference::paper_varying_yr2(),
            },
        ],
    }
}

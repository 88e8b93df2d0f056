#![allow(clippy::excessive_precision)] // reference values pasted as printed

use super::*;
use crate::plant::PidGains;
use crate::Error;
use approx::assert_relative_eq;

/// Reference: numpy.linalg.lstsq on the same trial-20 data from the
/// independent numpy implementation, tools/reference_values.py.
#[test]
fn paper_pipeline_reports_the_literal_fit_as_computed() {
    let exp = paper_experiment().check().unwrap();
    let res = run_experiment(&exp, &mut ()).unwrap();
    let lit = res.literal.as_ref().unwrap();
    assert_relative_eq!(lit.fit.gains.kp, 105.71289633279547, max_relative = 1e-5);
    assert_relative_eq!(lit.fit.gains.ki, 43.05790299854871, max_relative = 1e-5);
    assert_relative_eq!(lit.fit.gains.kd, -5.760505923887343, max_relative = 1e-5);
    assert_relative_eq!(lit.fit.cond_phi, 27.317776511797064, max_relative = 1e-5);
    assert_relative_eq!(lit.max_pole_radius, 9.665826892539213, max_relative = 1e-5);
    assert!(!lit.stable);
    assert_eq!(res.tasks.len(), 3);
    for t in &res.tasks {
        let (id, init) = &t.controllers[0];
        assert_eq!(*id, ControllerId::InitialPid);
        assert!(!init.diverged && init.rmse.is_some());
        let (id, learned) = &t.controllers[1];
        assert_eq!(*id, ControllerId::LearnedLiteral);
        assert!(learned.diverged && learned.rmse.is_none());
        assert!(learned.record.y.iter().all(|v| v.is_finite()));
    }
    assert_eq!(res.tasks[1].new_from, Some(1001));
    // The paper's settings recommend a constrained fit, never the literal one.
    let recommended = res.recommended.as_ref().unwrap();
    assert_ne!(recommended.id, ControllerId::InitialPid);
    assert!(recommended
        .warnings
        .iter()
        .any(|w| matches!(w, Warning::LiteralUnstable { .. })));
}

#[test]
fn unstable_initial_loop_is_refused() {
    let mut exp = paper_experiment();
    exp.pid = PidGains::new(-5.0, 0.0, 0.0);
    let err = run_experiment(&exp.check().unwrap(), &mut ()).unwrap_err();
    assert!(matches!(err, Error::UnstableLoop { .. }), "{err:?}");
}

/// Every rule is checked once, in `Experiment::check`, and the error names
/// the field by its path in the library's structs.
#[test]
fn check_names_the_field() {
    let mut exp = paper_experiment();
    exp.fit.compare[1].gain_margin_min = Some(0.5);
    let e = exp.check().unwrap_err();
    assert_eq!(
        e.to_string(),
        "fit.compare[1]: invalid gain_margin_min: must be finite and > 1, got 0.5"
    );
    let mut exp = paper_experiment();
    exp.u0 = Some(vec![0.0; 3]);
    assert_eq!(
        exp.check().unwrap_err().to_string(),
        "u0: initial feedforward u_0: expected 1000 entries, found 3"
    );
    let mut exp = paper_experiment();
    exp.constraints = crate::ilc::Constraints::Exact;
    let e = exp.check().unwrap_err();
    assert!(
        e.to_string()
            .starts_with("invalid constraints: Constraints::Exact keeps the drive's limits"),
        "{e}"
    );
}

/// `[fit] nonnegative_gains`: the paper's learned trial asks for a negative
/// Kd (the literal fit's is -5.76); the constrained search keeps every sign
/// and pays for it in the residual.
#[test]
fn nonnegative_gains_keep_every_sign() {
    use crate::fit::{fit_pid_constrained, FitConstraints, FitOptions};
    let mut exp = paper_experiment();
    exp.tasks.clear();
    let res = run_experiment(&exp.clone().check().unwrap(), &mut ()).unwrap();
    let last = &res.solution.last;
    let plant = crate::plant::dc_motor::printed_5_3();
    let fit = |c: FitConstraints| {
        fit_pid_constrained(
            &plant,
            &last.u,
            &last.e,
            exp.pid,
            &c,
            &FitOptions::default(),
        )
        .unwrap()
    };
    let plain = fit(FitConstraints::default());
    let c = FitConstraints {
        nonnegative_gains: true,
        ..Default::default()
    };
    let nonneg = fit(c);
    let g = nonneg.pid.gains;
    assert!(g.kp >= 0.0 && g.ki >= 0.0 && g.kd >= 0.0, "{g:?}");
    assert!(nonneg.pid.max_pole_radius <= 0.995);
    assert!(nonneg.fit.residual_norm >= plain.fit.residual_norm * (1.0 - 1e-12));
    assert_eq!(c.describe(), "spectral radius <= 0.995, gains >= 0");
    assert_eq!(c.label(), "rho0.995_nonneg");
}

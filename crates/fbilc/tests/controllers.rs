//! General controllers and loops (issue 25) against python-control and
//! scipy (`tools/controller_reference.py`): the filtered PID's forms and
//! discretisations, a lead-lag, and IterativeLearningControl2.jl's benchmark
//! loop (a series PID with a filter on a double mass) closed in continuous
//! time or sampled, with the learned signal at the plant input or the
//! setpoint. Every comparison is of impulse responses, so no realisation is
//! assumed.

use fbilc::plant::closed_loop::Injection;
use fbilc::plant::{
    ClosedLoop, ContinuousSs, Controller, Discretisation, Disturbances, Domain, FilteredPid,
    PidForm,
};

const TS: f64 = 0.02;

fn reference(name: &str) -> Vec<f64> {
    let text = include_str!("data/controller_reference.txt");
    let line = text
        .lines()
        .find(|l| l.split_whitespace().next() == Some(name))
        .unwrap_or_else(|| panic!("no reference {name}"));
    line.split_whitespace()
        .skip(1)
        .map(|v| v.parse().unwrap())
        .collect()
}

/// Max relative difference against the reference's largest entry.
fn close(ours: &[f64], theirs: &[f64], tol: f64, what: &str) {
    assert_eq!(ours.len(), theirs.len(), "{what}");
    let scale = theirs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!(
            (a - b).abs() <= tol * scale,
            "{what}[{k}]: {a} vs {b} (scale {scale})"
        );
    }
}

fn pid(form: PidForm) -> FilteredPid {
    let (kp, ki, kd, tf) = match form {
        PidForm::Parallel => (2.0, 1.5, 0.3, 0.05),
        PidForm::Standard => (1.2, 0.8, 0.1, 0.01),
        PidForm::Series => (10.0, 1.0, 1.0, 0.02),
    };
    FilteredPid {
        kp,
        ki,
        kd,
        tf,
        form,
    }
}

#[test]
fn filtered_pid_discretisations_match_python_control() {
    for form in [PidForm::Parallel, PidForm::Standard, PidForm::Series] {
        for method in [
            Discretisation::Zoh,
            Discretisation::Tustin,
            Discretisation::BackwardEuler,
        ] {
            let c = Controller::pid_filtered(pid(form), Domain::Continuous(method), TS).unwrap();
            let h = c.discrete(TS).unwrap().markov(40);
            let name = format!("pid_{}_{}", form.name(), method.name());
            close(&h, &reference(&name), 1e-12, &name);
        }
    }
}

#[test]
fn lead_lag_tustin_matches_python_control() {
    let c = Controller::transfer_function(
        &[5.0, 10.0],
        &[1.0, 20.0],
        Domain::Continuous(Discretisation::Tustin),
        TS,
    )
    .unwrap();
    close(
        &c.discrete(TS).unwrap().markov(40),
        &reference("leadlag_tustin"),
        1e-12,
        "lead-lag",
    );
}

fn double_mass() -> ContinuousSs {
    let (jm, jl, k, c0, c1, c2) = (1.0, 1.0, 100.0, 1.0, 1.0, 1.0);
    ContinuousSs::new(
        &[
            vec![0.0, 1.0, 0.0, 0.0],
            vec![-k / jm, -(c1 + c0) / jm, k / jm, c1 / jm],
            vec![0.0, 0.0, 0.0, 1.0],
            vec![k / jl, c1 / jl, -k / jl, -(c1 + c2) / jl],
        ],
        vec![0.0, 1.0 / jm, 0.0, 0.0],
        vec![1.0, 0.0, 0.0, 0.0],
        0.0,
    )
    .unwrap()
}

fn benchmark_loop(continuous: bool, injection: Injection) -> ClosedLoop {
    let p = double_mass();
    let c = Controller::pid_filtered(
        pid(PidForm::Series),
        Domain::Continuous(Discretisation::Tustin),
        TS,
    )
    .unwrap();
    let cl = ClosedLoop::with_controller(p.c2d_zoh(TS).unwrap(), c)
        .unwrap()
        .with_injection(injection);
    if continuous {
        cl.with_continuous_feedback(p).unwrap()
    } else {
        cl
    }
}

/// The learned path of each loop is python-control's `c2d(feedback(...))`
/// (continuous) or `feedback(c2d(G), c2d(C))` (sampled), and a simulated
/// trial with an impulse as the learned signal is that path.
#[test]
fn benchmark_loops_match_python_control_and_their_simulation() {
    for (continuous, injection, name) in [
        (true, Injection::Input, "continuous_input"),
        (true, Injection::Reference, "continuous_reference"),
        (false, Injection::Input, "sampled_input"),
        (false, Injection::Reference, "sampled_reference"),
    ] {
        let cl = benchmark_loop(continuous, injection);
        cl.require_stable().unwrap();
        let r = reference(name);
        let g = cl.augmented().markov_uff(r.len() - 1);
        close(&g, &r[1..], 1e-10, name);
        // y(t) = sum_j g_{t-j} a(j): an impulse at 0 gives y(k) = g_k.
        let n = r.len() - 1;
        let mut a = vec![0.0; n];
        a[0] = 1.0;
        let rec = cl
            .simulate(&vec![0.0; n + 1], &a, &Disturbances::none())
            .unwrap();
        close(&rec.y[1..], &g, 1e-12, &format!("{name} simulated"));
        // The tracking error stays y_d - y whatever the injection.
        for (e, y) in rec.e.iter().zip(&rec.y) {
            assert_eq!(*e, -y);
        }
    }
}

#[test]
fn loops_refuse_what_they_cannot_be() {
    // An algebraic loop: D_c D_p != 0.
    let p = fbilc::plant::DiscreteSs::new(&[vec![0.5]], vec![1.0], vec![1.0], 0.3, TS).unwrap();
    let c = Controller::transfer_function(&[2.0], &[1.0], Domain::Discrete, TS).unwrap();
    let e = ClosedLoop::with_controller(p, c).unwrap_err().to_string();
    assert!(
        e.starts_with("invalid controller: the loop is algebraic"),
        "{e}"
    );
    // Continuous feedback with the paper's discrete PID.
    let cl = ClosedLoop::new(
        double_mass().c2d_zoh(TS).unwrap(),
        fbilc::plant::PidGains::paper_initial(),
    )
    .unwrap();
    let e = cl
        .with_continuous_feedback(double_mass())
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(
            "invalid feedback: continuous feedback needs a controller given in continuous time"
        ),
        "{e}"
    );
}

/// Algorithm 2 on the sampled benchmark loop (a series filtered PID): the
/// constrained fit over the filtered PIDs with the same `tf` meets its
/// constraints, and the margins the search used (the plant response times
/// the family's basis on the grid) are the loop's own margins, computed
/// from its controller's state space.
#[test]
fn the_filtered_pid_fit_meets_its_constraints_with_the_loops_own_margins() {
    use fbilc::fit::{fit_pid_constrained_on, fit_pid_on, FitConstraints, FitOptions};
    let base = benchmark_loop(false, Injection::Input);
    let initial = base.family_gains().unwrap();
    let n = 250;
    let y_d: Vec<f64> = (0..=n)
        .map(|t| {
            let s = t as f64 / n as f64;
            s * s * (3.0 - 2.0 * s)
        })
        .collect();
    // A feedforward that the PID alone would not produce: the fit is not exact.
    let u_ff: Vec<f64> = (0..n).map(|t| 20.0 * (t as f64 * 0.07).sin()).collect();
    let rec = base.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
    let literal = fit_pid_on(&base, &rec.u, &rec.e).unwrap();
    assert!(literal.relative_residual > 1e-3, "{literal:?}");
    let c = FitConstraints {
        rho_max: 0.995,
        gain_margin_min: Some(2.0),
        phase_margin_min_deg: Some(30.0),
        nonnegative_gains: false,
    };
    let fit =
        fit_pid_constrained_on(&base, &rec.u, &rec.e, initial, &c, &FitOptions::default()).unwrap();
    let cl = base.with_gains(fit.pid.gains).unwrap();
    assert!(cl.max_pole_radius().unwrap() <= 0.995);
    let m = cl.margins().unwrap();
    let f = fit.pid.margins;
    for (a, b) in [
        (m.gain_margin, f.gain_margin),
        (m.phase_margin_deg, f.phase_margin_deg),
        (Some(m.sensitivity_peak), Some(f.sensitivity_peak)),
    ] {
        match (a, b) {
            (Some(a), Some(b)) => assert!((a - b).abs() < 1e-8 * (1.0 + a.abs()), "{m:?} {f:?}"),
            (a, b) => assert_eq!(a, b),
        }
    }
    assert!(
        m.gain_margin
            .is_none_or(|g| g.ln().abs() >= 2f64.ln() - 1e-9),
        "{m:?}"
    );
    assert!(m.phase_margin_deg.is_none_or(|p| p >= 30.0 - 1e-6), "{m:?}");
    // The least-squares objective is no better than the literal fit's.
    assert!(fit.fit.residual_norm >= literal.residual_norm * (1.0 - 1e-12));
}

/// The filtered-PID fit (Algorithm 2 over the filtered PIDs with the same
/// `tf`) equals numpy's least squares on the c2d'd basis responses, for
/// each form's `tf` and each discretisation.
#[test]
fn the_filtered_pid_fit_matches_numpy() {
    use fbilc::fit::fit_pid_on;
    let len = 300;
    let e: Vec<f64> = (0..len)
        .map(|t| {
            let t = t as f64;
            (0.05 * t).sin() + 0.3 * (0.011 * t).cos() + 0.1 * (t as usize % 7) as f64
        })
        .collect();
    let u: Vec<f64> = (0..len)
        .map(|t| {
            let t = t as f64;
            3.0 * (0.02 * t).cos() + 0.5 * (0.31 * t).sin()
        })
        .collect();
    let plant = double_mass().c2d_zoh(TS).unwrap();
    for (name, form) in [
        ("parallel", PidForm::Parallel),
        ("standard", PidForm::Standard),
        ("series", PidForm::Series),
    ] {
        for (method, d) in [
            ("zoh", Discretisation::Zoh),
            ("tustin", Discretisation::Tustin),
            ("backward_euler", Discretisation::BackwardEuler),
        ] {
            let c = Controller::pid_filtered(pid(form), Domain::Continuous(d), TS).unwrap();
            let base = ClosedLoop::with_controller(plant.clone(), c).unwrap();
            let fit = fit_pid_on(&base, &u, &e).unwrap();
            close(
                &fit.gains.to_array(),
                &reference(&format!("fit_{name}_{method}")),
                1e-9,
                &format!("fit {name} {method}"),
            );
        }
    }
}

/// A rig's trial rebuilt from its logged output with the loop's controller
/// (`ClosedLoop::record_from_measured`) is the simulated trial: the
/// controller's output and the total input, at the input and at the setpoint.
#[test]
fn a_trial_rebuilt_from_its_log_is_the_simulated_one() {
    let n = 200;
    let y_d: Vec<f64> = (0..=n).map(|t| (t as f64 * 0.03).sin()).collect();
    let u_ff: Vec<f64> = (0..n).map(|t| 0.5 * (t as f64 * 0.11).cos()).collect();
    for injection in [Injection::Input, Injection::Reference] {
        let cl = benchmark_loop(false, injection);
        let sim = cl.simulate(&y_d, &u_ff, &Disturbances::none()).unwrap();
        let rec = cl.record_from_measured(&y_d, &sim.y, &u_ff).unwrap();
        close(&rec.e, &sim.e, 1e-13, "e");
        close(&rec.u_fb, &sim.u_fb, 1e-12, "u_fb");
        close(&rec.u, &sim.u, 1e-12, "u");
        close(&rec.u_ff, &sim.u_ff, 0.0, "u_ff");
    }
}

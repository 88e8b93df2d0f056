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

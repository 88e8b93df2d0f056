//! Every public function that takes data returns `Err` for bad data, never
//! panics: random lengths, NaN, infinities and huge values (beyond the
//! magnitude bound 1e150) given to each, as a rig driver could.

use fbilc::baselines::{ift_gradient, run_ift, run_pid_ilc, IftSettings, PidIlcSettings};
use fbilc::fit::{best_tracking_pid, fit_pid_constrained, FitConstraints, FitOptions};
use fbilc::fit::{fit_pid, learned_pid_literal};
use fbilc::ilc::LiftedSystem;
use fbilc::ilc::RiccatiNoilc;
use fbilc::ilc::Weight;
use fbilc::ilc::{build_learner, Backend, Learner};
use fbilc::ilc::{run_ilc, SimulatedPlant, TrialPlant};
use fbilc::ilc::{DenseNoilc, NoilcWeights};
use fbilc::linalg::LowerToeplitz;
use fbilc::plant::{dc_motor, ContinuousSs, DiscreteSs};
use fbilc::plant::{ClosedLoop, Disturbances, TrialRecord};
use fbilc::plant::{Pid, PidGains};
use fbilc::robust::{Band, Lambda, UncertainPlant};
use proptest::prelude::*;

/// A value that is ordinary most of the time and hostile otherwise.
fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -10.0..10.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e200),
        1 => Just(-1e160),
        1 => Just(0.0),
    ]
}

fn vector(max: usize) -> impl Strategy<Value = Vec<f64>> {
    proptest::collection::vec(value(), 0..max)
}

fn bad(v: &[f64]) -> bool {
    v.iter().any(|x| !x.is_finite() || x.abs() > 1e150)
}

fn paper_loop() -> ClosedLoop {
    ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap()
}

/// A short reference on the paper's loop, N = 30.
fn y_d() -> Vec<f64> {
    (0..=30).map(|k| (k as f64 * 0.1).sin()).collect()
}

/// A record of a user's TrialPlant, possibly malformed.
struct Hostile(TrialRecord);

impl TrialPlant for Hostile {
    fn n(&self) -> usize {
        30
    }
    fn run_trial(&mut self, _: usize, _: &[f64]) -> fbilc::Result<TrialRecord> {
        Ok(self.0.clone())
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn models(a in vector(5), b in vector(4), c in vector(4), d in value(), ts in value()) {
        let rows: Vec<Vec<f64>> = a.chunks(2).map(|r| r.to_vec()).collect();
        let disc = DiscreteSs::new(&rows, b.clone(), c.clone(), d, ts);
        let cont = ContinuousSs::new(&rows, b.clone(), c.clone(), d);
        if bad(&a) || bad(&b) || bad(&c) || bad(&[d]) {
            prop_assert!(disc.is_err() && cont.is_err());
        }
        if let Ok(cs) = cont {
            let _ = cs.c2d_zoh(ts);
        }
        if let Ok(ds) = disc {
            let _ = ds.markov(10);
            let _ = ds.forced_response(&b);
            let _ = ClosedLoop::new(ds.clone(), PidGains::paper_initial()).and_then(|cl| cl.poles());
            let _ = fbilc::plant::freq::margins(&ds, PidGains::paper_initial());
            let _ = fbilc::baselines::ultimate_gain(&ds);
        }
    }

    #[test]
    fn pid_and_simulation(g in vector(4), u in vector(35), y in vector(35), ts in value()) {
        if g.len() == 3 {
            let gains = PidGains::new(g[0], g[1], g[2]);
            let r = gains.check();
            prop_assert_eq!(r.is_err(), bad(&g));
            let _ = Pid::new(gains, ts);
            let _ = ClosedLoop::new(dc_motor::printed_5_3(), gains);
        }
        let cl = paper_loop();
        let dist = Disturbances { noise: Some(u.clone()), output: Some(y.clone()), input: None };
        let r = cl.simulate(&y, &u, &dist);
        if bad(&y) || bad(&u) || y.len() < 2 || u.len() + 1 != y.len() {
            prop_assert!(r.is_err());
        }
        let _ = SimulatedPlant::new(cl.clone(), y.clone());
        let _ = LiftedSystem::from_loop(&cl, &y);
        let _ = fit_pid(&u, &y, ts);
        let _ = fbilc::plant::freq::bode(&dc_motor::printed_5_3(), PidGains::paper_initial(), &u);
    }

    #[test]
    fn lifted_and_learners(u in vector(35), e in vector(35), w in vector(35), h in vector(35)) {
        let cl = paper_loop();
        let lifted = LiftedSystem::from_loop(&cl, &y_d()).unwrap();
        for r in [lifted.apply(&u), lifted.apply_transpose(&u), lifted.output(&u)] {
            if bad(&u) || u.len() != 30 { prop_assert!(r.is_err()); }
        }
        let _ = LiftedSystem::from_parts(h.clone(), u.clone(), 0.01);
        let t = LowerToeplitz::new(vec![1.0; 30]);
        if u.len() != 30 { prop_assert!(t.apply(&u).is_err() && t.apply_transpose(&u).is_err()); }
        let _ = LowerToeplitz::checked(h.clone());
        let dense = DenseNoilc::new(lifted.clone(), NoilcWeights::paper()).unwrap();
        let ric = RiccatiNoilc::from_loop(&cl, &y_d(), NoilcWeights::paper()).unwrap();
        for r in [dense.update(&u, &e), ric.update(&u, &e)] {
            if bad(&u) || bad(&e) || u.len() != 30 || e.len() != 30 { prop_assert!(r.is_err()); }
        }
        let _ = dense.solve(&u);
        let _ = dense.cost(&e, &u, &w);
        let _ = ric.cost(&e, &u, &w);
        for weight in [Weight::Diagonal(w.clone()), Weight::Scalar(w.first().copied().unwrap_or(1.0))] {
            let _ = weight.validate("Q", 30);
            let _ = weight.apply(&u);
            let _ = weight.quadratic(&u);
            let weights = NoilcWeights { q: weight.clone(), ..NoilcWeights::paper() };
            for b in [Backend::Dense, Backend::Riccati, Backend::Auto] {
                let _ = build_learner(b, &cl, &y_d(), &weights, Some(1 << 30));
            }
            let _ = DenseNoilc::new(lifted.clone(), weights);
        }
        let _ = build_learner(Backend::Auto, &cl, &u, &NoilcWeights::paper(), Some(1 << 30));
    }

    #[test]
    fn runner_against_a_hostile_plant(y in vector(35), e in vector(35), u in vector(35), len_cut in 0usize..32) {
        let cl = paper_loop();
        let learner = DenseNoilc::from_loop(&cl, &y_d(), NoilcWeights::paper()).unwrap();
        let mut good = cl.simulate(&y_d(), &[0.0; 30], &Disturbances::none()).unwrap();
        good.y = y.clone();
        good.e = e.clone();
        good.u = u.clone();
        good.e.truncate(len_cut.max(good.e.len().min(len_cut)));
        let r = run_ilc(&learner, &mut Hostile(good.clone()), vec![0.0; 30], 2, &mut ());
        let ok_shape = [&good.y, &good.e, &good.u].iter().all(|v| v.len() == 31 && !bad(v));
        if !ok_shape { prop_assert!(r.is_err()); }
        let _ = good.check(30);
        let _ = good.lifted_error();
        let _ = learned_pid_literal(&dc_motor::printed_5_3(), &good);
        let _ = run_ilc(&learner, &mut Hostile(good), u.clone(), 1, &mut ());
    }

    #[test]
    fn fits_and_baselines(u in vector(40), e in vector(40), y in vector(40), rho in value()) {
        let plant = dc_motor::printed_5_3();
        let c = FitConstraints { rho_max: rho, ..FitConstraints::default() };
        let opts = FitOptions { ridge: rho, sample_weights: Some(u.clone()) };
        let _ = fit_pid_constrained(&plant, &u, &e, PidGains::paper_initial(), &c, &opts);
        let _ = fit_pid_constrained(&plant, &u, &e, PidGains::paper_initial(), &FitConstraints::default(), &FitOptions::default());
        let r = best_tracking_pid(&paper_loop(), &y, &FitConstraints::default(), &[]);
        if bad(&y) || y.len() < 2 { prop_assert!(r.is_err()); }
        let s = IftSettings { iterations: 1, gamma: rho, lambda: 0.0 };
        let r = run_ift(&paper_loop(), &y, &s);
        if bad(&y) || y.len() < 2 || !(rho.is_finite() && rho > 0.0) { prop_assert!(r.is_err()); }
        let _ = ift_gradient(&paper_loop(), PidGains::paper_initial(), &y, rho);
        let p = PidIlcSettings { q: rho, r: 1.0, r_theta: None, trials: 1 };
        let _ = run_pid_ilc(&paper_loop(), &y, &p);
    }

    #[test]
    fn robustness_helpers(series in proptest::collection::vec(vector(6), 0..4), w in value(), l in vector(35)) {
        let _ = Band::of(&series);
        let _ = UncertainPlant::new(paper_loop(), y_d(), w, Lambda::Diagonal(l.clone()));
        if let Ok(mut p) = UncertainPlant::new(paper_loop(), y_d(), 0.5, Lambda::Diagonal(vec![0.1; 30])) {
            let r = p.run_trial(0, &l);
            if bad(&l) || l.len() != 30 { prop_assert!(r.is_err()); }
        }
        let _ = fbilc::robust::gaussian_noise(w, 5, 1, 2);
        let _ = fbilc::robust::draw_lambda(fbilc::robust::UncertaintyStructure::Causal, 10, w, 1, 2);
    }

    #[test]
    fn actuator_and_constrained_learning(
        hostile in vector(5), u_max in 0.05f64..5.0, rate in prop::option::of(1.0f64..500.0),
        u in prop_oneof![vector(35), proptest::collection::vec(-10.0..10.0f64, 30)],
        e in prop_oneof![vector(35), proptest::collection::vec(-10.0..10.0f64, 30)],
    ) {
        use fbilc::plant::{Actuator, AntiWindup};
        use fbilc::ilc::Constraints;
        // Hostile limits are refused, never a panic.
        let get = |i: usize, d: f64| hostile.get(i).copied().unwrap_or(d);
        let a = Actuator {
            u_min: get(0, -1.0),
            u_max: get(1, 1.0),
            rate_max: hostile.get(2).copied(),
            anti_windup: AntiWindup::BackCalculation { tracking_time: get(3, 0.5) },
        };
        let p = paper_loop().with_actuator(Some(a));
        if bad(&hostile[..hostile.len().min(4)]) { prop_assert!(p.is_err()); }
        let _ = a.at_limit(&u, 0.01, 1e-9);
        let _ = a.violation(&u, 0.01);
        // Sound limits with hostile signals.
        let a = Actuator { u_min: -u_max, u_max, rate_max: rate, anti_windup: AntiWindup::Clamping };
        let cl = paper_loop().with_actuator(Some(a)).unwrap();
        let rec = cl.simulate(&y_d(), &u, &Disturbances::none());
        if bad(&u) || u.len() != 30 { prop_assert!(rec.is_err()); }
        if let Ok(rec) = rec {
            prop_assert!(rec.u_applied.iter().all(|v| v.is_finite() && v.abs() <= u_max));
        }
        let learner = build_learner(Backend::Auto, &cl, &y_d(), &NoilcWeights::paper(), None)
            .and_then(|l| l.with_constraints(Constraints::Exact, &cl, &y_d(), None));
        if let Ok(l) = learner {
            let r = l.update(&u, &e);
            if bad(&u) || bad(&e) || u.len() != 30 || e.len() != 30 { prop_assert!(r.is_err()); }
            if let Ok(next) = r { prop_assert!(next.iter().all(|v| v.is_finite())); }
        }
    }
}

mod recommendation {
    use fbilc::experiment::{
        learn_pids, ControllerId, Experiment, FitSettings, LearnedTrial, Task,
    };
    use fbilc::fit::feedforward::FeedforwardSettings;
    use fbilc::ilc::Backend;
    use fbilc::ilc::NoilcWeights;
    use fbilc::ilc::Weight;
    use fbilc::ilc::{run_ilc, SimulatedPlant};
    use fbilc::plant::reference::{Shape, Trajectory};
    use fbilc::plant::ContinuousSs;
    use fbilc::plant::PidGains;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(6))]

        /// On random stable second-order plants and PIs: the recommended PID
        /// is stable; it meets GM >= 2 and PM >= 30 deg or says it does not;
        /// it never tracks the known task worse than the initial PID unless
        /// a warning says so.
        #[test]
        fn recommended_pid_is_safe_or_says_why(
            wn in 0.5..4.0f64, zeta in 0.2..1.5f64, kp in 0.2..2.0f64, ki in 0.1..1.0f64,
        ) {
            let plant = ContinuousSs::from_tf(&[wn * wn], &[1.0, 2.0 * zeta * wn, wn * wn])
                .unwrap()
                .c2d_zoh(0.02)
                .unwrap();
            let pid = PidGains::new(kp, ki, 0.0);
            let cl = fbilc::plant::ClosedLoop::new(plant.clone(), pid).unwrap();
            prop_assume!(cl.max_pole_radius().unwrap() < 0.999);
            let reference = Trajectory::single(
                3.0,
                Shape::PiecewiseLinear(vec![(0.0, 0.0), (1.5, 1.0), (3.0, 1.0)]),
            )
            .unwrap();
            let exp = Experiment {
                nominal: plant.clone(),
                actual: plant,
                pid,
                actuator: None,
                reference: reference.clone(),
                weights: NoilcWeights { q: Weight::Scalar(1.0), r: Weight::Scalar(0.01), s: Weight::Scalar(0.0) },
                trials: 8,
                u0: None,
                tasks: vec![Task { name: "known".into(), trajectory: reference.clone() }],
                fit: FitSettings::recommended(),
                comparison: None,
                backend: Backend::Auto,
                memory_budget: None,
                feedforward: Some(FeedforwardSettings::default()),
                relearn_tasks: false,
                constraints: fbilc::ilc::Constraints::None,
                guard: fbilc::ilc::guard::GuardSettings::default(),
                law: None,
                controller: None,
                loop_form: Default::default(),
                law_comparison: Vec::new(),
            };
            let y_d = reference.sample(0.02).unwrap();
            let exp = exp.check().unwrap();
            let learner = exp.learner().unwrap();
            let mut rig = SimulatedPlant::new(exp.actual_loop().clone(), y_d.clone()).unwrap();
            let sol = run_ilc(&learner, &mut rig, vec![0.0; 150], exp.trials, &mut ()).unwrap();
            let trial = LearnedTrial { y_d: &y_d, u: &sol.last.u, e: &sol.last.e, u_ff: &sol.last.u_ff, ilc_final_rmse: sol.stats[8].rmse };
            let p = learn_pids(&exp, &trial).unwrap();
            let r = &p.recommended;
            let said = |s: &str| r.warnings.iter().any(|w| w.to_string().contains(s));
            prop_assert!(r.analysis.stable(), "{r:?}");
            let gm_ok = r.analysis.margins.gain_margin.is_none_or(|g| g.ln().abs() >= 2f64.ln() - 1e-9);
            let pm_ok = r.analysis.margins.phase_margin_deg.is_none_or(|p| p >= 30.0 - 1e-6);
            prop_assert!(gm_ok || said("gain margin"), "{r:?}");
            prop_assert!(pm_ok || said("phase margin"), "{r:?}");
            if let (Some(a), Some(b)) = (r.known_task_rmse, r.initial_pid_known_task_rmse) {
                prop_assert!(a <= b || said("worse than the initial PID"), "{r:?}");
            }
            if r.id == ControllerId::InitialPid {
                prop_assert!(!r.warnings.is_empty(), "falling back says why: {r:?}");
            }
        }
    }
}

//! Learning on plants that are not the model (issue 26): the guarded learner
//! ([`fbilc::ilc::guard`]) against plain NOILC on the given model and NOILC
//! that knows the true plant, over 60 trials on the loop of the issue: the
//! model `1/(s^2 + 2 s + 1)` at `Ts = 0.01 s` with the PID (2, 1, 0.1) and an
//! S-curve. `cargo test --release --test robust_learning -- --nocapture`
//! prints the table quoted in docs/robust-learning.md.

use fbilc::ilc::guard::{mean_square, run_guarded, Guard, GuardSettings, ModelMode};
use fbilc::ilc::{build_learner, run_ilc, Backend, NoilcWeights, SimulatedPlant, Weight};
use fbilc::plant::reference::Trajectory;
use fbilc::plant::{ClosedLoop, ContinuousSs, DiscreteSs, Disturbances, PidGains};
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, Normal};

const TS: f64 = 0.01;
const TRIALS: usize = 60;

fn plant(num: &[f64], den: &[f64], delay_s: f64) -> DiscreteSs {
    ContinuousSs::from_tf(num, den)
        .unwrap()
        .c2d_zoh(TS)
        .unwrap()
        .with_input_delay((delay_s / TS).round() as usize)
        .unwrap()
}

fn gains() -> PidGains {
    PidGains::new(2.0, 1.0, 0.1)
}

/// A smooth step 0 -> 1 over 3 s, held to 5 s (N = 500).
fn s_curve() -> Vec<f64> {
    let values: Vec<f64> = (0..=500)
        .map(|k| {
            let x = (k as f64 * TS / 3.0).min(1.0);
            x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
        })
        .collect();
    Trajectory::from_samples(TS, values)
        .unwrap()
        .sample(TS)
        .unwrap()
}

/// Q = 1, R = 0.01 and no S: the error can go to zero on the right model,
/// so what a wrong model costs shows (with the paper's S = 0.01 every
/// learner stops at the error S buys, 0.044 here).
fn weights() -> NoilcWeights {
    NoilcWeights {
        q: Weight::Scalar(1.0),
        r: Weight::Scalar(0.01),
        s: Weight::Scalar(0.0),
    }
}

struct Case {
    name: &'static str,
    actual: DiscreteSs,
    noise: f64,
    wrong: bool,
}

fn cases() -> Vec<Case> {
    let den = [1.0, 2.0, 1.0];
    let w = 2.0 * std::f64::consts::PI * 1.5;
    // The model times a lightly damped mode at 1.5 Hz of unit DC gain.
    let resonant_den = poly_mul(&den, &[1.0, 2.0 * 0.05 * w, w * w]);
    let lag_den = poly_mul(&den, &[0.1, 1.0]);
    vec![
        Case {
            name: "exact model",
            actual: plant(&[1.0], &den, 0.0),
            noise: 0.0,
            wrong: false,
        },
        Case {
            name: "exact model, noise 0.01",
            actual: plant(&[1.0], &den, 0.0),
            noise: 0.01,
            wrong: false,
        },
        Case {
            name: "unmodelled delay 0.2 s",
            actual: plant(&[1.0], &den, 0.2),
            noise: 0.0,
            wrong: true,
        },
        Case {
            name: "gain 2x, noise 0.002",
            actual: plant(&[2.0], &den, 0.0),
            noise: 0.002,
            wrong: true,
        },
        Case {
            name: "resonance 1.5 Hz",
            actual: plant(&[w * w], &resonant_den, 0.0),
            noise: 0.0,
            wrong: true,
        },
        Case {
            name: "drive lag 0.1 s",
            actual: plant(&[1.0], &lag_den, 0.0),
            noise: 0.0,
            wrong: true,
        },
    ]
}

fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut c = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            c[i + j] += x * y;
        }
    }
    c
}

fn noise_of(sigma: f64, n: usize) -> impl FnMut(usize) -> Disturbances {
    move |trial| {
        if sigma == 0.0 {
            return Disturbances::none();
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(26_000 + trial as u64);
        let nd = Normal::new(0.0, sigma).unwrap();
        Disturbances {
            noise: Some((0..n).map(|_| nd.sample(&mut rng)).collect()),
            ..Disturbances::none()
        }
    }
}

struct Outcome {
    true_rmse: Vec<f64>,
    /// Each trial's feedforward run again on the actual loop with no noise:
    /// the error the learned signal itself leaves (equal to `true_rmse`
    /// without noise; with noise, `true_rmse` also holds the loop's fresh
    /// response to each trial's sensor noise, which no learner can remove).
    replay: Vec<f64>,
    warned: Vec<String>,
    reverts: usize,
}

fn run(case: &Case, learn_on: &ClosedLoop, settings: Option<GuardSettings>) -> Outcome {
    run_for(case, learn_on, settings, TRIALS)
}

fn run_for(
    case: &Case,
    learn_on: &ClosedLoop,
    settings: Option<GuardSettings>,
    trials: usize,
) -> Outcome {
    run_weighted(case, learn_on, settings, trials, &weights())
}

fn run_weighted(
    case: &Case,
    learn_on: &ClosedLoop,
    settings: Option<GuardSettings>,
    trials: usize,
    weights: &NoilcWeights,
) -> Outcome {
    let y_d = s_curve();
    let actual = ClosedLoop::new(case.actual.clone(), gains()).unwrap();
    let learner = build_learner(Backend::Dense, learn_on, &y_d, weights, None).unwrap();
    let mut sim = SimulatedPlant::new(actual.clone(), y_d.clone())
        .unwrap()
        .with_disturbances(noise_of(case.noise, y_d.len()));
    let u0 = vec![0.0; y_d.len() - 1];
    let mut replay = Vec::new();
    let mut observe = |_: &fbilc::ilc::TrialStats, rec: &fbilc::plant::TrialRecord| {
        let quiet = actual
            .simulate(&y_d, &rec.u_ff, &Disturbances::none())
            .unwrap();
        replay.push(mean_square(&quiet.e).sqrt());
    };
    match settings {
        None => {
            let sol = run_ilc(&learner, &mut sim, u0, trials, &mut observe).unwrap();
            Outcome {
                true_rmse: sol.stats.iter().map(|s| s.rmse_true).collect(),
                replay,
                warned: vec![],
                reverts: 0,
            }
        }
        Some(s) => {
            let guard = Guard::new(&learner, learn_on, s);
            let (sol, checks, state) =
                run_guarded(&guard, &mut sim, u0, trials, &mut observe).unwrap();
            Outcome {
                true_rmse: sol.stats.iter().map(|s| s.rmse_true).collect(),
                replay,
                warned: checks
                    .iter()
                    .filter_map(|c| c.given.filter(|g| g.warns))
                    .filter_map(|g| g.kind.map(|k| k.describe(TS)))
                    .collect(),
                reverts: state.reverts,
            }
        }
    }
}

fn best(x: &[f64]) -> f64 {
    x.iter().copied().fold(f64::INFINITY, f64::min)
}

#[test]
fn the_guarded_learner_never_ends_worse_and_names_the_mismatch() {
    let model = ClosedLoop::new(plant(&[1.0], &[1.0, 2.0, 1.0], 0.0), gains()).unwrap();
    println!(
        "| case | trial 0 | plain NOILC final | guarded best | guarded final | true-model NOILC final | reverts | warnings |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut failures = Vec::new();
    for case in cases() {
        let plain = run(&case, &model, None);
        let guarded = run(&case, &model, Some(GuardSettings::default()));
        let actual = ClosedLoop::new(case.actual.clone(), gains()).unwrap();
        let truth = run(&case, &actual, None);
        // What is compared is the error the learned feedforward leaves
        // (`replay`; with noise, the trial's own error also holds the
        // loop's response to that trial's noise, the second figure).
        let g = &guarded.replay;
        let fin = *g.last().unwrap();
        let t_fin = *truth.replay.last().unwrap();
        let first_warning = guarded
            .warned
            .first()
            .cloned()
            .unwrap_or_else(|| "none".into());
        let with_noise = |o: &Outcome, v: f64| {
            if case.noise > 0.0 {
                format!("{v:.3e} ({:.3e})", o.true_rmse.last().unwrap())
            } else {
                format!("{v:.3e}")
            }
        };
        println!(
            "| {} | {:.3e} | {} | {:.3e} | {} | {} | {} | {} ({} trials) |",
            case.name,
            g[0],
            with_noise(&plain, *plain.replay.last().unwrap()),
            best(g),
            with_noise(&guarded, fin),
            with_noise(&truth, t_fin),
            guarded.reverts,
            first_warning,
            guarded.warned.len()
        );
        if case.noise == 0.0 {
            assert_eq!(guarded.replay, guarded.true_rmse, "{}", case.name);
        }
        if fin > 1.1 * best(g) {
            failures.push(format!(
                "{}: final {fin:e} > 1.1 x best {:e}",
                case.name,
                best(g)
            ));
        }
        if fin > 2.0 * t_fin {
            failures.push(format!(
                "{}: final {fin:e} > 2 x true-model NOILC {t_fin:e}",
                case.name
            ));
        }
        if case.wrong == guarded.warned.is_empty() {
            failures.push(format!("{}: warnings {:?}", case.name, guarded.warned));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The corrected loop's Markov parameters from the plant's, with no
/// correction, are the model's own (`P0 / (1 + C P0)` by recursion against
/// the state-space lifting).
#[test]
fn the_loop_recursion_equals_the_lifted_model() {
    for delay in [0.0, 0.05] {
        let p = plant(&[1.0], &[1.0, 2.0, 1.0], delay);
        let cl = ClosedLoop::new(p.clone(), gains()).unwrap();
        let n = 400;
        let r = cl.relative_degree(n).unwrap();
        let lifted = cl.augmented().shifted(r).markov_uff(n - r + 1);
        let g = fbilc::ilc::guard::closed_loop_markov(&p.markov(n + 1), gains(), TS);
        let scale = lifted.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in g[r..].iter().zip(&lifted) {
            assert!((a - b).abs() <= 1e-12 * scale, "{a} vs {b}");
        }
    }
}

/// The safeguard alone, on the given model, keeps the delay case from
/// running away (plain NOILC's error grows without end there).
#[test]
fn the_safeguard_alone_stops_the_delay_case_growing() {
    let model = ClosedLoop::new(plant(&[1.0], &[1.0, 2.0, 1.0], 0.0), gains()).unwrap();
    let case = &cases()[2];
    let settings = GuardSettings {
        model: ModelMode::Given,
        ..GuardSettings::default()
    };
    let plain = run_for(case, &model, None, 300);
    let guarded = run_for(case, &model, Some(settings), 300);
    let (p, g) = (&plain.true_rmse, &guarded.true_rmse);
    println!(
        "plain best {:e} final {:e}; guarded best {:e} final {:e}, {} reverts",
        best(p),
        p[300],
        best(g),
        g[300],
        guarded.reverts
    );
    assert!(*g.last().unwrap() <= 1.1 * best(g), "{g:?}");
    assert!(guarded.reverts > 0);
}

/// The set bound of (4.26) bounds the condition of every draw of the set
/// (`||Lambda|| <= 0.6`, `w = 0.5`), for both structures and for
/// `Lambda = -0.6 I` (a sufficient bound: the triangle inequality's slack
/// is at most the factor between `beta + b` and `sqrt(beta^2 + b^2)`).
#[test]
fn the_set_bound_covers_every_draw() {
    use fbilc::ilc::{DenseNoilc, Learner, LiftedSystem};
    use fbilc::robust::{draw_lambda, robust_conditions, set_bound, Lambda, UncertaintyStructure};
    let model = ClosedLoop::new(plant(&[1.0], &[1.0, 2.0, 1.0], 0.0), gains()).unwrap();
    let y_d: Vec<f64> = s_curve().into_iter().take(201).collect();
    let (w, ln, r, sw) = (0.5, 0.6, 0.01, 0.001);
    let weights = NoilcWeights {
        q: Weight::Scalar(1.0),
        r: Weight::Scalar(r),
        s: Weight::Scalar(sw),
    };
    let d = DenseNoilc::new(LiftedSystem::from_loop(&model, &y_d).unwrap(), weights).unwrap();
    let ev = d
        .gtqg()
        .self_adjoint_eigenvalues(faer::Side::Lower)
        .unwrap();
    let a_max = ev.iter().copied().fold(0.0f64, f64::max);
    let bound = set_bound(d.beta().unwrap(), w, ln, a_max, r, sw);
    let mut worst = 0.0f64;
    for structure in [UncertaintyStructure::Diagonal, UncertaintyStructure::Causal] {
        for run in 0..8 {
            let l = draw_lambda(structure, d.n(), ln, 7, run).unwrap();
            let c = robust_conditions(&d, w, &l).unwrap().c426;
            assert!(c <= bound * (1.0 + 1e-9), "{c} > {bound}");
            worst = worst.max(c);
        }
    }
    let c = robust_conditions(&d, w, &Lambda::Diagonal(vec![-ln; d.n()]))
        .unwrap()
        .c426;
    assert!(
        c <= bound * (1.0 + 1e-9),
        "{c} vs {bound} (draws up to {worst})"
    );
    // The set bound is not vacuous here: a draw reaches 3/4 of it.
    assert!(worst >= 0.75 * bound, "{worst} vs {bound}");
}

/// Item 4: on the exact model with a noisy sensor (sigma = 0.01), averaging
/// the repeating error over the trials at the noise floor keeps the
/// feedforward from taking up each trial's noise: after 60 trials what the
/// noise adds to the error the feedforward leaves is at most 0.6 times what
/// it adds under constant-gain NOILC, and the trials' own
/// true error (the loop's fresh response to the noise included) is lower
/// on average over trials 41-60, for every R from the paper's to 1e-4.
#[test]
fn the_decreasing_gain_averages_the_noise_out() {
    let model = ClosedLoop::new(plant(&[1.0], &[1.0, 2.0, 1.0], 0.0), gains()).unwrap();
    let case = &cases()[1];
    let tail = |x: &[f64]| (x[41..].iter().map(|v| v * v).sum::<f64>() / 20.0).sqrt();
    println!(
        "| R | S | feedforward's error after 60 trials, constant / decreasing | trial error, RMS over trials 41-60, constant / decreasing | noise-free NOILC |"
    );
    println!("|---|---|---|---|---|");
    for (r, s) in [(0.1, 0.01), (0.01, 0.0), (1e-3, 0.0), (1e-4, 0.0)] {
        let w = NoilcWeights {
            q: Weight::Scalar(1.0),
            r: Weight::Scalar(r),
            s: Weight::Scalar(s),
        };
        let constant = GuardSettings {
            decreasing_gain: false,
            ..GuardSettings::default()
        };
        let c = run_weighted(case, &model, Some(constant), TRIALS, &w);
        let d = run_weighted(case, &model, Some(GuardSettings::default()), TRIALS, &w);
        let quiet = Case {
            noise: 0.0,
            ..cases().swap_remove(0)
        };
        let q = run_weighted(&quiet, &model, None, TRIALS, &w);
        let (cf, df, qf) = (c.replay[TRIALS], d.replay[TRIALS], q.replay[TRIALS]);
        // What the noise added to the feedforward's error, over the
        // noise-free learner's.
        let excess = |v: f64| (v * v - qf * qf).max(0.0).sqrt();
        println!(
            "| {r} | {s} | {cf:.3e} / {df:.3e} (noise's part {:.2e} / {:.2e}) | {:.3e} / {:.3e} | {qf:.3e} |",
            excess(cf),
            excess(df),
            tail(&c.true_rmse),
            tail(&d.true_rmse),
        );
        // With the paper's S the converged error is S's, far above the
        // noise: the two agree to 1 %.
        if s > 0.0 {
            assert!((df - cf).abs() <= 0.01 * cf, "R {r}: {df:e} vs {cf:e}");
        } else {
            assert!(excess(df) <= 0.6 * excess(cf), "R {r}: {df:e} vs {cf:e}");
            assert!(tail(&d.true_rmse) < 0.9 * tail(&c.true_rmse), "R {r}");
        }
    }
}

/// The frequency-domain condition from a measured response is the long-trial
/// limit of the lifted one: with the actual plant measured exactly (no
/// radius), its largest factor equals the 2-norm of the lifted iteration
/// matrix `M^-1 (R - G^T Q (G_t - G))` of (4.29) on a long trial.
#[test]
fn the_frequency_condition_is_the_lifted_one_on_a_long_trial() {
    use fbilc::ilc::{DenseNoilc, LiftedSystem};
    use fbilc::plant::freq::plant_response;
    use fbilc::robust::{LoopSet, MeasuredResponse};
    let model = ClosedLoop::new(plant(&[1.0], &[1.0, 2.0, 1.0], 0.0), gains()).unwrap();
    let actual = plant(&[1.3], &[1.0, 2.0, 1.0], 0.03);
    let (q, r, s) = (1.0, 0.05, 0.001);
    let n = 1500;
    let y_d = vec![0.0; n + 1];
    let w = NoilcWeights {
        q: Weight::Scalar(q),
        r: Weight::Scalar(r),
        s: Weight::Scalar(s),
    };
    let d = DenseNoilc::from_loop(&model, &y_d, w).unwrap();
    let rd = d.lifted().relative_degree();
    let gt = fbilc::ilc::guard::closed_loop_markov(&actual.markov(n + 1), gains(), TS);
    let gt = LiftedSystem::from_window(gt[rd..].to_vec(), rd, TS).unwrap();
    let (g, gt) = (d.lifted().dense(), gt.dense());
    let m = d.gtqg() + faer::Mat::<f64>::identity(g.nrows(), g.ncols()) * (r + s);
    let rhs = faer::Mat::<f64>::identity(g.nrows(), g.ncols()) * r - g.transpose() * (&gt - &g) * q;
    let t = faer::linalg::solvers::Solve::solve(&m.partial_piv_lu(), &rhs);
    let lifted = t.singular_values().unwrap()[0];
    let f: Vec<f64> = (1..=4900).map(|k| 0.01 * k as f64).collect();
    let p: Vec<_> = f
        .iter()
        .map(|f| plant_response(&actual, 2.0 * std::f64::consts::PI * f))
        .collect();
    let re: Vec<f64> = p.iter().map(|p| p.re).collect();
    let im: Vec<f64> = p.iter().map(|p| p.im).collect();
    let meas = MeasuredResponse::new(f, &re, &im, vec![0.0; re.len()]).unwrap();
    let cond = LoopSet::new(&model, &meas)
        .unwrap()
        .condition(q, r, s)
        .unwrap();
    println!(
        "lifted {lifted}, frequency {} at {} Hz",
        cond.sup, cond.worst_f_hz
    );
    assert!(
        (lifted - cond.sup).abs() <= 1e-3 * cond.sup,
        "{lifted} vs {}",
        cond.sup
    );
}

/// `model = "identified"` in the library: two excitation trials (+-0.5
/// PRBS) on the plant behind 0.2 s of delay with sensor noise 0.002 give a
/// realisation (the delay found to within the taps the noise hides), and
/// the default guard learning on it ends
/// within 2x of NOILC that knows the true plant and at most 1.1x its best.
#[test]
fn a_plant_identified_from_noisy_excitation_trials_learns_like_the_true_one() {
    use fbilc::ilc::excite::{excitation, identify_plant, realise};
    let case = Case {
        noise: 0.002,
        ..cases().swap_remove(2)
    };
    let actual = ClosedLoop::new(case.actual.clone(), gains()).unwrap();
    let y_d = s_curve();
    let n = y_d.len() - 1;
    let mut trials = Vec::new();
    for k in 0..2u64 {
        let a = excitation(n, 0.5, k).unwrap();
        let dist = noise_of(case.noise, n + 1)(1000 + k as usize);
        let rec = actual.simulate(&y_d, &a, &dist).unwrap();
        trials.push((rec.u_applied, rec.y_measured));
    }
    let pairs: Vec<(&[f64], &[f64])> = trials
        .iter()
        .map(|(u, y)| (u.as_slice(), y.as_slice()))
        .collect();
    let id = identify_plant(&pairs, 1000).unwrap().unwrap();
    let r = realise(&id.markov, &id.std, TS).unwrap();
    let model = r.model.with_input_delay(r.delay).unwrap();
    let learn_on = ClosedLoop::new(model, gains()).unwrap();
    let guarded = run(&case, &learn_on, Some(GuardSettings::default()));
    let truth = run(&case, &actual, None);
    let (g, t) = (&guarded.replay, truth.replay[TRIALS]);
    println!(
        "identified: delay {} order {} misfit {:.2e}; trial 0 {:.3e}, best {:.3e}, final {:.3e}, true-model NOILC {t:.3e}",
        r.delay, r.order, r.misfit, g[0], best(g), g[TRIALS]
    );
    // The plant's first taps after the delay rise as t^2: a few are within
    // the noise of zero and join the delay.
    assert!((20..=25).contains(&r.delay), "{}", r.delay);
    assert!(g[TRIALS] <= 1.1 * best(g), "{g:?}");
    assert!(g[TRIALS] <= 2.0 * t, "{} vs {t}", g[TRIALS]);
}

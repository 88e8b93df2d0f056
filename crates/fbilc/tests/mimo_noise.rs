//! The sensor-noise study on several axes (`fbilc::robust::mimo_noise`):
//! zero noise is the nominal run bit for bit, the noise is seeded per run
//! and trial (independent of the number of runs and threads, and rebuilt
//! here from the generator directly), learning under noise reaches the
//! noise floor on a plant that is not its model, and bad settings are named.

use fbilc::experiment::mimo::{MimoBackend, MimoExperiment, TrialErrors};
use fbilc::fit::decentralised::AxisLimits;
use fbilc::ilc::mimo::controller::MimoController;
use fbilc::ilc::mimo::{DecentralisedLoop, MimoWeights};
use fbilc::plant::mimo::MimoSs;
use fbilc::plant::PidGains;
use fbilc::robust::mimo_noise::{run_mimo_noise, MimoNoiseStudy};
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, Normal};

/// Two carts on a spring (configs/examples/two-carts.toml), cart 1 of mass
/// `m1` and a spring of stiffness `k`, at Ts = 0.05 s.
fn carts(m1: f64, k: f64) -> MimoSs {
    MimoSs::new(
        &[
            vec![0.0, 1.0, 0.0, 0.0],
            vec![-k / m1, -0.1 / m1, k / m1, 0.0],
            vec![0.0, 0.0, 0.0, 1.0],
            vec![2.0 * k, 0.0, -2.0 * k, -0.2],
        ],
        &[
            vec![0.0, 0.0],
            vec![1.0 / m1, 0.0],
            vec![0.0, 0.0],
            vec![0.0, 2.0],
        ],
        &[vec![1.0, 0.0, 0.0, 0.0], vec![0.0, 0.0, 1.0, 0.0]],
        &[vec![0.0; 2], vec![0.0; 2]],
        None,
    )
    .unwrap()
    .c2d_zoh(0.05)
    .unwrap()
}

/// The carts move against each other on smooth half sines.
fn moves(n: usize) -> Vec<Vec<f64>> {
    (0..=n)
        .map(|t| {
            let s = (std::f64::consts::PI * t as f64 / n as f64).sin();
            vec![0.3 * s * s, -0.2 * s * s]
        })
        .collect()
}

/// The learner's model is the nominal carts; the trials run on carts whose
/// first cart is 20 % heavier and whose spring is 25 % stiffer.
fn experiment(trials: usize) -> MimoExperiment {
    MimoExperiment {
        model: carts(1.0, 2.0),
        actual: Some(carts(1.2, 2.5)),
        controller: MimoController::pids(&[
            PidGains::new(20.0, 5.0, 2.0),
            PidGains::new(10.0, 2.0, 1.0),
        ]),
        reference: moves(120),
        trials,
        backend: MimoBackend::Dense,
        weights: MimoWeights::per_axis(&[1.0, 1.0], &[1e-4, 1e-4], &[0.0, 0.0]),
        fit_limits: AxisLimits::default(),
        tasks: Vec::new(),
        max_dense_entries: usize::MAX,
        limits: None,
        constrained: false,
        safeguard: true,
    }
}

fn study(std: [f64; 2], runs: usize) -> MimoNoiseStudy {
    MimoNoiseStudy {
        std: std.to_vec(),
        seed: 11,
        runs,
    }
}

/// Noise of standard deviation zero is the nominal learning run: every
/// run's measured and true RMSE are its trials', bit for bit.
#[test]
fn zero_noise_is_the_nominal_run() {
    let e = experiment(6);
    let res = e.run().unwrap();
    let nominal: Vec<f64> = res.trials.iter().map(|t| t.rmse).collect();
    let noise = run_mimo_noise(&e, &study([0.0, 0.0], 2)).unwrap();
    for r in 0..2 {
        assert_eq!(noise.rmse[r], nominal, "run {r}");
        assert_eq!(noise.rmse_true[r], nominal, "run {r}");
        assert_eq!(noise.returns[r], res.safeguard_notes.len());
    }
    assert_eq!(noise.band_true.mean, nominal);
    assert_eq!(noise.noise_estimate.as_ref().unwrap().len(), 2);
}

/// Run `r`, trial `k` draws from stream `(r << 32) | k` of the seed, one
/// standard normal per output per sample, time-major: trial 0 of run 1
/// rebuilt from the generator directly (the PIDs acting on `y_d - n`, no
/// feedforward yet) is the study's, bit for bit. Run 0 does not depend on
/// how many runs there are, and nothing on the number of threads.
#[test]
fn the_noise_is_seeded_per_run_and_trial() {
    let sigma = [2e-3, 4e-3];
    let e = experiment(3);
    let three = run_mimo_noise(&e, &study(sigma, 3)).unwrap();
    let one = run_mimo_noise(&e, &study(sigma, 1)).unwrap();
    assert_eq!(one.rmse[0], three.rmse[0]);
    assert_eq!(one.rmse_true[0], three.rmse_true[0]);
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| run_mimo_noise(&e, &study(sigma, 3)).unwrap());
    assert_eq!(single.rmse, three.rmse);
    assert_eq!(single.rmse_true, three.rmse_true);
    assert_ne!(three.rmse[0], three.rmse[1]);

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    rng.set_stream(1 << 32);
    let normal = Normal::new(0.0, 1.0).unwrap();
    let y_d = moves(120);
    let seen: Vec<Vec<f64>> = y_d
        .iter()
        .map(|row| {
            row.iter()
                .zip(sigma)
                .map(|(r, s)| r - s * normal.sample(&mut rng))
                .collect()
        })
        .collect();
    let lp = DecentralisedLoop::with_controller(&carts(1.2, 2.5), e.controller.clone()).unwrap();
    let rec = lp.simulate(&seen, &vec![vec![0.0; 2]; 120]).unwrap();
    let truth: Vec<Vec<f64>> = y_d
        .iter()
        .zip(&rec.y)
        .map(|(a, b)| vec![a[0] - b[0], a[1] - b[1]])
        .collect();
    assert_eq!(three.rmse[1][0], TrialErrors::of(&rec.e).rmse);
    assert_eq!(three.rmse_true[1][0], TrialErrors::of(&truth).rmse);
    // The measured error is the true one less the noise.
    for t in 0..=120 {
        for i in 0..2 {
            let n = y_d[t][i] - seen[t][i];
            assert!((rec.e[t][i] - (truth[t][i] - n)).abs() < 1e-15);
        }
    }
}

/// On a plant that is not its model, with sensor noise, learning still
/// takes the true error from the initial PIDs' down to near the noise floor
/// in every run, and the safeguard's noise estimate is each sensor's sigma.
#[test]
fn learning_under_noise_reaches_the_noise_floor() {
    let sigma = [2e-3, 4e-3];
    let e = experiment(12);
    let res = e.run().unwrap();
    let nominal_last = res.trials.last().unwrap().rmse;
    let r = run_mimo_noise(&e, &study(sigma, 6)).unwrap();
    let last = r.band_true.mean.len() - 1;
    assert!(
        r.band_true.max[last] < 0.1 * r.band_true.min[0],
        "{:?}",
        r.band_true
    );
    // Noise costs tracking: the noise-free run learns further.
    assert!(r.band_true.mean[last] > nominal_last, "{nominal_last}");
    let est = r.noise_estimate.unwrap();
    for i in 0..2 {
        assert!((est[i] / sigma[i] - 1.0).abs() < 0.2, "{est:?}");
    }
}

#[test]
fn bad_noise_settings_are_named() {
    let e = experiment(2);
    let cases = [
        (
            study([1e-3, 1e-3], 1).std.repeat(2),
            1,
            "invalid noise std: 4 values for the plant's 2 outputs",
        ),
        (
            vec![1e-3, -1.0],
            1,
            "invalid noise std: output 1: must be finite and >= 0, got -1",
        ),
        (
            vec![1e-3, f64::NAN],
            1,
            "output 1: must be finite and >= 0, got NaN",
        ),
        (vec![1e-3, 1e-3], 0, "runs"),
    ];
    for (std, runs, want) in cases {
        let err = run_mimo_noise(&e, &MimoNoiseStudy { std, seed: 1, runs })
            .unwrap_err()
            .to_string();
        assert!(err.contains(want), "{err}");
    }
}

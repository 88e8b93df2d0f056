//! Kernel benchmarks (divan): the two NOILC backends' set-up and per-trial
//! update, the Toeplitz Gram matrix, and one simulated trial, on the paper's
//! motor loop. Run: `cargo bench -p fbilc --bench kernels`.
use fbilc::ilc::RiccatiNoilc;
use fbilc::prelude::*;

fn main() {
    divan::main();
}

fn problem(n: usize) -> (ClosedLoop, Vec<f64>) {
    let t = n as f64 * 0.01;
    let y_d = Trajectory::single(
        t,
        Shape::Parabola {
            amplitude: 125.0 / (t * t),
            period: t,
        },
    )
    .unwrap()
    .sample(0.01)
    .unwrap();
    (
        ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap(),
        y_d,
    )
}

#[divan::bench(args = [250, 1000, 2000])]
fn dense_setup(bencher: divan::Bencher, n: usize) {
    let (cl, y_d) = problem(n);
    let lifted = LiftedSystem::from_loop(&cl, &y_d).unwrap();
    bencher.bench(|| DenseNoilc::new(lifted.clone(), NoilcWeights::paper()).unwrap());
}

#[divan::bench(args = [250, 1000, 2000])]
fn dense_update(bencher: divan::Bencher, n: usize) {
    let (cl, y_d) = problem(n);
    let l = DenseNoilc::new(
        LiftedSystem::from_loop(&cl, &y_d).unwrap(),
        NoilcWeights::paper(),
    )
    .unwrap();
    let u = vec![0.1; n];
    let e = vec![0.2; n];
    bencher.bench(|| {
        l.update(divan::black_box(&u), divan::black_box(&e))
            .unwrap()
    });
}

#[divan::bench(args = [1000, 100_000])]
fn riccati_setup(bencher: divan::Bencher, n: usize) {
    let (cl, _) = problem(n);
    let sys = cl.augmented();
    bencher.bench(|| RiccatiNoilc::new(&sys, n, NoilcWeights::paper()).unwrap());
}

#[divan::bench(args = [1000, 100_000])]
fn riccati_update(bencher: divan::Bencher, n: usize) {
    let (cl, _) = problem(n);
    let l = RiccatiNoilc::new(&cl.augmented(), n, NoilcWeights::paper()).unwrap();
    let u = vec![0.1; n];
    let e = vec![0.2; n];
    bencher.bench(|| {
        l.update(divan::black_box(&u), divan::black_box(&e))
            .unwrap()
    });
}

#[divan::bench(args = [1000, 2000])]
fn toeplitz_gram(bencher: divan::Bencher, n: usize) {
    let h: Vec<f64> = (0..n).map(|i| 0.02 * 0.999f64.powi(i as i32)).collect();
    bencher.bench(|| fbilc::ilc::dense::toeplitz_gram(divan::black_box(&h), 1.0));
}

#[divan::bench(args = [1000, 100_000])]
fn simulate_trial(bencher: divan::Bencher, n: usize) {
    let (cl, y_d) = problem(n);
    let u = vec![0.0; n];
    bencher.bench(|| cl.simulate(&y_d, &u, &Disturbances::none()).unwrap());
}

/// One trial pair's identification (issue 26): the pair's correlations
/// (`O(N L)`) and the marginal-likelihood estimate (`O(L^3)` per `lambda`,
/// independent of `N`), `L = 250` taps.
#[divan::bench(args = [1000, 100_000])]
fn identify_pair(bencher: divan::Bencher, n: usize) {
    use fbilc::ilc::identify::ImpulseEstimator;
    let x: Vec<f64> = (0..n)
        .map(|t| ((t * 7919) % 1013) as f64 / 1013.0 - 0.5)
        .collect();
    let h: Vec<f64> = (0..250).map(|i| 0.2 * 0.97f64.powi(i)).collect();
    let y = fbilc::linalg::causal_convolution(&h, &x);
    let mut prior = vec![0.0; 250];
    prior[0] = 1.0;
    bencher.bench(|| {
        let mut est = ImpulseEstimator::new(prior.clone()).unwrap();
        est.add_pair(divan::black_box(&x), divan::black_box(&y))
            .unwrap();
        est.estimate().unwrap()
    });
}

//! beta and cond(G_d) of the paper's loop by counting (fbilc::ilc::convergence) at
//! trial lengths up to 10^6, with time and sweeps:
//! `cargo run --release --example spectrum_scale [N ...]`.

use fbilc::experiment::paper_experiment;
use fbilc::ilc::convergence::CountedLoop;
use fbilc::linalg::inertia::TOL;
use fbilc::plant::ClosedLoop;
use std::time::Instant;

fn main() {
    let exp = paper_experiment();
    let cl = ClosedLoop::new(exp.nominal.clone(), exp.pid).expect("the paper's loop");
    let ns: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("N"))
        .collect();
    let ns = if ns.is_empty() {
        vec![1_000, 10_000, 100_000, 1_000_000]
    } else {
        ns
    };
    println!(
        "{:>9} {:>12} {:>10} {:>14} {:>10} {:>8}",
        "N", "beta", "sweeps", "cond(G_d)", "sweeps", "seconds"
    );
    for n in ns {
        let y_d = vec![0.0; n + 1];
        let t = Instant::now();
        let sys = CountedLoop::from_loop(&cl, &y_d).expect("lifted");
        let sp = sys.spectrum(&exp.weights, TOL);
        let secs = t.elapsed().as_secs_f64();
        let (b, c) = (sp.beta.expect("beta"), sp.cond.expect("cond"));
        println!(
            "{n:>9} {:>12.9} {:>10} {:>14.6e} {:>10} {secs:>8.3}",
            b.value(),
            b.sweeps,
            c.value(),
            c.sweeps
        );
    }
}

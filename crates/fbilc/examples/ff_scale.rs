//! Times the learned-feedforward fit at a long trial (issue 12 / 15).
use fbilc::fit::feedforward::{fit_feedforward, FeedforwardSettings, FitData, TrialData};
use std::time::Instant;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let x: Vec<f64> = (0..=n)
        .map(|t| (t as f64 * 0.003).sin() * 10.0 + (t as f64 * 0.0007).cos())
        .collect();
    let mut w = vec![0.0; n];
    for t in 0..n {
        let prev = if t > 0 { w[t - 1] } else { 0.0 };
        w[t] = 0.9 * prev + 2.0 * x[(t + 1).min(n)] - 1.5 * x[t];
    }
    let data = TrialData {
        y_d: &x,
        y: &x,
        u: &w,
        u_ff: &w,
        ts: 0.01,
    };
    let s = FeedforwardSettings {
        data: Some(FitData::Measured),
        ..FeedforwardSettings::default()
    };
    let t0 = Instant::now();
    let f = fit_feedforward(&data, 1, &s).unwrap();
    println!(
        "N = {n}: {} in {:.3} s ({} candidates)",
        f.feedforward.structure.describe(),
        t0.elapsed().as_secs_f64(),
        f.candidates.len()
    );
}

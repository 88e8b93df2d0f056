//! `fbilc bench --mimo`: the cost of MIMO NOILC (issue 28) on two axes,
//! the two carts of `configs/examples/two-carts.toml` (Ts = 0.01 s, one PID
//! per cart): the dense backend's set-up (block-Toeplitz model and the
//! Cholesky factor of `M`) and update where it can be formed, the Riccati
//! backend's set-up and update at every `N`, their largest relative
//! difference where both run, and the process's peak resident memory.
//! Each update time is the best of three. `--per-sample-weights` times
//! coupled weights that vary with the sample (`Q_t`, `R_t` one matrix per
//! lifted sample, [`per_sample_weights`]) instead of one value per axis.

use crate::bench_law::best_of_3;
use anyhow::{bail, Result};
use fbilc::ilc::mimo::riccati::MimoRiccati;
use fbilc::ilc::mimo::{BlockWeight, DecentralisedLoop, MimoLearner, MimoNoilc, MimoWeights};
use fbilc::plant::mimo::MimoSs;
use fbilc::plant::PidGains;
use serde::Serialize;
use std::time::Instant;

/// The largest `N` the dense backend is timed at (`2N x 2N` model).
pub const DENSE_MAX_N: usize = 2000;

/// One `N`.
#[derive(Serialize)]
pub struct MimoCost {
    pub n: usize,
    pub dense_setup_s: Option<f64>,
    pub dense_update_s: Option<f64>,
    pub riccati_setup_s: f64,
    pub riccati_update_s: f64,
    /// Bytes the Riccati recursion keeps.
    pub riccati_bytes: usize,
    /// `max |dense - riccati| / max |dense|` of one update.
    pub max_rel_diff: Option<f64>,
    /// Peak resident memory of the process so far (VmHWM), MiB.
    pub peak_rss_mib: Option<f64>,
}

fn two_carts() -> Result<DecentralisedLoop> {
    let a = vec![
        vec![0.0, 1.0, 0.0, 0.0],
        vec![-2.0, -0.1, 2.0, 0.0],
        vec![0.0, 0.0, 0.0, 1.0],
        vec![4.0, 0.0, -4.0, -0.2],
    ];
    let b = vec![
        vec![0.0, 0.0],
        vec![1.0, 0.0],
        vec![0.0, 0.0],
        vec![0.0, 2.0],
    ];
    let c = vec![vec![1.0, 0.0, 0.0, 0.0], vec![0.0, 0.0, 1.0, 0.0]];
    let plant = MimoSs::new(&a, &b, &c, &[vec![0.0; 2], vec![0.0; 2]], None)?.c2d_zoh(0.01)?;
    Ok(DecentralisedLoop::new(
        &plant,
        &[PidGains::new(20.0, 5.0, 4.0), PidGains::new(10.0, 2.0, 2.0)],
    )?)
}

/// Coupled weights that vary with the sample: `Q_t = w_t [[1, 0.3], [0.3,
/// 1]]` (zero over the first tenth of the trial, a settling window) and
/// `R_t = 1e-4 (1 + 0.3 cos(t / 100)) [[1, 0.4], [0.4, 1]]`, `S = 0`.
pub fn per_sample_weights(n: usize) -> Result<MimoWeights> {
    let q: Vec<Vec<Vec<f64>>> = (0..n)
        .map(|t| {
            let w = if t < n / 10 {
                0.0
            } else {
                1.0 + 0.5 * (t as f64 * 1e-3).sin()
            };
            vec![vec![w, 0.3 * w], vec![0.3 * w, w]]
        })
        .collect();
    let r: Vec<Vec<Vec<f64>>> = (0..n)
        .map(|t| {
            let w = 1e-4 * (1.0 + 0.3 * (t as f64 * 1e-2).cos());
            vec![vec![w, 0.4 * w], vec![0.4 * w, w]]
        })
        .collect();
    Ok(MimoWeights {
        q: BlockWeight::per_sample("Q", &q)?,
        r: BlockWeight::per_sample("R", &r)?,
        s: BlockWeight::per_channel(&[0.0, 0.0]),
    })
}

fn one(lp: &DecentralisedLoop, n: usize, per_sample: bool) -> Result<MimoCost> {
    let weights = match per_sample {
        true => per_sample_weights(n)?,
        false => MimoWeights::per_axis(&[1.0, 1.0], &[1e-4, 1e-4], &[0.0, 0.0]),
    };
    // The first trial's error for a move of both carts.
    let y_d: Vec<Vec<f64>> = (0..=n)
        .map(|t| {
            let x = t as f64 / n as f64;
            let sm = x * x * (3.0 - 2.0 * x);
            vec![0.5 * sm, -0.3 * sm]
        })
        .collect();
    let rec = lp.simulate(&y_d, &vec![vec![0.0; 2]; n])?;
    let e: Vec<f64> = rec.e[1..].iter().flatten().copied().collect();
    let u = vec![0.0; 2 * n];
    let t = Instant::now();
    let ric = MimoRiccati::new(lp, n, &weights)?;
    let riccati_setup_s = t.elapsed().as_secs_f64();
    let mut ric_u = Vec::new();
    let riccati_update_s = best_of_3(|| {
        ric_u = ric.update(&u, &e)?;
        Ok(())
    })?;
    let (mut dense_setup_s, mut dense_update_s, mut max_rel_diff) = (None, None, None);
    if n <= DENSE_MAX_N {
        let t = Instant::now();
        let dense = MimoNoilc::new(lp.lifted(n, usize::MAX)?, 2, &weights)?;
        dense_setup_s = Some(t.elapsed().as_secs_f64());
        let mut du = Vec::new();
        dense_update_s = Some(best_of_3(|| {
            du = dense.update(&u, &e)?;
            Ok(())
        })?);
        let scale = du.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
        let diff = du
            .iter()
            .zip(&ric_u)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        max_rel_diff = Some(diff / scale);
    }
    Ok(MimoCost {
        n,
        dense_setup_s,
        dense_update_s,
        riccati_setup_s,
        riccati_update_s,
        riccati_bytes: ric.memory_bytes(),
        max_rel_diff,
        peak_rss_mib: crate::bench::peak_rss_mib(),
    })
}

/// Times every `N` of `ns` and prints a table (or one JSON object).
pub fn mimo(ns: &[usize], json: bool, per_sample: bool) -> Result<()> {
    if ns.is_empty() || ns.iter().any(|&n| n < 2) {
        bail!("--n: give the trial lengths (each at least 2), e.g. --n 1000,100000,1000000");
    }
    let lp = two_carts()?;
    let costs = ns
        .iter()
        .map(|&n| one(&lp, n, per_sample))
        .collect::<Result<Vec<_>>>()?;
    if json {
        println!("{}", serde_json::to_string_pretty(&costs)?);
        return Ok(());
    }
    let s = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.3e}"));
    let weights = match per_sample {
        true => "coupled Q_t, R_t per sample",
        false => "Q, R per axis",
    };
    say!(
        "MIMO NOILC, two carts (2 inputs, 2 outputs, 8 loop states, {weights}), one update (best \
         of 3):"
    );
    say!(
        "{:>9} {:>12} {:>12} {:>12} {:>12} {:>10} {:>10} {:>9}",
        "N",
        "dense set-up",
        "dense upd.",
        "Ric. set-up",
        "Ric. upd.",
        "Ric. MiB",
        "rel. diff",
        "peak MiB"
    );
    for c in &costs {
        say!(
            "{:>9} {:>12} {:>12} {:>12.3e} {:>12.3e} {:>10.1} {:>10} {:>9}",
            c.n,
            s(c.dense_setup_s),
            s(c.dense_update_s),
            c.riccati_setup_s,
            c.riccati_update_s,
            c.riccati_bytes as f64 / (1u64 << 20) as f64,
            s(c.max_rel_diff),
            c.peak_rss_mib.map_or("-".into(), |m| format!("{m:.0}"))
        );
    }
    Ok(())
}

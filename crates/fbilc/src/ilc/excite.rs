//! `model = "identified"`: the plant identified from excitation trials
//! fbilc designs, when no model is given (docs/robust-learning.md).
//!
//! 1. **Excitation** ([`excitation`]): a seeded pseudo-random binary
//!    feedforward `u_ff(t) = +-amplitude` (ChaCha8, the sign drawn per
//!    sample), white up to Nyquist, so every frequency the trial can hold
//!    is excited; the loop runs its reference with it, as in any trial.
//! 2. **Impulse response** ([`identify_plant`]): from each trial's measured
//!    plant input `u(0..N)` and output `y(0..N)`, `y(t) = sum_k p_k u(t-k)`
//!    with `p_0 = 0` (a sampled plant behind a zero-order hold has no direct
//!    feedthrough; fbilc's loop needs none) over `L` taps `p_1..p_L`, by the
//!    TC-kernel estimator of [`crate::ilc::identify`] with a zero prior (the
//!    trials start at rest, so the convolution over all `N` taps is exact
//!    and `L = min(taps, N)`: fewer taps would leave the plant's tail in the
//!    residual, biasing every tap.
//! 3. **Realisation** ([`realise`]): a low-order state space of those taps
//!    by the eigensystem realisation algorithm (Ho and Kalman 1966; Juang
//!    and Pappa 1985): the SVD of the Hankel matrix of the taps, the
//!    smallest order up to [`MAX_ORDER`] whose Markov parameters fit the taps
//!    as well as any (within 1.5 times the best misfit plus the taps' own
//!    uncertainty), after an input delay of the leading taps that are zero
//!    within their uncertainty. The realisation is the model every later step uses
//!    (lifting, Riccati, margins, the learned PID); learning then corrects it
//!    from the trials as `model = "adaptive"` does.

use crate::error::{check_finite, check_len, Error, Result};
use crate::ilc::identify::{IdentifiedModel, ImpulseEstimator};
use crate::plant::DiscreteSs;
use faer::Mat;

/// The largest order [`realise`] tries.
pub const MAX_ORDER: usize = 12;

/// The most taps identified (the estimator's cost is cubic in them).
pub const MAX_TAPS: usize = 1000;

/// `n` samples of `+-amplitude`, the sign drawn per sample from ChaCha8
/// seeded with `seed` (the same on every machine).
pub fn excitation(n: usize, amplitude: f64, seed: u64) -> Result<Vec<f64>> {
    use rand_chacha::rand_core::SeedableRng;
    use rand_distr::{Bernoulli, Distribution};
    if !(amplitude.is_finite() && amplitude > 0.0) {
        return Err(Error::InvalidParameter {
            name: "excitation amplitude",
            reason: format!("must be finite and above 0, got {amplitude}"),
        });
    }
    let coin = Bernoulli::new(0.5).expect("a probability");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    Ok((0..n)
        .map(|_| {
            if coin.sample(&mut rng) {
                amplitude
            } else {
                -amplitude
            }
        })
        .collect())
}

/// The plant's taps `p_1..p_L` from trials `(u(0..N), y(0..N))` that start
/// at rest (module docs, item 2). `None` when the inputs carried nothing.
pub fn identify_plant(trials: &[(&[f64], &[f64])], taps: usize) -> Result<Option<IdentifiedModel>> {
    let Some((u0, _)) = trials.first() else {
        return Ok(None);
    };
    let n = u0.len();
    let l = taps.min(n - 1).min(MAX_TAPS);
    if l == 0 {
        return Err(Error::InvalidParameter {
            name: "identification trial",
            reason: format!("has {n} samples; at least 2 are needed"),
        });
    }
    let mut est = ImpulseEstimator::new(vec![0.0; l])?;
    for (u, y) in trials {
        check_len("identification trial input u(0..N)", u, n)?;
        check_len("identification trial output y(0..N)", y, n)?;
        check_finite("identification trial input", u)?;
        check_finite("identification trial output", y)?;
        // x(t) = u(t - 1): tap f_k of the estimator is p_{k+1}.
        let mut x = vec![0.0; n];
        x[1..].copy_from_slice(&u[..n - 1]);
        est.add_pair(&x, y)?;
    }
    est.estimate()
}

/// A low-order realisation of taps and how well it fits them.
#[derive(Debug, Clone)]
pub struct Realised {
    /// The state space (`D = 0`) after the input delay.
    pub model: DiscreteSs,
    /// The input delay in samples: the leading taps that are zero within
    /// their uncertainty (`|p_k| <= max(3 sd_k, 1e-6 max|p|)`), which a
    /// realisation would otherwise give as tiny nonzero Markov parameters.
    pub delay: usize,
    /// Its order.
    pub order: usize,
    /// `||h_model - p|| / ||p||` over the taps.
    pub misfit: f64,
}

/// The eigensystem realisation of the taps `p_1..p_L` at sample time `ts`
/// (module docs, item 3); `std` the taps' standard deviations.
pub fn realise(p: &[f64], std: &[f64], ts: f64) -> Result<Realised> {
    check_finite("taps", p)?;
    check_len("tap standard deviations", std, p.len())?;
    let l = p.len();
    if l < 3 {
        return Err(Error::InvalidParameter {
            name: "taps",
            reason: format!("{l} taps; a realisation needs at least 3"),
        });
    }
    let norm = p.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm == 0.0 {
        return Err(Error::InvalidParameter {
            name: "taps",
            reason: "are all zero: the excitation moved nothing".into(),
        });
    }
    let peak = p.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let delay = p
        .iter()
        .zip(std)
        .take_while(|(v, sd)| v.abs() <= (3.0 * **sd).max(1e-6 * peak))
        .count();
    let (p, std) = (&p[delay..], &std[delay..]);
    let l = p.len();
    if l < 3 {
        return Err(Error::InvalidParameter {
            name: "taps",
            reason: format!("{l} taps after a delay of {delay}; a realisation needs at least 3"),
        });
    }
    let rows = (l - 1) / 2;
    let cols = l - 1 - rows;
    let h0 = Mat::from_fn(rows, cols, |i, j| p[i + j]);
    let h1 = Mat::from_fn(rows, cols, |i, j| p[i + j + 1]);
    let svd = h0.thin_svd().map_err(|_| Error::InvalidParameter {
        name: "taps",
        reason: "their Hankel matrix has no SVD".into(),
    })?;
    let (u, s, v) = (svd.U(), svd.S().column_vector(), svd.V());
    let noise = std.iter().map(|v| v * v).sum::<f64>().sqrt() / norm;
    let max_n = MAX_ORDER.min(rows).min(cols);
    let mut fits: Vec<(usize, DiscreteSs, f64)> = Vec::new();
    for n in 1..=max_n {
        if s[n - 1] <= s[0] * 1e-12 {
            break;
        }
        let root: Vec<f64> = (0..n).map(|i| s[i].sqrt()).collect();
        // A = S^-1/2 U^T H1 V S^-1/2, B = S^1/2 V^T e1, C = e1^T U S^1/2.
        let ut = u.subcols(0, n).transpose().to_owned();
        let vn = v.subcols(0, n).to_owned();
        let core = &ut * &h1 * &vn;
        let a: Vec<Vec<f64>> = (0..n)
            .map(|i| (0..n).map(|j| core[(i, j)] / (root[i] * root[j])).collect())
            .collect();
        let b: Vec<f64> = (0..n).map(|i| root[i] * v[(0, i)]).collect();
        let c: Vec<f64> = (0..n).map(|i| root[i] * u[(0, i)]).collect();
        let model = DiscreteSs::new(&a, b, c, 0.0, ts)?;
        let h = model.markov(l + 1);
        let misfit = h[1..]
            .iter()
            .zip(p)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt()
            / norm;
        if misfit.is_finite() {
            fits.push((n, model, misfit));
        }
    }
    let best = fits.iter().map(|f| f.2).fold(f64::INFINITY, f64::min);
    let (order, model, misfit) = fits
        .into_iter()
        .find(|f| f.2 <= 1.5 * best + noise)
        .ok_or_else(|| Error::InvalidParameter {
            name: "taps",
            reason: "no realisation up to order 12 fits them".into(),
        })?;
    Ok(Realised {
        model,
        delay,
        order,
        misfit,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{ClosedLoop, ContinuousSs, Disturbances, PidGains};

    fn plant() -> DiscreteSs {
        ContinuousSs::from_tf(&[1.0], &[1.0, 2.0, 1.0])
            .unwrap()
            .c2d_zoh(0.01)
            .unwrap()
    }

    /// Noise-free excitation trials in the loop give the plant's taps (to
    /// 1e-3 of the largest: the worst is the last tap, which one equation
    /// per trial determines and the TC prior pulls) and its second-order
    /// realisation, whose Markov parameters are the plant's to 1e-5 over
    /// the whole trial.
    #[test]
    fn noise_free_trials_give_the_plant() {
        let p = plant();
        let cl = ClosedLoop::new(p.clone(), PidGains::new(2.0, 1.0, 0.1)).unwrap();
        let n = 300;
        let y_d: Vec<f64> = (0..=n).map(|k| (k as f64 / n as f64).powi(2)).collect();
        let recs: Vec<_> = (0..2)
            .map(|seed| {
                let a = excitation(n, 0.1, seed).unwrap();
                cl.simulate(&y_d, &a, &Disturbances::none()).unwrap()
            })
            .collect();
        let trials: Vec<(&[f64], &[f64])> = recs
            .iter()
            .map(|r| (r.u_applied.as_slice(), r.y.as_slice()))
            .collect();
        let id = identify_plant(&trials, 1000).unwrap().unwrap();
        assert_eq!(id.order, n);
        let truth = p.markov(n + 1);
        let scale = truth.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = id
            .markov
            .iter()
            .zip(&truth[1..])
            .map(|(a, b)| (a - b).abs() / scale)
            .fold(0.0f64, f64::max);
        let at = id
            .markov
            .iter()
            .zip(&truth[1..])
            .position(|(a, b)| (a - b).abs() / scale == worst);
        println!("worst tap error {worst:e} at {at:?}, fit {}", id.fit);
        assert!(worst <= 1e-3, "{worst}");
        let r = realise(&id.markov, &id.std, 0.01).unwrap();
        println!("order {} misfit {:e}", r.order, r.misfit);
        assert_eq!(r.order, 2, "misfit {}", r.misfit);
        let h = r.model.markov(n + 1);
        let worst = h[1..]
            .iter()
            .zip(&truth[1..])
            .map(|(a, b)| (a - b).abs() / scale)
            .fold(0.0f64, f64::max);
        println!("realised worst {worst:e}");
        assert!(worst <= 1e-5, "{worst}");
    }

    /// A plant behind 3 samples of delay: the delay is found and the
    /// realisation of the rest is second order.
    #[test]
    fn a_delay_is_found() {
        let p = plant().with_input_delay(3).unwrap();
        let n = 200;
        let a = excitation(n, 0.1, 3).unwrap();
        let cl = ClosedLoop::new(p.clone(), PidGains::new(2.0, 1.0, 0.1)).unwrap();
        let rec = cl
            .simulate(&vec![0.0; n + 1], &a, &Disturbances::none())
            .unwrap();
        let id = identify_plant(&[(&rec.u_applied, &rec.y)], 1000)
            .unwrap()
            .unwrap();
        let r = realise(&id.markov, &id.std, 0.01).unwrap();
        assert_eq!((r.delay, r.order), (3, 2), "misfit {}", r.misfit);
    }

    #[test]
    fn the_excitation_is_seeded_and_checked() {
        let a = excitation(64, 0.5, 7).unwrap();
        assert_eq!(a, excitation(64, 0.5, 7).unwrap());
        assert_ne!(a, excitation(64, 0.5, 8).unwrap());
        assert!(a.iter().all(|v| v.abs() == 0.5));
        let e = excitation(4, 0.0, 0).unwrap_err().to_string();
        assert_eq!(
            e,
            "invalid excitation amplitude: must be finite and above 0, got 0"
        );
    }
}

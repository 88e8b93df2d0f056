//! The per-trial model check and noise estimate of the guard (module docs
//! of [`super`], items 1 and 2).

/// Relative model mismatch above which a trial warns (when the noise
/// does not explain it).
pub const MISMATCH_WARN: f64 = 0.2;

/// What a model mismatch looks like.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MismatchKind {
    /// The loop responds `ratio` times as strongly as the model.
    Gain {
        /// Measured over predicted response.
        ratio: f64,
    },
    /// The loop responds `samples` later (negative: earlier) than the model.
    Delay {
        /// Samples of lag.
        samples: i64,
    },
    /// The unexplained change is concentrated near one frequency.
    Resonance {
        /// Hz.
        freq_hz: f64,
    },
    /// None of the above.
    Unexplained,
}

impl MismatchKind {
    /// A sentence naming what was seen.
    pub fn describe(&self, ts: f64) -> String {
        match self {
            MismatchKind::Gain { ratio } => {
                format!("a gain error: the loop responds {ratio:.3} times as strongly as the model")
            }
            MismatchKind::Delay { samples } => format!(
                "a delay or phase error: the loop responds {samples} samples ({:.4} s) {} than the model",
                (*samples as f64 * ts).abs(),
                if *samples >= 0 { "later" } else { "earlier" }
            ),
            MismatchKind::Resonance { freq_hz } => {
                format!("an unmodelled resonance: the unexplained change peaks near {freq_hz:.3} Hz")
            }
            MismatchKind::Unexplained => "a mismatch of no simple form".to_string(),
        }
    }
}

/// The model check of one trial (module docs, item 2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelCheck {
    /// `||de_measured - de_predicted|| / ||de_predicted||`.
    pub mismatch: f64,
    /// The share of that which noise explains: `sqrt(2 m) sigma / ||de_predicted||`.
    pub noise_level: f64,
    /// `||de_predicted||`.
    pub predicted_norm: f64,
    /// `||de_measured||`.
    pub measured_norm: f64,
    /// What the mismatch looks like (named when it warns).
    pub kind: Option<MismatchKind>,
    /// Whether it warns: above [`MISMATCH_WARN`] and three times the noise.
    pub warns: bool,
}

/// Mean of the squares.
pub fn mean_square(x: &[f64]) -> f64 {
    if x.is_empty() {
        0.0
    } else {
        x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64
    }
}

/// The second-difference noise estimate of a signal (module docs, item 1).
pub fn noise_sigma(e: &[f64]) -> f64 {
    if e.len() < 3 {
        return 0.0;
    }
    let mut d: Vec<f64> = e
        .windows(3)
        .map(|w| (w[2] - 2.0 * w[1] + w[0]).abs())
        .collect();
    let mid = d.len() / 2;
    let (_, med, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
    1.4826 * *med / 6f64.sqrt()
}

/// `||x - s p|| / ||p||`.
pub(super) fn relative_distance(x: &[f64], p: &[f64], s: f64) -> f64 {
    let pn = mean_square(p).sqrt();
    if pn == 0.0 {
        return 0.0;
    }
    let d: f64 = x.iter().zip(p).map(|(a, b)| (a - s * b).powi(2)).sum();
    (d / x.len() as f64).sqrt() / pn
}

/// The model check of one pair: the predicted and the measured error change.
pub fn model_check(pred: &[f64], meas: &[f64], sigma: f64, ts: f64) -> ModelCheck {
    let m = pred.len();
    let pn = mean_square(pred).sqrt() * (m as f64).sqrt();
    let mn = mean_square(meas).sqrt() * (m as f64).sqrt();
    let resid = relative_distance(meas, pred, 1.0) * pn;
    let noise = (2.0 * m as f64).sqrt() * sigma;
    let (mismatch, noise_level) = if pn > 0.0 {
        (resid / pn, noise / pn)
    } else {
        (0.0, f64::INFINITY)
    };
    let warns = mismatch > MISMATCH_WARN && resid > 3.0 * noise + 1e-9 * pn;
    ModelCheck {
        mismatch,
        noise_level,
        predicted_norm: pn,
        measured_norm: mn,
        kind: warns.then(|| classify(pred, meas, resid, ts)),
        warns,
    }
}

/// Names a mismatch: a lag that explains most of it, else a gain, else a
/// narrow-band residual, else unexplained.
fn classify(pred: &[f64], meas: &[f64], resid: f64, ts: f64) -> MismatchKind {
    let m = pred.len();
    let pp: f64 = pred.iter().map(|v| v * v).sum();
    if pp == 0.0 || resid == 0.0 {
        return MismatchKind::Unexplained;
    }
    // The best scalar fit of `meas` by `pred` shifted by `lag` samples.
    let fit = |lag: i64| -> (f64, f64) {
        let (mut xy, mut yy) = (0.0, 0.0);
        for t in 0..m as i64 {
            let s = t - lag;
            if (0..m as i64).contains(&s) {
                let p = pred[s as usize];
                xy += meas[t as usize] * p;
                yy += p * p;
            }
        }
        let g = if yy > 0.0 { xy / yy } else { 0.0 };
        let r: f64 = (0..m as i64)
            .map(|t| {
                let s = t - lag;
                let p = if (0..m as i64).contains(&s) {
                    pred[s as usize]
                } else {
                    0.0
                };
                (meas[t as usize] - g * p).powi(2)
            })
            .sum();
        (g, r.sqrt())
    };
    let (g0, r0) = fit(0);
    let span = (m / 4).min(200) as i64;
    let (mut lag, mut rl) = (0i64, r0);
    for l in -span..=span {
        let (_, r) = fit(l);
        if r < rl {
            (lag, rl) = (l, r);
        }
    }
    if lag != 0 && rl < 0.5 * resid && rl < 0.7 * r0 {
        return MismatchKind::Delay { samples: lag };
    }
    if r0 < 0.5 * resid {
        return MismatchKind::Gain { ratio: g0 };
    }
    // The residual's spectrum on 256 frequencies: narrow-band if the peak
    // and its two neighbours on each side hold half the energy.
    let res: Vec<f64> = meas.iter().zip(pred).map(|(a, b)| a - b).collect();
    let k = 256usize;
    let power: Vec<f64> = (0..k)
        .map(|i| {
            let w = std::f64::consts::PI * (i as f64 + 0.5) / k as f64;
            let (mut c, mut s) = (0.0, 0.0);
            for (t, v) in res.iter().enumerate() {
                let (sn, cs) = (w * t as f64).sin_cos();
                c += v * cs;
                s += v * sn;
            }
            c * c + s * s
        })
        .collect();
    let total: f64 = power.iter().sum();
    let peak = (0..k)
        .max_by(|&a, &b| power[a].total_cmp(&power[b]))
        .unwrap_or(0);
    let band: f64 = power[peak.saturating_sub(2)..(peak + 3).min(k)]
        .iter()
        .sum();
    if total > 0.0 && band > 0.5 * total && peak > 2 {
        let f = (peak as f64 + 0.5) / k as f64 * 0.5 / ts;
        return MismatchKind::Resonance { freq_hz: f };
    }
    MismatchKind::Unexplained
}

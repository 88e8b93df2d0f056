//! Parameter-optimal PID-type ILC (Owens and Feng).

use super::signals::solve_small;
use super::TuningResult;
use crate::error::{Error, Result};
use crate::ilc::LiftedSystem;
use crate::plant::{ClosedLoop, Disturbances};

/// Settings of the PID-type ILC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidIlcSettings {
    /// `Q = q I`.
    pub q: f64,
    /// `R = r I` on the input change (used when `r_theta` is `None`).
    pub r: f64,
    /// The variant with `R_theta = diag(r_theta)` on the parameters.
    pub r_theta: Option<[f64; 3]>,
    /// Trials after trial 0.
    pub trials: usize,
}

impl PidIlcSettings {
    /// Checks the settings: `q` finite and `> 0`, `r` and every `r_theta`
    /// entry finite and `>= 0`, `trials` within [`crate::error::MAX_TRIALS`].
    pub fn check(self) -> Result<Self> {
        if !(self.q.is_finite() && self.q > 0.0) {
            return Err(Error::InvalidParameter {
                name: "q",
                reason: format!("must be finite and > 0, got {}", self.q),
            });
        }
        if !(self.r.is_finite() && self.r >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "r",
                reason: format!("must be finite and >= 0, got {}", self.r),
            });
        }
        if let Some(rt) = self.r_theta {
            if let Some(i) = rt.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
                return Err(Error::InvalidParameter {
                    name: "r_theta",
                    reason: format!("entries must be finite and >= 0, entry {i} is {}", rt[i]),
                });
            }
        }
        crate::error::check_trials(self.trials)?;
        Ok(self)
    }
}

/// Parameter-optimal PID-type ILC on top of the same loop.
pub fn run_pid_ilc(
    loop_: &ClosedLoop,
    y_d: &[f64],
    settings: &PidIlcSettings,
) -> Result<TuningResult> {
    let settings = &settings.check()?;
    loop_.require_stable()?;
    let lifted = LiftedSystem::from_loop(loop_, y_d)?;
    if lifted.relative_degree() != 1 {
        return Err(Error::InvalidParameter {
            name: "PID-type ILC",
            reason: format!(
                "the baseline is defined for relative degree 1; this loop has {}",
                lifted.relative_degree()
            ),
        });
    }
    let n = lifted.n();
    let ts = loop_.ts();
    let mut u = vec![0.0; n];
    let mut out = TuningResult {
        rmse: Vec::new(),
        cost: Vec::new(),
        experiments: Vec::new(),
        gains: loop_.require_pid("PID-type ILC")?,
        feedforward: None,
    };
    for k in 0..=settings.trials {
        let rec = loop_.simulate(y_d, &u, &Disturbances::none())?;
        if rec.diverged_at.is_some() {
            return Err(Error::Diverged {
                trial: k,
                detail: "PID-type ILC left the output bound".into(),
            });
        }
        let e = &rec.e;
        out.rmse.push(rec.rmse());
        out.cost
            .push(settings.q * rec.lifted_error().iter().map(|v| v * v).sum::<f64>());
        out.experiments.push(k + 1);
        if k == settings.trials {
            break;
        }
        let mut sum = 0.0;
        let cols: [Vec<f64>; 3] = [
            (0..n).map(|t| e[t + 1]).collect(),
            (0..n)
                .map(|t| {
                    sum += e[t + 1];
                    ts * sum
                })
                .collect(),
            (0..n).map(|t| (e[t + 1] - e[t]) / ts).collect(),
        ];
        let ge: Vec<Vec<f64>> = cols
            .iter()
            .map(|c| lifted.apply(c))
            .collect::<Result<_>>()?;
        let el = rec.lifted_error();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let h: Vec<Vec<f64>> = (0..3)
            .map(|i| {
                (0..3)
                    .map(|j| {
                        let base = settings.q * dot(&ge[i], &ge[j]);
                        match settings.r_theta {
                            None => base + settings.r * dot(&cols[i], &cols[j]),
                            Some(rt) => base + if i == j { rt[i] } else { 0.0 },
                        }
                    })
                    .collect()
            })
            .collect();
        let b: Vec<f64> = (0..3).map(|i| settings.q * dot(&ge[i], el)).collect();
        let theta = solve_small(&h, &b)?;
        for t in 0..n {
            u[t] += theta[0] * cols[0][t] + theta[1] * cols[1][t] + theta[2] * cols[2][t];
        }
    }
    Ok(out)
}

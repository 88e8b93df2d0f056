//! Ziegler-Nichols from the ultimate gain of the discrete loop.

use crate::error::{Error, Result};
use crate::plant::DiscreteSs;
use crate::plant::PidGains;
use faer::{c64, Mat};

/// The ultimate gain and period of a discrete plant under P control.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UltimateGain {
    /// `Ku`.
    pub ku: f64,
    /// `Tu`, seconds.
    pub tu: f64,
    /// The critical pole at `Ku`.
    pub critical_pole: c64,
}

fn p_radius(plant: &DiscreteSs, k: f64) -> Result<(f64, c64)> {
    let (a, b, c) = (plant.a(), plant.b(), plant.c());
    let n = plant.order();
    let acl = Mat::from_fn(n, n, |i, j| a[(i, j)] - k * b[i] * c[j]);
    let ev = crate::plant::eigenvalues(&acl)?;
    Ok((ev[0].norm(), ev[0]))
}

/// `Ku` by bisection on a P gain, `Tu` from the critical pole.
pub fn ultimate_gain(plant: &DiscreteSs) -> Result<UltimateGain> {
    if plant.d() != 0.0 {
        return Err(Error::NotStrictlyProper { d: plant.d() });
    }
    let unstable = |k: f64| p_radius(plant, k).map(|(r, _)| r >= 1.0);
    let mut hi = 1e-9;
    while !unstable(hi)? {
        hi *= 2.0;
        if hi > 1e15 {
            return Err(Error::InvalidParameter {
                name: "Ziegler-Nichols",
                reason: "the P loop is stable for every gain tried (up to 1e15): no ultimate gain"
                    .into(),
            });
        }
    }
    let mut lo = hi;
    let mut found = false;
    for _ in 0..200 {
        lo *= 0.5;
        if !unstable(lo)? {
            found = true;
            break;
        }
    }
    if !found {
        return Err(Error::InvalidParameter {
            name: "Ziegler-Nichols",
            reason: "no positive P gain stabilises the plant".into(),
        });
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if unstable(mid)? {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let (_, z) = p_radius(plant, hi)?;
    let angle = z.im.atan2(z.re).abs();
    let ts = plant.ts();
    if angle < 1e-6 {
        return Err(Error::InvalidParameter {
            name: "Ziegler-Nichols",
            reason: format!(
                "the critical pole is real at z = {:.6}: no oscillation, Tu is undefined",
                z.re
            ),
        });
    }
    if (std::f64::consts::PI - angle) < 1e-6 {
        return Err(Error::InvalidParameter {
            name: "Ziegler-Nichols",
            reason: format!(
                "the critical pole sits at z = -1 (Ku = {hi:.6}, Tu = 2 Ts): the sampled loop oscillates at the Nyquist frequency and the rule is meaningless"
            ),
        });
    }
    Ok(UltimateGain {
        ku: hi,
        tu: 2.0 * std::f64::consts::PI * ts / angle,
        critical_pole: z,
    })
}

/// Rows of the classic Ziegler-Nichols table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ZnRule {
    /// `Kp = 0.5 Ku`.
    P,
    /// `Kp = 0.45 Ku`, `Ti = Tu / 1.2`.
    Pi,
    /// `Kp = 0.6 Ku`, `Ti = Tu / 2`, `Td = Tu / 8`.
    Pid,
}

/// Gains from the table, in the parametrisation (2.2) (`Ki = Kp / Ti`, `Kd = Kp Td`).
pub fn zn_gains(u: &UltimateGain, rule: ZnRule) -> PidGains {
    match rule {
        ZnRule::P => PidGains::new(0.5 * u.ku, 0.0, 0.0),
        ZnRule::Pi => PidGains::new(0.45 * u.ku, 0.54 * u.ku / u.tu, 0.0),
        ZnRule::Pid => PidGains::new(0.6 * u.ku, 1.2 * u.ku / u.tu, 0.075 * u.ku * u.tu),
    }
}

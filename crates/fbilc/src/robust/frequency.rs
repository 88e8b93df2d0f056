//! Robust monotone convergence of NOILC from a **measured frequency
//! response** with error bounds: the frequency-domain form of the paper's
//! (4.26) (docs/theory.md), checked before trial 0.
//!
//! ## The condition
//! With scalar weights `Q = q I, R = r I, S = s I`, NOILC (3.5) on the model
//! `G` run on the true loop `G_t = G + Delta` iterates the feedforward with
//! `M^-1 (R - G^T Q Delta)`, `M = G^T Q G + R + S` ((4.29) with
//! `Delta = G W Lambda`). For long trials the lifted (Toeplitz) operators act
//! as their frequency responses (Norrlöf and Gunnarsson, 2002), and the
//! iteration is a contraction at `omega` when
//!
//! `|r - q conj(G) Delta| / (q |G|^2 + r + s) < 1`.
//!
//! The measurement gives the plant `P(omega)` within a disk of radius
//! `rho(omega)` around `P_hat(omega)`. With the PID (2.5) `C` known, the
//! closed loop `P / (1 + C P)` over that disk is again a disk (a Möbius map):
//! with `z0 = 1 + C P_hat` and `k = |z0|^2 - |C|^2 rho^2 > 0`, its centre is
//! `(1 - conj(z0) / k) / C` and its radius `rho / k` (`k <= 0`: the disk holds
//! a plant that puts the loop on its stability boundary, and nothing is
//! guaranteed). The worst case of the condition over the disk is then exact:
//!
//! `bound(omega) = (|r - q conj(G) Delta_c| + q |G| rho_G) / (q |G|^2 + r + s)`,
//!
//! `Delta_c` the distance from the model to the disk's centre. Monotone
//! convergence is guaranteed (for long trials, at the measured frequencies)
//! when `max bound < 1`.
//!
//! ## What it does not promise
//! - The measurement says nothing between its frequencies, or above the
//!   highest: the check is on the measured grid only.
//! - It is the long-trial limit; at a finite `N` the lifted matrices differ
//!   from their Toeplitz symbols near the trial's ends.
//! - `R` cannot buy robustness to a phase error beyond 90 degrees: as `r`
//!   grows the bound tends to `1 - (q Re(conj(G) G_t) - q |G| rho_G + s) / r`,
//!   below 1 only where `Re(conj(G) G_t) > |G| rho_G - s / q`. The relaxed
//!   step of [`crate::ilc::guard`] does not either (`1 - gamma (1 - T)`).
//!   Only `S` (a converged error that is not zero) or a better model does.
//!
//! ## References
//! - M. Norrlöf, S. Gunnarsson, "Time and frequency domain convergence
//!   properties in iterative learning control", Int. J. Control 75(14), 2002.
//! - D. H. Owens, *Iterative Learning Control: An Optimization Paradigm*,
//!   Springer 2016, Ch. 9.

use crate::error::{check_finite, Error, Result};
use crate::plant::freq::plant_response;
use crate::plant::ClosedLoop;
use faer::c64;

/// A plant's frequency response measured at `f_hz` (Hz), with the radius
/// of the disk around each point that holds the true response.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredResponse {
    f_hz: Vec<f64>,
    response: Vec<c64>,
    radius: Vec<f64>,
}

impl MeasuredResponse {
    /// From its columns `f_hz, re, im, radius`: equal lengths, at least one
    /// point, finite, `f_hz` strictly increasing and positive, `radius >= 0`.
    /// The errors name the column and the point (from 0).
    pub fn new(f_hz: Vec<f64>, re: &[f64], im: &[f64], radius: Vec<f64>) -> Result<Self> {
        let n = f_hz.len();
        if n == 0 {
            return Err(Error::InvalidParameter {
                name: "measured response",
                reason: "has no points; give at least one row f_hz, re, im, radius".into(),
            });
        }
        for (what, col) in [("re", re), ("im", im), ("radius", radius.as_slice())] {
            if col.len() != n {
                return Err(Error::InvalidParameter {
                    name: "measured response",
                    reason: format!("{what} has {} points, f_hz has {n}", col.len()),
                });
            }
        }
        check_finite("measured response f_hz", &f_hz)?;
        check_finite("measured response re", re)?;
        check_finite("measured response im", im)?;
        check_finite("measured response radius", &radius)?;
        for (i, f) in f_hz.iter().enumerate() {
            if *f <= 0.0 || (i > 0 && *f <= f_hz[i - 1]) {
                return Err(Error::InvalidParameter {
                    name: "measured response f_hz",
                    reason: format!(
                        "point {i} is {f} Hz: frequencies must be positive and strictly increasing"
                    ),
                });
            }
        }
        if let Some(i) = radius.iter().position(|r| *r < 0.0) {
            return Err(Error::InvalidParameter {
                name: "measured response radius",
                reason: format!("point {i} is {}: a radius is at least 0", radius[i]),
            });
        }
        let response = re.iter().zip(im).map(|(a, b)| c64::new(*a, *b)).collect();
        Ok(Self {
            f_hz,
            response,
            radius,
        })
    }

    /// The frequencies, Hz.
    pub fn f_hz(&self) -> &[f64] {
        &self.f_hz
    }

    /// The measured responses.
    pub fn response(&self) -> &[c64] {
        &self.response
    }

    /// The radii.
    pub fn radius(&self) -> &[f64] {
        &self.radius
    }
}

/// The closed loops at each measured frequency: the model's `G`, the centre
/// and radius of the measured set (`None` where the set reaches the loop's
/// stability boundary).
#[derive(Debug, Clone)]
pub struct LoopSet {
    f_hz: Vec<f64>,
    model: Vec<c64>,
    set: Vec<Option<(c64, f64)>>,
}

impl LoopSet {
    /// The set of closed loops `P / (1 + C P)` over the measured plant disks
    /// with the PID of `model`, beside the model's own closed loop. Every
    /// frequency must lie below the Nyquist frequency `1 / (2 Ts)`.
    pub fn new(model: &ClosedLoop, measured: &MeasuredResponse) -> Result<Self> {
        let ts = model.ts();
        let nyquist = 0.5 / ts;
        if let Some(i) = measured.f_hz.iter().position(|f| *f >= nyquist) {
            return Err(Error::InvalidParameter {
                name: "measured response f_hz",
                reason: format!(
                    "point {i} is {} Hz, at or above the Nyquist frequency {nyquist} Hz of Ts = {ts} s",
                    measured.f_hz[i]
                ),
            });
        }
        let one = c64::new(1.0, 0.0);
        let mut g = Vec::with_capacity(measured.f_hz.len());
        let mut set = Vec::with_capacity(measured.f_hz.len());
        for ((f, p_hat), rho) in measured
            .f_hz
            .iter()
            .zip(&measured.response)
            .zip(&measured.radius)
        {
            let omega = 2.0 * std::f64::consts::PI * f;
            let c = model.controller().response(omega, ts);
            let p0 = plant_response(model.plant(), omega);
            g.push(p0 / (one + c * p0));
            let z0 = one + c * p_hat;
            let k = z0.norm_sqr() - c.norm_sqr() * rho * rho;
            set.push((k > 0.0).then(|| ((one - z0.conj() / k) / c, rho / k)));
        }
        Ok(Self {
            f_hz: measured.f_hz.clone(),
            model: g,
            set,
        })
    }

    /// The frequencies, Hz.
    pub fn f_hz(&self) -> &[f64] {
        &self.f_hz
    }

    /// The model's closed loop at each frequency.
    pub fn model(&self) -> &[c64] {
        &self.model
    }

    /// The measured set's centre and radius at each frequency (`None`: the
    /// set reaches the stability boundary there).
    pub fn set(&self) -> &[Option<(c64, f64)>] {
        &self.set
    }

    /// The worst case over the set of the contraction factor at each
    /// frequency for scalar weights `q, r, s` (module docs; infinite where
    /// the set reaches the stability boundary).
    pub fn bound(&self, q: f64, r: f64, s: f64) -> Vec<f64> {
        self.model
            .iter()
            .zip(&self.set)
            .map(|(g, set)| match set {
                Some((centre, rho)) => {
                    let delta = centre - g;
                    let num = (c64::new(r, 0.0) - g.conj() * delta * q).norm() + q * g.norm() * rho;
                    num / (q * g.norm_sqr() + r + s)
                }
                None => f64::INFINITY,
            })
            .collect()
    }

    /// The condition for `q, r, s` ([`FrequencyCondition`]).
    pub fn condition(&self, q: f64, r: f64, s: f64) -> Result<FrequencyCondition> {
        for (name, v) in [("q", q), ("r", r), ("s", s)] {
            if !v.is_finite() || v < 0.0 || (name == "q" && v == 0.0) {
                return Err(Error::InvalidParameter {
                    name: "frequency-domain condition weight",
                    reason: format!("{name} is {v}: q > 0, r >= 0, s >= 0"),
                });
            }
        }
        let bound = self.bound(q, r, s);
        let (worst, sup) =
            bound
                .iter()
                .enumerate()
                .fold((0, f64::NEG_INFINITY), |(i, m), (j, b)| {
                    if *b > m {
                        (j, *b)
                    } else {
                        (i, m)
                    }
                });
        Ok(FrequencyCondition {
            r,
            sup,
            worst_f_hz: self.f_hz[worst],
            holds: sup < 1.0,
            unbounded_at: self
                .set
                .iter()
                .zip(&self.f_hz)
                .filter(|(s, _)| s.is_none())
                .map(|(_, f)| *f)
                .collect(),
        })
    }
}

/// The frequency-domain condition for one `R`.
#[derive(Debug, Clone, PartialEq)]
pub struct FrequencyCondition {
    /// The `R` (scalar) checked.
    pub r: f64,
    /// The largest worst-case contraction factor over the measured
    /// frequencies.
    pub sup: f64,
    /// Where it is.
    pub worst_f_hz: f64,
    /// `sup < 1`: monotone convergence guaranteed (module docs for the scope).
    pub holds: bool,
    /// The frequencies whose set reaches the loop's stability boundary.
    pub unbounded_at: Vec<f64>,
}

/// The `R` whose worst-case contraction is smallest among those that
/// guarantee convergence, `(r, sup)`, or `None`.
pub fn frequency_robust_choice(conditions: &[FrequencyCondition]) -> Option<(f64, f64)> {
    conditions
        .iter()
        .filter(|c| c.holds)
        .min_by(|a, b| a.sup.total_cmp(&b.sup))
        .map(|c| (c.r, c.sup))
}

/// The `R` values checked when none are given: `q g^2 10^(k/4)` for
/// `k = -24..=12` to three significant digits, `g` the largest model
/// closed-loop gain measured (from far below to far above the weight at
/// which `R` matters).
pub fn default_r_grid(set: &LoopSet, q: f64) -> Vec<f64> {
    let g = set.model.iter().map(|g| g.norm()).fold(0.0, f64::max);
    let scale = if g > 0.0 { q * g * g } else { q };
    (-24..=12)
        .map(|k| {
            let v = scale * 10f64.powf(k as f64 / 4.0);
            // The double nearest the three-digit decimal (printed as such).
            format!("{v:.2e}").parse().unwrap_or(v)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{ContinuousSs, PidGains};

    fn model() -> ClosedLoop {
        let p = ContinuousSs::from_tf(&[1.0], &[1.0, 2.0, 1.0])
            .unwrap()
            .c2d_zoh(0.01)
            .unwrap();
        ClosedLoop::new(p, PidGains::new(2.0, 1.0, 0.1)).unwrap()
    }

    /// The model's plant measured exactly, with radius `rel |P|`.
    fn exact(cl: &ClosedLoop, f: &[f64], rel: f64) -> MeasuredResponse {
        let p: Vec<c64> = f
            .iter()
            .map(|f| plant_response(cl.plant(), 2.0 * std::f64::consts::PI * f))
            .collect();
        let re: Vec<f64> = p.iter().map(|p| p.re).collect();
        let im: Vec<f64> = p.iter().map(|p| p.im).collect();
        let radius = p.iter().map(|p| rel * p.norm()).collect();
        MeasuredResponse::new(f.to_vec(), &re, &im, radius).unwrap()
    }

    /// On the exact plant with no radius the bound is `r / (q|G|^2 + r + s)`.
    #[test]
    fn the_exact_plant_gives_the_nominal_factor() {
        let cl = model();
        let set = LoopSet::new(&cl, &exact(&cl, &[0.1, 1.0, 10.0], 0.0)).unwrap();
        let b = set.bound(1.0, 0.1, 0.01);
        for (b, g) in b.iter().zip(set.model()) {
            let want = 0.1 / (g.norm_sqr() + 0.1 + 0.01);
            assert!((b - want).abs() <= 1e-12, "{b} vs {want}");
        }
    }

    /// The disk's image is the closed-loop set: points on the plant disk's
    /// boundary map onto the circle of the computed centre and radius, and
    /// the bound is the largest factor over them (to the sampling).
    #[test]
    fn the_closed_loop_disk_and_the_worst_case_are_exact() {
        let cl = model();
        let f = [0.3, 2.0];
        let meas = exact(&cl, &f, 0.05);
        let set = LoopSet::new(&cl, &meas).unwrap();
        let radius = meas.radius().to_vec();
        let (q, r, s) = (1.0, 0.01, 0.0);
        let bound = set.bound(q, r, s);
        for i in 0..f.len() {
            let omega = 2.0 * std::f64::consts::PI * f[i];
            let c = cl.controller().response(omega, cl.ts());
            let (centre, rho) = set.set()[i].unwrap();
            let g = set.model()[i];
            let mut worst = 0.0f64;
            for k in 0..3600 {
                let th = k as f64 * std::f64::consts::TAU / 3600.0;
                let p = meas.response()[i] + c64::new(th.cos(), th.sin()) * radius[i];
                let gt = p / (c64::new(1.0, 0.0) + c * p);
                assert!(((gt - centre).norm() - rho).abs() <= 1e-12, "{i}");
                let t = (c64::new(r, 0.0) - g.conj() * (gt - g) * q).norm()
                    / (q * g.norm_sqr() + r + s);
                worst = worst.max(t);
            }
            assert!(worst <= bound[i] * (1.0 + 1e-12));
            assert!(worst >= bound[i] * (1.0 - 1e-5), "{worst} vs {}", bound[i]);
        }
    }

    /// A delay beyond 90 degrees of phase at a frequency where the loop
    /// passes: no R guarantees convergence; a 10 % radius around the model
    /// is guaranteed with some R. A radius above |P| (the phase unknown)
    /// is not.
    #[test]
    fn a_large_phase_error_cannot_be_bought_with_r() {
        let cl = model();
        let f: Vec<f64> = (1..=40).map(|k| 0.05 * k as f64).collect();
        let delayed: Vec<c64> = f
            .iter()
            .map(|f| {
                let omega = 2.0 * std::f64::consts::PI * f;
                plant_response(cl.plant(), omega) * c64::new(0.0, -omega * 0.3).exp()
            })
            .collect();
        let re: Vec<f64> = delayed.iter().map(|p| p.re).collect();
        let im: Vec<f64> = delayed.iter().map(|p| p.im).collect();
        let meas = MeasuredResponse::new(f.clone(), &re, &im, vec![0.0; f.len()]).unwrap();
        let set = LoopSet::new(&cl, &meas).unwrap();
        let conds: Vec<_> = default_r_grid(&set, 1.0)
            .iter()
            .map(|r| set.condition(1.0, *r, 0.0).unwrap())
            .collect();
        assert!(frequency_robust_choice(&conds).is_none());
        let exact_set = LoopSet::new(&cl, &exact(&cl, &f, 0.1)).unwrap();
        let conds: Vec<_> = default_r_grid(&exact_set, 1.0)
            .iter()
            .map(|r| exact_set.condition(1.0, *r, 0.0).unwrap())
            .collect();
        let (r, sup) = frequency_robust_choice(&conds).unwrap();
        assert!(sup < 1.0 && r > 0.0);
        let unknown = LoopSet::new(&cl, &exact(&cl, &f, 1.01)).unwrap();
        assert!(default_r_grid(&unknown, 1.0)
            .iter()
            .all(|r| !unknown.condition(1.0, *r, 0.0).unwrap().holds));
    }

    #[test]
    fn bad_measurements_are_named() {
        let e = MeasuredResponse::new(vec![1.0, 0.5], &[1.0, 1.0], &[0.0, 0.0], vec![0.0; 2])
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "invalid measured response f_hz: point 1 is 0.5 Hz: frequencies must be positive and \
             strictly increasing"
        );
        let e = MeasuredResponse::new(vec![1.0], &[1.0], &[0.0], vec![-1.0])
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "invalid measured response radius: point 0 is -1: a radius is at least 0"
        );
        let cl = model();
        let e = LoopSet::new(&cl, &exact(&cl, &[10.0], 0.0)).map(|_| ());
        assert!(e.is_ok());
        let m = MeasuredResponse::new(vec![50.0], &[1.0], &[0.0], vec![0.0]).unwrap();
        let e = LoopSet::new(&cl, &m).unwrap_err().to_string();
        assert_eq!(
            e,
            "invalid measured response f_hz: point 0 is 50 Hz, at or above the Nyquist frequency \
             50 Hz of Ts = 0.01 s"
        );
    }
}

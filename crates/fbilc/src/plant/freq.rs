//! Frequency-domain analysis of the loop `L = H C(theta)` on the unit circle:
//! Bode data, gain and phase margins with their crossover frequencies, and the
//! sensitivity peak `Ms = max |1 / (1 + L)|`.
//!
//! Frequencies are in rad/s, `z = exp(j omega Ts)`, on `(0, pi / Ts]`.
//! Crossings are located on a logarithmic grid and refined by bisection:
//! - phase crossover (for the gain margin): `Im L = 0` with `Re L < 0`,
//!   `GM = 1 / |L|` (absolute, not dB);
//! - gain crossover (for the phase margin): `|L| = 1`,
//!   `PM = 180 deg + arg L`, wrapped to `(-180, 180]`.
//!
//! When there are several crossings the one closest to instability is
//! reported, as python-control's `stability_margins` does: the gain margin
//! with the smallest `|ln GM|` (below 1 is a lower gain margin, for
//! conditionally stable loops) and the phase margin with the smallest `|PM|`;
//! `None` when there is no crossing.
//! Margins describe the loop only when it is stable; check the poles.
//!
//! ## References
//! - K. J. Åström, R. M. Murray, *Feedback Systems*, 2nd ed., Sec. 10.3
//!   (stability margins, sensitivity peak).

use crate::error::{Error, Result};
use crate::plant::DiscreteSs;
use crate::plant::PidFamily;
use crate::plant::PidGains;
use faer::c64;

/// `H(e^{j omega Ts}) C(e^{j omega Ts})` for the plant and PID (2.2).
pub fn loop_gain(plant: &DiscreteSs, gains: PidGains, omega: f64) -> c64 {
    plant_response(plant, omega) * pid_response(gains, plant.ts(), omega)
}

/// `C(theta, e^{j omega Ts})` of (2.2).
pub fn pid_response(gains: PidGains, ts: f64, omega: f64) -> c64 {
    let z = c64::new(0.0, omega * ts).exp();
    let one = c64::new(1.0, 0.0);
    c64::new(gains.kp, 0.0)
        + c64::new(gains.ki * ts, 0.0) * z / (z - one)
        + c64::new(gains.kd / ts, 0.0) * (z - one) / z
}

/// `H(e^{j omega Ts}) = C (zI - A)^{-1} B + D`.
pub fn plant_response(plant: &DiscreteSs, omega: f64) -> c64 {
    let z = c64::new(0.0, omega * plant.ts()).exp();
    crate::linalg::response(plant.a(), plant.b(), plant.c(), plant.d(), z)
}

/// The plant's frequency response on the margin grid, computed once so that
/// margins of many PIDs on the same plant are cheap; for a filtered PID's
/// family ([`PidFamily`]) with its basis responses, so that `C(theta)` is
/// three complex products per point.
#[derive(Debug, Clone)]
pub struct PlantResponse {
    plant: DiscreteSs,
    family: PidFamily,
    omega: Vec<f64>,
    h: Vec<c64>,
    /// `z / (z - 1)` and `(z - 1) / z` at each grid point: `C(theta)` is
    /// then two real-complex products per point, no exponential.
    pid_basis: Vec<(c64, c64)>,
    /// A filtered family's `(B_1, B_2, B_3)` at each grid point (empty for
    /// the paper's PID).
    basis: Vec<[c64; 3]>,
}

impl PlantResponse {
    /// Evaluates `H` on the 4000-point margin grid, for the paper's PID.
    pub fn new(plant: &DiscreteSs) -> Self {
        Self::for_family(plant, PidFamily::Paper)
    }

    /// Evaluates `H` and the family's basis on the 4000-point margin grid.
    pub fn for_family(plant: &DiscreteSs, family: PidFamily) -> Self {
        let omega = grid(plant.ts(), 4000);
        let h = omega.iter().map(|&w| plant_response(plant, w)).collect();
        let one = c64::new(1.0, 0.0);
        let (pid_basis, basis) = match family {
            PidFamily::Paper => (
                omega
                    .iter()
                    .map(|&w| {
                        let z = c64::new(0.0, w * plant.ts()).exp();
                        (z / (z - one), (z - one) / z)
                    })
                    .collect(),
                Vec::new(),
            ),
            PidFamily::Filtered(_) => (
                Vec::new(),
                omega
                    .iter()
                    .map(|&w| family.basis_response(w, plant.ts()))
                    .collect(),
            ),
        };
        Self {
            plant: plant.clone(),
            family,
            omega,
            h,
            pid_basis,
            basis,
        }
    }

    /// The response of `plant`, memoised per thread (the last few plants):
    /// an experiment analyses many PIDs on one plant, and each analysis
    /// would otherwise evaluate `H` on the 4000-point grid again. A pure
    /// function of the plant, so the memo never changes a result.
    pub fn shared(plant: &DiscreteSs) -> std::rc::Rc<PlantResponse> {
        Self::shared_for(plant, &PidFamily::Paper)
    }

    /// [`PlantResponse::shared`] for a family.
    pub fn shared_for(plant: &DiscreteSs, family: &PidFamily) -> std::rc::Rc<PlantResponse> {
        thread_local! {
            static MEMO: std::cell::RefCell<Vec<std::rc::Rc<PlantResponse>>> =
                const { std::cell::RefCell::new(Vec::new()) };
        }
        MEMO.with(|m| {
            let mut m = m.borrow_mut();
            if let Some(r) = m.iter().find(|r| r.plant == *plant && r.family == *family) {
                return r.clone();
            }
            let r = std::rc::Rc::new(PlantResponse::for_family(plant, family.clone()));
            if m.len() >= 8 {
                m.remove(0);
            }
            m.push(r.clone());
            r
        })
    }

    /// Margins of `H C(gains)`; see [`margins`].
    pub fn margins(&self, gains: PidGains) -> Result<Margins> {
        gains.check()?;
        let l: Vec<c64> = if self.basis.is_empty() {
            self.paper_response(gains).collect()
        } else {
            self.basis_response(gains).collect()
        };
        let c = self.crossovers_of(gains, l.iter().copied())?;
        let lg = |w: f64| self.loop_gain(gains, w);
        Ok(peak_of(&lg, &self.omega, &l, c))
    }

    /// The gain and phase margins of `H C(gains)` without the sensitivity
    /// peak: the same values as [`PlantResponse::margins`] at less than half
    /// its cost, for searches that evaluate them thousands of times.
    pub fn crossovers(&self, gains: PidGains) -> Result<Crossovers> {
        gains.check()?;
        // Statically dispatched: the searches call this thousands of times.
        if self.basis.is_empty() {
            self.crossovers_of(gains, self.paper_response(gains))
        } else {
            self.crossovers_of(gains, self.basis_response(gains))
        }
    }

    /// `L` at any `omega` (off the grid), for the refinements.
    fn loop_gain(&self, gains: PidGains, omega: f64) -> c64 {
        match self.family {
            PidFamily::Paper => loop_gain(&self.plant, gains, omega),
            PidFamily::Filtered(_) => {
                plant_response(&self.plant, omega)
                    * self.family.response(gains, omega, self.plant.ts())
            }
        }
    }

    /// `L` on the grid, point by point, for the paper's PID.
    fn paper_response(&self, gains: PidGains) -> impl Iterator<Item = c64> + '_ {
        let ts = self.plant.ts();
        let (ki, kd) = (gains.ki * ts, gains.kd / ts);
        let kp = c64::new(gains.kp, 0.0);
        self.h
            .iter()
            .zip(&self.pid_basis)
            .map(move |(h, (i, d))| h * (kp + i * ki + d * kd))
    }

    /// `L` on the grid for a filtered family: three products per point.
    fn basis_response(&self, gains: PidGains) -> impl Iterator<Item = c64> + '_ {
        self.h
            .iter()
            .zip(&self.basis)
            .map(move |(h, [b1, b2, b3])| h * (b1 * gains.kp + b2 * gains.ki + b3 * gains.kd))
    }

    fn crossovers_of(&self, gains: PidGains, l: impl Iterator<Item = c64>) -> Result<Crossovers> {
        crossings(&self.omega, l, |w| self.loop_gain(gains, w))
    }
}

/// The margins and `Ms` of any loop whose gain is `lg(omega)`, on the
/// 4000-point margin grid up to `pi / Ts` (for a loop closed in continuous
/// time, `lg` is `P(j omega) C(j omega)`, up to the learner's Nyquist
/// frequency).
pub fn margins_of(ts: f64, lg: impl Fn(f64) -> c64) -> Result<Margins> {
    let omega = grid(ts, 4000);
    let l: Vec<c64> = omega.iter().map(|&w| lg(w)).collect();
    let c = crossings(&omega, l.iter().copied(), &lg)?;
    Ok(peak_of(&lg, &omega, &l, c))
}

/// Bode data of any loop gain `lg` on `omega`.
pub fn bode_of(omega: &[f64], lg: impl Fn(f64) -> c64) -> Bode {
    let l: Vec<c64> = omega.iter().map(|&w| lg(w)).collect();
    bode_from(omega, &l)
}

/// The crossings of `L` (given on the grid by `l`), each bracketed by a
/// sign change between neighbouring grid points and refined by
/// [`bisect`]; an error when `L` is not finite at some grid point.
fn crossings(
    omega: &[f64],
    l: impl Iterator<Item = c64>,
    lg: impl Fn(f64) -> c64,
) -> Result<Crossovers> {
    let mut c = Crossovers {
        gain_margin: None,
        phase_crossover: None,
        phase_margin_deg: None,
        gain_crossover: None,
    };
    let mut prev: Option<(c64, bool)> = None;
    for (k, b) in l.enumerate() {
        if !(b.re.is_finite() && b.im.is_finite()) {
            return Err(Error::Numerical(
                "the loop gain is not finite on the unit circle",
            ));
        }
        // |L| < 1 at each grid point, once per point, as |L|^2 < 1: the
        // same test as `norm() < 1` except within an ulp of |L| = 1, and
        // without a hypot (the costliest part of the scan).
        let b_inside = b.norm_sqr() < 1.0;
        if let Some((a, a_inside)) = prev {
            if (a.im < 0.0) != (b.im < 0.0) && (a.re < 0.0 || b.re < 0.0) {
                let w = bisect(|w| lg(w).im, omega[k - 1], omega[k]);
                let v = lg(w);
                if v.re < 0.0 {
                    let g = 1.0 / v.norm();
                    if c.gain_margin.is_none_or(|m| g.ln().abs() < m.ln().abs()) {
                        c.gain_margin = Some(g);
                        c.phase_crossover = Some(w);
                    }
                }
            }
            if a_inside != b_inside {
                let w = bisect(|w| lg(w).norm() - 1.0, omega[k - 1], omega[k]);
                let mut p = 180.0 + lg(w).arg().to_degrees();
                if p > 180.0 {
                    p -= 360.0;
                }
                if c.phase_margin_deg.is_none_or(|m| p.abs() < m.abs()) {
                    c.phase_margin_deg = Some(p);
                    c.gain_crossover = Some(w);
                }
            }
        }
        prev = Some((b, b_inside));
    }
    Ok(c)
}

/// The gain and phase margins with their crossover frequencies (the part of
/// [`Margins`] that needs no sensitivity peak).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossovers {
    /// Gain margin (absolute), `None` without a phase crossover.
    pub gain_margin: Option<f64>,
    /// Phase-crossover frequency of the gain margin, rad/s.
    pub phase_crossover: Option<f64>,
    /// Phase margin in degrees, `None` without a gain crossover.
    pub phase_margin_deg: Option<f64>,
    /// Gain-crossover frequency of the phase margin, rad/s.
    pub gain_crossover: Option<f64>,
}

/// Bode data of `L`.
#[derive(Debug, Clone, PartialEq)]
pub struct Bode {
    /// Frequencies, rad/s.
    pub omega: Vec<f64>,
    /// `|L|`.
    pub magnitude: Vec<f64>,
    /// `arg L` in degrees, unwrapped along the grid.
    pub phase_deg: Vec<f64>,
}

/// Stability margins and the sensitivity peak.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margins {
    /// Gain margin (absolute), `None` without a phase crossover.
    pub gain_margin: Option<f64>,
    /// Phase-crossover frequency of the gain margin, rad/s.
    pub phase_crossover: Option<f64>,
    /// Phase margin in degrees, `None` without a gain crossover.
    pub phase_margin_deg: Option<f64>,
    /// Gain-crossover frequency of the phase margin, rad/s.
    pub gain_crossover: Option<f64>,
    /// `Ms = max |1 / (1 + L)|` over the grid, refined.
    pub sensitivity_peak: f64,
    /// Frequency of `Ms`, rad/s.
    pub sensitivity_peak_omega: f64,
}

/// A logarithmic grid from `1e-4 pi / Ts` to `pi / Ts` (`points` >= 2).
pub fn grid(ts: f64, points: usize) -> Vec<f64> {
    let hi = std::f64::consts::PI / ts;
    let lo = hi * 1e-4;
    let points = points.max(2);
    (0..points)
        .map(|k| lo * (hi / lo).powf(k as f64 / (points - 1) as f64))
        .collect()
}

/// Bode data of `L` on `omega`.
pub fn bode(plant: &DiscreteSs, gains: PidGains, omega: &[f64]) -> Bode {
    bode_of(omega, |w| loop_gain(plant, gains, w))
}

fn bode_from(omega: &[f64], l: &[c64]) -> Bode {
    let mut phase_deg = Vec::with_capacity(l.len());
    let mut prev: Option<f64> = None;
    for v in l {
        let mut p = v.arg().to_degrees();
        if let Some(q) = prev {
            p += 360.0 * ((q - p) / 360.0).round();
        }
        phase_deg.push(p);
        prev = Some(p);
    }
    Bode {
        omega: omega.to_vec(),
        magnitude: l.iter().map(|v| v.norm()).collect(),
        phase_deg,
    }
}

/// A root of `f` in `[lo, hi]` (a sign change) by the Illinois variant of
/// regula falsi, with a bisection step whenever the bracket fails to halve:
/// superlinear on the smooth `Im L` and `|L| - 1`, never slower than
/// bisection. Stops at 1e-14 relative width.
fn bisect(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let (mut flo, mut fhi) = (f(lo), f(hi));
    if flo == 0.0 {
        return lo;
    }
    if fhi == 0.0 || (flo < 0.0) == (fhi < 0.0) {
        return hi;
    }
    let mut side = 0i8;
    let mut width = hi - lo;
    for _ in 0..100 {
        if hi - lo <= 1e-14 * hi.abs() {
            break;
        }
        let mut x = lo + flo * (hi - lo) / (flo - fhi);
        if !(x > lo && x < hi) {
            x = 0.5 * (lo + hi);
        }
        let fx = f(x);
        if fx == 0.0 {
            return x;
        }
        if (fx < 0.0) == (flo < 0.0) {
            lo = x;
            flo = fx;
            if side == -1 {
                fhi *= 0.5;
            }
            side = -1;
        } else {
            hi = x;
            fhi = fx;
            if side == 1 {
                flo *= 0.5;
            }
            side = 1;
        }
        if hi - lo > 0.5 * width {
            let m = 0.5 * (lo + hi);
            let fm = f(m);
            if (fm < 0.0) == (flo < 0.0) {
                lo = m;
                flo = fm;
            } else {
                hi = m;
                fhi = fm;
            }
            side = 0;
        }
        width = hi - lo;
    }
    0.5 * (lo + hi)
}

/// Gain and phase margins and `Ms` of `L = H C(theta)`.
pub fn margins(plant: &DiscreteSs, gains: PidGains) -> Result<Margins> {
    PlantResponse::shared(plant).margins(gains)
}

/// Completes `c` with `Ms = max |1 / (1 + L)|`: the largest grid value,
/// refined by golden section between its neighbours.
fn peak_of(lg: &impl Fn(f64) -> c64, omega: &[f64], l: &[c64], c: Crossovers) -> Margins {
    let s = |v: c64| 1.0 / (c64::new(1.0, 0.0) + v).norm();
    let (mut kmax, mut smax) = (0, 0.0);
    for (k, v) in l.iter().enumerate() {
        let sv = s(*v);
        if sv > smax {
            smax = sv;
            kmax = k;
        }
    }
    // Golden-section refinement of the peak between the neighbouring grid points.
    let (mut a, mut b) = (
        omega[kmax.saturating_sub(1)],
        omega[(kmax + 1).min(omega.len() - 1)],
    );
    // 26 golden steps shrink the grid cell (0.23 % wide) to 8e-9 relative;
    // Ms is flat at its peak, so its value is then exact to ~1e-16.
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..26 {
        let c = b - phi * (b - a);
        let d = a + phi * (b - a);
        if s(lg(c)) > s(lg(d)) {
            b = d;
        } else {
            a = c;
        }
    }
    let w_peak = 0.5 * (a + b);
    let peak = s(lg(w_peak)).max(smax);
    Margins {
        gain_margin: c.gain_margin,
        phase_crossover: c.phase_crossover,
        phase_margin_deg: c.phase_margin_deg,
        gain_crossover: c.gain_crossover,
        sensitivity_peak: peak,
        sensitivity_peak_omega: if peak > smax { w_peak } else { omega[kmax] },
    }
}

#[cfg(test)]
#[allow(clippy::excessive_precision)]
mod tests {
    use super::*;
    use crate::plant::dc_motor;
    use approx::assert_relative_eq;

    /// Reference: python-control 0.10.2 `frequency_response` of H * C and
    /// `stability_margins`, tools/reference_values.py.
    #[test]
    fn margins_match_python_control() {
        let plant = dc_motor::printed_5_3();
        let l = loop_gain(&plant, PidGains::paper_initial(), 1.0);
        assert_relative_eq!(l.re, REF_L1.0, max_relative = 1e-10);
        assert_relative_eq!(l.im, REF_L1.1, max_relative = 1e-10);
        let m = margins(&plant, PidGains::paper_initial()).unwrap();
        assert_relative_eq!(m.gain_margin.unwrap(), REF_GM, max_relative = 1e-6);
        assert_relative_eq!(m.phase_margin_deg.unwrap(), REF_PM, max_relative = 1e-6);
        assert_relative_eq!(m.gain_crossover.unwrap(), REF_WGC, max_relative = 1e-6);
        assert_relative_eq!(m.phase_crossover.unwrap(), REF_WPC, max_relative = 1e-6);
        assert_relative_eq!(1.0 / m.sensitivity_peak, REF_SM, max_relative = 1e-4);
    }

    // The initial loop is conditionally stable (a double integrator: plant and
    // PID), so its gain margin is a lower one (< 1). Values from python-control's
    // FRD method on 200000 points; its default polynomial method is
    // ill-conditioned on this loop and returns a phase crossover that is not one.
    const REF_L1: (f64, f64) = (-0.503461533965669, -0.4195567600226288);
    const REF_GM: f64 = 0.2008647103143081;
    const REF_PM: f64 = 27.52715231238912;
    const REF_WGC: f64 = 0.7911046056094169;
    const REF_WPC: f64 = 0.3738814524707633;
    const REF_SM: f64 = 0.4665246491062757;

    /// The search's crossovers are those of the full margins, exactly, and
    /// both refuse bad gains with the same error.
    #[test]
    fn crossovers_are_the_margins_without_the_peak() {
        let plant = dc_motor::printed_5_3();
        let resp = PlantResponse::new(&plant);
        for g in [
            PidGains::paper_initial(),
            PidGains::new(0.5, 0.05, 0.2),
            PidGains::new(8.0, 2.0, 0.0),
            PidGains::new(1e-3, 0.0, 0.0),
        ] {
            let m = resp.margins(g).unwrap();
            let c = resp.crossovers(g).unwrap();
            assert_eq!(c.gain_margin, m.gain_margin, "{g:?}");
            assert_eq!(c.phase_crossover, m.phase_crossover, "{g:?}");
            assert_eq!(c.phase_margin_deg, m.phase_margin_deg, "{g:?}");
            assert_eq!(c.gain_crossover, m.gain_crossover, "{g:?}");
        }
        // Bad gains are refused alike.
        let bad = PidGains::new(f64::NAN, 0.0, 0.0);
        assert_eq!(
            resp.crossovers(bad).unwrap_err().to_string(),
            resp.margins(bad).unwrap_err().to_string()
        );
    }
}

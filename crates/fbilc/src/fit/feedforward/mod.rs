//! A learned reference feedforward `F`: the part of the learned experience
//! that transfers to new tasks.
//!
//! After learning, the input is mostly the feedforward `u_ff ≈ G⁻¹ y_d`
//! (Section 3: the feedback error is small), which depends on the
//! reference, not on the error; a PID fitted by (3.17) cannot represent it.
//! This module fits a filter `u = F(x)` from logged data only, with no plant
//! model, and applies it to any new reference. Put beside a PID `C`, the
//! result is a two-degree-of-freedom controller `u = F(y_d) + C (y_d − y)`.
//!
//! ## Data ([`FitData`])
//! - [`FitData::Measured`] (default): from the measured output `y(0..N)` of
//!   the learned trial to the total input `u(0..N−1)` that was applied. This
//!   is an identification of the plant's inverse from the trial's own data:
//!   the relation `u = G⁻¹ y` holds at every sample (up to noise), whatever
//!   the feedback, so the fitted `F` is exact wherever the task excited it,
//!   and `F(y_d)` is the feedforward that makes `y = y_d` (with `e = 0` the
//!   PID contributes nothing, so any PID can be put beside `F`).
//! - [`FitData::Reference`]: from the reference `y_d(0..N)` to the learned
//!   `u_ff(0..N−1)` (feedforward tuning by fitting the ILC signal, e.g. Dai
//!   et al., IEEE TIE 2020). The relation is only approximate (the trial's
//!   error is not zero, and NOILC's last samples carry its terminal effect),
//!   so by default the last `max(10, N/50)` samples are left out.
//!
//! ## Structures ([`Structure`])
//! With `x̃(k)` the signal held at its end values outside `0..=N`:
//! - FIR with preview: `u(t) = Σ_{j=−m..p} b_j x̃(t+j)`;
//! - IIR/ARX with preview: `u(t) = −Σ_{i=1..n_a} a_i u(t−i) + Σ_{j=−m..p} b_j x̃(t+j)`,
//!   started from its steady state for `x̃(0)` (`u(t<0) = x(0) Σb / (1 + Σa)`);
//! - derivatives: `u(t) = Σ_{k=0..K} c_k (∇^k x̃)(t+p) / Ts^k` (position,
//!   velocity, acceleration, jerk, snap; backward differences `∇` ending
//!   `p` samples ahead).
//!
//! ## Fit and order choice
//! Each candidate is an ordinary least-squares fit (QR on unit-norm columns,
//! with an optional ridge `λ ‖θ_scaled‖²`). A candidate whose column-scaled
//! regression matrix has a condition number above `max_cond` (default 1e8) is
//! *not identifiable* from the data (a parabola excites only a few
//! directions) and is skipped, with the reason recorded.
//!
//! Orders are chosen by **hold-out simulation**: each candidate is fitted on
//! the first 70 % of the usable samples, then `F` is run as a filter (not a
//! one-step predictor) over the whole trial and scored by its relative RMS
//! error on the last 30 %; the score is the larger of that and the relative
//! simulation error of the refit on all samples (an IIR fit can match the
//! one-step equation errors and still drift as a filter). The chosen
//! structure is the one with the fewest parameters among those within 10 % of
//! the best score (scores below 1e-8, rounding, count as equal); it is then
//! refitted on all samples. On a long trial the choice looks at the first
//! [`SELECT_SAMPLES`] usable samples only; the refit uses all of them, so the
//! whole fit is `O(N k²)` for `k` parameters. A structure given explicitly that is not identifiable
//! falls back to the next lower order, with a warning.
//!
//! ## Stability and damping by construction
//! The poles of an IIR `F` (roots of `z^{n_a} + a_1 z^{n_a−1} + … + a_{n_a}`)
//! must lie in the region `|z| ≤ rho_max` (default 0.995) with damping ratio
//! `ζ(z) ≥ zeta_min` (default 0.2; [`damping`]: `ζ` of the `s = ln(z)/Ts`
//! the pole samples). The radius keeps `F` stable; the damping keeps it
//! from ringing: a least-squares `F` fitted to `y → u` inverts the plant,
//! and a plant sampled by a zero-order hold has sampling zeros near `−1`
//! (Åström, Hagander & Sternby 1984), so the plain fit of a delayed or
//! higher-order plant puts a pole near `−1` (`ζ ≈ 0`) whose output
//! alternates sign every sample, tens of times the input the task needs.
//! A lightly damped complex pair rings after every change of the reference
//! the same way. When the least-squares solution leaves the region the fit
//! is redone inside it: the denominator is parameterised by the reflection
//! coefficients `k_i ∈ [−1, 1]` of `A(ρ w)` (the Schur-Cohn / Levinson
//! step-up recursion maps the box onto exactly the polynomials with every
//! root in `|z| ≤ ρ`), points of the box with a pole below `zeta_min` are
//! refused (a barrier; the search starts inside, at every pole in 0), the
//! numerator is eliminated by least squares (variable projection), and
//! Nelder-Mead searches the box. No fitted `F` leaves this module with a
//! pole outside the region, and a fit that needed the region says so
//! ([`FeedforwardWarning::PoleBound`]).

mod filter;
mod problem;
mod structure;

pub use structure::{Structure, MAX_ORDER, SELECT_SAMPLES};

use crate::error::{check_finite, check_ts, Error, Result};
use faer::c64;
use filter::filter;
use problem::Problem;

/// What a fit of `F` warns about.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum FeedforwardWarning {
    /// The structure asked for cannot be identified from the trial: the
    /// next lower order was fitted instead.
    Fallback {
        /// The structure asked for.
        from: Structure,
        /// The structure fitted.
        to: Structure,
        /// Why `from` could not be identified.
        why: String,
    },
    /// The least-squares `F` had a pole outside the region (modulus above
    /// `rho_max` or damping below `zeta_min`): it was fitted inside it.
    PoleBound {
        /// The bound on the pole modulus.
        rho_max: f64,
        /// The bound on the damping ratio.
        zeta_min: f64,
        /// The largest pole modulus of the least-squares `F`.
        ls_max_pole_radius: f64,
        /// The least damping ratio of the least-squares `F`'s poles.
        ls_min_damping: f64,
        /// The largest pole modulus of the fitted `F`.
        max_pole_radius: f64,
        /// The least damping ratio of the fitted `F`'s poles.
        min_damping: f64,
    },
    /// Of the two data sources, the one not chosen could not be fitted.
    OtherSourceFailed {
        /// Why.
        error: Error,
    },
}

impl FeedforwardWarning {
    /// A short stable name of the kind, e.g. `feedforward_pole_bound`.
    pub fn kind(&self) -> &'static str {
        match self {
            FeedforwardWarning::Fallback { .. } => "feedforward_fallback",
            FeedforwardWarning::PoleBound { .. } => "feedforward_pole_bound",
            FeedforwardWarning::OtherSourceFailed { .. } => "feedforward_other_source_failed",
        }
    }
}

impl std::fmt::Display for FeedforwardWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FeedforwardWarning::Fallback { from, to, why } => write!(
                f,
                "the feedforward structure {} cannot be identified from this trial ({why}); falling back to {}",
                from.describe(),
                to.describe()
            ),
            FeedforwardWarning::PoleBound {
                rho_max,
                zeta_min,
                ls_max_pole_radius,
                ls_min_damping,
                max_pole_radius,
                min_damping,
            } => write!(
                f,
                "the least-squares feedforward had a pole outside the region |z| <= {rho_max}, damping >= {zeta_min} \
                 (largest |z| = {ls_max_pole_radius:.6}, least damping {ls_min_damping:.4}: a pole near -1 inverts a \
                 sampling zero of the plant and makes the input alternate every sample; a lightly damped one rings): \
                 F was fitted inside the region (largest pole |z| = {max_pole_radius:.6}, least damping {min_damping:.4})"
            ),
            FeedforwardWarning::OtherSourceFailed { error } => {
                write!(f, "the other data source could not be fitted: {error}")
            }
        }
    }
}

/// What `F` is fitted from (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FitData {
    /// Measured output `y` to total input `u` (an inverse-model fit).
    #[default]
    Measured,
    /// Reference `y_d` to learned feedforward `u_ff`.
    Reference,
}

impl FitData {
    /// `measured` or `reference`.
    pub fn key(&self) -> &'static str {
        match self {
            FitData::Measured => "measured",
            FitData::Reference => "reference",
        }
    }
}

/// How `F` is fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedforwardSettings {
    /// The data the fit uses; `None` (the default) lets the caller choose:
    /// [`crate::experiment::learn_pids`] fits both and keeps the one whose
    /// 2-DOF controller tracks the known task better through the nominal
    /// model; [`fit_feedforward`] alone uses [`FitData::Measured`].
    pub data: Option<FitData>,
    /// A fixed structure, or `None` to choose by hold-out simulation.
    pub structure: Option<Structure>,
    /// Largest preview the automatic choice tries (`None`: the relative
    /// degree + 2).
    pub max_preview: Option<usize>,
    /// Ridge weight on the column-scaled parameters (0: none).
    pub ridge: f64,
    /// Bound on the modulus of the poles of `F`, in `(0, 1)`.
    pub rho_max: f64,
    /// Least damping ratio of a pole of `F` ([`damping`]), in `[0, 1]`.
    pub zeta_min: f64,
    /// Samples left out at the start of the trial.
    pub trim_start: usize,
    /// Samples left out at the end (`None`: 0 for measured data,
    /// `max(10, N/50)` for reference data).
    pub trim_end: Option<usize>,
    /// Condition number above which a structure is not identifiable.
    pub max_cond: f64,
}

impl Default for FeedforwardSettings {
    fn default() -> Self {
        Self {
            data: None,
            structure: None,
            max_preview: None,
            ridge: 0.0,
            rho_max: 0.995,
            zeta_min: 0.2,
            trim_start: 0,
            trim_end: None,
            max_cond: 1e8,
        }
    }
}

impl FeedforwardSettings {
    /// Checks every field; the error names it.
    pub fn check(&self) -> Result<()> {
        let bad =
            |name: &'static str, reason: String| Err(Error::InvalidParameter { name, reason });
        if let Some(s) = &self.structure {
            s.check()?;
        }
        if let Some(p) = self.max_preview {
            if p == 0 || p > MAX_ORDER {
                return bad("max_preview", format!("must be 1 to {MAX_ORDER}, got {p}"));
            }
        }
        if !(self.ridge.is_finite() && self.ridge >= 0.0 && self.ridge <= 1e6) {
            return bad("ridge", format!("must be in [0, 1e6], got {}", self.ridge));
        }
        if !(self.rho_max.is_finite() && self.rho_max > 0.0 && self.rho_max < 1.0) {
            return bad(
                "rho_max",
                format!(
                    "must be in (0, 1) (the feedforward F must be stable), got {}",
                    self.rho_max
                ),
            );
        }
        if !(self.zeta_min.is_finite() && (0.0..=1.0).contains(&self.zeta_min)) {
            return bad(
                "zeta_min",
                format!(
                    "must be in [0, 1] (the least damping ratio of a pole of F), got {}",
                    self.zeta_min
                ),
            );
        }
        if !(self.max_cond.is_finite() && self.max_cond >= 10.0 && self.max_cond <= 1e14) {
            return bad(
                "max_cond",
                format!("must be in [10, 1e14], got {}", self.max_cond),
            );
        }
        Ok(())
    }

    fn trim_end_for(&self, n: usize) -> usize {
        self.trim_end
            .unwrap_or(match self.data.unwrap_or_default() {
                FitData::Measured => 0,
                FitData::Reference => (n / 50).max(10),
            })
    }
}

/// A fitted feedforward filter `F`.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedFeedforward {
    /// Its structure.
    pub structure: Structure,
    /// The data it was fitted from.
    pub data: FitData,
    /// Sample time.
    pub ts: f64,
    /// Denominator `a_1..a_{n_a}` (empty for FIR and derivatives).
    pub a: Vec<f64>,
    /// Numerator taps on `x(t + taps_from ..)`.
    pub b: Vec<f64>,
    /// Offset of `b[0]`: `u(t)` uses `x(t + taps_from + j)` with weight `b[j]`.
    pub taps_from: i64,
    /// Derivative coefficients `c_0..c_K` (the derivative basis only).
    pub derivative_coefficients: Vec<f64>,
    /// Poles of `F`, decreasing modulus.
    pub poles: Vec<c64>,
    /// Their largest modulus (0 without poles).
    pub max_pole_radius: f64,
    /// The poles of the plain least-squares `F`, before the region was
    /// imposed (equal to `poles` when it was not needed).
    pub least_squares_poles: Vec<c64>,
    /// Whether the stability bound was active (the least-squares solution
    /// broke it and the fit was redone under it).
    pub constrained: bool,
    /// `‖F(x) − w‖ / ‖w‖` over the fitted samples, `F` run as a filter.
    pub fit_relative_residual: f64,
    /// Condition number of the column-scaled regression matrix.
    pub conditioning: f64,
    /// Samples the fit used.
    pub rows: usize,
}

impl LearnedFeedforward {
    /// `F` applied to a reference `x(0..=M)` of any length: `u(0..M−1)`, the
    /// `M` lifted feedforward samples of (2.10).
    pub fn apply(&self, x: &[f64]) -> Result<Vec<f64>> {
        if x.len() < 2 {
            return Err(Error::InvalidParameter {
                name: "reference",
                reason: format!("the feedforward needs at least 2 samples, got {}", x.len()),
            });
        }
        check_finite("reference", x)?;
        let u = filter(&self.a, &self.b, self.taps_from, x, x.len() - 1);
        check_finite("learned feedforward F(y_d)", &u)?;
        Ok(u)
    }

    /// The least damping ratio of its poles ([`damping`]; 1 without poles).
    pub fn min_damping(&self) -> f64 {
        self.poles.iter().map(|z| damping(*z)).fold(1.0, f64::min)
    }

    /// Its poles in words: `no poles (FIR)`, or the largest modulus and the
    /// least damping ratio.
    pub fn describe_poles(&self) -> String {
        if self.poles.is_empty() {
            "no poles (FIR)".into()
        } else {
            format!(
                "largest pole |z| = {:.6}, least damping {:.3}",
                self.max_pole_radius,
                self.min_damping()
            )
        }
    }

    /// The DC gain `Σb / (1 + Σa)`.
    pub fn dc_gain(&self) -> f64 {
        self.b.iter().sum::<f64>() / (1.0 + self.a.iter().sum::<f64>())
    }
}

/// The damping ratio `ζ` of a discrete pole `z`: with `s = ln(z) / Ts` the
/// continuous pole it samples, `ζ = −Re s / |s| = −ln|z| / √(ln²|z| + arg²z)`
/// (independent of `Ts`). 1 on `[0, 1)` of the real axis and at `z = 0`, 0 on
/// the unit circle, and near 0 at `z = −0.995` (`arg z = π`).
pub fn damping(z: c64) -> f64 {
    let r = z.norm();
    if r == 0.0 {
        return 1.0;
    }
    let (lr, th) = (r.ln(), z.im.atan2(z.re).abs());
    let s = lr.hypot(th);
    if s == 0.0 {
        0.0
    } else {
        -lr / s
    }
}

/// One structure the automatic choice tried.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The structure.
    pub structure: Structure,
    /// Relative hold-out simulation error (`None` when skipped).
    pub score: Option<f64>,
    /// Condition number of its column-scaled regression matrix.
    pub conditioning: f64,
    /// Why it was skipped, if it was.
    pub skipped: Option<String>,
}

/// The outcome of [`fit_feedforward`].
#[derive(Debug, Clone, PartialEq)]
pub struct FeedforwardFit {
    /// The chosen filter.
    pub feedforward: LearnedFeedforward,
    /// Every structure tried (one entry for a fixed structure).
    pub candidates: Vec<Candidate>,
    /// What the fit had to do that a user should know (fallbacks, an
    /// active stability bound).
    pub warnings: Vec<FeedforwardWarning>,
}

/// One logged trial, the data a feedforward fit can use.
#[derive(Debug, Clone, Copy)]
pub struct TrialData<'a> {
    /// Reference `y_d(0..=N)`.
    pub y_d: &'a [f64],
    /// Measured output `y(0..=N)`.
    pub y: &'a [f64],
    /// Total input, at least `u(0..N−1)`.
    pub u: &'a [f64],
    /// Applied feedforward, at least `u_ff(0..N−1)`.
    pub u_ff: &'a [f64],
    /// Sample time.
    pub ts: f64,
}

/// Fits `F` to one trial (see the module docs). `relative_degree` bounds the
/// preview the automatic choice tries from below (at least 1).
pub fn fit_feedforward(
    trial: &TrialData<'_>,
    relative_degree: usize,
    settings: &FeedforwardSettings,
) -> Result<FeedforwardFit> {
    settings.check()?;
    check_ts(trial.ts)?;
    let n = trial.y_d.len().saturating_sub(1);
    let data = settings.data.unwrap_or_default();
    let (x, w) = match data {
        FitData::Measured => (trial.y, trial.u),
        FitData::Reference => (trial.y_d, trial.u_ff),
    };
    let (xname, wname) = match data {
        FitData::Measured => ("measured output y", "input u"),
        FitData::Reference => ("reference y_d", "feedforward u_ff"),
    };
    crate::error::check_len(xname, x, n + 1)?;
    if w.len() < n {
        return Err(Error::DimensionMismatch {
            what: wname,
            expected: n,
            found: w.len(),
        });
    }
    let w = &w[..n];
    check_finite(xname, x)?;
    check_finite(wname, w)?;
    let trim_end = settings.trim_end_for(n);
    let lo = settings.trim_start;
    let hi = n.saturating_sub(trim_end);
    let problem = Problem {
        x,
        w,
        ts: trial.ts,
        first: lo,
        end: hi,
        ridge: settings.ridge,
        rho: settings.rho_max,
        zeta: settings.zeta_min,
        data,
    };
    let mut warnings = Vec::new();
    let (chosen, candidates) = match settings.structure {
        Some(s) => given_structure(&problem, s, settings.max_cond, &mut warnings)?,
        None => {
            let max_preview = settings
                .max_preview
                .unwrap_or(relative_degree.max(1) + 2)
                .max(relative_degree.max(1));
            chosen_structure(&problem, relative_degree, max_preview, settings.max_cond)?
        }
    };
    let feedforward = problem.fit(chosen, problem.first, problem.end)?;
    if feedforward.constrained {
        let ls = &feedforward.least_squares_poles;
        warnings.push(FeedforwardWarning::PoleBound {
            rho_max: settings.rho_max,
            zeta_min: settings.zeta_min,
            ls_max_pole_radius: ls.iter().map(|z| z.norm()).fold(0.0, f64::max),
            ls_min_damping: ls.iter().map(|z| damping(*z)).fold(1.0, f64::min),
            max_pole_radius: feedforward.max_pole_radius,
            min_damping: feedforward.min_damping(),
        });
    }
    Ok(FeedforwardFit {
        feedforward,
        candidates,
        warnings,
    })
}

/// The structure given, or the next lower order the trial can identify
/// (with a warning for each fallback), and every candidate assessed.
fn given_structure(
    problem: &Problem<'_>,
    mut s: Structure,
    max_cond: f64,
    warnings: &mut Vec<FeedforwardWarning>,
) -> Result<(Structure, Vec<Candidate>)> {
    let mut candidates = Vec::new();
    loop {
        let c = problem.assess(s, max_cond)?;
        let skipped = c.skipped.clone();
        candidates.push(c);
        match skipped {
            None => return Ok((s, candidates)),
            Some(why) => match s.lower() {
                Some(l) => {
                    warnings.push(FeedforwardWarning::Fallback {
                        from: s,
                        to: l,
                        why,
                    });
                    s = l;
                }
                None => {
                    return Err(Error::InvalidParameter {
                        name: "feedforward structure",
                        reason: format!(
                            "{} cannot be identified from this trial ({why}), and there is no lower order",
                            s.describe()
                        ),
                    })
                }
            },
        }
    }
}

/// The automatic choice by hold-out simulation (see the module docs): the
/// structure with the fewest parameters within 10 % of the best score, and
/// every candidate assessed.
fn chosen_structure(
    problem: &Problem<'_>,
    relative_degree: usize,
    max_preview: usize,
    max_cond: f64,
) -> Result<(Structure, Vec<Candidate>)> {
    let (lo, hi) = (problem.first, problem.end);
    // The choice looks at the first SELECT_SAMPLES usable samples at most
    // (the refit of the chosen structure uses every sample), so a trial of
    // any length costs a bounded choice plus one O(N k²) fit.
    let window = Problem {
        end: hi.min(lo.saturating_add(SELECT_SAMPLES)),
        ..*problem
    };
    // The candidates are independent fits: in parallel, collected in order
    // (the same choice on any number of threads).
    let candidates = {
        use rayon::prelude::*;
        auto_candidates(relative_degree.max(1), max_preview)
            .par_iter()
            .map(|s| window.assess(*s, max_cond))
            .collect::<Vec<Result<Candidate>>>()
            .into_iter()
            .collect::<Result<Vec<_>>>()?
    };
    let best = candidates
        .iter()
        .filter_map(|c| c.score)
        .fold(f64::INFINITY, f64::min);
    if !best.is_finite() {
        return Err(Error::InvalidParameter {
            name: "feedforward data",
            reason: format!(
                "no feedforward structure can be identified from this trial ({} samples usable); the trial does not excite the plant",
                hi.saturating_sub(lo)
            ),
        });
    }
    // Scores below 1e-8 are rounding: all equally exact.
    let within = best * 1.1 + 1e-8;
    let chosen = candidates
        .iter()
        .filter(|c| c.score.is_some_and(|s| s <= within))
        .min_by_key(|c| c.structure.parameters())
        .map(|c| c.structure)
        .expect("the best candidate qualifies");
    Ok((chosen, candidates))
}

/// The structures the automatic choice tries: for each preview from the
/// relative degree to `max_preview`, FIR and IIR with past 0..=2 (IIR with
/// 1..=3 poles) and the derivative basis of orders 1..=4.
fn auto_candidates(r: usize, max_preview: usize) -> Vec<Structure> {
    let mut v = Vec::new();
    for preview in r..=max_preview {
        for past in 0..=2 {
            v.push(Structure::Fir { past, preview });
        }
        for poles in 1..=3 {
            for past in 0..=2 {
                v.push(Structure::Iir {
                    poles,
                    past,
                    preview,
                });
            }
        }
        for order in 1..=4 {
            v.push(Structure::Derivatives { order, preview });
        }
    }
    v
}

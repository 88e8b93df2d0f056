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
//! ## Stability by construction
//! The poles of an IIR `F` (roots of `z^{n_a} + a_1 z^{n_a−1} + … + a_{n_a}`)
//! must have modulus `≤ rho_max` (default 0.995). When the least-squares
//! solution breaks the bound, the fit is redone under it: the denominator is
//! parameterised by the reflection coefficients `k_i ∈ [−1, 1]` of
//! `A(ρ w)` (the Schur-Cohn / Levinson step-up recursion maps the box onto
//! exactly the polynomials with every root in `|z| ≤ ρ`), the numerator is
//! eliminated by least squares (variable projection), and Nelder-Mead
//! searches the box. No fitted `F` leaves this module with a pole outside
//! the bound.

use crate::error::{check_finite, check_ts, Error, Result};
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use faer::linalg::solvers::SolveLstsq;
use faer::{c64, Mat};
use std::cell::RefCell;

/// The automatic choice of structure looks at this many samples at most.
pub const SELECT_SAMPLES: usize = 50_000;

/// Largest order of any part of a structure (taps, poles, derivatives).
pub const MAX_ORDER: usize = 50;

/// The form of `F` (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Structure {
    /// Taps on `x(t−past ..= t+preview)`.
    Fir {
        /// Samples of the past, `m`.
        past: usize,
        /// Samples of preview, `p`.
        preview: usize,
    },
    /// `n_a` poles and taps on `x(t−past ..= t+preview)`.
    Iir {
        /// Denominator order `n_a ≥ 1`.
        poles: usize,
        /// Samples of the past, `m`.
        past: usize,
        /// Samples of preview, `p`.
        preview: usize,
    },
    /// Reference derivatives of orders `0..=order` at `t + preview`.
    Derivatives {
        /// Highest derivative, 1 (velocity) to 4 (snap).
        order: usize,
        /// Samples of preview, `p`.
        preview: usize,
    },
}

impl Structure {
    /// `fir`, `iir` or `derivatives`.
    pub fn kind(&self) -> &'static str {
        match self {
            Structure::Fir { .. } => "fir",
            Structure::Iir { .. } => "iir",
            Structure::Derivatives { .. } => "derivatives",
        }
    }

    /// A short description, e.g. `iir(poles 1, past 1, preview 1)`.
    pub fn describe(&self) -> String {
        match *self {
            Structure::Fir { past, preview } => format!("fir(past {past}, preview {preview})"),
            Structure::Iir {
                poles,
                past,
                preview,
            } => format!("iir(poles {poles}, past {past}, preview {preview})"),
            Structure::Derivatives { order, preview } => {
                format!("derivatives(order {order}, preview {preview})")
            }
        }
    }

    /// Denominator order (0 for FIR and derivatives).
    pub fn poles(&self) -> usize {
        match *self {
            Structure::Iir { poles, .. } => poles,
            _ => 0,
        }
    }

    /// Preview samples `p`.
    pub fn preview(&self) -> usize {
        match *self {
            Structure::Fir { preview, .. }
            | Structure::Iir { preview, .. }
            | Structure::Derivatives { preview, .. } => preview,
        }
    }

    /// Offsets `lo..=hi` of the samples of `x` that `u(t)` uses.
    fn offsets(&self) -> (i64, i64) {
        match *self {
            Structure::Fir { past, preview } | Structure::Iir { past, preview, .. } => {
                (-(past as i64), preview as i64)
            }
            Structure::Derivatives { order, preview } => {
                (preview as i64 - order as i64, preview as i64)
            }
        }
    }

    /// Numerator parameters (taps, or derivative coefficients).
    fn numerator_params(&self) -> usize {
        match *self {
            Structure::Fir { past, preview } | Structure::Iir { past, preview, .. } => {
                past + preview + 1
            }
            Structure::Derivatives { order, .. } => order + 1,
        }
    }

    /// Number of fitted parameters.
    pub fn parameters(&self) -> usize {
        self.poles() + self.numerator_params()
    }

    /// Checks the orders; the error names the field.
    pub fn check(&self) -> Result<()> {
        let bad =
            |name: &'static str, reason: String| Err(Error::InvalidParameter { name, reason });
        let (past, preview) = match *self {
            Structure::Fir { past, preview } => (past, preview),
            Structure::Iir {
                poles,
                past,
                preview,
            } => {
                if poles == 0 || poles > MAX_ORDER {
                    return bad(
                        "poles",
                        format!("must be 1 to {MAX_ORDER} for an IIR feedforward F, got {poles}"),
                    );
                }
                (past, preview)
            }
            Structure::Derivatives { order, preview } => {
                if !(1..=4).contains(&order) {
                    return bad(
                        "order",
                        format!(
                            "must be 1 (velocity) to 4 (snap) for the derivative basis, got {order}"
                        ),
                    );
                }
                (0, preview)
            }
        };
        if past > MAX_ORDER {
            return bad("past", format!("must be at most {MAX_ORDER}, got {past}"));
        }
        if preview > MAX_ORDER {
            return bad(
                "preview",
                format!("must be at most {MAX_ORDER}, got {preview}"),
            );
        }
        Ok(())
    }

    /// The next lower order of the same family, if any (the fallback when
    /// the data cannot identify this one).
    fn lower(&self) -> Option<Structure> {
        match *self {
            Structure::Iir {
                poles,
                past,
                preview,
            } => {
                if past > 0 {
                    Some(Structure::Iir {
                        poles,
                        past: past - 1,
                        preview,
                    })
                } else if poles > 1 {
                    Some(Structure::Iir {
                        poles: poles - 1,
                        past,
                        preview,
                    })
                } else {
                    Some(Structure::Fir { past, preview })
                }
            }
            Structure::Fir { past, preview } => {
                if past > 0 {
                    Some(Structure::Fir {
                        past: past - 1,
                        preview,
                    })
                } else if preview > 0 {
                    Some(Structure::Fir {
                        past,
                        preview: preview - 1,
                    })
                } else {
                    None
                }
            }
            Structure::Derivatives { order, preview } => {
                (order > 1).then_some(Structure::Derivatives {
                    order: order - 1,
                    preview,
                })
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

    /// The DC gain `Σb / (1 + Σa)`.
    pub fn dc_gain(&self) -> f64 {
        self.b.iter().sum::<f64>() / (1.0 + self.a.iter().sum::<f64>())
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
    /// Plain-language warnings (fallbacks, an active stability bound).
    pub warnings: Vec<String>,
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
        data,
    };
    let mut warnings = Vec::new();
    let mut candidates = Vec::new();
    let chosen = match settings.structure {
        Some(s) => {
            let mut s = s;
            loop {
                let c = problem.assess(s, settings.max_cond)?;
                let skipped = c.skipped.clone();
                candidates.push(c);
                match skipped {
                    None => break s,
                    Some(why) => match s.lower() {
                        Some(l) => {
                            warnings.push(format!(
                                "the feedforward structure {} cannot be identified from this trial ({why}); falling back to {}",
                                s.describe(),
                                l.describe()
                            ));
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
        None => {
            let max_preview = settings
                .max_preview
                .unwrap_or(relative_degree.max(1) + 2)
                .max(relative_degree.max(1));
            // The choice looks at the first SELECT_SAMPLES usable samples at
            // most (the refit of the chosen structure uses every sample), so
            // a trial of any length costs a bounded choice plus one O(N k²) fit.
            let window = Problem {
                end: hi.min(lo.saturating_add(SELECT_SAMPLES)),
                ..problem
            };
            // The candidates are independent fits: in parallel, collected
            // in order (the same choice on any number of threads).
            candidates = {
                use rayon::prelude::*;
                auto_candidates(relative_degree.max(1), max_preview)
                    .par_iter()
                    .map(|s| window.assess(*s, settings.max_cond))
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
            candidates
                .iter()
                .filter(|c| c.score.is_some_and(|s| s <= within))
                .min_by_key(|c| c.structure.parameters())
                .map(|c| c.structure)
                .expect("the best candidate qualifies")
        }
    };
    let feedforward = problem.fit(chosen, problem.first, problem.end)?;
    if feedforward.constrained {
        warnings.push(format!(
            "the least-squares feedforward had a pole outside |z| <= {}: F was fitted under that bound (largest pole |z| = {:.6})",
            settings.rho_max, feedforward.max_pole_radius
        ));
    }
    Ok(FeedforwardFit {
        feedforward,
        candidates,
        warnings,
    })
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

/// `x̃(k)`: `x` held at its end values outside `0..len`.
fn held(x: &[f64], k: i64) -> f64 {
    x[k.clamp(0, x.len() as i64 - 1) as usize]
}

/// Runs `u(t) = −Σ a_i u(t−i) + Σ_j b_j x̃(t + from + j)` for `t = 0..len`,
/// from the steady state for `x(0)`.
fn filter(a: &[f64], b: &[f64], from: i64, x: &[f64], len: usize) -> Vec<f64> {
    let den = 1.0 + a.iter().sum::<f64>();
    let u0 = if den.abs() > 1e-300 {
        x[0] * b.iter().sum::<f64>() / den
    } else {
        0.0
    };
    let mut u = Vec::with_capacity(len);
    for t in 0..len {
        let mut v = 0.0;
        for (j, bj) in b.iter().enumerate() {
            v += bj * held(x, t as i64 + from + j as i64);
        }
        for (i, ai) in a.iter().enumerate() {
            let k = t as i64 - 1 - i as i64;
            v -= ai * if k >= 0 { u[k as usize] } else { u0 };
        }
        u.push(v);
    }
    u
}

/// Taps of `Σ_k c_k ∇^k / Ts^k` ending at offset `preview`, as weights on
/// `x(t + preview − order ..= t + preview)`.
fn derivative_taps(c: &[f64], ts: f64) -> Vec<f64> {
    let order = c.len() - 1;
    let mut taps = vec![0.0; order + 1];
    for (k, ck) in c.iter().enumerate() {
        // ∇^k x(s) = Σ_i (−1)^i C(k, i) x(s − i)
        let mut binom = 1.0;
        for i in 0..=k {
            let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
            taps[order - i] += ck * sign * binom / ts.powi(k as i32);
            binom = binom * (k - i) as f64 / (i + 1) as f64;
        }
    }
    taps
}

/// Poles of `1 + a_1 q⁻¹ + …`: roots of `z^n + a_1 z^{n−1} + …`.
fn poles_of(a: &[f64]) -> Result<Vec<c64>> {
    if a.is_empty() {
        return Ok(Vec::new());
    }
    let n = a.len();
    let comp = Mat::from_fn(n, n, |i, j| {
        if i == 0 {
            -a[j]
        } else if i == j + 1 {
            1.0
        } else {
            0.0
        }
    });
    crate::model::eigenvalues(&comp)
}

/// Step-up (Levinson) recursion: the monic polynomial with reflection
/// coefficients `k` (every root in `|z| <= 1` iff every `|k_i| <= 1`).
fn step_up(k: &[f64]) -> Vec<f64> {
    let mut a: Vec<f64> = Vec::with_capacity(k.len());
    for (i, &ki) in k.iter().enumerate() {
        let prev = a.clone();
        for j in 0..i {
            a[j] = prev[j] + ki * prev[i - 1 - j];
        }
        a.push(ki);
    }
    a
}

/// Step-down recursion: reflection coefficients of `a`, clamped into
/// `[−0.999, 0.999]` where the polynomial has roots outside the unit circle.
fn step_down(a: &[f64]) -> Vec<f64> {
    let n = a.len();
    let mut k = vec![0.0; n];
    let mut cur = a.to_vec();
    for i in (0..n).rev() {
        let ki = cur[i];
        if !(ki.is_finite() && ki.abs() < 0.999) {
            k[i] = ki.clamp(-0.999, 0.999);
            if !k[i].is_finite() {
                k[i] = 0.0;
            }
            return k; // lower coefficients stay 0
        }
        k[i] = ki;
        let d = 1.0 - ki * ki;
        let prev = cur.clone();
        for j in 0..i {
            cur[j] = (prev[j] - ki * prev[i - 1 - j]) / d;
        }
        cur.truncate(i);
    }
    k
}

#[derive(Clone, Copy)]
struct Problem<'a> {
    x: &'a [f64],
    w: &'a [f64],
    ts: f64,
    first: usize,
    end: usize,
    ridge: f64,
    rho: f64,
    data: FitData,
}

/// A least-squares solution on column-scaled regressors.
struct Ls {
    theta: Vec<f64>,
    rss: f64,
}

/// The regression `w ≈ Φ θ` reduced by one Householder QR of
/// `[Φ S⁻¹ | w]` (`S` the column norms) to `k × k`: `‖Φθ − w‖² =
/// ‖R S θ − Qᵀw‖² + ρ²`. Every later solve, constrained or not, is `O(k³)`,
/// so a trial of any length costs one `O(N k²)` factorisation per fit.
struct Reduced {
    r: Mat<f64>,
    qtw: Vec<f64>,
    rho2: f64,
    scale: Vec<f64>,
    cond: f64,
    ridge: f64,
}

impl Reduced {
    fn new(columns: &[Vec<f64>], target: &[f64], ridge: f64) -> Reduced {
        let k = columns.len();
        let m = target.len();
        let scale: Vec<f64> = columns
            .iter()
            .map(|c| c.iter().map(|v| v * v).sum::<f64>().sqrt())
            .collect();
        let degenerate = Reduced {
            r: Mat::zeros(k, k),
            qtw: vec![0.0; k],
            rho2: target.iter().map(|v| v * v).sum(),
            scale: vec![1.0; k],
            cond: f64::INFINITY,
            ridge,
        };
        if k == 0 {
            return Reduced {
                cond: 1.0,
                ..degenerate
            };
        }
        if m <= k || scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return degenerate;
        }
        let z = Mat::from_fn(m, k + 1, |r, c| {
            if c < k {
                columns[c][r] / scale[c]
            } else {
                target[r]
            }
        });
        let qr = z.qr();
        let raug = qr.thin_R();
        let r = Mat::from_fn(k, k, |i, j| if j >= i { raug[(i, j)] } else { 0.0 });
        let qtw = (0..k).map(|i| raug[(i, k)]).collect();
        let rho2 = raug[(k, k)].powi(2);
        let cond = match r.singular_values() {
            Ok(sv) if sv[k - 1] > 0.0 => sv[0] / sv[k - 1],
            _ => f64::INFINITY,
        };
        Reduced {
            r,
            qtw,
            rho2,
            scale,
            cond,
            ridge,
        }
    }

    /// Least squares with the first `fixed.len()` parameters held at
    /// `fixed` (unscaled) and the rest free (ridge on the scaled free ones).
    fn solve(&self, fixed: &[f64]) -> Ls {
        self.holding(fixed.len()).solve(fixed)
    }

    /// The least-squares problem in the free parameters when the first `nf`
    /// are held, factorised once: the variable projection solves it for
    /// thousands of held values, and only its right-hand side changes.
    fn holding(&self, nf: usize) -> Holding<'_> {
        let k = self.scale.len();
        let nb = k - nf;
        let qr = (nb > 0).then(|| {
            let extra = if self.ridge > 0.0 { nb } else { 0 };
            Mat::from_fn(k + extra, nb, |i, j| {
                if i < k {
                    self.r[(i, nf + j)]
                } else if i - k == j {
                    self.ridge.sqrt()
                } else {
                    0.0
                }
            })
            .qr()
        });
        Holding {
            reduced: self,
            nf,
            qr,
        }
    }
}

/// [`Reduced`] with its first `nf` parameters held ([`Reduced::holding`]).
struct Holding<'a> {
    reduced: &'a Reduced,
    nf: usize,
    /// QR of the free columns of `R` (with the ridge rows); `None` when no
    /// parameter is free.
    qr: Option<faer::linalg::solvers::Qr<f64>>,
}

impl Holding<'_> {
    /// The free parameters' least squares for the held values `fixed`.
    fn solve(&self, fixed: &[f64]) -> Ls {
        let red = self.reduced;
        let k = red.scale.len();
        let nf = self.nf;
        assert_eq!(fixed.len(), nf, "one value per held parameter");
        let phi_a: Vec<f64> = fixed.iter().zip(&red.scale).map(|(a, s)| a * s).collect();
        let rhs: Vec<f64> = (0..k)
            .map(|i| red.qtw[i] - (0..nf).map(|j| red.r[(i, j)] * phi_a[j]).sum::<f64>())
            .collect();
        let mut phi = phi_a.clone();
        if let Some(qr) = &self.qr {
            let nb = k - nf;
            let rows = k + if red.ridge > 0.0 { nb } else { 0 };
            let b = Mat::from_fn(rows, 1, |i, _| if i < k { rhs[i] } else { 0.0 });
            let sol = qr.solve_lstsq(&b);
            phi.extend((0..nb).map(|j| sol[(j, 0)]));
        }
        let rss = (0..k)
            .map(|i| {
                let f: f64 = (i..k).map(|j| red.r[(i, j)] * phi[j]).sum();
                (red.qtw[i] - f).powi(2)
            })
            .sum::<f64>()
            + red.rho2;
        Ls {
            theta: phi.iter().zip(&red.scale).map(|(p, s)| p / s).collect(),
            rss,
        }
    }
}

impl Problem<'_> {
    /// Rows `t` in `[first, end)` with every regressor inside the data.
    fn rows(&self, s: Structure, first: usize, end: usize) -> std::ops::Range<usize> {
        let (lo, hi) = s.offsets();
        let n_x = self.x.len() as i64;
        let start = (first as i64).max(s.poles() as i64).max(-lo).max(0);
        let stop = (end as i64).min(n_x - hi).min(self.w.len() as i64);
        if stop <= start {
            return 0..0;
        }
        start as usize..stop as usize
    }

    /// Numerator regressor columns over `rows`.
    fn numerator_columns(&self, s: Structure, rows: &std::ops::Range<usize>) -> Vec<Vec<f64>> {
        let (lo, hi) = s.offsets();
        match s {
            Structure::Derivatives { order, .. } => (0..=order)
                .map(|k| {
                    let mut c = vec![0.0; k + 1];
                    c[k] = 1.0;
                    // ∇^k ending at t + preview: k + 1 taps from t + preview − k.
                    let taps = derivative_taps(&c, self.ts);
                    let from = hi - k as i64;
                    rows.clone()
                        .map(|t| {
                            taps.iter()
                                .enumerate()
                                .map(|(j, v)| v * self.x[(t as i64 + from + j as i64) as usize])
                                .sum()
                        })
                        .collect()
                })
                .collect(),
            _ => (lo..=hi)
                .map(|j| {
                    rows.clone()
                        .map(|t| self.x[(t as i64 + j) as usize])
                        .collect()
                })
                .collect(),
        }
    }

    fn denominator_columns(&self, s: Structure, rows: &std::ops::Range<usize>) -> Vec<Vec<f64>> {
        (1..=s.poles())
            .map(|i| rows.clone().map(|t| -self.w[t - i]).collect())
            .collect()
    }

    /// Fits `s` on rows in `[first, end)`: least squares, then under the
    /// stability bound if the least-squares poles break it.
    fn fit(&self, s: Structure, first: usize, end: usize) -> Result<LearnedFeedforward> {
        let rows = self.rows(s, first, end);
        let num = self.numerator_columns(s, &rows);
        let den = self.denominator_columns(s, &rows);
        let mut all = den;
        all.extend(num);
        let red = Reduced::new(&all, &self.w[rows.clone()], self.ridge);
        drop(all);
        if !red.cond.is_finite() {
            return Err(Error::RankDeficient { cond: red.cond });
        }
        let ls = red.solve(&[]);
        let na = s.poles();
        let mut a = ls.theta[..na].to_vec();
        let mut c = ls.theta[na..].to_vec();
        let mut constrained = false;
        let radius =
            |a: &[f64]| -> Result<f64> { Ok(poles_of(a)?.first().map_or(0.0, |z| z.norm())) };
        if na > 0 && radius(&a)? > self.rho {
            constrained = true;
            let (ac, cc) = constrained_fit(&red, &a, self.rho)?;
            a = ac;
            c = cc[a.len()..].to_vec();
        }
        let (b, derivative_coefficients) = match s {
            Structure::Derivatives { .. } => (derivative_taps(&c, self.ts), c),
            _ => (c, Vec::new()),
        };
        let mut poles = poles_of(&a)?;
        poles.sort_by(|p, q| q.norm().total_cmp(&p.norm()));
        let max_pole_radius = poles.first().map_or(0.0, |z| z.norm());
        if max_pole_radius > self.rho * (1.0 + 1e-9) {
            return Err(Error::Numerical(
                "the constrained feedforward fit left a pole outside its bound",
            ));
        }
        let (from, _) = s.offsets();
        let sim = filter(&a, &b, from, self.x, rows.end);
        let num2: f64 = rows.clone().map(|t| (sim[t] - self.w[t]).powi(2)).sum();
        let den2: f64 = rows.clone().map(|t| self.w[t].powi(2)).sum();
        let fit_relative_residual = if den2 > 0.0 {
            (num2 / den2).sqrt()
        } else {
            num2.sqrt()
        };
        if !fit_relative_residual.is_finite() {
            return Err(Error::Numerical(
                "the fitted feedforward overflows on its own trial",
            ));
        }
        Ok(LearnedFeedforward {
            structure: s,
            data: self.data,
            ts: self.ts,
            a,
            b,
            taps_from: from,
            derivative_coefficients,
            poles,
            max_pole_radius,
            constrained,
            fit_relative_residual,
            conditioning: red.cond,
            rows: rows.len(),
        })
    }

    /// Fits `s` on the first 70 % of the usable rows, runs `F` over the trial
    /// and scores it on the rest.
    fn assess(&self, s: Structure, max_cond: f64) -> Result<Candidate> {
        let rows = self.rows(s, self.first, self.end);
        let skip = |why: String, cond: f64| Candidate {
            structure: s,
            score: None,
            conditioning: cond,
            skipped: Some(why),
        };
        if rows.len() < 4 * s.parameters() + 10 {
            return Ok(skip(
                format!(
                    "{} usable samples for {} parameters",
                    rows.len(),
                    s.parameters()
                ),
                f64::NAN,
            ));
        }
        // The refit on every sample: its conditioning decides
        // identifiability, and it must reproduce the trial as a filter (an
        // IIR fit can match one-step equation errors yet drift).
        let (full, whole) = match self.fit(s, rows.start, rows.end) {
            Ok(f) => (f.conditioning, f.fit_relative_residual),
            Err(Error::RankDeficient { cond }) => (cond, f64::INFINITY),
            Err(e) => return Ok(skip(format!("{e}"), f64::NAN)),
        };
        if full.is_nan() || full > max_cond {
            return Ok(skip(
                format!("condition number {full:.3e} above {max_cond:.1e}"),
                full,
            ));
        }
        let cut = rows.start + (rows.len() * 7) / 10;
        let f = match self.fit(s, rows.start, cut) {
            Ok(f) => f,
            Err(e) => return Ok(skip(format!("{e}"), full)),
        };
        let sim = filter(&f.a, &f.b, f.taps_from, self.x, rows.end);
        let err: f64 = (cut..rows.end).map(|t| (sim[t] - self.w[t]).powi(2)).sum();
        let size: f64 = (cut..rows.end).map(|t| self.w[t].powi(2)).sum();
        let holdout = if size > 0.0 {
            (err / size).sqrt()
        } else {
            err.sqrt()
        };
        let score = holdout.max(whole);
        if !score.is_finite() {
            return Ok(skip("its hold-out simulation overflows".into(), full));
        }
        Ok(Candidate {
            structure: s,
            score: Some(score),
            conditioning: full,
            skipped: None,
        })
    }
}

/// Variable projection over reflection coefficients (module docs): the
/// denominator under the bound `rho`, the numerator by least squares.
/// Returns `(a, theta)` with `theta` every parameter.
fn constrained_fit(red: &Reduced, a_ls: &[f64], rho: f64) -> Result<(Vec<f64>, Vec<f64>)> {
    let na = a_ls.len();
    let to_a = |theta: &[f64]| -> Vec<f64> {
        let k: Vec<f64> = theta.iter().map(|t| t.sin()).collect();
        step_up(&k)
            .iter()
            .enumerate()
            .map(|(i, v)| v * rho.powi(i as i32 + 1))
            .collect()
    };
    let best: RefCell<Option<(f64, Vec<f64>)>> = RefCell::new(None);
    let held = red.holding(na);
    let cost = VarPro {
        reduced: &held,
        to_a: &to_a,
        best: &best,
    };
    let scaled: Vec<f64> = a_ls
        .iter()
        .enumerate()
        .map(|(i, v)| v / rho.powi(i as i32 + 1))
        .collect();
    let starts = [
        step_down(&scaled)
            .iter()
            .map(|k| k.asin())
            .collect::<Vec<_>>(),
        vec![0.0; na],
    ];
    for start in starts {
        let mut simplex = vec![start.clone()];
        for i in 0..na {
            let mut s = start.clone();
            s[i] += 0.2;
            simplex.push(s);
        }
        let Ok(solver) = NelderMead::new(simplex).with_sd_tolerance(1e-14) else {
            continue;
        };
        let _ = Executor::new(&cost, solver)
            .configure(|s| s.max_iters(4000))
            .run();
    }
    let Some((_, theta)) = best.into_inner() else {
        return Err(Error::Numerical(
            "the constrained feedforward search found no finite point",
        ));
    };
    let a = to_a(&theta);
    let ls = red.solve(&a);
    Ok((a, ls.theta))
}

struct VarPro<'a> {
    reduced: &'a Holding<'a>,
    to_a: &'a dyn Fn(&[f64]) -> Vec<f64>,
    best: &'a RefCell<Option<(f64, Vec<f64>)>>,
}

impl CostFunction for &VarPro<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, theta: &Self::Param) -> std::result::Result<f64, argmin::core::Error> {
        if !theta.iter().all(|v| v.is_finite()) {
            return Ok(f64::MAX);
        }
        let a = (self.to_a)(theta);
        let r = self.reduced.solve(&a);
        if !r.rss.is_finite() {
            return Ok(f64::MAX);
        }
        let mut best = self.best.borrow_mut();
        if best.as_ref().is_none_or(|(v, _)| r.rss < *v) {
            *best = Some((r.rss, theta.clone()));
        }
        Ok(r.rss)
    }
}

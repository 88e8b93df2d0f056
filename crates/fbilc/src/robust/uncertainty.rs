//! Model uncertainty `G_d (I + W Lambda)` (4.25)-(4.32) (Fig. 9).

use super::{check_runs, rng, Band};
use crate::error::{check_finite, check_len, check_reference_len, Error, Result};
use crate::experiment::{CheckedExperiment, LearnerOptions};
use crate::ilc::backend::dense_bytes;
use crate::ilc::convergence::CountedLoop;
use crate::ilc::{run_ilc, DenseNoilc, Learner, LiftedSystem, NoilcLearner, NoilcWeights};
use crate::ilc::{TrialPlant, Weight};
use crate::linalg::LowerToeplitz;
use crate::plant::{ClosedLoop, Disturbances, TrialRecord};
use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use rand_distr::{Distribution, Uniform};
use rayon::prelude::*;

/// How `Lambda` is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UncertaintyStructure {
    /// Diagonal: a time-varying memoryless gain error.
    Diagonal,
    /// Causal lower-triangular Toeplitz: a random stable LTI filter.
    Causal,
}

/// A drawn uncertainty factor `Lambda`.
#[derive(Debug, Clone, PartialEq)]
pub enum Lambda {
    /// `diag(l)`.
    Diagonal(Vec<f64>),
    /// Lower-triangular Toeplitz of the impulse response `h_0..h_{N-1}`.
    Toeplitz(LowerToeplitz),
    /// The lifted matrix of a second-order filter ([`CausalFilter`]): the
    /// causal draw, applied by its recursion in O(N).
    Filter(CausalFilter),
}

/// `gain (b0 + b1 z^-1) / (1 - a1 z^-1 - a2 z^-2)` over `n` samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CausalFilter {
    /// `[b0, b1]`.
    pub b: [f64; 2],
    /// `[a1, a2]`.
    pub a: [f64; 2],
    /// The factor that sets the spectral norm.
    pub gain: f64,
    /// Samples.
    pub n: usize,
}

impl CausalFilter {
    /// The filter as a system for [`crate::linalg::inertia`] (direct form II,
    /// state `(w(t-1), w(t-2))`), without `gain`.
    fn system(&self) -> crate::linalg::inertia::LiftedSs {
        let ([b0, b1], [a1, a2]) = (self.b, self.a);
        crate::linalg::inertia::LiftedSs {
            a: vec![a1, a2, 1.0, 0.0],
            b: vec![1.0, 0.0],
            c: vec![b0 * a1 + b1, b0 * a2],
            d: b0,
            n: self.n,
        }
    }

    /// The lower-triangular Toeplitz matrix of its impulse response.
    pub fn toeplitz(&self) -> LowerToeplitz {
        LowerToeplitz::new(
            self.system()
                .markov()
                .iter()
                .map(|h| h * self.gain)
                .collect(),
        )
    }

    /// `y(t) = gain (b0 w(t) + b1 w(t-1))`, `w(t) = x(t) + a1 w(t-1) + a2 w(t-2)`.
    fn apply(&self, x: &[f64]) -> Vec<f64> {
        let ([b0, b1], [a1, a2]) = (self.b, self.a);
        let (mut w1, mut w2) = (0.0, 0.0);
        x.iter()
            .map(|&xt| {
                let w = xt + a1 * w1 + a2 * w2;
                let y = self.gain * (b0 * w + b1 * w1);
                (w2, w1) = (w1, w);
                y
            })
            .collect()
    }
}

impl Lambda {
    /// Size `N`.
    pub fn n(&self) -> usize {
        match self {
            Lambda::Diagonal(l) => l.len(),
            Lambda::Toeplitz(t) => t.n(),
            Lambda::Filter(f) => f.n,
        }
    }

    /// `Lambda u`; errors unless `u` has `N` finite entries.
    pub fn apply(&self, u: &[f64]) -> Result<Vec<f64>> {
        check_len("operand of Lambda", u, self.n())?;
        check_finite("operand of Lambda", u)?;
        Ok(match self {
            Lambda::Diagonal(l) => u.iter().zip(l).map(|(a, b)| a * b).collect(),
            Lambda::Toeplitz(t) => t.apply_unchecked(u),
            Lambda::Filter(f) => f.apply(u),
        })
    }

    /// The dense `N x N` matrix.
    pub fn dense(&self) -> Mat<f64> {
        match self {
            Lambda::Diagonal(l) => {
                Mat::from_fn(l.len(), l.len(), |i, j| if i == j { l[i] } else { 0.0 })
            }
            Lambda::Toeplitz(t) => t.dense(),
            Lambda::Filter(f) => f.toeplitz().dense(),
        }
    }

    /// Spectral norm.
    pub fn norm(&self) -> Result<f64> {
        match self {
            Lambda::Diagonal(l) => Ok(l.iter().fold(0.0, |m, v| m.max(v.abs()))),
            Lambda::Toeplitz(t) => t.spectral_norm(),
            Lambda::Filter(f) => {
                use crate::linalg::inertia::Diag;
                let sq = f
                    .system()
                    .largest(Diag::Scalar(1.0), Diag::Scalar(0.0), 1e-14)?
                    .value()
                    .max(0.0);
                Ok(f.gain.abs() * sq.sqrt())
            }
        }
    }
}

/// Draws `Lambda` of size `n` with spectral norm `norm` (see the module docs).
pub fn draw_lambda(
    structure: UncertaintyStructure,
    n: usize,
    norm: f64,
    seed: u64,
    stream: u64,
) -> Result<Lambda> {
    if !(norm.is_finite() && (0.0..=1.0).contains(&norm)) {
        return Err(Error::InvalidParameter {
            name: "uncertainty norm ||Lambda||",
            reason: format!("must lie in [0, 1] (Section 4.3), got {norm}"),
        });
    }
    let mut r = rng(seed, stream);
    let unit = Uniform::new_inclusive(-1.0, 1.0).expect("valid range");
    let (raw, counted) = match structure {
        UncertaintyStructure::Diagonal => (
            Lambda::Diagonal((0..n).map(|_| unit.sample(&mut r)).collect()),
            None,
        ),
        UncertaintyStructure::Causal => {
            let radius = 0.5 + 0.45 * (unit.sample(&mut r) + 1.0) / 2.0;
            let angle = std::f64::consts::PI * (unit.sample(&mut r) + 1.0) / 2.0;
            let (b0, b1) = (unit.sample(&mut r), unit.sample(&mut r));
            let (a1, a2) = (2.0 * radius * angle.cos(), -radius * radius);
            // (b0 + b1 z^-1) / (1 - a1 z^-1 - a2 z^-2) in direct form II,
            // state (w(t-1), w(t-2)): its lifted matrix is Lambda, so the
            // spectral norm is counted in O(N) (crate::linalg::inertia), not from a
            // dense N x N eigensolve.
            let filter = CausalFilter {
                b: [b0, b1],
                a: [a1, a2],
                gain: 1.0,
                n,
            };
            let norm = if n == 0 {
                0.0
            } else {
                Lambda::Filter(filter).norm()?
            };
            (Lambda::Filter(filter), Some(norm))
        }
    };
    let raw_norm = match counted {
        Some(v) => v,
        None => raw.norm()?,
    };
    if raw_norm == 0.0 || norm == 0.0 {
        return Ok(match raw {
            Lambda::Diagonal(l) => Lambda::Diagonal(vec![0.0; l.len()]),
            Lambda::Toeplitz(t) => Lambda::Toeplitz(LowerToeplitz::new(vec![0.0; t.n()])),
            Lambda::Filter(f) => Lambda::Filter(CausalFilter { gain: 0.0, ..f }),
        });
    }
    let k = norm / raw_norm;
    Ok(match raw {
        Lambda::Diagonal(l) => Lambda::Diagonal(l.iter().map(|v| v * k).collect()),
        Lambda::Toeplitz(t) => Lambda::Toeplitz(LowerToeplitz::new(
            t.first_column().iter().map(|v| v * k).collect(),
        )),
        Lambda::Filter(f) => Lambda::Filter(CausalFilter {
            gain: f.gain * k,
            ..f
        }),
    })
}

/// The study's draws of `Lambda` over `n` samples: run `k` on stream `k`
/// of the study's seed (the same on any number of threads).
pub(super) fn study_draws(study: &UncertaintyStudy, n: usize) -> Result<Vec<Lambda>> {
    (0..study.runs)
        .into_par_iter()
        .map(|run| {
            draw_lambda(
                study.structure,
                n,
                study.lambda_norm,
                study.seed,
                run as u64,
            )
        })
        .collect()
}

/// The actual system `G_d (I + w Lambda)` of (4.25) as a trial plant.
pub struct UncertainPlant {
    loop_: ClosedLoop,
    y_d: Vec<f64>,
    w: f64,
    lambda: Lambda,
}

impl UncertainPlant {
    /// The `loop_` tracking `y_d(0..N)`, with input-multiplicative
    /// uncertainty `w Lambda`; errors unless `Lambda` is `N x N` and `w`,
    /// `y_d` are finite.
    pub fn new(loop_: ClosedLoop, y_d: Vec<f64>, w: f64, lambda: Lambda) -> Result<Self> {
        check_reference_len(&y_d)?;
        check_finite("reference y_d", &y_d)?;
        check_finite("uncertainty weight w", &[w])?;
        let n = y_d.len() - 1;
        if lambda.n() != n {
            return Err(Error::DimensionMismatch {
                what: "Lambda (N x N, N = reference samples - 1)",
                expected: n,
                found: lambda.n(),
            });
        }
        Ok(Self {
            loop_,
            y_d,
            w,
            lambda,
        })
    }
}

impl TrialPlant for UncertainPlant {
    fn n(&self) -> usize {
        self.y_d.len() - 1
    }

    fn run_trial(&mut self, _trial: usize, u_ff: &[f64]) -> Result<TrialRecord> {
        let perturbation = self.lambda.apply(u_ff)?;
        let perturbed: Vec<f64> = u_ff
            .iter()
            .zip(&perturbation)
            .map(|(u, p)| u + self.w * p)
            .collect();
        let mut rec = self
            .loop_
            .simulate(&self.y_d, &perturbed, &Disturbances::none())?;
        for t in 0..rec.len() {
            rec.u_ff[t] = u_ff[t.min(u_ff.len() - 1)];
            rec.u[t] = rec.u_ff[t] + rec.u_fb[t];
        }
        Ok(rec)
    }
}

/// Model-uncertainty study (Fig. 9).
#[derive(Debug, Clone, PartialEq)]
pub struct UncertaintyStudy {
    /// `||Lambda||` (the paper: 0.67).
    pub lambda_norm: f64,
    /// `||W||`, with `W = w I` (the paper: 0.53).
    pub w_norm: f64,
    /// Structure of `Lambda`.
    pub structure: UncertaintyStructure,
    /// Base seed.
    pub seed: u64,
    /// Values `r` of `R = r I` to run (the paper shows several).
    pub r_values: Vec<f64>,
    /// Monte Carlo runs (draws of `Lambda`); run 0's draw is the one the
    /// conditions (4.26) and (4.28) are reported for.
    pub runs: usize,
}

/// The robust-convergence quantities for one `R`.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustConditions {
    /// `||L_u - L_e G_Lambda||_2` (4.26), for run 0's `Lambda`.
    pub c426: f64,
    /// `||(G_d^T Q G_d + S)^{-1} G_d^T Q G_d W||_2` (4.28); `None` when
    /// `G_d^T Q G_d + S` is singular.
    pub c428: Option<f64>,
}

/// Outcome for one `R`.
#[derive(Debug, Clone, PartialEq)]
pub struct UncertaintyRun {
    /// The `r` of `R = r I`.
    pub r: f64,
    /// RMSE per trial, one series per run.
    pub rmse: Vec<Vec<f64>>,
    /// Mean, min and max of `rmse` per trial.
    pub band: Band,
    /// Conditions for run 0's draw; `None` when the dense lifted matrices
    /// are over the memory budget.
    pub conditions: Option<RobustConditions>,
    /// Nominal beta (4.27) for this R, counted ([`crate::linalg::inertia`]) at any
    /// N; `None` only when the weights are dense matrices.
    pub beta: Option<f64>,
    /// A bound of (4.26) over the whole set `||Lambda|| <= lambda_norm`,
    /// not one draw ([`set_bound`]); below 1, monotone convergence of the
    /// feedforward is guaranteed for every plant of the set. `None` unless
    /// Q, R, S are scalars.
    pub set_bound: Option<f64>,
}

/// `beta + w ||Lambda|| a / (a + r + s)`, `a = lambda_max(q G^T G)`: by the
/// triangle inequality `||M^{-1} (R - G^T Q G w Lambda)|| <= ||M^{-1} R|| + w
/// ||Lambda|| ||M^{-1} G^T Q G||` ((4.26) with (4.29)), and for scalar
/// weights `M^{-1} G^T Q G` has the eigenvalues `q mu / (q mu + r + s)`,
/// largest at the largest `mu`. A sufficient condition for every `Lambda`
/// of the set, where (4.26) on a draw speaks for that draw only.
pub fn set_bound(beta: f64, w: f64, lambda_norm: f64, a_max: f64, r: f64, s: f64) -> f64 {
    beta + w * lambda_norm * a_max / (a_max + r + s)
}

/// The `R` of the study whose [`set_bound`] is smallest, if one is below
/// 1: `(r, bound)`. `robust_choice` in `summary.json`.
pub fn robust_choice(runs: &[UncertaintyRun]) -> Option<(f64, f64)> {
    runs.iter()
        .filter_map(|u| u.set_bound.map(|b| (u.r, b)))
        .filter(|(_, b)| *b < 1.0)
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// `||L_u - L_e G_Lambda||_2 = ||M^{-1} (R - G_d^T Q G_d Delta)||_2` with
/// `Delta = w Lambda` ((4.29), first line), and (4.28).
pub fn robust_conditions(
    learner: &DenseNoilc,
    w: f64,
    lambda: &Lambda,
) -> Result<RobustConditions> {
    robust_conditions_counted(learner, w, lambda, None)
}

/// [`robust_conditions`], with (4.28) counted on `sys` (the same `G_d` in
/// state-space form) when `Q` and `S` are scalars: no dense solve or SVD.
pub fn robust_conditions_counted(
    learner: &DenseNoilc,
    w: f64,
    lambda: &Lambda,
    sys: Option<&CountedLoop>,
) -> Result<RobustConditions> {
    let n = learner.n();
    let weights = learner.weights();
    let gtqg = learner.gtqg();
    let gtqg_delta = match lambda {
        Lambda::Diagonal(l) => Mat::from_fn(n, n, |i, j| gtqg[(i, j)] * w * l[j]),
        Lambda::Toeplitz(t) => &gtqg * (t.dense() * faer::Scale(w)),
        Lambda::Filter(f) => {
            // A Lambda = (Lambda^T A)^T for the symmetric A = G^T Q G, and
            // Lambda^T = J Lambda J (a Toeplitz matrix is persymmetric; J
            // reverses): each column of A runs backwards through the
            // filter, O(N^2) in all instead of a dense N^3 product.
            let mut out = Mat::zeros(n, n);
            let mut col = vec![0.0; n];
            for j in 0..n {
                for (i, c) in col.iter_mut().enumerate() {
                    *c = gtqg[(n - 1 - i, j)];
                }
                let y = f.apply(&col);
                for i in 0..n {
                    out[(j, i)] = w * y[n - 1 - i];
                }
            }
            out
        }
    };
    let mut x = weights.r.to_dense(n) - gtqg_delta;
    learner.solve_in_place(x.as_mut())?;
    let c426 = crate::linalg::dense_norm2(x.as_ref())?;
    // For scalar Q = q I and S = s I the matrices of (4.28) commute:
    // ||(A + s I)^{-1} A w|| = w mu / (mu + s) with mu = lambda_max(q G^T G)
    // (mu / (mu + s) increases with mu), counted in O(N) (crate::linalg::inertia).
    if let (Some(q), Some(s), Some(sys)) = (weights.q.as_scalar(), weights.s.as_scalar(), sys) {
        use crate::linalg::inertia::Diag;
        let c428 = if s > 0.0 {
            let mu = sys
                .system()
                .largest(Diag::Scalar(q), Diag::Scalar(0.0), 1e-13)?
                .value();
            Some(w.abs() * mu / (mu + s))
        } else {
            // S = 0: (G^T Q G)^{-1} G^T Q G W = W when G^T Q G is invertible.
            (q > 0.0).then_some(w.abs())
        };
        return Ok(RobustConditions { c426, c428 });
    }
    let a = &gtqg + weights.s.to_dense(n);
    let c428 = match a.llt(Side::Lower) {
        Ok(llt) => {
            let mut y = gtqg.clone() * faer::Scale(w);
            llt.solve_in_place(y.as_mut());
            Some(crate::linalg::dense_norm2(y.as_ref())?)
        }
        Err(_) => None,
    };
    Ok(RobustConditions { c426, c428 })
}

impl UncertaintyStudy {
    /// Checks the settings: `0 <= lambda_norm <= 1` (Section 4.3),
    /// `w_norm` finite and `>= 0`, one or more finite `r >= 0`, and
    /// `1 <= runs <= MAX_RUNS`.
    pub fn check(self) -> Result<Self> {
        if !(self.lambda_norm.is_finite() && (0.0..=1.0).contains(&self.lambda_norm)) {
            return Err(Error::InvalidParameter {
                name: "lambda_norm",
                reason: format!(
                    "must lie in [0, 1] (||Lambda|| <= 1, Section 4.3), got {}",
                    self.lambda_norm
                ),
            });
        }
        if !(self.w_norm.is_finite() && self.w_norm >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "w_norm",
                reason: format!("must be finite and >= 0, got {}", self.w_norm),
            });
        }
        if self.r_values.is_empty() {
            return Err(Error::InvalidParameter {
                name: "r_values",
                reason: "give at least one R".into(),
            });
        }
        for (i, r) in self.r_values.iter().enumerate() {
            crate::ilc::Weight::Scalar(*r)
                .validate("R", 1)
                .map_err(|e| Error::InvalidParameter {
                    name: "r_values",
                    reason: format!("entry {i}: {e}"),
                })?;
        }
        check_runs(self.runs)?;
        Ok(self)
    }
}

/// Runs the uncertain plant for every `R` and every draw of `Lambda`.
///
/// The learner is built from the nominal model with the experiment's backend
/// rules ([`crate::ilc::build_learner`]: well-posedness, memory budget); the uncertain
/// plant is the experiment's *actual* plant with the perturbation (4.25). The
/// conditions (4.26)/(4.28) need the dense lifted matrices and are computed
/// when the dense backend fits the memory budget (else `None`).
pub fn run_uncertainty(
    exp: &CheckedExperiment,
    study: &UncertaintyStudy,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<UncertaintyRun>> {
    let study = &study.clone().check()?;
    let rdeg = exp.nominal_loop().relative_degree(exp.n())?;
    if rdeg != 1 {
        return Err(Error::InvalidParameter {
            name: "uncertainty study",
            reason: format!("(4.25)-(4.32) are stated for relative degree 1; this loop has {rdeg}"),
        });
    }
    let actual = exp.actual_loop();
    let y_d = exp.y_d().to_vec();
    let n = exp.n();
    let nominal = exp.nominal_loop();
    let dense_fits = exp.memory_budget.is_none_or(|b| dense_bytes(n) <= b);
    let lifted = if dense_fits {
        Some(LiftedSystem::from_loop(nominal, &y_d)?)
    } else {
        None
    };
    let lambdas = study_draws(study, n)?;
    let u0 = exp.u0().to_vec();
    let counted = CountedLoop::from_loop(nominal, &y_d)?;
    study
        .r_values
        .par_iter()
        .map(|&r| {
            let weights = NoilcWeights {
                r: Weight::Scalar(r),
                ..exp.weights.clone()
            };
            let learner = exp.learner_with(LearnerOptions {
                weights: Some(&weights),
                constraints: Some(crate::ilc::Constraints::None),
                ..LearnerOptions::default()
            })?;
            let dense = match (&learner, &lifted) {
                (NoilcLearner::Dense(_), _) => None,
                (_, Some(l)) => Some(DenseNoilc::new(l.clone(), weights.clone())?),
                (_, None) => None,
            };
            let dense_ref = match &learner {
                NoilcLearner::Dense(d) => Some(d),
                _ => dense.as_ref(),
            };
            let conditions = dense_ref
                .map(|d| robust_conditions_counted(d, study.w_norm, &lambdas[0], Some(&counted)))
                .transpose()?;
            let beta = counted
                .beta(&weights, crate::linalg::inertia::TOL)
                .ok()
                .map(|b| b.value());
            let set_bound = match (beta, weights.q.as_scalar(), weights.s.as_scalar()) {
                (Some(b), Some(q), Some(sw)) => {
                    use crate::linalg::inertia::Diag;
                    let a_max = counted
                        .system()
                        .largest(Diag::Scalar(q), Diag::Scalar(0.0), 1e-13)?
                        .value();
                    Some(set_bound(b, study.w_norm, study.lambda_norm, a_max, r, sw))
                }
                _ => None,
            };
            let plants = lambdas
                .iter()
                .map(|lambda| {
                    UncertainPlant::new(actual.clone(), y_d.clone(), study.w_norm, lambda.clone())
                })
                .collect::<Result<Vec<_>>>()?;
            let rmse = match (&learner, &lifted) {
                // Every draw learns with the same M: the runs advance in
                // lockstep and each trial's updates are one multi-RHS solve.
                (NoilcLearner::Dense(d), Some(l)) => {
                    let runs = super::run_batched(d, &l.dense(), plants, &u0, exp.trials)?;
                    (0..runs.len()).for_each(|_| progress());
                    runs.into_iter().map(|(rmse, _)| rmse).collect()
                }
                _ => plants
                    .into_par_iter()
                    .map(|mut plant| {
                        let sol = run_ilc(&learner, &mut plant, u0.clone(), exp.trials, &mut ())?;
                        progress();
                        Ok(sol.rmse())
                    })
                    .collect::<Result<Vec<_>>>()?,
            };
            Ok(UncertaintyRun {
                r,
                band: Band::of(&rmse)?,
                rmse,
                conditions,
                beta,
                set_bound,
            })
        })
        .collect()
}

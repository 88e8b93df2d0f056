//! An FIR model identified from pairs of trials.
//!
//! Two trials of the same task differ only by their input and their noise,
//! so the change of output is a convolution of the change of a known
//! signal: `dy = f * x + n_k - n_j`, and every pair of trials carries one
//! equation per sample. [`ImpulseEstimator`] accumulates these equations and
//! estimates the `L` taps of `f` as a correction `delta` of a prior `f0`:
//! `f = f0 + delta`. The guard ([`crate::ilc::guard`]) uses it for the
//! plant: `x = P0 du`, the given plant's response to the measured change of
//! the plant input, and `f0` the unit impulse, so `f` is the input-side
//! correction `P = P0 f` (a delay, a gain error, a drive lag or a resonance
//! is a short `f`, where the closed loop's own response is long).
//!
//! ## The estimator, and why this one
//! A kernel-based (regularised least-squares) estimate with the TC
//! ("tuned/correlated", first-order stable spline) prior
//! `delta ~ N(0, c K)`, `K_ij = lambda^max(i, j)` (Chen, Ohlsson, Ljung,
//! Automatica 2012; Pillonetto et al., Automatica 2014), and white noise of
//! variance `sigma^2` on the equations. The hyperparameters `(lambda, c,
//! sigma^2)` maximise the marginal likelihood of the data. Why: an impulse
//! response is what the lifted learner needs (no order to choose, an
//! unmodelled delay or resonance is just more taps), the prior encodes
//! exactly what is known (stable, smooth decay), the marginal likelihood
//! picks the regularisation from the data without a validation trial, and
//! the posterior gives the uncertainty of every tap. An order-selected ARX
//! fit would need the orders and a delay searched and has no honest
//! uncertainty on noisy closed-loop data.
//!
//! ## Cost
//! Adding a pair costs `O(m L)` (correlations of the pair's signals);
//! estimating costs `O(L^3)` per value of `lambda` on a fixed grid,
//! independent of `m`: linear in the trial length. `K = T D T^T` with `T`
//! the upper-triangular matrix of ones and `D = diag(lambda^i -
//! lambda^(i+1))` is factored in closed form, so no Cholesky of the
//! (numerically singular) kernel is needed; one symmetric eigendecomposition
//! of `D^(1/2) T^T Phi^T Phi T D^(1/2)` per `lambda` gives the likelihood
//! for every `(c, sigma^2)` in `O(L)`.
//!
//! ## What it does not do
//! The feedforward of a trial is computed from the error of the trial
//! before, noise included, so on noisy data a pair's regressor is
//! correlated with the older trial's noise: the estimate is then slightly
//! biased toward the prior (the designed excitation of an `"identified"`
//! start is not). Taps beyond `L` are the prior's.

use crate::error::{check_finite, check_len, Error, Result};
use faer::{Mat, Side};

/// The TC kernel's decay rates tried first, `lambda = 1 - 10^-x`; the best
/// is refined by golden section between its neighbours.
const LAMBDA_EXPONENTS: [f64; 8] = [0.3, 0.8, 1.3, 1.8, 2.3, 2.8, 3.4, 4.0];

/// Golden-section steps refining `lambda`.
const LAMBDA_REFINE: usize = 6;

/// Sufficient statistics of every pair of trials seen: `S = Phi^T Phi`,
/// `b = Phi^T r`, `r^T r`, `dy^T dy` and the number of equations, where
/// `Phi` is the Toeplitz matrix of the pairs' regressor signals (first `L`
/// columns) and `r = dy - f0 * x` the change the prior does not explain.
#[derive(Debug, Clone, PartialEq)]
pub struct PairStats {
    /// `L`, the number of taps estimated.
    pub len: usize,
    /// `Phi^T Phi`, `L x L` row-major.
    pub s: Vec<f64>,
    /// `Phi^T r`.
    pub b: Vec<f64>,
    /// `r^T r`.
    pub rr: f64,
    /// `dy^T dy` (for the fit).
    pub yy: f64,
    /// Equations seen (`m` per pair).
    pub equations: usize,
    /// Pairs seen.
    pub pairs: usize,
}

impl PairStats {
    /// No data yet, for `len` taps.
    pub fn new(len: usize) -> Self {
        Self {
            len,
            s: vec![0.0; len * len],
            b: vec![0.0; len],
            rr: 0.0,
            yy: 0.0,
            equations: 0,
            pairs: 0,
        }
    }
}

/// The identified FIR model, with its uncertainty.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifiedModel {
    /// The `L` taps `f = f0 + delta` (posterior mean).
    pub markov: Vec<f64>,
    /// Posterior standard deviation of each tap.
    pub std: Vec<f64>,
    /// `L`, the taps estimated.
    pub order: usize,
    /// The share of the measured output changes the model explains,
    /// `1 - ||dy - f * x|| / ||dy||` (1: all of it).
    pub fit: f64,
    /// The share the prior alone explains, the same way.
    pub prior_fit: f64,
    /// The estimated noise standard deviation on one equation.
    pub sigma: f64,
    /// The TC kernel's decay rate `lambda` chosen.
    pub lambda: f64,
    /// The kernel's scale `c` chosen.
    pub scale: f64,
    /// Pairs of trials the estimate rests on.
    pub pairs: usize,
}

/// Accumulates trial pairs and estimates the learned path (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ImpulseEstimator {
    prior: Vec<f64>,
    stats: PairStats,
}

impl ImpulseEstimator {
    /// An estimator of the `L = prior.len()` taps around the prior `f0`
    /// (zeros for no prior).
    pub fn new(prior: Vec<f64>) -> Result<Self> {
        check_finite("prior taps", &prior)?;
        if prior.is_empty() {
            return Err(Error::InvalidParameter {
                name: "identified taps L",
                reason: "must be at least 1, got 0".to_string(),
            });
        }
        Ok(Self {
            stats: PairStats::new(prior.len()),
            prior,
        })
    }

    /// An estimator resumed from saved statistics.
    pub fn from_stats(prior: Vec<f64>, stats: PairStats) -> Result<Self> {
        let mut e = Self::new(prior)?;
        if stats.len != e.stats.len
            || stats.s.len() != stats.len * stats.len
            || stats.b.len() != stats.len
        {
            return Err(Error::DimensionMismatch {
                what: "saved identification statistics",
                expected: stats.len * stats.len,
                found: stats.s.len(),
            });
        }
        check_finite("saved identification statistics", &stats.s)?;
        check_finite("saved identification statistics", &stats.b)?;
        e.stats = stats;
        Ok(e)
    }

    /// The statistics accumulated so far (what a saved state keeps).
    pub fn stats(&self) -> &PairStats {
        &self.stats
    }

    /// The prior Markov parameters.
    pub fn prior(&self) -> &[f64] {
        &self.prior
    }

    /// Adds one pair: the regressor signal `da` (for the guard, the given
    /// plant's response to the change of plant input) and the measured
    /// change of output `dy` (the same length `m >= L`). `O(m L)`.
    pub fn add_pair(&mut self, da: &[f64], dy: &[f64]) -> Result<()> {
        let m = da.len();
        let l = self.stats.len;
        check_len("output change", dy, m)?;
        if m < l {
            return Err(Error::DimensionMismatch {
                what: "pair length (at least the taps L)",
                expected: l,
                found: m,
            });
        }
        check_finite("regressor change", da)?;
        check_finite("output change", dy)?;
        let pred = crate::linalg::causal_convolution(&self.prior, da);
        let r: Vec<f64> = dy.iter().zip(&pred).map(|(y, p)| y - p).collect();
        let st = &mut self.stats;
        // S[i][j] (i <= j, d = j - i) = sum_{s=0}^{m-1-j} da[s+d] da[s].
        for d in 0..l {
            let mut c: f64 = da[d..].iter().zip(da).map(|(x, y)| x * y).sum();
            for j in d..l {
                if j > d {
                    // Drop the term s = m - j (it needs t = s + j <= m - 1).
                    let s = m - j;
                    if s + d < m {
                        c -= da[s + d] * da[s];
                    }
                }
                let i = j - d;
                st.s[i * l + j] += c;
                if i != j {
                    st.s[j * l + i] += c;
                }
            }
        }
        for (j, bj) in st.b.iter_mut().enumerate() {
            *bj += r[j..].iter().zip(da).map(|(x, y)| x * y).sum::<f64>();
        }
        st.rr += r.iter().map(|v| v * v).sum::<f64>();
        st.yy += dy.iter().map(|v| v * v).sum::<f64>();
        st.equations += m;
        st.pairs += 1;
        Ok(())
    }

    /// The posterior-mean model and its uncertainty (module docs); `None`
    /// before the first pair or when the pairs carried no change.
    pub fn estimate(&self) -> Result<Option<IdentifiedModel>> {
        let st = &self.stats;
        if st.pairs == 0 || st.s.iter().all(|v| *v == 0.0) {
            return Ok(None);
        }
        let score = |x: f64| -> Result<(f64, Candidate)> {
            let cand = Candidate::new(st, 1.0 - 10f64.powf(-x))?;
            let (nll, tau) = cand.best_ratio(st);
            Ok((nll, Candidate { tau, ..cand }))
        };
        let mut best: Option<(f64, Candidate)> = None;
        let keep = |found: (f64, Candidate), best: &mut Option<(f64, Candidate)>| {
            let nll = found.0;
            if best.as_ref().is_none_or(|b| nll < b.0) {
                *best = Some(found);
            }
            nll
        };
        let grid: Vec<f64> = LAMBDA_EXPONENTS
            .iter()
            .map(|&x| Ok(keep(score(x)?, &mut best)))
            .collect::<Result<_>>()?;
        let i = (0..grid.len())
            .min_by(|&a, &b| grid[a].total_cmp(&grid[b]))
            .unwrap_or(0);
        let last = LAMBDA_EXPONENTS.len() - 1;
        let (mut a, mut b) = (
            LAMBDA_EXPONENTS[i.saturating_sub(1)],
            LAMBDA_EXPONENTS[(i + 1).min(last)],
        );
        // Golden section on the bracket around the best grid point.
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
        let (mut fc, mut fd) = (keep(score(c)?, &mut best), keep(score(d)?, &mut best));
        for _ in 0..LAMBDA_REFINE {
            if fc < fd {
                (b, d, fd) = (d, c, fc);
                c = b - g * (b - a);
                fc = keep(score(c)?, &mut best);
            } else {
                (a, c, fc) = (c, d, fd);
                d = a + g * (b - a);
                fd = keep(score(d)?, &mut best);
            }
        }
        let (_, c) = best.expect("the grid is not empty");
        Ok(Some(c.model(st, &self.prior)))
    }
}

/// One `lambda` of the grid: the factor `F = T D^(1/2)`, the eigenvectors
/// `V` and values `mu` of `F^T S F`, and `beta = V^T F^T b`.
struct Candidate {
    lambda: f64,
    f: Mat<f64>,
    v: Mat<f64>,
    mu: Vec<f64>,
    beta: Vec<f64>,
    /// `c / sigma^2` chosen (set by [`Candidate::best_ratio`]).
    tau: f64,
}

impl Candidate {
    fn new(st: &PairStats, lambda: f64) -> Result<Self> {
        let l = st.len;
        // w_i = lambda^i (i = 1..L), w_{L+1} = 0; D = w_i - w_{i+1}.
        let w: Vec<f64> = (1..=l + 1)
            .map(|i| if i > l { 0.0 } else { lambda.powi(i as i32) })
            .collect();
        let dsqrt: Vec<f64> = (0..l).map(|k| (w[k] - w[k + 1]).max(0.0).sqrt()).collect();
        // F[i][k] = sqrt(d_k) for i <= k.
        let f = Mat::from_fn(l, l, |i, k| if i <= k { dsqrt[k] } else { 0.0 });
        // F^T S F: S F's column k is sqrt(d_k) times the sum of S's first
        // k + 1 columns (a running sum), then the same from the left.
        let mut sf = Mat::<f64>::zeros(l, l);
        for i in 0..l {
            let mut acc = 0.0;
            for k in 0..l {
                acc += st.s[i * l + k];
                sf[(i, k)] = acc * dsqrt[k];
            }
        }
        let mut m = Mat::<f64>::zeros(l, l);
        for k in 0..l {
            let mut acc = 0.0;
            for i in 0..l {
                acc += sf[(i, k)];
                m[(i, k)] = acc * dsqrt[i];
            }
        }
        let evd = m
            .self_adjoint_eigen(Side::Lower)
            .map_err(|_| Error::Numerical("the identification's eigenvalues did not converge"))?;
        let v = evd.U().to_owned();
        let mu: Vec<f64> = (0..l).map(|i| evd.S()[i].max(0.0)).collect();
        let ftb: Vec<f64> = (0..l)
            .map(|k| dsqrt[k] * st.b[..=k].iter().sum::<f64>())
            .collect();
        let beta: Vec<f64> = (0..l)
            .map(|i| (0..l).map(|k| v[(k, i)] * ftb[k]).sum())
            .collect();
        Ok(Self {
            lambda,
            f,
            v,
            mu,
            beta,
            tau: 0.0,
        })
    }

    /// The directions the data determine (the rest carry no information).
    fn kept(&self) -> impl Iterator<Item = usize> + '_ {
        let top = self.mu.iter().copied().fold(0.0, f64::max);
        (0..self.mu.len()).filter(move |&i| self.mu[i] > 1e-13 * top)
    }

    /// `(2 NLL, sigma^2)` at the ratio `tau = c / sigma^2`, `sigma^2` at its
    /// closed-form optimum.
    fn nll(&self, st: &PairStats, tau: f64) -> (f64, f64) {
        let n = st.equations as f64;
        let mut explained = 0.0;
        let mut quad = 0.0;
        let mut logdet = 0.0;
        for i in self.kept() {
            let z = self.beta[i] * self.beta[i] / self.mu[i];
            explained += z;
            quad += z / (1.0 + tau * self.mu[i]);
            logdet += (tau * self.mu[i]).ln_1p();
        }
        let residual = (st.rr - explained).max(0.0);
        let floor = 1e-30 * (st.rr + st.yy) / n + f64::MIN_POSITIVE;
        let sigma2 = ((residual + quad) / n).max(floor);
        (n * sigma2.ln() + logdet, sigma2)
    }

    /// The best `(2 NLL, tau)` over `tau`: a log grid, then golden section.
    fn best_ratio(&self, st: &PairStats) -> (f64, f64) {
        let top = self
            .mu
            .iter()
            .copied()
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        let at = |x: f64| self.nll(st, 10f64.powf(x) / top).0;
        let (lo, hi, step) = (-8.0, 24.0, 0.5);
        let mut xb = lo;
        let mut fb = at(lo);
        let mut x = lo + step;
        while x <= hi {
            let f = at(x);
            if f < fb {
                (xb, fb) = (x, f);
            }
            x += step;
        }
        let (mut a, mut b) = (xb - step, xb + step);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..40 {
            let (c, d) = (b - g * (b - a), a + g * (b - a));
            if at(c) < at(d) {
                b = d;
            } else {
                a = c;
            }
        }
        let xm = 0.5 * (a + b);
        let fm = at(xm);
        if fm < fb {
            (fm, 10f64.powf(xm) / top)
        } else {
            (fb, 10f64.powf(xb) / top)
        }
    }

    fn model(&self, st: &PairStats, prior: &[f64]) -> IdentifiedModel {
        let l = st.len;
        let (_, sigma2) = self.nll(st, self.tau);
        // delta = F V diag(tau / (1 + tau mu)) beta; the posterior
        // covariance sigma^2 F V diag(tau / (1 + tau mu)) V^T F^T.
        let kept: Vec<usize> = self.kept().collect();
        let shrink: Vec<f64> = (0..l)
            .map(|i| self.tau / (1.0 + self.tau * self.mu[i]))
            .collect();
        let fv = &self.f * &self.v;
        let mut delta = vec![0.0; l];
        let mut var = vec![0.0; l];
        for j in 0..l {
            for i in 0..l {
                let x = fv[(j, i)];
                if kept.contains(&i) {
                    delta[j] += x * shrink[i] * self.beta[i];
                }
                var[j] += x * x * shrink[i];
            }
        }
        let mut markov = prior.to_vec();
        for (g, d) in markov.iter_mut().zip(&delta) {
            *g += d;
        }
        // ||r - Phi delta||^2 = rr - 2 delta^T b + delta^T S delta.
        let sd: f64 = (0..l)
            .map(|i| delta[i] * (0..l).map(|j| st.s[i * l + j] * delta[j]).sum::<f64>())
            .sum();
        let db: f64 = delta.iter().zip(&st.b).map(|(d, b)| d * b).sum();
        let resid = (st.rr - 2.0 * db + sd).max(0.0);
        let fit_of = |r: f64| {
            if st.yy > 0.0 {
                1.0 - (r / st.yy).sqrt()
            } else {
                1.0
            }
        };
        IdentifiedModel {
            markov,
            std: var.iter().map(|v| (sigma2 * v).max(0.0).sqrt()).collect(),
            order: l,
            fit: fit_of(resid),
            prior_fit: fit_of(st.rr),
            sigma: sigma2.sqrt(),
            lambda: self.lambda,
            scale: self.tau * sigma2,
            pairs: st.pairs,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::rand_core::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn fir(n: usize) -> Vec<f64> {
        // A lightly damped mode behind a 3-sample delay.
        (0..n)
            .map(|i| {
                if i < 3 {
                    0.0
                } else {
                    let t = (i - 3) as f64;
                    0.2 * 0.8f64.powf(t) * (0.6 * t).cos()
                }
            })
            .collect()
    }

    fn excitation(m: usize, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let nd = Normal::new(0.0, 1.0).unwrap();
        (0..m).map(|_| nd.sample(&mut rng)).collect()
    }

    #[test]
    fn noise_free_pairs_give_the_impulse_response() {
        let m = 300;
        let truth = fir(m);
        let mut est = ImpulseEstimator::new(vec![0.0; 80]).unwrap();
        let da = excitation(m, 1);
        let dy = crate::linalg::LowerToeplitz::new(truth.clone()).apply_unchecked(&da);
        est.add_pair(&da, &dy).unwrap();
        let id = est.estimate().unwrap().unwrap();
        for (g, t) in id.markov.iter().zip(&truth).take(80) {
            assert!((g - t).abs() < 1e-8, "{g} vs {t}");
        }
        assert!(id.fit > 1.0 - 1e-6, "{}", id.fit);
    }

    #[test]
    fn a_prior_is_corrected_not_replaced() {
        // The prior has half the gain and no delay; one pair fixes it.
        let m = 200;
        let truth = fir(m);
        let prior: Vec<f64> = (0..120).map(|i| 0.5 * truth[i + 3]).collect();
        let mut est = ImpulseEstimator::new(prior).unwrap();
        let da = excitation(m, 2);
        let dy = crate::linalg::LowerToeplitz::new(truth.clone()).apply_unchecked(&da);
        est.add_pair(&da, &dy).unwrap();
        let id = est.estimate().unwrap().unwrap();
        // The tail taps (below 1e-7) keep a regularisation bias of 1e-8.
        for (g, t) in id.markov.iter().zip(&truth).take(120) {
            assert!((g - t).abs() < 2e-8, "{g} vs {t}");
        }
        assert!(
            id.prior_fit < 0.5 && id.fit > 1.0 - 1e-6,
            "{} {}",
            id.prior_fit,
            id.fit
        );
    }

    /// Seeded Monte Carlo: on noisy pairs, the 95 % posterior intervals
    /// cover the true taps about 95 % of the time.
    #[test]
    fn the_uncertainty_covers_the_truth() {
        let m = 250;
        let l = 40;
        let truth = fir(m);
        let nd = Normal::new(0.0, 0.02).unwrap();
        let (mut inside, mut total) = (0usize, 0usize);
        for run in 0..40 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(100 + run);
            let mut est = ImpulseEstimator::new(vec![0.0; l]).unwrap();
            for pair in 0..2 {
                let da = excitation(m, 1000 * run + pair);
                let mut dy = crate::linalg::LowerToeplitz::new(truth.clone()).apply_unchecked(&da);
                for v in &mut dy {
                    *v += nd.sample(&mut rng);
                }
                est.add_pair(&da, &dy).unwrap();
            }
            let id = est.estimate().unwrap().unwrap();
            assert!((id.sigma / 0.02 - 1.0).abs() < 0.15, "sigma {}", id.sigma);
            for ((g, t), sd) in id.markov.iter().zip(&truth).zip(&id.std) {
                total += 1;
                if (g - t).abs() <= 1.96 * sd {
                    inside += 1;
                }
            }
        }
        let share = inside as f64 / total as f64;
        assert!((0.9..=0.99).contains(&share), "coverage {share}");
    }

    #[test]
    fn resumed_statistics_give_the_same_estimate() {
        let m = 120;
        let truth = fir(m);
        let mut a = ImpulseEstimator::new(vec![0.0; 30]).unwrap();
        let da = excitation(m, 7);
        let dy = crate::linalg::LowerToeplitz::new(truth).apply_unchecked(&da);
        a.add_pair(&da, &dy).unwrap();
        let b = ImpulseEstimator::from_stats(vec![0.0; 30], a.stats().clone()).unwrap();
        assert_eq!(a.estimate().unwrap(), b.estimate().unwrap());
    }
}

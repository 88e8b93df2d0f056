//! The backend choice: [`build_learner`] picks the dense or the linear-time
//! NOILC backend by [`Backend`] after checking that the problem is well
//! posed and fits a memory budget, and [`NoilcLearner`] holds either (or
//! either inside the constrained learner).
//!
//! Both backends are built the same way, from a closed loop, a reference and
//! the weights: [`DenseNoilc::from_loop`] and [`RiccatiNoilc::from_loop`].

use super::constrained::{ConstrainedNoilc, Constraints};
use super::dense::DenseNoilc;
use super::learner::{Learner, UpdateReport};
use super::riccati::RiccatiNoilc;
use super::weights::NoilcWeights;
use crate::error::{check_finite, check_reference_len, check_samples, Error, Result};
use crate::plant::ClosedLoop;

/// Which NOILC implementation learns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// Dense lifted matrices, Cholesky of `M` ([`DenseNoilc`]); any weights.
    Dense,
    /// Linear-time Riccati recursion ([`RiccatiNoilc`]); diagonal weights.
    Riccati,
    /// Riccati when every weight is scalar or diagonal, dense otherwise.
    #[default]
    Auto,
}

impl Backend {
    /// `dense`, `riccati` or `auto`.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Dense => "dense",
            Backend::Riccati => "riccati",
            Backend::Auto => "auto",
        }
    }
}

/// A NOILC learner of either backend.
#[derive(Debug)]
pub enum NoilcLearner {
    /// The dense backend.
    Dense(DenseNoilc),
    /// The linear-time backend.
    Riccati(RiccatiNoilc),
    /// Either backend inside a learner that keeps the actuator's limits
    /// ([`crate::ilc::constrained`]).
    Constrained(ConstrainedNoilc),
}

impl NoilcLearner {
    /// The unconstrained learner: this one, or the one inside a constrained one.
    pub fn unconstrained(&self) -> &NoilcLearner {
        match self {
            NoilcLearner::Constrained(c) => c.inner().unconstrained(),
            other => other,
        }
    }

    /// `dense` or `riccati`: the backend of the unconstrained update.
    pub fn backend_name(&self) -> &'static str {
        match self.unconstrained() {
            NoilcLearner::Dense(_) => "dense",
            _ => "riccati",
        }
    }

    /// Whether the updates keep the actuator's limits.
    pub fn constraints(&self) -> Constraints {
        match self {
            NoilcLearner::Constrained(_) => Constraints::Exact,
            _ => Constraints::None,
        }
    }

    /// This learner, made to keep the limits of `nominal`'s plant when
    /// `constraints` is [`Constraints::Exact`] ([`ConstrainedNoilc::new`]),
    /// after checking that its QP fits `memory_budget` bytes
    /// ([`crate::ilc::constrained::qp_bytes`]; `None`: no limit).
    pub fn with_constraints(
        self,
        constraints: Constraints,
        nominal: &ClosedLoop,
        y_d: &[f64],
        memory_budget: Option<u64>,
    ) -> Result<NoilcLearner> {
        Ok(match constraints {
            Constraints::None => self,
            Constraints::Exact => {
                let n = self.n();
                let bytes = crate::ilc::constrained::qp_bytes(n, nominal.augmented().b_ff.len());
                within_budget(bytes, memory_budget, || {
                    format!("the constrained update's QP for N = {n} lifted samples")
                })?;
                NoilcLearner::Constrained(ConstrainedNoilc::new(nominal, y_d, self)?)
            }
        })
    }
}

impl Learner for NoilcLearner {
    fn n(&self) -> usize {
        match self {
            NoilcLearner::Dense(l) => l.n(),
            NoilcLearner::Riccati(l) => l.n(),
            NoilcLearner::Constrained(l) => l.n(),
        }
    }

    fn update(&self, u_ff: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        match self {
            NoilcLearner::Dense(l) => l.update(u_ff, e),
            NoilcLearner::Riccati(l) => l.update(u_ff, e),
            NoilcLearner::Constrained(l) => l.update(u_ff, e),
        }
    }

    fn update_reported(&self, u_ff: &[f64], e: &[f64]) -> Result<(Vec<f64>, UpdateReport)> {
        match self {
            NoilcLearner::Constrained(l) => l.update_reported(u_ff, e),
            other => Ok((other.update(u_ff, e)?, UpdateReport::default())),
        }
    }

    fn full_feedforward(&self, learned: &[f64]) -> Result<Vec<f64>> {
        match self {
            NoilcLearner::Dense(l) => l.full_feedforward(learned),
            NoilcLearner::Riccati(l) => l.full_feedforward(learned),
            NoilcLearner::Constrained(l) => l.full_feedforward(learned),
        }
    }

    fn weights(&self) -> &NoilcWeights {
        match self {
            NoilcLearner::Dense(l) => l.weights(),
            NoilcLearner::Riccati(l) => l.weights(),
            NoilcLearner::Constrained(l) => l.weights(),
        }
    }

    fn relative_degree(&self) -> usize {
        match self {
            NoilcLearner::Dense(l) => l.relative_degree(),
            NoilcLearner::Riccati(l) => l.relative_degree(),
            NoilcLearner::Constrained(l) => l.relative_degree(),
        }
    }
}

/// Whether [`build_learner`] builds the Riccati backend for `backend` and
/// these weights over `n` samples (`Auto`: when every weight is diagonal).
pub fn uses_riccati(backend: Backend, weights: &NoilcWeights, n: usize) -> bool {
    match backend {
        Backend::Riccati => true,
        Backend::Dense => false,
        Backend::Auto => [&weights.q, &weights.r, &weights.s]
            .iter()
            .all(|w| w.diagonal(n).is_some()),
    }
}

/// Checks that the learner of `backend` for `n` samples and the run's
/// trial records fit `memory_budget` (`None`: no limit); returns whether it
/// is the Riccati backend. The dense backend's error names the Riccati one
/// as the way out ([`Error::DenseTooLarge`]).
pub fn check_learner_budget(
    backend: Backend,
    weights: &NoilcWeights,
    n: usize,
    n_states: usize,
    memory_budget: Option<u64>,
) -> Result<bool> {
    if uses_riccati(backend, weights, n) {
        let bytes = riccati_bytes(n, n_states).saturating_add(run_bytes(n));
        within_budget(bytes, memory_budget, || {
            format!("the Riccati backend for N = {n} lifted samples")
        })?;
        return Ok(true);
    }
    let bytes = dense_bytes(n).saturating_add(run_bytes(n));
    match memory_budget {
        Some(budget) if bytes > budget => Err(Error::DenseTooLarge { n, bytes, budget }),
        _ => Ok(false),
    }
}

/// Bytes the learner [`build_learner`] and
/// [`NoilcLearner::with_constraints`] would build holds, for a loop of
/// `n_states` states over `n` samples (saturating): the run's records are
/// [`run_bytes`]'s.
pub fn learner_bytes(
    backend: Backend,
    weights: &NoilcWeights,
    n: usize,
    n_states: usize,
    constraints: Constraints,
) -> u64 {
    let base = if uses_riccati(backend, weights, n) {
        riccati_bytes(n, n_states)
    } else {
        dense_bytes(n)
    };
    match constraints {
        Constraints::None => base,
        Constraints::Exact => base.saturating_add(crate::ilc::constrained::qp_bytes(n, n_states)),
    }
}

/// Bytes the dense backend needs for `N` lifted samples: `G_d`, `M` and its
/// Cholesky factor, and one product temporary, `4 N^2` doubles (saturating).
pub fn dense_bytes(n: usize) -> u64 {
    (n as u64).saturating_mul(n as u64).saturating_mul(32)
}

/// [`Error::MemoryBudget`] naming `what` when `bytes` exceed the budget
/// (`None`: no budget).
fn within_budget(bytes: u64, budget: Option<u64>, what: impl FnOnce() -> String) -> Result<()> {
    match budget {
        Some(budget) if bytes > budget => Err(Error::MemoryBudget {
            what: what(),
            bytes,
            budget,
        }),
        _ => Ok(()),
    }
}

/// Bytes the Riccati backend holds for `N` samples and a loop of `n_states`
/// states: `K_t`, `P_{t+1} B`, `g_t` and the weights' diagonals (saturating).
pub fn riccati_bytes(n: usize, n_states: usize) -> u64 {
    (n as u64)
        .saturating_mul(2 * n_states as u64 + 4)
        .saturating_mul(8)
}

/// Bytes a learning run holds besides the learner: the trial records the
/// runner keeps (first, last and the current one, each [`RECORD_SIGNALS`]
/// signals of `N + 1` samples), the feedforwards and the reference
/// (saturating).
pub fn run_bytes(n: usize) -> u64 {
    (n as u64 + 1)
        .saturating_mul(3 * RECORD_SIGNALS + 4)
        .saturating_mul(8)
}

/// The signals of a [`crate::plant::TrialRecord`]: `y_d`, `y`,
/// `y_measured`, `e`, `u_ff`, `u_fb`, `u` and `u_applied`.
pub const RECORD_SIGNALS: u64 = 8;

/// Markov parameters whose first is below this fraction of the largest make
/// the lifted problem ill-posed.
pub const ILL_POSED_RATIO: f64 = 1e-10;

/// The relative degree `r` of the loop over a trial of `n` samples
/// ([`crate::plant::ClosedLoop::relative_degree`]), after refusing a loop whose leading
/// Markov parameter `g_r` is tiny against the later ones (over the first
/// `min(N - r + 1, 400)`): numerically zero for another reason than a delay.
pub fn check_well_posed(nominal: &ClosedLoop, n: usize) -> Result<usize> {
    let r = nominal.relative_degree(n.max(1))?;
    let m = (n + 1).saturating_sub(r).clamp(1, 400);
    let g = nominal.augmented().shifted(r).markov_uff(m);
    check_finite("Markov parameters of G_d", &g)?;
    let g1 = g[0];
    let g_max = g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if g1.abs() < ILL_POSED_RATIO * g_max {
        let sv = crate::linalg::LowerToeplitz::new(g)
            .dense()
            .singular_values()
            .map_err(|_| Error::Numerical("SVD of G_d did not converge"))?;
        let cond = if sv[m - 1] > 0.0 {
            sv[0] / sv[m - 1]
        } else {
            f64::INFINITY
        };
        return Err(Error::IllPosed { g1, g_max, m, cond });
    }
    Ok(r)
}

/// The weights of the lifted window of a loop with relative degree `r`
/// over `n` samples: `Q` (on `e(1..N)`) from sample `r`, `R` and `S` (on
/// `u_ff(0..N-1)`) from 0, `N - r + 1` samples each.
pub fn window_weights(weights: &NoilcWeights, n: usize, r: usize) -> Result<NoilcWeights> {
    if r == 1 {
        return Ok(weights.clone());
    }
    let m = n + 1 - r;
    Ok(NoilcWeights {
        q: weights.q.window(r - 1, m)?,
        r: weights.r.window(0, m)?,
        s: weights.s.window(0, m)?,
    })
}

/// Builds the learner of `backend` for the loop and reference.
///
/// Checks, in this order: the reference (at least two finite samples),
/// `N <= MAX_SAMPLES`, well-posedness ([`check_well_posed`]), and that the
/// chosen backend and the run's trial records fit `memory_budget` bytes
/// (`None`: no limit).
pub fn build_learner(
    backend: Backend,
    nominal: &ClosedLoop,
    y_d: &[f64],
    weights: &NoilcWeights,
    memory_budget: Option<u64>,
) -> Result<NoilcLearner> {
    check_reference_len(y_d)?;
    check_finite("reference y_d", y_d)?;
    let n = y_d.len() - 1;
    check_samples(n)?;
    weights.validate(n)?;
    let r = check_well_posed(nominal, n)?;
    let weights = &window_weights(weights, n, r)?;
    if check_learner_budget(
        backend,
        weights,
        n,
        nominal.augmented().b_ff.len(),
        memory_budget,
    )? {
        return Ok(NoilcLearner::Riccati(RiccatiNoilc::from_loop(
            nominal,
            y_d,
            weights.clone(),
        )?));
    }
    Ok(NoilcLearner::Dense(DenseNoilc::from_loop(
        nominal,
        y_d,
        weights.clone(),
    )?))
}

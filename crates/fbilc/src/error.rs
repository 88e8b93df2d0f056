//! The library's error type.
//!
//! Everything that data can cause is an [`Error`]; `assert!` guards only
//! internal invariants. Each message says what was wrong and, where it can,
//! how to fix the input.

/// Result alias used throughout the crate.
pub type Result<T> = std::result::Result<T, Error>;

/// Errors returned by fbilc.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A vector or matrix has the wrong size.
    #[error("{what}: expected {expected} entries, found {found}")]
    DimensionMismatch {
        /// Which input.
        what: &'static str,
        /// The size that was needed.
        expected: usize,
        /// The size that was given.
        found: usize,
    },
    /// A NaN or infinite value in an input.
    #[error("{what}: entry {index} is {value}, values must be finite")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Position of the first offending entry.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A finite value so large that its square overflows (see [`MAX_MAGNITUDE`]).
    #[error(
        "{what}: entry {index} is {value:e}, beyond the magnitude bound {bound:e} that fbilc \
         accepts (its square would overflow); check the units and scaling of the input"
    )]
    TooLarge {
        /// Which input.
        what: &'static str,
        /// Position of the first offending entry.
        index: usize,
        /// The offending value.
        value: f64,
        /// The bound, [`MAX_MAGNITUDE`].
        bound: f64,
    },
    /// A setting inside a larger structure is invalid: `field` is its path
    /// there, in the library's field names (`fit.compare[1]`, `tasks[0]`,
    /// `actuator`), so that a face can name its own key for it.
    #[error("{field}: {source}")]
    Setting {
        /// The field's path, e.g. `fit.compare[1]`.
        field: String,
        /// What is wrong with it.
        source: Box<Error>,
    },
    /// A parameter outside its valid range.
    #[error("invalid {name}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// What is wrong and what is allowed.
        reason: String,
    },
    /// Two discrete systems with different sample times were combined.
    #[error("sample times differ: {left} s and {right} s; discretise both at the same Ts")]
    SampleTimeMismatch {
        /// Sample time of the first system.
        left: f64,
        /// Sample time of the second system.
        right: f64,
    },
    /// The plant has a direct feedthrough term, so the PID loop would be algebraic.
    #[error(
        "the plant has direct feedthrough D = {d}; the feedback loop and the lifted model \
         (2.7)-(2.12) need a strictly proper plant (D = 0)"
    )]
    NotStrictlyProper {
        /// The plant's D.
        d: f64,
    },
    /// The closed loop is not asymptotically stable.
    #[error(
        "the closed loop with this feedback controller is unstable: largest pole |z| = {radius:.6}; \
         learning needs a stable loop (all |z| < 1, (4.5))"
    )]
    UnstableLoop {
        /// Largest closed-loop pole modulus.
        radius: f64,
    },
    /// A weighting matrix is not symmetric positive (semi)definite.
    #[error("weight {name} is not {requirement}: {detail}")]
    InvalidWeight {
        /// `Q`, `R` or `S`.
        name: &'static str,
        /// "positive semidefinite", "symmetric", ...
        requirement: &'static str,
        /// Measured evidence, e.g. the smallest eigenvalue.
        detail: String,
    },
    /// `G_d^T Q G_d + R + S` could not be factored.
    #[error(
        "G_d^T Q G_d + R + S is not positive definite, so the NOILC update (3.5) is not \
         unique; make R + S positive definite"
    )]
    NotPositiveDefinite,
    /// The lifted problem is ill-posed because the loop has no response at lag one.
    #[error(
        "the first Markov parameter g_1 = {g1:e} of G_c is zero: the lifted model (2.12) is \
         singular and ILC cannot act on the error at the next sample"
    )]
    ZeroFirstMarkov {
        /// The first Markov parameter.
        g1: f64,
    },
    /// The output does not respond to the feedforward within the trial.
    #[error(
        "the loop's output does not respond to the feedforward within the trial's {samples} \
         samples (every Markov parameter g_1..g_{samples} is zero): the delay or relative degree \
         is at least the trial length, so ILC has nothing to learn from"
    )]
    NoResponse {
        /// Samples examined.
        samples: usize,
    },
    /// The first Markov parameter is tiny compared with the later ones.
    #[error(
        "the first Markov parameter g_1 = {g1:e} is tiny against max |g_i| = {g_max:e}: the \
         lifted model is ill-posed (cond of its leading {m} x {m} block = {cond:e}); check the \
         model's input and output scaling"
    )]
    IllPosed {
        /// `g_1`.
        g1: f64,
        /// The largest Markov parameter seen.
        g_max: f64,
        /// Size of the block whose condition number is reported.
        m: usize,
        /// Its condition number.
        cond: f64,
    },
    /// A learning run diverged or produced non-finite values.
    #[error(
        "learning diverged at trial {trial}: {detail}; check the model, the weights \
         (beta >= 1 means no guaranteed convergence) and the initial loop"
    )]
    Diverged {
        /// Trial index (0 = the initial trial).
        trial: usize,
        /// What was observed.
        detail: String,
    },
    /// The least-squares problem of Algorithm 2 is rank deficient.
    #[error(
        "the information matrix phi of (3.15) is rank deficient (condition number {cond:e}): \
         the logged error does not excite all three PID terms"
    )]
    RankDeficient {
        /// Condition number of phi (infinite when a singular value is zero).
        cond: f64,
    },
    /// The dense backend would not fit the memory budget.
    #[error(
        "the dense NOILC backend needs about {bytes} bytes for N = {n} lifted samples, over the \
         budget of {budget} bytes; use the Riccati backend (linear time and memory, diagonal \
         weights) or raise the budget"
    )]
    DenseTooLarge {
        /// Lifted samples.
        n: usize,
        /// Bytes needed.
        bytes: u64,
        /// The budget.
        budget: u64,
    },
    /// A run would need more memory than its budget allows (any backend).
    #[error(
        "{what} needs about {bytes} bytes, over the memory budget of {budget} bytes; shorten \
         the trial, run fewer trials or raise the budget"
    )]
    MemoryBudget {
        /// What was estimated, e.g. "N = 1000000000 lifted samples and 21 trials".
        what: String,
        /// Bytes needed (saturating).
        bytes: u64,
        /// The budget.
        budget: u64,
    },
    /// A count (trials, Monte Carlo runs, samples) beyond its documented cap.
    #[error("{name} = {value} is over the limit of {max}: {why}")]
    OverLimit {
        /// The count.
        name: &'static str,
        /// Its value.
        value: u64,
        /// The largest accepted.
        max: u64,
        /// Why the cap exists.
        why: &'static str,
    },
    /// No controller meeting the constraints was found.
    #[error(
        "no PID meeting the constraints ({constraints}) was found: the smallest closed-loop \
         spectral radius reached was {best_radius:.6}; relax rho_max or the margins"
    )]
    NoFeasibleController {
        /// The constraints, in words.
        constraints: String,
        /// The best radius the search reached.
        best_radius: f64,
    },
    /// The eigenvalue count's bracket search stopped before its tolerance.
    #[error(
        "{what}: the bracket search by eigenvalue counting did not reach its tolerance in \
         {iterations} counts (midpoint {value:e}, bracket width {bound:e})"
    )]
    NotConverged {
        /// What was computed.
        what: &'static str,
        /// Counts (backward sweeps) spent.
        iterations: usize,
        /// The midpoint of the last bracket.
        value: f64,
        /// The width of the last bracket.
        bound: f64,
    },
    /// A decomposition failed to converge.
    #[error("numerical failure: {0}")]
    Numerical(&'static str),
    /// The QP solver of a constrained update did not solve it.
    #[error(
        "the constrained NOILC update failed: {solver} stopped with status {status} after \
         {iterations} iterations (primal residual {primal_residual:e}, dual residual \
         {dual_residual:e}); no unconstrained update was substituted"
    )]
    Solver {
        /// The solver.
        solver: &'static str,
        /// Its final status.
        status: String,
        /// Iterations taken.
        iterations: u32,
        /// Its final primal residual.
        primal_residual: f64,
        /// Its final dual residual.
        dual_residual: f64,
    },
}

impl Error {
    /// This error as one about the setting `field` of a larger structure:
    /// paths nest outward (`fit` around `compare[1]` gives `fit.compare[1]`).
    pub fn in_field(self, field: impl Into<String>) -> Error {
        let field = field.into();
        match self {
            Error::Setting {
                field: inner,
                source,
            } => {
                let sep = if inner.starts_with('[') { "" } else { "." };
                Error::Setting {
                    field: format!("{field}{sep}{inner}"),
                    source,
                }
            }
            other => Error::Setting {
                field,
                source: Box::new(other),
            },
        }
    }

    /// The error itself, without the field paths around it.
    pub fn innermost(&self) -> &Error {
        match self {
            Error::Setting { source, .. } => source.innermost(),
            other => other,
        }
    }
}

/// The largest magnitude accepted in any signal, model entry or weight.
///
/// Squares of values up to `1e150` stay far from `f64::MAX` (about
/// `1.8e308`), so sums of squares over long trials, costs (3.1) and the
/// products that form `G_d^T Q G_d` cannot overflow to infinity and write
/// non-finite numbers into a result or a saved state.
pub const MAX_MAGNITUDE: f64 = 1e150;

/// Returns an error naming `what` if any entry of `values` is NaN, infinite,
/// or larger in magnitude than [`MAX_MAGNITUDE`].
pub fn check_finite(what: &'static str, values: &[f64]) -> Result<()> {
    for (index, &value) in values.iter().enumerate() {
        if !value.is_finite() {
            return Err(Error::NonFinite { what, index, value });
        }
        if value.abs() > MAX_MAGNITUDE {
            return Err(Error::TooLarge {
                what,
                index,
                value,
                bound: MAX_MAGNITUDE,
            });
        }
    }
    Ok(())
}

/// Errors unless `value <= max`: a count (samples, trials, runs) beyond a
/// documented cap; `why` says why the cap exists.
pub fn check_count(name: &'static str, value: usize, max: usize, why: &'static str) -> Result<()> {
    if value > max {
        return Err(Error::OverLimit {
            name,
            value: value as u64,
            max: max as u64,
            why,
        });
    }
    Ok(())
}

/// Returns an error naming `what` unless `values.len() == expected`.
pub fn check_len(what: &'static str, values: &[f64], expected: usize) -> Result<()> {
    if values.len() == expected {
        Ok(())
    } else {
        Err(Error::DimensionMismatch {
            what,
            expected,
            found: values.len(),
        })
    }
}

/// A trial's feedforward `u_ff(0..N-1)`, given as its `N` values or as the
/// `N + 1` a [`crate::plant::TrialRecord`] holds (whose `u_ff(N)` acts only
/// after the trial's last output): the `N` values that act on the trial.
/// Anything else is refused, naming both lengths.
pub fn feedforward_window<'a>(what: &'static str, u_ff: &'a [f64], n: usize) -> Result<&'a [f64]> {
    if u_ff.len() == n || u_ff.len() == n + 1 {
        Ok(&u_ff[..n])
    } else {
        Err(Error::DimensionMismatch {
            what,
            expected: n,
            found: u_ff.len(),
        })
    }
}

/// The most lifted samples fbilc accepts (a trial of 10^8 samples is over a
/// day at 1 kHz; longer trials need a streaming formulation fbilc does not
/// offer).
pub const MAX_SAMPLES: usize = 100_000_000;

/// The most learning trials a run accepts.
pub const MAX_TRIALS: usize = 1_000_000;

/// Errors unless `N <= MAX_SAMPLES`.
pub fn check_samples(n: usize) -> Result<()> {
    check_count(
        "lifted samples N",
        n,
        MAX_SAMPLES,
        "the signals of one trial alone would need gigabytes",
    )
}

/// Errors unless `trials <= MAX_TRIALS`.
pub fn check_trials(trials: usize) -> Result<()> {
    check_count(
        "trials",
        trials,
        MAX_TRIALS,
        "each trial is a whole simulated run of the loop",
    )
}

/// The shortest and the longest sample times accepted, seconds.
pub const TS_RANGE: (f64, f64) = (1e-9, 1e9);

/// Errors unless `ts` is a positive, finite sample time within
/// [`TS_RANGE`] (outside it the PID's `e / Ts` and `Ts e` terms leave the
/// range where fbilc's magnitude bound keeps sums of squares finite).
pub(crate) fn check_ts(ts: f64) -> Result<()> {
    if !(ts.is_finite() && ts > 0.0) {
        return Err(Error::InvalidParameter {
            name: "sample time Ts",
            reason: format!("must be positive and finite, got {ts}"),
        });
    }
    if !(TS_RANGE.0..=TS_RANGE.1).contains(&ts) {
        return Err(Error::InvalidParameter {
            name: "sample time Ts",
            reason: format!("must lie in [1e-9, 1e9] s, got {ts:e}"),
        });
    }
    Ok(())
}

/// Errors unless a reference has the `N + 1 >= 2` samples of a trial.
pub(crate) fn check_reference_len(y_d: &[f64]) -> Result<()> {
    if y_d.len() >= 2 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name: "reference",
            reason: format!(
                "needs at least 2 samples (t = 0..N, N >= 1), got {}",
                y_d.len()
            ),
        })
    }
}

//! The NOILC learner and the runner of Algorithm 1 (simulated or a Python rig).

use crate::loops::{PyClosedLoop, Record};
use crate::{ok, slice, FbilcError};
use fbilc::faer;
use fbilc::ilc::guard::{run_guarded, Guard, GuardSettings, ModelMode, TrialCheck};
use fbilc::ilc::{
    build_learner, run_ilc as rust_run_ilc, Backend, IlcSolution, Learner, NoilcLearner,
};
use fbilc::ilc::{NoilcWeights, SimulatedPlant, TrialPlant, Weight};
use fbilc::plant::PidGains;
use fbilc::plant::{ClosedLoop, TrialRecord};
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

pub(crate) fn weight(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Weight> {
    if let Ok(v) = obj.extract::<f64>() {
        return Ok(Weight::Scalar(v));
    }
    if let Ok(a) = obj.extract::<PyReadonlyArray1<'_, f64>>() {
        return Ok(Weight::Diagonal(slice(&a, name)?.to_vec()));
    }
    if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, f64>>() {
        let v = a.as_array();
        return Ok(Weight::Dense(faer::Mat::from_fn(
            v.nrows(),
            v.ncols(),
            |i, j| v[[i, j]],
        )));
    }
    Err(PyValueError::new_err(format!(
        "{name}: a number (w I), a 1-D array (a diagonal) or a 2-D array (a dense matrix) of floats"
    )))
}

/// Norm-optimal ILC (3.1)-(3.6) on the lifted loop.
#[pyclass(module = "fbilc", name = "Noilc", frozen)]
pub struct Noilc {
    pub(crate) learner: NoilcLearner,
    pub(crate) cl: ClosedLoop,
    pub(crate) y_d: Vec<f64>,
}

#[pymethods]
impl Noilc {
    #[new]
    #[pyo3(signature = (r#loop, y_d, Q=None, R=None, S=None, backend="auto", memory_budget_mib=None, constraints="none"))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn new(
        r#loop: &PyClosedLoop,
        y_d: PyReadonlyArray1<'_, f64>,
        Q: Option<&Bound<'_, PyAny>>,
        R: Option<&Bound<'_, PyAny>>,
        S: Option<&Bound<'_, PyAny>>,
        backend: &str,
        memory_budget_mib: Option<u64>,
        constraints: &str,
    ) -> PyResult<Self> {
        let constraints = match constraints {
            "none" => fbilc::ilc::Constraints::None,
            "exact" if r#loop.cl.actuator().is_none() => {
                return Err(PyValueError::new_err(
                    "constraints: \"exact\" keeps the drive's limits, and this loop has none: \
                     build it with ClosedLoop(plant, pid, u_min=..., u_max=...)",
                ))
            }
            "exact" => fbilc::ilc::Constraints::Exact,
            other => {
                return Err(PyValueError::new_err(format!(
                    "constraints: expected \"none\" or \"exact\", got \"{other}\""
                )))
            }
        };
        // A weight not given takes the one default of the library (an
        // experiment file without it takes the same).
        let d = NoilcWeights::default();
        let w = |o: Option<&Bound<'_, PyAny>>, d: Weight, n: &str| match o {
            Some(o) => weight(o, n),
            None => Ok(d),
        };
        let weights = NoilcWeights {
            q: w(Q, d.q, "Q")?,
            r: w(R, d.r, "R")?,
            s: w(S, d.s, "S")?,
        };
        let backend = match backend {
            "auto" => Backend::Auto,
            "dense" => Backend::Dense,
            "riccati" => Backend::Riccati,
            other => {
                return Err(PyValueError::new_err(format!(
                    "backend: expected \"auto\", \"dense\" or \"riccati\", got \"{other}\""
                )))
            }
        };
        ok(r#loop.cl.require_stable())?;
        let y_d = slice(&y_d, "y_d")?.to_vec();
        let budget = memory_budget_mib.map(|m| m.saturating_mul(1 << 20));
        let learner = ok(build_learner(backend, &r#loop.cl, &y_d, &weights, budget)
            .and_then(|l| l.with_constraints(constraints, &r#loop.cl, &y_d, budget)))?;
        Ok(Noilc {
            learner,
            cl: r#loop.cl.clone(),
            y_d,
        })
    }
    /// Lifted length: the number of `u_ff` samples, `N`, minus the relative
    /// degree plus one (the learned window).
    #[getter]
    fn n(&self) -> usize {
        self.learner.n()
    }
    #[getter]
    fn relative_degree(&self) -> usize {
        self.learner.relative_degree()
    }
    /// `dense` or `riccati`.
    #[getter]
    fn backend(&self) -> &'static str {
        self.learner.backend_name()
    }
    /// `none` or `exact`.
    #[getter]
    fn constraints(&self) -> &'static str {
        self.learner.constraints().name()
    }
    /// One update (3.5): the next trial's feedforward from this trial's
    /// `u_ff` and lifted error (`n` values each).
    fn update<'py>(
        &self,
        py: Python<'py>,
        u_ff: PyReadonlyArray1<'_, f64>,
        e: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (u, e) = (slice(&u_ff, "u_ff")?, slice(&e, "e")?);
        Ok(ok(self.learner.update(u, e))?.to_pyarray(py))
    }
    /// The update from a whole trial: `u_ff(0..N-1)` and the record's error
    /// `e(0..N)`; handles the relative-degree window.
    fn update_trial<'py>(
        &self,
        py: Python<'py>,
        u_ff: PyReadonlyArray1<'_, f64>,
        e: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (u, e) = (slice(&u_ff, "u_ff")?, slice(&e, "e")?);
        Ok(ok(self.learner.update_trial(u, e))?.to_pyarray(py))
    }
    /// The convergence factor beta of (4.6)/(4.27), on either backend and at
    /// any N (counted, fbilc::ilc::convergence); for a non-scalar R the dense
    /// `||M^-1 R||` (dense backend only).
    fn beta(&self) -> PyResult<f64> {
        let (beta, notes) = ok(fbilc::ilc::convergence::convergence_factor(
            &self.cl,
            &self.y_d,
            &self.learner,
        ))?;
        beta.ok_or_else(|| FbilcError::new_err(notes.join("; ")))
    }
    /// The cost (3.1) of a trial: `||e||_Q^2 + ||u_ff - u_prev||_R^2 + ||u_ff||_S^2`.
    fn cost(
        &self,
        e: PyReadonlyArray1<'_, f64>,
        u_ff: PyReadonlyArray1<'_, f64>,
        u_prev: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<f64> {
        ok(self.learner.cost(
            slice(&e, "e")?,
            slice(&u_ff, "u_ff")?,
            slice(&u_prev, "u_prev")?,
        ))
    }
}

/// A rig given as a Python callable `f(u_ff) -> y`: the loop's PID is applied
/// to the measured error as a drive would.
struct PyRig<'py> {
    pub(crate) func: Bound<'py, PyAny>,
    pub(crate) y_d: Vec<f64>,
    pub(crate) gains: PidGains,
    pub(crate) ts: f64,
    pub(crate) failure: Option<PyErr>,
}

impl TrialPlant for PyRig<'_> {
    fn n(&self) -> usize {
        self.y_d.len() - 1
    }

    fn run_trial(&mut self, trial: usize, u_ff: &[f64]) -> fbilc::Result<TrialRecord> {
        let py = self.func.py();
        let fail = |rig: &mut Self, e: PyErr| {
            rig.failure = Some(e);
            fbilc::Error::InvalidParameter {
                name: "rig",
                reason: format!("the Python rig failed in trial {trial}"),
            }
        };
        let out = match self.func.call1((u_ff.to_pyarray(py),)) {
            Ok(o) => o,
            Err(e) => return Err(fail(self, e)),
        };
        let np = match py.import("numpy") {
            Ok(m) => m,
            Err(e) => return Err(fail(self, e)),
        };
        let arr = np
            .call_method1("ascontiguousarray", (out, "float64"))
            .and_then(|a| {
                Ok(a.extract::<PyReadonlyArray1<'_, f64>>()?
                    .as_slice()?
                    .to_vec())
            });
        let y = match arr {
            Ok(y) => y,
            Err(e) => return Err(fail(self, e)),
        };
        fbilc::error::check_len("rig output y", &y, self.n() + 1)?;
        fbilc::error::check_finite("rig output y", &y)?;
        TrialRecord::from_measured(&self.y_d, &y, u_ff, self.gains, self.ts)
    }
}

/// The learning guard's settings from the Python arguments (the CLI's
/// `[learning] safeguard, model, noise_gain, taps`, with its defaults).
fn guard_settings(
    safeguard: bool,
    model: &str,
    noise_gain: &str,
    taps: Option<usize>,
) -> PyResult<GuardSettings> {
    let model = match model {
        "adaptive" => ModelMode::Adaptive,
        "given" => ModelMode::Given,
        other => {
            return Err(PyValueError::new_err(format!(
                "model: \"adaptive\" or \"given\", got {other:?}"
            )))
        }
    };
    let decreasing_gain = match noise_gain {
        "constant" => false,
        "decreasing" => true,
        other => {
            return Err(PyValueError::new_err(format!(
                "noise_gain: \"constant\" or \"decreasing\", got {other:?}"
            )))
        }
    };
    if taps == Some(0) {
        return Err(PyValueError::new_err("taps: must be at least 1, got 0"));
    }
    Ok(GuardSettings {
        safeguard,
        model,
        decreasing_gain,
        taps,
    })
}

/// The guard's checks per trial and its reverts.
type Guarded = (Vec<TrialCheck>, usize);

/// Runs the trials, plain or guarded.
fn run_any<P: TrialPlant>(
    learner: &Noilc,
    plant: &mut P,
    u0: Vec<f64>,
    trials: usize,
    settings: GuardSettings,
) -> fbilc::Result<(IlcSolution, Option<Guarded>)> {
    if settings.is_plain() {
        return Ok((
            rust_run_ilc(&learner.learner, plant, u0, trials, &mut ())?,
            None,
        ));
    }
    let guard = Guard::new(&learner.learner, &learner.cl, settings);
    let (sol, checks, state) = run_guarded(&guard, plant, u0, trials, &mut ())?;
    Ok((sol, Some((checks, state.reverts))))
}

/// Algorithm 1: `trials` learning trials after trial 0.
#[pyfunction]
#[pyo3(signature = (learner, plant, trials, u0=None, safeguard=true, model="adaptive", noise_gain="decreasing", taps=None))]
#[allow(clippy::too_many_arguments)] // the Python keyword arguments
pub(crate) fn _run_ilc<'py>(
    py: Python<'py>,
    learner: &Noilc,
    plant: &Bound<'py, PyAny>,
    trials: usize,
    u0: Option<PyReadonlyArray1<'_, f64>>,
    safeguard: bool,
    model: &str,
    noise_gain: &str,
    taps: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let n = learner.y_d.len() - 1;
    let u0 = match &u0 {
        Some(u) => slice(u, "u0")?.to_vec(),
        None => vec![0.0; n],
    };
    let settings = guard_settings(safeguard, model, noise_gain, taps)?;
    ok(fbilc::error::check_trials(trials))?;
    let (sol, guarded) = if let Ok(cl) = plant.cast::<PyClosedLoop>() {
        let mut rig = ok(SimulatedPlant::new(
            cl.get().cl.clone(),
            learner.y_d.clone(),
        ))?;
        ok(run_any(learner, &mut rig, u0, trials, settings))?
    } else if plant.is_callable() {
        let mut rig = PyRig {
            func: plant.clone(),
            y_d: learner.y_d.clone(),
            gains: ok(learner.cl.require_pid("a Python rig function"))?,
            ts: learner.cl.ts(),
            failure: None,
        };
        let r = run_any(learner, &mut rig, u0, trials, settings);
        if let Some(e) = rig.failure.take() {
            return Err(e);
        }
        ok(r)?
    } else {
        return Err(PyValueError::new_err(
            "plant: a fbilc.ClosedLoop or a callable f(u_ff) -> y",
        ));
    };
    let d = PyDict::new(py);
    let col =
        |f: fn(&fbilc::ilc::TrialStats) -> f64| -> Vec<f64> { sol.stats.iter().map(f).collect() };
    d.set_item("rmse", col(|s| s.rmse).to_pyarray(py))?;
    d.set_item("rmse_true", col(|s| s.rmse_true).to_pyarray(py))?;
    d.set_item("uff_norm", col(|s| s.uff_norm).to_pyarray(py))?;
    d.set_item("cost", col(|s| s.cost).to_pyarray(py))?;
    d.set_item("max_abs_u", col(|s| s.max_abs_u).to_pyarray(py))?;
    d.set_item(
        "saturated_fraction",
        col(|s| s.saturated_fraction).to_pyarray(py),
    )?;
    let qp: Vec<Option<u32>> = sol
        .stats
        .iter()
        .map(|s| s.qp.map(|q| q.iterations))
        .collect();
    d.set_item("qp_iterations", qp)?;
    d.set_item("next_u_ff", sol.next_u_ff.to_pyarray(py))?;
    d.set_item("first", Record { rec: sol.first })?;
    d.set_item("last", Record { rec: sol.last })?;
    if let Some((checks, reverts)) = guarded {
        d.set_item("guard", guard_dict(py, &checks, reverts, learner.cl.ts())?)?;
    }
    Ok(d)
}

/// What the guard saw per trial, as `summary.json`'s `learning_guard`.
fn guard_dict<'py>(
    py: Python<'py>,
    checks: &[TrialCheck],
    reverts: usize,
    ts: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let g = PyDict::new(py);
    let mismatch: Vec<Option<f64>> = checks.iter().map(|c| c.given.map(|m| m.mismatch)).collect();
    g.set_item("model_mismatch", mismatch)?;
    g.set_item("reverts", reverts)?;
    let actions: Vec<String> = checks.iter().map(|c| c.action.describe()).collect();
    g.set_item("action", actions)?;
    let warnings: Vec<String> = checks.iter().filter_map(|c| c.warning(ts)).collect();
    g.set_item("warnings", warnings)?;
    if let Some(id) = checks.iter().rev().find_map(|c| c.identified.as_ref()) {
        let i = PyDict::new(py);
        i.set_item("markov", id.markov.to_pyarray(py))?;
        i.set_item("uncertainty", id.std.to_pyarray(py))?;
        i.set_item("order", id.order)?;
        i.set_item("fit", id.fit)?;
        i.set_item("given_fit", id.prior_fit)?;
        i.set_item("pairs", id.pairs)?;
        g.set_item("identified_model", i)?;
    }
    Ok(g)
}

//! `fbilc._fbilc`: the compiled half of the Python package `fbilc`.
//!
//! Every function here is a thin face over the `fbilc` library: arrays come
//! in as read-only float64 numpy views (the Python layer makes them
//! contiguous float64, copying only when the caller's array is not), errors
//! become Python exceptions carrying the library's message. The pure-Python
//! layer (`python/fbilc/__init__.py`) adds python-control-style names and
//! duck typing.

use fbilc::ilc::NoilcWeights;
use fbilc::ilc::Weight;
use fbilc::ilc::{build_learner, Backend, Learner, NoilcLearner};
use fbilc::ilc::{run_ilc as rust_run_ilc, SimulatedPlant, TrialPlant};
use fbilc::plant::{rms, ClosedLoop, Disturbances, TrialRecord};
use fbilc::plant::{ContinuousSs, DiscreteSs};
use fbilc::plant::{Pid as RustPid, PidGains};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, ToPyArray};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

create_exception!(
    _fbilc,
    FbilcError,
    PyException,
    "A failure of the fbilc library (the message is the library's)."
);
create_exception!(
    _fbilc,
    UnstableLoopError,
    FbilcError,
    "The closed loop is unstable (a pole on or outside the unit circle, (4.5))."
);
create_exception!(
    _fbilc,
    DivergedError,
    FbilcError,
    "Learning or a simulation diverged."
);
create_exception!(
    _fbilc,
    NoFeasibleControllerError,
    FbilcError,
    "No PID met the constraints of the constrained fit."
);
create_exception!(
    _fbilc,
    RankDeficientError,
    FbilcError,
    "The data do not excite what the fit needs (a rank-deficient regression)."
);

/// The library's error as the Python exception a user expects: bad input is
/// a `ValueError`, the rest typed `FbilcError` subclasses.
fn py_err(e: fbilc::Error) -> PyErr {
    use fbilc::Error as E;
    let msg = e.to_string();
    match e {
        E::DimensionMismatch { .. }
        | E::NonFinite { .. }
        | E::TooLarge { .. }
        | E::InvalidParameter { .. }
        | E::SampleTimeMismatch { .. }
        | E::NotStrictlyProper { .. }
        | E::InvalidWeight { .. }
        | E::OverLimit { .. }
        | E::DenseTooLarge { .. }
        | E::MemoryBudget { .. } => PyValueError::new_err(msg),
        E::UnstableLoop { .. } => UnstableLoopError::new_err(msg),
        E::Diverged { .. } => DivergedError::new_err(msg),
        E::NoFeasibleController { .. } => NoFeasibleControllerError::new_err(msg),
        E::RankDeficient { .. } => RankDeficientError::new_err(msg),
        _ => FbilcError::new_err(msg),
    }
}

fn ok<T>(r: fbilc::Result<T>) -> PyResult<T> {
    r.map_err(py_err)
}

fn slice<'a>(a: &'a PyReadonlyArray1<'_, f64>, what: &str) -> PyResult<&'a [f64]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{what}: the array must be contiguous")))
}

/// A SISO state-space model, continuous (`dt is None`) or discrete.
#[pyclass(module = "fbilc", name = "StateSpace", frozen)]
#[derive(Clone)]
pub struct StateSpace {
    inner: Model,
}

#[derive(Clone)]
enum Model {
    Continuous(ContinuousSs),
    Discrete(DiscreteSs),
}

impl StateSpace {
    fn discrete(&self, what: &str) -> PyResult<&DiscreteSs> {
        match &self.inner {
            Model::Discrete(d) => Ok(d),
            Model::Continuous(_) => Err(PyValueError::new_err(format!(
                "{what} needs a discrete plant: discretise it with fbilc.c2d(sys, Ts) first"
            ))),
        }
    }

    fn parts(&self) -> (&faer::Mat<f64>, &[f64], &[f64], f64) {
        match &self.inner {
            Model::Continuous(c) => (c.a(), c.b(), c.c(), c.d()),
            Model::Discrete(d) => (d.a(), d.b(), d.c(), d.d()),
        }
    }
}

use fbilc::faer;

#[pymethods]
impl StateSpace {
    /// `A` (n x n).
    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let (a, ..) = self.parts();
        let rows: Vec<Vec<f64>> = (0..a.nrows())
            .map(|i| (0..a.ncols()).map(|j| a[(i, j)]).collect())
            .collect();
        PyArray2::from_vec2(py, &rows).expect("square")
    }

    /// `B` (n x 1).
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let (_, b, ..) = self.parts();
        let rows: Vec<Vec<f64>> = b.iter().map(|v| vec![*v]).collect();
        PyArray2::from_vec2(py, &rows).expect("column")
    }

    /// `C` (1 x n).
    #[getter(C)]
    fn c<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let (_, _, c, _) = self.parts();
        PyArray2::from_vec2(py, &[c.to_vec()]).expect("row")
    }

    /// `D` (1 x 1).
    #[getter(D)]
    fn d<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let (.., d) = self.parts();
        PyArray2::from_vec2(py, &[vec![d]]).expect("scalar")
    }

    /// Sample time in seconds; `None` for a continuous model.
    #[getter]
    fn dt(&self) -> Option<f64> {
        match &self.inner {
            Model::Continuous(_) => None,
            Model::Discrete(d) => Some(d.ts()),
        }
    }

    /// Number of states.
    #[getter]
    fn nstates(&self) -> usize {
        self.parts().0.nrows()
    }

    /// Eigenvalues of `A`, decreasing modulus (the poles).
    fn poles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<numpy::Complex64>>> {
        let ev = ok(fbilc::plant::eigenvalues(self.parts().0))?;
        let v: Vec<numpy::Complex64> = ev
            .iter()
            .map(|z| numpy::Complex64::new(z.re, z.im))
            .collect();
        Ok(v.to_pyarray(py))
    }

    /// Markov parameters `h_0 = D, h_i = C A^(i-1) B`, `i < n` (the impulse
    /// response; discrete models only). `G_d` of (2.10) is built from
    /// `h_1, h_2, ...`.
    fn markov<'py>(&self, py: Python<'py>, n: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(self.discrete("markov")?.markov(n).to_pyarray(py))
    }

    fn __repr__(&self) -> String {
        match self.dt() {
            None => format!("fbilc.StateSpace(continuous, {} states)", self.nstates()),
            Some(t) => format!("fbilc.StateSpace(dt = {t}, {} states)", self.nstates()),
        }
    }
}

fn rows_of(a: &PyReadonlyArray2<'_, f64>) -> Vec<Vec<f64>> {
    let v = a.as_array();
    v.rows().into_iter().map(|r| r.to_vec()).collect()
}

/// `ss(A, B, C, D, dt)` with `B` a column, `C` a row and `D` 1 x 1 (SISO).
#[pyfunction]
#[pyo3(signature = (a, b, c, d, dt=None))]
fn _ss(
    a: PyReadonlyArray2<'_, f64>,
    b: PyReadonlyArray2<'_, f64>,
    c: PyReadonlyArray2<'_, f64>,
    d: PyReadonlyArray2<'_, f64>,
    dt: Option<f64>,
) -> PyResult<StateSpace> {
    let (bs, cs, ds) = (
        b.as_array().shape().to_vec(),
        c.as_array().shape().to_vec(),
        d.as_array().shape().to_vec(),
    );
    if bs[1] != 1 || cs[0] != 1 || ds != [1, 1] {
        return Err(PyValueError::new_err(format!(
            "fbilc is SISO: B must be n x 1, C 1 x n and D 1 x 1, got B {}x{}, C {}x{}, D {}x{}",
            bs[0], bs[1], cs[0], cs[1], ds[0], ds[1]
        )));
    }
    let a = rows_of(&a);
    let b: Vec<f64> = b.as_array().column(0).to_vec();
    let c: Vec<f64> = c.as_array().row(0).to_vec();
    let d = d.as_array()[[0, 0]];
    let inner = match dt {
        None => Model::Continuous(ok(ContinuousSs::new(&a, b, c, d))?),
        Some(ts) => Model::Discrete(ok(DiscreteSs::new(&a, b, c, d, ts))?),
    };
    Ok(StateSpace { inner })
}

/// `tf(num, den, dt)`: coefficients highest power first (of `s`, or of `z`).
#[pyfunction]
#[pyo3(signature = (num, den, dt=None))]
fn _tf(
    num: PyReadonlyArray1<'_, f64>,
    den: PyReadonlyArray1<'_, f64>,
    dt: Option<f64>,
) -> PyResult<StateSpace> {
    let (num, den) = (slice(&num, "num")?, slice(&den, "den")?);
    let inner = match dt {
        None => Model::Continuous(ok(ContinuousSs::from_tf(num, den))?),
        Some(ts) => Model::Discrete(ok(DiscreteSs::from_tf(num, den, ts))?),
    };
    Ok(StateSpace { inner })
}

/// Zero-order-hold discretisation at `Ts` (Padé-13 matrix exponential),
/// as `control.c2d(sys, Ts, method="zoh")`.
#[pyfunction]
#[allow(non_snake_case)]
fn c2d(sys: &StateSpace, Ts: f64) -> PyResult<StateSpace> {
    match &sys.inner {
        Model::Continuous(c) => Ok(StateSpace {
            inner: Model::Discrete(ok(c.c2d_zoh(Ts))?),
        }),
        Model::Discrete(_) => Err(PyValueError::new_err("c2d: the model is already discrete")),
    }
}

/// The discrete PID (2.2)/(2.5): `u_fb(t) = Kp e(t) + Ki Ts sum e + (Kd/Ts) (e(t) - e(t-1))`.
#[pyclass(module = "fbilc", name = "Pid", frozen)]
#[derive(Clone, Copy)]
pub struct Pid {
    gains: PidGains,
    ts: f64,
}

#[pymethods]
impl Pid {
    #[new]
    #[allow(non_snake_case)]
    fn new(kp: f64, ki: f64, kd: f64, Ts: f64) -> PyResult<Self> {
        let gains = ok(PidGains::new(kp, ki, kd).check())?;
        ok(RustPid::new(gains, Ts))?;
        Ok(Pid { gains, ts: Ts })
    }
    #[getter]
    fn kp(&self) -> f64 {
        self.gains.kp
    }
    #[getter]
    fn ki(&self) -> f64 {
        self.gains.ki
    }
    #[getter]
    fn kd(&self) -> f64 {
        self.gains.kd
    }
    #[getter(Ts)]
    fn ts(&self) -> f64 {
        self.ts
    }
    /// `(num, den)` of `C(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 - z^-1)`.
    fn tf<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let (n, d) = self.gains.discrete_tf(self.ts);
        (n.to_pyarray(py), d.to_pyarray(py))
    }
    /// The difference equation exactly as fbilc runs it.
    fn difference_equation(&self) -> String {
        self.gains.difference_equation(self.ts)
    }
    fn __repr__(&self) -> String {
        format!(
            "fbilc.Pid(kp={}, ki={}, kd={}, Ts={})",
            self.gains.kp, self.gains.ki, self.gains.kd, self.ts
        )
    }
}

/// One simulated (or logged) trial, `t = 0..N`.
#[pyclass(module = "fbilc", name = "Record", frozen)]
pub struct Record {
    rec: TrialRecord,
}

/// The `#[pymethods]` of `Record`: read-only numpy getters for its
/// `Vec<f64>` fields, then `rest`.
macro_rules! record_methods {
    ($($name:ident: $doc:literal),* $(,)?; $($rest:tt)*) => {
        #[pymethods]
        impl Record {
            $(
                #[doc = $doc]
                #[getter]
                fn $name<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
                    self.rec.$name.to_pyarray(py)
                }
            )*
            $($rest)*
        }
    };
}

record_methods!(
    y_d: "Reference `y_d(0..N)`.",
    y: "True output.",
    y_measured: "Measured output (what the controller and the learner see).",
    e: "Measured error `y_d - y_measured`.",
    u_ff: "Feedforward as applied.",
    u_fb: "PID feedback.",
    u: "Total input `u_ff + u_fb`, as commanded.",
    u_applied: "The input the drive applied (`u` clipped to its limits).";
    /// `max |u(t)|` of the commanded input, `t = 0..N-1`.
    #[getter]
    fn max_abs_u(&self) -> f64 {
        self.rec.max_abs_u()
    }
    /// The fraction of samples `t = 0..N-1` the drive clipped.
    #[getter]
    fn saturated_fraction(&self) -> f64 {
        self.rec.saturated_fraction()
    }
    /// Sample times `0, Ts, .., N Ts`.
    #[getter]
    fn t<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.rec.time().to_pyarray(py)
    }
    /// First sample at which the output left its bound, if it did.
    #[getter]
    fn diverged_at(&self) -> Option<usize> {
        self.rec.diverged_at
    }
    /// RMSE of the (measured) error over the trial.
    #[getter]
    fn rmse(&self) -> f64 {
        self.rec.rmse()
    }
    /// `e(1..N)`, the N values `Noilc.update` takes (relative degree 1).
    fn lifted_error<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.rec.lifted_error().to_pyarray(py)
    }
    fn __len__(&self) -> usize {
        self.rec.len()
    }
);

/// The PID loop around a discrete plant (Fig. 1/2).
#[pyclass(module = "fbilc", name = "ClosedLoop", frozen)]
pub struct PyClosedLoop {
    cl: ClosedLoop,
}

#[pymethods]
impl PyClosedLoop {
    /// With `u_min` and `u_max` the drive limits the total input (and
    /// `rate_max`, per second, its steps); `anti_windup` is `"none"`,
    /// `"clamping"` or `"back_calculation"` (with `tracking_time`, seconds).
    #[new]
    #[pyo3(signature = (plant, pid, u_min=None, u_max=None, rate_max=None, anti_windup="none", tracking_time=None))]
    fn new(
        plant: &StateSpace,
        pid: &Pid,
        u_min: Option<f64>,
        u_max: Option<f64>,
        rate_max: Option<f64>,
        anti_windup: &str,
        tracking_time: Option<f64>,
    ) -> PyResult<Self> {
        use fbilc::plant::{Actuator, AntiWindup};
        let p = plant.discrete("ClosedLoop")?;
        ok(p.check_same_ts(pid.ts))?;
        let aw = match (anti_windup, tracking_time) {
            ("none", None) => AntiWindup::None,
            ("clamping", None) => AntiWindup::Clamping,
            ("back_calculation", Some(t)) => AntiWindup::BackCalculation { tracking_time: t },
            ("back_calculation", None) => {
                return Err(PyValueError::new_err(
                    "tracking_time: required with anti_windup = \"back_calculation\"",
                ))
            }
            ("none" | "clamping", Some(_)) => {
                return Err(PyValueError::new_err(
                    "tracking_time: only used with anti_windup = \"back_calculation\"",
                ))
            }
            (other, _) => {
                return Err(PyValueError::new_err(format!(
                    "anti_windup: expected \"none\", \"clamping\" or \"back_calculation\", got \"{other}\""
                )))
            }
        };
        let actuator = match (u_min, u_max) {
            (Some(u_min), Some(u_max)) => Some(Actuator {
                u_min,
                u_max,
                rate_max,
                anti_windup: aw,
            }),
            (None, None) if rate_max.is_none() && aw == AntiWindup::None => None,
            _ => {
                return Err(PyValueError::new_err(
                    "u_min, u_max: both are needed for a limited drive (rate_max and anti_windup act on it)",
                ))
            }
        };
        Ok(PyClosedLoop {
            cl: ok(ClosedLoop::new(p.clone(), pid.gains).and_then(|cl| cl.with_actuator(actuator)))?,
        })
    }
    /// Closed-loop poles, roots of (4.4), decreasing modulus.
    fn poles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<numpy::Complex64>>> {
        let v: Vec<numpy::Complex64> = ok(self.cl.poles())?
            .iter()
            .map(|z| numpy::Complex64::new(z.re, z.im))
            .collect();
        Ok(v.to_pyarray(py))
    }
    /// Largest pole modulus below 1.
    #[getter]
    fn stable(&self) -> PyResult<bool> {
        Ok(ok(self.cl.max_pole_radius())? < 1.0)
    }
    /// `(gm, pm, sm, wpc, wgc, wms)` of the loop `H C`, in the order and
    /// convention of `control.stability_margins` (inf without a crossover,
    /// nan frequencies; `sm = 1 / Ms`).
    fn margins(&self) -> PyResult<(f64, f64, f64, f64, f64, f64)> {
        let m = ok(fbilc::plant::freq::margins(
            self.cl.plant(),
            self.cl.gains(),
        ))?;
        Ok((
            m.gain_margin.unwrap_or(f64::INFINITY),
            m.phase_margin_deg.unwrap_or(f64::INFINITY),
            1.0 / m.sensitivity_peak,
            m.phase_crossover.unwrap_or(f64::NAN),
            m.gain_crossover.unwrap_or(f64::NAN),
            m.sensitivity_peak_omega,
        ))
    }
    /// One trial: `y_d(0..N)` (N + 1 samples), `u_ff(0..N-1)` (N samples,
    /// default zero).
    #[pyo3(signature = (y_d, u_ff=None))]
    fn simulate(
        &self,
        y_d: PyReadonlyArray1<'_, f64>,
        u_ff: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<Record> {
        let y_d = slice(&y_d, "y_d")?;
        let zeros;
        let u = match &u_ff {
            Some(u) => slice(u, "u_ff")?,
            None => {
                zeros = vec![0.0; y_d.len().saturating_sub(1)];
                &zeros
            }
        };
        Ok(Record {
            rec: ok(self.cl.simulate(y_d, u, &Disturbances::none()))?,
        })
    }
}

fn weight(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Weight> {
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
    learner: NoilcLearner,
    cl: ClosedLoop,
    y_d: Vec<f64>,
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
        let w = |o: Option<&Bound<'_, PyAny>>, d: f64, n: &str| match o {
            Some(o) => weight(o, n),
            None => Ok(Weight::Scalar(d)),
        };
        let weights = NoilcWeights {
            q: w(Q, 1.0, "Q")?,
            r: w(R, 0.1, "R")?,
            s: w(S, 0.01, "S")?,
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
    func: Bound<'py, PyAny>,
    y_d: Vec<f64>,
    gains: PidGains,
    ts: f64,
    failure: Option<PyErr>,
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

/// Algorithm 1: `trials` learning trials after trial 0.
#[pyfunction]
#[pyo3(signature = (learner, plant, trials, u0=None))]
fn _run_ilc<'py>(
    py: Python<'py>,
    learner: &Noilc,
    plant: &Bound<'py, PyAny>,
    trials: usize,
    u0: Option<PyReadonlyArray1<'_, f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let n = learner.y_d.len() - 1;
    let u0 = match &u0 {
        Some(u) => slice(u, "u0")?.to_vec(),
        None => vec![0.0; n],
    };
    ok(fbilc::error::check_trials(trials))?;
    let sol = if let Ok(cl) = plant.cast::<PyClosedLoop>() {
        let mut rig = ok(SimulatedPlant::new(
            cl.get().cl.clone(),
            learner.y_d.clone(),
        ))?;
        ok(rust_run_ilc(
            &learner.learner,
            &mut rig,
            u0,
            trials,
            &mut (),
        ))?
    } else if plant.is_callable() {
        let mut rig = PyRig {
            func: plant.clone(),
            y_d: learner.y_d.clone(),
            gains: learner.cl.gains(),
            ts: learner.cl.ts(),
            failure: None,
        };
        let r = rust_run_ilc(&learner.learner, &mut rig, u0, trials, &mut ());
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
    Ok(d)
}

fn gains_dict<'py>(py: Python<'py>, g: PidGains) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("kp", g.kp)?;
    d.set_item("ki", g.ki)?;
    d.set_item("kd", g.kd)?;
    Ok(d)
}

/// Algorithm 2's literal least-squares fit (3.17) to `u(0..N)`, `e(0..N)`.
#[pyfunction]
#[allow(non_snake_case)]
fn fit_pid<'py>(
    py: Python<'py>,
    u: PyReadonlyArray1<'_, f64>,
    e: PyReadonlyArray1<'_, f64>,
    Ts: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let f = ok(fbilc::fit::fit_pid(slice(&u, "u")?, slice(&e, "e")?, Ts))?;
    let d = gains_dict(py, f.gains)?;
    d.set_item("relative_residual", f.relative_residual)?;
    d.set_item("cond_phi", f.cond_phi)?;
    Ok(d)
}

/// The stability-constrained fit of (3.16): closed-loop spectral radius
/// `<= rho_max` and optional margins, on `plant` from the `initial` PID.
#[pyfunction]
#[pyo3(signature = (plant, u, e, initial, rho_max=0.995, gain_margin_min=None, phase_margin_min_deg=None))]
#[allow(clippy::too_many_arguments)] // the Python signature
fn fit_pid_constrained<'py>(
    py: Python<'py>,
    plant: &StateSpace,
    u: PyReadonlyArray1<'_, f64>,
    e: PyReadonlyArray1<'_, f64>,
    initial: &Pid,
    rho_max: f64,
    gain_margin_min: Option<f64>,
    phase_margin_min_deg: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let p = plant.discrete("fit_pid_constrained")?;
    let c = fbilc::fit::FitConstraints {
        rho_max,
        gain_margin_min,
        phase_margin_min_deg,
    };
    let f = ok(fbilc::fit::fit_pid_constrained(
        p,
        slice(&u, "u")?,
        slice(&e, "e")?,
        initial.gains,
        &c,
        &fbilc::fit::FitOptions::default(),
    ))?;
    let d = gains_dict(py, f.pid.gains)?;
    d.set_item("max_pole_radius", f.pid.max_pole_radius)?;
    d.set_item("relative_residual", f.fit.relative_residual)?;
    Ok(d)
}

/// The learned feedforward `F` ([`fbilc::fit::feedforward`]).
#[pyclass(module = "fbilc", name = "Feedforward", frozen)]
pub struct Feedforward {
    ff: fbilc::fit::feedforward::LearnedFeedforward,
    warnings: Vec<String>,
}

#[pymethods]
impl Feedforward {
    /// `u_ff(0..M-1) = F(y_d)` for a reference `y_d(0..M)` of any length.
    fn apply<'py>(
        &self,
        py: Python<'py>,
        y_d: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(ok(self.ff.apply(slice(&y_d, "y_d")?))?.to_pyarray(py))
    }
    /// e.g. `iir(poles 1, past 1, preview 1)`.
    #[getter]
    fn structure(&self) -> String {
        self.ff.structure.describe()
    }
    /// `measured` or `reference`.
    #[getter]
    fn data(&self) -> &'static str {
        self.ff.data.key()
    }
    #[getter]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.ff.a.to_pyarray(py)
    }
    #[getter]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.ff.b.to_pyarray(py)
    }
    #[getter]
    fn taps_from(&self) -> i64 {
        self.ff.taps_from
    }
    #[getter]
    fn max_pole_radius(&self) -> f64 {
        self.ff.max_pole_radius
    }
    #[getter]
    fn fit_relative_residual(&self) -> f64 {
        self.ff.fit_relative_residual
    }
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.warnings.clone()
    }
    fn __repr__(&self) -> String {
        format!(
            "fbilc.Feedforward({} from {} data, largest pole |z| = {:.6})",
            self.structure(),
            self.data(),
            self.ff.max_pole_radius
        )
    }
}

/// Fits `F` to one trial: `y_d`, the measured `y` (both `N + 1`), the total
/// input `u` and the feedforward `u_ff` (at least `N`).
#[pyfunction]
#[pyo3(signature = (y_d, y, u, u_ff, Ts, relative_degree=1, data="measured", rho_max=0.995))]
#[allow(non_snake_case, clippy::too_many_arguments)]
fn fit_feedforward(
    y_d: PyReadonlyArray1<'_, f64>,
    y: PyReadonlyArray1<'_, f64>,
    u: PyReadonlyArray1<'_, f64>,
    u_ff: PyReadonlyArray1<'_, f64>,
    Ts: f64,
    relative_degree: usize,
    data: &str,
    rho_max: f64,
) -> PyResult<Feedforward> {
    use fbilc::fit::feedforward::{FeedforwardSettings, FitData, TrialData};
    let data = match data {
        "measured" => FitData::Measured,
        "reference" => FitData::Reference,
        other => {
            return Err(PyValueError::new_err(format!(
                "data: expected \"measured\" or \"reference\", got \"{other}\""
            )))
        }
    };
    let f = ok(fbilc::fit::feedforward::fit_feedforward(
        &TrialData {
            y_d: slice(&y_d, "y_d")?,
            y: slice(&y, "y")?,
            u: slice(&u, "u")?,
            u_ff: slice(&u_ff, "u_ff")?,
            ts: Ts,
        },
        relative_degree,
        &FeedforwardSettings {
            data: Some(data),
            rho_max,
            ..FeedforwardSettings::default()
        },
    ))?;
    Ok(Feedforward {
        ff: f.feedforward,
        warnings: f.warnings.iter().map(|w| w.to_string()).collect(),
    })
}

/// `summary.json` of `fbilc run PATH` as text (the Python layer parses it).
#[pyfunction]
fn _run_experiment_json(path: std::path::PathBuf) -> PyResult<String> {
    fbilc_config::summary_json(&path).map_err(|e| FbilcError::new_err(format!("{e:#}")))
}

/// RMS of a signal (as the library computes RMSE).
#[pyfunction]
fn rmse(x: PyReadonlyArray1<'_, f64>) -> PyResult<f64> {
    Ok(rms(slice(&x, "x")?))
}

#[pymodule]
fn _fbilc(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("FbilcError", py.get_type::<FbilcError>())?;
    m.add("UnstableLoopError", py.get_type::<UnstableLoopError>())?;
    m.add("DivergedError", py.get_type::<DivergedError>())?;
    m.add(
        "NoFeasibleControllerError",
        py.get_type::<NoFeasibleControllerError>(),
    )?;
    m.add("RankDeficientError", py.get_type::<RankDeficientError>())?;
    m.add_class::<StateSpace>()?;
    m.add_class::<Pid>()?;
    m.add_class::<Record>()?;
    m.add_class::<PyClosedLoop>()?;
    m.add_class::<Noilc>()?;
    m.add_class::<Feedforward>()?;
    m.add_function(wrap_pyfunction!(_ss, m)?)?;
    m.add_function(wrap_pyfunction!(_tf, m)?)?;
    m.add_function(wrap_pyfunction!(c2d, m)?)?;
    m.add_function(wrap_pyfunction!(_run_ilc, m)?)?;
    m.add_function(wrap_pyfunction!(fit_pid, m)?)?;
    m.add_function(wrap_pyfunction!(fit_pid_constrained, m)?)?;
    m.add_function(wrap_pyfunction!(fit_feedforward, m)?)?;
    m.add_function(wrap_pyfunction!(_run_experiment_json, m)?)?;
    m.add_function(wrap_pyfunction!(rmse, m)?)?;
    Ok(())
}

//! Several axes (issue 28): a MIMO state space, a decentralised PID loop,
//! MIMO NOILC on either backend, and Algorithm 2 per axis. Signals are
//! arrays of shape `(samples, channels)`: `y_d` and `y` `(N + 1, p)`,
//! `u_ff` `(N, m)`.

use crate::ok;
use fbilc::faer;
use fbilc::ilc::mimo::controller::MimoController;
use fbilc::ilc::mimo::riccati::MimoRiccati;
use fbilc::ilc::mimo::{
    BlockWeight, DecentralisedLoop, MimoLearner, MimoNoilc as Dense, MimoWeights,
};
use fbilc::plant::mimo::MimoSs;
use fbilc::plant::PidGains;
use numpy::{PyArray2, PyReadonlyArray2, PyReadonlyArrayDyn, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn rows(a: &PyReadonlyArray2<'_, f64>) -> Vec<Vec<f64>> {
    a.as_array()
        .rows()
        .into_iter()
        .map(|r| r.to_vec())
        .collect()
}

fn array<'py>(py: Python<'py>, m: &faer::Mat<f64>) -> Bound<'py, PyArray2<f64>> {
    let r: Vec<Vec<f64>> = (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect();
    signals(py, &r, m.ncols())
}

fn signals<'py>(py: Python<'py>, s: &[Vec<f64>], cols: usize) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = s.iter().flatten().copied().collect();
    numpy::ndarray::Array2::from_shape_vec((s.len(), cols), flat)
        .expect("rows of equal length")
        .to_pyarray(py)
}

/// A MIMO state-space model, continuous (`dt is None`) or discrete.
#[pyclass(module = "fbilc", name = "MimoStateSpace", frozen)]
#[derive(Clone)]
pub struct MimoStateSpace {
    pub(crate) inner: MimoSs,
}

#[pymethods]
impl MimoStateSpace {
    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        array(py, self.inner.a())
    }
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        array(py, self.inner.b())
    }
    #[getter(C)]
    fn c<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        array(py, self.inner.c())
    }
    #[getter(D)]
    fn d<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        array(py, self.inner.d())
    }
    /// The sample time (`None`: continuous).
    #[getter]
    fn dt(&self) -> Option<f64> {
        self.inner.ts()
    }
    #[getter]
    fn ninputs(&self) -> usize {
        self.inner.inputs()
    }
    #[getter]
    fn noutputs(&self) -> usize {
        self.inner.outputs()
    }
    #[getter]
    fn nstates(&self) -> usize {
        self.inner.order()
    }
    /// Zero-order hold at `Ts`.
    #[allow(non_snake_case)]
    fn c2d(&self, Ts: f64) -> PyResult<Self> {
        Ok(Self {
            inner: ok(self.inner.c2d_zoh(Ts))?,
        })
    }
    /// The response `y (len, p)` from rest to `u (len, m)` (discrete).
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let y = ok(self.inner.simulate(&rows(&u)))?;
        Ok(signals(py, &y, self.inner.outputs()))
    }
    fn __repr__(&self) -> String {
        format!(
            "MimoStateSpace(states={}, inputs={}, outputs={}, dt={:?})",
            self.inner.order(),
            self.inner.inputs(),
            self.inner.outputs(),
            self.inner.ts()
        )
    }
}

/// `ss` with `B` of several columns or `C` of several rows.
#[pyfunction]
#[pyo3(signature = (a, b, c, d, dt=None))]
pub(crate) fn _mimo_ss(
    a: PyReadonlyArray2<'_, f64>,
    b: PyReadonlyArray2<'_, f64>,
    c: PyReadonlyArray2<'_, f64>,
    d: PyReadonlyArray2<'_, f64>,
    dt: Option<f64>,
) -> PyResult<MimoStateSpace> {
    Ok(MimoStateSpace {
        inner: ok(MimoSs::new(&rows(&a), &rows(&b), &rows(&c), &rows(&d), dt))?,
    })
}

/// A transfer-function matrix `num[i][j] / den[i][j]` (output `i`, input
/// `j`), realised minimally.
#[pyfunction]
#[pyo3(signature = (num, den, dt=None))]
pub(crate) fn _mimo_tf(
    num: Vec<Vec<Vec<f64>>>,
    den: Vec<Vec<Vec<f64>>>,
    dt: Option<f64>,
) -> PyResult<MimoStateSpace> {
    Ok(MimoStateSpace {
        inner: ok(MimoSs::from_tf_matrix(&num, &den, dt))?,
    })
}

/// A discrete plant under one PID (2.5) per axis, or under a full discrete
/// MIMO LTI controller from the errors to the inputs.
#[pyclass(module = "fbilc", name = "DecentralisedLoop", frozen, subclass)]
pub struct PyDecentralisedLoop {
    inner: DecentralisedLoop,
    plant: MimoSs,
}

#[pymethods]
impl PyDecentralisedLoop {
    /// `controller`: one `(kp, ki, kd)` per axis, or a discrete
    /// `MimoStateSpace` from the `p` errors to the `m` inputs (sampled as the
    /// plant, feedthrough allowed).
    #[new]
    fn new(plant: &MimoStateSpace, controller: &Bound<'_, PyAny>) -> PyResult<Self> {
        let inner = if let Ok(k) = controller.extract::<PyRef<'_, MimoStateSpace>>() {
            ok(DecentralisedLoop::with_controller(
                &plant.inner,
                MimoController::Full(Box::new(k.inner.clone())),
            ))?
        } else {
            let pids: Vec<(f64, f64, f64)> = controller.extract().map_err(|_| {
                PyValueError::new_err(
                    "controller: expected one (kp, ki, kd) per axis or a discrete MimoStateSpace",
                )
            })?;
            let gains: Vec<PidGains> = pids
                .iter()
                .map(|&(a, b, c)| PidGains::new(a, b, c))
                .collect();
            ok(DecentralisedLoop::new(&plant.inner, &gains))?
        };
        Ok(Self {
            inner,
            plant: plant.inner.clone(),
        })
    }
    /// One trial from rest: `y_d (N + 1, p)`, `u_ff (N, m)`; a dict of
    /// `y`, `e` (`(N + 1, p)`) and `u` (`(N + 1, m)`, each axis's total input).
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        y_d: PyReadonlyArray2<'_, f64>,
        u_ff: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let t = ok(self.inner.simulate(&rows(&y_d), &rows(&u_ff)))?;
        let (m, p) = (self.plant.inputs(), self.plant.outputs());
        let d = PyDict::new(py);
        d.set_item("y", signals(py, &t.y, p))?;
        d.set_item("e", signals(py, &t.e, p))?;
        d.set_item("u", signals(py, &t.u, m))?;
        Ok(d)
    }
    /// The lifted model from `u_ff(0..N-1)` to `y(1..N)`, time-major (`pN x mN`).
    fn lifted<'py>(&self, py: Python<'py>, n: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(array(py, &ok(self.inner.lifted(n, 50_000_000))?))
    }
    /// Poles of the loop as `(re, im)`, largest modulus first (the Python
    /// layer makes them complex).
    fn _poles(&self) -> PyResult<Vec<(f64, f64)>> {
        Ok(ok(self.inner.poles())?
            .into_iter()
            .map(|z| (z.re, z.im))
            .collect())
    }
    /// Each axis's loop-at-a-time margins: a list of dicts.
    fn axis_margins<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        ok(self.inner.axis_margins())?
            .iter()
            .map(|m| {
                let d = PyDict::new(py);
                d.set_item("gain_margin", m.margins.gain_margin)?;
                d.set_item("phase_margin_deg", m.margins.phase_margin_deg)?;
                d.set_item("sensitivity_peak", m.margins.sensitivity_peak)?;
                d.set_item("disk_margin", m.disk_alpha)?;
                d.set_item("disk_phase_margin_deg", m.disk_phase_deg)?;
                Ok(d)
            })
            .collect()
    }
}

enum Backend {
    Dense(Dense),
    Riccati(MimoRiccati),
}

/// A weight of (3.1) on `channels` channels from a number, one number per
/// channel `(c,)`, one matrix `(c, c)` or one matrix per lifted sample
/// `(N, c, c)`.
fn block_weight(
    py: Python<'_>,
    name: &'static str,
    w: &Bound<'_, PyAny>,
    channels: usize,
) -> PyResult<BlockWeight> {
    if let Ok(x) = w.extract::<f64>() {
        return Ok(BlockWeight::per_channel(&vec![x; channels]));
    }
    let arr = py
        .import("numpy")?
        .call_method1("ascontiguousarray", (w, "float64"))
        .map_err(|e| PyValueError::new_err(format!("{name}: not an array of numbers: {e}")))?;
    let arr: PyReadonlyArrayDyn<'_, f64> = arr.extract()?;
    let view = arr.as_array();
    let shape = view.shape().to_vec();
    let flat: Vec<f64> = view.iter().copied().collect();
    let matrix = |rows: usize, at: usize| -> Vec<Vec<f64>> {
        (0..rows)
            .map(|i| flat[at + i * rows..at + (i + 1) * rows].to_vec())
            .collect()
    };
    match shape.as_slice() {
        [_] => Ok(BlockWeight::per_channel(&flat)),
        [a, b] if a == b => ok(BlockWeight::matrix(name, &matrix(*a, 0))),
        [n, a, b] if a == b => ok(BlockWeight::per_sample(
            name,
            &(0..*n).map(|t| matrix(*a, t * a * a)).collect::<Vec<_>>(),
        )),
        _ => Err(PyValueError::new_err(format!(
            "{name}: expected a number, shape ({channels},), ({channels}, {channels}) or (N, \
             {channels}, {channels}); got shape {shape:?}"
        ))),
    }
}

/// MIMO NOILC (3.5): `q` per output, `r` and `s` per input, each a number,
/// one per axis, one matrix or one matrix per lifted sample.
#[pyclass(module = "fbilc", name = "MimoNoilc", frozen)]
pub struct PyMimoNoilc {
    inner: Backend,
    m: usize,
}

#[pymethods]
impl PyMimoNoilc {
    #[new]
    #[pyo3(signature = (r#loop, n, q, r, s, backend="auto"))]
    fn new(
        r#loop: &PyDecentralisedLoop,
        n: usize,
        q: &Bound<'_, PyAny>,
        r: &Bound<'_, PyAny>,
        s: &Bound<'_, PyAny>,
        backend: &str,
    ) -> PyResult<Self> {
        let lp = &r#loop.inner;
        let m = lp.axes();
        let py = q.py();
        let p = lp.plant().outputs();
        let weights = MimoWeights {
            q: block_weight(py, "q", q, p)?,
            r: block_weight(py, "r", r, m)?,
            s: block_weight(py, "s", s, m)?,
        };
        let dense = match backend {
            "dense" => true,
            "riccati" => false,
            "auto" => m * n <= fbilc::experiment::mimo::DENSE_AUTO_MAX,
            other => {
                return Err(PyValueError::new_err(format!(
                    "backend: `{other}`; expected auto, dense or riccati"
                )))
            }
        };
        let inner = if dense {
            Backend::Dense(ok(Dense::new(ok(lp.lifted(n, 50_000_000))?, m, &weights))?)
        } else {
            Backend::Riccati(ok(MimoRiccati::new(lp, n, &weights))?)
        };
        Ok(Self { inner, m })
    }
    /// `dense` or `riccati`.
    #[getter]
    fn backend(&self) -> &'static str {
        match self.inner {
            Backend::Dense(_) => "dense",
            Backend::Riccati(_) => "riccati",
        }
    }
    /// The next feedforward `(N, m)` from this one `(N, m)` and the trial's
    /// error `e (N + 1, p)` (its samples `1..N` are used).
    fn update<'py>(
        &self,
        py: Python<'py>,
        u_ff: PyReadonlyArray2<'_, f64>,
        e: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let u: Vec<f64> = rows(&u_ff).into_iter().flatten().collect();
        let e = rows(&e);
        if e.len() < 2 {
            return Err(PyValueError::new_err("e: needs the trial's samples 0..N"));
        }
        let window: Vec<f64> = e[1..].iter().flatten().copied().collect();
        let next = match &self.inner {
            Backend::Dense(d) => ok(d.update(&u, &window))?,
            Backend::Riccati(r) => ok(r.update(&u, &window))?,
        };
        let rows: Vec<Vec<f64>> = next.chunks(self.m).map(<[f64]>::to_vec).collect();
        Ok(signals(py, &rows, self.m))
    }
}

/// `(kp, ki, kd)`.
type Gains = (f64, f64, f64);

/// Algorithm 2 (3.17) per axis on a trial's `u (N + 1, m)` and `e (N + 1,
/// p)`: a list of `(kp, ki, kd)` and the MIMO loop's largest pole modulus.
#[pyfunction]
pub(crate) fn fit_decentralised(
    plant: &MimoStateSpace,
    u: PyReadonlyArray2<'_, f64>,
    e: PyReadonlyArray2<'_, f64>,
) -> PyResult<(Vec<Gains>, f64)> {
    let trial = fbilc::ilc::mimo::MimoTrial {
        y: Vec::new(),
        e: rows(&e),
        u: rows(&u),
    };
    let f = ok(fbilc::fit::decentralised::fit_decentralised(
        &plant.inner,
        &trial,
    ))?;
    Ok((
        f.axes
            .iter()
            .map(|a| (a.gains.kp, a.gains.ki, a.gains.kd))
            .collect(),
        f.max_pole_radius,
    ))
}

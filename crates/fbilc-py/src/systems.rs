//! State spaces and transfer functions: `ss`, `tf`, `c2d`.

use crate::{ok, slice};
use fbilc::plant::{ContinuousSs, DiscreteSs};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A SISO state-space model, continuous (`dt is None`) or discrete.
#[pyclass(module = "fbilc", name = "StateSpace", frozen)]
#[derive(Clone)]
pub struct StateSpace {
    pub(crate) inner: Model,
}

#[derive(Clone)]
pub(crate) enum Model {
    /// A continuous plant and its input delay in seconds (applied, as whole
    /// samples, when it is discretised).
    Continuous(ContinuousSs, f64),
    /// A discrete plant (a delay is already in its states).
    Discrete(DiscreteSs),
}

impl StateSpace {
    pub(crate) fn discrete(&self, what: &str) -> PyResult<&DiscreteSs> {
        match &self.inner {
            Model::Discrete(d) => Ok(d),
            Model::Continuous(..) => Err(PyValueError::new_err(format!(
                "{what} needs a discrete plant: discretise it with fbilc.c2d(sys, Ts) first"
            ))),
        }
    }

    pub(crate) fn parts(&self) -> (&faer::Mat<f64>, &[f64], &[f64], f64) {
        match &self.inner {
            Model::Continuous(c, _) => (c.a(), c.b(), c.c(), c.d()),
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
            Model::Continuous(..) => None,
            Model::Discrete(d) => Some(d.ts()),
        }
    }

    /// A continuous model's input delay in seconds (0 for a discrete one,
    /// whose delay is part of its states).
    #[getter]
    fn input_delay(&self) -> f64 {
        match &self.inner {
            Model::Continuous(_, d) => *d,
            Model::Discrete(_) => 0.0,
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
            None if self.input_delay() > 0.0 => format!(
                "fbilc.StateSpace(continuous, {} states, input delay {} s)",
                self.nstates(),
                self.input_delay()
            ),
            None => format!("fbilc.StateSpace(continuous, {} states)", self.nstates()),
            Some(t) => format!("fbilc.StateSpace(dt = {t}, {} states)", self.nstates()),
        }
    }
}

pub(crate) fn rows_of(a: &PyReadonlyArray2<'_, f64>) -> Vec<Vec<f64>> {
    let v = a.as_array();
    v.rows().into_iter().map(|r| r.to_vec()).collect()
}

/// The model with its delay, as an experiment file's `[model]` takes it: a
/// continuous plant's `input_delay` in seconds (kept until `c2d`), a
/// discrete plant's `delay_samples` (appended as states now).
fn with_delay(
    continuous: fbilc::Result<ContinuousSs>,
    discrete: impl FnOnce(f64) -> fbilc::Result<DiscreteSs>,
    dt: Option<f64>,
    input_delay: f64,
    delay_samples: usize,
) -> PyResult<StateSpace> {
    let inner = match dt {
        None => {
            if delay_samples != 0 {
                return Err(PyValueError::new_err(
                    "delay_samples: a continuous model's delay is input_delay, in seconds",
                ));
            }
            if !(input_delay.is_finite() && input_delay >= 0.0) {
                return Err(PyValueError::new_err(format!(
                    "input_delay: must be finite and >= 0 seconds, got {input_delay}"
                )));
            }
            Model::Continuous(ok(continuous)?, input_delay)
        }
        Some(ts) => {
            if input_delay != 0.0 {
                return Err(PyValueError::new_err(
                    "input_delay: a discrete model's delay is delay_samples, in samples",
                ));
            }
            Model::Discrete(ok(
                discrete(ts).and_then(|p| p.with_input_delay(delay_samples))
            )?)
        }
    };
    Ok(StateSpace { inner })
}

/// `ss(A, B, C, D, dt)` with `B` a column, `C` a row and `D` 1 x 1 (SISO).
#[pyfunction]
#[pyo3(signature = (a, b, c, d, dt=None, input_delay=0.0, delay_samples=0))]
#[allow(clippy::too_many_arguments)] // the Python signature
pub(crate) fn _ss(
    a: PyReadonlyArray2<'_, f64>,
    b: PyReadonlyArray2<'_, f64>,
    c: PyReadonlyArray2<'_, f64>,
    d: PyReadonlyArray2<'_, f64>,
    dt: Option<f64>,
    input_delay: f64,
    delay_samples: usize,
) -> PyResult<StateSpace> {
    let (bs, cs, ds) = (
        b.as_array().shape().to_vec(),
        c.as_array().shape().to_vec(),
        d.as_array().shape().to_vec(),
    );
    if bs[1] != 1 || cs[0] != 1 || ds != [1, 1] {
        return Err(PyValueError::new_err(format!(
            "a StateSpace has one input and one output: B must be n x 1, C 1 x n and D 1 x 1, got \
             B {}x{}, C {}x{}, D {}x{} (fbilc.ss gives a MimoStateSpace for several)",
            bs[0], bs[1], cs[0], cs[1], ds[0], ds[1]
        )));
    }
    let a = rows_of(&a);
    let b: Vec<f64> = b.as_array().column(0).to_vec();
    let c: Vec<f64> = c.as_array().row(0).to_vec();
    let d = d.as_array()[[0, 0]];
    with_delay(
        ContinuousSs::new(&a, b.clone(), c.clone(), d),
        |ts| DiscreteSs::new(&a, b, c, d, ts),
        dt,
        input_delay,
        delay_samples,
    )
}

/// `tf(num, den, dt)`: coefficients highest power first (of `s`, or of `z`).
#[pyfunction]
#[pyo3(signature = (num, den, dt=None, input_delay=0.0, delay_samples=0))]
pub(crate) fn _tf(
    num: PyReadonlyArray1<'_, f64>,
    den: PyReadonlyArray1<'_, f64>,
    dt: Option<f64>,
    input_delay: f64,
    delay_samples: usize,
) -> PyResult<StateSpace> {
    let (num, den) = (slice(&num, "num")?, slice(&den, "den")?);
    with_delay(
        ContinuousSs::from_tf(num, den),
        |ts| DiscreteSs::from_tf(num, den, ts),
        dt,
        input_delay,
        delay_samples,
    )
}

/// Zero-order-hold discretisation at `Ts` (Padé-13 matrix exponential),
/// as `control.c2d(sys, Ts, method="zoh")`; an input delay becomes that many
/// samples of delay states (it must be a whole number of samples).
#[pyfunction]
#[allow(non_snake_case)]
pub(crate) fn c2d(sys: &StateSpace, Ts: f64) -> PyResult<StateSpace> {
    match &sys.inner {
        Model::Continuous(c, delay) => {
            let k = DiscreteSs::delay_in_samples(*delay, Ts)
                .map_err(|r| PyValueError::new_err(format!("input_delay: {r}")))?;
            Ok(StateSpace {
                inner: Model::Discrete(ok(c.c2d_zoh(Ts).and_then(|p| p.with_input_delay(k)))?),
            })
        }
        Model::Discrete(_) => Err(PyValueError::new_err("c2d: the model is already discrete")),
    }
}

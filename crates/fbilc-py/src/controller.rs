//! `fbilc.Controller`: any feedback controller (docs/laws.md): the paper's
//! PID (2.5), a filtered PID, a transfer function or a state space.

use crate::loops::Pid;
use crate::ok;
use fbilc::plant::{Controller as RustController, Discretisation, Domain, FilteredPid, PidForm};
use numpy::{PyArray1, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A feedback controller at sample time `Ts`; build one with
/// `Controller.pid`, `Controller.pid_filtered`, `Controller.tf` or
/// `Controller.ss`, and close a loop with `ClosedLoop(plant, controller)`.
#[pyclass(module = "fbilc", name = "Controller", frozen)]
#[derive(Clone)]
pub struct Controller {
    pub(crate) inner: RustController,
    pub(crate) ts: f64,
}

fn domain(domain: &str, discretisation: Option<&str>) -> PyResult<Domain> {
    let method = match discretisation.unwrap_or("tustin") {
        "zoh" => Discretisation::Zoh,
        "tustin" => Discretisation::Tustin,
        "backward_euler" => Discretisation::BackwardEuler,
        other => {
            return Err(PyValueError::new_err(format!(
            "discretisation: expected \"zoh\", \"tustin\" or \"backward_euler\", got \"{other}\""
        )))
        }
    };
    match (domain, discretisation) {
        ("continuous", _) => Ok(Domain::Continuous(method)),
        ("discrete", None) => Ok(Domain::Discrete),
        ("discrete", Some(_)) => Err(PyValueError::new_err(
            "discretisation: a discrete controller is not discretised",
        )),
        (other, _) => Err(PyValueError::new_err(format!(
            "domain: expected \"continuous\" or \"discrete\", got \"{other}\""
        ))),
    }
}

#[pymethods]
impl Controller {
    /// The paper's PID (2.5).
    #[staticmethod]
    #[allow(non_snake_case)]
    fn pid(kp: f64, ki: f64, kd: f64, Ts: f64) -> PyResult<Self> {
        let g = ok(fbilc::plant::PidGains::new(kp, ki, kd).check())?;
        ok(g.to_state_space(Ts))?;
        Ok(Self {
            inner: RustController::Pid(g),
            ts: Ts,
        })
    }
    /// A PID with a derivative filter `tf`: `form` is `"parallel"`
    /// (`kp + ki/s + kd s/(tf s + 1)`), `"standard"` (`ki = Ti`, `kd = Td`)
    /// or `"series"`; continuous (discretised) or `domain="discrete"`.
    #[staticmethod]
    #[allow(non_snake_case)]
    #[pyo3(signature = (kp, ki, kd, tf, Ts, form="parallel", domain="continuous", discretisation=None))]
    #[allow(clippy::too_many_arguments)]
    fn pid_filtered(
        kp: f64,
        ki: f64,
        kd: f64,
        tf: f64,
        Ts: f64,
        form: &str,
        domain: &str,
        discretisation: Option<&str>,
    ) -> PyResult<Self> {
        let form = match form {
            "parallel" => PidForm::Parallel,
            "series" => PidForm::Series,
            "standard" => PidForm::Standard,
            other => {
                return Err(PyValueError::new_err(format!(
                    "form: expected \"parallel\", \"series\" or \"standard\", got \"{other}\""
                )))
            }
        };
        let pid = FilteredPid {
            kp,
            ki,
            kd,
            tf,
            form,
        };
        let d = self::domain(domain, discretisation)?;
        Ok(Self {
            inner: ok(RustController::pid_filtered(pid, d, Ts))?,
            ts: Ts,
        })
    }
    /// `num / den` (highest power first), proper.
    #[staticmethod]
    #[allow(non_snake_case)]
    #[pyo3(signature = (num, den, Ts, domain="continuous", discretisation=None))]
    fn tf(
        num: Vec<f64>,
        den: Vec<f64>,
        Ts: f64,
        domain: &str,
        discretisation: Option<&str>,
    ) -> PyResult<Self> {
        let d = self::domain(domain, discretisation)?;
        Ok(Self {
            inner: ok(RustController::transfer_function(&num, &den, d, Ts))?,
            ts: Ts,
        })
    }
    /// `(A, B, C, D)` as 2-D arrays or nested lists (B a column, C a row,
    /// D 1 x 1).
    #[staticmethod]
    #[allow(non_snake_case)]
    #[pyo3(signature = (A, B, C, D, Ts, domain="continuous", discretisation=None))]
    #[allow(clippy::too_many_arguments)]
    fn ss(
        A: Vec<Vec<f64>>,
        B: Vec<Vec<f64>>,
        C: Vec<Vec<f64>>,
        D: Vec<Vec<f64>>,
        Ts: f64,
        domain: &str,
        discretisation: Option<&str>,
    ) -> PyResult<Self> {
        let d = self::domain(domain, discretisation)?;
        let b: Vec<f64> = B.concat();
        let c: Vec<f64> = C.concat();
        let dd: Vec<f64> = D.concat();
        if dd.len() != 1 {
            return Err(PyValueError::new_err(format!(
                "D: a SISO controller's D is 1 x 1, got {} entries",
                dd.len()
            )));
        }
        Ok(Self {
            inner: ok(RustController::state_space(&A, b, c, dd[0], d, Ts))?,
            ts: Ts,
        })
    }
    /// The sampled controller's impulse response `h(0..n)` (`h(0) = D`).
    fn impulse<'py>(&self, py: Python<'py>, n: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(ok(self.inner.discrete(self.ts))?.markov(n).to_pyarray(py))
    }
    #[getter(Ts)]
    fn ts(&self) -> f64 {
        self.ts
    }
    fn __repr__(&self) -> String {
        format!(
            "fbilc.Controller({}, Ts={})",
            self.inner.describe(),
            self.ts
        )
    }
}

/// A `Pid` or a `Controller`, as `ClosedLoop` takes it.
pub(crate) fn controller_of(c: &Bound<'_, PyAny>) -> PyResult<(RustController, f64)> {
    if let Ok(p) = c.cast::<Pid>() {
        let p = p.get();
        return Ok((RustController::Pid(p.gains), p.ts));
    }
    if let Ok(k) = c.cast::<Controller>() {
        let k = k.get();
        return Ok((k.inner.clone(), k.ts));
    }
    Err(PyValueError::new_err(
        "controller: expected a fbilc.Pid or a fbilc.Controller",
    ))
}

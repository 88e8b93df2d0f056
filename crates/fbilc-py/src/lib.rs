//! `fbilc._fbilc`: the compiled half of the Python package `fbilc`.
//!
//! Every function here is a thin face over the `fbilc` library: arrays come
//! in as read-only float64 numpy views (the Python layer makes them
//! contiguous float64, copying only when the caller's array is not), errors
//! become Python exceptions carrying the library's message. The pure-Python
//! layer (`python/fbilc/__init__.py`) adds python-control-style names and
//! duck typing.

mod controller;
mod fits;
mod identify;
mod laws;
mod learning;
mod loops;
mod mimo;
mod systems;

use fits::{fit_feedforward, fit_pid, fit_pid_constrained, fit_pid_loop, Feedforward};
use learning::{_run_ilc, Noilc};
use loops::{Pid, PyClosedLoop, Record};
use systems::{_ss, _tf, c2d, StateSpace};

use fbilc::plant::rms;
use numpy::PyReadonlyArray1;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;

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
pub(crate) fn py_err(e: fbilc::Error) -> PyErr {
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

pub(crate) fn ok<T>(r: fbilc::Result<T>) -> PyResult<T> {
    r.map_err(py_err)
}

pub(crate) fn slice<'a>(a: &'a PyReadonlyArray1<'_, f64>, what: &str) -> PyResult<&'a [f64]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{what}: the array must be contiguous")))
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
    m.add_class::<controller::Controller>()?;
    m.add_class::<laws::PyLaw>()?;
    m.add_class::<Record>()?;
    m.add_class::<PyClosedLoop>()?;
    m.add_class::<Noilc>()?;
    m.add_class::<Feedforward>()?;
    m.add_class::<mimo::MimoStateSpace>()?;
    m.add_class::<mimo::PyDecentralisedLoop>()?;
    m.add_class::<mimo::PyMimoNoilc>()?;
    m.add_function(wrap_pyfunction!(mimo::_mimo_ss, m)?)?;
    m.add_function(wrap_pyfunction!(mimo::_mimo_tf, m)?)?;
    m.add_function(wrap_pyfunction!(mimo::fit_decentralised, m)?)?;
    m.add_function(wrap_pyfunction!(_ss, m)?)?;
    m.add_function(wrap_pyfunction!(_tf, m)?)?;
    m.add_function(wrap_pyfunction!(c2d, m)?)?;
    m.add_function(wrap_pyfunction!(laws::_run_law, m)?)?;
    m.add_function(wrap_pyfunction!(_run_ilc, m)?)?;
    m.add_function(wrap_pyfunction!(fit_pid, m)?)?;
    m.add_function(wrap_pyfunction!(fit_pid_constrained, m)?)?;
    m.add_function(wrap_pyfunction!(fit_pid_loop, m)?)?;
    m.add_function(wrap_pyfunction!(fit_feedforward, m)?)?;
    m.add_function(wrap_pyfunction!(_run_experiment_json, m)?)?;
    m.add_function(wrap_pyfunction!(rmse, m)?)?;
    m.add_function(wrap_pyfunction!(identify::excitation, m)?)?;
    m.add_function(wrap_pyfunction!(identify::_identify_plant, m)?)?;
    Ok(())
}

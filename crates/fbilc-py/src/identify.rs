//! `model = "identified"` from Python: the excitation fbilc designs and
//! the plant identified from its trials ([`fbilc::ilc::excite`]).

use crate::ok;
use crate::systems::{Model, StateSpace};
use fbilc::ilc::excite;
use numpy::{PyReadonlyArray1, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `n` samples of a seeded `+-amplitude` PRBS (the CLI's excitation).
#[pyfunction]
#[pyo3(signature = (n, amplitude, seed=0))]
pub(crate) fn excitation<'py>(
    py: Python<'py>,
    n: usize,
    amplitude: f64,
    seed: u64,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    Ok(ok(excite::excitation(n, amplitude, seed))?.to_pyarray(py))
}

/// The plant from trials `(u(0..N), y(0..N))` that start at rest: its taps,
/// their uncertainty, and the realisation with its delay as a discrete
/// `StateSpace` at `dt`.
#[pyfunction]
#[pyo3(signature = (u, y, dt, taps=1000))]
pub(crate) fn _identify_plant<'py>(
    py: Python<'py>,
    u: Vec<PyReadonlyArray1<'py, f64>>,
    y: Vec<PyReadonlyArray1<'py, f64>>,
    dt: f64,
    taps: usize,
) -> PyResult<Bound<'py, PyDict>> {
    if u.len() != y.len() || u.is_empty() {
        return Err(PyValueError::new_err(format!(
            "u and y: one array each per trial, got {} and {}",
            u.len(),
            y.len()
        )));
    }
    let u: Vec<Vec<f64>> = u.iter().map(|a| a.as_array().to_vec()).collect();
    let y: Vec<Vec<f64>> = y.iter().map(|a| a.as_array().to_vec()).collect();
    let trials: Vec<(&[f64], &[f64])> = u
        .iter()
        .zip(&y)
        .map(|(u, y)| (u.as_slice(), y.as_slice()))
        .collect();
    let id = ok(excite::identify_plant(&trials, taps))?
        .ok_or_else(|| PyValueError::new_err("u: the trials carried no input"))?;
    let r = ok(excite::realise(&id.markov, &id.std, dt))?;
    let plant = ok(r.model.clone().with_input_delay(r.delay))?;
    let d = PyDict::new(py);
    d.set_item("markov", id.markov.to_pyarray(py))?;
    d.set_item("uncertainty", id.std.to_pyarray(py))?;
    d.set_item("taps", id.order)?;
    d.set_item("fit", id.fit)?;
    d.set_item("order", r.order)?;
    d.set_item("delay_samples", r.delay)?;
    d.set_item("misfit", r.misfit)?;
    d.set_item(
        "plant",
        StateSpace {
            inner: Model::Discrete(plant),
        },
    )?;
    Ok(d)
}

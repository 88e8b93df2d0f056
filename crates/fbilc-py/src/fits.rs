//! Algorithm 2 (the literal and the constrained PID fit) and the learned feedforward F.

use crate::loops::Pid;
use crate::systems::StateSpace;
use crate::{ok, slice};
use fbilc::plant::PidGains;
use numpy::{PyArray1, PyReadonlyArray1, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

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
pub(crate) fn fit_pid<'py>(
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
pub(crate) fn fit_pid_constrained<'py>(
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
    pub(crate) ff: fbilc::fit::feedforward::LearnedFeedforward,
    pub(crate) warnings: Vec<String>,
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
pub(crate) fn fit_feedforward(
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

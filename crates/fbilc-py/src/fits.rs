//! Algorithm 2 (the literal and the constrained PID fit) and the learned feedforward F.

use crate::loops::{Pid, PyClosedLoop, Record};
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
#[pyo3(signature = (plant, u, e, initial, rho_max=None, gain_margin_min=None, phase_margin_min_deg=None, nonnegative_gains=false))]
#[allow(clippy::too_many_arguments)] // the Python signature
pub(crate) fn fit_pid_constrained<'py>(
    py: Python<'py>,
    plant: &StateSpace,
    u: PyReadonlyArray1<'_, f64>,
    e: PyReadonlyArray1<'_, f64>,
    initial: &Pid,
    rho_max: Option<f64>,
    gain_margin_min: Option<f64>,
    phase_margin_min_deg: Option<f64>,
    nonnegative_gains: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let p = plant.discrete("fit_pid_constrained")?;
    let c = fbilc::fit::FitConstraints {
        rho_max: rho_max.unwrap_or(fbilc::fit::FitConstraints::default().rho_max),
        gain_margin_min,
        phase_margin_min_deg,
        nonnegative_gains,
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
    margins_into(&d, p, f.pid.gains)?;
    Ok(d)
}

/// Algorithm 2 over `loop`'s PID family (the paper's PID, or a filtered PID
/// with the loop's `tf` and discretisation, [`fbilc::plant::PidFamily`]):
/// the literal fit, or with `constrained` the fit under the spectral radius
/// and optional margins, from the loop's own gains.
#[pyfunction]
#[pyo3(signature = (r#loop, u, e, constrained=false, rho_max=None, gain_margin_min=None, phase_margin_min_deg=None, nonnegative_gains=false))]
#[allow(clippy::too_many_arguments)] // the Python signature
pub(crate) fn fit_pid_loop<'py>(
    py: Python<'py>,
    r#loop: &PyClosedLoop,
    u: PyReadonlyArray1<'_, f64>,
    e: PyReadonlyArray1<'_, f64>,
    constrained: bool,
    rho_max: Option<f64>,
    gain_margin_min: Option<f64>,
    phase_margin_min_deg: Option<f64>,
    nonnegative_gains: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let base = &r#loop.cl;
    let (u, e) = (slice(&u, "u")?, slice(&e, "e")?);
    let family = ok(base.pid_family())?.ok_or_else(|| {
        PyValueError::new_err(format!(
            "fit_pid_loop: {} (the controller: {})",
            fbilc::fit::FEEDFORWARD_ONLY,
            base.controller().describe()
        ))
    })?;
    let fit = if constrained {
        let c = fbilc::fit::FitConstraints {
            rho_max: rho_max.unwrap_or(fbilc::fit::FitConstraints::default().rho_max),
            gain_margin_min,
            phase_margin_min_deg,
            nonnegative_gains,
        };
        let initial = base
            .family_gains()
            .expect("a loop with a PID family has its gains");
        let f = ok(fbilc::fit::fit_pid_constrained_on(
            base,
            u,
            e,
            initial,
            &c,
            &fbilc::fit::FitOptions::default(),
        ))?;
        f.fit
    } else {
        ok(fbilc::fit::fit_pid_on(base, u, e))?
    };
    let cl = ok(base.with_gains(fit.gains))?;
    let d = gains_dict(py, fit.gains)?;
    d.set_item("controller", family.describe())?;
    d.set_item("relative_residual", fit.relative_residual)?;
    d.set_item("cond_phi", fit.cond_phi)?;
    d.set_item("max_pole_radius", ok(cl.max_pole_radius())?)?;
    Ok(d)
}

/// The margins of the loop `plant` x `gains` into `d`, from
/// `ClosedLoop.margins`' tuple: `gain_margin`, `phase_margin_deg` (inf
/// without a crossover), `sensitivity_peak` (Ms) and the crossover
/// frequencies (rad/s; nan without a crossover).
fn margins_into(
    d: &Bound<'_, PyDict>,
    plant: &fbilc::plant::DiscreteSs,
    gains: PidGains,
) -> PyResult<()> {
    let (gm, pm, sm, wpc, wgc, _) = crate::loops::margins_of(plant, gains)?;
    d.set_item("gain_margin", gm)?;
    d.set_item("phase_margin_deg", pm)?;
    d.set_item("sensitivity_peak", 1.0 / sm)?;
    d.set_item("phase_crossover", wpc)?;
    d.set_item("gain_crossover", wgc)?;
    Ok(())
}

/// The learned feedforward `F` ([`fbilc::fit::feedforward`]).
#[pyclass(module = "fbilc", name = "Feedforward", frozen)]
pub struct Feedforward {
    pub(crate) ff: fbilc::fit::feedforward::LearnedFeedforward,
    pub(crate) warnings: Vec<String>,
    pub(crate) two_dof_rmse: Option<f64>,
    pub(crate) pid_rmse: Option<f64>,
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
    /// Largest pole modulus (0 without poles).
    #[getter]
    fn max_pole_radius(&self) -> f64 {
        self.ff.max_pole_radius
    }
    /// The poles, decreasing modulus (empty for an FIR or derivative `F`).
    fn poles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<numpy::Complex64>> {
        let v: Vec<numpy::Complex64> = self
            .ff
            .poles
            .iter()
            .map(|z| numpy::Complex64::new(z.re, z.im))
            .collect();
        v.to_pyarray(py)
    }
    /// The least damping ratio of its poles (1 without poles).
    #[getter]
    fn min_damping(&self) -> f64 {
        self.ff.min_damping()
    }
    /// RMSE of `F + PID` on the record's reference through the loop
    /// (`None`: diverged).
    #[getter]
    fn two_dof_rmse(&self) -> Option<f64> {
        self.two_dof_rmse
    }
    /// RMSE of the loop's PID alone there (`None`: diverged).
    #[getter]
    fn pid_rmse(&self) -> Option<f64> {
        self.pid_rmse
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
            "fbilc.Feedforward({} from {} data, {})",
            self.structure(),
            self.data(),
            self.ff.describe_poles()
        )
    }
}

/// Fits `F` to a trial `record` of `loop` as the CLI does
/// ([`fbilc::experiment::fit_feedforward_on_loop`]): the relative degree and
/// the sample time from the loop, `data = "auto"` fits both sources and
/// keeps the better 2-DOF controller on the record's reference.
#[pyfunction]
#[pyo3(signature = (record, r#loop, data="auto", rho_max=None, zeta_min=None))]
pub(crate) fn fit_feedforward(
    record: &Record,
    r#loop: &PyClosedLoop,
    data: &str,
    rho_max: Option<f64>,
    zeta_min: Option<f64>,
) -> PyResult<Feedforward> {
    use fbilc::fit::feedforward::{FeedforwardSettings, FitData, TrialData};
    let data = match data {
        "auto" => None,
        "measured" => Some(FitData::Measured),
        "reference" => Some(FitData::Reference),
        other => {
            return Err(PyValueError::new_err(format!(
                "data: expected \"auto\", \"measured\" or \"reference\", got \"{other}\""
            )))
        }
    };
    let d = FeedforwardSettings::default();
    let rec = &record.rec;
    if rec.diverged_at.is_some() {
        return Err(PyValueError::new_err(
            "record: the trial diverged; F is fitted to a whole trial",
        ));
    }
    let f = ok(fbilc::experiment::fit_feedforward_on_loop(
        &r#loop.cl,
        &TrialData {
            y_d: &rec.y_d,
            y: &rec.y_measured,
            u: &rec.u,
            u_ff: &rec.u_ff,
            ts: rec.ts,
        },
        &FeedforwardSettings {
            data,
            rho_max: rho_max.unwrap_or(d.rho_max),
            zeta_min: zeta_min.unwrap_or(d.zeta_min),
            ..d
        },
    ))?;
    let warnings = f
        .fit
        .warnings
        .iter()
        .map(|w| w.to_string())
        .chain(f.warnings.iter().map(|w| w.to_string()))
        .collect();
    Ok(Feedforward {
        ff: f.fit.feedforward,
        warnings,
        two_dof_rmse: f.two_dof_rmse,
        pid_rmse: f.pid_rmse,
    })
}

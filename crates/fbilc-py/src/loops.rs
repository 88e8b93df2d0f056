//! The PID, one trial's `Record` and the `ClosedLoop`.

use crate::systems::StateSpace;
use crate::{ok, slice};
use fbilc::plant::{ClosedLoop, Disturbances, TrialRecord};
use fbilc::plant::{Pid as RustPid, PidGains};
use numpy::{PyArray1, PyReadonlyArray1, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A discrete PID controller, run exactly as a drive runs it ((2.2)/(2.5)
/// in docs/theory.md): `u_fb(t) = Kp e(t) + Ki Ts sum e + (Kd/Ts) (e(t) - e(t-1))`.
#[pyclass(module = "fbilc", name = "Pid", frozen)]
#[derive(Clone, Copy)]
pub struct Pid {
    pub(crate) gains: PidGains,
    pub(crate) ts: f64,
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

/// Everything that happened in one simulated (or logged) trial, sample by
/// sample, `t = 0..N`: each signal has `N + 1` entries.
#[pyclass(module = "fbilc", name = "Record", frozen)]
pub struct Record {
    pub(crate) rec: TrialRecord,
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
    u_ff: "Feedforward as applied, `N + 1` entries (`u_ff(N) = u_ff(N-1)`, held as a drive holds its last set-point); `simulate` and the learner take it back as is.",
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

/// A discrete plant with its PID in the loop (and optionally a limited
/// drive): what a trial runs on, the feedforward added to the PID's output.
#[pyclass(module = "fbilc", name = "ClosedLoop", frozen)]
pub struct PyClosedLoop {
    pub(crate) cl: ClosedLoop,
}

#[pymethods]
impl PyClosedLoop {
    /// With `u_min` and `u_max` the drive limits the total input (and
    /// `rate_max`, per second, its steps); `anti_windup` is `"none"`,
    /// `"clamping"` or `"back_calculation"` (with `tracking_time`, seconds).
    /// `controller` is a `Pid` or any `Controller`; `feedback` is
    /// `"sampled"` (the controller runs at `Ts`) or `"continuous"` (a
    /// continuous plant and controller, the loop ZOH-sampled at `Ts`);
    /// `injection` is `"input"` (`u = u_ff + C e`) or `"reference"` (the
    /// learned signal added to the setpoint, `u = C (y_d + a - y)`).
    #[new]
    #[pyo3(signature = (plant, controller, u_min=None, u_max=None, rate_max=None, anti_windup="none", tracking_time=None, feedback="sampled", injection="input"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        plant: &StateSpace,
        controller: &Bound<'_, PyAny>,
        u_min: Option<f64>,
        u_max: Option<f64>,
        rate_max: Option<f64>,
        anti_windup: &str,
        tracking_time: Option<f64>,
        feedback: &str,
        injection: &str,
    ) -> PyResult<Self> {
        use fbilc::plant::closed_loop::Injection;
        use fbilc::plant::{Actuator, AntiWindup};
        let (controller, ts) = crate::controller::controller_of(controller)?;
        let injection = match injection {
            "input" => Injection::Input,
            "reference" => Injection::Reference,
            other => {
                return Err(PyValueError::new_err(format!(
                    "injection: expected \"input\" or \"reference\", got \"{other}\""
                )))
            }
        };
        let (p, continuous) = match (feedback, &plant.inner) {
            ("sampled", _) => (plant.discrete("ClosedLoop")?.clone(), None),
            ("continuous", crate::systems::Model::Continuous(c, delay)) if *delay == 0.0 => {
                (ok(c.c2d_zoh(ts))?, Some(c.clone()))
            }
            ("continuous", _) => {
                return Err(PyValueError::new_err(
                    "feedback: \"continuous\" needs a continuous plant without input delay",
                ))
            }
            (other, _) => {
                return Err(PyValueError::new_err(format!(
                    "feedback: expected \"sampled\" or \"continuous\", got \"{other}\""
                )))
            }
        };
        ok(p.check_same_ts(ts))?;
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
        let cl = ok(ClosedLoop::with_controller(p, controller))?.with_injection(injection);
        let cl = match continuous {
            Some(c) => ok(cl.with_continuous_feedback(c))?,
            None => cl,
        };
        Ok(PyClosedLoop {
            cl: ok(cl.with_actuator(actuator))?,
        })
    }
    /// The closed loop's poles, decreasing modulus (the roots of (4.4)).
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
        Ok(margins_tuple(&ok(self.cl.margins())?))
    }
    /// Runs one trial: the reference `y_d(0..N)` (N + 1 samples) and the
    /// feedforward `u_ff(0..N-1)` (N samples, or a `Record`'s N + 1; default
    /// zero).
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

/// `(gm, pm, sm, wpc, wgc, wms)` of `plant` x `gains` in
/// `control.stability_margins`' order and convention (inf without a
/// crossover, nan frequencies, `sm = 1 / Ms`).
pub(crate) fn margins_of(
    plant: &fbilc::plant::DiscreteSs,
    gains: PidGains,
) -> PyResult<(f64, f64, f64, f64, f64, f64)> {
    Ok(margins_tuple(&ok(fbilc::plant::freq::margins(
        plant, gains,
    ))?))
}

/// [`margins_of`]'s tuple from computed margins.
pub(crate) fn margins_tuple(m: &fbilc::plant::freq::Margins) -> (f64, f64, f64, f64, f64, f64) {
    (
        m.gain_margin.unwrap_or(f64::INFINITY),
        m.phase_margin_deg.unwrap_or(f64::INFINITY),
        1.0 / m.sensitivity_peak,
        m.phase_crossover.unwrap_or(f64::NAN),
        m.gain_crossover.unwrap_or(f64::NAN),
        m.sensitivity_peak_omega,
    )
}

//! The classic ILC laws as learners (docs/laws.md): `fbilc.Heuristic`,
//! `fbilc.Gradient` and `fbilc.ModelFree` in the Python package wrap
//! [`Law`], and `run_ilc` runs them as `fbilc run` does.

use crate::loops::{PyClosedLoop, Record};
use crate::{ok, slice};
use fbilc::ilc::laws::filters::QFilterSpec;
use fbilc::ilc::laws::{
    check_law, lifted_iteration, run_law, LFilterSpec, Law, LIFTED_ANALYSIS_MAX,
};
use fbilc::ilc::{build_learner, Backend, NoilcLearner, NoilcWeights, SimulatedPlant};
use fbilc::plant::ClosedLoop;
use numpy::{PyReadonlyArray1, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A classic law built on a loop for one reference.
#[pyclass(module = "fbilc", name = "_Law", frozen)]
pub struct PyLaw {
    law: Law,
    learner: NoilcLearner,
    cl: ClosedLoop,
    y_d: Vec<f64>,
}

fn number(d: &Bound<'_, PyDict>, key: &str, what: &str) -> PyResult<f64> {
    d.get_item(key)?
        .ok_or_else(|| PyValueError::new_err(format!("{what}.{key}: missing")))?
        .extract::<f64>()
        .map_err(|_| PyValueError::new_err(format!("{what}.{key}: expected a number")))
}

fn kind(d: &Bound<'_, PyDict>, what: &str) -> PyResult<String> {
    d.get_item("kind")?
        .ok_or_else(|| PyValueError::new_err(format!("{what}.kind: missing")))?
        .extract::<String>()
        .map_err(|_| PyValueError::new_err(format!("{what}.kind: expected a string")))
}

/// `q_filter` as the experiment file's `[learning] q_filter` table.
fn q_filter(d: Option<&Bound<'_, PyDict>>) -> PyResult<QFilterSpec> {
    let Some(d) = d else {
        return Ok(QFilterSpec::None);
    };
    Ok(match kind(d, "q_filter")?.as_str() {
        "none" => QFilterSpec::None,
        "first_order" => QFilterSpec::FirstOrder {
            tau: number(d, "tau", "q_filter")?,
        },
        "butterworth" => {
            let order = number(d, "order", "q_filter")?;
            if !(order.fract() == 0.0 && (1.0..=8.0).contains(&order)) {
                return Err(PyValueError::new_err(format!(
                    "q_filter.order: a whole number from 1 to 8, got {order}"
                )));
            }
            QFilterSpec::Butterworth {
                order: order as usize,
                cutoff_hz: number(d, "cutoff_hz", "q_filter")?,
            }
        }
        other => {
            return Err(PyValueError::new_err(format!(
            "q_filter.kind: expected \"none\", \"first_order\" or \"butterworth\", got \"{other}\""
        )))
        }
    })
}

/// `l_filter` as `[learning] l_filter`.
fn l_filter(d: &Bound<'_, PyDict>) -> PyResult<LFilterSpec> {
    Ok(match kind(d, "l_filter")?.as_str() {
        "inverse" => LFilterSpec::Inverse {
            gain: number(d, "gain", "l_filter")?,
        },
        "pd" => LFilterSpec::Pd {
            kp: number(d, "kp", "l_filter")?,
            kd: number(d, "kd", "l_filter")?,
        },
        other => {
            return Err(PyValueError::new_err(format!(
                "l_filter.kind: expected \"inverse\" or \"pd\", got \"{other}\""
            )))
        }
    })
}

#[pymethods]
impl PyLaw {
    /// `kind` is `"heuristic"` (with `q_filter`, `l_filter` dicts as the
    /// experiment file's tables), `"gradient"` (`step`) or `"model_free"`
    /// (`alpha`, `step`).
    #[new]
    #[pyo3(signature = (r#loop, y_d, kind, q_filter=None, l_filter=None, step=None, alpha=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        r#loop: &PyClosedLoop,
        y_d: PyReadonlyArray1<'_, f64>,
        kind: &str,
        q_filter: Option<&Bound<'_, PyDict>>,
        l_filter: Option<&Bound<'_, PyDict>>,
        step: Option<f64>,
        alpha: Option<f64>,
    ) -> PyResult<Self> {
        let need = |v: Option<f64>, key: &str| {
            v.ok_or_else(|| PyValueError::new_err(format!("{key}: required by law {kind}")))
        };
        let law = match kind {
            "heuristic" => Law::Heuristic {
                q: self::q_filter(q_filter)?,
                l: match l_filter {
                    Some(d) => self::l_filter(d)?,
                    None => {
                        return Err(PyValueError::new_err("l_filter: required by law heuristic"))
                    }
                },
            },
            "gradient" => Law::Gradient {
                step: need(step, "step")?,
            },
            "model_free" => Law::ModelFree {
                alpha: need(alpha, "alpha")?,
                step: need(step, "step")?,
            },
            other => {
                return Err(PyValueError::new_err(format!(
                    "law: expected \"heuristic\", \"gradient\" or \"model_free\", got \"{other}\""
                )))
            }
        };
        let y_d = slice(&y_d, "y_d")?.to_vec();
        let cl = r#loop.cl.linear();
        let n = y_d.len().saturating_sub(1);
        ok(check_law(&cl, n, &law))?;
        let learner = ok(build_learner(
            Backend::Auto,
            &cl,
            &y_d,
            &NoilcWeights::default(),
            None,
        ))?;
        Ok(Self {
            law,
            learner,
            cl,
            y_d,
        })
    }

    /// The law's convergence on its model before trial 0: `{"law",
    /// "lifted_norm", "spectral_radius", "frequency_sup", "monotone"}`
    /// (`None` above 2000 samples).
    fn convergence<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let n = self.y_d.len() - 1;
        if n > LIFTED_ANALYSIS_MAX {
            return Ok(None);
        }
        let c = ok(lifted_iteration(&self.cl, n, &self.law))?;
        let d = PyDict::new(py);
        d.set_item("law", c.law)?;
        d.set_item("lifted_norm", c.lifted_norm)?;
        d.set_item("spectral_radius", c.spectral_radius)?;
        d.set_item("frequency_sup", c.frequency_sup)?;
        d.set_item("monotone", c.monotone)?;
        Ok(Some(d))
    }
}

/// `run_ilc` with a law: trials 0..=`trials` on the simulated `plant`.
#[pyfunction]
#[pyo3(signature = (learner, plant, trials, u0=None))]
pub(crate) fn _run_law<'py>(
    py: Python<'py>,
    learner: &PyLaw,
    plant: &Bound<'py, PyAny>,
    trials: usize,
    u0: Option<PyReadonlyArray1<'_, f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let Ok(cl) = plant.cast::<PyClosedLoop>() else {
        return Err(PyValueError::new_err(
            "plant: the laws run on a fbilc.ClosedLoop (the model-free law's extra rollouts run \
             on it); a rig callable learns with Noilc",
        ));
    };
    ok(fbilc::error::check_trials(trials))?;
    let n = learner.y_d.len() - 1;
    let u0 = match &u0 {
        Some(u) => slice(u, "u0")?.to_vec(),
        None => vec![0.0; n],
    };
    let actual = cl.get().cl.clone();
    let mut rig = ok(SimulatedPlant::new(actual.clone(), learner.y_d.clone()))?;
    let (sol, outcome) = ok(run_law(
        &learner.law,
        &learner.learner,
        &learner.cl,
        &actual,
        &learner.y_d,
        &mut rig,
        u0,
        trials,
        &mut (),
    ))?;
    let d = PyDict::new(py);
    let rmse: Vec<f64> = sol.stats.iter().map(|s| s.rmse).collect();
    d.set_item("rmse", rmse.to_pyarray(py))?;
    let norms: Vec<f64> = rmse.iter().map(|r| r * ((n + 1) as f64).sqrt()).collect();
    d.set_item("error_norm", norms.to_pyarray(py))?;
    d.set_item("plant_runs", outcome.plant_runs)?;
    d.set_item("notes", outcome.notes)?;
    d.set_item("next_u_ff", sol.next_u_ff.to_pyarray(py))?;
    d.set_item("first", Record { rec: sol.first })?;
    d.set_item("last", Record { rec: sol.last })?;
    Ok(d)
}

//! `[controller]` of an experiment with several axes (docs/mimo.md): one
//! SISO controller per axis, a table per input name with any one-axis
//! `[controller]` kind (`[controller.f1] kind = "pid_filtered" ...`), or one
//! full MIMO LTI controller from every error to every input
//! (`[controller] kind = "state_space"` or `"transfer_function"`).

use super::controller::ControllerSpec;
use anyhow::{anyhow, bail, Context, Result};
use fbilc::ilc::mimo::controller::MimoController;
use fbilc::plant::mimo::MimoSs;
use fbilc::plant::Controller;
use serde::Deserialize;

/// A full controller: `(A, B, C, D)` from the `p` errors (in `outputs`
/// order) to the `m` inputs, or a transfer-function matrix (entry `(i, j)`
/// from error `j` to input `i`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FullSpec {
    kind: String,
    a: Option<Vec<Vec<f64>>>,
    b: Option<Vec<Vec<f64>>>,
    c: Option<Vec<Vec<f64>>>,
    d: Option<Vec<Vec<f64>>>,
    num: Option<Vec<Vec<Vec<f64>>>>,
    den: Option<Vec<Vec<Vec<f64>>>>,
    /// `continuous` (default, as on one axis) or `discrete`.
    domain: Option<String>,
    /// `tustin` (default, as on one axis) or `zoh`.
    discretisation: Option<String>,
}

/// The controller and a line describing it (inputs by name).
pub(super) fn build(
    v: &toml::Value,
    outputs: &[String],
    inputs: &[String],
    ts: f64,
) -> Result<(MimoController, String)> {
    let toml::Value::Table(t) = v else {
        bail!("[controller]: expected a table");
    };
    if t.contains_key("kind") {
        let spec: FullSpec = v.clone().try_into().context("[controller]")?;
        return full(&spec, outputs.len(), inputs.len(), ts);
    }
    for k in t.keys() {
        if !inputs.contains(k) {
            bail!(
                "[controller.{k}]: `{k}` is not an input; give a table per input ({}), or one \
                 full controller with kind = \"state_space\" or \"transfer_function\"",
                inputs.join(", ")
            );
        }
    }
    let mut axes = Vec::with_capacity(inputs.len());
    let mut described = Vec::new();
    for name in inputs {
        let key = format!("controller.{name}");
        let spec: ControllerSpec = t
            .get(name)
            .ok_or_else(|| anyhow!("[{key}]: required: one controller per input"))?
            .clone()
            .try_into()
            .with_context(|| format!("[{key}]"))?;
        let c = match spec.build(ts).with_context(|| format!("[{key}]"))? {
            Some(c) => c,
            None => Controller::Pid(spec.pid_gains().expect("kind = \"pid\"")),
        };
        described.push(format!("{name}: {}", c.describe()));
        axes.push(c);
    }
    Ok((MimoController::PerAxis(axes), described.join("; ")))
}

fn full(spec: &FullSpec, p: usize, m: usize, ts: f64) -> Result<(MimoController, String)> {
    let at = |e: fbilc::Error| anyhow!("[controller]: {e}");
    let discrete = match spec.domain.as_deref() {
        None | Some("continuous") => false,
        Some("discrete") => true,
        Some(other) => bail!("controller.domain: `{other}`; expected continuous or discrete"),
    };
    let method = match (spec.discretisation.as_deref(), discrete) {
        (Some(_), true) => bail!(
            "controller.discretisation: a discrete controller is not discretised; remove \
             discretisation or use domain = \"continuous\""
        ),
        (None | Some("tustin"), false) => "tustin",
        (Some("zoh"), false) => "zoh",
        (Some(other), false) => bail!(
            "controller.discretisation: `{other}`; a full MIMO controller is discretised by \
             tustin (default) or zoh"
        ),
        (None, true) => "",
    };
    let sampled = if discrete { Some(ts) } else { None };
    let sys = match spec.kind.as_str() {
        "state_space" => {
            if spec.num.is_some() || spec.den.is_some() {
                bail!("controller.num, den: not used with kind = \"state_space\"");
            }
            let need = |k: &str, v: &Option<Vec<Vec<f64>>>| {
                v.clone()
                    .ok_or_else(|| anyhow!("controller.{k}: required with kind = \"state_space\""))
            };
            let (a, b, c) = (
                need("a", &spec.a)?,
                need("b", &spec.b)?,
                need("c", &spec.c)?,
            );
            let cols = b.first().map_or(0, Vec::len);
            let d = spec
                .d
                .clone()
                .unwrap_or_else(|| vec![vec![0.0; cols]; c.len()]);
            MimoSs::new(&a, &b, &c, &d, sampled).map_err(at)?
        }
        "transfer_function" => {
            let (Some(num), Some(den)) = (&spec.num, &spec.den) else {
                bail!("[controller]: num and den are required with kind = \"transfer_function\"");
            };
            if spec.a.is_some() || spec.b.is_some() || spec.c.is_some() || spec.d.is_some() {
                bail!("controller.a, b, c, d: not used with kind = \"transfer_function\"");
            }
            MimoSs::from_proper_tf_matrix(num, den, sampled).map_err(at)?
        }
        other => bail!(
            "controller.kind: `{other}` is not a full MIMO controller; expected state_space or \
             transfer_function (or a table per input for one controller per axis)"
        ),
    };
    let sys = match method {
        "tustin" => sys.c2d_tustin(ts).map_err(at)?,
        "zoh" => sys.c2d_zoh(ts).map_err(at)?,
        _ => sys,
    };
    if (sys.inputs(), sys.outputs()) != (p, m) {
        bail!(
            "[controller]: a full controller maps the {p} errors to the {m} inputs: b must have \
             {p} columns and c {m} rows (num/den {m} rows of {p} entries); it has {} inputs and \
             {} outputs",
            sys.inputs(),
            sys.outputs()
        );
    }
    let how = if discrete {
        format!("discrete, Ts = {ts} s")
    } else {
        format!("continuous, {method} at Ts = {ts} s")
    };
    let line = format!(
        "a full MIMO {} controller ({how}), order {}",
        spec.kind.replace('_', "-"),
        sys.order()
    );
    Ok((MimoController::Full(Box::new(sys)), line))
}

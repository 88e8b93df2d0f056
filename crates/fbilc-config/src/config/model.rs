//! `[model]` and `[actual_model]`: a built-in model, discrete or continuous
//! matrices in python-control's shapes, or a transfer function.

use super::errors::model_at;
use super::values::{number, numbers};
use anyhow::{anyhow, bail, Result};
use fbilc::plant::{dc_motor, ContinuousSs, DiscreteSs};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ModelSpec {
    /// `name = "dc_motor_printed_5_3" | "dc_motor_table1_zoh"`.
    Builtin { name: String },
    /// Discrete matrices and their sample time. `b` a flat vector or a
    /// column (`[[b1], [b2]]`), `c` flat or a row (`[[c1, c2]]`), `d` a
    /// number or `[[d]]`: the shapes python-control and MATLAB use.
    Discrete {
        a: toml::Value,
        b: toml::Value,
        c: toml::Value,
        d: Option<toml::Value>,
        ts: f64,
        /// An input delay of whole samples.
        #[serde(default)]
        delay_samples: usize,
    },
    /// Continuous matrices, discretised by ZOH at `ts`.
    Continuous {
        a: toml::Value,
        b: toml::Value,
        c: toml::Value,
        d: Option<toml::Value>,
        ts: f64,
        /// An input delay in seconds: a whole number of samples.
        #[serde(default)]
        input_delay: f64,
    },
    /// A strictly proper transfer function, coefficients highest power
    /// first (python-control `tf`, MATLAB `tf`).
    TransferFunction {
        num: Vec<f64>,
        den: Vec<f64>,
        ts: f64,
        /// `continuous` (default: s, discretised by ZOH at `ts`) or `discrete` (z).
        #[serde(default)]
        domain: Domain,
        /// Input delay in seconds (continuous): a whole number of samples.
        #[serde(default)]
        input_delay: f64,
        /// Input delay in samples (discrete).
        #[serde(default)]
        delay_samples: usize,
    },
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Domain {
    #[default]
    Continuous,
    Discrete,
}

/// Names of the built-in models.
pub const BUILTIN_MODELS: [&str; 2] = ["dc_motor_printed_5_3", "dc_motor_table1_zoh"];

fn number_in(key: &str, v: &toml::Value) -> Result<f64> {
    number(v).ok_or_else(|| anyhow!("{key}: expected a number, found {v}"))
}

/// A single-axis matrix argument: `a` (square, rows), `b` (column), `c` (row), `d` (scalar).
fn matrix_rows(key: &str, v: &toml::Value) -> Result<Vec<Vec<f64>>> {
    let toml::Value::Array(rows) = v else {
        bail!("{key}: expected an array of rows, found {v}");
    };
    rows.iter()
        .enumerate()
        .map(|(i, r)| match r {
            toml::Value::Array(cells) => numbers(&format!("{key}[{i}]"), cells),
            other => match number(other) {
                // A 1 x 1 A may be written [x].
                Some(x) if rows.len() == 1 => Ok(vec![x]),
                _ => bail!("{key}[{i}]: expected a row (an array of numbers), found {other}"),
            },
        })
        .collect()
}

fn column(key: &str, v: &toml::Value) -> Result<Vec<f64>> {
    let toml::Value::Array(items) = v else {
        return Ok(vec![number_in(key, v)?]);
    };
    if items.iter().all(|x| matches!(x, toml::Value::Array(_))) && !items.is_empty() {
        let rows = matrix_rows(key, v)?;
        if let Some(r) = rows.iter().find(|r| r.len() != 1) {
            bail!(
                "`{key}` must have one column (found {}): the plant of a single-axis \
                 experiment has one input (several axes: docs/mimo.md)",
                r.len()
            );
        }
        return Ok(rows.into_iter().map(|r| r[0]).collect());
    }
    numbers(key, items)
}

fn row(key: &str, v: &toml::Value) -> Result<Vec<f64>> {
    let toml::Value::Array(items) = v else {
        return Ok(vec![number_in(key, v)?]);
    };
    if items.iter().all(|x| matches!(x, toml::Value::Array(_))) && !items.is_empty() {
        let rows = matrix_rows(key, v)?;
        if rows.len() != 1 {
            bail!(
                "`{key}` must have one row (found {}): the plant of a single-axis experiment \
                 has one output (several axes: docs/mimo.md)",
                rows.len()
            );
        }
        return Ok(rows.into_iter().next().unwrap_or_default());
    }
    numbers(key, items)
}

fn scalar_d(key: &str, v: Option<&toml::Value>) -> Result<f64> {
    let Some(v) = v else { return Ok(0.0) };
    if let Some(x) = number(v) {
        return Ok(x);
    }
    let rows = matrix_rows(key, v)?;
    match rows.as_slice() {
        [r] if r.len() == 1 => Ok(r[0]),
        _ => bail!(
            "`{key}` must be a number or 1 x 1 (found {} x {}): the plant of a single-axis \
             experiment has one input and one output (several axes: docs/mimo.md)",
            rows.len(),
            rows.first().map_or(0, Vec::len)
        ),
    }
}

/// `(A rows, B, C, D)`.
type SsParts = (Vec<Vec<f64>>, Vec<f64>, Vec<f64>, f64);

/// `A` rows, `B`, `C`, `D` of a SISO state space in any of the accepted shapes.
pub(super) fn ss_parts(
    section: &str,
    a: &toml::Value,
    b: &toml::Value,
    c: &toml::Value,
    d: Option<&toml::Value>,
) -> Result<SsParts> {
    Ok((
        matrix_rows(&format!("{section}.a"), a)?,
        column(&format!("{section}.b"), b)?,
        row(&format!("{section}.c"), c)?,
        scalar_d(&format!("{section}.d"), d)?,
    ))
}

/// Samples of an input delay of `seconds` at `ts`: a whole number.
fn delay_in_samples(key: &str, seconds: f64, ts: f64) -> Result<usize> {
    DiscreteSs::delay_in_samples(seconds, ts).map_err(|reason| anyhow::anyhow!("{key}: {reason}"))
}

impl ModelSpec {
    /// The continuous plant, for a loop closed in continuous time; errors
    /// for a discrete or built-in model and for an input delay (a delay
    /// inside a continuous loop is not a finite state space).
    pub fn continuous(&self, section: &str) -> Result<ContinuousSs> {
        let delay = |d: f64| {
            if d != 0.0 {
                bail!(
                    "{section}.input_delay: a delay inside a loop closed in continuous time has \
                     no finite state space; use loop.feedback = \"sampled\""
                )
            }
            Ok(())
        };
        match self {
            ModelSpec::Continuous {
                a,
                b,
                c,
                d,
                input_delay,
                ..
            } => {
                delay(*input_delay)?;
                let (a, b, c, d) = ss_parts(section, a, b, c, d.as_ref())?;
                ContinuousSs::new(&a, b, c, d).map_err(|e| model_at(section, e))
            }
            ModelSpec::TransferFunction {
                num,
                den,
                domain: Domain::Continuous,
                input_delay,
                ..
            } => {
                delay(*input_delay)?;
                ContinuousSs::from_tf(num, den).map_err(|e| model_at(section, e))
            }
            _ => bail!(
                "loop.feedback: \"continuous\" needs the continuous plant: give {section} as a \
                 continuous state space (kind = \"continuous\") or a transfer function with \
                 domain = \"continuous\""
            ),
        }
    }

    /// The discrete plant and a description; `section` (`[model]`) names
    /// the keys in errors.
    pub fn build(&self, section: &str) -> Result<(DiscreteSs, String)> {
        let key = |k: &str| format!("{section}.{k}");
        let delayed = |p: DiscreteSs, k: usize| -> Result<(DiscreteSs, String)> {
            let note = if k > 0 {
                format!(", input delay {k} samples")
            } else {
                String::new()
            };
            Ok((
                p.with_input_delay(k).map_err(|e| model_at(section, e))?,
                note,
            ))
        };
        Ok(match self {
            ModelSpec::Builtin { name } => match name.as_str() {
                "dc_motor_printed_5_3" => (
                    dc_motor::printed_5_3(),
                    "DC motor, discrete matrices as printed in (5.3)".into(),
                ),
                "dc_motor_table1_zoh" => (
                    dc_motor::table1_zoh(dc_motor::PAPER_TS)?,
                    "DC motor (5.1) with Table 1 values, ZOH at Ts = 0.01 s".into(),
                ),
                other => bail!(
                    "{section}.name: unknown built-in model `{other}`; expected one of {}",
                    BUILTIN_MODELS.join(", ")
                ),
            },
            ModelSpec::Discrete {
                a,
                b,
                c,
                d,
                ts,
                delay_samples,
            } => {
                let (a, b, c, d) = ss_parts(section, a, b, c, d.as_ref())?;
                let p = DiscreteSs::new(&a, b, c, d, *ts).map_err(|e| model_at(section, e))?;
                let order = p.order();
                let (p, note) = delayed(p, *delay_samples)?;
                (
                    p,
                    format!("user discrete model, order {order}, Ts = {ts} s{note}"),
                )
            }
            ModelSpec::Continuous {
                a,
                b,
                c,
                d,
                ts,
                input_delay,
            } => {
                let (a, b, c, d) = ss_parts(section, a, b, c, d.as_ref())?;
                let p = ContinuousSs::new(&a, b, c, d)
                    .and_then(|p| p.c2d_zoh(*ts))
                    .map_err(|e| model_at(section, e))?;
                let order = p.order();
                let (p, note) =
                    delayed(p, delay_in_samples(&key("input_delay"), *input_delay, *ts)?)?;
                (
                    p,
                    format!("user continuous model, order {order}, ZOH at Ts = {ts} s{note}"),
                )
            }
            ModelSpec::TransferFunction {
                num,
                den,
                ts,
                domain,
                input_delay,
                delay_samples,
            } => {
                let (p, what) = match domain {
                    Domain::Continuous => {
                        if *delay_samples != 0 {
                            bail!(
                                "{}: give a continuous plant's delay as input_delay (seconds)",
                                key("delay_samples")
                            );
                        }
                        (
                            ContinuousSs::from_tf(num, den)
                                .and_then(|p| p.c2d_zoh(*ts))
                                .map_err(|e| model_at(section, e))?,
                            "continuous, ZOH",
                        )
                    }
                    Domain::Discrete => {
                        if *input_delay != 0.0 {
                            bail!(
                                "{}: give a discrete plant's delay as delay_samples",
                                key("input_delay")
                            );
                        }
                        (
                            DiscreteSs::from_tf(num, den, *ts).map_err(|e| model_at(section, e))?,
                            "discrete",
                        )
                    }
                };
                let k = match domain {
                    Domain::Continuous => delay_in_samples(&key("input_delay"), *input_delay, *ts)?,
                    Domain::Discrete => *delay_samples,
                };
                let order = p.order();
                let (p, note) = delayed(p, k)?;
                (p, format!("transfer function {num:?} / {den:?} ({what}), order {order}, Ts = {ts} s{note}"))
            }
        })
    }
}

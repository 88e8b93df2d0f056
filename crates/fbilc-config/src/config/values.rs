//! TOML values as numbers, arrays and weights.

use anyhow::{anyhow, bail, Context, Result};
use fbilc::ilc::Weight;

pub(super) fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

pub(super) fn numbers(field: &str, v: &[toml::Value]) -> Result<Vec<f64>> {
    v.iter()
        .enumerate()
        .map(|(i, x)| {
            number(x).ok_or_else(|| anyhow!("{field}[{i}]: expected a number, found {x}"))
        })
        .collect()
}

/// A weight from a number, an array or an array of arrays.
pub fn weight(field: &str, v: &toml::Value) -> Result<Weight> {
    if let Some(w) = number(v) {
        return Ok(Weight::Scalar(w));
    }
    let toml::Value::Array(items) = v else {
        bail!("{field}: expected a number (w I), an array (diagonal) or an array of arrays (dense matrix), found {v}");
    };
    if items.iter().all(|x| matches!(x, toml::Value::Array(_))) && !items.is_empty() {
        let rows = items
            .iter()
            .enumerate()
            .map(|(i, row)| match row {
                toml::Value::Array(r) => numbers(&format!("{field}[{i}]"), r),
                _ => unreachable!(),
            })
            .collect::<Result<Vec<_>>>()?;
        return Weight::dense_from_rows(&rows).with_context(|| field.to_string());
    }
    Ok(Weight::Diagonal(numbers(field, items)?))
}

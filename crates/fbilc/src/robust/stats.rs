//! Statistics over Monte Carlo runs.

use crate::error::{Error, Result};

/// Per-trial statistics over Monte Carlo runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Mean per trial.
    pub mean: Vec<f64>,
    /// Minimum per trial.
    pub min: Vec<f64>,
    /// Maximum per trial.
    pub max: Vec<f64>,
}

impl Band {
    /// Mean, min and max per index over equally long series; errors on no
    /// series or series of different lengths.
    pub fn of(series: &[Vec<f64>]) -> Result<Band> {
        let Some(first) = series.first() else {
            return Err(Error::InvalidParameter {
                name: "Monte Carlo series",
                reason: "a band needs at least one series".into(),
            });
        };
        let len = first.len();
        if let Some(i) = series.iter().position(|s| s.len() != len) {
            return Err(Error::DimensionMismatch {
                what: "Monte Carlo series",
                expected: len,
                found: series[i].len(),
            });
        }
        let at = |k: usize| series.iter().map(move |s| s[k]);
        Ok(Band {
            mean: (0..len)
                .map(|k| at(k).sum::<f64>() / series.len() as f64)
                .collect(),
            min: (0..len)
                .map(|k| at(k).fold(f64::INFINITY, f64::min))
                .collect(),
            max: (0..len)
                .map(|k| at(k).fold(f64::NEG_INFINITY, f64::max))
                .collect(),
        })
    }
}

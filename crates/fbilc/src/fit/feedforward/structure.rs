//! The forms `F` can take and their orders.

use crate::error::{Error, Result};

/// The automatic choice of structure looks at this many samples at most.
pub const SELECT_SAMPLES: usize = 50_000;

/// Largest order of any part of a structure (taps, poles, derivatives).
pub const MAX_ORDER: usize = 50;

/// The form of `F` (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Structure {
    /// Taps on `x(t−past ..= t+preview)`.
    Fir {
        /// Samples of the past, `m`.
        past: usize,
        /// Samples of preview, `p`.
        preview: usize,
    },
    /// `n_a` poles and taps on `x(t−past ..= t+preview)`.
    Iir {
        /// Denominator order `n_a ≥ 1`.
        poles: usize,
        /// Samples of the past, `m`.
        past: usize,
        /// Samples of preview, `p`.
        preview: usize,
    },
    /// Reference derivatives of orders `0..=order` at `t + preview`.
    Derivatives {
        /// Highest derivative, 1 (velocity) to 4 (snap).
        order: usize,
        /// Samples of preview, `p`.
        preview: usize,
    },
}

impl Structure {
    /// `fir`, `iir` or `derivatives`.
    pub fn kind(&self) -> &'static str {
        match self {
            Structure::Fir { .. } => "fir",
            Structure::Iir { .. } => "iir",
            Structure::Derivatives { .. } => "derivatives",
        }
    }

    /// A short description, e.g. `iir(poles 1, past 1, preview 1)`.
    pub fn describe(&self) -> String {
        match *self {
            Structure::Fir { past, preview } => format!("fir(past {past}, preview {preview})"),
            Structure::Iir {
                poles,
                past,
                preview,
            } => format!("iir(poles {poles}, past {past}, preview {preview})"),
            Structure::Derivatives { order, preview } => {
                format!("derivatives(order {order}, preview {preview})")
            }
        }
    }

    /// Denominator order (0 for FIR and derivatives).
    pub fn poles(&self) -> usize {
        match *self {
            Structure::Iir { poles, .. } => poles,
            _ => 0,
        }
    }

    /// Preview samples `p`.
    pub fn preview(&self) -> usize {
        match *self {
            Structure::Fir { preview, .. }
            | Structure::Iir { preview, .. }
            | Structure::Derivatives { preview, .. } => preview,
        }
    }

    /// Offsets `lo..=hi` of the samples of `x` that `u(t)` uses.
    pub(crate) fn offsets(&self) -> (i64, i64) {
        match *self {
            Structure::Fir { past, preview } | Structure::Iir { past, preview, .. } => {
                (-(past as i64), preview as i64)
            }
            Structure::Derivatives { order, preview } => {
                (preview as i64 - order as i64, preview as i64)
            }
        }
    }

    /// Numerator parameters (taps, or derivative coefficients).
    pub(crate) fn numerator_params(&self) -> usize {
        match *self {
            Structure::Fir { past, preview } | Structure::Iir { past, preview, .. } => {
                past + preview + 1
            }
            Structure::Derivatives { order, .. } => order + 1,
        }
    }

    /// Number of fitted parameters.
    pub fn parameters(&self) -> usize {
        self.poles() + self.numerator_params()
    }

    /// Checks the orders; the error names the field.
    pub fn check(&self) -> Result<()> {
        let bad =
            |name: &'static str, reason: String| Err(Error::InvalidParameter { name, reason });
        let (past, preview) = match *self {
            Structure::Fir { past, preview } => (past, preview),
            Structure::Iir {
                poles,
                past,
                preview,
            } => {
                if poles == 0 || poles > MAX_ORDER {
                    return bad(
                        "poles",
                        format!("must be 1 to {MAX_ORDER} for an IIR feedforward F, got {poles}"),
                    );
                }
                (past, preview)
            }
            Structure::Derivatives { order, preview } => {
                if !(1..=4).contains(&order) {
                    return bad(
                        "order",
                        format!(
                            "must be 1 (velocity) to 4 (snap) for the derivative basis, got {order}"
                        ),
                    );
                }
                (0, preview)
            }
        };
        if past > MAX_ORDER {
            return bad("past", format!("must be at most {MAX_ORDER}, got {past}"));
        }
        if preview > MAX_ORDER {
            return bad(
                "preview",
                format!("must be at most {MAX_ORDER}, got {preview}"),
            );
        }
        Ok(())
    }

    /// The next lower order of the same family, if any (the fallback when
    /// the data cannot identify this one).
    pub(crate) fn lower(&self) -> Option<Structure> {
        match *self {
            Structure::Iir {
                poles,
                past,
                preview,
            } => {
                if past > 0 {
                    Some(Structure::Iir {
                        poles,
                        past: past - 1,
                        preview,
                    })
                } else if poles > 1 {
                    Some(Structure::Iir {
                        poles: poles - 1,
                        past,
                        preview,
                    })
                } else {
                    Some(Structure::Fir { past, preview })
                }
            }
            Structure::Fir { past, preview } => {
                if past > 0 {
                    Some(Structure::Fir {
                        past: past - 1,
                        preview,
                    })
                } else if preview > 0 {
                    Some(Structure::Fir {
                        past,
                        preview: preview - 1,
                    })
                } else {
                    None
                }
            }
            Structure::Derivatives { order, preview } => {
                (order > 1).then_some(Structure::Derivatives {
                    order: order - 1,
                    preview,
                })
            }
        }
    }
}

//! Transfer functions realised as state spaces: the controllable canonical
//! form that `scipy.signal.tf2ss` returns, exact in the coefficients.

use crate::error::{check_finite, Error, Result};

/// A strictly proper transfer function `num(x) / den(x)` (coefficients,
/// highest power first, as python-control's `tf` and MATLAB) realised in
/// controllable canonical form, the form `scipy.signal.tf2ss` returns:
/// with `den` made monic, `den = [1, a_1, ..., a_n]` and `num` padded to
/// `[0, b_1, ..., b_n]`, `A` has first row `[-a_1, ..., -a_n]` and ones on
/// the subdiagonal, `B = e_1`, `C = [b_1, ..., b_n]`, `D = 0`. The form is
/// exact in the coefficients (no factorisation); its Markov parameters are
/// those of any realisation. `x` is `s` or `z` by the caller.
///
/// Errors on empty or non-finite coefficients, a zero numerator or
/// denominator, a denominator of degree 0, a leading denominator
/// coefficient so small that the monic form overflows, or a numerator whose degree is not below the
/// denominator's (not strictly proper: the loop of (2.5) needs `D = 0`).
/// `(A rows, B, C)` of a SISO realisation.
pub(crate) type Realisation = (Vec<Vec<f64>>, Vec<f64>, Vec<f64>);

pub(crate) fn controllable_canonical(num: &[f64], den: &[f64]) -> Result<Realisation> {
    check_finite("num", num)?;
    check_finite("den", den)?;
    let strip = |v: &[f64]| -> Vec<f64> { v.iter().copied().skip_while(|x| *x == 0.0).collect() };
    let (num, den) = (strip(num), strip(den));
    if den.is_empty() {
        return Err(Error::InvalidParameter {
            name: "den",
            reason: "the denominator is zero".into(),
        });
    }
    let n = den.len() - 1;
    if n == 0 {
        return Err(Error::InvalidParameter {
            name: "den",
            reason:
                "the denominator has degree 0: a static gain has no state and no dynamics to learn"
                    .into(),
        });
    }
    if num.len() > n {
        return Err(Error::InvalidParameter {
            name: "num",
            reason: format!(
                "the numerator has degree {} and the denominator {n}: the plant is not strictly proper, \
                 but the PID loop (2.5) and the lifted model (2.7)-(2.12) need D = 0 (degree of num < degree of den)",
                num.len() - 1
            ),
        });
    }
    if num.is_empty() {
        return Err(Error::InvalidParameter {
            name: "num",
            reason: "the numerator is zero: the output does not depend on the input, so there is \
                     nothing to control or learn"
                .into(),
        });
    }
    let lead = den[0];
    let big = crate::error::MAX_MAGNITUDE;
    let coef = |v: f64| v / lead;
    if let Some(v) = den[1..]
        .iter()
        .chain(&num)
        .map(|v| coef(*v))
        .find(|v| !v.is_finite() || v.abs() > big)
    {
        return Err(Error::InvalidParameter {
            name: "den",
            reason: format!(
                "the leading coefficient {lead:e} is tiny against the others: the monic \
                 form has a coefficient {v:e}, beyond the magnitude bound {big:e}; drop a \
                 leading zero or rescale"
            ),
        });
    }
    let a_coef: Vec<f64> = den[1..].iter().map(|v| coef(*v)).collect();
    let mut b_coef = vec![0.0; n - num.len()];
    b_coef.extend(num.iter().map(|v| coef(*v)));
    let a: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| {
                    if i == 0 {
                        -a_coef[j]
                    } else if j + 1 == i {
                        1.0
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    let mut b = vec![0.0; n];
    b[0] = 1.0;
    Ok((a, b, b_coef))
}

//! The matrix exponential behind zero-order-hold sampling.
//!
//! ## References
//! - N. J. Higham, "The scaling and squaring method for the matrix exponential
//!   revisited", SIAM J. Matrix Anal. Appl. 26(4), 2005 (Padé 13 with scaling
//!   and squaring).

use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::Mat;

/// Matrix exponential by Padé 13 with scaling and squaring (Higham 2005, Alg. 2.3,
/// the `m = 13` branch for all norms, which is accurate to unit roundoff).
pub(crate) fn expm(a: &Mat<f64>) -> Result<Mat<f64>> {
    const B: [f64; 14] = [
        64764752532480000.0,
        32382376266240000.0,
        7771770303897600.0,
        1187353796428800.0,
        129060195264000.0,
        10559470521600.0,
        670442572800.0,
        33522128640.0,
        1323241920.0,
        40840800.0,
        960960.0,
        16380.0,
        182.0,
        1.0,
    ];
    const THETA13: f64 = 5.371920351148152;
    let n = a.nrows();
    let norm1 = (0..n)
        .map(|j| (0..n).map(|i| a[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    if !norm1.is_finite() {
        return Err(Error::InvalidParameter {
            name: "Ts A",
            reason: format!(
                "its 1-norm is {norm1}, so the matrix exponential of ZOH (Ts A) cannot be computed; \
                 check the model's time scale and Ts"
            ),
        });
    }
    let s = if norm1 > THETA13 {
        (norm1 / THETA13).log2().ceil() as i32
    } else {
        0
    };
    // exp(Ts A) with ||Ts A||_1 > 2^MAX_SQUARINGS * theta13 (about 1.5e20) has
    // entries like e^(1e20): no finite discretisation exists, and the loop
    // below would square for ever.
    const MAX_SQUARINGS: i32 = 64;
    if s > MAX_SQUARINGS {
        return Err(Error::InvalidParameter {
            name: "Ts A",
            reason: format!(
                "its 1-norm is {norm1:.3e}: exp(Ts A) would need 2^{s} squarings and overflows; \
                 the sample time is far too long for the model's dynamics (or A is mis-scaled)"
            ),
        });
    }
    let scale = 0.5f64.powi(s);
    let a = Mat::from_fn(n, n, |i, j| a[(i, j)] * scale);
    let id = Mat::<f64>::identity(n, n);
    let a2 = &a * &a;
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let lin = |c6: f64, c4: f64, c2: f64, c0: f64| {
        Mat::from_fn(n, n, |i, j| {
            c6 * a6[(i, j)] + c4 * a4[(i, j)] + c2 * a2[(i, j)] + c0 * id[(i, j)]
        })
    };
    let u_inner = &a6 * lin(B[13], B[11], B[9], 0.0) + lin(B[7], B[5], B[3], B[1]);
    let u = &a * u_inner;
    let v = &a6 * lin(B[12], B[10], B[8], 0.0) + lin(B[6], B[4], B[2], B[0]);
    let p = &v + &u;
    let q = &v - &u;
    let mut r = q.partial_piv_lu().solve(&p);
    for _ in 0..s {
        r = &r * &r;
    }
    if (0..n * n).any(|k| !r[(k / n, k % n)].is_finite()) {
        return Err(Error::InvalidParameter {
            name: "Ts A",
            reason: format!(
                "exp(Ts A) overflows (Ts A has 1-norm {norm1:.3e}): over one sample the model's \
                 state grows beyond every float; the sample time is far too long for the \
                 model's dynamics (or A is mis-scaled)"
            ),
        });
    }
    Ok(r)
}

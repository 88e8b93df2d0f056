//! SISO state-space models and zero-order-hold discretisation.
//!
//! Continuous and discrete time are different types ([`ContinuousSs`],
//! [`DiscreteSs`]); a discrete system carries its sample time, and combining
//! two with different sample times is an error. A model is linear: the
//! drive's limits belong to the loop ([`crate::plant::ClosedLoop::with_actuator`]).
//!
//! ## References
//! - N. J. Higham, "The scaling and squaring method for the matrix exponential
//!   revisited", SIAM J. Matrix Anal. Appl. 26(4), 2005 (Padé 13 with scaling
//!   and squaring, used by [`ContinuousSs::c2d_zoh`], [`crate::plant::expm`]).
//! - K. J. Åström, B. Wittenmark, *Computer-Controlled Systems*, 3rd ed.,
//!   Sec. 2.3 (zero-order-hold sampling via the augmented matrix exponential).

use super::expm::expm;
use super::realise::controllable_canonical;
use crate::error::{check_finite, check_len, check_ts, Error, Result};
use faer::{c64, Mat};

/// Validates a square matrix given as rows and converts it to a faer matrix.
fn mat_from_rows(what: &'static str, rows: &[Vec<f64>]) -> Result<Mat<f64>> {
    let n = rows.len();
    if n == 0 {
        return Err(Error::InvalidParameter {
            name: "model order",
            reason: "A is empty; a model needs at least one state".into(),
        });
    }
    for (i, row) in rows.iter().enumerate() {
        if row.len() != n {
            return Err(Error::InvalidParameter {
                name: "A",
                reason: format!(
                    "must be square: it has {n} rows but row {i} has {} entries",
                    row.len()
                ),
            });
        }
        check_finite(what, row)?;
    }
    Ok(Mat::from_fn(n, n, |i, j| rows[i][j]))
}

/// Checks `B`, `C`, `D` against the order `n` of `A`, each error naming the
/// matrix that is wrong.
fn check_vectors(n: usize, b: &[f64], c: &[f64], d: f64) -> Result<()> {
    check_len("B", b, n)?;
    check_finite("B", b)?;
    check_len("C", c, n)?;
    check_finite("C", c)?;
    check_finite("D", &[d])?;
    Ok(())
}
/// A continuous-time SISO system `x' = A x + B u`, `y = C x + D u`.
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousSs {
    a: Mat<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: f64,
}

impl ContinuousSs {
    /// Builds a system from `A` given row by row, `B` and `C` as vectors.
    ///
    /// Errors on non-square `A`, mismatched lengths or non-finite entries.
    pub fn new(a: &[Vec<f64>], b: Vec<f64>, c: Vec<f64>, d: f64) -> Result<Self> {
        let a = mat_from_rows("A", a)?;
        check_vectors(a.nrows(), &b, &c, d)?;
        Ok(Self { a, b, c, d })
    }

    /// The strictly proper transfer function `num(s) / den(s)`
    /// (coefficients highest power first), in controllable canonical form
    /// (see [`DiscreteSs::from_tf`] for the realisation).
    pub fn from_tf(num: &[f64], den: &[f64]) -> Result<Self> {
        let (a, b, c) = controllable_canonical(num, den)?;
        Self::new(&a, b, c, 0.0)
    }

    /// A system from validated parts (any order, zero included).
    pub(crate) fn from_parts(a: Mat<f64>, b: Vec<f64>, c: Vec<f64>, d: f64) -> Self {
        debug_assert!(a.nrows() == b.len() && a.ncols() == b.len() && c.len() == b.len());
        Self { a, b, c, d }
    }

    /// Number of states.
    pub fn order(&self) -> usize {
        self.b.len()
    }

    /// The state matrix.
    pub fn a(&self) -> &Mat<f64> {
        &self.a
    }

    /// The input vector.
    pub fn b(&self) -> &[f64] {
        &self.b
    }

    /// The output vector.
    pub fn c(&self) -> &[f64] {
        &self.c
    }

    /// The feedthrough.
    pub fn d(&self) -> f64 {
        self.d
    }

    /// Zero-order-hold discretisation at sample time `ts`.
    ///
    /// `exp([[A, B], [0, 0]] ts) = [[A_d, B_d], [0, 1]]`, with the matrix
    /// exponential computed by Padé 13 with scaling and squaring (Higham 2005).
    pub fn c2d_zoh(&self, ts: f64) -> Result<DiscreteSs> {
        check_ts(ts)?;
        let n = self.order();
        let m = Mat::from_fn(n + 1, n + 1, |i, j| {
            if i < n && j < n {
                self.a[(i, j)] * ts
            } else if i < n {
                self.b[i] * ts
            } else {
                0.0
            }
        });
        let e = expm(&m)?;
        Ok(DiscreteSs {
            a: Mat::from_fn(n, n, |i, j| e[(i, j)]),
            b: (0..n).map(|i| e[(i, n)]).collect(),
            c: self.c.clone(),
            d: self.d,
            ts,
        })
    }
}

/// A discrete-time SISO system `x(t+1) = A x(t) + B u(t)`, `y(t) = C x(t) + D u(t)`
/// with sample time `ts` seconds.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteSs {
    a: Mat<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: f64,
    ts: f64,
}

impl DiscreteSs {
    /// Builds a system from `A` given row by row, `B`, `C`, `D` and the sample time.
    pub fn new(a: &[Vec<f64>], b: Vec<f64>, c: Vec<f64>, d: f64, ts: f64) -> Result<Self> {
        let a = mat_from_rows("A", a)?;
        check_vectors(a.nrows(), &b, &c, d)?;
        check_ts(ts)?;
        Ok(Self { a, b, c, d, ts })
    }

    /// The strictly proper transfer function `num(z) / den(z)` at sample
    /// time `ts` (coefficients highest power first, as python-control's
    /// `tf(num, den, dt)`), realised in controllable canonical form: with
    /// `den` monic, `A` has first row `-den[1..]`, ones on the subdiagonal,
    /// `B = e_1`, `C` the padded numerator, `D = 0` (scipy's `tf2ss`). A
    /// relative degree `r` (degree of den minus degree of num) gives
    /// `r - 1` leading zero Markov parameters, handled by the lifted window
    /// shift of [`crate::ilc::lifted`].
    pub fn from_tf(num: &[f64], den: &[f64], ts: f64) -> Result<Self> {
        let (a, b, c) = controllable_canonical(num, den)?;
        Self::new(&a, b, c, 0.0, ts)
    }

    /// The whole number of samples of `Ts = ts` an input delay of `seconds`
    /// is (a continuous plant's delay); the reason when it is not one (the
    /// caller names its field).
    pub fn delay_in_samples(seconds: f64, ts: f64) -> std::result::Result<usize, String> {
        if !(seconds.is_finite() && seconds >= 0.0) {
            return Err(format!("must be finite and >= 0 seconds, got {seconds}"));
        }
        let k = seconds / ts;
        if (k - k.round()).abs() > 1e-6 || k > 1e4 {
            return Err(format!(
                "{seconds} s is not a whole number (<= 10000) of samples of Ts = {ts} s"
            ));
        }
        Ok(k.round() as usize)
    }

    /// The same plant behind an input delay of `k` samples: `k` states are
    /// appended that carry `u(t - k)` into the plant input, so the Markov
    /// parameters are those of the plant shifted by `k`.
    pub fn with_input_delay(&self, k: usize) -> Result<Self> {
        if k == 0 {
            return Ok(self.clone());
        }
        crate::error::check_count(
            "input delay (samples)",
            k,
            10_000,
            "each delay sample is a state of the plant",
        )?;
        let n = self.order();
        let m = n + k;
        // States [x; w_1..w_k], w_1(t+1) = u(t), w_{i+1}(t+1) = w_i(t),
        // x(t+1) = A x(t) + B w_k(t).
        let a = Mat::from_fn(m, m, |i, j| {
            if i < n && j < n {
                self.a[(i, j)]
            } else if i < n && j == m - 1 {
                self.b[i]
            } else if i > n && j + 1 == i {
                1.0
            } else {
                0.0
            }
        });
        let mut b = vec![0.0; m];
        b[n] = 1.0;
        let mut c = self.c.clone();
        c.extend(std::iter::repeat_n(0.0, k));
        Ok(Self {
            a,
            b,
            c,
            d: self.d,
            ts: self.ts,
        })
    }

    pub(crate) fn from_parts(a: Mat<f64>, b: Vec<f64>, c: Vec<f64>, d: f64, ts: f64) -> Self {
        debug_assert!(a.nrows() == b.len() && a.ncols() == b.len() && c.len() == b.len());
        Self { a, b, c, d, ts }
    }

    /// Number of states.
    pub fn order(&self) -> usize {
        self.b.len()
    }

    /// Sample time in seconds.
    pub fn ts(&self) -> f64 {
        self.ts
    }

    /// The state matrix.
    pub fn a(&self) -> &Mat<f64> {
        &self.a
    }

    /// `A` as rows (for reports).
    pub fn a_rows(&self) -> Vec<Vec<f64>> {
        (0..self.order())
            .map(|i| (0..self.order()).map(|j| self.a[(i, j)]).collect())
            .collect()
    }

    /// The input vector.
    pub fn b(&self) -> &[f64] {
        &self.b
    }

    /// The output vector.
    pub fn c(&self) -> &[f64] {
        &self.c
    }

    /// The feedthrough.
    pub fn d(&self) -> f64 {
        self.d
    }

    /// Errors unless `other` has the same sample time.
    pub fn check_same_ts(&self, other: f64) -> Result<()> {
        if (self.ts - other).abs() <= 1e-12 * self.ts.max(other) {
            Ok(())
        } else {
            Err(Error::SampleTimeMismatch {
                left: self.ts,
                right: other,
            })
        }
    }

    /// `H(z) = num(z^-1) / den(z^-1)` in powers of `z^-1`, `den[0] = 1`,
    /// both of `n + 1` coefficients: `den` the characteristic polynomial of
    /// `A` (from its eigenvalues), `num` the first `n + 1` terms of `den`
    /// convolved with the Markov parameters (`den(z^-1) H(z) = num(z^-1)`).
    /// For the small realisations of controllers; not reduced.
    pub fn transfer_function(&self) -> Result<(Vec<f64>, Vec<f64>)> {
        let n = self.order();
        let mut den = vec![c64::new(1.0, 0.0)];
        for p in self.poles()? {
            // den <- den * (1 - p z^-1).
            let mut next = den.clone();
            next.push(c64::new(0.0, 0.0));
            for k in 1..next.len() {
                next[k] -= p * den[k - 1];
            }
            den = next;
        }
        let den: Vec<f64> = den.iter().map(|c| c.re).collect();
        let h = self.markov(n + 1);
        let num = (0..=n)
            .map(|k| (0..=k).map(|j| den[j] * h[k - j]).sum())
            .collect();
        Ok((num, den))
    }

    /// Markov parameters `h_0 = D, h_i = C A^{i-1} B` for `i = 1..len-1`.
    ///
    /// This is the impulse response: the output to a unit pulse at `t = 0`
    /// (not scaled by `1/Ts`).
    pub fn markov(&self, len: usize) -> Vec<f64> {
        let mut out = Vec::with_capacity(len);
        if len == 0 {
            return out;
        }
        out.push(self.d);
        let mut x = self.b.clone();
        let mut next = vec![0.0; x.len()];
        for _ in 1..len {
            out.push(dot(&self.c, &x));
            mat_vec(&self.a, &x, &mut next);
            std::mem::swap(&mut x, &mut next);
        }
        out
    }

    /// Output `y(0..len)` for input `u(0..len)` from the zero state.
    pub fn forced_response(&self, u: &[f64]) -> Vec<f64> {
        let n = self.order();
        let mut x = vec![0.0; n];
        let mut next = vec![0.0; n];
        u.iter()
            .map(|&ut| {
                let y = dot(&self.c, &x) + self.d * ut;
                mat_vec(&self.a, &x, &mut next);
                for (xi, bi) in next.iter_mut().zip(&self.b) {
                    *xi += bi * ut;
                }
                std::mem::swap(&mut x, &mut next);
                y
            })
            .collect()
    }

    /// Eigenvalues of `A`.
    pub fn poles(&self) -> Result<Vec<c64>> {
        eigenvalues(&self.a)
    }
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `out = A x` for a small dense matrix.
pub(crate) fn mat_vec(a: &Mat<f64>, x: &[f64], out: &mut [f64]) {
    for (i, o) in out.iter_mut().enumerate() {
        *o = (0..x.len()).map(|j| a[(i, j)] * x[j]).sum();
    }
}

/// Eigenvalues of a small real matrix, sorted by decreasing modulus.
pub fn eigenvalues(a: &Mat<f64>) -> Result<Vec<c64>> {
    let mut ev = a
        .eigenvalues()
        .map_err(|_| Error::Numerical("eigenvalues did not converge"))?;
    ev.sort_by(|x, y| y.norm().total_cmp(&x.norm()).then(y.im.total_cmp(&x.im)));
    Ok(ev)
}

#[cfg(test)]
#[allow(clippy::excessive_precision)] // reference values pasted as printed
mod tests {
    use super::*;
    use crate::plant::dc_motor;
    use crate::plant::expm::expm;
    use approx::assert_relative_eq;

    /// Reference: python-control 0.10.2 `c2d(ss(A, B, C, D), 0.01, method="zoh")`,
    /// identical to scipy 1.17 `cont2discrete` (tools/reference_values.py).
    #[test]
    fn zoh_of_table1_matches_python_control() {
        let d = dc_motor::table1_zoh(0.01).unwrap();
        let ad = [
            [8.6070797642505781e-01, 0.0, 0.0],
            [2.3096760236448262e-03, 9.9004983374916811e-01, 0.0],
            [1.1857702604210721e-05, 9.9501662508319471e-03, 1.0],
        ];
        let bd = [
            9.286134904996147e-03,
            1.185770260421072e-05,
            4.004897918684500e-08,
        ];
        for (i, row) in ad.iter().enumerate() {
            for (j, want) in row.iter().enumerate() {
                assert_relative_eq!(d.a()[(i, j)], *want, epsilon = 1e-15, max_relative = 1e-12);
            }
            assert_relative_eq!(d.b()[i], bd[i], max_relative = 1e-10);
        }
        assert_eq!(d.ts(), 0.01);
    }

    #[test]
    fn printed_model_is_not_the_zoh_model() {
        let p = dc_motor::printed_5_3();
        let z = dc_motor::table1_zoh(0.01).unwrap();
        // exp(-Rf/Lf * Ts) with Table 1 is 0.8607; the printed 0.8187 is exp(-0.2).
        assert!((p.a()[(0, 0)] - z.a()[(0, 0)]).abs() > 0.04);
        assert_relative_eq!(p.a()[(0, 0)], (-0.2f64).exp(), epsilon = 1e-4);
        assert!(p.b()[2] / z.b()[2] > 1e5);
    }

    #[test]
    fn expm_of_rotation_generator_is_closed_form() {
        // exp([[0, w], [-w, 0]]) = [[cos w, sin w], [-sin w, cos w]], with scaling (|w| > theta13).
        let w = 20.0;
        let m = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 1) => w,
            (1, 0) => -w,
            _ => 0.0,
        });
        let e = expm(&m).unwrap();
        assert_relative_eq!(e[(0, 0)], w.cos(), epsilon = 1e-12);
        assert_relative_eq!(e[(0, 1)], w.sin(), epsilon = 1e-12);
        assert_relative_eq!(e[(1, 0)], -w.sin(), epsilon = 1e-12);
    }

    #[test]
    fn zoh_of_integrator_is_exact() {
        // x' = u: A_d = 1, B_d = Ts.
        let s = ContinuousSs::new(&[vec![0.0]], vec![1.0], vec![1.0], 0.0).unwrap();
        let d = s.c2d_zoh(0.25).unwrap();
        assert_relative_eq!(d.a()[(0, 0)], 1.0);
        assert_relative_eq!(d.b()[0], 0.25, epsilon = 1e-15);
    }

    #[test]
    fn markov_equals_forced_response_to_a_pulse() {
        let p = dc_motor::printed_5_3();
        let mut u = vec![0.0; 30];
        u[0] = 1.0;
        let y = p.forced_response(&u);
        let h = p.markov(30);
        for (a, b) in y.iter().zip(&h) {
            assert_relative_eq!(a, b, epsilon = 1e-15);
        }
        assert_relative_eq!(h[1], 0.0211, epsilon = 1e-16);
    }

    #[test]
    fn bad_models_are_errors() {
        let e = DiscreteSs::new(&[vec![1.0, 0.0]], vec![1.0], vec![1.0], 0.0, 0.01).unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid A: must be square: it has 1 rows but row 0 has 2 entries"
        );
        // A B of the wrong length is blamed on B, not on C.
        let e = DiscreteSs::new(&[vec![0.5]], vec![1.0, 2.0], vec![1.0], 0.0, 0.1).unwrap_err();
        assert_eq!(e.to_string(), "B: expected 1 entries, found 2");
        let e = DiscreteSs::new(&[vec![1e200]], vec![1.0], vec![1.0], 0.0, 0.1).unwrap_err();
        assert_eq!(
            e.to_string(),
            "A: entry 0 is 1e200, beyond the magnitude bound 1e150 that fbilc accepts (its square would overflow); check the units and scaling of the input"
        );
        // ZOH of a Ts A whose exponential overflows is refused, not squared for ever.
        let c = ContinuousSs::new(&[vec![1e140]], vec![1.0], vec![1.0], 0.0).unwrap();
        let e = c.c2d_zoh(1e5).unwrap_err().to_string();
        assert!(
            e.starts_with(
                "invalid Ts A: its 1-norm is 1.000e145: exp(Ts A) would need 2^480 squarings"
            ),
            "{e}"
        );
        let e = DiscreteSs::new(&[vec![1.0]], vec![1.0], vec![1.0], 0.0, -1.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid sample time Ts: must be positive and finite, got -1"
        );
        let e = DiscreteSs::new(&[vec![f64::NAN]], vec![1.0], vec![1.0], 0.0, 0.1).unwrap_err();
        assert_eq!(e.to_string(), "A: entry 0 is NaN, values must be finite");
        let e = DiscreteSs::new(&[vec![0.5]], vec![1.0], vec![1.0, 2.0], 0.0, 0.1).unwrap_err();
        assert_eq!(e.to_string(), "C: expected 1 entries, found 2");
    }

    /// Reference: python-control 0.10.2 `tf` -> `c2d(zoh)` -> `tf2ss`,
    /// Markov parameters h_1..h_12 (tools/tf_reference.py).
    #[test]
    #[allow(clippy::excessive_precision)]
    fn tf_markov_matches_python_control() {
        type Case<'a> = (&'a [f64], &'a [f64], bool, [f64; 12]);
        let cases: [Case; 4] = [
            (
                &[1.0],
                &[1.0, 2.0, 1.0],
                true,
                [
                    4.966791334037879e-05,
                    0.00014768531376950272,
                    0.00024374721792722555,
                    0.00033788283654758534,
                    0.00043012099266678924,
                    0.0005204901264464972,
                    0.0006090182999395047,
                    0.0006957332017984932,
                    0.0007806621519285111,
                    0.0008638321060838363,
                    0.0009452696604098685,
                    0.0010250010559306891,
                ],
            ),
            (
                &[2.0, 1.0],
                &[1.0, 3.0, 3.5, 1.2],
                true,
                [
                    9.91699925898537e-05,
                    0.00029421643716327685,
                    0.00048438177278818596,
                    0.0006697442297692553,
                    0.0008503811604008247,
                    0.0010263690438773163,
                    0.0011977834912686427,
                    0.0013646992505579924,
                    0.0015271902117394503,
                    0.0016853294119729264,
                    0.0018391890407939483,
                    0.001988840445375896,
                ],
            ),
            (
                &[5.0],
                &[0.5, 1.0, 0.0],
                true,
                [
                    0.0004966832668886756,
                    0.001476914613920199,
                    0.002437736079814192,
                    0.003379532005968136,
                    0.004302679123309939,
                    0.005207546702995331,
                    0.006094496704121247,
                    0.006963883918514295,
                    0.007816056112652216,
                    0.008651354166775115,
                    0.009470112211242096,
                    0.010272657760187865,
                ],
            ),
            (
                &[0.4],
                &[1.0, -1.5, 0.7],
                false,
                [
                    0.0,
                    0.4,
                    0.6000000000000001,
                    0.6200000000000001,
                    0.5100000000000001,
                    0.33100000000000024,
                    0.13950000000000026,
                    -0.022449999999999748,
                    -0.1313249999999998,
                    -0.1812724999999999,
                    -0.17998124999999998,
                    -0.14308112500000006,
                ],
            ),
        ];
        for (num, den, continuous, want) in cases {
            let d = if continuous {
                ContinuousSs::from_tf(num, den)
                    .unwrap()
                    .c2d_zoh(0.01)
                    .unwrap()
            } else {
                DiscreteSs::from_tf(num, den, 0.01).unwrap()
            };
            let h = d.markov(13);
            for (a, b) in h[1..].iter().zip(want) {
                assert!(
                    (a - b).abs() <= 1e-10 * b.abs().max(1e-6),
                    "{num:?}/{den:?}: {a} vs {b}"
                );
            }
            if !continuous {
                assert_eq!(h[1], 0.0, "a structural zero is exact");
            }
        }
    }

    #[test]
    fn tf_errors_say_why() {
        let e = ContinuousSs::from_tf(&[1.0, 0.0], &[1.0, 1.0]).unwrap_err();
        assert!(e.to_string().starts_with("invalid num: the numerator has degree 1 and the denominator 1: the plant is not strictly proper"), "{e}");
        let e = ContinuousSs::from_tf(&[1.0], &[0.0, 0.0]).unwrap_err();
        assert_eq!(e.to_string(), "invalid den: the denominator is zero");
        let e = ContinuousSs::from_tf(&[1.0], &[3.0]).unwrap_err();
        assert!(e.to_string().contains("degree 0"), "{e}");
        // Leading zeros are not degrees.
        let a = ContinuousSs::from_tf(&[0.0, 1.0], &[0.0, 1.0, 2.0, 1.0]).unwrap();
        assert_eq!(a.order(), 2);
    }

    #[test]
    fn input_delay_shifts_the_markov_parameters() {
        let p = dc_motor::printed_5_3();
        let d = p.with_input_delay(3).unwrap();
        assert_eq!(d.order(), p.order() + 3);
        let (h, hd) = (p.markov(20), d.markov(23));
        assert_eq!(&hd[..4], &[0.0; 4]);
        for i in 0..20 {
            assert_eq!(hd[i + 3], h[i]);
        }
    }
}

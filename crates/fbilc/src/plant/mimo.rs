//! Several axes (issue 28, first part): a multi-input multi-output state
//! space `x(t+1) = A x(t) + B u(t)`, `y(t) = C x(t) + D u(t)` with `m`
//! inputs and `p` outputs, its zero-order-hold discretisation, its Markov
//! blocks, a trial from rest, and the lifted block-Toeplitz model of
//! (2.7)-(2.9) in time-major order.
//!
//! Time-major: the lifted input stacks `u(0), u(1), .., u(N-1)` (each `m`
//! values) and the lifted output `y(1), .., y(N)` (each `p` values), so block
//! `(t, j)` of `G` (`p x m`) is the Markov block `H_{t - j + 1} = C A^{t-j} B`
//! for `t >= j` and zero above the diagonal: the SISO `G_d` of (2.9) when
//! `m = p = 1`. Time-major keeps the causal structure in one lower
//! triangle, which is what the Riccati recursion and the constrained
//! backend's banded structure need.
//!
//! Not yet used by the experiment, the learners or the faces (issue 28
//! builds on it).

use super::expm::expm;
use crate::error::{check_finite, check_ts, Error, Result};
use faer::linalg::solvers::Solve;
use faer::{c64, Mat};

/// A MIMO state space; `ts = None` is continuous time.
#[derive(Debug, Clone, PartialEq)]
pub struct MimoSs {
    a: Mat<f64>,
    b: Mat<f64>,
    c: Mat<f64>,
    d: Mat<f64>,
    ts: Option<f64>,
}

fn shape_error(name: &'static str, reason: String) -> Error {
    Error::InvalidParameter { name, reason }
}

/// Rows of equal length into a matrix; `name` names the matrix in errors.
fn matrix(name: &'static str, rows: &[Vec<f64>], shape: (usize, usize)) -> Result<Mat<f64>> {
    if rows.len() != shape.0 || rows.iter().any(|r| r.len() != shape.1) {
        return Err(shape_error(
            name,
            format!(
                "must be {} x {}, got {} rows of lengths {:?}",
                shape.0,
                shape.1,
                rows.len(),
                rows.iter().map(Vec::len).collect::<Vec<_>>()
            ),
        ));
    }
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    check_finite(name, &flat)?;
    Ok(Mat::from_fn(shape.0, shape.1, |i, j| rows[i][j]))
}

/// An orthonormal basis of the block Krylov space `[B, A B, A^2 B, ..]`
/// (the controllable subspace of `(A, B)`): each block projected off the
/// basis so far (twice, for orthogonality to rounding), its new directions
/// the left singular vectors above `1e-9` of the block's scale.
fn krylov_basis(a: &Mat<f64>, b: &Mat<f64>) -> Result<Mat<f64>> {
    let n = a.nrows();
    let scale = |m: &Mat<f64>| m.norm_l2().max(f64::MIN_POSITIVE);
    let mut basis = Mat::<f64>::zeros(n, 0);
    let mut block = b.clone();
    let mut tol = 1e-9 * scale(b);
    while basis.ncols() < n && block.ncols() > 0 {
        for _ in 0..2 {
            let proj = &basis * (basis.transpose() * &block);
            block -= proj;
        }
        let svd = block
            .thin_svd()
            .map_err(|_| Error::Numerical("the Krylov block has no SVD"))?;
        let s = svd.S().column_vector();
        let keep = (0..s.nrows()).take_while(|&i| s[i] > tol).count();
        if keep == 0 {
            break;
        }
        let new = svd.U().subcols(0, keep).to_owned();
        let mut joined = Mat::zeros(n, basis.ncols() + keep);
        joined.subcols_mut(0, basis.ncols()).copy_from(&basis);
        joined.subcols_mut(basis.ncols(), keep).copy_from(&new);
        basis = joined;
        block = a * &new;
        tol = 1e-9 * scale(a).max(f64::MIN_POSITIVE);
    }
    Ok(basis)
}

impl MimoSs {
    /// `A` (`n x n`), `B` (`n x m`), `C` (`p x n`), `D` (`p x m`) row by row;
    /// `ts` the sample time (`None`: continuous). Errors name the matrix
    /// whose shape or entries are wrong.
    pub fn new(
        a: &[Vec<f64>],
        b: &[Vec<f64>],
        c: &[Vec<f64>],
        d: &[Vec<f64>],
        ts: Option<f64>,
    ) -> Result<Self> {
        let n = a.len();
        let m = b.first().map_or(0, Vec::len);
        let p = c.len();
        if n == 0 || m == 0 || p == 0 {
            return Err(shape_error(
                "A, B, C",
                format!("need at least one state, input and output, got n = {n}, m = {m}, p = {p}"),
            ));
        }
        if let Some(t) = ts {
            check_ts(t)?;
        }
        Ok(Self {
            a: matrix("A", a, (n, n))?,
            b: matrix("B", b, (n, m))?,
            c: matrix("C", c, (p, n))?,
            d: matrix("D", d, (p, m))?,
            ts,
        })
    }

    /// A transfer-function matrix, entry `(i, j)` from input `j` to output
    /// `i` as numerator and denominator coefficients (highest power first):
    /// each nonzero entry realised on its own (its controllable canonical
    /// form, [`super::ContinuousSs::from_tf`] or
    /// [`super::DiscreteSs::from_tf`]), the realisations stacked and the
    /// result reduced to a minimal realisation ([`MimoSs::minimal`]): the
    /// stacked one has copies of shared poles that no input reaches or no
    /// output sees, which would stay where they are under feedback (an
    /// integrator's copy at `z = 1` would make every loop look unstable).
    /// `ts = None`: in `s`.
    pub fn from_tf_matrix(
        num: &[Vec<Vec<f64>>],
        den: &[Vec<Vec<f64>>],
        ts: Option<f64>,
    ) -> Result<Self> {
        Self::stack_tf(num, den, ts, false)
    }

    /// [`Self::from_tf_matrix`] for a proper matrix (a controller's: each
    /// entry may have `deg num = deg den`, its feedthrough in `D`).
    pub fn from_proper_tf_matrix(
        num: &[Vec<Vec<f64>>],
        den: &[Vec<Vec<f64>>],
        ts: Option<f64>,
    ) -> Result<Self> {
        if let Some(t) = ts {
            check_ts(t)?;
        }
        Self::stack_tf(num, den, ts, true)
    }

    fn stack_tf(
        num: &[Vec<Vec<f64>>],
        den: &[Vec<Vec<f64>>],
        ts: Option<f64>,
        proper: bool,
    ) -> Result<Self> {
        let p = num.len();
        let m = num.first().map_or(0, Vec::len);
        let shape_ok = |x: &[Vec<Vec<f64>>]| x.len() == p && x.iter().all(|r| r.len() == m);
        if p == 0 || m == 0 || !shape_ok(num) || !shape_ok(den) {
            return Err(shape_error(
                "num, den",
                format!(
                    "need one entry per output and input, the same shape in both: num is {} x {:?}, \
                     den is {} x {:?}",
                    num.len(),
                    num.iter().map(Vec::len).collect::<Vec<_>>(),
                    den.len(),
                    den.iter().map(Vec::len).collect::<Vec<_>>()
                ),
            ));
        }
        // (A, B, C, D) per entry.
        let mut blocks = Vec::new();
        let mut d = vec![vec![0.0; m]; p];
        for i in 0..p {
            for j in 0..m {
                let (nu, de) = (&num[i][j], &den[i][j]);
                if nu.iter().all(|v| *v == 0.0) {
                    continue;
                }
                let entry = |e: Error| {
                    shape_error(
                        "num, den",
                        format!("entry ({i}, {j}) (output {i}, input {j}): {e}"),
                    )
                };
                let (a, b, c, dd) = match ts {
                    _ if proper => super::controller::proper_realisation(nu, de).map_err(entry)?,
                    None => {
                        let s = super::ContinuousSs::from_tf(nu, de).map_err(entry)?;
                        (s.a().clone(), s.b().to_vec(), s.c().to_vec(), s.d())
                    }
                    Some(t) => {
                        let s = super::DiscreteSs::from_tf(nu, de, t).map_err(entry)?;
                        (s.a().clone(), s.b().to_vec(), s.c().to_vec(), s.d())
                    }
                };
                d[i][j] = dd;
                blocks.push((i, j, a, b, c));
            }
        }
        let n: usize = blocks.iter().map(|b| b.3.len()).sum();
        if n == 0 {
            return Err(shape_error("num", "every entry is zero".into()));
        }
        let (mut am, mut bm, mut cm) = (
            vec![vec![0.0; n]; n],
            vec![vec![0.0; m]; n],
            vec![vec![0.0; n]; p],
        );
        let mut off = 0;
        for (i, j, a, b, c) in &blocks {
            let k = b.len();
            for r in 0..k {
                for q in 0..k {
                    am[off + r][off + q] = a[(r, q)];
                }
                bm[off + r][*j] = b[r];
                cm[*i][off + r] = c[r];
            }
            off += k;
        }
        Self::new(&am, &bm, &cm, &d, ts)?.minimal()
    }

    /// A minimal realisation: the controllable part, then its observable
    /// part (Kalman's decomposition by orthonormal block-Krylov bases,
    /// each block's new directions kept where its singular values exceed
    /// `1e-9` of the block's scale). Same input-output behaviour; hidden
    /// modes removed (a stacked realisation of a transfer-function matrix
    /// has copies of its poles that no input reaches or no output sees).
    pub fn minimal(&self) -> Result<Self> {
        let v = krylov_basis(&self.a, &self.b)?;
        let (a, b, c) = (
            v.transpose() * &self.a * &v,
            v.transpose() * &self.b,
            &self.c * &v,
        );
        let w = krylov_basis(&a.transpose().to_owned(), &c.transpose().to_owned())?;
        if w.ncols() == 0 {
            return Err(shape_error(
                "A, B, C",
                "no state is both reached by an input and seen by an output".into(),
            ));
        }
        Ok(Self {
            a: w.transpose() * &a * &w,
            b: w.transpose() * &b,
            c: &c * &w,
            d: self.d.clone(),
            ts: self.ts,
        })
    }

    /// States `n`.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// Inputs `m`.
    pub fn inputs(&self) -> usize {
        self.b.ncols()
    }

    /// Outputs `p`.
    pub fn outputs(&self) -> usize {
        self.c.nrows()
    }

    /// The sample time (`None`: continuous).
    pub fn ts(&self) -> Option<f64> {
        self.ts
    }

    /// `A`.
    pub fn a(&self) -> &Mat<f64> {
        &self.a
    }

    /// `B`.
    pub fn b(&self) -> &Mat<f64> {
        &self.b
    }

    /// `C`.
    pub fn c(&self) -> &Mat<f64> {
        &self.c
    }

    /// `D`.
    pub fn d(&self) -> &Mat<f64> {
        &self.d
    }

    /// The zero-order hold at `ts` of a continuous system:
    /// `exp([[A, B], [0, 0]] ts) = [[A_d, B_d], [0, I]]` (Padé 13 with scaling
    /// and squaring), `C` and `D` unchanged.
    pub fn c2d_zoh(&self, ts: f64) -> Result<Self> {
        check_ts(ts)?;
        if self.ts.is_some() {
            return Err(shape_error(
                "ts",
                "the system is already discrete: a discrete system is not discretised".into(),
            ));
        }
        let (n, m) = (self.order(), self.inputs());
        let big = Mat::from_fn(n + m, n + m, |i, j| match (i < n, j < n) {
            (true, true) => self.a[(i, j)] * ts,
            (true, false) => self.b[(i, j - n)] * ts,
            _ => 0.0,
        });
        let e = expm(&big)?;
        Ok(Self {
            a: Mat::from_fn(n, n, |i, j| e[(i, j)]),
            b: Mat::from_fn(n, m, |i, j| e[(i, n + j)]),
            c: self.c.clone(),
            d: self.d.clone(),
            ts: Some(ts),
        })
    }

    /// The bilinear (Tustin) map at `ts` of a continuous system, scipy's
    /// `cont2discrete(method = "bilinear")`: with `W = (I - A ts / 2)^{-1}`,
    /// `A_d = W (I + A ts / 2)`, `B_d = W B ts`, `C_d = C W`,
    /// `D_d = D + C B_d / 2`. Errors when `I - A ts / 2` is singular (a pole
    /// at `s = 2 / ts`).
    pub fn c2d_tustin(&self, ts: f64) -> Result<Self> {
        use faer::linalg::solvers::Solve;
        check_ts(ts)?;
        if self.ts.is_some() {
            return Err(shape_error(
                "ts",
                "the system is already discrete: a discrete system is not discretised".into(),
            ));
        }
        let n = self.order();
        let h = 0.5 * ts;
        let eye = |i: usize, j: usize| if i == j { 1.0 } else { 0.0 };
        let minus = Mat::from_fn(n, n, |i, j| eye(i, j) - h * self.a[(i, j)]);
        let plus = Mat::from_fn(n, n, |i, j| eye(i, j) + h * self.a[(i, j)]);
        let lu = minus.partial_piv_lu();
        let a = lu.solve(&plus);
        let b = lu.solve(&self.b) * faer::Scale(ts);
        // C W = (W^T C^T)^T.
        let ct = minus
            .transpose()
            .to_owned()
            .partial_piv_lu()
            .solve(self.c.transpose().to_owned());
        let c = ct.transpose().to_owned();
        let d = &self.d + (&self.c * &b) * faer::Scale(0.5);
        let all = a.col_iter().chain(b.col_iter()).chain(c.col_iter());
        if all
            .flat_map(|col| col.iter().copied().collect::<Vec<_>>())
            .any(|v| !v.is_finite())
        {
            return Err(shape_error(
                "A",
                format!(
                    "I - A Ts / 2 is singular at Ts = {ts} (a pole at s = 2 / Ts): no Tustin map"
                ),
            ));
        }
        Ok(Self {
            a,
            b,
            c,
            d,
            ts: Some(ts),
        })
    }

    fn require_discrete(&self, what: &'static str) -> Result<()> {
        match self.ts {
            Some(_) => Ok(()),
            None => Err(shape_error(
                what,
                "needs a discrete system: discretise it first (c2d_zoh)".into(),
            )),
        }
    }

    /// The Markov blocks `H_0 = D, H_i = C A^{i-1} B` (`p x m`), `i < len`.
    pub fn markov(&self, len: usize) -> Result<Vec<Mat<f64>>> {
        self.require_discrete("markov")?;
        let mut out = Vec::with_capacity(len);
        if len == 0 {
            return Ok(out);
        }
        out.push(self.d.clone());
        let mut ab = self.b.clone();
        for _ in 1..len {
            out.push(&self.c * &ab);
            ab = &self.a * &ab;
        }
        Ok(out)
    }

    /// The outputs `y(0..len)` for inputs `u(0..len)` (each `m` values) from
    /// the zero state.
    pub fn simulate(&self, u: &[Vec<f64>]) -> Result<Vec<Vec<f64>>> {
        self.require_discrete("simulate")?;
        let (n, m, p) = (self.order(), self.inputs(), self.outputs());
        if let Some(k) = u.iter().position(|v| v.len() != m) {
            return Err(Error::DimensionMismatch {
                what: "input u(t) (one value per input)",
                expected: m,
                found: u[k].len(),
            });
        }
        let mut x = vec![0.0; n];
        let mut out = Vec::with_capacity(u.len());
        for ut in u {
            check_finite("input u(t)", ut)?;
            let y: Vec<f64> = (0..p)
                .map(|i| {
                    (0..n).map(|k| self.c[(i, k)] * x[k]).sum::<f64>()
                        + (0..m).map(|k| self.d[(i, k)] * ut[k]).sum::<f64>()
                })
                .collect();
            x = (0..n)
                .map(|i| {
                    (0..n).map(|k| self.a[(i, k)] * x[k]).sum::<f64>()
                        + (0..m).map(|k| self.b[(i, k)] * ut[k]).sum::<f64>()
                })
                .collect();
            out.push(y);
        }
        Ok(out)
    }

    /// `H(e^{j omega Ts}) = C (zI - A)^{-1} B + D` (`p x m`) of a discrete
    /// system.
    pub fn frequency_response(&self, omega: f64) -> Result<Mat<c64>> {
        self.require_discrete("frequency_response")?;
        let ts = self.ts.unwrap_or(1.0);
        let z = c64::new(0.0, omega * ts).exp();
        let n = self.order();
        let zi_a = Mat::<c64>::from_fn(n, n, |i, j| {
            let diag = if i == j { z } else { c64::new(0.0, 0.0) };
            diag - c64::new(self.a[(i, j)], 0.0)
        });
        let b = Mat::<c64>::from_fn(n, self.inputs(), |i, j| c64::new(self.b[(i, j)], 0.0));
        let x = zi_a.partial_piv_lu().solve(&b);
        let c = Mat::<c64>::from_fn(self.outputs(), n, |i, j| c64::new(self.c[(i, j)], 0.0));
        let mut h = c * x;
        for i in 0..self.outputs() {
            for j in 0..self.inputs() {
                h[(i, j)] += c64::new(self.d[(i, j)], 0.0);
            }
        }
        Ok(h)
    }

    /// The lifted model over `N = n_samples` (time-major, module docs):
    /// `pN x mN`, block `(t, j)` = `H_{t-j+1}` for `t >= j`. Errors above
    /// `max_entries` entries (the caller's memory budget).
    pub fn lifted(&self, n_samples: usize, max_entries: usize) -> Result<Mat<f64>> {
        self.require_discrete("lifted")?;
        let (m, p) = (self.inputs(), self.outputs());
        let (rows, cols) = (p * n_samples, m * n_samples);
        if rows.saturating_mul(cols) > max_entries {
            return Err(shape_error(
                "lifted model",
                format!(
                    "{rows} x {cols} is over the {max_entries} entries allowed: use a linear-time \
                     backend for trials this long"
                ),
            ));
        }
        let h = self.markov(n_samples + 1)?;
        Ok(Mat::from_fn(rows, cols, |r, c| {
            let (t, i) = (r / p, r % p);
            let (j, k) = (c / m, c % m);
            if t >= j {
                h[t - j + 1][(i, k)]
            } else {
                0.0
            }
        }))
    }
}

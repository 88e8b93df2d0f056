//! The stage-wise QP of one constrained update, assembled as sparse
//! matrices and solved by Clarabel (see the parent module's docs).

use super::{ConstrainedNoilc, QpSolution, QP_TOL};
use crate::error::{check_len, Error, Result};
use crate::ilc::QpReport;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolution, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    ZeroConeT,
};

/// The sparse QP `min x'Px/2 + q'x` s.t. `A x + s = b`, `s` in the cones
/// (also the MIMO backend's, [`crate::ilc::mimo::constrained`]).
pub(crate) struct Qp {
    pub(crate) p: CscMatrix<f64>,
    pub(crate) lin: Vec<f64>,
    pub(crate) a: CscMatrix<f64>,
    pub(crate) b: Vec<f64>,
    /// Rows of `A` that are equalities (the first `n_eq`).
    pub(crate) n_eq: usize,
}

/// Triplets of a sparse matrix.
#[derive(Default)]
pub(crate) struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl Triplets {
    pub(crate) fn push(&mut self, r: usize, c: usize, v: f64) {
        if v != 0.0 {
            self.rows.push(r);
            self.cols.push(c);
            self.vals.push(v);
        }
    }

    pub(crate) fn matrix(self, rows: usize, cols: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(rows, cols, self.rows, self.cols, self.vals)
    }
}

impl ConstrainedNoilc {
    /// Variables of stage `t`: `[u(t), xi(t+1)]`; `u_ff(t) = u(t) - k xi(t)
    /// - d_u(t)` and `e(t) = c_k(t) - c xi(t+1)` are eliminated, so
    /// `xi(t+1) = (A - b k) xi(t) + b u(t) - b d_u(t)`.
    fn width(&self) -> usize {
        1 + self.b.len()
    }

    fn ui(&self, t: usize) -> usize {
        t * self.width()
    }

    fn xi(&self, t: usize, j: usize) -> usize {
        t * self.width() + 1 + j
    }

    /// The cost (3.1) as `x'Px/2 + q'x` per stage:
    /// `(1/2) q (c_k - c xi(t+1))^2 + (1/2)(r + s) u_ff(t)^2 - r u_k(t) u_ff(t)`,
    /// for `c_k = e_k + G_d u_k` (the predicted error is `c_k - G_d u_{k+1}`).
    fn cost(&self, u_ff: &[f64], c_k: &[f64]) -> (CscMatrix<f64>, Vec<f64>) {
        let (n, m) = (self.n, self.b.len());
        let nvar = n * self.width();
        let mut p = Triplets::default();
        let mut lin = vec![0.0; nvar];
        let mut p_add = |i: usize, j: usize, v: f64| p.push(i.min(j), i.max(j), v);
        for t in 0..n {
            let (q, rs) = (self.q[t], self.r[t] + self.s[t]);
            let g = rs * self.d_u[t] + self.r[t] * u_ff[t];
            p_add(self.ui(t), self.ui(t), rs);
            lin[self.ui(t)] -= g;
            if t > 0 {
                for j in 0..m {
                    p_add(self.xi(t - 1, j), self.ui(t), -rs * self.k[j]);
                    lin[self.xi(t - 1, j)] += g * self.k[j];
                    for l in j..m {
                        p_add(
                            self.xi(t - 1, j),
                            self.xi(t - 1, l),
                            rs * self.k[j] * self.k[l],
                        );
                    }
                }
            }
            for j in 0..m {
                lin[self.xi(t, j)] -= q * c_k[t] * self.c[j];
                for l in j..m {
                    p_add(self.xi(t, j), self.xi(t, l), q * self.c[j] * self.c[l]);
                }
            }
        }
        (p.matrix(nvar, nvar), lin)
    }

    /// The dynamics as equalities, then the box and rate limits on `u(t)`.
    fn constraints(&self) -> (CscMatrix<f64>, Vec<f64>, usize) {
        let (n, m) = (self.n, self.b.len());
        let mut a = Triplets::default();
        let mut b = Vec::new();
        let mut row = 0;
        for t in 0..n {
            for i in 0..m {
                a.push(row, self.xi(t, i), 1.0);
                if t > 0 {
                    for j in 0..m {
                        let a_open = self.a[i * m + j] - self.b[i] * self.k[j];
                        a.push(row, self.xi(t - 1, j), -a_open);
                    }
                }
                a.push(row, self.ui(t), -self.b[i]);
                b.push(-self.b[i] * self.d_u[t]);
                row += 1;
            }
        }
        let n_eq = row;
        for t in 0..n {
            a.push(row, self.ui(t), 1.0);
            b.push(self.limits.u_max);
            a.push(row + 1, self.ui(t), -1.0);
            b.push(-self.limits.u_min);
            row += 2;
        }
        if let Some(step) = self.limits.rate_max.map(|r| r * self.ts) {
            for t in 0..n {
                a.push(row, self.ui(t), 1.0);
                a.push(row + 1, self.ui(t), -1.0);
                if t > 0 {
                    a.push(row, self.ui(t - 1), -1.0);
                    a.push(row + 1, self.ui(t - 1), 1.0);
                }
                b.push(step);
                b.push(step);
                row += 2;
            }
        }
        (a.matrix(row, n * self.width()), b, n_eq)
    }

    fn qp(&self, u_ff: &[f64], e: &[f64]) -> Qp {
        let mut gd_u = Vec::with_capacity(self.n);
        self.forward(u_ff, Some(&mut gd_u));
        let c_k: Vec<f64> = e.iter().zip(&gd_u).map(|(a, b)| a + b).collect();
        let (p, lin) = self.cost(u_ff, &c_k);
        let (a, b, n_eq) = self.constraints();
        Qp { p, lin, a, b, n_eq }
    }

    pub(super) fn solve_within(
        &self,
        u_ff: &[f64],
        e: &[f64],
        max_iter: u32,
    ) -> Result<QpSolution> {
        check_len("learned feedforward u_ff", u_ff, self.n)?;
        check_len("lifted error e", e, self.n)?;
        crate::error::check_finite("learned feedforward u_ff", u_ff)?;
        crate::error::check_finite("lifted error e", e)?;
        let qp = self.qp(u_ff, e);
        let sol = clarabel(&qp, max_iter)?;
        self.solution(&sol, qp.n_eq)
    }

    /// The next feedforward, the predicted input and the multipliers.
    fn solution(&self, sol: &DefaultSolution<f64>, n_eq: usize) -> Result<QpSolution> {
        let (n, m) = (self.n, self.b.len());
        let report = QpReport {
            iterations: sol.iterations,
            primal_residual: sol.r_prim,
            dual_residual: sol.r_dual,
        };
        let x = &sol.x;
        let next: Vec<f64> = (0..n)
            .map(|t| {
                let kx = if t > 0 {
                    (0..m).map(|j| self.k[j] * x[self.xi(t - 1, j)]).sum()
                } else {
                    0.0
                };
                x[self.ui(t)] - kx - self.d_u[t]
            })
            .collect();
        crate::error::check_finite("constrained NOILC update", &next)?;
        let z = &sol.z[n_eq..];
        let pick = |off: usize, stride: usize, count: usize| -> Vec<f64> {
            (0..count).map(|t| z[off + stride * t]).collect()
        };
        let rate_n = if self.limits.rate_max.is_some() { n } else { 0 };
        Ok(QpSolution {
            u: (0..n).map(|t| sol.x[self.ui(t)]).collect(),
            u_ff: next,
            upper: pick(0, 2, n),
            lower: pick(1, 2, n),
            rate_up: (0..rate_n).map(|t| z[2 * n + 2 * t]).collect(),
            rate_down: (0..rate_n).map(|t| z[2 * n + 2 * t + 1]).collect(),
            report,
        })
    }
}

/// Solves `qp` by Clarabel; an error with the solver's status unless solved.
pub(crate) fn clarabel(qp: &Qp, max_iter: u32) -> Result<DefaultSolution<f64>> {
    let cones = [ZeroConeT(qp.n_eq), NonnegativeConeT(qp.b.len() - qp.n_eq)];
    let settings = DefaultSettings {
        verbose: false,
        max_threads: 1,
        tol_gap_abs: QP_TOL,
        tol_gap_rel: QP_TOL,
        tol_feas: QP_TOL,
        presolve_enable: false,
        // One refinement step instead of ten: the triangular solves of
        // the banded KKT factor are most of an iteration's cost (memory
        // bound at long N), and the answers still agree with the dense
        // reference QP to 1e-7 (tests/constrained_qp.rs). Measured with
        // `fbilc bench --constrained --n 1000,100000`.
        iterative_refinement_max_iter: 1,
        max_iter,
        ..DefaultSettings::default()
    };
    let mut solver =
        DefaultSolver::new(&qp.p, &qp.lin, &qp.a, &qp.b, &cones, settings).map_err(|e| {
            Error::Solver {
                solver: "Clarabel",
                status: format!("not set up ({e:?})"),
                iterations: 0,
                primal_residual: f64::NAN,
                dual_residual: f64::NAN,
            }
        })?;
    solver.solve();
    let sol = solver.solution;
    if sol.status != SolverStatus::Solved {
        return Err(Error::Solver {
            solver: "Clarabel",
            status: format!("{:?}", sol.status),
            iterations: sol.iterations,
            primal_residual: sol.r_prim,
            dual_residual: sol.r_dual,
        });
    }
    Ok(sol)
}

//! Several axes (issue 28, second part): a square MIMO plant under a
//! decentralised PID (2.5) per axis (`u_i = u_ff,i + C_i(theta_i) e_i`), its
//! lifted model from the feedforward, and dense NOILC (3.1)-(3.6) on it with
//! per-output `Q` and per-input `R`, `S`.
//!
//! The loop joins the plant `(A, B, C, 0)` and the block-diagonal PID
//! `(A_c, B_c, C_c, D_c)` (each axis's [`PidGains::to_state_space`]):
//! `A_cl = [[A - B D_c C, B C_c], [-B_c C, A_c]]`, the feedforward entering
//! through `[B; 0]` and the reference through `[B D_c; B_c]`, as the SISO
//! [`crate::plant::ClosedLoop`]. The lifted model is time-major
//! ([`crate::plant::mimo`]): `u_ff(0..N-1)` to `y(1..N)`, a common shift of
//! one sample on every channel, which needs every `C B` block of the sampled
//! plant to reach its output in one sample (checked: `G_d`'s diagonal blocks
//! `H_1 = C B` must be nonsingular, the MIMO form of `g_1 != 0`).
//!
//! NOILC's update is the SISO one with block weights: `u_{k+1} = u_k +
//! M^{-1} (G^T Q e_k - S u_k)`, `M = G^T Q G + R + S`, with `Q`, `R` and `S`
//! block-diagonal in time on the time-major signals ([`weights`]: a number,
//! one value per axis, one matrix or one matrix per sample), `M` factored
//! once by Cholesky.
//!
//! [`riccati::MimoRiccati`] computes the same update in `O(N n^2)` per
//! trial without forming `G` (issue 28, item 4).

use crate::error::{Error, Result};
use crate::plant::mimo::MimoSs;
use crate::plant::PidGains;
use controller::MimoController;
use faer::linalg::solvers::{Llt, Solve};
use faer::{Mat, Side};

pub mod analysis;
pub mod constrained;
pub mod controller;
pub mod riccati;
pub mod safeguard;
pub mod weights;

pub use weights::{BlockWeight, MimoWeights};

/// One NOILC update on time-major signals, whichever backend computes it.
pub trait MimoLearner {
    /// `u_{k+1}` from `u_k` (`m N`) and the lifted error `e_k` over
    /// `y(1..N)` (`p N`).
    fn update(&self, u: &[f64], e: &[f64]) -> Result<Vec<f64>>;
}

/// Signals per sample, each a vector over the channels.
pub type Signals = Vec<Vec<f64>>;

/// A square discrete MIMO plant under one PID (2.5) per axis.
#[derive(Debug, Clone)]
pub struct DecentralisedLoop {
    /// The joined loop from `[u_ff; y_d]` (`m + p` inputs) to `y`.
    joined: MimoSs,
    /// The plant alone (frequency responses, [`analysis`]).
    plant: MimoSs,
    /// The PIDs' output from the loop's state: the total input is
    /// `u = u_ff + K xi + D_c y_d` (`m x (n + 2m)`).
    k_fb: Mat<f64>,
    m: usize,
    controller: MimoController,
    ts: f64,
}

/// One MIMO trial: per sample `t = 0..N`, the outputs, the errors
/// `y_d - y` and the total inputs `u_ff + C_i e_i` per axis.
#[derive(Debug, Clone, PartialEq)]
pub struct MimoTrial {
    /// `y(0..N)`.
    pub y: Signals,
    /// `e(0..N)`.
    pub e: Signals,
    /// `u(0..N)`.
    pub u: Signals,
}

impl DecentralisedLoop {
    /// Joins `plant` (discrete, square, no feedthrough) with `pids[i]` on
    /// axis `i`. Errors name what is wrong.
    pub fn new(plant: &MimoSs, pids: &[PidGains]) -> Result<Self> {
        let (m, p) = (plant.inputs(), plant.outputs());
        if m != p || pids.len() != m {
            return Err(Error::InvalidParameter {
                name: "pid",
                reason: format!(
                    "a decentralised PID needs a square plant and one PID per axis: the plant \
                     has {m} inputs and {p} outputs, {} PIDs were given",
                    pids.len()
                ),
            });
        }
        Self::with_controller(plant, MimoController::pids(pids))
    }

    /// Joins `plant` (discrete, no feedthrough) with `controller`: one per
    /// axis (a square plant) or a full one from the `p` errors to the `m`
    /// inputs. Errors name what is wrong.
    pub fn with_controller(plant: &MimoSs, controller: MimoController) -> Result<Self> {
        let ts = plant.ts().ok_or_else(|| Error::InvalidParameter {
            name: "plant",
            reason: "must be discrete: discretise it first (c2d_zoh)".into(),
        })?;
        let (n, m, p) = (plant.order(), plant.inputs(), plant.outputs());
        let d = plant.d();
        if (0..p).any(|i| (0..m).any(|j| d[(i, j)] != 0.0)) {
            return Err(Error::InvalidParameter {
                name: "d",
                reason: "the plant has feedthrough: the loop would be algebraic".into(),
            });
        }
        controller.check(m, p, ts)?;
        let k = controller.matrices(p, ts)?;
        let nc = k.a.nrows();
        let (ac, bc, cc, dc) = (&k.a, &k.b, &k.c, &k.d);
        let (a, b, c) = (plant.a(), plant.b(), plant.c());
        // D_c C (m x n) and B D_c (n x p), summed so that a diagonal D_c
        // gives each entry's one product exactly.
        let b_dc = |i: usize, l: usize| (0..m).map(|k| b[(i, k)] * dc[(k, l)]).sum::<f64>();
        let size = n + nc;
        let a_cl = Mat::from_fn(size, size, |i, j| match (i < n, j < n) {
            // A - B D_c C
            (true, true) => {
                a[(i, j)]
                    - (0..m)
                        .map(|k| {
                            (0..p)
                                .map(|l| b[(i, k)] * dc[(k, l)] * c[(l, j)])
                                .sum::<f64>()
                        })
                        .sum::<f64>()
            }
            // B C_c
            (true, false) => (0..m).map(|k| b[(i, k)] * cc[(k, j - n)]).sum(),
            // -B_c C
            (false, true) => -(0..p).map(|k| bc[(i - n, k)] * c[(k, j)]).sum::<f64>(),
            (false, false) => ac[(i - n, j - n)],
        });
        // Inputs [u_ff (m); y_d (p)].
        let b_cl = Mat::from_fn(size, m + p, |i, j| match (i < n, j < m) {
            (true, true) => b[(i, j)],
            (true, false) => b_dc(i, j - m),
            (false, true) => 0.0,
            (false, false) => bc[(i - n, j - m)],
        });
        let rows = |x: &Mat<f64>| -> Vec<Vec<f64>> {
            (0..x.nrows())
                .map(|i| (0..x.ncols()).map(|j| x[(i, j)]).collect())
                .collect()
        };
        let c_cl = Mat::from_fn(p, size, |i, j| if j < n { c[(i, j)] } else { 0.0 });
        let joined = MimoSs::new(
            &rows(&a_cl),
            &rows(&b_cl),
            &rows(&c_cl),
            &vec![vec![0.0; m + p]; p],
            Some(ts),
        )?;
        // u_fb = C_c x_c + D_c (y_d - C x): K = [-D_c C, C_c].
        let k_fb = Mat::from_fn(m, size, |i, j| {
            if j < n {
                -(0..p).map(|l| dc[(i, l)] * c[(l, j)]).sum::<f64>()
            } else {
                cc[(i, j - n)]
            }
        });
        Ok(Self {
            joined,
            plant: plant.clone(),
            k_fb,
            m,
            controller,
            ts,
        })
    }

    /// Axes.
    pub fn axes(&self) -> usize {
        self.m
    }

    /// The joined loop's spectral radius (below 1: stable).
    pub fn max_pole_radius(&self) -> Result<f64> {
        Ok(crate::plant::eigenvalues(self.joined.a())?
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max))
    }

    /// The plant.
    pub fn plant(&self) -> &MimoSs {
        &self.plant
    }

    /// The controller.
    pub fn controller(&self) -> &MimoController {
        &self.controller
    }

    /// One trial from rest for the reference `y_d(0..N)` and the
    /// feedforward `u_ff(0..N-1)` (held at `t = N`); the inputs are each
    /// axis's PID (2.5) run on its error, plus the feedforward.
    pub fn simulate(&self, y_d: &[Vec<f64>], u_ff: &[Vec<f64>]) -> Result<MimoTrial> {
        let m = self.m;
        if y_d.len() != u_ff.len() + 1 {
            return Err(Error::DimensionMismatch {
                what: "feedforward u_ff(0..N-1) for the reference y_d(0..N)",
                expected: y_d.len().saturating_sub(1),
                found: u_ff.len(),
            });
        }
        let inputs: Vec<Vec<f64>> = (0..y_d.len())
            .map(|t| {
                let mut v = u_ff[t.min(u_ff.len().saturating_sub(1))].clone();
                if v.len() != m {
                    v.resize(m, f64::NAN);
                }
                v.extend_from_slice(&y_d[t]);
                v
            })
            .collect();
        let y = self.joined.simulate(&inputs)?;
        self.record_from_measured(y_d, y, u_ff)
    }

    /// The trial a logged output `y(0..N)` makes with `y_d(0..N)` and the
    /// feedforward `u_ff(0..N-1)` that ran: the errors `y_d - y` and the
    /// inputs `u_ff + C_i e_i` the PIDs computed (`u_ff(N)` taken as
    /// `u_ff(N-1)`, as in [`Self::simulate`]). Shapes are checked.
    pub fn record_from_measured(
        &self,
        y_d: &[Vec<f64>],
        y: Signals,
        u_ff: &[Vec<f64>],
    ) -> Result<MimoTrial> {
        let (m, p) = (self.m, self.plant.outputs());
        let n = u_ff.len();
        let rows_ok = |x: &[Vec<f64>], len: usize, width: usize| {
            x.len() == len && x.iter().all(|v| v.len() == width)
        };
        for (what, ok, expected, found) in [
            (
                "reference y_d(0..N), p values per sample",
                rows_ok(y_d, n + 1, p),
                (n + 1) * p,
                y_d.iter().map(Vec::len).sum(),
            ),
            (
                "output y(0..N), p values per sample",
                rows_ok(&y, n + 1, p),
                (n + 1) * p,
                y.iter().map(Vec::len).sum(),
            ),
            (
                "feedforward u_ff(0..N-1), m values per sample",
                rows_ok(u_ff, n, m),
                n * m,
                u_ff.iter().map(Vec::len).sum(),
            ),
        ] {
            if !ok {
                return Err(Error::DimensionMismatch {
                    what,
                    expected,
                    found,
                });
            }
        }
        let e: Signals = y_d
            .iter()
            .zip(&y)
            .map(|(r, yt)| r.iter().zip(yt).map(|(a, b)| a - b).collect())
            .collect();
        let mut run = self.controller.runner(p, self.ts)?;
        let u = e
            .iter()
            .enumerate()
            .map(|(t, et)| {
                let ff = &u_ff[t.min(n.saturating_sub(1))];
                let fb = run.step(et);
                (0..m).map(|i| ff[i] + fb[i]).collect::<Vec<f64>>()
            })
            .collect();
        Ok(MimoTrial { y, e, u })
    }

    /// The lifted model from `u_ff(0..N-1)` to `y(1..N)`, time-major
    /// (`mN x mN`), and a check that every `H_1 = C B` is nonsingular.
    pub fn lifted(&self, n: usize, max_entries: usize) -> Result<Mat<f64>> {
        let ff = self.feedforward_system()?;
        let h1 = &ff.markov(2)?[1];
        let det = h1.determinant();
        if !(det.is_finite() && det.abs() > 1e-300) {
            return Err(singular_h1(det));
        }
        ff.lifted(n, max_entries)
    }

    /// The joined loop from the feedforward alone (its first `m` inputs)
    /// to `y`: the system the lifted model and the Riccati backend use.
    pub fn feedforward_system(&self) -> Result<MimoSs> {
        let m = self.m;
        let j = &self.joined;
        let rows = |x: &Mat<f64>, cols: usize| -> Vec<Vec<f64>> {
            (0..x.nrows())
                .map(|i| (0..cols).map(|k| x[(i, k)]).collect())
                .collect()
        };
        MimoSs::new(
            &rows(j.a(), j.order()),
            &rows(j.b(), m),
            &rows(j.c(), j.order()),
            &vec![vec![0.0; m]; m],
            j.ts(),
        )
    }
}

/// The error of a loop whose `H_1 = C B` is singular.
pub(crate) fn singular_h1(det: f64) -> Error {
    Error::InvalidParameter {
        name: "plant",
        reason: format!(
            "H_1 = C B of the loop is singular (det {det:e}): some channel needs more than one \
             sample to reach its output, and a common one-sample shift does not fit it"
        ),
    }
}

/// Dense NOILC (3.5) on a lifted MIMO model (module docs).
#[derive(Debug)]
pub struct MimoNoilc {
    g: Mat<f64>,
    llt: Llt<f64>,
    weights: MimoWeights,
    m: usize,
    p: usize,
}

impl MimoNoilc {
    /// `g` time-major (`pN x mN`) and the weights ([`MimoWeights`]: per
    /// output `Q_t`, per input `R_t`, `S_t`, symmetric positive
    /// semidefinite, making `M` positive definite).
    pub fn new(g: Mat<f64>, m: usize, weights: &MimoWeights) -> Result<Self> {
        // N samples from the columns, p outputs from the rows.
        let n = if m > 0 && g.ncols().is_multiple_of(m) {
            g.ncols() / m
        } else {
            0
        };
        let p = if n > 0 && g.nrows().is_multiple_of(n) {
            g.nrows() / n
        } else {
            0
        };
        if p == 0 {
            return Err(Error::InvalidParameter {
                name: "weights",
                reason: format!(
                    "the lifted model ({} x {}) does not hold {m} inputs over whole samples",
                    g.nrows(),
                    g.ncols()
                ),
            });
        }
        weights.validate(p, m, n)?;
        let cols = g.ncols();
        // Q G, block by block: row t p + o is sum_l Q_t[o, l] G[t p + l, :].
        let mut qg = Mat::<f64>::zeros(g.nrows(), cols);
        let (mut col, mut out) = (vec![0.0; p], vec![0.0; p]);
        for j in 0..cols {
            for t in 0..n {
                for (o, v) in col.iter_mut().enumerate() {
                    *v = g[(t * p + o, j)];
                }
                weights.q.apply(t, &col, &mut out);
                for (o, v) in out.iter().enumerate() {
                    qg[(t * p + o, j)] = *v;
                }
            }
        }
        let mut mm = g.transpose() * qg;
        for t in 0..n {
            let rho = weights.rho(t);
            for (k, v) in rho.iter().enumerate() {
                if *v != 0.0 {
                    mm[(t * m + k / m, t * m + k % m)] += v;
                }
            }
        }
        let llt = mm
            .llt(Side::Lower)
            .map_err(|_| Error::Numerical("G^T Q G + R + S is not positive definite"))?;
        Ok(Self {
            g,
            llt,
            weights: weights.clone(),
            m,
            p,
        })
    }

    /// `beta = ||M^{-1} R||_2` of (4.6) (below 1: the geometric decay of
    /// Theorem 4.1) and `cond(G_d)`, both by dense SVDs (`O((m N)^3)`).
    pub fn spectral(&self) -> Result<(f64, f64)> {
        let (cols, m) = (self.g.ncols(), self.m);
        let r = &self.weights.r;
        let mut x = Mat::from_fn(cols, cols, |i, j| {
            if i / m == j / m {
                r.block(i / m)[(i % m) * m + j % m]
            } else {
                0.0
            }
        });
        self.llt.solve_in_place(x.as_mut());
        let beta = crate::linalg::dense_norm2(x.as_ref())?;
        let sv = self
            .g
            .singular_values()
            .map_err(|_| Error::Numerical("the singular values of G_d did not converge"))?;
        let (hi, lo) = (sv[0], sv[sv.len() - 1]);
        Ok((beta, if lo > 0.0 { hi / lo } else { f64::INFINITY }))
    }
}

impl MimoLearner for MimoNoilc {
    /// `u_{k+1} = u_k + M^{-1} (G^T Q e_k - S u_k)`: `u` time-major over
    /// `0..N-1` (`mN`), `e` time-major over `y(1..N)` (`pN`).
    fn update(&self, u: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        let (rows, cols, m, p) = (self.g.nrows(), self.g.ncols(), self.m, self.p);
        if u.len() != cols || e.len() != rows {
            return Err(Error::DimensionMismatch {
                what: "time-major u (m N) and e (p N)",
                expected: cols + rows,
                found: u.len() + e.len(),
            });
        }
        let mut qe = Mat::<f64>::zeros(rows, 1);
        let mut out = vec![0.0; p];
        for (t, et) in e.chunks_exact(p).enumerate() {
            self.weights.q.apply(t, et, &mut out);
            for (o, v) in out.iter().enumerate() {
                qe[(t * p + o, 0)] = *v;
            }
        }
        let mut rhs = self.g.transpose() * qe;
        let mut su = vec![0.0; m];
        for (t, ut) in u.chunks_exact(m).enumerate() {
            self.weights.s.apply(t, ut, &mut su);
            for (i, v) in su.iter().enumerate() {
                rhs[(t * m + i, 0)] -= v;
            }
        }
        let du = self.llt.solve(&rhs);
        Ok(u.iter().enumerate().map(|(i, v)| v + du[(i, 0)]).collect())
    }
}

/// Errors with [`Error::Diverged`] when an output of trial `trial` is not
/// finite or beyond [`crate::plant::divergence_bound`] of all of `y_d` (the
/// one-axis runner's rule): a loop that is unstable on the plant the trial
/// ran on, or learning that drove it away.
pub fn check_not_diverged(trial: usize, y_d: &[Vec<f64>], rec: &MimoTrial) -> Result<()> {
    let all: Vec<f64> = y_d.iter().flatten().copied().collect();
    let bound = crate::plant::divergence_bound(&all);
    for (t, row) in rec.y.iter().enumerate() {
        if let Some(i) = row.iter().position(|v| !v.is_finite() || v.abs() > bound) {
            return Err(Error::Diverged {
                trial,
                detail: format!(
                    "output {i} is {:e} at sample {t}, beyond the bound {bound:e} (10^6 times \
                     the largest reference value)",
                    row[i]
                ),
            });
        }
    }
    Ok(())
}

/// Trials `0..=trials` of dense MIMO NOILC on `lp` tracking `y_d(0..N)` from
/// zero feedforward: the RMSE of each trial over all outputs and samples,
/// `sqrt(sum_i sum_t e_i(t)^2 / (p (N + 1)))`.
pub fn run_mimo_noilc(
    lp: &DecentralisedLoop,
    learner: &dyn MimoLearner,
    y_d: &[Vec<f64>],
    trials: usize,
) -> Result<Vec<f64>> {
    let m = lp.axes();
    let n = y_d.len().saturating_sub(1);
    let mut u = vec![0.0; m * n];
    let mut rmse = Vec::with_capacity(trials + 1);
    for k in 0..=trials {
        let u_rows: Vec<Vec<f64>> = u.chunks(m).map(<[f64]>::to_vec).collect();
        let rec = lp.simulate(y_d, &u_rows)?;
        check_not_diverged(k, y_d, &rec)?;
        let e = rec.e;
        let p = e.first().map_or(0, Vec::len);
        let ss: f64 = e.iter().flatten().map(|v| v * v).sum();
        rmse.push((ss / (p * (n + 1)) as f64).sqrt());
        if k < trials {
            let window: Vec<f64> = e[1..].iter().flatten().copied().collect();
            u = learner.update(&u, &window)?;
        }
    }
    Ok(rmse)
}

//! MIMO NOILC under per-input limits (issue 28, item 5): each update
//! minimises the cost (3.1) over the predicted next trial subject to
//! `u_min,i <= u_i(t) <= u_max,i` on every input's **total** input, in the
//! loop's state-space form, as the SISO [`crate::ilc::ConstrainedNoilc`]:
//!
//! the variables of sample `t` are `u(t)` (`m`) and the feedforward-driven
//! loop state `xi(t+1)` (`n`), tied by
//! `xi(t+1) = (A - B K) xi(t) + B u(t) - B d_u(t)` (`u = u_ff + K xi + d_u`,
//! `d_u` the input the PIDs give the reference alone), and the predicted
//! error is `e(t+1) = c_k(t+1) - C xi(t+1)` with `c_k = e_k + G u_k`. The box
//! limits are bounds on `u(t)`; the KKT matrix is block-banded, so Clarabel's
//! sparse LDL is a Riccati-like sweep, `O(N (n + m)^2)` per interior-point
//! iteration. When the unconstrained update already keeps the limits on the
//! predicted trial it is the QP's solution and is returned without a solve.
//!
//! Rate limits `|u_i(t) - u_i(t-1)| <= rate_max,i Ts` (`u(-1) = 0`) are two
//! rows per input and sample on consecutive stages' `u`: the band stays.

use super::riccati::MimoRiccati;
use super::{DecentralisedLoop, MimoLearner, MimoWeights, Signals};
use crate::error::{check_finite, Error, Result};
use crate::ilc::constrained::qp::{clarabel, Qp, Triplets};
use crate::plant::Actuator;

/// Per-input limits of the total input: the box `u_min,i <= u_i <= u_max,i`
/// and, optionally, the rate limit `|u_i(t) - u_i(t-1)| <= rate_max,i Ts`
/// (from rest, `u(-1) = 0`), each input's drive the one-axis [`Actuator`].
#[derive(Debug, Clone, PartialEq)]
pub struct InputLimits {
    /// Per input.
    pub u_min: Vec<f64>,
    /// Per input.
    pub u_max: Vec<f64>,
    /// Per input, per second (`None`: no rate limits).
    pub rate_max: Option<Vec<f64>>,
}

impl InputLimits {
    /// Box limits only.
    pub fn boxed(u_min: Vec<f64>, u_max: Vec<f64>) -> Self {
        Self {
            u_min,
            u_max,
            rate_max: None,
        }
    }

    /// One value per input, finite, `u_min < u_max`, rates positive.
    pub fn check(&self, m: usize) -> Result<()> {
        let rates = self.rate_max.as_ref().map_or(m, Vec::len);
        if self.u_min.len() != m || self.u_max.len() != m || rates != m {
            return Err(Error::InvalidParameter {
                name: "limits",
                reason: format!(
                    "u_min, u_max and rate_max need one value per input ({m}); got {}, {} and {}",
                    self.u_min.len(),
                    self.u_max.len(),
                    rates
                ),
            });
        }
        check_finite("u_min", &self.u_min)?;
        check_finite("u_max", &self.u_max)?;
        if let Some(i) = (0..m).find(|&i| self.u_min[i] >= self.u_max[i]) {
            return Err(Error::InvalidParameter {
                name: "limits",
                reason: format!(
                    "input {i}: u_min = {} must be below u_max = {}",
                    self.u_min[i], self.u_max[i]
                ),
            });
        }
        for i in 0..m {
            self.axis(i).check().map_err(|e| Error::InvalidParameter {
                name: "limits",
                reason: format!("input {i}: {e}"),
            })?;
        }
        Ok(())
    }

    /// [`Self::check`], and each input's first sample reachable from rest
    /// and its box crossed in a bounded number of samples at `ts`
    /// ([`Actuator::check_start`]).
    pub fn check_start(&self, m: usize, ts: f64) -> Result<()> {
        self.check(m)?;
        for i in 0..m {
            self.axis(i)
                .check_start(ts)
                .map_err(|e| Error::InvalidParameter {
                    name: "limits",
                    reason: format!("input {i}: {e}"),
                })?;
        }
        Ok(())
    }

    /// Input `i`'s drive.
    pub fn axis(&self, i: usize) -> Actuator {
        Actuator {
            u_min: self.u_min[i],
            u_max: self.u_max[i],
            rate_max: self.rate_max.as_ref().map(|r| r[i]),
            anti_windup: crate::plant::AntiWindup::None,
        }
    }

    /// The inputs the drives apply for the command `u` after applying
    /// `prev` ([`Actuator::apply`]; without a rate limit, `u` clipped).
    pub fn apply(&self, u: &mut [f64], prev: &[f64], ts: f64) {
        for (i, v) in u.iter_mut().enumerate() {
            *v = self.axis(i).apply(*v, prev[i], ts);
        }
    }
}

/// MIMO NOILC whose updates keep [`InputLimits`] on the predicted trial.
#[derive(Debug)]
pub struct MimoConstrained {
    inner: MimoRiccati,
    limits: InputLimits,
    /// `A`, `B` (feedforward columns), `C`, `K`, row-major.
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    k: Vec<f64>,
    n: usize,
    m: usize,
    p: usize,
    horizon: usize,
    /// `d_u(t)`, `t = 0..N-1`, time-major.
    d_u: Vec<f64>,
    weights: MimoWeights,
    /// `rate_max,i Ts` per input (infinite without a rate limit).
    step: Vec<f64>,
}

/// The sum of the terms, the first taken as it is (a single term is
/// itself, bit for bit, as a per-axis weight's one product).
fn sum_nonzero(mut terms: impl Iterator<Item = f64>) -> f64 {
    let first = terms.next().unwrap_or(0.0);
    terms.fold(first, |a, b| a + b)
}

fn row_major(x: &faer::Mat<f64>) -> Vec<f64> {
    (0..x.nrows())
        .flat_map(|i| (0..x.ncols()).map(move |j| x[(i, j)]))
        .collect()
}

impl MimoConstrained {
    /// The learner for the model loop `lp` tracking `y_d(0..N)`, weights as
    /// [`MimoRiccati::new`].
    pub fn new(
        lp: &DecentralisedLoop,
        y_d: &[Vec<f64>],
        weights: &MimoWeights,
        limits: InputLimits,
    ) -> Result<Self> {
        let m = lp.axes();
        limits.check_start(m, lp.ts)?;
        let step = (0..m).map(|i| limits.axis(i).max_step(lp.ts)).collect();
        let horizon = y_d.len().saturating_sub(1);
        let inner = MimoRiccati::new(lp, horizon, weights)?;
        let sys = lp.feedforward_system()?;
        let zero = vec![vec![0.0; m]; horizon];
        let d_u: Vec<f64> = lp.simulate(y_d, &zero)?.u[..horizon]
            .iter()
            .flatten()
            .copied()
            .collect();
        Ok(Self {
            inner,
            limits,
            a: row_major(sys.a()),
            b: row_major(sys.b()),
            c: row_major(sys.c()),
            k: row_major(&lp.k_fb),
            n: sys.order(),
            m,
            p: sys.outputs(),
            horizon,
            d_u,
            weights: weights.clone(),
            step,
        })
    }

    /// The predicted total input `u(0..N-1)` and output `G u_ff` (`y(1..N)`)
    /// of the model loop for the feedforward `u_ff`, both time-major.
    pub fn predict(&self, u_ff: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (n, m, p) = (self.n, self.m, self.p);
        let mut xi = vec![0.0; n];
        let (mut u, mut y) = (Vec::with_capacity(m * self.horizon), Vec::new());
        for t in 0..self.horizon {
            let ut: Vec<f64> = (0..m)
                .map(|i| {
                    u_ff[t * m + i]
                        + (0..n).map(|j| self.k[i * n + j] * xi[j]).sum::<f64>()
                        + self.d_u[t * m + i]
                })
                .collect();
            let next: Vec<f64> = (0..n)
                .map(|i| {
                    (0..n).map(|j| self.a[i * n + j] * xi[j]).sum::<f64>()
                        + (0..m)
                            .map(|j| self.b[i * m + j] * u_ff[t * m + j])
                            .sum::<f64>()
                })
                .collect();
            xi = next;
            y.extend((0..p).map(|o| (0..n).map(|j| self.c[o * n + j] * xi[j]).sum::<f64>()));
            u.extend(ut);
        }
        (u, y)
    }

    fn within(&self, u: &[f64]) -> bool {
        let m = self.m;
        u.iter().enumerate().all(|(k, v)| {
            let i = k % m;
            let prev = if k >= m { u[k - m] } else { 0.0 };
            *v >= self.limits.u_min[i] - 1e-12
                && *v <= self.limits.u_max[i] + 1e-12
                && (v - prev).abs() <= self.step[i] + 1e-12
        })
    }

    /// The QP's cost on the stage variables `[u(t), xi(t + 1)]`: the upper
    /// triangle of `P` (off-diagonal pairs added once, for `(j, l)`, `l > j`,
    /// as Clarabel reads it) and the linear term, for the feedforward `u_k`
    /// and the predicted error's offset `c_k` (module docs).
    fn cost(&self, u_k: &[f64], c_k: &[f64]) -> (Triplets, Vec<f64>) {
        let (n, m, p, len) = (self.n, self.m, self.p, self.horizon);
        let w = m + n;
        let ui = |t: usize, i: usize| t * w + i;
        let xi = |t: usize, j: usize| t * w + m + j;
        let mut pm = Triplets::default();
        let mut lin = vec![0.0; len * w];
        let add = |pm: &mut Triplets, i: usize, j: usize, v: f64| pm.push(i.min(j), i.max(j), v);
        // Zero entries of the blocks are skipped: a diagonal weight pushes
        // exactly the per-axis terms.
        let nonzero = |b: &[f64], i: usize, cols: usize| {
            (0..cols)
                .filter(move |l| b[i * cols + l] != 0.0)
                .collect::<Vec<_>>()
        };
        for t in 0..len {
            let rho = self.weights.rho(t);
            let rt = self.weights.r.block(t);
            let qt = self.weights.q.block(t);
            for i in 0..m {
                let row = nonzero(&rho, i, m);
                // g = rho_t d_u(t) + R_t u_k(t): the linear term of z = u - K xi.
                let g = sum_nonzero(row.iter().map(|&l| rho[i * m + l] * self.d_u[t * m + l]))
                    + sum_nonzero(
                        nonzero(rt, i, m)
                            .into_iter()
                            .map(|l| rt[i * m + l] * u_k[t * m + l]),
                    );
                for &l in row.iter().filter(|&&l| l >= i) {
                    add(&mut pm, ui(t, i), ui(t, l), rho[i * m + l]);
                }
                lin[ui(t, i)] -= g;
                if t > 0 {
                    for j in 0..n {
                        let kij = self.k[i * n + j];
                        for &i2 in &row {
                            // -(rho_t K)[i, j], one term per nonzero rho_t[i, i2].
                            let v = -rho[i * m + i2] * self.k[i2 * n + j];
                            add(&mut pm, xi(t - 1, j), ui(t, i), v);
                        }
                        lin[xi(t - 1, j)] += g * kij;
                        for &i2 in &row {
                            let w = rho[i * m + i2];
                            for l in j..n {
                                let v = w * kij * self.k[i2 * n + l];
                                add(&mut pm, xi(t - 1, j), xi(t - 1, l), v);
                            }
                        }
                    }
                }
            }
            for o in 0..p {
                for o2 in nonzero(qt, o, p) {
                    let q = qt[o * p + o2];
                    for j in 0..n {
                        let coj = self.c[o * n + j];
                        lin[xi(t, j)] -= q * c_k[t * p + o2] * coj;
                        for l in j..n {
                            add(&mut pm, xi(t, j), xi(t, l), q * coj * self.c[o2 * n + l]);
                        }
                    }
                }
            }
        }
        (pm, lin)
    }

    /// The QP's solution: the next feedforward (module docs).
    fn solve(&self, u_k: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        let (n, m, len) = (self.n, self.m, self.horizon);
        let w = m + n;
        let ui = |t: usize, i: usize| t * w + i;
        let xi = |t: usize, j: usize| t * w + m + j;
        let (_, gu) = self.predict(u_k);
        let c_k: Vec<f64> = e.iter().zip(&gu).map(|(a, b)| a + b).collect();
        let (pm, lin) = self.cost(u_k, &c_k);
        let p_mat = pm.matrix(len * w, len * w);
        let mut a = Triplets::default();
        let mut b = Vec::new();
        let mut row = 0;
        for t in 0..len {
            for i in 0..n {
                a.push(row, xi(t, i), 1.0);
                if t > 0 {
                    for j in 0..n {
                        let bk: f64 = (0..m).map(|l| self.b[i * m + l] * self.k[l * n + j]).sum();
                        a.push(row, xi(t - 1, j), -(self.a[i * n + j] - bk));
                    }
                }
                let mut rhs = 0.0;
                for l in 0..m {
                    a.push(row, ui(t, l), -self.b[i * m + l]);
                    rhs -= self.b[i * m + l] * self.d_u[t * m + l];
                }
                b.push(rhs);
                row += 1;
            }
        }
        let n_eq = row;
        for t in 0..len {
            for i in 0..m {
                a.push(row, ui(t, i), 1.0);
                b.push(self.limits.u_max[i]);
                a.push(row + 1, ui(t, i), -1.0);
                b.push(-self.limits.u_min[i]);
                row += 2;
                // |u_i(t) - u_i(t-1)| <= rate_max,i Ts, u(-1) = 0.
                if self.step[i].is_finite() {
                    a.push(row, ui(t, i), 1.0);
                    a.push(row + 1, ui(t, i), -1.0);
                    if t > 0 {
                        a.push(row, ui(t - 1, i), -1.0);
                        a.push(row + 1, ui(t - 1, i), 1.0);
                    }
                    b.push(self.step[i]);
                    b.push(self.step[i]);
                    row += 2;
                }
            }
        }
        let qp = Qp {
            p: p_mat,
            lin,
            a: a.matrix(row, len * w),
            b,
            n_eq,
        };
        let sol = clarabel(&qp, crate::ilc::constrained::MAX_QP_ITERATIONS)?;
        let x = &sol.x;
        let mut next = Vec::with_capacity(len * m);
        for t in 0..len {
            for i in 0..m {
                let kx: f64 = if t > 0 {
                    (0..n).map(|j| self.k[i * n + j] * x[xi(t - 1, j)]).sum()
                } else {
                    0.0
                };
                next.push(x[ui(t, i)] - kx - self.d_u[t * m + i]);
            }
        }
        check_finite("constrained NOILC update", &next)?;
        Ok(next)
    }
}

impl MimoLearner for MimoConstrained {
    fn update(&self, u: &[f64], e: &[f64]) -> Result<Vec<f64>> {
        let free = self.inner.update(u, e)?;
        if self.within(&self.predict(&free).0) {
            return Ok(free);
        }
        self.solve(u, e)
    }
}

impl DecentralisedLoop {
    /// One trial behind a drive with per-input limits: the PIDs (2.5) run on
    /// the error sample by sample and the total input `u_ff + C_i e_i` is
    /// clipped to the box and, with rate limits, to `rate_max,i Ts` of the
    /// input applied the sample before ([`Actuator::apply`]) before it
    /// reaches the plant (no anti-windup); the trial's `u` is the input the
    /// drive applied.
    pub fn simulate_limited(
        &self,
        y_d: &[Vec<f64>],
        u_ff: &[Vec<f64>],
        limits: &InputLimits,
    ) -> Result<super::MimoTrial> {
        limits.check_start(self.m, self.ts)?;
        if y_d.len() != u_ff.len() + 1 {
            return Err(Error::DimensionMismatch {
                what: "feedforward u_ff(0..N-1) for the reference y_d(0..N)",
                expected: y_d.len().saturating_sub(1),
                found: u_ff.len(),
            });
        }
        let plant = &self.plant;
        let (n, m, p) = (plant.order(), plant.inputs(), plant.outputs());
        let mut run = self.controller.runner(p, self.ts)?;
        let mut x = vec![0.0; n];
        let mut applied = vec![0.0; m];
        let (mut ys, mut es, mut us): (Signals, Signals, Signals) = (vec![], vec![], vec![]);
        for (t, r) in y_d.iter().enumerate() {
            let y: Vec<f64> = (0..p)
                .map(|o| (0..n).map(|j| plant.c()[(o, j)] * x[j]).sum())
                .collect();
            let e: Vec<f64> = r.iter().zip(&y).map(|(a, b)| a - b).collect();
            let ff = &u_ff[t.min(u_ff.len() - 1)];
            let fb = run.step(&e);
            let mut u: Vec<f64> = (0..m).map(|i| ff[i] + fb[i]).collect();
            limits.apply(&mut u, &applied, self.ts);
            applied.clone_from(&u);
            x = (0..n)
                .map(|i| {
                    (0..n).map(|j| plant.a()[(i, j)] * x[j]).sum::<f64>()
                        + (0..m).map(|j| plant.b()[(i, j)] * u[j]).sum::<f64>()
                })
                .collect();
            check_finite("output y(t)", &y)?;
            ys.push(y);
            es.push(e);
            us.push(u);
        }
        Ok(super::MimoTrial {
            y: ys,
            e: es,
            u: us,
        })
    }
}

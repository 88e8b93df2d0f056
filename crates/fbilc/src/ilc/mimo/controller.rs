//! The feedback controller of a loop with several axes (issue 28, item 1
//! and 2): one SISO controller per axis (the PID (2.5) or any proper LTI
//! [`Controller`], on the pair `i -> i`: `u_fb,i = C_i e_i`), or one full
//! MIMO LTI controller from every error to every input, `u_fb = C(z) e`.
//!
//! Either is a discrete state space `(A_c, B_c, C_c, D_c)` from `e` (`p`) to
//! `u_fb` (`m`): per axis, the block-diagonal of the axes' realisations
//! ([`Controller::discrete`]). Sample by sample, a PID runs its own
//! difference equation ([`crate::plant::Pid`]), any other controller its
//! state space.

use crate::error::{Error, Result};
use crate::plant::mimo::MimoSs;
use crate::plant::{Controller, Pid, PidGains};
use faer::{c64, Mat};

/// A loop's controller on several axes (module docs).
#[derive(Debug, Clone, PartialEq)]
pub enum MimoController {
    /// One SISO controller per axis.
    PerAxis(Vec<Controller>),
    /// A full discrete LTI controller from the `p` errors to the `m` inputs.
    Full(Box<MimoSs>),
}

/// `(A_c, B_c, C_c, D_c)`: `nc x nc`, `nc x p`, `m x nc`, `m x p`.
pub struct ControllerMatrices {
    /// `A_c`.
    pub a: Mat<f64>,
    /// `B_c`.
    pub b: Mat<f64>,
    /// `C_c`.
    pub c: Mat<f64>,
    /// `D_c`.
    pub d: Mat<f64>,
}

fn invalid(reason: String) -> Error {
    Error::InvalidParameter {
        name: "controller",
        reason,
    }
}

impl MimoController {
    /// One PID (2.5) per axis.
    pub fn pids(gains: &[PidGains]) -> Self {
        Self::PerAxis(gains.iter().map(|g| Controller::Pid(*g)).collect())
    }

    /// The PIDs when every axis has the PID (2.5).
    pub fn pid_gains(&self) -> Option<Vec<PidGains>> {
        match self {
            Self::PerAxis(c) => c.iter().map(Controller::pid_gains).collect(),
            Self::Full(_) => None,
        }
    }

    /// Checks the controller against a loop of `m` inputs, `p` outputs,
    /// sampled at `ts`.
    pub fn check(&self, m: usize, p: usize, ts: f64) -> Result<()> {
        match self {
            Self::PerAxis(c) if c.len() != m || m != p => Err(invalid(format!(
                "a controller per axis needs a square plant and one controller per axis: the \
                 plant has {m} inputs and {p} outputs, {} controllers were given",
                c.len()
            ))),
            Self::PerAxis(c) => {
                for (i, k) in c.iter().enumerate() {
                    k.discrete(ts)
                        .map_err(|e| invalid(format!("axis {i}: {e}")))?;
                }
                Ok(())
            }
            Self::Full(k) => {
                if (k.inputs(), k.outputs()) != (p, m) {
                    return Err(invalid(format!(
                        "a full controller maps the {p} errors to the {m} inputs: it has {} \
                         inputs and {} outputs",
                        k.inputs(),
                        k.outputs()
                    )));
                }
                match k.ts() {
                    Some(t) if (t - ts).abs() <= 1e-12 * ts => Ok(()),
                    Some(t) => Err(invalid(format!("samples at {t} s, the loop at {ts} s"))),
                    None => Err(invalid(
                        "must be discrete: discretise it first (c2d_zoh)".into(),
                    )),
                }
            }
        }
    }

    /// The controller's discrete state space at `ts` (module docs).
    pub fn matrices(&self, p: usize, ts: f64) -> Result<ControllerMatrices> {
        match self {
            Self::Full(k) => Ok(ControllerMatrices {
                a: k.a().clone(),
                b: k.b().clone(),
                c: k.c().clone(),
                d: k.d().clone(),
            }),
            Self::PerAxis(c) => {
                let parts = c
                    .iter()
                    .map(|k| k.discrete(ts))
                    .collect::<Result<Vec<_>>>()?;
                let m = parts.len();
                let offsets: Vec<usize> = parts
                    .iter()
                    .scan(0, |acc, s| {
                        let o = *acc;
                        *acc += s.order();
                        Some(o)
                    })
                    .collect();
                let nc: usize = parts.iter().map(|s| s.order()).sum();
                let axis_of = |j: usize| (0..m).rfind(|&k| offsets[k] <= j).unwrap_or(0);
                let a = Mat::from_fn(nc, nc, |i, j| {
                    let (ki, kj) = (axis_of(i), axis_of(j));
                    if ki == kj {
                        parts[ki].a()[(i - offsets[ki], j - offsets[kj])]
                    } else {
                        0.0
                    }
                });
                let b = Mat::from_fn(nc, p, |i, k| {
                    let ki = axis_of(i);
                    if ki == k {
                        parts[ki].b()[i - offsets[ki]]
                    } else {
                        0.0
                    }
                });
                let cm = Mat::from_fn(m, nc, |k, j| {
                    let kj = axis_of(j);
                    if kj == k {
                        parts[kj].c()[j - offsets[kj]]
                    } else {
                        0.0
                    }
                });
                let d = Mat::from_fn(m, p, |i, j| if i == j { parts[i].d() } else { 0.0 });
                Ok(ControllerMatrices { a, b, c: cm, d })
            }
        }
    }

    /// `C(e^{j omega ts})` (`m x p`).
    pub fn response(&self, omega: f64, ts: f64) -> Result<Mat<c64>> {
        match self {
            Self::Full(k) => k.frequency_response(omega),
            Self::PerAxis(c) => {
                let diag: Vec<c64> = c.iter().map(|k| k.response(omega, ts)).collect();
                let zero = c64::new(0.0, 0.0);
                Ok(Mat::from_fn(diag.len(), diag.len(), |i, j| {
                    if i == j {
                        diag[i]
                    } else {
                        zero
                    }
                }))
            }
        }
    }

    /// The responses of the axes' controllers (`None` for a full one).
    pub fn axis_responses(&self, omega: f64, ts: f64) -> Option<Vec<c64>> {
        match self {
            Self::PerAxis(c) => Some(c.iter().map(|k| k.response(omega, ts)).collect()),
            Self::Full(_) => None,
        }
    }

    /// One line for reports.
    pub fn describe(&self) -> String {
        match self {
            Self::PerAxis(c) => c
                .iter()
                .enumerate()
                .map(|(i, k)| format!("axis {i}: {}", k.describe()))
                .collect::<Vec<_>>()
                .join("; "),
            Self::Full(k) => format!(
                "a full MIMO LTI controller of order {} ({} errors to {} inputs)",
                k.order(),
                k.inputs(),
                k.outputs()
            ),
        }
    }

    /// The controller run sample by sample from rest.
    pub fn runner(&self, p: usize, ts: f64) -> Result<ControllerRun> {
        Ok(match self {
            Self::PerAxis(c) if c.iter().all(|k| k.pid_gains().is_some()) => ControllerRun::Pids(
                c.iter()
                    .map(|k| Pid::new(k.pid_gains().expect("checked"), ts))
                    .collect::<Result<_>>()?,
            ),
            _ => {
                let m = self.matrices(p, ts)?;
                ControllerRun::StateSpace {
                    x: vec![0.0; m.a.nrows()],
                    m: Box::new(m),
                }
            }
        })
    }
}

/// A controller's state while a trial runs.
pub enum ControllerRun {
    /// Each axis's PID (2.5), its own difference equation.
    Pids(Vec<Pid>),
    /// The state space and its state.
    StateSpace {
        /// The matrices.
        m: Box<ControllerMatrices>,
        /// The state.
        x: Vec<f64>,
    },
}

impl ControllerRun {
    /// `u_fb(t)` from `e(t)`, advancing the state.
    pub fn step(&mut self, e: &[f64]) -> Vec<f64> {
        match self {
            Self::Pids(p) => p.iter_mut().zip(e).map(|(c, &v)| c.step(v)).collect(),
            Self::StateSpace { m, x } => {
                let (nc, outs, ins) = (m.a.nrows(), m.c.nrows(), m.b.ncols());
                let u = (0..outs)
                    .map(|i| {
                        (0..nc).map(|j| m.c[(i, j)] * x[j]).sum::<f64>()
                            + (0..ins).map(|j| m.d[(i, j)] * e[j]).sum::<f64>()
                    })
                    .collect();
                *x = (0..nc)
                    .map(|i| {
                        (0..nc).map(|j| m.a[(i, j)] * x[j]).sum::<f64>()
                            + (0..ins).map(|j| m.b[(i, j)] * e[j]).sum::<f64>()
                    })
                    .collect();
                u
            }
        }
    }
}

//! Reference trajectories: the paper's known task and its varying tasks.
//!
//! A [`Trajectory`] is a sequence of segments over `[0, duration]`; each
//! segment is a [`Shape`] evaluated at *absolute* time from its start time on.
//! Sampling at `Ts` gives `y_d(0..N)` with `N = duration / Ts` (which must be
//! an integer).
//!
//! The varying tasks of Section 5.2/5.3 are read as one 20 s run each: the
//! known parabola `y_d(t) = 1.25 t (10 - t)` over `[0, 10]` s, then the new
//! trajectory over `(10, 20]` s. This matches (5.4), which is defined on
//! `[10, 20]`, and joins continuously (all three are 0 at `t = 10`). The
//! "new part" of a varying task is the samples after 10 s.

use crate::error::{check_finite, check_ts, Error, Result};

/// One analytic piece of a reference.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// `amplitude * t * (period - t)`: the known task of Section 5.1 with
    /// `amplitude = 1.25`, `period = T = 10`.
    Parabola {
        /// Scale.
        amplitude: f64,
        /// The `T` of `t (T - t)`.
        period: f64,
    },
    /// `|amplitude * sin(omega t)|`: `y_r1` of Section 5.2 with
    /// `amplitude = 10`, `omega = 0.2 pi`.
    AbsSine {
        /// Peak value.
        amplitude: f64,
        /// Angular frequency, rad/s.
        omega: f64,
    },
    /// `y_r2` of (5.4), defined on `[10, 20]` s: ramps of slope 10 and holds
    /// at 30 and 60.
    PaperYr2,
    /// Linear interpolation through `(t, y)` points, held flat outside them.
    PiecewiseLinear(Vec<(f64, f64)>),
    /// A constant.
    Constant(f64),
    /// Samples `y_d(k ts)`, `k = 0..`, of a reference the user measured or
    /// generated (a CSV file or an array): evaluated at the sample times of
    /// the same `ts` only (sampling at another `ts` is an error).
    Sampled {
        /// The samples' spacing, seconds.
        ts: f64,
        /// `y_d(0), y_d(ts), ...`.
        values: Vec<f64>,
    },
}

impl Shape {
    /// The value at absolute time `t`.
    pub fn eval(&self, t: f64) -> f64 {
        match self {
            Shape::Parabola { amplitude, period } => amplitude * t * (period - t),
            Shape::AbsSine { amplitude, omega } => (amplitude * (omega * t).sin()).abs(),
            Shape::PaperYr2 => {
                if t <= 13.0 {
                    10.0 * (t - 10.0)
                } else if t <= 15.0 {
                    30.0
                } else if t <= 18.0 {
                    30.0 + 10.0 * (t - 15.0)
                } else {
                    60.0
                }
            }
            Shape::PiecewiseLinear(points) => {
                let Some(first) = points.first() else {
                    return 0.0;
                };
                if t <= first.0 {
                    return first.1;
                }
                for w in points.windows(2) {
                    let ((t0, y0), (t1, y1)) = (w[0], w[1]);
                    if t <= t1 {
                        return if t1 > t0 {
                            y0 + (y1 - y0) * (t - t0) / (t1 - t0)
                        } else {
                            y1
                        };
                    }
                }
                points[points.len() - 1].1
            }
            Shape::Constant(c) => *c,
            Shape::Sampled { ts, values } => {
                let k = (t / ts).round().max(0.0) as usize;
                values
                    .get(k.min(values.len().saturating_sub(1)))
                    .copied()
                    .unwrap_or(0.0)
            }
        }
    }

    fn check(&self) -> Result<()> {
        let bad = |reason: String| {
            Err(Error::InvalidParameter {
                name: "reference shape",
                reason,
            })
        };
        match self {
            Shape::Parabola { amplitude, period }
                if !(amplitude.is_finite() && period.is_finite()) =>
            {
                bad(format!(
                    "parabola needs finite amplitude and period, got {amplitude}, {period}"
                ))
            }
            Shape::Parabola { period, .. } if *period <= 0.0 => bad(format!(
                "parabola needs a period > 0 (the time it returns to 0), got {period}"
            )),
            Shape::AbsSine { amplitude, omega }
                if !(amplitude.is_finite() && omega.is_finite()) =>
            {
                bad(format!(
                    "abs_sine needs finite amplitude and omega, got {amplitude}, {omega}"
                ))
            }
            Shape::PiecewiseLinear(p) if p.is_empty() => {
                bad("piecewise_linear needs at least one point".into())
            }
            Shape::PiecewiseLinear(p) => {
                if p.iter().any(|(t, y)| !(t.is_finite() && y.is_finite())) {
                    return bad("piecewise_linear points must be finite".into());
                }
                if p.windows(2).any(|w| w[1].0 < w[0].0) {
                    return bad("piecewise_linear times must be non-decreasing".into());
                }
                Ok(())
            }
            Shape::Constant(c) if !c.is_finite() => {
                bad(format!("constant must be finite, got {c}"))
            }
            Shape::Sampled { ts, values } => {
                check_ts(*ts)?;
                if values.len() < 2 {
                    return bad(format!(
                        "a sampled reference needs at least 2 samples (t = 0..N), got {}",
                        values.len()
                    ));
                }
                check_finite("reference samples", values)
            }
            _ => Ok(()),
        }
    }
}

/// A reference over `[0, duration]` made of segments.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    duration: f64,
    segments: Vec<(f64, Shape)>,
}

impl Trajectory {
    /// One shape over the whole duration.
    pub fn single(duration: f64, shape: Shape) -> Result<Self> {
        Self::new(duration, vec![(0.0, shape)])
    }

    /// Segments `(start_time, shape)`; the first must start at 0 and starts
    /// must increase. A sample at time `t` takes the last segment with
    /// `start <= t`.
    pub fn new(duration: f64, segments: Vec<(f64, Shape)>) -> Result<Self> {
        if !(duration.is_finite() && duration > 0.0) {
            return Err(Error::InvalidParameter {
                name: "reference duration",
                reason: format!("must be positive and finite, got {duration}"),
            });
        }
        match segments.first() {
            Some((s, _)) if *s == 0.0 => {}
            _ => {
                return Err(Error::InvalidParameter {
                    name: "reference segments",
                    reason: "the first segment must start at t = 0".into(),
                })
            }
        }
        for w in segments.windows(2) {
            if !w[1].0.is_finite() || w[1].0 <= w[0].0 || w[1].0 >= duration {
                return Err(Error::InvalidParameter {
                    name: "reference segments",
                    reason: format!(
                        "segment starts must increase and lie inside [0, {duration}), got {} after {}",
                        w[1].0, w[0].0
                    ),
                });
            }
        }
        for (_, s) in &segments {
            s.check()?;
        }
        Ok(Self { duration, segments })
    }

    /// Duration in seconds.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// A reference given by its samples `y_d(0..N)` at spacing `ts`
    /// ([`Shape::Sampled`]); its duration is `N ts`.
    pub fn from_samples(ts: f64, values: Vec<f64>) -> Result<Self> {
        check_ts(ts)?;
        let duration = (values.len().saturating_sub(1)) as f64 * ts;
        let shape = Shape::Sampled { ts, values };
        shape.check()?;
        Self::single(duration, shape)
    }

    /// The start time of the last segment: where a varying task's new part begins.
    pub fn last_segment_start(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.0)
    }

    /// Number of lifted samples `N = duration / ts`.
    pub fn samples(&self, ts: f64) -> Result<usize> {
        samples_in(self.duration, ts)
    }

    /// `y_d(t * ts)` for `t = 0..=N`.
    pub fn sample(&self, ts: f64) -> Result<Vec<f64>> {
        for (_, shape) in &self.segments {
            if let Shape::Sampled { ts: own, .. } = shape {
                if (own - ts).abs() > 1e-9 * ts {
                    return Err(Error::InvalidParameter {
                        name: "reference samples",
                        reason: format!(
                            "they are spaced by {own} s, but the model's sample time is {ts} s; \
                             give one sample per Ts"
                        ),
                    });
                }
            }
        }
        let n = self.samples(ts)?;
        let y: Vec<f64> = (0..=n)
            .map(|k| {
                let t = k as f64 * ts;
                let shape = &self
                    .segments
                    .iter()
                    .rev()
                    .find(|(s, _)| *s <= t + 1e-9 * ts)
                    .expect("first segment starts at 0")
                    .1;
                shape.eval(t)
            })
            .collect();
        check_finite("reference y_d", &y)?;
        Ok(y)
    }
}

/// `duration / ts` as an integer, or an error if it is not one.
pub fn samples_in(duration: f64, ts: f64) -> Result<usize> {
    check_ts(ts)?;
    let n = duration / ts;
    let rounded = n.round();
    if rounded.is_finite() && rounded > crate::error::MAX_SAMPLES as f64 {
        return Err(Error::OverLimit {
            name: "reference samples (duration / Ts)",
            value: rounded.min(u64::MAX as f64) as u64,
            max: crate::error::MAX_SAMPLES as u64,
            why: "the signals of one trial alone would need gigabytes",
        });
    }
    if !rounded.is_finite() || rounded < 1.0 || (n - rounded).abs() > 1e-6 {
        return Err(Error::InvalidParameter {
            name: "reference duration",
            reason: format!("{duration} s is not a whole number (>= 1) of samples of Ts = {ts} s"),
        });
    }
    Ok(rounded as usize)
}

/// The known task of Section 5.1: `y_d(t) = 1.25 t (10 - t)` over 10 s.
pub fn paper_known_task() -> Trajectory {
    Trajectory::single(
        10.0,
        Shape::Parabola {
            amplitude: 1.25,
            period: 10.0,
        },
    )
    .expect("valid")
}

fn known_then(shape: Shape) -> Trajectory {
    Trajectory::new(
        20.0,
        vec![
            (
                0.0,
                Shape::Parabola {
                    amplitude: 1.25,
                    period: 10.0,
                },
            ),
            (10.0, shape),
        ],
    )
    .expect("valid")
}

/// Varying task 1: the known parabola, then `y_r1(t) = |10 sin(0.2 pi t)|` over (10, 20] s.
pub fn paper_varying_yr1() -> Trajectory {
    known_then(Shape::AbsSine {
        amplitude: 10.0,
        omega: 0.2 * std::f64::consts::PI,
    })
}

/// Varying task 2: the known parabola, then `y_r2` of (5.4) over (10, 20] s.
pub fn paper_varying_yr2() -> Trajectory {
    known_then(Shape::PaperYr2)
}

#[cfg(test)]
#[allow(clippy::excessive_precision)] // reference values pasted as printed
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn paper_references() {
        let k = paper_known_task().sample(0.01).unwrap();
        assert_eq!(k.len(), 1001);
        assert_relative_eq!(k[500], 31.25, epsilon = 1e-12);
        assert_eq!(k[0], 0.0);
        let y2 = paper_varying_yr2().sample(0.01).unwrap();
        assert_eq!(y2.len(), 2001);
        assert_relative_eq!(y2[1000], 0.0, epsilon = 1e-12);
        assert_relative_eq!(y2[1300], 30.0, epsilon = 1e-9);
        assert_relative_eq!(y2[1400], 30.0, epsilon = 1e-9);
        assert_relative_eq!(y2[1650], 45.0, epsilon = 1e-9);
        assert_relative_eq!(y2[2000], 60.0, epsilon = 1e-9);
        let y1 = paper_varying_yr1().sample(0.01).unwrap();
        assert_relative_eq!(y1[1250], 10.0, epsilon = 1e-9);
        assert_relative_eq!(y1[1500], 0.0, epsilon = 1e-9);
        assert_relative_eq!(y1[250], 1.25 * 2.5 * 7.5, epsilon = 1e-12);
    }

    #[test]
    fn bad_durations_are_errors() {
        assert_eq!(
            samples_in(1.005, 0.01).unwrap_err().to_string(),
            "invalid reference duration: 1.005 s is not a whole number (>= 1) of samples of Ts = 0.01 s"
        );
        assert!(Trajectory::new(5.0, vec![(1.0, Shape::Constant(1.0))]).is_err());
    }

    #[test]
    fn piecewise_linear_interpolates_and_holds() {
        let s = Shape::PiecewiseLinear(vec![(1.0, 0.0), (2.0, 10.0)]);
        assert_eq!(s.eval(0.0), 0.0);
        assert_eq!(s.eval(1.5), 5.0);
        assert_eq!(s.eval(3.0), 10.0);
    }
}

//! The guard's state ([`fbilc::ilc::guard::GuardState`]) as `state.json`
//! keeps it: the best trial, the step, the previous trial, the
//! identification's statistics and the corrected loop (rig workflow,
//! docs/robust-learning.md).

use fbilc::ilc::guard::{BestTrial, GuardState, Previous};
use fbilc::ilc::identify::PairStats;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GuardJson {
    pub best_trial: Option<usize>,
    pub best_ms: Option<f64>,
    pub best_u_ff: Option<Vec<f64>>,
    pub best_e: Option<Vec<f64>>,
    pub step: f64,
    pub reverts: usize,
    pub floor_trials: usize,
    /// The average repeating error (`noise_gain = "decreasing"`); absent in
    /// a state written before it existed.
    #[serde(default)]
    pub repeat: Option<Vec<f64>>,
    pub sigma: Option<f64>,
    pub previous: Option<PreviousJson>,
    pub pairs: Option<PairsJson>,
    pub planned: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PreviousJson {
    pub a: Vec<f64>,
    pub e: Vec<f64>,
    pub e_full: Vec<f64>,
    pub u: Vec<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PairsJson {
    pub len: usize,
    pub s: Vec<f64>,
    pub b: Vec<f64>,
    pub rr: f64,
    pub yy: f64,
    pub equations: usize,
    pub pairs: usize,
}

impl From<&GuardState> for GuardJson {
    fn from(g: &GuardState) -> Self {
        Self {
            best_trial: g.best.as_ref().map(|b| b.trial),
            best_ms: g.best.as_ref().map(|b| b.ms),
            best_u_ff: g.best.as_ref().map(|b| b.u_ff.clone()),
            best_e: g.best.as_ref().map(|b| b.e.clone()),
            step: g.step,
            reverts: g.reverts,
            floor_trials: g.floor_trials,
            repeat: g.repeat.clone(),
            sigma: g.sigma,
            previous: g.previous.as_ref().map(|p| PreviousJson {
                a: p.a.clone(),
                e: p.e.clone(),
                e_full: p.e_full.clone(),
                u: p.u.clone(),
            }),
            pairs: g.pairs.as_ref().map(|p| PairsJson {
                len: p.len,
                s: p.s.clone(),
                b: p.b.clone(),
                rr: p.rr,
                yy: p.yy,
                equations: p.equations,
                pairs: p.pairs,
            }),
            planned: g.planned.clone(),
        }
    }
}

impl GuardJson {
    /// The library's state; `None` when the best trial is half present
    /// (the file was edited: the checksum would have caught it first).
    pub fn to_state(&self) -> Option<GuardState> {
        let best = match (self.best_trial, self.best_ms, &self.best_u_ff, &self.best_e) {
            (Some(trial), Some(ms), Some(u_ff), Some(e)) => Some(BestTrial {
                trial,
                ms,
                u_ff: u_ff.clone(),
                e: e.clone(),
            }),
            (None, None, None, None) => None,
            _ => return None,
        };
        Some(GuardState {
            best,
            step: self.step,
            reverts: self.reverts,
            floor_trials: self.floor_trials,
            repeat: self.repeat.clone(),
            sigma: self.sigma,
            previous: self.previous.as_ref().map(|p| Previous {
                a: p.a.clone(),
                e: p.e.clone(),
                e_full: p.e_full.clone(),
                u: p.u.clone(),
            }),
            pairs: self.pairs.as_ref().map(|p| PairStats {
                len: p.len,
                s: p.s.clone(),
                b: p.b.clone(),
                rr: p.rr,
                yy: p.yy,
                equations: p.equations,
                pairs: p.pairs,
            }),
            planned: self.planned.clone(),
        })
    }

    /// Every number of the guard's state is finite (JSON cannot hold others).
    pub fn all_finite(&self) -> bool {
        let vecs = [
            self.best_u_ff.as_deref(),
            self.best_e.as_deref(),
            self.previous.as_ref().map(|p| p.a.as_slice()),
            self.previous.as_ref().map(|p| p.e.as_slice()),
            self.previous.as_ref().map(|p| p.e_full.as_slice()),
            self.previous.as_ref().map(|p| p.u.as_slice()),
            self.pairs.as_ref().map(|p| p.s.as_slice()),
            self.pairs.as_ref().map(|p| p.b.as_slice()),
            self.planned.as_deref(),
            self.repeat.as_deref(),
        ];
        let scalars = [
            Some(self.step),
            self.best_ms,
            self.sigma,
            self.pairs.as_ref().map(|p| p.rr),
            self.pairs.as_ref().map(|p| p.yy),
        ];
        vecs.iter()
            .flatten()
            .all(|v| v.iter().all(|x| x.is_finite()))
            && scalars.iter().flatten().all(|x| x.is_finite())
    }
}

//! A classic law's convergence over the uncertainty set (issue 25, item 4):
//! the law ([`crate::ilc::laws`]) built on the model and run on each drawn
//! plant `G_actual (I + w Lambda)` of the uncertainty study (4.25), with the
//! study's own draws (its seed, one stream per run).
//!
//! - For a causal `Lambda` (a stable second-order filter, LTI), the
//!   long-trial condition against frequency on every draw: `|Q|^2 |1 - L G
//!   (1 + w Lambda)|` or `|1 - beta conj(G) G (1 + w Lambda)|` (the
//!   model-free law's adjoint is the drawn plant's own), its supremum per
//!   draw and its band (least and greatest over the draws) at each frequency.
//! - For a diagonal (time-varying) `Lambda` there is no frequency response:
//!   only the lifted iteration matrix tells.
//! - For trials up to [`LIFTED_ANALYSIS_MAX`] samples, the lifted
//!   iteration matrix `T` of every draw: `||T||_2` (monotone convergence
//!   below 1) and its spectral radius.

use super::uncertainty::{study_draws, CausalFilter, Lambda, UncertaintyStructure};
use super::UncertaintyStudy;
use crate::error::Result;
use crate::experiment::CheckedExperiment;
use crate::ilc::laws::{
    frequency_condition_with, lifted_iteration_perturbed, Convergence, Law, LIFTED_ANALYSIS_MAX,
    NO_RATE,
};
use faer::c64;
use rayon::prelude::*;

/// A law's convergence over the drawn plants (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct LawSetConvergence {
    /// The law's name.
    pub law: &'static str,
    /// Draws of `Lambda` (the study's runs).
    pub draws: usize,
    /// The structure of `Lambda`.
    pub structure: UncertaintyStructure,
    /// The frequency grid, rad/s (empty for a diagonal `Lambda`).
    pub omega: Vec<f64>,
    /// The condition's least value over the draws at each frequency.
    pub band_min: Vec<f64>,
    /// Its greatest value over the draws at each frequency.
    pub band_max: Vec<f64>,
    /// The condition on the actual loop without uncertainty (`Lambda = 0`).
    pub unperturbed: Vec<f64>,
    /// `sup_w` of the condition per draw (empty for a diagonal `Lambda`).
    pub frequency_sup: Vec<f64>,
    /// The lifted analysis per draw (empty above [`LIFTED_ANALYSIS_MAX`]).
    pub lifted: Vec<Convergence>,
    /// Draws on which convergence is shown monotone: `||T||_2 < 1 - 1e-6`
    /// when the lifted analysis ran, else the frequency supremum below 1.
    pub monotone_draws: usize,
    /// What was not computed, and why.
    pub notes: Vec<String>,
}

/// `Lambda(e^{j omega Ts})` of a causal draw.
fn filter_response(f: &CausalFilter, omega: f64, ts: f64) -> c64 {
    let zi = c64::new(0.0, -omega * ts).exp();
    let one = c64::new(1.0, 0.0);
    (one * f.b[0] + zi * f.b[1]) / (one - zi * f.a[0] - zi * zi * f.a[1]) * f.gain
}

/// `law`'s convergence over the draws of `study` (module docs).
pub fn law_set_convergence(
    exp: &CheckedExperiment,
    law: &Law,
    study: &UncertaintyStudy,
) -> Result<LawSetConvergence> {
    let (model, plant) = (exp.nominal_loop().linear(), exp.actual_loop().linear());
    let (n, ts, w) = (exp.n(), exp.ts(), study.w_norm);
    let lambdas = study_draws(study, n)?;
    let mut notes = Vec::new();
    let omega = match study.structure {
        UncertaintyStructure::Causal => crate::plant::freq::grid(ts, 2000),
        UncertaintyStructure::Diagonal => {
            notes.push(
                "a diagonal Lambda is time-varying: it has no frequency response, so only the \
                 lifted iteration matrix tells"
                    .into(),
            );
            Vec::new()
        }
    };
    let g: Vec<c64> = omega.iter().map(|&x| plant.path_response(x)).collect();
    let curves: Vec<Vec<f64>> = lambdas
        .par_iter()
        .map(|l| match l {
            Lambda::Filter(f) if !omega.is_empty() => {
                let path = |x: f64| {
                    let k = omega.partition_point(|v| *v < x);
                    let gx = if omega.get(k) == Some(&x) {
                        g[k]
                    } else {
                        plant.path_response(x)
                    };
                    gx * (c64::new(1.0, 0.0) + filter_response(f, x, ts) * w)
                };
                frequency_condition_with(&model, n, law, &omega, &path)
            }
            _ => Ok(Vec::new()),
        })
        .collect::<Result<_>>()?;
    let frequency_sup: Vec<f64> = curves
        .iter()
        .filter(|c| !c.is_empty())
        .map(|c| c.iter().copied().fold(0.0, f64::max))
        .collect();
    let band = |pick: fn(f64, f64) -> f64, start: f64| -> Vec<f64> {
        if frequency_sup.is_empty() {
            return Vec::new();
        }
        (0..omega.len())
            .map(|k| curves.iter().fold(start, |m, c| pick(m, c[k])))
            .collect()
    };
    let (band_min, band_max) = (band(f64::min, f64::INFINITY), band(f64::max, 0.0));
    let unperturbed = if omega.is_empty() {
        Vec::new()
    } else {
        let path = |x: f64| g[omega.partition_point(|v| *v < x).min(g.len() - 1)];
        frequency_condition_with(&model, n, law, &omega, &path)?
    };
    let lifted: Vec<Convergence> = if n <= LIFTED_ANALYSIS_MAX {
        lambdas
            .par_iter()
            .zip(&curves)
            .map(|(l, c)| {
                let sup = c.iter().copied().fold(f64::NAN, f64::max);
                let perturb = |a: &[f64]| -> Result<Vec<f64>> {
                    let la = l.apply(a)?;
                    Ok(a.iter().zip(&la).map(|(x, y)| x + w * y).collect())
                };
                lifted_iteration_perturbed(&model, &plant, n, law, &perturb, sup)
            })
            .collect::<Result<_>>()?
    } else {
        notes.push(format!(
            "N = {n} is above {LIFTED_ANALYSIS_MAX}: the lifted iteration matrices are not formed"
        ));
        Vec::new()
    };
    let monotone_draws = if lifted.is_empty() {
        frequency_sup.iter().filter(|s| **s < 1.0 - NO_RATE).count()
    } else {
        lifted.iter().filter(|c| c.monotone).count()
    };
    Ok(LawSetConvergence {
        law: law.name(),
        draws: study.runs,
        structure: study.structure,
        omega,
        band_min,
        band_max,
        unperturbed,
        frequency_sup,
        lifted,
        monotone_draws,
        notes,
    })
}

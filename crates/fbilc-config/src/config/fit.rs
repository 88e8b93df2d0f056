//! `[fit]`, `[feedforward]` and `[comparison]`: how the learned controllers
//! are fitted and which baselines run.

use anyhow::{anyhow, bail, Result};
use fbilc::experiment::FitSettings;
use fbilc::fit::feedforward::{FeedforwardSettings, FitData, Structure};
use fbilc::fit::{FitConstraints, FitOptions};
use serde::Deserialize;

#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct IftSpec {
    pub iterations: usize,
    pub gamma: f64,
    #[serde(default)]
    pub lambda: f64,
}

#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct PidIlcSpec {
    pub q: f64,
    pub r: f64,
    pub r_theta: Option<[f64; 3]>,
}

/// `[comparison]`: the Section 5.3 baselines (`ift`, `dl_ift`, `pid_ilc`,
/// all three) and/or `laws`, the learning laws to run side by side.
#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct ComparisonSpec {
    pub ift: Option<IftSpec>,
    pub dl_ift: Option<IftSpec>,
    pub pid_ilc: Option<PidIlcSpec>,
    pub laws: Option<Vec<super::learning::LawSpec>>,
}

impl ComparisonSpec {
    /// The baselines, when the section names them (all three or none).
    pub fn build(&self) -> Result<Option<fbilc::experiment::ComparisonSettings>> {
        match (&self.ift, &self.dl_ift, &self.pid_ilc) {
            (Some(a), Some(b), Some(c)) => Self::baselines(a, b, c).map(Some),
            (None, None, None) if self.laws.is_some() => Ok(None),
            _ => anyhow::bail!(
                "comparison: the Section 5.3 baselines run together: give ift, dl_ift and pid_ilc \
                 (or laws = [...] alone for the learning laws)"
            ),
        }
    }

    fn baselines(
        ift_spec: &IftSpec,
        dl_ift_spec: &IftSpec,
        p: &PidIlcSpec,
    ) -> Result<fbilc::experiment::ComparisonSettings> {
        let ift = |s: &IftSpec| fbilc::baselines::IftSettings {
            iterations: s.iterations,
            gamma: s.gamma,
            lambda: s.lambda,
        };
        let settings = fbilc::experiment::ComparisonSettings {
            ift: ift(ift_spec),
            dl_ift: ift(dl_ift_spec),
            pid_ilc: fbilc::baselines::PidIlcSettings {
                q: p.q,
                r: p.r,
                r_theta: p.r_theta,
                trials: 0,
            },
        };
        Ok(settings)
    }
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum FitMethod {
    Literal,
    Constrained,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct FitSpec {
    pub method: FitMethod,
    pub rho_max: Option<f64>,
    pub gain_margin_min: Option<f64>,
    pub phase_margin_min_deg: Option<f64>,
    /// Every gain of the constrained fits `>= 0` (default false).
    pub nonnegative_gains: Option<bool>,
    pub ridge: Option<f64>,
    pub sample_weights: Option<Vec<f64>>,
    /// Further constraint sets to compare with the main one.
    #[serde(default)]
    pub compare: Vec<ConstraintSpec>,
    #[serde(default)]
    pub model_based_reference: bool,
}

/// `[feedforward]`: the learned feedforward F ([`fbilc::fit::feedforward`]).
#[derive(Debug, Deserialize, Clone, Default)]
#[serde(deny_unknown_fields)]
pub struct FeedforwardSpec {
    /// false: no F and no 2-DOF controller.
    pub enabled: Option<bool>,
    /// `auto` (default: both, the better 2-DOF on the known task), `measured`
    /// (y to u) or `reference` (y_d to u_ff).
    pub data: Option<FfDataSpec>,
    /// `auto` (default), `fir`, `iir` or `derivatives`.
    pub structure: Option<FfStructureSpec>,
    pub poles: Option<usize>,
    pub past: Option<usize>,
    pub preview: Option<usize>,
    pub order: Option<usize>,
    pub max_preview: Option<usize>,
    pub ridge: Option<f64>,
    pub rho_max: Option<f64>,
    /// Least damping ratio of a pole of F (default 0.2).
    pub zeta_min: Option<f64>,
    pub trim_start: Option<usize>,
    pub trim_end: Option<usize>,
    pub max_cond: Option<f64>,
    /// Also run NOILC on every varying task itself (default true).
    pub relearn_tasks: Option<bool>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum FfDataSpec {
    Auto,
    Measured,
    Reference,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum FfStructureSpec {
    Auto,
    Fir,
    Iir,
    Derivatives,
}

impl FeedforwardSpec {
    /// The library settings (`None` when disabled) and whether to relearn
    /// the tasks.
    pub fn build(&self) -> Result<(Option<FeedforwardSettings>, bool)> {
        let relearn = self.relearn_tasks.unwrap_or(true);
        if self.enabled == Some(false) {
            let set = [
                ("data", self.data.is_some()),
                ("structure", self.structure.is_some()),
                ("poles", self.poles.is_some()),
                ("past", self.past.is_some()),
                ("preview", self.preview.is_some()),
                ("order", self.order.is_some()),
                ("max_preview", self.max_preview.is_some()),
                ("ridge", self.ridge.is_some()),
                ("rho_max", self.rho_max.is_some()),
                ("zeta_min", self.zeta_min.is_some()),
                ("trim_start", self.trim_start.is_some()),
                ("trim_end", self.trim_end.is_some()),
                ("max_cond", self.max_cond.is_some()),
            ];
            if let Some((k, _)) = set.iter().find(|(_, s)| *s) {
                bail!("feedforward.{k} is set but feedforward.enabled = false");
            }
            return Ok((None, relearn));
        }
        let d = FeedforwardSettings::default();
        let kind = self.structure.unwrap_or(FfStructureSpec::Auto);
        let unused = |keys: &[(&str, bool)]| -> Result<()> {
            if let Some((k, _)) = keys.iter().find(|(_, s)| *s) {
                bail!(
                    "feedforward.{k} does not apply to structure = \"{}\"",
                    match kind {
                        FfStructureSpec::Auto => "auto",
                        FfStructureSpec::Fir => "fir",
                        FfStructureSpec::Iir => "iir",
                        FfStructureSpec::Derivatives => "derivatives",
                    }
                );
            }
            Ok(())
        };
        let need = |k: &str, v: Option<usize>| -> Result<usize> {
            v.ok_or_else(|| anyhow!("feedforward.{k} is required with this structure"))
        };
        let structure = match kind {
            FfStructureSpec::Auto => {
                unused(&[
                    ("poles", self.poles.is_some()),
                    ("past", self.past.is_some()),
                    ("preview", self.preview.is_some()),
                    ("order", self.order.is_some()),
                ])?;
                None
            }
            FfStructureSpec::Fir => {
                unused(&[
                    ("poles", self.poles.is_some()),
                    ("order", self.order.is_some()),
                ])?;
                Some(Structure::Fir {
                    past: self.past.unwrap_or(0),
                    preview: need("preview", self.preview)?,
                })
            }
            FfStructureSpec::Iir => {
                unused(&[("order", self.order.is_some())])?;
                Some(Structure::Iir {
                    poles: need("poles", self.poles)?,
                    past: self.past.unwrap_or(0),
                    preview: need("preview", self.preview)?,
                })
            }
            FfStructureSpec::Derivatives => {
                unused(&[
                    ("poles", self.poles.is_some()),
                    ("past", self.past.is_some()),
                ])?;
                Some(Structure::Derivatives {
                    order: need("order", self.order)?,
                    preview: need("preview", self.preview)?,
                })
            }
        };
        if structure.is_some() && self.max_preview.is_some() {
            bail!("feedforward.max_preview is only used with structure = \"auto\"");
        }
        let s = FeedforwardSettings {
            data: match self.data.unwrap_or(FfDataSpec::Auto) {
                FfDataSpec::Auto => None,
                FfDataSpec::Measured => Some(FitData::Measured),
                FfDataSpec::Reference => Some(FitData::Reference),
            },
            structure,
            max_preview: self.max_preview,
            ridge: self.ridge.unwrap_or(d.ridge),
            rho_max: self.rho_max.unwrap_or(d.rho_max),
            zeta_min: self.zeta_min.unwrap_or(d.zeta_min),
            trim_start: self.trim_start.unwrap_or(d.trim_start),
            trim_end: self.trim_end,
            max_cond: self.max_cond.unwrap_or(d.max_cond),
        };
        Ok((Some(s), relearn))
    }
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    pub rho_max: f64,
    pub gain_margin_min: Option<f64>,
    pub phase_margin_min_deg: Option<f64>,
}

impl FitSpec {
    pub fn build(&self) -> Result<FitSettings> {
        if self.method == FitMethod::Literal {
            let extra = [
                ("rho_max", self.rho_max.is_some()),
                ("gain_margin_min", self.gain_margin_min.is_some()),
                ("phase_margin_min_deg", self.phase_margin_min_deg.is_some()),
                ("nonnegative_gains", self.nonnegative_gains.is_some()),
                ("ridge", self.ridge.is_some()),
                ("sample_weights", self.sample_weights.is_some()),
                ("compare", !self.compare.is_empty()),
                ("model_based_reference", self.model_based_reference),
            ];
            if let Some((k, _)) = extra.iter().find(|(_, set)| *set) {
                bail!("fit.{k} is only used with method = \"constrained\"");
            }
            return Ok(FitSettings::default());
        }
        let nonnegative_gains = self.nonnegative_gains.unwrap_or(false);
        let constraints = FitConstraints {
            rho_max: self.rho_max.unwrap_or(FitConstraints::default().rho_max),
            gain_margin_min: self.gain_margin_min,
            phase_margin_min_deg: self.phase_margin_min_deg,
            nonnegative_gains,
        };
        let compare = self
            .compare
            .iter()
            .map(|c| FitConstraints {
                rho_max: c.rho_max,
                gain_margin_min: c.gain_margin_min,
                phase_margin_min_deg: c.phase_margin_min_deg,
                nonnegative_gains,
            })
            .collect();
        let options = FitOptions {
            ridge: self.ridge.unwrap_or(0.0),
            sample_weights: self.sample_weights.clone(),
        };
        Ok(FitSettings {
            constrained: Some(constraints),
            options,
            compare,
            model_based_reference: self.model_based_reference,
        })
    }
}

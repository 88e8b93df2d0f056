//! `[pid]`, `[actuator]`, `[weights]` and `[learning]`.

use anyhow::{bail, Result};
use fbilc::plant::PidGains;
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidSpec {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// `none` (default), `clamping` or `back_calculation`; acts only when
    /// the drive saturates (`[actuator]`).
    #[serde(default)]
    pub anti_windup: AntiWindupSpec,
    /// Seconds, for `back_calculation`.
    pub tracking_time: Option<f64>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum AntiWindupSpec {
    #[default]
    None,
    Clamping,
    BackCalculation,
}

/// `[actuator]`: limits of the applied total input `u = u_ff + u_fb`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorSpec {
    pub u_min: f64,
    pub u_max: f64,
    /// Per second, on `u(t) - u(t-1)`.
    pub rate_max: Option<f64>,
    /// How far a rig's logged input `u` may pass the limits before `learn`
    /// refuses the trial (default: 0.1 % of `u_max - u_min`).
    pub tolerance: Option<f64>,
}

impl PidSpec {
    /// The anti-windup, erroring on a tracking time that does not fit it.
    pub(super) fn anti_windup(&self, gains: PidGains) -> Result<fbilc::plant::AntiWindup> {
        use fbilc::plant::AntiWindup;
        match (self.anti_windup, self.tracking_time) {
            (AntiWindupSpec::BackCalculation, Some(t)) => {
                Ok(AntiWindup::BackCalculation { tracking_time: t })
            }
            (AntiWindupSpec::BackCalculation, None) => {
                let hint = if gains.kp != 0.0 && gains.ki != 0.0 && gains.kd != 0.0 {
                    format!(
                        " (a common choice is sqrt(Ti Td) = sqrt(Kd / Ki) = {:.4} s)",
                        (gains.kd / gains.ki).abs().sqrt()
                    )
                } else {
                    String::new()
                };
                bail!("pid.tracking_time: required with anti_windup = \"back_calculation\"{hint}")
            }
            (_, Some(_)) => {
                bail!("pid.tracking_time: only used with anti_windup = \"back_calculation\"")
            }
            (AntiWindupSpec::None, None) => Ok(AntiWindup::None),
            (AntiWindupSpec::Clamping, None) => Ok(AntiWindup::Clamping),
        }
    }
}

/// `[weights]`: `Q`, `R`, `S` of (3.1); a key left out takes the default
/// of [`fbilc::ilc::NoilcWeights::default`] (the paper's 1, 0.1, 0.01).
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct WeightsSpec {
    /// A number (`w I`), an array (per-sample diagonal) or an array of arrays (dense).
    pub q: Option<toml::Value>,
    pub r: Option<toml::Value>,
    pub s: Option<toml::Value>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearningSpec {
    /// `kappa`: learning trials after trial 0.
    pub trials: usize,
    /// Initial feedforward: a number (constant) or an array of N values; default 0.
    pub u0: Option<toml::Value>,
    /// `dense`, `riccati` or `auto` (default).
    #[serde(default)]
    pub backend: BackendSpec,
    /// Refuse a learner (any backend) and its trial records above this many
    /// MiB (default: half the physical memory). The old name
    /// `dense_memory_budget_mib` is accepted.
    #[serde(alias = "dense_memory_budget_mib")]
    pub memory_budget_mib: Option<u64>,
    /// `none` or `exact`: whether each update keeps the actuator's limits
    /// on the predicted trial (a QP). Default: `exact` with an `[actuator]`,
    /// `none` without.
    pub constraints: Option<ConstraintsSpec>,
    /// `on` (default) or `off`: never build on a trial worse than the best
    /// ([`fbilc::ilc::guard`]).
    #[serde(default)]
    pub safeguard: SafeguardSpec,
    /// `adaptive` (default: the plant corrected from the trials) or `given`
    /// (the default with reference injection or continuous feedback, where
    /// the correction's model, a sampled loop learning at the input, is not
    /// the loop's).
    pub model: Option<ModelSpec>,
    /// `decreasing` (default) or `constant`: whether a trial's noise enters
    /// the feedforward with a weight that shrinks at the noise floor.
    #[serde(default)]
    pub noise_gain: NoiseGainSpec,
    /// Taps of the identified plant correction (default 250, at most N + 1).
    pub taps: Option<usize>,
    /// `model = "identified"`: the excitation's amplitude (default 5 % of
    /// the actuator's range), its trials (1 or 2, default 2) and seed
    /// (default 0).
    pub excitation_amplitude: Option<f64>,
    pub excitation_trials: Option<usize>,
    pub excitation_seed: Option<u64>,
    /// `noilc` (default, (3.5)), `heuristic`, `gradient` or `model_free`
    /// ([`fbilc::ilc::laws`]).
    #[serde(default)]
    pub law: LawSpec,
    /// The heuristic law's `Q` (default `{ kind = "none" }`) and `L`.
    pub q_filter: Option<QFilterToml>,
    pub l_filter: Option<LFilterToml>,
    /// The gradient laws' step `beta` and the model-free probe `alpha`.
    pub step: Option<f64>,
    pub alpha: Option<f64>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum LawSpec {
    #[default]
    Noilc,
    Heuristic,
    Gradient,
    ModelFree,
}

impl LawSpec {
    /// The name a user writes.
    pub fn key(self) -> &'static str {
        match self {
            Self::Noilc => "noilc",
            Self::Heuristic => "heuristic",
            Self::Gradient => "gradient",
            Self::ModelFree => "model_free",
        }
    }
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum QFilterToml {
    None,
    FirstOrder { tau: f64 },
    Butterworth { order: usize, cutoff_hz: f64 },
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum LFilterToml {
    Inverse { gain: f64 },
    Pd { kp: f64, kd: f64 },
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum SafeguardSpec {
    #[default]
    On,
    Off,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum ModelSpec {
    Given,
    #[default]
    Adaptive,
    /// No `[model]`: identified from excitation trials, then adaptive.
    Identified,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum NoiseGainSpec {
    Constant,
    #[default]
    Decreasing,
}

impl LearningSpec {
    /// The classic law (`None`: NOILC), each key checked against the law
    /// that uses it.
    /// The NOILC backend.
    pub fn backend_choice(&self) -> fbilc::ilc::Backend {
        match self.backend {
            BackendSpec::Dense => fbilc::ilc::Backend::Dense,
            BackendSpec::Riccati => fbilc::ilc::Backend::Riccati,
            BackendSpec::Auto => fbilc::ilc::Backend::Auto,
        }
    }

    /// The laws of `[comparison] laws`, each with the `[learning]` keys it
    /// uses (`None`: NOILC).
    pub fn compared_laws(
        &self,
        compared: &[LawSpec],
    ) -> anyhow::Result<Vec<Option<fbilc::ilc::laws::Law>>> {
        if let Some((i, l)) = compared
            .iter()
            .enumerate()
            .find(|(i, l)| compared[..*i].contains(l))
        {
            anyhow::bail!(
                "comparison.laws[{i}]: \"{}\" is listed twice; each law runs once (with the \
                 [learning] keys it uses)",
                l.key()
            );
        }
        compared
            .iter()
            .map(|spec| self.law_of(*spec))
            .collect::<anyhow::Result<Vec<_>>>()
            .map_err(|e| anyhow::anyhow!("{e} (for [comparison] laws)"))
    }

    /// The law; a key is refused unless this law or one of `compared` (the
    /// `[comparison] laws`) uses it.
    pub fn law(&self, compared: &[LawSpec]) -> anyhow::Result<Option<fbilc::ilc::laws::Law>> {
        use anyhow::bail;
        let uses = |key: &str, set: bool, laws: &str| -> anyhow::Result<()> {
            if set {
                bail!("learning.{key}: only used with law = {laws}");
            }
            Ok(())
        };
        let any = |f: &dyn Fn(LawSpec) -> bool| f(self.law) || compared.iter().any(|l| f(*l));
        let heuristic = any(&|l| l == LawSpec::Heuristic);
        let gradient = any(&|l| matches!(l, LawSpec::Gradient | LawSpec::ModelFree));
        let model_free = any(&|l| l == LawSpec::ModelFree);
        uses(
            "q_filter",
            self.q_filter.is_some() && !heuristic,
            "\"heuristic\"",
        )?;
        uses(
            "l_filter",
            self.l_filter.is_some() && !heuristic,
            "\"heuristic\"",
        )?;
        uses(
            "step",
            self.step.is_some() && !gradient,
            "\"gradient\" or \"model_free\"",
        )?;
        uses(
            "alpha",
            self.alpha.is_some() && !model_free,
            "\"model_free\"",
        )?;
        self.law_of(self.law)
    }

    /// `law` built from the `[learning]` keys it uses.
    fn law_of(&self, law: LawSpec) -> anyhow::Result<Option<fbilc::ilc::laws::Law>> {
        use anyhow::bail;
        use fbilc::ilc::laws::filters::QFilterSpec;
        use fbilc::ilc::laws::{LFilterSpec, Law};
        let need = |key: &str, v: Option<f64>| {
            v.ok_or_else(|| anyhow::anyhow!("learning.{key}: required with law = {law:?}"))
        };
        Ok(match law {
            LawSpec::Noilc => None,
            LawSpec::Heuristic => {
                let q = match self.q_filter.unwrap_or(QFilterToml::None) {
                    QFilterToml::None => QFilterSpec::None,
                    QFilterToml::FirstOrder { tau } => QFilterSpec::FirstOrder { tau },
                    QFilterToml::Butterworth { order, cutoff_hz } => {
                        QFilterSpec::Butterworth { order, cutoff_hz }
                    }
                };
                let l = match self.l_filter {
                    Some(LFilterToml::Inverse { gain }) => LFilterSpec::Inverse { gain },
                    Some(LFilterToml::Pd { kp, kd }) => LFilterSpec::Pd { kp, kd },
                    None => bail!(
                        "learning.l_filter: required with law = \"heuristic\" ({{ kind = \
                         \"inverse\", gain = g }} or {{ kind = \"pd\", kp, kd }})"
                    ),
                };
                Some(Law::Heuristic { q, l })
            }
            LawSpec::Gradient => Some(Law::Gradient {
                step: need("step", self.step)?,
            }),
            LawSpec::ModelFree => Some(Law::ModelFree {
                alpha: need("alpha", self.alpha)?,
                step: need("step", self.step)?,
            }),
        })
    }

    /// The guard's settings ([`fbilc::ilc::guard::GuardSettings`]).
    /// The guard; `input_loop` is false with reference injection or
    /// continuous feedback (then `model` defaults to `given`).
    pub fn guard(&self, input_loop: bool) -> anyhow::Result<fbilc::ilc::guard::GuardSettings> {
        use fbilc::ilc::guard::{GuardSettings, ModelMode};
        if self.taps == Some(0) {
            anyhow::bail!("learning.taps: must be at least 1, got 0");
        }
        let model = match self.model {
            Some(m) => m,
            None if input_loop => ModelSpec::default(),
            None => ModelSpec::Given,
        };
        Ok(GuardSettings {
            safeguard: self.safeguard == SafeguardSpec::On,
            model: match model {
                ModelSpec::Given => ModelMode::Given,
                ModelSpec::Adaptive | ModelSpec::Identified => ModelMode::Adaptive,
            },
            decreasing_gain: self.noise_gain == NoiseGainSpec::Decreasing,
            taps: self.taps,
        })
    }
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintsSpec {
    None,
    Exact,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum BackendSpec {
    Dense,
    Riccati,
    #[default]
    Auto,
}

/// `MemTotal` from /proc/meminfo in bytes, or 16 GiB where that cannot be read.
pub fn physical_memory() -> u64 {
    let total_kib = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        t.lines()
            .find(|l| l.starts_with("MemTotal:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
    });
    total_kib.map_or(16 << 30, |k| k.saturating_mul(1024))
}

/// The memory budget when the experiment sets none: half the physical memory.
pub fn default_dense_budget() -> u64 {
    physical_memory() / 2
}

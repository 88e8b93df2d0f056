//! `[learning] model = "identified"`: no `[model]`; the plant is identified
//! from excitation trials fbilc designs ([`fbilc::ilc::excite`]), run on
//! `[actual_model]` in a simulation or on the rig (`fbilc init` writes them,
//! `init --excitation LOG` reads their logs), and the identified model is
//! written into the resolved experiment as its `[model]`
//! (docs/robust-learning.md).

use super::ExperimentFile;
use anyhow::{anyhow, bail, Result};
use fbilc::ilc::excite::{excitation, identify_plant, realise};
use fbilc::ilc::identify::IdentifiedModel;
use fbilc::plant::{ClosedLoop, DiscreteSs, Disturbances, PidGains};

/// Excitation trials when `excitation_trials` is not set.
pub const DEFAULT_EXCITATION_TRIALS: usize = 2;

/// The share of the actuator's range the excitation's amplitude takes by
/// default.
pub const DEFAULT_EXCITATION_SHARE: f64 = 0.05;

/// The excitation trials to run: their feedforwards, over the reference's
/// samples.
#[derive(Debug, Clone)]
pub struct ExcitationPlan {
    pub ts: f64,
    pub y_d: Vec<f64>,
    pub amplitude: f64,
    pub seed: u64,
    /// One feedforward `u_ff(0..N-1)` per trial (trial `k` seeded `seed + k`).
    pub u_ff: Vec<Vec<f64>>,
    pub pid: PidGains,
}

/// What was identified and from what (`summary.json` `identified_plant`).
#[derive(Debug, Clone)]
pub struct IdentifiedPlant {
    /// The taps `p_1..p_L` with their uncertainty and the estimator's fit.
    pub taps: IdentifiedModel,
    /// The realisation (before its input delay), its order, input delay
    /// (samples) and misfit over the taps.
    pub realisation: DiscreteSs,
    pub order: usize,
    pub delay: usize,
    pub misfit: f64,
    pub trials: usize,
    pub amplitude: f64,
    pub seed: u64,
    /// Where the trials ran: `[actual_model]` or the rig's logs.
    pub source: String,
}

impl ExperimentFile {
    /// Whether the plant is to be identified (`model = "identified"`).
    pub fn identifies(&self) -> bool {
        self.learning.model == Some(super::learning::ModelSpec::Identified)
    }

    /// The excitation trials (errors name their keys).
    pub fn excitation_plan(&self, ts: Option<f64>) -> Result<ExcitationPlan> {
        let ts = match ts {
            Some(ts) => ts,
            None => self.reference.sample_time.ok_or_else(|| {
                anyhow!(
                    "learning.model = \"identified\" without [model] takes Ts from the reference: \
                     give [reference] file, or values with sample_time"
                )
            })?,
        };
        let y_d = self
            .reference
            .build(ts)
            .and_then(|r| Ok(r.sample(ts)?))
            .map_err(|e| anyhow!("reference: {e:#}"))?;
        let trials = self
            .learning
            .excitation_trials
            .unwrap_or(DEFAULT_EXCITATION_TRIALS);
        if !(1..=2).contains(&trials) {
            bail!("learning.excitation_trials: 1 or 2, got {trials}");
        }
        let amplitude = match (self.learning.excitation_amplitude, &self.actuator) {
            (Some(a), _) => a,
            (None, Some(act)) => DEFAULT_EXCITATION_SHARE * (act.u_max - act.u_min),
            (None, None) => bail!(
                "learning.excitation_amplitude: required with model = \"identified\" and no \
                 [actuator] (how far the drive may be moved, in input units)"
            ),
        };
        if let Some(act) = &self.actuator {
            if amplitude > 0.5 * (act.u_max - act.u_min) {
                bail!(
                    "learning.excitation_amplitude: {amplitude} is over half the actuator's \
                     range [{}, {}]: an excitation is small",
                    act.u_min,
                    act.u_max
                );
            }
        }
        let seed = self.learning.excitation_seed.unwrap_or(0);
        let n = y_d.len() - 1;
        let u_ff = (0..trials as u64)
            .map(|k| excitation(n, amplitude, seed.wrapping_add(k)))
            .collect::<fbilc::Result<Vec<_>>>()
            .map_err(|e| anyhow!("learning.excitation_amplitude: {e}"))?;
        Ok(ExcitationPlan {
            ts,
            y_d,
            amplitude,
            seed,
            u_ff,
            pid: self.pid_gains()?,
        })
    }

    /// The plant identified from `trials` (`(u(0..N), y(0..N))` each) of
    /// `plan`: its realisation and what it rests on.
    pub fn identify_from(
        &self,
        plan: &ExcitationPlan,
        trials: &[(Vec<f64>, Vec<f64>)],
        source: &str,
    ) -> Result<(DiscreteSs, IdentifiedPlant)> {
        let taps = self.learning.taps.unwrap_or(fbilc::ilc::excite::MAX_TAPS);
        let pairs: Vec<(&[f64], &[f64])> = trials
            .iter()
            .map(|(u, y)| (u.as_slice(), y.as_slice()))
            .collect();
        let id = identify_plant(&pairs, taps)
            .map_err(|e| anyhow!("{source}: {e}"))?
            .ok_or_else(|| anyhow!("{source}: the excitation trials carried no input"))?;
        let r = realise(&id.markov, &id.std, plan.ts).map_err(|e| anyhow!("{source}: {e}"))?;
        let model = r.model.clone().with_input_delay(r.delay)?;
        Ok((
            model,
            IdentifiedPlant {
                taps: id,
                realisation: r.model,
                order: r.order,
                delay: r.delay,
                misfit: r.misfit,
                trials: trials.len(),
                amplitude: plan.amplitude,
                seed: plan.seed,
                source: source.to_string(),
            },
        ))
    }

    /// A simulation's identification: the plan's trials run on
    /// `[actual_model]` under the PID (2.5).
    pub fn identify_in_simulation(&self) -> Result<(DiscreteSs, IdentifiedPlant)> {
        let Some(actual) = &self.actual_model else {
            bail!(
                "learning.model = \"identified\" without [model]: a simulation needs \
                 [actual_model], the plant the excitation trials run on (on a rig, `fbilc init` \
                 writes the excitation trials and `init --excitation LOG` identifies from their \
                 logs)"
            );
        };
        let (plant, _) = actual.build("[actual_model]")?;
        let plan = self.excitation_plan(Some(plant.ts()))?;
        let cl = ClosedLoop::new(plant, plan.pid).map_err(|e| anyhow!("[actual_model]: {e}"))?;
        let trials = plan
            .u_ff
            .iter()
            .map(|a| {
                let r = cl.simulate(&plan.y_d, a, &Disturbances::none())?;
                Ok((r.u_applied, r.y))
            })
            .collect::<fbilc::Result<Vec<_>>>()?;
        self.identify_from(&plan, &trials, "[actual_model]")
    }
}

/// The resolved experiment with the identified model as its `[model]`
/// (discrete matrices) and `learning.model = "adaptive"`: what a rig state
/// keeps, so that every later step loads it without identifying again.
pub fn with_model(resolved: &str, plant: &IdentifiedPlant) -> Result<String> {
    let model = &plant.realisation;
    let mut t: toml::Table = resolved.parse()?;
    let n = model.order();
    let a = model.a();
    let rows: Vec<toml::Value> = (0..n)
        .map(|i| toml::Value::Array((0..n).map(|j| toml::Value::Float(a[(i, j)])).collect()))
        .collect();
    let floats = |v: &[f64]| toml::Value::Array(v.iter().map(|x| toml::Value::Float(*x)).collect());
    let mut m = toml::Table::new();
    m.insert("kind".into(), toml::Value::String("discrete".into()));
    m.insert("a".into(), toml::Value::Array(rows));
    m.insert("b".into(), floats(model.b()));
    m.insert("c".into(), floats(model.c()));
    m.insert("ts".into(), toml::Value::Float(model.ts()));
    m.insert(
        "delay_samples".into(),
        toml::Value::Integer(plant.delay as i64),
    );
    t.insert("model".into(), toml::Value::Table(m));
    if let Some(toml::Value::Table(l)) = t.get_mut("learning") {
        l.insert("model".into(), toml::Value::String("adaptive".into()));
        for k in [
            "excitation_amplitude",
            "excitation_trials",
            "excitation_seed",
        ] {
            l.remove(k);
        }
    }
    Ok(toml::to_string(&t)?)
}

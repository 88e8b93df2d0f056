//! `summary.json`'s `learning_guard` and `identified_model`: what the guard
//! ([`fbilc::ilc::guard`]) saw and did on every trial (docs/robust-learning.md).

use fbilc::experiment::GuardRun;
use fbilc::ilc::guard::TrialCheck;
use serde::Serialize;

#[derive(Serialize)]
pub struct GuardSummary {
    /// `given` or `adaptive`.
    pub model: &'static str,
    /// Whether the model was corrected (adaptive, and the learner allows it).
    pub corrects_model: bool,
    pub safeguard: bool,
    /// `constant` or `decreasing`.
    pub noise_gain: &'static str,
    /// Reverts to the best trial, and the best trial (measured error).
    pub reverts: usize,
    pub best_trial: Option<usize>,
    /// The noise standard deviation the guard estimated from the errors.
    pub noise_sigma: Option<f64>,
    /// Per trial (null for trial 0): `||de_measured - de_predicted|| /
    /// ||de_predicted||` on the given model.
    pub model_mismatch: Vec<Option<f64>>,
    /// Per trial: the part of that which the noise explains.
    pub mismatch_noise_level: Vec<Option<f64>>,
    /// Per trial: the same on the corrected model that planned the trial.
    pub corrected_mismatch: Vec<Option<f64>>,
    /// Per trial: the step the update from it was taken with.
    pub step: Vec<f64>,
    /// Per trial: the trials whose averaged error the update learned from
    /// (`noise_gain = "decreasing"`; 1: its own error; 0: constant gain).
    pub averaged_trials: Vec<usize>,
    /// Per trial: `learned` or `reverted to trial k`.
    pub action: Vec<String>,
    /// Trials whose model check warned, with what the mismatch looks like.
    pub warnings: Vec<String>,
    pub notes: Vec<String>,
}

#[derive(Serialize)]
pub struct IdentifiedModelSummary {
    /// The taps of the plant correction `f` (`P = P0 f`).
    pub markov: Vec<f64>,
    /// Their posterior standard deviations.
    pub uncertainty: Vec<f64>,
    /// The number of taps.
    pub order: usize,
    /// Share of the measured output changes explained, corrected and given.
    pub fit: f64,
    pub given_fit: f64,
    /// The noise on one equation, the TC kernel's decay and scale.
    pub sigma: f64,
    pub lambda: f64,
    pub scale: f64,
    /// Pairs of trials used.
    pub pairs: usize,
}

pub fn guard_summary(g: &GuardRun, ts: f64) -> GuardSummary {
    let per = |f: &dyn Fn(&TrialCheck) -> Option<f64>| g.checks.iter().map(f).collect();
    GuardSummary {
        model: g.settings.model.name(),
        corrects_model: g.corrects_model,
        safeguard: g.settings.safeguard,
        noise_gain: if g.settings.decreasing_gain {
            "decreasing"
        } else {
            "constant"
        },
        reverts: g.reverts,
        best_trial: g.best_trial,
        noise_sigma: g.sigma,
        model_mismatch: per(&|c| c.given.map(|m| m.mismatch)),
        mismatch_noise_level: per(&|c| c.given.map(|m| m.noise_level).filter(|v| v.is_finite())),
        corrected_mismatch: per(&|c| c.corrected_mismatch),
        step: g.checks.iter().map(|c| c.step).collect(),
        averaged_trials: g.checks.iter().map(|c| c.averaged_trials).collect(),
        action: g.checks.iter().map(|c| c.action.describe()).collect(),
        warnings: g.checks.iter().filter_map(|c| c.warning(ts)).collect(),
        notes: g.checks.iter().flat_map(|c| c.notes.clone()).collect(),
    }
}

pub fn identified_summary(g: &GuardRun) -> Option<IdentifiedModelSummary> {
    let id = g.checks.iter().rev().find_map(|c| c.identified.as_ref())?;
    Some(IdentifiedModelSummary {
        markov: id.markov.clone(),
        uncertainty: id.std.clone(),
        order: id.order,
        fit: id.fit,
        given_fit: id.prior_fit,
        sigma: id.sigma,
        lambda: id.lambda,
        scale: id.scale,
        pairs: id.pairs,
    })
}

/// One line on what the guard did, for the printout and the report.
pub fn guard_status(g: &GuardRun) -> String {
    let model = match (g.corrects_model, identified_summary(g)) {
        (true, Some(id)) => format!(
            "adaptive: the plant corrected from {} trial pairs ({} taps; they explain {:.4} % \
             of the measured output changes, the given model {:.4} %)",
            id.pairs,
            id.order,
            100.0 * id.fit,
            100.0 * id.given_fit
        ),
        (true, None) => "adaptive: no trial pair carried a change above the noise; the given \
                         model was used"
            .to_string(),
        (false, _) if g.settings.model == fbilc::ilc::guard::ModelMode::Adaptive => {
            "adaptive requested, the given model kept (see the note)".to_string()
        }
        (false, _) => "given".to_string(),
    };
    let noise = match g.checks.last() {
        Some(c) if g.settings.decreasing_gain => format!(
            "; noise gain decreasing (the last update averaged {} trial(s))",
            c.averaged_trials
        ),
        _ => String::new(),
    };
    format!(
        "model {model}; safeguard {}{}{noise}",
        if g.settings.safeguard { "on" } else { "off" },
        if g.settings.safeguard {
            format!(
                ": {} revert(s) to the best trial{}",
                g.reverts,
                g.best_trial
                    .map_or(String::new(), |b| format!(" (trial {b})"))
            )
        } else {
            String::new()
        }
    )
}

/// The model-check warnings summed up in one warning (the first trial that
/// warned, and how many did), or `None`.
pub fn guard_warning(g: &GuardRun, ts: f64) -> Option<String> {
    let all: Vec<String> = g.checks.iter().filter_map(|c| c.warning(ts)).collect();
    let first = all.first()?;
    Some(format!(
        "the given model is wrong on {} of {} trial pairs; first {first}{}",
        all.len(),
        g.checks.len().saturating_sub(1),
        if g.corrects_model {
            "; learning used the plant corrected from the trials"
        } else {
            "; [learning] model = \"adaptive\" corrects it from the trials (a sampled loop \
             learning at the plant input)"
        }
    ))
}

/// `identified_plant` (`model = "identified"`): the plant's taps from the
/// excitation trials and the realisation the learner used.
#[derive(Serialize)]
pub struct IdentifiedPlantSummary {
    /// `p_1..p_L`, their posterior standard deviations, `L`.
    pub markov: Vec<f64>,
    pub uncertainty: Vec<f64>,
    pub taps: usize,
    /// Share of the excitation trials' output the taps explain.
    pub fit: f64,
    /// The state-space realisation's order and relative misfit over the taps.
    pub order: usize,
    pub misfit: f64,
    /// The input delay found (leading taps zero within their uncertainty).
    pub delay_samples: usize,
    pub excitation_trials: usize,
    pub excitation_amplitude: f64,
    pub excitation_seed: u64,
    /// `[actual_model]` (a simulation) or the rig's excitation logs.
    pub source: String,
}

pub fn identified_plant_summary(
    p: &crate::config::identified::IdentifiedPlant,
) -> IdentifiedPlantSummary {
    IdentifiedPlantSummary {
        markov: p.taps.markov.clone(),
        uncertainty: p.taps.std.clone(),
        taps: p.taps.order,
        fit: p.taps.fit,
        order: p.order,
        misfit: p.misfit,
        delay_samples: p.delay,
        excitation_trials: p.trials,
        excitation_amplitude: p.amplitude,
        excitation_seed: p.seed,
        source: p.source.clone(),
    }
}

/// `convergence` (a classic law, `[learning] law`): the lifted iteration
/// matrix's 2-norm and spectral radius and the frequency condition, on the
/// model and on the actual loop.
#[derive(Serialize)]
pub struct LawSummary {
    pub law: &'static str,
    /// Null above 2000 samples (the lifted matrix is not formed).
    pub lifted_norm: Option<f64>,
    pub spectral_radius: Option<f64>,
    pub frequency_sup: Option<f64>,
    pub monotone: Option<bool>,
    /// The same on the actual loop (null: it is the model).
    pub on_actual: Option<LawConvergence>,
    /// Plant runs: one per trial, plus two per model-free update.
    pub plant_runs: usize,
    pub notes: Vec<String>,
}

#[derive(Serialize)]
pub struct LawConvergence {
    pub lifted_norm: f64,
    pub spectral_radius: f64,
    pub frequency_sup: f64,
    pub monotone: bool,
}

pub fn law_summary(l: &fbilc::experiment::LawRun) -> LawSummary {
    let c = l.convergence.as_ref();
    LawSummary {
        law: l.law.name(),
        lifted_norm: c.map(|c| c.lifted_norm),
        spectral_radius: c.map(|c| c.spectral_radius),
        frequency_sup: c.map(|c| c.frequency_sup),
        monotone: c.map(|c| c.monotone),
        on_actual: l.on_actual.as_ref().map(|c| LawConvergence {
            lifted_norm: c.lifted_norm,
            spectral_radius: c.spectral_radius,
            frequency_sup: c.frequency_sup,
            monotone: c.monotone,
        }),
        plant_runs: l.outcome.plant_runs,
        notes: l.outcome.notes.clone(),
    }
}

/// One line on the law's convergence, for the printout and the report.
pub fn law_status(l: &fbilc::experiment::LawRun) -> String {
    let on = |c: &fbilc::ilc::laws::Convergence| {
        format!(
            "||T||_2 = {:.6} ({}), spectral radius {:.6}, sup_w {:.6}",
            c.lifted_norm,
            if c.monotone {
                "monotone convergence"
            } else if (c.lifted_norm - 1.0).abs() <= fbilc::ilc::laws::NO_RATE {
                "within 1e-6 of 1: no useful convergence rate"
            } else {
                "not monotone"
            },
            c.spectral_radius,
            c.frequency_sup
        )
    };
    let mut s = format!("law {}", l.law.name());
    match &l.convergence {
        Some(c) => s.push_str(&format!(": on the model {}", on(c))),
        None => s.push_str(": the lifted analysis is not formed above 2000 samples"),
    }
    if let Some(c) = &l.on_actual {
        s.push_str(&format!("; on the actual loop {}", on(c)));
    }
    s.push_str(&format!("; {} plant runs", l.outcome.plant_runs));
    s
}

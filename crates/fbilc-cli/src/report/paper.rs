//! The table "paper vs this run" of the paper's configs.

use super::fmt_opt;
use crate::config::Loaded;
use fbilc::experiment::{ControllerId, ExperimentResult};
use fbilc::plant::dc_motor;
use fbilc::robust::StudyResults;

/// What the paper reports for Section 5.2: "stable convergence of the RMSE
/// to a constant value of about 0.012".
pub const FINAL_RMSE: f64 = 0.012;
/// Trials of Section 5.2.
pub const TRIALS: usize = 20;

/// The table "paper vs this run": each row a quantity, the paper's claim, the
/// measured value and whether they agree. Only meaningful for the paper's
/// experiments (their names start with `paper`).
pub fn paper_rows(
    loaded: &Loaded,
    res: &ExperimentResult,
    studies: &StudyResults,
) -> Vec<[String; 4]> {
    let mut rows = learning_rows(loaded, res);
    if let Some((s, r)) = &studies.noise {
        rows.extend(noise_rows(s, r));
    }
    if let Some((s, r)) = &studies.step {
        rows.push(step_row(s, r));
    }
    if let Some((s, runs)) = &studies.uncertainty {
        rows.extend(uncertainty_rows(s, runs));
    }
    rows.extend(controller_rows(res));
    rows.extend(model_row());
    rows
}

/// A row of the table: quantity, the paper's claim, this run, verdict.
type Row = [String; 4];

/// The learning itself (Fig. 5), the initial loop, beta and Algorithm 2.
fn learning_rows(loaded: &Loaded, res: &ExperimentResult) -> Vec<Row> {
    let rmse = res.solution.rmse();
    let last = *rmse.last().expect("at least trial 0");
    let within = |x: f64, y: f64, rel: f64| (x - y).abs() <= rel * y.abs();
    let mut rows = vec![];
    rows.push([
        format!("RMSE after {} trials (Fig. 5)", rmse.len() - 1),
        format!("about {}", FINAL_RMSE),
        format!("{last:.5}"),
        if rmse.len() - 1 == TRIALS && within(last, FINAL_RMSE, 0.1) {
            "agrees (within 10%)".into()
        } else {
            "differs".into()
        },
    ]);
    rows.push([
        "RMSE of the initial PID loop (trial 0)".into(),
        "not reported".into(),
        format!("{:.4}", rmse[0]),
        "—".into(),
    ]);
    let a = &res.analysis;
    rows.push([
        "Initial loop stable, largest pole |z| (4.5)".into(),
        "stable (stated)".into(),
        format!("{:.6}", a.max_pole_radius),
        if a.max_pole_radius < 1.0 {
            "agrees".into()
        } else {
            "differs".into()
        },
    ]);
    rows.push([
        "Convergence factor beta (4.6)/(4.27)".into(),
        "beta < 1 required".into(),
        a.beta.map_or("not computed".into(), |b| format!("{b:.6}")),
        if a.beta.is_some_and(|b| b < 1.0) {
            "agrees".into()
        } else {
            "differs".into()
        },
    ]);
    let g = loaded.experiment.pid;
    rows.push([
        "Initial PID gains".into(),
        "Kp = 0.2, Ki = 0.1, Kd = 0.05 \"from Ziegler-Nichols\"".into(),
        format!("used as given: Kp = {}, Ki = {}, Kd = {}", g.kp, g.ki, g.kd),
        "no ZN table gives these (they imply Ti/Td = 8; ZN gives 4)".into(),
    ]);
    match &res.literal {
        Ok(l) => rows.push([
            "Learned PID of Algorithm 2 (3.17)".into(),
            "tracks new tasks well (Fig. 6)".into(),
            format!(
                "Kp = {:.4}, Ki = {:.4}, Kd = {:.4}; largest pole |z| = {:.4}",
                l.fit.gains.kp, l.fit.gains.ki, l.fit.gains.kd, l.max_pole_radius
            ),
            if l.stable {
                "stable loop".into()
            } else {
                "differs: the literal fit closes an unstable loop and diverges on every task".into()
            },
        ]),
        Err(e) => rows.push([
            "Learned PID of Algorithm 2 (3.17)".into(),
            "tracks new tasks well (Fig. 6)".into(),
            e.to_string(),
            "differs".into(),
        ]),
    }
    rows
}

/// Measurement noise (Fig. 7): the learning and the learned PID.
fn noise_rows(s: &fbilc::robust::NoiseStudy, r: &fbilc::robust::NoiseResult) -> Vec<Row> {
    let mut rows = Vec::new();
    {
        let b = r.band.clone();
        let bt = r.band_true.clone();
        let k = b.mean.len() - 1;
        rows.push([
            format!("Noise std {} (Fig. 7): learning", s.std),
            "\"the final output trajectory is able to follow the desired trajectory\"".into(),
            format!(
                "final RMSE of the measured error {:.4} (the noise alone is {}), of the true error {:.4}; mean of {} runs",
                b.mean[k], s.std, bt.mean[k], r.rmse.len()
            ),
            if bt.mean[k] < 0.5 * s.std { "agrees".into() } else { "differs".into() },
        ]);
        let learned = r.learned_pid.as_ref();
        rows.push([
            "Noise: learned PID".into(),
            "\"suppresses random disturbances well\"".into(),
            match learned {
                Some(o) if !o.diverged => format!("RMSE {:.4}", o.rmse.unwrap_or(f64::NAN)),
                Some(o) => format!("diverged (largest pole |z| = {:.3})", o.max_pole_radius),
                None => "the fit failed".into(),
            },
            match learned {
                Some(o) if !o.diverged => "stable".into(),
                _ => "differs: the literal fit from noisy data is unstable".into(),
            },
        ]);
    }
    rows
}

/// The step disturbance (Fig. 8).
fn step_row(s: &fbilc::robust::StepStudy, r: &fbilc::robust::StepResult) -> Row {
    {
        let rm = |k: usize| r.stats.get(k).map_or(f64::NAN, |st| st.rmse);
        [
            format!(
                "Step {} at t = {} s in trial {} (Fig. 8)",
                s.amplitude, s.start_time, s.trial
            ),
            "compensated within the trial; output converges again in later trials".into(),
            format!(
                "RMSE trial {}: {:.4}, {}: {:.4}, {}: {:.4}, {}: {:.4}; last trial {:.4}",
                s.trial.saturating_sub(1),
                rm(s.trial.saturating_sub(1)),
                s.trial,
                rm(s.trial),
                s.trial + 1,
                rm(s.trial + 1),
                s.trial + 2,
                rm(s.trial + 2),
                rm(r.stats.len() - 1)
            ),
            "see Fig. 8".into(),
        ]
    }
}

/// Model uncertainty: (4.26), (4.28) and the final RMSE per R (Fig. 9).
fn uncertainty_rows(
    s: &fbilc::robust::UncertaintyStudy,
    runs: &[fbilc::robust::UncertaintyRun],
) -> Vec<Row> {
    let mut rows = Vec::new();
    {
        let c: Vec<String> = runs
            .iter()
            .map(|u| match &u.conditions {
                Some(c) => format!(
                    "R = {}: {:.4}{}",
                    u.r,
                    c.c426,
                    if c.c426 < 1.0 { "" } else { " (fails)" }
                ),
                None => format!("R = {}: not computed (dense matrices over budget)", u.r),
            })
            .collect();
        rows.push([
            format!(
                "Uncertainty ||Lambda|| = {}, ||W|| = {}: condition (4.26)",
                s.lambda_norm, s.w_norm
            ),
            "satisfied".into(),
            c.join("; "),
            if runs
                .iter()
                .all(|u| u.conditions.as_ref().is_some_and(|c| c.c426 < 1.0))
            {
                "agrees".into()
            } else {
                "differs".into()
            },
        ]);
        let c428 = runs
            .first()
            .and_then(|u| u.conditions.as_ref())
            .and_then(|c| c.c428);
        rows.push([
            "Uncertainty: sufficient condition (4.28)".into(),
            "derived for R = r I".into(),
            c428.map_or("undefined (G^T Q G + S singular)".into(), |c| {
                format!("{c:.4}")
            }),
            match c428 {
                Some(c) if c < 1.0 => "holds".into(),
                Some(_) => "does not hold".into(),
                None => "—".into(),
            },
        ]);
        let finals: Vec<String> = runs
            .iter()
            .map(|u| {
                let b = u.band.clone();
                format!("R = {}: {:.4}", u.r, b.mean[b.mean.len() - 1])
            })
            .collect();
        rows.push([
            "Uncertainty: final RMSE per R (Fig. 9)".into(),
            "\"slightly degraded\"; R changes the speed, not the convergence".into(),
            finals.join("; "),
            "see Fig. 9".into(),
        ]);
    }
    rows
}

/// The constrained fit and the baselines (Figs. 10, 11).
fn controller_rows(res: &ExperimentResult) -> Vec<Row> {
    let mut rows = Vec::new();
    if let Some(Ok(f)) = &res.constrained {
        let per_task: Vec<String> = res
            .tasks
            .iter()
            .map(|t| {
                let v = t
                    .controllers
                    .iter()
                    .find(|(id, _)| *id == ControllerId::LearnedConstrained)
                    .and_then(|(_, o)| o.rmse_new.or(o.rmse));
                let part = if t.new_from.is_some() {
                    " new part"
                } else {
                    ""
                };
                format!("{}{part} {}", t.name, fmt_opt(v))
            })
            .collect();
        rows.push([
            "Stable learned PID (constrained fit, this project)".into(),
            "—".into(),
            format!(
                "Kp = {:.4}, Ki = {:.4}, Kd = {:.4}; largest pole |z| = {:.4}; RMSE {}",
                f.pid.gains.kp,
                f.pid.gains.ki,
                f.pid.gains.kd,
                f.pid.max_pole_radius,
                per_task.join(", ")
            ),
            "stable by construction; compare with the initial PID in the task table".into(),
        ]);
    }
    if let Some(c) = &res.comparison {
        let last = |r: &Result<fbilc::baselines::TuningResult, fbilc::Error>| match r {
            Ok(t) => format!(
                "{:.4} after {} experiments",
                t.rmse.last().copied().unwrap_or(f64::NAN),
                t.experiments.last().copied().unwrap_or(0)
            ),
            Err(e) => e.to_string(),
        };
        let proposed = res.solution.rmse();
        rows.push([
            "Fig. 10: final RMSE on the known task".into(),
            "proposed converges faster than DL-IFT and PID-type ILC, with lower error".into(),
            format!(
                "proposed {:.4} after {} experiments; PID-type ILC {}; DL-IFT {}; IFT {}",
                proposed.last().copied().unwrap_or(f64::NAN),
                proposed.len(),
                last(&c.pid_ilc),
                last(&c.dl_ift),
                last(&c.ift)
            ),
            "see Fig. 10".into(),
        ]);
        rows.push([
            "Ziegler-Nichols PID on (5.3)".into(),
            "used as a comparison in Fig. 11".into(),
            match &c.zn {
                Ok((u, g)) => format!(
                    "Ku = {:.4}, Tu = {:.4} s: Kp = {:.4}, Ki = {:.4}, Kd = {:.4}",
                    u.ku, u.tu, g.kp, g.ki, g.kd
                ),
                Err(e) => e.to_string(),
            },
            if c.zn.is_ok() {
                "computed".into()
            } else {
                "differs: not defined on this model".into()
            },
        ]);
    }
    rows
}

/// The printed model (5.3) against the ZOH of (5.1) with Table 1.
fn model_row() -> Option<Row> {
    let printed = dc_motor::printed_5_3();
    dc_motor::table1_zoh(dc_motor::PAPER_TS).ok().map(|zoh| {
        [
            "Model (5.3) = ZOH of (5.1) with Table 1 at Ts = 0.01 s".into(),
            format!(
                "A_d[0][0] = {}, B_d[2] = {}",
                printed.a()[(0, 0)],
                printed.b()[2]
            ),
            format!(
                "ZOH gives A_d[0][0] = {:.4}, B_d[2] = {:.3e}",
                zoh.a()[(0, 0)],
                zoh.b()[2]
            ),
            "differs: both models are shipped (configs/paper-table1-zoh.toml)".into(),
        ]
    })
}

//! The Section 5.3 baselines in `summary.json`.

use fbilc::experiment::ExperimentResult;
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Serialize)]
#[serde(untagged)]
pub enum MethodSummary {
    Course {
        /// RMSE per trial or iteration.
        rmse: Vec<f64>,
        /// Cumulative plant experiments when each RMSE was measured.
        experiments: Vec<usize>,
        #[serde(skip_serializing_if = "Option::is_none")]
        kp: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        ki: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        kd: Option<f64>,
        /// DL-IFT's feedforward gains.
        #[serde(skip_serializing_if = "Option::is_none")]
        f_v: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        f_a: Option<f64>,
    },
    Zn {
        ku: f64,
        tu: f64,
        kp: f64,
        ki: f64,
        kd: f64,
    },
    Failed {
        error: String,
    },
}

fn course(t: &Result<fbilc::baselines::TuningResult, fbilc::Error>, gains: bool) -> MethodSummary {
    match t {
        Ok(t) => MethodSummary::Course {
            rmse: t.rmse.clone(),
            experiments: t.experiments.clone(),
            kp: gains.then_some(t.gains.kp),
            ki: gains.then_some(t.gains.ki),
            kd: gains.then_some(t.gains.kd),
            f_v: t.feedforward.map(|f| f[0]),
            f_a: t.feedforward.map(|f| f[1]),
        },
        Err(e) => MethodSummary::Failed {
            error: e.to_string(),
        },
    }
}

pub fn zn_summary(
    r: &Result<(fbilc::baselines::UltimateGain, fbilc::plant::PidGains), fbilc::Error>,
) -> MethodSummary {
    match r {
        Ok((u, g)) => MethodSummary::Zn {
            ku: u.ku,
            tu: u.tu,
            kp: g.kp,
            ki: g.ki,
            kd: g.kd,
        },
        Err(e) => MethodSummary::Failed {
            error: e.to_string(),
        },
    }
}

pub(super) fn comparison(res: &ExperimentResult) -> Option<BTreeMap<String, MethodSummary>> {
    let c = res.comparison.as_ref()?;
    let mut m = BTreeMap::new();
    m.insert(
        "proposed".to_string(),
        MethodSummary::Course {
            rmse: res.solution.rmse(),
            experiments: (1..=res.solution.stats.len()).collect(),
            kp: None,
            ki: None,
            kd: None,
            f_v: None,
            f_a: None,
        },
    );
    m.insert("pid_type_ilc".to_string(), course(&c.pid_ilc, false));
    m.insert("ift".to_string(), course(&c.ift, true));
    m.insert("dl_ift".to_string(), course(&c.dl_ift, true));
    m.insert("zn".to_string(), zn_summary(&c.zn));
    for (name, plant) in [
        (
            "zn_dc_motor_printed_5_3",
            Ok(fbilc::plant::dc_motor::printed_5_3()),
        ),
        (
            "zn_dc_motor_table1_zoh",
            fbilc::plant::dc_motor::table1_zoh(0.01),
        ),
    ] {
        let r = plant.and_then(|p| {
            fbilc::baselines::ultimate_gain(&p).map(|u| {
                (
                    u,
                    fbilc::baselines::zn_gains(&u, fbilc::baselines::ZnRule::Pid),
                )
            })
        });
        m.insert(name.to_string(), zn_summary(&r));
    }
    Some(m)
}

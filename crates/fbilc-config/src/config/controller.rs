//! `[controller]` and `[loop]`: the feedback controller (the paper's PID
//! (2.5), a filtered PID, a transfer function or a state space) and how the
//! loop is closed (sampled or continuous feedback; the learned signal at the
//! plant input or the setpoint). docs/laws.md describes both.

use super::model::{ss_parts, ModelSpec};
use anyhow::{bail, Result};
use fbilc::plant::closed_loop::Injection;
use fbilc::plant::{ContinuousSs, Controller, Discretisation, Domain, FilteredPid, PidForm};
use serde::Deserialize;

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum FormSpec {
    #[default]
    Parallel,
    Series,
    Standard,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum DiscretisationSpec {
    Zoh,
    #[default]
    Tustin,
    BackwardEuler,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum DomainSpec {
    #[default]
    Continuous,
    Discrete,
}

/// `[controller]`, by `kind`.
#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ControllerSpec {
    /// The paper's PID (2.5), as `[pid]` (which stays, and is the default).
    Pid { kp: f64, ki: f64, kd: f64 },
    /// A PID with a derivative filter.
    PidFiltered {
        kp: f64,
        ki: f64,
        kd: f64,
        #[serde(default)]
        tf: f64,
        #[serde(default)]
        form: FormSpec,
        discretisation: Option<DiscretisationSpec>,
        #[serde(default)]
        domain: DomainSpec,
    },
    /// `num / den`, highest power first, proper.
    TransferFunction {
        num: Vec<f64>,
        den: Vec<f64>,
        #[serde(default)]
        domain: DomainSpec,
        discretisation: Option<DiscretisationSpec>,
    },
    /// `(A, B, C, D)` in the shapes `[model]` accepts.
    StateSpace {
        a: toml::Value,
        b: toml::Value,
        c: toml::Value,
        d: Option<toml::Value>,
        #[serde(default)]
        domain: DomainSpec,
        discretisation: Option<DiscretisationSpec>,
    },
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum FeedbackSpec {
    #[default]
    Sampled,
    Continuous,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum InjectionSpec {
    #[default]
    Input,
    Reference,
}

/// `[loop]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct LoopSpec {
    #[serde(default)]
    pub feedback: FeedbackSpec,
    #[serde(default)]
    pub injection: InjectionSpec,
}

impl LoopSpec {
    pub fn injection(&self) -> Injection {
        match self.injection {
            InjectionSpec::Input => Injection::Input,
            InjectionSpec::Reference => Injection::Reference,
        }
    }

    /// Whether the loop is the paper's (sampled, input injection).
    pub fn is_default(&self) -> bool {
        self.feedback == FeedbackSpec::Sampled && self.injection == InjectionSpec::Input
    }
}

fn domain(d: DomainSpec, disc: Option<DiscretisationSpec>, key: &str) -> Result<Domain> {
    Ok(match (d, disc) {
        (DomainSpec::Discrete, Some(_)) => bail!(
            "{key}: a discrete controller is not discretised; remove discretisation or use \
             domain = \"continuous\""
        ),
        (DomainSpec::Discrete, None) => Domain::Discrete,
        (DomainSpec::Continuous, d) => Domain::Continuous(match d.unwrap_or_default() {
            DiscretisationSpec::Zoh => Discretisation::Zoh,
            DiscretisationSpec::Tustin => Discretisation::Tustin,
            DiscretisationSpec::BackwardEuler => Discretisation::BackwardEuler,
        }),
    })
}

/// The library's controller error with the `[controller]` key it names.
fn at(e: fbilc::Error) -> anyhow::Error {
    super::errors::at("controller", e)
}

impl ControllerSpec {
    /// The paper PID's gains when `kind = "pid"`.
    pub fn pid_gains(&self) -> Option<fbilc::plant::PidGains> {
        match self {
            Self::Pid { kp, ki, kd } => Some(fbilc::plant::PidGains::new(*kp, *ki, *kd)),
            _ => None,
        }
    }

    /// The controller at sample time `ts` (`None` for `kind = "pid"`: the
    /// experiment's PID).
    pub fn build(&self, ts: f64) -> Result<Option<Controller>> {
        Ok(Some(match self {
            Self::Pid { .. } => return Ok(None),
            Self::PidFiltered {
                kp,
                ki,
                kd,
                tf,
                form,
                discretisation,
                domain: d,
            } => {
                let pid = FilteredPid {
                    kp: *kp,
                    ki: *ki,
                    kd: *kd,
                    tf: *tf,
                    form: match form {
                        FormSpec::Parallel => PidForm::Parallel,
                        FormSpec::Series => PidForm::Series,
                        FormSpec::Standard => PidForm::Standard,
                    },
                };
                let dom = domain(*d, *discretisation, "controller.discretisation")?;
                Controller::pid_filtered(pid, dom, ts).map_err(at)?
            }
            Self::TransferFunction {
                num,
                den,
                domain: d,
                discretisation,
            } => {
                let dom = domain(*d, *discretisation, "controller.discretisation")?;
                Controller::transfer_function(num, den, dom, ts).map_err(at)?
            }
            Self::StateSpace {
                a,
                b,
                c,
                d,
                domain: dm,
                discretisation,
            } => {
                let dom = domain(*dm, *discretisation, "controller.discretisation")?;
                let (a, b, c, d) = ss_parts("controller", a, b, c, d.as_ref())?;
                Controller::state_space(&a, b, c, d, dom, ts).map_err(at)?
            }
        }))
    }
}

/// The continuous plant of `spec` for `feedback = "continuous"`, or why
/// there is none.
pub fn continuous_plant(spec: Option<&ModelSpec>, section: &str) -> Result<ContinuousSs> {
    match spec {
        Some(m) => m.continuous(section),
        None => bail!(
            "loop.feedback: \"continuous\" needs the continuous plant: give {section} as a \
             continuous state space or transfer function"
        ),
    }
}

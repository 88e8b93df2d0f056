//! Library errors with the experiment file's keys: the library names a
//! setting by its field path in its own structs ([`fbilc::Error::Setting`],
//! e.g. `fit.compare[1]`, `nominal`, `tasks[2]`); this module names the TOML
//! key for it (`fit.compare[1]`, `[model]`, task `name`).

use anyhow::anyhow;

/// The library's error with the TOML path in front: `path.key: reason` when
/// the library names a key of that table, else `path: message`.
pub fn at(path: &str, e: fbilc::Error) -> anyhow::Error {
    match &e {
        fbilc::Error::InvalidParameter { name, reason }
            if name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') =>
        {
            anyhow!("{path}.{name}: {reason}")
        }
        fbilc::Error::Setting { field, source } => {
            at(&format!("{path}.{field}"), (**source).clone())
        }
        _ => anyhow!("{path}: {e}"),
    }
}

/// A library error about an experiment or its studies, with the experiment
/// file's key for the field it names; `tasks` are the task names in order
/// (a task is named by its `name`, not its index).
pub fn experiment_error(e: fbilc::Error, tasks: &[String]) -> anyhow::Error {
    let fbilc::Error::Setting { field, source } = e else {
        return anyhow!("{e}");
    };
    let source = *source;
    let (head, rest) = match field.find(['.', '[']) {
        Some(i) => (&field[..i], &field[i..]),
        None => (field.as_str(), ""),
    };
    let rest = rest.strip_prefix('.').unwrap_or(rest);
    let sub = |section: &str| {
        if rest.is_empty() {
            section.to_string()
        } else if rest.starts_with('[') {
            format!("{section}{rest}")
        } else {
            format!("{section}.{rest}")
        }
    };
    // The loop's own errors, raised while closing it around a plant.
    if let ("nominal" | "actual", fbilc::Error::InvalidParameter { name, reason }) = (head, &source)
    {
        match *name {
            "feedback" => return anyhow!("loop.feedback: {reason}"),
            "controller" => return anyhow!("[controller]: {reason}"),
            "actuator" => return anyhow!("[actuator]: {reason}"),
            _ => {}
        }
    }
    match head {
        "controller" => anyhow!("[controller]: {source}"),
        "nominal" => model_at("[model]", source),
        "actual" => model_at("[actual_model]", source),
        "pid" => anyhow!("[pid]: {source}"),
        "reference" => anyhow!("[reference]: {source}"),
        "tasks" => {
            let index = rest
                .trim_start_matches('[')
                .split(']')
                .next()
                .and_then(|i| i.parse::<usize>().ok());
            match (index, &source) {
                // The name itself is wrong: name the entry by its index.
                (Some(i), fbilc::Error::InvalidParameter { name, reason }) if *name == "name" => {
                    anyhow!("tasks[{i}].name: {reason}")
                }
                (Some(i), _) if i < tasks.len() => anyhow!("task `{}`: {source}", tasks[i]),
                _ => anyhow!("tasks{rest}: {source}"),
            }
        }
        // The tracking time of back-calculation is a key of [pid].
        "actuator" if matches!(&source, fbilc::Error::InvalidParameter { name, .. } if *name == "tracking_time") => {
            at("pid", source)
        }
        "trials" | "constraints" | "backend" | "law" => at("learning", source),
        "memory_budget" => anyhow!("learning.memory_budget_mib: {source}"),
        "u0" => at("learning.u0", source),
        "fit" if rest == "constrained" || rest == "options" => at("fit", source),
        "step" => at(&sub("step_disturbance"), source),
        "saturation" => at(&sub("saturation_study"), source),
        _ => at(&sub(head), source),
    }
}

/// The library's model error with the config key it concerns:
/// `[model].b: expected 2 entries, found 3`.
pub(super) fn model_at(section: &str, e: fbilc::Error) -> anyhow::Error {
    let key = |what: &str| match what {
        "A" | "B" | "C" | "D" => Some(what.to_lowercase()),
        "num" | "den" => Some(what.to_string()),
        // ZOH of Ts A: the sample time is the key a user changes.
        "Ts A" | "sample time Ts" => Some("ts".to_string()),
        _ => None,
    };
    match &e {
        fbilc::Error::DimensionMismatch { what, .. }
        | fbilc::Error::NonFinite { what, .. }
        | fbilc::Error::TooLarge { what, .. } => match key(what) {
            Some(k) => anyhow!(
                "{section}.{k}: {}",
                e.to_string()
                    .split_once(": ")
                    .map_or(e.to_string(), |x| x.1.to_string())
            ),
            None => anyhow!("{section}: {e}"),
        },
        fbilc::Error::NotStrictlyProper { .. } => anyhow!("{section}.d: {e}"),
        fbilc::Error::InvalidParameter { name, reason } => match key(name) {
            Some(k) => anyhow!("{section}.{k}: {reason}"),
            None => anyhow!("{section}: {e}"),
        },
        _ => anyhow!("{section}: {e}"),
    }
}

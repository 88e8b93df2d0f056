//! docs/actuator.md's table of rules and the checks agree: every row of the
//! table is broken here by a config whose error names that row's key, and
//! every case here is a row of the table (so a rule cannot be documented
//! without a check, nor checked without being documented).

use super::Harness;
use crate::common::*;

/// The `(key, rule)` rows of the table under "Configuration".
fn documented() -> Vec<(String, String)> {
    let doc = std::fs::read_to_string(repo_root().join("docs/actuator.md")).unwrap();
    let table = doc
        .split("| key | rule |\n| --- | --- |\n")
        .nth(1)
        .expect("the rule table");
    table
        .lines()
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let cells: Vec<&str> = l.trim_matches('|').split(" | ").map(str::trim).collect();
            (cells[0].trim_matches('`').to_string(), cells[1].to_string())
        })
        .collect()
}

/// One config per documented rule that breaks it (the `[actuator]` lines,
/// the `[pid]` additions and the `[learning]` additions), by the rule's
/// first words.
fn breaking(key: &str, rule: &str) -> Option<(&'static str, &'static str, &'static str)> {
    let start = |s: &str| rule.starts_with(s);
    Some(match key {
        "actuator.u_min" if start("finite") => ("u_min = 6.0\nu_max = 5.0", "", ""),
        "actuator.u_max" if start("finite") => ("u_min = -5.0\nu_max = 1e200", "", ""),
        "actuator.rate_max" if start("positive") => {
            ("u_min = -5.0\nu_max = 5.0\nrate_max = 1e-300", "", "")
        }
        "actuator.rate_max" if start("one rate-limited step") => {
            ("u_min = 1.0\nu_max = 5.0\nrate_max = 1.0", "", "")
        }
        "actuator.rate_max" if start("the reference's first") => {
            ("u_min = -5.0\nu_max = 5.0\nrate_max = 0.05", "", "")
        }
        "actuator.tolerance" => ("u_min = -5.0\nu_max = 5.0\ntolerance = 2.0", "", ""),
        "pid.tracking_time" => (
            "u_min = -5.0\nu_max = 5.0",
            "anti_windup = \"back_calculation\"\ntracking_time = 0.001",
            "",
        ),
        "pid.anti_windup" => ("", "anti_windup = \"clamping\"", ""),
        "learning.constraints" => ("", "", "constraints = \"exact\""),
        _ => return None,
    })
}

#[test]
fn every_documented_actuator_rule_is_checked_and_names_its_key() {
    let mut h = Harness::new();
    let rows = documented();
    assert!(rows.len() >= 9, "{rows:?}");
    for (key, rule) in &rows {
        let (actuator, pid, learning) =
            breaking(key, rule).unwrap_or_else(|| panic!("no case breaks `{key}`: {rule}"));
        let mut text = SMALL_LOOP
            .replace("kd = 0.1", &format!("kd = 0.1\n{pid}"))
            .replace("trials = 3", &format!("trials = 3\n{learning}"));
        if !actuator.is_empty() {
            text.push_str(&format!("[actuator]\n{actuator}\n"));
        }
        // In every mode: without constrained learning too.
        assert!(!text.contains("constraints") || *key == "learning.constraints");
        h.run_case(&format!("{key}: {rule}"), &text, &format!("{key}:"));
    }
}

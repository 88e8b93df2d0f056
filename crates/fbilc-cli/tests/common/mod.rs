//! Helpers shared by the binary's integration tests: running `fbilc`, the
//! paper's loop as a simulated rig, trial files and state snapshots.
#![allow(dead_code)] // each test binary uses a part

use fbilc::prelude::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

pub mod svg;

/// A small loop of the user's kind: N = 300, three trials.
pub const SMALL_LOOP: &str = r#"name = "h"
[model]
kind = "transfer_function"
num = [1.0]
den = [1.0, 2.0, 1.0]
ts = 0.01
[pid]
kp = 2.0
ki = 1.0
kd = 0.1
[reference]
duration = 3.0
segments = [{ start = 0.0, shape = { kind = "parabola", amplitude = 0.4, period = 3.0 } }]
[weights]
q = 1.0
r = 0.001
s = 0.0
[learning]
trials = 3
"#;

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub fn command(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fbilc"));
    c.args(args).current_dir(repo_root()).stdin(Stdio::null());
    c
}

pub fn fbilc_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = command(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("the binary runs")
}

pub fn fbilc(args: &[&str]) -> Output {
    fbilc_env(args, &[])
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

pub fn paper_config() -> PathBuf {
    repo_root().join("configs/paper-nominal.toml")
}

/// The rig: the paper's motor under the initial PID, simulated by the library.
pub fn simulate(u_ff: &[f64]) -> TrialRecord {
    let y_d = reference::paper_known_task().sample(0.01).unwrap();
    let cl = ClosedLoop::new(dc_motor::printed_5_3(), PidGains::paper_initial()).unwrap();
    cl.simulate(&y_d, u_ff, &Disturbances::none()).unwrap()
}

pub fn trial_text(rec: &TrialRecord, with_u_ff: bool, with_y_d: bool) -> String {
    let mut text = String::from("t,y");
    if with_u_ff {
        text.push_str(",u_ff");
    }
    if with_y_d {
        text.push_str(",y_d");
    }
    text.push('\n');
    for k in 0..rec.len() {
        text.push_str(&format!("{},{}", k as f64 * 0.01, rec.y[k]));
        if with_u_ff {
            text.push_str(&format!(",{}", rec.u_ff[k]));
        }
        if with_y_d {
            text.push_str(&format!(",{}", rec.y_d[k]));
        }
        text.push('\n');
    }
    text
}

pub fn write_trial(path: &Path, rec: &TrialRecord, with_u_ff: bool, with_y_d: bool) {
    std::fs::write(path, trial_text(rec, with_u_ff, with_y_d)).unwrap();
}

/// The values of a feedforward file (after its tag line and header).
pub fn read_feedforward(path: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("# fbilc feedforward for trial "));
    assert_eq!(lines.next(), Some("t,u_ff"));
    lines
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect()
}

/// Every regular file of a folder with its bytes, except `lock` (it holds
/// nothing: the lock is the kernel's, and the file is created on first use).
pub fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap())
        .filter(|e| e.file_type().unwrap().is_file() && e.file_name() != "lock")
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

pub fn init_state(dir: &Path) {
    let out = fbilc(&["init", "--config", s(&paper_config()), "--state", s(dir)]);
    assert!(out.status.success(), "{}", stderr(&out));
}

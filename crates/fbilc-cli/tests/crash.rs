//! `kill -9` during `learn` at seeded random moments: after every kill the
//! state and the next feedforward form a consistent pair (the old one, or the
//! new feedforward one trial ahead of the old state, or the new pair),
//! `status` reads it, and no lock is left behind.

mod common;

use common::*;
use serde_json::Value;
use std::time::Instant;

/// A 64-bit linear congruential generator (Knuth's MMIX constants): the
/// kill moments are the same on every run.
struct Lcg(u64);

impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn status(state: &std::path::Path) -> Value {
    let out = fbilc(&["status", "--state", s(state), "--json"]);
    assert!(
        out.status.success(),
        "status after a kill: {}",
        stderr(&out)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn kill_nine_during_learn_leaves_a_consistent_pair() {
    const SEED: u64 = 2026;
    const KILLS: usize = 36;
    let work = tempfile::tempdir().unwrap();
    let state = work.path().join("state");
    init_state(&state);
    let trial = work.path().join("trial.csv");
    let ff = state.join("next_u_ff.csv");
    // How long one learn takes here, to spread the kills over it.
    write_trial(&trial, &simulate(&read_feedforward(&ff)), true, false);
    let t0 = Instant::now();
    let out = fbilc(&["learn", "--state", s(&state), "--trial", s(&trial)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let typical = t0.elapsed();
    let mut rng = Lcg(SEED);
    let (mut old, mut ahead, mut new) = (0, 0, 0);
    for k in 0..KILLS {
        let before = status(&state);
        assert_eq!(before["feedforward"], "agrees", "kill {k}: {before}");
        let u = read_feedforward(&ff);
        write_trial(&trial, &simulate(&u), true, false);
        let mut child = command(&["learn", "--state", s(&state), "--trial", s(&trial)])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(typical.mul_f64(1.2 * rng.unit()));
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        let after = status(&state);
        let trials = (
            before["trials"].as_u64().unwrap(),
            after["trials"].as_u64().unwrap(),
        );
        match after["feedforward"].as_str().unwrap() {
            "agrees" if trials.1 == trials.0 => old += 1,
            "agrees" if trials.1 == trials.0 + 1 => new += 1,
            "ahead_of_state" if trials.1 == trials.0 => {
                ahead += 1;
                // As status says: rerun learn with the same trial.
                let out = fbilc(&["learn", "--state", s(&state), "--trial", s(&trial)]);
                assert!(out.status.success(), "kill {k}: {}", stderr(&out));
                let fixed = status(&state);
                assert_eq!(fixed["feedforward"], "agrees");
                assert_eq!(fixed["trials"].as_u64().unwrap(), trials.0 + 1);
            }
            other => panic!("kill {k}: inconsistent pair: {other}, trials {trials:?}"),
        }
        // No stale lock: the next command takes it at once.
        let out = fbilc(&["fit-pid", "--state", s(&state), "--method", "literal"]);
        assert!(
            out.status.success() || stderr(&out).contains("has no trial yet"),
            "kill {k}: {}",
            stderr(&out)
        );
    }
    // Learning still works after all this, and the history has no gaps.
    let st = status(&state);
    let n = st["trials"].as_u64().unwrap() as usize;
    let rmse = st["rmse"].as_array().unwrap();
    assert_eq!(rmse.len(), n);
    assert!(old + ahead + new == KILLS);
    eprintln!(
        "{KILLS} kills (learn takes {typical:?}): {old} before any write, {ahead} between the writes, {new} after both"
    );
}

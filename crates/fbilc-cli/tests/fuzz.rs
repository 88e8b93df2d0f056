//! Seeded fuzzing of the two readers of user files, in CI and in bounded
//! time: the experiment parser (`ExperimentFile::load`, every check behind
//! it) and the trial reader (`fbilc learn`'s whole path). Each case mutates
//! a valid file with hostile tokens; for every case: no panic, nothing
//! written outside the state folder (nothing at all when it fails), and a
//! failure's first line names the file (and the key or line inside it).
//! The generator is proptest's ChaCha with its fixed seed, so every machine
//! runs the same cases.

mod common;

use common::*;
use fbilc_cli::config::ExperimentFile;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::fs;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

/// Cases per reader.
const CASES: u32 = 2000;

/// The small loop with a drive, units and a task read from a file: every
/// kind of section a user writes.
fn config() -> String {
    SMALL_LOOP
        .replace("duration = 3.0", "duration = 1.0")
        .replace("period = 3.0", "period = 1.0")
        + "[actuator]\nu_min = -5.0\nu_max = 5.0\n[units]\noutput = \"rad\"\n\
           [[tasks]]\nname = \"known\"\nfile = \"ref.csv\"\n"
}

/// Values a hostile user writes in place of a good one.
const TOKENS: &[&str] = &[
    "0",
    "-1",
    "1e-300",
    "1e300",
    "nan",
    "inf",
    "-inf",
    "\"\"",
    "\"a\\nb\"",
    "\"\\u001b[2J\"",
    "\"/../../x\"",
    "[]",
    "[[]]",
    "[0.0, 0.0]",
    "[1e308, 1e308]",
    "{}",
    "true",
    "\"2\"",
    "2.0",
    "18446744073709551615",
    "-9223372036854775808",
    "\"ref.csv\"",
    "\"/dev/zero\"",
    "\"missing.csv\"",
    "[1, [2]]",
    "\"\\u202e\"",
    "0.02",
    "100000000",
];

/// The file's lines with one of: a value replaced by a token, a line
/// dropped, a line repeated, a byte changed, or the text cut short.
fn mutated(text: &str, choice: u32, line: usize, token: usize, byte: u8) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let i = line % lines.len();
    match choice % 5 {
        0 => {
            if let Some((k, _)) = lines[i].split_once(" = ") {
                lines[i] = format!("{k} = {}", TOKENS[token % TOKENS.len()]);
            }
        }
        1 => {
            lines.remove(i);
        }
        2 => {
            let l = lines[i].clone();
            lines.insert(i, l);
        }
        3 => {
            let mut b = lines[i].clone().into_bytes();
            if !b.is_empty() {
                let at = token % b.len();
                b[at] = byte;
            }
            lines[i] = String::from_utf8_lossy(&b).into_owned();
        }
        _ => lines.truncate(i.max(1)),
    }
    lines.join("\n") + "\n"
}

/// Every entry of `dir` with its bytes (not following links).
fn listing(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let bytes = if e.file_type().unwrap().is_file() {
                fs::read(e.path()).unwrap()
            } else {
                Vec::new()
            };
            (e.file_name().to_string_lossy().into_owned(), bytes)
        })
        .collect();
    v.sort();
    v
}

fn runner() -> TestRunner {
    TestRunner::new_with_rng(
        Config {
            cases: CASES,
            failure_persistence: None,
            ..Config::default()
        },
        TestRng::deterministic_rng(RngAlgorithm::ChaCha),
    )
}

#[test]
fn the_experiment_parser_survives_hostile_files() {
    let dir = tempfile::tempdir().unwrap();
    let rows: String = (0..=100)
        .map(|k| format!("{:.2},0.5\n", k as f64 * 0.01))
        .collect();
    fs::write(dir.path().join("ref.csv"), format!("t,y_d\n{rows}")).unwrap();
    let cfg = dir.path().join("fuzz.toml");
    assert!(ExperimentFile::load(&{
        fs::write(&cfg, config()).unwrap();
        cfg.clone()
    })
    .is_ok());
    let (ok, failed) = (std::cell::Cell::new(0u32), std::cell::Cell::new(0u32));
    let strategy = (any::<u32>(), any::<usize>(), any::<usize>(), any::<u8>());
    let base = config();
    runner()
        .run(&strategy, |(choice, line, token, byte)| {
            let text = mutated(&base, choice, line, token, byte);
            fs::write(&cfg, &text).unwrap();
            let before = listing(dir.path());
            let result = catch_unwind(AssertUnwindSafe(|| ExperimentFile::load(&cfg)));
            let Ok(result) = result else {
                panic!("the parser panicked on:\n{text}");
            };
            prop_assert!(listing(dir.path()) == before, "the parser wrote a file");
            match result {
                Ok(_) => ok.set(ok.get() + 1),
                Err(e) => {
                    failed.set(failed.get() + 1);
                    let first = format!("{e:#}");
                    let first = first.lines().next().unwrap_or("");
                    prop_assert!(
                        first.contains(s(&cfg)),
                        "the error does not name the file: {first}\n{text}"
                    );
                }
            }
            Ok(())
        })
        .unwrap();
    let (ok, failed) = (ok.get(), failed.get());
    println!("experiment parser: {CASES} cases, {ok} accepted, {failed} refused");
    assert!(ok > 0 && failed > 0);
}

#[test]
fn the_trial_reader_survives_hostile_files() {
    let work = tempfile::tempdir().unwrap();
    let state = work.path().join("state");
    init_state(&state);
    let good = trial_text(&simulate(&vec![0.0; 1000]), true, true);
    let trial = work.path().join("trial.csv");
    let pristine: Vec<(String, Vec<u8>)> = listing(&state);
    let (ok, failed) = (std::cell::Cell::new(0u32), std::cell::Cell::new(0u32));
    let strategy = (any::<u32>(), any::<usize>(), any::<usize>(), any::<u8>());
    runner()
        .run(&strategy, |(choice, line, token, byte)| {
            let text = mutated(&good, choice, line, token, byte);
            fs::write(&trial, &text).unwrap();
            // Each case learns from the same state.
            for (name, bytes) in &pristine {
                if name != "lock" {
                    fs::write(state.join(name), bytes).unwrap();
                }
            }
            let outside = listing(work.path());
            let result = catch_unwind(AssertUnwindSafe(|| {
                fbilc_cli::rig::learn(&state, &trial, None, None, true, false)
            }));
            let Ok(result) = result else {
                panic!("learn panicked on a trial file");
            };
            // Nothing outside the state folder changes (the folder's own
            // entry is listed by name only).
            prop_assert!(
                listing(work.path()) == outside,
                "learn wrote outside the state"
            );
            match result {
                Ok(()) => ok.set(ok.get() + 1),
                Err(e) => {
                    failed.set(failed.get() + 1);
                    prop_assert!(
                        listing(&state) == pristine,
                        "a failed learn changed the state"
                    );
                    let msg = format!("{e:#}");
                    let first = msg.lines().next().unwrap_or("");
                    prop_assert!(
                        first.contains(s(&trial)),
                        "the error does not name the trial file: {first}"
                    );
                }
            }
            Ok(())
        })
        .unwrap();
    let (ok, failed) = (ok.get(), failed.get());
    println!("trial reader: {CASES} cases, {ok} learned, {failed} refused");
    assert!(ok > 0 && failed > 0);
}

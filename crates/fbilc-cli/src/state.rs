//! The learner's state on disk for the between-trials workflow.
//!
//! A state folder holds one file, `state.json` (format version, the
//! experiment file's text and its fingerprint, the reference, the current
//! feedforward, the last trial and the history), and while a command works on
//! it, a `lock` file. The learner itself (lifted model and Cholesky factor, or
//! the Riccati recursion) is rebuilt from the stored experiment on every call:
//! it is deterministic, so the result is bit-identical to keeping it, and the
//! state stays `O(N)` on disk.
//!
//! Every write is atomic: the new state goes to `state.json.tmp` in the same
//! folder, is fsynced, renamed over `state.json`, and the folder is fsynced.
//! A command that fails for any reason before the rename leaves `state.json`
//! byte for byte as it was.

use anyhow::{anyhow, bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Version of the `state.json` layout; a state of another version is refused.
pub const FORMAT_VERSION: u32 = 1;
pub const STATE_FILE: &str = "state.json";
pub const LOCK_FILE: &str = "lock";

/// FNV-1a, 64 bit: a stable fingerprint of the experiment text (not a
/// cryptographic hash; it detects a state and a config that do not belong
/// together).
pub fn fingerprint(text: &str) -> String {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in text.as_bytes() {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    format!("{h:016x}")
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrialEntry {
    pub trial: usize,
    pub rmse: f64,
    pub uff_norm: f64,
    pub cost: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct State {
    pub format_version: u32,
    pub fingerprint: String,
    /// The experiment file, verbatim.
    pub config: String,
    pub ts: f64,
    /// Lifted trial length.
    pub n: usize,
    /// The reference `y_d(0..N)`.
    pub y_d: Vec<f64>,
    /// The feedforward for the next trial, `u_ff(0..N-1)`.
    pub u_ff: Vec<f64>,
    /// The feedforward applied in the last trial (for the cost's `u_{k-1}`).
    pub u_prev: Option<Vec<f64>>,
    /// The last trial's total input `u(0..N)` and error `e(0..N)` (for fit-pid).
    pub last_u: Option<Vec<f64>>,
    pub last_e: Option<Vec<f64>>,
    pub history: Vec<TrialEntry>,
}

impl State {
    /// Parses and checks a state file's text (never panics on bad input).
    pub fn parse(text: &str, origin: &str) -> Result<State> {
        if text.trim().is_empty() {
            bail!("{origin}: the state file is empty");
        }
        // Read the version first so an old or new layout gets the right message.
        let probe: serde_json::Value = serde_json::from_str(text).with_context(|| {
            format!("{origin}: the state file is not valid JSON (truncated or corrupted?)")
        })?;
        match probe.get("format_version").and_then(|v| v.as_u64()) {
            Some(v) if v == FORMAT_VERSION as u64 => {}
            Some(v) => bail!(
                "{origin}: state format version {v} is not supported by this fbilc (it reads version {FORMAT_VERSION})"
            ),
            None => bail!("{origin}: not an fbilc state (no format_version)"),
        }
        let s: State = serde_json::from_value(probe)
            .with_context(|| format!("{origin}: invalid state file"))?;
        if fingerprint(&s.config) != s.fingerprint {
            bail!(
                "{origin}: the stored experiment does not match the state's fingerprint ({} vs {}): the state was written for a different config",
                fingerprint(&s.config),
                s.fingerprint
            );
        }
        let ok = s.y_d.len() == s.n + 1
            && s.u_ff.len() == s.n
            && s.u_prev.as_ref().is_none_or(|u| u.len() == s.n)
            && s.last_u.as_ref().is_none_or(|u| u.len() == s.n + 1)
            && s.last_e.as_ref().is_none_or(|u| u.len() == s.n + 1);
        if !(ok && s.ts.is_finite() && s.ts > 0.0) {
            bail!(
                "{origin}: inconsistent state (vector lengths do not match N = {})",
                s.n
            );
        }
        Ok(s)
    }

    pub fn load(dir: &Path) -> Result<State> {
        let path = dir.join(STATE_FILE);
        let text = fs::read_to_string(&path)
            .with_context(|| format!("cannot read state {}", path.display()))?;
        State::parse(&text, &path.display().to_string())
    }

    /// Writes the state atomically (see the module docs).
    pub fn save(&self, dir: &Path) -> Result<()> {
        let text = serde_json::to_string(self)? + "\n";
        atomic_write(&dir.join(STATE_FILE), text.as_bytes())
    }
}

/// Test hook: `FBILC_FAIL_BEFORE_RENAME=1` makes every atomic write stop
/// after the temporary file is written and synced, as a crash would.
fn fail_before_rename() -> bool {
    std::env::var_os("FBILC_FAIL_BEFORE_RENAME").is_some_and(|v| v == "1")
}

pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| anyhow!("{}: not a file path", path.display()))?;
    let tmp = dir.join(format!("{}.tmp", name.to_string_lossy()));
    {
        let mut f =
            File::create(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?;
        f.write_all(bytes)
            .with_context(|| format!("cannot write {}", tmp.display()))?;
        f.sync_all()
            .with_context(|| format!("cannot sync {}", tmp.display()))?;
    }
    if fail_before_rename() {
        bail!(
            "injected failure before renaming {} (FBILC_FAIL_BEFORE_RENAME)",
            tmp.display()
        );
    }
    fs::rename(&tmp, path)
        .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))?;
    File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("cannot sync folder {}", dir.display()))?;
    Ok(())
}

/// An exclusive lock on a state folder, released when dropped.
pub struct Lock {
    path: PathBuf,
}

impl Lock {
    pub fn acquire(dir: &Path) -> Result<Lock> {
        let path = dir.join(LOCK_FILE);
        match OpenOptions::new().write(true).create_new(true).open(&path) {
            Ok(mut f) => {
                let _ = writeln!(f, "{}", std::process::id());
                Ok(Lock { path })
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let holder = fs::read_to_string(&path).unwrap_or_default();
                bail!(
                    "state {} is locked by another fbilc process (lock file {}, pid {}); if none is running, remove the lock file",
                    dir.display(),
                    path.display(),
                    holder.trim()
                )
            }
            Err(e) => Err(e).with_context(|| format!("cannot create lock file {}", path.display())),
        }
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn fingerprint_is_stable() {
        // FNV-1a 64 test vectors.
        assert_eq!(fingerprint(""), "cbf29ce484222325");
        assert_eq!(fingerprint("a"), "af63dc4c8601ec8c");
    }

    proptest! {
        /// Arbitrary bytes never panic the state parser.
        #[test]
        fn state_parser_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let text = String::from_utf8_lossy(&bytes);
            let _ = State::parse(&text, "fuzz");
        }

        /// Arbitrary mutations of a valid state never panic either.
        #[test]
        fn mutated_state_never_panics(cut in 0usize..400, byte in any::<u8>(), pos in 0usize..400) {
            let s = State {
                format_version: FORMAT_VERSION,
                fingerprint: fingerprint("x"),
                config: "x".into(),
                ts: 0.1,
                n: 2,
                y_d: vec![0.0, 1.0, 2.0],
                u_ff: vec![0.0, 0.0],
                u_prev: None,
                last_u: None,
                last_e: None,
                history: vec![],
            };
            let mut text = serde_json::to_string(&s).unwrap().into_bytes();
            if pos < text.len() { text[pos] = byte; }
            text.truncate(cut.min(text.len()));
            let _ = State::parse(&String::from_utf8_lossy(&text), "fuzz");
        }
    }
}

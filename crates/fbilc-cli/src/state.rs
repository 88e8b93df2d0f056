//! The learner's state on disk for the between-trials workflow.
//!
//! A state folder holds `state.json` (format version 2: the resolved
//! experiment and its fingerprint, the reference, the next feedforward, the
//! last trial, the history with each trial's content hash, and checksums),
//! the next feedforward `next_u_ff.csv` (unless `learn --out` puts it
//! elsewhere), the reference `reference.csv`, and `lock`, the file a
//! command holds an OS lock on while it works. The learner itself (lifted
//! model and Cholesky factor, or the Riccati recursion) is rebuilt from the
//! stored experiment on every call: it is deterministic, so the result is
//! bit-identical to keeping it, and the state stays `O(N)` on disk.
//!
//! ## Integrity
//! Every part of the state is covered by a SHA-256 checksum over its
//! canonical JSON: `experiment` (the resolved experiment text and its
//! fingerprint), `reference` (`ts`, `N`, `y_d`), `feedforward` (`u_ff`,
//! `u_prev`, where the feedforward was written), `last_trial` (`last_u`,
//! `last_e`) and `history`; `all` covers the five. A state whose content does
//! not match is refused, naming the part that differs. The reference part is
//! also re-derived from the stored experiment, so `ts`, `N` or `y_d` that
//! disagree with it are named too.

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::Path;

use crate::fsio;

/// Version of the `state.json` layout; a state of another version is refused.
pub const FORMAT_VERSION: u32 = 2;
pub const STATE_FILE: &str = "state.json";
pub const FEEDFORWARD_FILE: &str = "next_u_ff.csv";
pub const REFERENCE_FILE: &str = "reference.csv";

/// SHA-256 of `bytes`, as lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let d = Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// A stable fingerprint of an experiment's resolved text: the first 16 hex
/// digits of its SHA-256.
pub fn fingerprint(text: &str) -> String {
    sha256_hex(text.as_bytes())[..16].to_string()
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrialEntry {
    pub trial: usize,
    pub rmse: f64,
    pub uff_norm: f64,
    pub cost: f64,
    /// SHA-256 of the trial's content (its columns' values, see
    /// [`trial_hash`]): the same trial fed twice is recognised.
    pub trial_hash: String,
    /// SHA-256 of the measured output alone ([`output_hash`]): the same log
    /// fed twice is recognised even without a `u_ff` column (whose stand-in,
    /// the state's next feedforward, has changed by then). Absent in states
    /// written before fbilc kept it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_hash: Option<String>,
    /// The fraction of samples `t = 0..N-1` the drive saturated, when the
    /// trial's log had the applied input `u` (absent otherwise, and in
    /// states written before fbilc logged it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saturated_fraction: Option<f64>,
    /// The learning guard's model check of this trial against the one
    /// before: `||de_measured - de_predicted|| / ||de_predicted||` on the
    /// given model (absent: trial 0, plain NOILC, or an older state).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_mismatch: Option<f64>,
    /// What the guard said about this trial: its warning, or that the
    /// safeguard returned to the best trial (absent: nothing).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub guard_notes: Vec<String>,
    /// Per output, for an experiment with several axes (absent: one axis).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rmse_by_output: Option<Vec<f64>>,
    /// The model-free law's extra runs learned from after this trial
    /// (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extra_runs: Option<usize>,
}

/// The checksums of the state's parts (see the module docs).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Checksums {
    pub experiment: String,
    pub reference: String,
    pub feedforward: String,
    pub last_trial: String,
    pub history: String,
    /// The guard's part (empty in states without one, which keep their
    /// old `all`).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub guard: String,
    /// The pending extra runs' part (empty without them).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub pending_extra: String,
    pub all: String,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct State {
    pub format_version: u32,
    pub fingerprint: String,
    /// The experiment, resolved (`extends` applied), as TOML.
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
    /// Where the next feedforward was last written (absolute path).
    pub feedforward_file: Option<String>,
    /// The last trial's total input `u(0..N)` and error `e(0..N)` (for fit-pid).
    pub last_u: Option<Vec<f64>>,
    pub last_e: Option<Vec<f64>>,
    pub history: Vec<TrialEntry>,
    /// What the learning guard keeps between trials (absent: plain NOILC,
    /// or a state written before fbilc had it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guard: Option<crate::guard_state::GuardJson>,
    /// The model-free law's two extra runs awaited after the last trial
    /// (absent: none; `learn --extra` takes their logs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pending_extra: Option<PendingExtra>,
    /// The channels of an experiment with several axes (absent: one axis).
    /// Its signals are then time-major: `y_d` and `last_e` hold `p` values
    /// per sample, `u_ff`, `u_prev` and `last_u` `m` (docs/mimo.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channels: Option<Channels>,
    /// The never-worse safeguard of several axes (absent: one axis, or the
    /// safeguard off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mimo_guard: Option<MimoGuardJson>,
    pub checksums: Checksums,
}

/// The output and input names of an experiment with several axes.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Channels {
    pub outputs: Vec<String>,
    pub inputs: Vec<String>,
}

/// [`fbilc::ilc::mimo::safeguard::MimoSafeguard`] as the state keeps it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MimoGuardJson {
    pub best_trial: Option<usize>,
    pub best_rmse: Option<f64>,
    /// The best trial's feedforward `u_ff(0..N-1)`, time-major.
    pub best_u_ff: Option<Vec<f64>>,
    /// Its lifted error `e(1..N)`, time-major.
    pub best_e: Option<Vec<f64>>,
    pub gamma: f64,
    pub reverts: usize,
    /// The smallest noise estimate per output seen (absent in states from
    /// before it was kept).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_sigma: Option<Vec<f64>>,
}

impl MimoGuardJson {
    pub fn from_guard(g: &fbilc::ilc::mimo::safeguard::MimoSafeguard) -> Self {
        Self {
            best_trial: g.best.as_ref().map(|b| b.trial),
            best_rmse: g.best.as_ref().map(|b| b.rmse),
            best_u_ff: g.best.as_ref().map(|b| b.u.clone()),
            best_e: g.best.as_ref().map(|b| b.e.clone()),
            gamma: g.gamma,
            reverts: g.reverts,
            noise_sigma: g.noise.clone(),
        }
    }

    /// The safeguard, or `None` when its best trial is incomplete.
    pub fn to_guard(&self) -> Option<fbilc::ilc::mimo::safeguard::MimoSafeguard> {
        use fbilc::ilc::mimo::safeguard::{MimoBest, MimoSafeguard};
        let best = match (
            &self.best_trial,
            &self.best_rmse,
            &self.best_u_ff,
            &self.best_e,
        ) {
            (Some(trial), Some(rmse), Some(u), Some(e)) => Some(MimoBest {
                trial: *trial,
                rmse: *rmse,
                u: u.clone(),
                e: e.clone(),
            }),
            (None, None, None, None) => None,
            _ => return None,
        };
        Some(MimoSafeguard {
            best,
            gamma: self.gamma,
            reverts: self.reverts,
            noise: self.noise_sigma.clone(),
        })
    }

    fn all_finite(&self) -> bool {
        let vectors = self
            .best_u_ff
            .iter()
            .chain(&self.best_e)
            .chain(&self.noise_sigma)
            .flatten();
        self.gamma.is_finite()
            && self.best_rmse.is_none_or(f64::is_finite)
            && vectors.clone().all(|v| v.is_finite())
    }
}

/// The model-free law's extra runs after trial `trial` (which ran `a` with
/// error `e`): the two inputs written to `files`, run from rest with the
/// reference, in that order.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PendingExtra {
    pub trial: usize,
    /// The learned signal `a(0..N-1)` the trial ran.
    pub a: Vec<f64>,
    /// `a_hat = mean(a)` and `alpha rev(e) + a_hat`.
    pub inputs: [Vec<f64>; 2],
    /// Where they were written (absolute paths).
    pub files: [String; 2],
}

fn hash_of<T: Serialize>(part: &T) -> String {
    sha256_hex(&serde_json::to_vec(part).expect("plain data serialises"))
}

impl State {
    /// The checksums of the current content.
    pub fn compute_checksums(&self) -> Checksums {
        let experiment = hash_of(&(&self.config, &self.fingerprint));
        let reference = match &self.channels {
            Some(c) => hash_of(&(self.ts, self.n, &self.y_d, c)),
            None => hash_of(&(self.ts, self.n, &self.y_d)),
        };
        let feedforward = hash_of(&(&self.u_ff, &self.u_prev, &self.feedforward_file));
        let last_trial = hash_of(&(&self.last_u, &self.last_e));
        let history = hash_of(&self.history);
        let guard = match (&self.guard, &self.mimo_guard) {
            (Some(g), _) => hash_of(g),
            (None, Some(g)) => hash_of(g),
            (None, None) => String::new(),
        };
        let pending_extra = self.pending_extra.as_ref().map(hash_of).unwrap_or_default();
        let all = sha256_hex(
            format!(
                "{experiment}{reference}{feedforward}{last_trial}{history}{guard}{pending_extra}"
            )
            .as_bytes(),
        );
        Checksums {
            experiment,
            reference,
            feedforward,
            last_trial,
            history,
            guard,
            pending_extra,
            all,
        }
    }

    /// Sets the checksums to the content's.
    pub fn seal(&mut self) {
        self.checksums = self.compute_checksums();
    }

    /// The trial the next feedforward is for (0-based: trial `k` after `k`
    /// learned trials).
    pub fn next_trial(&self) -> usize {
        self.history.len()
    }

    /// Parses and checks a state file's text (never panics on bad input).
    pub fn parse(text: &str, origin: &str) -> Result<State> {
        if text.trim().is_empty() {
            bail!("{origin}: the state file is empty");
        }
        // Read the version first so an old or new layout gets the right message.
        let probe: serde_json::Value = serde_json::from_str(text).with_context(|| {
            format!("{origin}: the state file is not valid JSON (truncated or corrupted?)")
        })?;
        match probe.get("format_version") {
            Some(v) if v.as_u64() == Some(FORMAT_VERSION as u64) => {}
            Some(v) if v.as_u64().is_some() => bail!(
                "{origin}: state format version {v} is not supported by this fbilc (it reads version {FORMAT_VERSION}); create a new state with `fbilc init`"
            ),
            Some(v) => bail!(
                "{origin}: format_version is {v}, not a whole number; this fbilc writes and reads \
                 format_version {FORMAT_VERSION} (the file was edited or is not an fbilc state)"
            ),
            None => bail!("{origin}: not an fbilc state (no format_version)"),
        }
        let s: State = serde_json::from_value(probe)
            .with_context(|| format!("{origin}: invalid state file"))?;
        let want = s.compute_checksums();
        let parts = [
            ("experiment", &s.checksums.experiment, &want.experiment),
            (
                if s.channels.is_some() {
                    "reference (ts, n, y_d, channels)"
                } else {
                    "reference (ts, n, y_d)"
                },
                &s.checksums.reference,
                &want.reference,
            ),
            (
                "feedforward (u_ff, u_prev, feedforward_file)",
                &s.checksums.feedforward,
                &want.feedforward,
            ),
            (
                "last trial (last_u, last_e)",
                &s.checksums.last_trial,
                &want.last_trial,
            ),
            ("history", &s.checksums.history, &want.history),
            ("learning guard", &s.checksums.guard, &want.guard),
            (
                "pending extra runs",
                &s.checksums.pending_extra,
                &want.pending_extra,
            ),
            ("whole state", &s.checksums.all, &want.all),
        ];
        for (part, stored, computed) in parts {
            if stored != computed {
                bail!(
                    "{origin}: the {part} does not match its checksum (stored {}, content gives {}): the state was edited or corrupted; restore it from a copy or start again with `fbilc init --force`",
                    short(stored),
                    short(computed)
                );
            }
        }
        if fingerprint(&s.config) != s.fingerprint {
            bail!(
                "{origin}: the stored experiment does not match the state's fingerprint ({} vs {})",
                fingerprint(&s.config),
                s.fingerprint
            );
        }
        s.check_lengths(origin)?;
        if !(s.ts.is_finite() && s.ts > 0.0) {
            bail!("{origin}: ts = {} is not a positive sample time", s.ts);
        }
        Ok(s)
    }

    /// Every vector's length for `N` and the channels.
    fn check_lengths(&self, origin: &str) -> Result<()> {
        // Values per sample: outputs `p` and inputs `m` (1 and 1 on one axis).
        let (p, m) = self
            .channels
            .as_ref()
            .map_or((1, 1), |c| (c.outputs.len(), c.inputs.len()));
        if self.channels.is_some() {
            if p == 0 || m == 0 {
                bail!("{origin}: channels: no outputs or no inputs");
            }
            if self.guard.is_some() || self.pending_extra.is_some() {
                bail!("{origin}: a state with several axes has no SISO guard or extra runs");
            }
        }
        let lengths = [
            ("y_d", self.y_d.len(), (self.n + 1) * p),
            ("u_ff", self.u_ff.len(), self.n * m),
            (
                "u_prev",
                self.u_prev.as_ref().map_or(self.n * m, Vec::len),
                self.n * m,
            ),
            (
                "last_u",
                self.last_u.as_ref().map_or((self.n + 1) * m, Vec::len),
                (self.n + 1) * m,
            ),
            (
                "last_e",
                self.last_e.as_ref().map_or((self.n + 1) * p, Vec::len),
                (self.n + 1) * p,
            ),
        ];
        if let Some(g) = &self.mimo_guard {
            for (name, v, expected) in [
                ("mimo_guard.best_u_ff", &g.best_u_ff, self.n * m),
                ("mimo_guard.best_e", &g.best_e, self.n * p),
            ] {
                if let Some(found) = v.as_ref().map(Vec::len).filter(|&f| f != expected) {
                    bail!(
                        "{origin}: {name} has {found} values, expected {expected} for N = {}",
                        self.n
                    );
                }
            }
        }
        if let Some(p) = &self.pending_extra {
            for (name, found, expected) in [
                ("pending_extra.a", p.a.len(), self.n),
                ("pending_extra.inputs[0]", p.inputs[0].len(), self.n),
                ("pending_extra.inputs[1]", p.inputs[1].len(), self.n),
            ] {
                if found != expected {
                    bail!(
                        "{origin}: {name} has {found} values, expected {expected} for N = {}",
                        self.n
                    );
                }
            }
        }
        for (name, found, expected) in lengths {
            if found != expected {
                bail!(
                    "{origin}: {name} has {found} values, expected {expected} for N = {}",
                    self.n
                );
            }
        }
        Ok(())
    }

    pub fn load(dir: &Path) -> Result<State> {
        let path = dir.join(STATE_FILE);
        let text = fsio::read_text(&path, "state", fsio::STATE_CAP)?;
        State::parse(&text, &path.display().to_string())
    }

    /// Checks that every number is finite (a state is never written with a
    /// NaN or an infinity, which JSON cannot hold).
    pub fn check_finite(&self) -> Result<()> {
        let vectors: [(&str, Option<&Vec<f64>>); 5] = [
            ("y_d", Some(&self.y_d)),
            ("u_ff", Some(&self.u_ff)),
            ("u_prev", self.u_prev.as_ref()),
            ("last_u", self.last_u.as_ref()),
            ("last_e", self.last_e.as_ref()),
        ];
        for (name, v) in vectors {
            if let Some(i) = v.and_then(|v| v.iter().position(|x| !x.is_finite())) {
                bail!("the new state's {name} has a non-finite value at sample {i}; nothing was written");
            }
        }
        for h in &self.history {
            if !(h.rmse.is_finite() && h.uff_norm.is_finite() && h.cost.is_finite()) {
                bail!(
                    "trial {}: RMSE {}, ||u_ff|| {} or cost {} is not finite; nothing was written",
                    h.trial,
                    h.rmse,
                    h.uff_norm,
                    h.cost
                );
            }
        }
        if let Some(p) = &self.pending_extra {
            let all = p.a.iter().chain(&p.inputs[0]).chain(&p.inputs[1]);
            if all.clone().any(|v| !v.is_finite()) {
                bail!("the new state's pending extra runs have a non-finite value; nothing was written");
            }
        }
        if self.mimo_guard.as_ref().is_some_and(|g| !g.all_finite()) {
            bail!("the new state's safeguard has a non-finite value; nothing was written");
        }
        if self.guard.as_ref().is_some_and(|g| !g.all_finite()) {
            bail!("the new state's learning guard has a non-finite value; nothing was written");
        }
        Ok(())
    }

    /// Checks and seals the state, and returns the text of its file.
    pub fn to_text(&mut self) -> Result<String> {
        self.check_finite()?;
        self.seal();
        Ok(serde_json::to_string(self)? + "\n")
    }

    /// Seals and writes the state atomically ([`fsio::atomic_write`]).
    pub fn save(&mut self, dir: &Path) -> Result<()> {
        let text = self.to_text()?;
        fsio::atomic_write(&dir.join(STATE_FILE), text.as_bytes(), "state")
    }
}

/// The first 16 characters of a checksum as stored (which may be any text
/// in an edited file).
pub fn short(h: &str) -> String {
    h.chars().take(16).collect()
}

/// The content hash of a trial: SHA-256 over the bits of what the learner
/// learns from, the measured output `y(0..N)` and the feedforward
/// `u_ff(0..N-1)` it was applied with (so the same trial hashes alike
/// whatever the file's formatting, line ends, comments or optional columns).
pub fn trial_hash(y: &[f64], u_ff: &[f64]) -> String {
    let mut h = Sha256::new();
    for (name, values) in [("y", y), ("u_ff", u_ff)] {
        h.update(name.as_bytes());
        h.update([0u8]);
        for v in values {
            h.update(v.to_bits().to_le_bytes());
        }
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of a trial's measured output `y(0..N)`, bit for bit.
pub fn output_hash(y: &[f64]) -> String {
    trial_hash(y, &[])
}

/// The first line of a feedforward file: which trial it is for and the
/// checksum of the state it belongs to.
pub fn feedforward_tag(trial: usize, checksum: &str) -> String {
    format!(
        "# fbilc feedforward for trial {trial}; state {}",
        short(checksum)
    )
}

/// Reads the tag of a feedforward file: `(trial, state checksum prefix)`.
pub fn parse_feedforward_tag(text: &str) -> Option<(usize, String)> {
    let line = text.lines().next()?;
    let rest = line.strip_prefix("# fbilc feedforward for trial ")?;
    let (trial, state) = rest.split_once("; state ")?;
    Some((trial.trim().parse().ok()?, state.trim().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn small() -> State {
        let mut s = State {
            format_version: FORMAT_VERSION,
            fingerprint: fingerprint("x"),
            config: "x".into(),
            ts: 0.1,
            n: 2,
            y_d: vec![0.0, 1.0, 2.0],
            u_ff: vec![0.0, 0.0],
            u_prev: None,
            feedforward_file: None,
            last_u: None,
            last_e: None,
            history: vec![],
            guard: None,
            pending_extra: None,
            channels: None,
            mimo_guard: None,
            checksums: Checksums::default(),
        };
        s.seal();
        s
    }

    #[test]
    fn sha256_test_vector() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn an_edit_is_named() {
        let s = small();
        let text = serde_json::to_string(&s).unwrap();
        State::parse(&text, "s").unwrap();
        let edited = text.replace("\"ts\":0.1", "\"ts\":0.2");
        let e = State::parse(&edited, "s").unwrap_err().to_string();
        assert!(
            e.starts_with("s: the reference (ts, n, y_d) does not match its checksum"),
            "{e}"
        );
    }

    #[test]
    fn tags_round_trip() {
        let t = feedforward_tag(7, "0123456789abcdef0123");
        assert_eq!(t, "# fbilc feedforward for trial 7; state 0123456789abcdef");
        assert_eq!(
            parse_feedforward_tag(&format!("{t}\nt,u_ff\n")),
            Some((7, "0123456789abcdef".into()))
        );
    }

    proptest! {
        /// Arbitrary bytes never panic the state parser.
        #[test]
        fn state_parser_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let text = String::from_utf8_lossy(&bytes);
            let _ = State::parse(&text, "fuzz");
        }

        /// Any one-byte change of a valid state is refused (or leaves it
        /// equal), never a panic.
        #[test]
        fn mutated_state_is_refused(cut in 0usize..2000, byte in any::<u8>(), pos in 0usize..2000) {
            let s = small();
            let orig = serde_json::to_string(&s).unwrap().into_bytes();
            let mut text = orig.clone();
            if pos < text.len() { text[pos] = byte; }
            text.truncate(cut.min(text.len()));
            if let Ok(p) = State::parse(&String::from_utf8_lossy(&text), "fuzz") {
                prop_assert_eq!(p, s);
            }
        }
    }
}

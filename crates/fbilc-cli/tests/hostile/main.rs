//! Hostile inputs and file-system situations: each must give its exact exit
//! code and a first error line that names the problem, never a panic or a
//! hang (every case runs under a time bound), and must leave the state and
//! every watched file byte for byte as they were.

#[path = "../common/mod.rs"]
mod common;
mod rules;
mod v2;

use common::*;
use std::fs;
use std::os::unix::fs::symlink;
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

/// Runs `fbilc` with a time bound; a hang fails the test.
fn run_bounded(args: &[String], limit: Duration) -> Output {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut child = command(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("fbilc {args:?} did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Bytes of a path without following a final symlink (a link's target
/// text, a file's content, or a marker for other kinds).
fn fingerprint_path(p: &Path) -> Vec<u8> {
    match fs::symlink_metadata(p) {
        Err(_) => b"<absent>".to_vec(),
        Ok(m) if m.file_type().is_symlink() => {
            let mut v = b"<link>".to_vec();
            v.extend(fs::read_link(p).unwrap().to_string_lossy().as_bytes());
            v
        }
        Ok(m) if m.is_file() => fs::read(p).unwrap(),
        Ok(m) => format!("<{:?}>", m.file_type()).into_bytes(),
    }
}

struct Harness {
    work: tempfile::TempDir,
    state: PathBuf,
    good: PathBuf,
    good_text: String,
    checked: usize,
}

impl Harness {
    fn new() -> Self {
        let work = tempfile::tempdir().unwrap();
        let state = work.path().join("state");
        init_state(&state);
        let good = work.path().join("good.csv");
        let good_text = trial_text(&simulate(&vec![0.0; 1000]), true, true);
        fs::write(&good, &good_text).unwrap();
        Harness {
            work,
            state,
            good,
            good_text,
            checked: 0,
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.work.path().join(name)
    }

    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path(name);
        fs::write(&p, text).unwrap();
        p
    }

    /// A copy of the state folder to break.
    fn state_copy(&self, name: &str) -> PathBuf {
        let d = self.path(name);
        fs::create_dir_all(&d).unwrap();
        for f in ["state.json", "next_u_ff.csv", "reference.csv"] {
            fs::copy(self.state.join(f), d.join(f)).unwrap();
        }
        d
    }

    fn init_args(&self, config: &Path) -> Vec<String> {
        vec![
            "init".into(),
            "--config".into(),
            s(config).into(),
            "--state".into(),
            s(&self.state).into(),
            "--force".into(),
        ]
    }

    fn learn_args(&self, trial: &Path) -> Vec<String> {
        vec![
            "learn".into(),
            "--state".into(),
            s(&self.state).into(),
            "--trial".into(),
            s(trial).into(),
        ]
    }

    /// Runs one case: exit code 1, the first error line contains `needle`,
    /// no panic, state and `watched` unchanged.
    fn case(&mut self, name: &str, args: Vec<String>, needle: &str, watched: &[&Path]) {
        self.case_code(name, args, 1, needle, watched)
    }

    fn case_code(
        &mut self,
        name: &str,
        args: Vec<String>,
        code: i32,
        needle: &str,
        watched: &[&Path],
    ) {
        let before = snapshot(&self.state);
        let watched_before: Vec<Vec<u8>> = watched.iter().map(|p| fingerprint_path(p)).collect();
        let out = run_bounded(&args, Duration::from_secs(60));
        let err = stderr(&out);
        let first = err.lines().next().unwrap_or("");
        assert_eq!(out.status.code(), Some(code), "{name}: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(
            first.contains(needle),
            "{name}: expected `{needle}` in the first line: {first}"
        );
        assert!(snapshot(&self.state) == before, "{name}: state changed");
        for (p, b) in watched.iter().zip(&watched_before) {
            assert!(&fingerprint_path(p) == b, "{name}: {} changed", p.display());
        }
        self.checked += 1;
    }
}

fn with_cell(text: &str, line: usize, col: usize, value: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut cells: Vec<String> = lines[line].split(',').map(str::to_string).collect();
    cells[col] = value.into();
    lines[line] = cells.join(",");
    lines.join("\n") + "\n"
}

fn with_column(text: &str, col: usize, value: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for l in lines.iter_mut().skip(1) {
        let mut cells: Vec<String> = l.split(',').map(str::to_string).collect();
        cells[col] = value.into();
        *l = cells.join(",");
    }
    lines.join("\n") + "\n"
}

fn dev_full() -> fs::File {
    fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap()
}

/// Runs `fbilc` with stdout sent to `/dev/full`.
fn to_full_stdout(args: &[&str]) -> Output {
    command(args)
        .stdout(dev_full())
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

fn mkfifo(p: &Path) {
    let c = std::ffi::CString::new(p.to_str().unwrap()).unwrap();
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
}

/// A sparse file of `len` bytes (no disk used).
fn sparse(p: &Path, len: u64) {
    fs::File::create(p).unwrap().set_len(len).unwrap();
}

#[test]
fn hostile_trial_files() {
    let mut h = Harness::new();
    let g = h.good_text.clone();
    let bound = "is beyond the magnitude bound 1e150";
    let trials: Vec<(&str, String, &str)> = vec![
        ("one huge y", with_cell(&g, 500, 1, "1e160"), bound),
        ("every y huge", with_column(&g, 1, "1e153"), bound),
        ("huge u_ff", with_column(&g, 2, "1e200"), bound),
        ("huge negative y", with_cell(&g, 3, 1, "-1e151"), bound),
        ("huge t", with_cell(&g, 2, 0, "1e300"), bound),
        ("huge y_d", with_cell(&g, 2, 3, "1e180"), bound),
        (
            "overflowing literal",
            with_cell(&g, 9, 1, "1e400"),
            "inf is not finite",
        ),
        (
            "negative NaN",
            with_cell(&g, 9, 1, "-nan"),
            "NaN is not finite",
        ),
        ("empty cell", with_cell(&g, 4, 1, ""), "`` is not a number"),
        (
            "hex number",
            with_cell(&g, 4, 1, "0x10"),
            "`0x10` is not a number",
        ),
        ("NUL byte", with_cell(&g, 4, 1, "\0"), "is not a number"),
        (
            "semicolons",
            g.replace(',', ";"),
            "unknown column `t;y;u_ff;y_d`",
        ),
        ("only comments", "# a\n# b\n".into(), "the file is empty"),
        (
            "header and comments",
            "t,y\n# none\n".into(),
            "no data rows after the header",
        ),
        (
            "many rows",
            g.clone() + &"10.01,0,0,0\n".repeat(5000),
            "more than the 1001 data rows expected",
        ),
        ("time reversed", with_cell(&g, 2, 0, "-0.01"), "t = -0.01"),
        (
            "other reference by 1e-3",
            with_cell(&g, 700, 3, "0.001"),
            "differs from the state's reference",
        ),
        (
            "unterminated quote",
            g.replacen("\n0,", "\n\"0,", 1),
            "line 2",
        ),
    ];
    for (name, text, needle) in trials {
        let p = h.file("bad.csv", &text);
        let args = h.learn_args(&p);
        h.case(name, args, needle, &[]);
    }
    // Not UTF-8.
    let p = h.path("latin1.csv");
    let mut bytes = g.clone().into_bytes();
    bytes[40] = 0xe9;
    fs::write(&p, bytes).unwrap();
    let args = h.learn_args(&p);
    h.case("not UTF-8", args, "is not UTF-8 text", &[]);
    // Over the byte cap for N = 1000 (a comment of 2 MB).
    let p = h.file("big.csv", &format!("# {}\n{g}", "x".repeat(2 << 20)));
    let args = h.learn_args(&p);
    h.case("over the byte cap", args, "over the cap of", &[]);
    // Devices, FIFOs, directories as the trial: refused at once, never read.
    for (name, dev, needle) in [
        ("/dev/zero", "/dev/zero", "is a device, not a regular file"),
        (
            "/dev/urandom",
            "/dev/urandom",
            "is a device, not a regular file",
        ),
    ] {
        let args = h.learn_args(Path::new(dev));
        h.case(name, args, needle, &[]);
    }
    let fifo = h.path("trial.fifo");
    mkfifo(&fifo);
    let args = h.learn_args(&fifo);
    h.case(
        "FIFO trial",
        args,
        "is a FIFO, not a regular file",
        &[&fifo],
    );
    let dir = h.path("a-dir");
    fs::create_dir_all(&dir).unwrap();
    let args = h.learn_args(&dir);
    h.case(
        "directory trial",
        args,
        "is a directory, not a regular file",
        &[],
    );
    let link = h.path("zero-link.csv");
    symlink("/dev/zero", &link).unwrap();
    let args = h.learn_args(&link);
    h.case("symlink to /dev/zero", args, "is a device", &[]);
    assert_eq!(h.checked, 25);
}

#[test]
fn hostile_output_paths() {
    let mut h = Harness::new();
    let good = h.good.clone();
    let out_args = |h: &Harness, out: &Path| {
        let mut a = h.learn_args(&good);
        a.extend(["--out".into(), s(out).into()]);
        a
    };
    let victim = h.file("victim.txt", "precious\n");
    let link = h.path("out-link.csv");
    symlink(&victim, &link).unwrap();
    let a = out_args(&h, &link);
    h.case("--out symlink", a, "is a symbolic link", &[&link, &victim]);
    let a = out_args(&h, Path::new("/dev/full"));
    h.case(
        "--out /dev/full",
        a,
        "is a device",
        &[Path::new("/dev/full")],
    );
    let a = out_args(&h, Path::new("/dev/null"));
    h.case(
        "--out /dev/null",
        a,
        "is a device",
        &[Path::new("/dev/null")],
    );
    let st = h.state.clone();
    let a = out_args(&h, &st.join("state.json"));
    h.case("--out state.json", a, "is inside the state folder", &[]);
    let a = out_args(&h, &st.join("lock"));
    h.case("--out lock", a, "is inside the state folder", &[]);
    let a = out_args(&h, &st.join("reference.csv"));
    h.case("--out reference.csv", a, "is inside the state folder", &[]);
    let a = out_args(&h, &good);
    h.case(
        "--out is the trial",
        a,
        "is the trial file itself",
        &[&good],
    );
    let trial_link = h.path("trial-link.csv");
    symlink(&good, &trial_link).unwrap();
    let mut a = h.learn_args(&trial_link);
    a.extend(["--out".into(), s(&good).into()]);
    h.case(
        "--out is the trial behind a link",
        a,
        "is the trial file itself",
        &[&good],
    );
    let d = h.path("out-dir");
    fs::create_dir_all(&d).unwrap();
    let a = out_args(&h, &d);
    h.case("--out directory", a, "is a directory", &[&d]);
    let fifo = h.path("out.fifo");
    mkfifo(&fifo);
    let a = out_args(&h, &fifo);
    h.case("--out FIFO", a, "is a FIFO", &[&fifo]);
    let a = out_args(&h, &h.path("no/such/folder/out.csv"));
    h.case("--out in a missing folder", a, "does not exist", &[]);
    // The default feedforward path replaced by a symlink.
    let copy = h.state_copy("copy-link");
    fs::remove_file(copy.join("next_u_ff.csv")).unwrap();
    symlink(&victim, copy.join("next_u_ff.csv")).unwrap();
    let a = vec![
        "learn".into(),
        "--state".into(),
        s(&copy).into(),
        "--trial".into(),
        s(&good).into(),
    ];
    let before = snapshot(&copy);
    h.case(
        "STATE/next_u_ff.csv is a symlink",
        a,
        "is a symbolic link",
        &[&victim],
    );
    assert_eq!(snapshot(&copy), before);
    assert_eq!(h.checked, 12);
}

#[test]
fn hostile_states() {
    let mut h = Harness::new();
    let text = fs::read_to_string(h.state.join("state.json")).unwrap();
    let good = h.good.clone();
    let edits: Vec<(&str, String, &str)> = vec![
        ("ts edited", text.replacen("\"ts\":0.01", "\"ts\":0.02", 1), "the reference (ts, n, y_d) does not match its checksum"),
        ("n edited", text.replacen("\"n\":1000", "\"n\":999", 1), "the reference (ts, n, y_d) does not match its checksum"),
        ("y_d edited", text.replacen("\"y_d\":[0.0,", "\"y_d\":[0.5,", 1), "the reference (ts, n, y_d) does not match its checksum"),
        ("u_ff edited", text.replacen("\"u_ff\":[0.0,", "\"u_ff\":[1.0,", 1), "the feedforward (u_ff, u_prev, feedforward_file) does not match its checksum"),
        ("history edited", text.replacen("\"history\":[]", "\"history\":[{\"trial\":0,\"rmse\":1.0,\"uff_norm\":0.0,\"cost\":0.0,\"trial_hash\":\"x\"}]", 1), "the history does not match its checksum"),
        ("config edited", text.replacen("kp = 0.2", "kp = 0.3", 1), "the experiment does not match its checksum"),
        ("checksum edited", {
            let i = text.find("\"all\":\"").unwrap() + 7;
            let mut t = text.clone();
            t.replace_range(i..i + 1, if &text[i..i + 1] == "0" { "1" } else { "0" });
            t
        }, "the whole state does not match its checksum"),
        ("null in u_ff", text.replacen("\"u_ff\":[0.0,", "\"u_ff\":[null,", 1), "invalid state file"),
        ("format version 1", text.replacen("\"format_version\":2", "\"format_version\":1", 1), "state format version 1 is not supported"),
        ("truncated", text[..text.len() / 3].to_string(), "not valid JSON"),
        ("empty", String::new(), "the state file is empty"),
        ("not UTF-8", String::from_utf8_lossy(b"\xff\xfe").into_owned(), "not valid JSON"),
    ];
    for (name, t, needle) in edits {
        for cmd in ["learn", "status", "fit-pid"] {
            let copy = h.state_copy(&format!("copy-{}-{cmd}", name.replace(' ', "-")));
            fs::write(copy.join("state.json"), &t).unwrap();
            let before = snapshot(&copy);
            let mut args: Vec<String> = vec![cmd.into(), "--state".into(), s(&copy).into()];
            if cmd == "learn" {
                args.extend(["--trial".into(), s(&good).into()]);
            }
            h.case(&format!("{name} ({cmd})"), args, needle, &[]);
            assert_eq!(snapshot(&copy), before, "{name} ({cmd})");
        }
    }
    // The state file, folder and lock as things they should not be.
    let copy = h.state_copy("copy-fifo");
    fs::remove_file(copy.join("state.json")).unwrap();
    mkfifo(&copy.join("state.json"));
    let a = vec!["status".into(), "--state".into(), s(&copy).into()];
    h.case(
        "state.json is a FIFO",
        a,
        "is a FIFO, not a regular file",
        &[],
    );
    let copy = h.state_copy("copy-zero");
    fs::remove_file(copy.join("state.json")).unwrap();
    symlink("/dev/zero", copy.join("state.json")).unwrap();
    let a = vec!["status".into(), "--state".into(), s(&copy).into()];
    h.case("state.json links to /dev/zero", a, "is a device", &[]);
    let copy = h.state_copy("copy-huge");
    sparse(&copy.join("state.json"), 3 << 30);
    let a = vec!["status".into(), "--state".into(), s(&copy).into()];
    h.case("state.json of 3 GiB", a, "over the cap of", &[]);
    let not_dir = h.file("not-a-folder", "x");
    let a = vec!["status".into(), "--state".into(), s(&not_dir).into()];
    h.case(
        "state folder is a file",
        a,
        "is a regular file, not a folder",
        &[&not_dir],
    );
    let copy = h.state_copy("copy-lockdir");
    fs::create_dir(copy.join("lock")).unwrap();
    let mut a: Vec<String> = vec!["learn".into(), "--state".into(), s(&copy).into()];
    a.extend(["--trial".into(), s(&good).into()]);
    h.case("lock is a directory", a, "lock file", &[]);
    let copy = h.state_copy("copy-locklink");
    let victim = h.file("lock-victim", "keep\n");
    symlink(&victim, copy.join("lock")).unwrap();
    let mut a: Vec<String> = vec!["learn".into(), "--state".into(), s(&copy).into()];
    a.extend(["--trial".into(), s(&good).into()]);
    h.case("lock is a symlink", a, "is a symbolic link", &[&victim]);
    assert_eq!(h.checked, 12 * 3 + 6);
}

#[test]
fn hostile_experiment_files() {
    let mut h = Harness::new();
    let paper = fs::read_to_string(paper_config()).unwrap();
    let motor = "kind = \"builtin\"\nname = \"dc_motor_printed_5_3\"";
    let configs: Vec<(&str, String, &str)> = vec![
        ("u0 NaN", paper.replace("u0 = 0.0", "u0 = nan"), "learning.u0: initial feedforward u_0: entry 0 is NaN"),
        ("u0 inf", paper.replace("u0 = 0.0", "u0 = inf"), "learning.u0: initial feedforward u_0: entry 0 is inf"),
        ("u0 huge", paper.replace("u0 = 0.0", "u0 = 1e200"), "learning.u0: initial feedforward u_0: entry 0 is 1e200, beyond the magnitude bound"),
        ("budget 2^63-1", paper.replace("backend = \"dense\"", "backend = \"dense\"\nmemory_budget_mib = 9223372036854775807"), "learning.memory_budget_mib: must lie in [1,"),
        ("budget 2^44", paper.replace("backend = \"dense\"", "backend = \"dense\"\nmemory_budget_mib = 17592186044416"), "learning.memory_budget_mib: must lie in [1,"),
        ("budget 0", paper.replace("backend = \"dense\"", "backend = \"dense\"\nmemory_budget_mib = 0"), "learning.memory_budget_mib: must lie in [1,"),
        ("N = 10^9", paper.replace("[reference]\nduration = 10.0", "[reference]\nduration = 1.0e7"), "reference samples (duration / Ts) = 1000000000 is over the limit of 100000000"),
        ("trials 10^7", paper.replace("trials = 20", "trials = 10000000"), "learning: trials = 10000000 is over the limit of 1000000"),
        ("q = 1e308", paper.replace("q = 1.0", "q = 1e308"), "beyond the magnitude bound"),
        ("r = 1e308", paper.replace("r = 0.1", "r = 1e308"), "beyond the magnitude bound"),
        ("s = 1e-300", paper.replace("s = 0.01", "s = 1e-300"), "zero or of magnitude at least 1e-150"),
        ("q negative diagonal", paper.replace("q = 1.0", "q = [-1.0]"), "weights: Q: expected 1000 entries"),
        ("ZOH overflow", paper.replace(motor, "kind = \"continuous\"\na = [[1e15]]\nb = [1.0]\nc = [1.0]\nts = 1e6"), "exp(Ts A) would need"),
        ("model entry huge", paper.replace(motor, "kind = \"discrete\"\na = [[1e200]]\nb = [1.0]\nc = [1.0]\nts = 0.01"), "[model].a: entry 0 is 1e200, beyond the magnitude bound"),
        ("B of the wrong length", paper.replace(motor, "kind = \"discrete\"\na = [[0.5, 0.0], [0.0, 0.5]]\nb = [1.0, 0.0, 0.0]\nc = [1.0, 0.0]\nts = 0.01"), "[model].b: expected 2 entries, found 3"),
        ("A not square", paper.replace(motor, "kind = \"discrete\"\na = [[0.5, 0.0], [0.0]]\nb = [1.0, 0.0]\nc = [1.0, 0.0]\nts = 0.01"), "[model].a: must be square"),
        ("huge amplitude", paper.replacen("amplitude = 1.25", "amplitude = 1e200", 1), "reference y_d: entry 1 is"),
        ("extends missing", format!("extends = \"nope.toml\"\n{paper}"), "extends: cannot find `nope.toml`"),
        ("extends a number", format!("extends = 3\n{paper}"), "extends: expected a file name"),
        ("runs 0", format!("{paper}\n[noise]\nstd = 0.1\nseed = 1\nruns = 0\n"), "noise.runs: Monte Carlo needs at least one run"),
        ("runs 10^12", format!("{paper}\n[noise]\nstd = 0.1\nseed = 1\nruns = 1000000000000\n"), "noise: runs = 1000000000000 is over the limit of 100000"),
        ("unknown key", paper.replace("[pid]\n", "[pid]\ngain = 1\n"), "invalid experiment file: TOML parse error at line 15, column 1"),
        ("u_min >= u_max", format!("{paper}\n[actuator]\nu_min = 2.0\nu_max = 1.0\n"), "actuator.u_min: u_min = 2 is not below u_max = 1: the limits leave no input"),
        ("u_max NaN", format!("{paper}\n[actuator]\nu_min = -1.0\nu_max = nan\n"), "actuator.u_max: NaN is not a finite number"),
        ("rate_max 0", format!("{paper}\n[actuator]\nu_min = -1.0\nu_max = 1.0\nrate_max = 0.0\n"), "actuator.rate_max: 0 must be a positive finite number (per second)"),
        ("box out of reach from rest", format!("{paper}\n[actuator]\nu_min = 1.0\nu_max = 2.0\nrate_max = 10.0\n"), "actuator.rate_max: from rest (u = 0) one sample moves the input by at most rate_max * Ts = 0.1, which does not reach the box [1, 2]"),
        ("rate the reference cannot follow", format!("{}\n[actuator]\nu_min = -5.0\nu_max = 5.0\nrate_max = 0.05\n", paper.replace("trials = 20", "trials = 20\nconstraints = \"exact\"")), "actuator.rate_max: the reference's sample "),
        ("exact without limits", paper.replace("trials = 20", "trials = 20\nconstraints = \"exact\""), "learning.constraints: \"exact\" keeps the drive's limits: add an [actuator] section with u_min and u_max"),
        ("anti-windup without limits", paper.replace("kd = 0.05", "kd = 0.05\nanti_windup = \"clamping\""), "pid.anti_windup: \"clamping\" needs the drive's limits"),
        ("back-calculation without T_t", format!("{}\n[actuator]\nu_min = -1.0\nu_max = 1.0\n", paper.replace("kd = 0.05", "kd = 0.05\nanti_windup = \"back_calculation\"")), "pid.tracking_time: required with anti_windup = \"back_calculation\" (a common choice is sqrt(Ti Td) = sqrt(Kd / Ki) = 0.7071 s)"),
        ("T_t negative", format!("{}\n[actuator]\nu_min = -1.0\nu_max = 1.0\n", paper.replace("kd = 0.05", "kd = 0.05\nanti_windup = \"back_calculation\"\ntracking_time = -1.0")), "pid.tracking_time: -1 must be a positive finite number of seconds"),
        ("anti-windup unknown", paper.replace("kd = 0.05", "kd = 0.05\nanti_windup = \"magic\""), "invalid experiment file: TOML parse error at line 18, column 15"),
        ("saturation fraction 2", format!("{paper}\n[saturation_study]\nfraction = 2.0\n"), "saturation_study.fraction: must lie in (0, 1], got 2"),
    ];
    for (name, text, needle) in configs {
        let p = h.file("bad.toml", &text);
        let a = h.init_args(&p);
        h.case(&format!("{name} (init)"), a, needle, &[]);
    }
    // An extends cycle.
    let a_path = h.file("a.toml", "extends = \"b.toml\"\n");
    h.file("b.toml", "extends = \"a.toml\"\n");
    let a = vec!["analyze".into(), s(&a_path).into()];
    h.case("extends cycle", a, "extends itself", &[]);
    // Not files.
    let fifo = h.path("exp.fifo");
    mkfifo(&fifo);
    for (name, p, needle) in [
        ("config FIFO", fifo.clone(), "is a FIFO, not a regular file"),
        (
            "config /dev/zero",
            PathBuf::from("/dev/zero"),
            "is a device",
        ),
    ] {
        let a = vec!["analyze".into(), s(&p).into()];
        h.case(name, a, needle, &[]);
        let a = h.init_args(&p);
        h.case(&format!("{name} (init)"), a, needle, &[]);
    }
    let big = h.path("big.toml");
    sparse(&big, 64 << 20);
    let a = vec!["analyze".into(), s(&big).into()];
    h.case("config of 64 MiB", a, "over the cap of", &[]);
    // Command-line counts.
    let out = h.path("o");
    let a = vec![
        "run".into(),
        s(&paper_config()).into(),
        "--trials".into(),
        "10000000".into(),
        "--out".into(),
        s(&out).into(),
    ];
    h.case(
        "--trials 10^7",
        a,
        "trials = 10000000 is over the limit",
        &[],
    );
    let a = vec![
        "reproduce".into(),
        "--runs".into(),
        "1000000000000".into(),
        "--out".into(),
        s(&out).into(),
    ];
    h.case(
        "--runs 10^12",
        a,
        "runs = 1000000000000 is over the limit of 100000",
        &[],
    );
    let a = vec![
        "bench".into(),
        "--n".into(),
        "1000".into(),
        "--trials".into(),
        "1000000000".into(),
    ];
    h.case(
        "bench --trials 10^9",
        a,
        "--trials: trials = 1000000000 is over the limit",
        &[],
    );
    let a = vec!["bench".into(), "--n".into(), "1000000000".into()];
    h.case("bench --n 10^9", a, "is over the limit of 100000000", &[]);
    assert_eq!(h.checked, 22 + 11 + 1 + 4 + 1 + 4);
}

/// Output that cannot be written: a closed pipe is the reader's business
/// (exit 0), a full device is an error (exit 1), neither panics; a `learn`
/// whose state is saved exits 0 whatever happens to its summary.
#[test]
fn closed_and_full_outputs() {
    let h = Harness::new();
    let status: Vec<String> = vec!["status".into(), "--state".into(), s(&h.state).into()];
    for json in [false, true] {
        let mut a = status.clone();
        if json {
            a.push("--json".into());
        }
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        let mut child = command(&a)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take()); // the reader leaves at once (`| head -c0`)
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
        assert!(!stderr(&out).contains("panicked"), "{}", stderr(&out));
        let out = to_full_stdout(&a);
        assert_eq!(out.status.code(), Some(1));
        assert!(
            stderr(&out).starts_with("error: cannot write to standard output"),
            "{}",
            stderr(&out)
        );
    }
    let analyze = ["analyze", "configs/paper-nominal.toml", "--json"];
    let out = to_full_stdout(&analyze);
    assert_eq!(out.status.code(), Some(1));
    // Errors to a full stderr: still exit 1, no panic (nothing to read).
    let out = command(&["status", "--state", "no/such/state"])
        .stderr(dev_full())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    // learn to a full stdout: the state is saved and the exit code is 0, so
    // a retrying script does not apply the trial twice.
    let args: Vec<String> = h.learn_args(&h.good);
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = to_full_stdout(&a);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let again = fbilc(&a);
    assert_eq!(again.status.code(), Some(1));
    assert!(stderr(&again).contains("was already learned from as trial 0"));
    let st: serde_json::Value =
        serde_json::from_slice(&fbilc(&["status", "--state", s(&h.state), "--json"]).stdout)
            .unwrap();
    assert_eq!(st["trials"], 1);
}

/// What is accepted: a BOM, CRLF and comments; the same trial with `--again`;
/// a leftover temporary symlink in the state folder is not written through.
#[test]
fn accepted_variants_and_leftovers() {
    let h = Harness::new();
    let victim = h.file("victim.txt", "precious\n");
    symlink(&victim, h.state.join(".state.json.fbilc-tmp.1.2.3")).unwrap();
    symlink(&victim, h.state.join(".next_u_ff.csv.fbilc-tmp.4.5.6")).unwrap();
    let bom = h.file(
        "bom.csv",
        &format!(
            "\u{feff}# from the drive\r\n{}",
            h.good_text.replace('\n', "\r\n")
        ),
    );
    let out = fbilc(&["learn", "--state", s(&h.state), "--trial", s(&bom)]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(fs::read_to_string(&victim).unwrap(), "precious\n");
    // The same numbers in another formatting are the same trial.
    let out = fbilc(&["learn", "--state", s(&h.state), "--trial", s(&h.good)]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("was already learned from as trial 0"),
        "{}",
        stderr(&out)
    );
    // Without the optional y_d column it is still the same trial.
    let lean = h.file(
        "lean.csv",
        &trial_text(&simulate(&vec![0.0; 1000]), true, false),
    );
    let out = fbilc(&["learn", "--state", s(&h.state), "--trial", s(&lean)]);
    assert!(
        stderr(&out).contains("was already learned from as trial 0"),
        "{}",
        stderr(&out)
    );
    // A log without u_ff stands for the state's next feedforward, which
    // learning changes: the same measured output is still recognised.
    let no_uff = h.file(
        "no-uff.csv",
        &trial_text(&simulate(&vec![0.0; 1000]), false, false),
    );
    let out = fbilc(&["learn", "--state", s(&h.state), "--trial", s(&no_uff)]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("was already learned from as trial 0"),
        "{}",
        stderr(&out)
    );
    let out = fbilc(&[
        "learn",
        "--state",
        s(&h.state),
        "--trial",
        s(&h.good),
        "--again",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let st: serde_json::Value =
        serde_json::from_slice(&fbilc(&["status", "--state", s(&h.state), "--json"]).stdout)
            .unwrap();
    assert_eq!(st["trials"], 2);
    assert_eq!(st["feedforward"], "agrees");
    assert_eq!(fs::read_to_string(&victim).unwrap(), "precious\n");
}

/// Two states with one `--out` at once: the file is always whole and says
/// which state and trial it belongs to.
#[test]
fn concurrent_writers_to_one_output() {
    let h = Harness::new();
    let other = h.path("state2");
    let paper = fs::read_to_string(paper_config()).unwrap();
    let cfg = h.file("r02.toml", &paper.replace("r = 0.1", "r = 0.2"));
    let o = fbilc(&["init", "--config", s(&cfg), "--state", s(&other)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = h.path("shared.csv");
    for round in 0..5 {
        let t = h.good.clone();
        let spawn = |state: &Path| {
            let mut a = vec![
                "learn",
                "--state",
                s(state),
                "--trial",
                s(&t),
                "--out",
                s(&out),
            ];
            if round > 0 {
                a.push("--again");
            }
            command(&a).output().unwrap()
        };
        let (a, b) = std::thread::scope(|sc| {
            let ha = sc.spawn(|| spawn(&h.state));
            let hb = sc.spawn(|| spawn(&other));
            (ha.join().unwrap(), hb.join().unwrap())
        });
        assert!(a.status.success(), "{}", stderr(&a));
        assert!(b.status.success(), "{}", stderr(&b));
        let values = read_feedforward(&out);
        assert_eq!(values.len(), 1000, "whole file");
        let text = fs::read_to_string(&out).unwrap();
        let tag = text.lines().next().unwrap();
        assert_eq!(tag.split("; state ").count(), 2, "{tag}");
        assert!(tag.contains(&format!("trial {}", round + 1)), "{tag}");
        // Exactly one of the two states agrees with the file.
        let agree = [&h.state, &other]
            .iter()
            .filter(|d| {
                let st: serde_json::Value =
                    serde_json::from_slice(&fbilc(&["status", "--state", s(d), "--json"]).stdout)
                        .unwrap();
                st["feedforward"] == "agrees"
            })
            .count();
        assert_eq!(agree, 1, "round {round}");
    }
}

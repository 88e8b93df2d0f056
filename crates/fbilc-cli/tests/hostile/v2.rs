//! The second hardening round (issue 24): names that try to be paths, text
//! that tries to forge file content, lengths past the memory budget,
//! commands that fail after writing, keys that conflict, and messages that
//! must name the key, file or line that caused them. Every case asserts the
//! exit code, the first error line, that the state is unchanged and that no
//! file outside `--out` (nor `--out` itself) was touched.

use super::{fingerprint_path, mkfifo, Harness};
use crate::common::*;
use std::fs;
use std::os::unix::fs::symlink;
use std::path::{Path, PathBuf};

pub(super) use crate::common::SMALL_LOOP as BASE;

/// `BASE` with `from` replaced by `to` (which must occur).
fn with(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "{from}");
    BASE.replacen(from, to, 1)
}

fn task(name: &str) -> String {
    format!(
        "[[tasks]]\nname = {name}\nduration = 1.0\nsegments = [{{ start = 0.0, shape = {{ kind = \"constant\", value = 0.5 }} }}]\n"
    )
}

/// Every entry under `dir`, recursively, with its bytes.
fn tree(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            let t = e.file_type().unwrap();
            if t.is_dir() && !t.is_symlink() {
                stack.push(p.clone());
            }
            v.push((p.clone(), fingerprint_path(&p)));
        }
    }
    v.sort();
    v
}

impl Harness {
    /// `fbilc run CONFIG --out OUT` on `text` fails with exit 1 and `needle`
    /// in the first line, and the whole work folder (the state, `victim.csv`
    /// one level up from `--out`, the folder `OUT/fig6_`) is as it was: the
    /// output folder is not even created.
    pub(super) fn run_case(&mut self, name: &str, text: &str, needle: &str) {
        let cfg = self.file("case.toml", text);
        let out = self.path("runs/out");
        fs::create_dir_all(self.path("runs")).unwrap();
        let victim = self.file("runs/victim.csv", "precious\n");
        let before = tree(self.work.path());
        let args = vec!["run".into(), s(&cfg).into(), "--out".into(), s(&out).into()];
        self.case(name, args, needle, &[&victim]);
        assert!(tree(self.work.path()) == before, "{name}: a file changed");
        assert!(!out.exists(), "{name}: the output folder was created");
    }
}

#[test]
fn a_task_name_is_never_a_path() {
    let mut h = Harness::new();
    for (label, name, needle) in [
        (
            "climbs out",
            r#""/../../victim""#,
            "tasks[0].name: character 1 is U+002F",
        ),
        (
            "relative climb",
            r#""../victim""#,
            "tasks[0].name: character 3 is U+002F",
        ),
        ("empty", r#""""#, "tasks[0].name: is empty"),
        (
            "newline and comma",
            r#""a\nb,c""#,
            "tasks[0].name: character 2 is U+000A",
        ),
        (
            "hidden",
            r#"".hidden""#,
            "tasks[0].name: starts with `-` or `.`",
        ),
        (
            "an option",
            r#""-rf""#,
            "tasks[0].name: starts with `-` or `.`",
        ),
        (
            "too long",
            &format!("\"{}\"", "a".repeat(65)),
            "tasks[0].name: has 65 characters, over the limit of 64",
        ),
        (
            "bidi",
            "\"a\u{202E}b\"",
            "tasks[0].name: character 2 is U+202E",
        ),
    ] {
        h.run_case(label, &(BASE.to_string() + &task(name)), needle);
    }
    let two = BASE.to_string() + &task("\"same\"") + &task("\"same\"");
    h.run_case(
        "duplicate",
        &two,
        "tasks[1].name: two tasks are named `same`",
    );
    // Even where the old path would have resolved (a folder OUT/fig6_),
    // nothing is written: the name is refused before any work.
    fs::create_dir_all(h.path("runs/out/fig6_")).unwrap();
    let cfg = h.file(
        "climb.toml",
        &(BASE.to_string() + &task(r#""/../../victim""#)),
    );
    let victim = h.file("runs/victim.csv", "precious\n");
    let o = fbilc(&["run", s(&cfg), "--out", s(&h.path("runs/out"))]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(fs::read_to_string(&victim).unwrap(), "precious\n");
    assert_eq!(fs::read_dir(h.path("runs/out")).unwrap().count(), 1);
}

#[test]
fn an_output_that_cannot_be_written_fails_before_any_work() {
    let mut h = Harness::new();
    let text = BASE.to_string() + &task("\"known\"");
    let cfg = h.file("ok.toml", &text);
    for (label, make) in [
        ("a task's CSV is a folder", "fig6_known.csv"),
        ("the summary is a folder", "summary.json"),
    ] {
        let out = h.path(&format!("out-{}", label.len()));
        fs::create_dir_all(out.join(make)).unwrap();
        let before = tree(h.work.path());
        let args = vec!["run".into(), s(&cfg).into(), "--out".into(), s(&out).into()];
        h.case(
            label,
            args,
            "is a directory: fbilc writes only regular files",
            &[],
        );
        assert!(tree(h.work.path()) == before, "{label}: a file changed");
    }
    // --out itself a regular file.
    let f = h.file("out-file", "x");
    let args = vec!["run".into(), s(&cfg).into(), "--out".into(), s(&f).into()];
    h.case(
        "--out is a file",
        args,
        "is a regular file, not a folder",
        &[&f],
    );
}

#[test]
fn text_fields_cannot_forge_content() {
    let mut h = Harness::new();
    for (label, text, needle) in [
        (
            "newline in a unit",
            with(
                "[learning]",
                "[units]\ninput = \"N\\nt,u_ff\\n0,1000000\"\n[learning]",
            ),
            "units.input: character 2 is U+000A",
        ),
        (
            "ESC in a unit",
            with("[learning]", "[units]\noutput = \"\\u001b[2J\"\n[learning]"),
            "units.output: character 1 is U+001B",
        ),
        (
            "BEL in the name",
            with("name = \"h\"", "name = \"h\\u0007\""),
            "name: character 2 is U+0007",
        ),
        (
            "NUL in the description",
            with("name = \"h\"", "name = \"h\"\ndescription = \"a\\u0000b\""),
            "description: character 2 is U+0000",
        ),
        (
            "bidi override in a unit",
            with("[learning]", "[units]\ntime = \"\\u202es\"\n[learning]"),
            "units.time: character 1 is U+202E",
        ),
        (
            "zero-width space in the name",
            with("name = \"h\"", "name = \"h\\u200b\""),
            "name: character 2 is U+200B",
        ),
        (
            "a unit too long",
            with(
                "[learning]",
                &format!("[units]\ninput = \"{}\"\n[learning]", "N".repeat(33)),
            ),
            "units.input: 33 characters, over the limit of 32",
        ),
        (
            "a description too long",
            with(
                "name = \"h\"",
                &format!("name = \"h\"\ndescription = \"{}\"", "d".repeat(501)),
            ),
            "description: 501 characters, over the limit of 500",
        ),
    ] {
        h.run_case(label, &text, needle);
    }
}

/// Every sink on text the rule allows but each sink gives meaning to:
/// CSV comments stay one line each, SVG stays well-formed, HTML escapes it,
/// JSON round-trips it, and a path with an ESC reaches the terminal escaped.
#[test]
fn every_sink_escapes_what_it_must() {
    let h = Harness::new();
    let label = r#"<b>&"x"</b>, y; #"#;
    let text = with(
        "name = \"h\"",
        &format!("name = '{label}'\ndescription = '{label}'"),
    )
    .replace(
        "[learning]",
        &format!("[units]\noutput = '{label}'\ninput = '{label}'\ntime = 's'\n[learning]"),
    ) + &task("\"known\"");
    let cfg = h.file("sinks.toml", &text);
    let out = h.path("out\u{1b}[2Jx");
    let o = fbilc(&["run", s(&cfg), "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let so = stdout(&o);
    assert!(!so.contains('\u{1b}'), "a raw ESC reached the terminal");
    assert!(so.contains("out\\u{001B}[2Jx"), "{so}");
    // CSV: the comment lines, then the header, then numbers.
    let ff = fs::read_to_string(out.join("feedforward.csv")).unwrap();
    let mut lines = ff.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("# fbilc feedforward for trial 4;"));
    assert_eq!(
        lines.next().unwrap(),
        format!("# units: t in s; u_ff in {label}")
    );
    // NOILC's terminal region, one comment line (docs/outputs.md).
    let note = lines.next().unwrap();
    assert!(
        note.starts_with("# samples 263..299 (t = 2.63..2.99 s) "),
        "{note}"
    );
    assert_eq!(lines.next().unwrap(), "t,u_ff");
    assert_eq!(lines.clone().count(), 300);
    for l in lines {
        let (t, u) = l.split_once(',').unwrap();
        t.parse::<f64>().unwrap();
        u.parse::<f64>().unwrap();
    }
    // SVG: well-formed, the label escaped as entities.
    let mut svgs = 0;
    for e in fs::read_dir(&out).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "svg") {
            let svg = fs::read_to_string(&p).unwrap();
            assert!(!svg.contains("<b>"), "{}: raw markup", p.display());
            crate::common::svg::assert_well_formed(&svg, &p);
            svgs += 1;
        }
    }
    assert!(svgs >= 5, "{svgs} figures");
    // HTML: escaped; JSON: the label exactly.
    let html = fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("&lt;b&gt;&amp;&quot;x&quot;&lt;/b&gt;, y; #"));
    assert!(!html.contains(label));
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["experiment"], label);
    assert_eq!(json["description"], label);
}

#[test]
fn every_length_is_budgeted_before_it_is_allocated() {
    let mut h = Harness::new();
    let budget = |mib: u32| format!("[learning]\nmemory_budget_mib = {mib}");
    // A task of 10^8 samples: 10^6 s at Ts = 0.01.
    let long_task = with("[learning]", &budget(100))
        + &task("\"long\"").replace("duration = 1.0", "duration = 999999.99");
    h.run_case(
        "a task of 10^8 samples",
        &long_task,
        "learning.memory_budget_mib: the whole run (largest part: relearning on task `long`",
    );
    // A main reference of 10^7 samples within 1000 MiB.
    let long_ref = with("duration = 3.0", "duration = 100000.0")
        .replace("[learning]", &budget(1000))
        .replace("period = 3.0", "period = 100000.0");
    h.run_case(
        "a reference of 10^7 samples",
        &long_ref,
        "learning.memory_budget_mib: the learning run's records for N = 10000000 samples",
    );
    // 10^4 tasks.
    let many = BASE.to_string()
        + &(0..10_000)
            .map(|i| task(&format!("\"t{i}\"")))
            .collect::<String>();
    h.run_case(
        "10^4 tasks",
        &many,
        "tasks: tasks = 10000 is over the limit of 100",
    );
    // A reference file of 10^6 rows is refused from its size under 30 MiB.
    let rows: String = (0..=1_000_000)
        .map(|k| format!("{:.2},0.5\n", k as f64 * 0.01))
        .collect();
    h.file("big.csv", &format!("t,y_d\n{rows}"));
    let big = BASE
        .replace("duration = 3.0\nsegments = [{ start = 0.0, shape = { kind = \"parabola\", amplitude = 0.4, period = 3.0 } }]", "file = \"big.csv\"")
        .replace("[learning]", &budget(30));
    h.run_case("a reference file over the budget", &big, "reference.file:");
    // bench sizes too.
    let args = vec!["bench".into(), "--n".into(), "100000000".into()];
    h.case(
        "bench --n 10^8",
        args,
        "error: --n: 100000000 samples on the riccati backend need about",
        &[],
    );
}

#[test]
fn a_failed_init_writes_nothing() {
    let mut h = Harness::new();
    let cfg = h.file("ok.toml", BASE);
    for (label, break_it) in [
        ("state.json is a folder", 0),
        ("state.json is a symlink", 1),
    ] {
        let dir = h.state_copy(&format!("st{break_it}"));
        fs::remove_file(dir.join("state.json")).unwrap();
        match break_it {
            0 => fs::create_dir(dir.join("state.json")).unwrap(),
            _ => symlink(h.path("elsewhere.json"), dir.join("state.json")).unwrap(),
        }
        let watched: Vec<PathBuf> = ["next_u_ff.csv", "reference.csv", "state.json"]
            .iter()
            .map(|f| dir.join(f))
            .collect();
        let w: Vec<&Path> = watched.iter().map(PathBuf::as_path).collect();
        let args = vec![
            "init".into(),
            "--config".into(),
            s(&cfg).into(),
            "--state".into(),
            s(&dir).into(),
            "--force".into(),
        ];
        let needle = if break_it == 0 {
            "is a directory"
        } else {
            "is a symbolic link"
        };
        h.case(label, args, needle, &w);
        assert!(
            !h.path("elsewhere.json").exists(),
            "{label}: wrote through the link"
        );
    }
}

#[test]
fn conflicting_and_silent_keys_are_errors() {
    let mut h = Harness::new();
    h.file("r.csv", "t,y_d\n0,0\n0.01,1\n0.02,1\n");
    let seg = "duration = 3.0\nsegments = [{ start = 0.0, shape = { kind = \"parabola\", amplitude = 0.4, period = 3.0 } }]";
    let drive = |extra: &str| {
        with(
            "[learning]",
            &format!("[actuator]\nu_min = -5.0\nu_max = 5.0\n{extra}\n[learning]"),
        )
    };
    for (label, text, needle) in [
        (
            "file and values",
            with(seg, "file = \"r.csv\"\nvalues = [0.0, 1.0]"),
            "reference: has both `file` and `values`",
        ),
        (
            "rate_max 1e-300 without constraints",
            drive("rate_max = 1e-300"),
            "actuator.rate_max: 1e-300 per second moves the input by",
        ),
        (
            "tolerance 1e300",
            drive("tolerance = 1e300"),
            "actuator.tolerance: must lie in [0, 0.1 (u_max - u_min)] = [0, 1], got 1e300",
        ),
        (
            "tracking_time 1e-300",
            drive("").replace(
                "kd = 0.1",
                "kd = 0.1\nanti_windup = \"back_calculation\"\ntracking_time = 1e-300",
            ),
            "pid.tracking_time: 1e-300 s is below one sample (Ts = 0.01 s)",
        ),
        (
            "parabola period 0",
            with("period = 3.0", "period = 0.0"),
            "[reference]: invalid reference shape: parabola needs a period > 0",
        ),
    ] {
        h.run_case(label, &text, needle);
    }
}

#[test]
fn messages_name_the_key_file_or_line() {
    let mut h = Harness::new();
    h.file("r2.csv", "t,y_d\n0,0\n0.02,1\n0.04,1\n");
    let seg = "duration = 3.0\nsegments = [{ start = 0.0, shape = { kind = \"parabola\", amplitude = 0.4, period = 3.0 } }]";
    let ss = |d: &str, ts: &str| {
        with(
            "kind = \"transfer_function\"\nnum = [1.0]\nden = [1.0, 2.0, 1.0]\nts = 0.01",
            &format!(
                "kind = \"continuous\"\na = [[1.0]]\nb = [1.0]\nc = [1.0]\nd = {d}\nts = {ts}"
            ),
        )
    };
    for (label, text, needle) in [
        (
            "num = []",
            with("num = [1.0]", "num = []"),
            "[model].num: the numerator is zero",
        ),
        (
            "num = [0, 0]",
            with("num = [1.0]", "num = [0.0, 0.0]"),
            "[model].num: the numerator is zero",
        ),
        (
            "tiny leading den",
            with("den = [1.0, 2.0, 1.0]", "den = [1e-300, 1.0, 1.0]"),
            "[model].den: the leading coefficient 1e-300 is tiny",
        ),
        (
            "D = 1",
            ss("1.0", "0.01"),
            "[model].d: the plant has direct feedthrough D = 1",
        ),
        (
            "ZOH overflow",
            ss("0.0", "1e6")
                .replace("duration = 3.0", "duration = 3e6")
                .replace("period = 3.0", "period = 3e6"),
            "[model].ts: exp(Ts A) overflows",
        ),
        (
            "reference spacing",
            with(seg, "file = \"r2.csv\""),
            "the values of reference were read from",
        ),
    ] {
        h.run_case(label, &text, needle);
    }
    // extends at a folder, a FIFO, a device and a symlink loop: each says what it is.
    fs::create_dir_all(h.path("dir.toml")).unwrap();
    mkfifo(&h.path("fifo.toml"));
    symlink(h.path("loop-b.toml"), h.path("loop-a.toml")).unwrap();
    symlink(h.path("loop-a.toml"), h.path("loop-b.toml")).unwrap();
    for (target, needle) in [
        ("dir.toml", "is a directory, not a regular file"),
        ("fifo.toml", "is a FIFO, not a regular file"),
        ("/dev/null", "is a device, not a regular file"),
        ("loop-a.toml", "Too many levels of symbolic links"),
    ] {
        h.run_case(target, &format!("extends = \"{target}\"\n"), needle);
    }
}

#[test]
fn the_rig_names_the_trial_file_line_and_the_state_format() {
    let mut h = Harness::new();
    // y = 1e150 at one sample: beyond the divergence bound, named by line.
    let g = h.good_text.clone();
    let mut lines: Vec<String> = g.lines().map(str::to_string).collect();
    let mut cells: Vec<String> = lines[6].split(',').map(str::to_string).collect();
    cells[1] = "1e150".into();
    lines[6] = cells.join(",");
    let wild = h.file("wild.csv", &(lines.join("\n") + "\n"));
    let args = h.learn_args(&wild);
    h.case(
        "y = 1e150",
        args,
        "line 7, column `y`: 1e150 is beyond the divergence bound",
        &[],
    );
    for (label, v, needle) in [
        (
            "format_version 2.0",
            "2.0",
            "format_version is 2.0, not a whole number",
        ),
        (
            "format_version \"2\"",
            "\"2\"",
            "format_version is \"2\", not a whole number",
        ),
    ] {
        let dir = h.state_copy(&format!("fv{}", v.len()));
        let text = fs::read_to_string(dir.join("state.json")).unwrap();
        let edited = text.replacen(
            "\"format_version\":2",
            &format!("\"format_version\":{v}"),
            1,
        );
        assert_ne!(text, edited);
        fs::write(dir.join("state.json"), edited).unwrap();
        let args = vec!["status".into(), "--state".into(), s(&dir).into()];
        h.case(label, args, needle, &[&dir.join("state.json")]);
    }
}

/// Runs `fbilc` to its end and returns its stdout and its peak resident
/// memory in bytes (the kernel's `ru_maxrss` of the reaped child).
#[allow(clippy::zombie_processes)] // reaped by wait4, which also gives its rusage
fn run_measured(args: &[&str]) -> (String, u64) {
    use std::io::Read;
    let mut child = command(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut out = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: a zeroed rusage is a valid value for wait4 to fill.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: pid is our child, not yet reaped; both pointers are valid.
    let reaped = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(reaped, pid);
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "{args:?}: {out}"
    );
    (out, usage.ru_maxrss as u64 * 1024)
}

/// The estimate `fbilc run` prints (and checks against the budget) is an
/// upper bound of the measured peak memory, within a factor 2, at three
/// trial lengths of the long-trial config (N = 10^5, 2 10^5, 4 10^5).
#[test]
fn the_memory_estimate_bounds_the_peak() {
    let dir = tempfile::tempdir().unwrap();
    let base = fs::read_to_string(repo_root().join("configs/long-trial.toml")).unwrap();
    for seconds in [1000, 2000, 4000] {
        let cfg = dir.path().join(format!("n{seconds}.toml"));
        let text = base
            .replace("duration = 10000.0", &format!("duration = {seconds}.0"))
            .replace("trials = 20", "trials = 5");
        assert_ne!(text, base);
        fs::write(&cfg, text).unwrap();
        let out = dir.path().join(format!("out{seconds}"));
        let (stdout, peak) = run_measured(&["run", s(&cfg), "--out", s(&out)]);
        let mib: u64 = stdout
            .split("memory: at most about ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no estimate in {stdout}"));
        let estimate = mib << 20;
        let ratio = estimate as f64 / peak as f64;
        println!(
            "N = {}: estimate {mib} MiB, peak {} MiB, ratio {ratio:.2}",
            seconds * 100,
            peak >> 20
        );
        assert!(
            estimate >= peak,
            "N = {}: estimate {estimate} < peak {peak}",
            seconds * 100
        );
        assert!(
            ratio <= 2.0,
            "N = {}: estimate {estimate} over twice the peak {peak}",
            seconds * 100
        );
    }
}

//! The layout rules of docs/architecture.md, checked on the sources of every
//! crate of the workspace:
//!
//! - the library's top-level modules are stages that depend only on the
//!   stages before them (so there is no import cycle between them);
//! - no source file is longer than 800 lines and no function longer than
//!   120 (tests live in their own files and are exempt);
//! - no string of the library names an experiment file's section (`[fit]`,
//!   `learning.constraints`): the library speaks of its own fields, the
//!   faces add their keys.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// The library's stages in dependency order: a module may use only the
/// modules before it (and itself).
const STAGES: [&str; 9] = [
    "error",
    "linalg",
    "plant",
    "ilc",
    "fit",
    "baselines",
    "experiment",
    "robust",
    "prelude",
];

const MAX_FILE_LINES: usize = 800;
const MAX_FN_LINES: usize = 120;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The source files of every crate (`crates/*/src`), never their tests.
fn sources() -> Vec<PathBuf> {
    let mut out = Vec::new();
    let crates = workspace().join("crates");
    let mut dirs: Vec<_> = fs::read_dir(&crates).unwrap().flatten().collect();
    dirs.sort_by_key(|d| d.path());
    for c in dirs {
        rust_files(&c.path().join("src"), &mut out);
    }
    out
}

/// True for a file of tests (`tests.rs`, or a file under a `tests` folder).
/// A file of tests only: `tests.rs`, `*_tests.rs` (a module's tests moved
/// beside it, included under `#[cfg(test)]`), or under a `tests` folder.
fn is_test_file(p: &Path) -> bool {
    p.file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| n == "tests.rs" || n.ends_with("_tests.rs"))
        || p.components().any(|c| c.as_os_str() == "tests")
}

/// The lines of `text` outside `#[cfg(test)]` items, with string and char
/// literals blanked and comments removed (so braces and paths inside them
/// are not counted).
fn code_lines(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_block_comment = false;
    let mut in_string = false;
    let mut skip_depth: Option<i64> = None;
    let mut depth = 0i64;
    let mut pending_cfg_test = false;
    for line in text.lines() {
        let mut clean = String::new();
        let b: Vec<char> = line.chars().collect();
        let mut i = 0;
        while i < b.len() {
            let c = b[i];
            if in_block_comment {
                if c == '*' && b.get(i + 1) == Some(&'/') {
                    in_block_comment = false;
                    i += 1;
                }
            } else if in_string {
                if c == '\\' {
                    i += 1;
                } else if c == '"' {
                    in_string = false;
                    clean.push('"');
                }
            } else if c == '/' && b.get(i + 1) == Some(&'/') {
                break;
            } else if c == '/' && b.get(i + 1) == Some(&'*') {
                in_block_comment = true;
                i += 1;
            } else if c == '"' {
                in_string = true;
                clean.push('"');
            } else if c == '\'' && b.get(i + 2) == Some(&'\'') {
                clean.push_str("' '");
                i += 2;
            } else if c == '\'' && b.get(i + 1) == Some(&'\\') {
                // An escaped char literal such as '\n' or '\''.
                let end = (i + 2..b.len()).find(|&k| b[k] == '\'' && k > i + 2);
                clean.push_str("' '");
                i = end.unwrap_or(i + 1);
            } else {
                clean.push(c);
            }
            i += 1;
        }
        if clean.trim_start().starts_with("#[cfg(test)]") {
            pending_cfg_test = true;
            out.push(String::new());
            continue;
        }
        let opens = clean.matches('{').count() as i64;
        let closes = clean.matches('}').count() as i64;
        if pending_cfg_test
            && skip_depth.is_none()
            && (opens > 0 || clean.trim_end().ends_with(';'))
        {
            pending_cfg_test = false;
            if opens > closes {
                skip_depth = Some(depth);
            }
            depth += opens - closes;
            out.push(String::new());
            continue;
        }
        depth += opens - closes;
        match skip_depth {
            Some(d) if depth > d => out.push(String::new()),
            Some(_) => {
                skip_depth = None;
                out.push(String::new());
            }
            None => out.push(clean),
        }
    }
    out
}

/// `(name, first line, lines)` of every function in `lines`.
fn functions(lines: &[String]) -> Vec<(String, usize, usize)> {
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let t = t.strip_prefix("pub(crate) ").unwrap_or(t);
        let t = t.strip_prefix("pub(super) ").unwrap_or(t);
        let t = t.strip_prefix("pub ").unwrap_or(t);
        let t = t.strip_prefix("const ").unwrap_or(t);
        let Some(rest) = t.strip_prefix("fn ") else {
            continue;
        };
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let mut depth = 0i64;
        let mut started = false;
        for (j, m) in lines.iter().enumerate().skip(i) {
            if !started && m.trim_end().ends_with(';') && !m.contains('{') {
                break;
            }
            for c in m.chars() {
                match c {
                    '{' => {
                        depth += 1;
                        started = true;
                    }
                    '}' => depth -= 1,
                    _ => {}
                }
            }
            if started && depth == 0 {
                out.push((name.clone(), i + 1, j - i + 1));
                break;
            }
        }
    }
    out
}

#[test]
fn no_file_over_800_lines_and_no_function_over_120() {
    let mut problems = Vec::new();
    for p in sources().iter().filter(|p| !is_test_file(p)) {
        let text = fs::read_to_string(p).unwrap();
        let n = text.lines().count();
        if n > MAX_FILE_LINES {
            problems.push(format!("{}: {n} lines", p.display()));
        }
        for (name, at, len) in functions(&code_lines(&text)) {
            if len > MAX_FN_LINES {
                problems.push(format!("{}:{at}: fn {name} has {len} lines", p.display()));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The top-level module a library file belongs to (`plant` for
/// `src/plant/model.rs`, `error` for `src/error.rs`).
fn stage_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel
        .components()
        .next()?
        .as_os_str()
        .to_string_lossy()
        .into_owned();
    Some(first.trim_end_matches(".rs").to_string())
}

#[test]
fn library_stages_depend_only_on_earlier_stages() {
    let src = workspace().join("crates/fbilc/src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut uses: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    for f in files.iter().filter(|p| !is_test_file(p)) {
        let Some(stage) = stage_of(&src, f) else {
            continue;
        };
        if stage == "lib" {
            continue;
        }
        let text = fs::read_to_string(f).unwrap();
        for (k, l) in code_lines(&text).iter().enumerate() {
            for (pos, _) in l.match_indices("crate::") {
                let target: String = l[pos + 7..]
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                // `crate::Error`, `crate::Result` and `crate::Warning` are the root's
                // re-exports of `error` and `experiment`.
                let target = match target.as_str() {
                    "Error" | "Result" => "error".to_string(),
                    "Warning" => "experiment".to_string(),
                    "c64" | "faer" => continue,
                    _ => target,
                };
                if target != stage {
                    uses.entry(stage.clone()).or_default().insert(
                        target,
                        format!("{}:{}", f.strip_prefix(&src).unwrap().display(), k + 1),
                    );
                }
            }
        }
    }
    let rank = |s: &str| STAGES.iter().position(|x| *x == s);
    let mut problems = Vec::new();
    for (from, targets) in &uses {
        let Some(rf) = rank(from) else {
            problems.push(format!("module `{from}` is not a declared stage"));
            continue;
        };
        for (to, at) in targets {
            match rank(to) {
                Some(rt) if rt < rf => {}
                Some(_) => problems.push(format!("`{from}` uses the later stage `{to}` ({at})")),
                None => problems.push(format!("`{from}` uses `{to}`, not a declared stage ({at})")),
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    // The graph is acyclic because every edge goes down the order; it
    // should also be non-trivial (the check reads the files it means to).
    assert!(uses["experiment"].contains_key("ilc"), "{uses:?}");
}

/// The experiment file's sections, which only the faces may name.
const SECTIONS: [&str; 15] = [
    "model",
    "actual_model",
    "pid",
    "actuator",
    "reference",
    "weights",
    "learning",
    "fit",
    "feedforward",
    "comparison",
    "noise",
    "step_disturbance",
    "uncertainty",
    "saturation_study",
    "units",
];

#[test]
fn library_strings_name_no_experiment_file_section() {
    let src = workspace().join("crates/fbilc/src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut problems = Vec::new();
    for f in files.iter().filter(|p| !is_test_file(p)) {
        let text = fs::read_to_string(f).unwrap();
        let mut in_test = false;
        for (k, l) in text.lines().enumerate() {
            if l.trim_start().starts_with("#[cfg(test)]") {
                in_test = true;
            }
            if in_test || l.trim_start().starts_with("//") {
                continue;
            }
            // Only string literals matter: what a user reads.
            for (i, part) in l.split('"').enumerate() {
                if i % 2 == 0 {
                    continue;
                }
                for s in SECTIONS {
                    if part.contains(&format!("[{s}]"))
                        || part.contains(&format!("[[{s}]]"))
                        || part.contains("learning.")
                        || part.contains("_study.")
                    {
                        problems.push(format!(
                            "{}:{}: \"{part}\"",
                            f.strip_prefix(&src).unwrap().display(),
                            k + 1
                        ));
                        break;
                    }
                }
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The checker itself: a function's length, a test module skipped, strings
/// and comments ignored.
#[test]
fn the_checker_counts_what_it_should() {
    let text = "fn a() {\n    let s = \"}\"; // }\n    1\n}\n#[cfg(test)]\nmod tests {\n    fn long() {\n    }\n}\nfn b() -> u8 { 2 }\n";
    let lines = code_lines(text);
    let f = functions(&lines);
    assert_eq!(
        f,
        vec![("a".to_string(), 1, 4), ("b".to_string(), 10, 1)],
        "{lines:?}"
    );
}

/// The article's numbered items cited in `text`: equations `(3.17)` as
/// `eq-3-17`, and `Theorem 4.1`, `Assumption 4.1`, `Remark 4.2`,
/// `Algorithm 2` as `theorem-4-1`, ..., `alg-2`: the anchors docs/theory.md
/// must define.
fn citations(text: &str) -> Vec<String> {
    let b = text.as_bytes();
    let digits = |from: usize| b[from..].iter().take_while(|c| c.is_ascii_digit()).count();
    let mut out = Vec::new();
    // Equations: "(" section 2-5 "." number ")" (section 1 has none, and
    // "(2.0)" is a number, not a citation).
    for i in 0..b.len() {
        if b[i] != b'(' || i + 4 >= b.len() || !(b'2'..=b'5').contains(&b[i + 1]) {
            continue;
        }
        if b[i + 2] != b'.' || !(b'1'..=b'9').contains(&b[i + 3]) {
            continue;
        }
        let n = digits(i + 3);
        if n <= 2 && b.get(i + 3 + n) == Some(&b')') {
            out.push(format!(
                "eq-{}-{}",
                b[i + 1] as char,
                &text[i + 3..i + 3 + n]
            ));
        }
    }
    for (word, anchor) in [
        ("Theorem ", "theorem"),
        ("Assumption ", "assumption"),
        ("Remark ", "remark"),
        ("Algorithm ", "alg"),
    ] {
        for (at, _) in text.match_indices(word) {
            let from = at + word.len();
            let n = digits(from);
            if n == 0 {
                continue;
            }
            let major = &text[from..from + n];
            let m = if b.get(from + n) == Some(&b'.') {
                digits(from + n + 1)
            } else {
                0
            };
            out.push(if m > 0 {
                format!("{anchor}-{major}-{}", &text[from + n + 1..from + n + 1 + m])
            } else {
                format!("{anchor}-{major}")
            });
        }
    }
    out
}

/// Every file a user reads: the docs, the README, every crate's sources
/// (docstrings and messages) and the Python package.
fn cited_files() -> Vec<PathBuf> {
    let root = workspace();
    let mut out = sources();
    for dir in [root.join("docs"), root.join("crates/fbilc-py/python/fbilc")] {
        let mut entries: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .collect();
        entries.sort();
        out.extend(entries.into_iter().filter(|p| {
            p.extension()
                .is_some_and(|e| e == "md" || e == "py" || e == "pyi")
                && p.file_name().is_some_and(|n| n != "theory.md")
        }));
    }
    out.push(root.join("README.md"));
    out
}

#[test]
fn every_cited_equation_and_theorem_is_stated_in_docs_theory_md() {
    let theory = fs::read_to_string(workspace().join("docs/theory.md")).unwrap();
    let mut missing = BTreeMap::<String, Vec<String>>::new();
    let mut cited = 0;
    for p in cited_files() {
        let text = fs::read_to_string(&p).unwrap();
        for c in citations(&text) {
            cited += 1;
            if !theory.contains(&format!("id=\"{c}\"")) {
                let file = p
                    .strip_prefix(workspace())
                    .unwrap_or(&p)
                    .display()
                    .to_string();
                missing.entry(c).or_default().push(file);
            }
        }
    }
    assert!(
        cited > 100,
        "only {cited} citations found: is the scanner broken?"
    );
    assert!(
        missing.is_empty(),
        "cited but not stated in docs/theory.md (add an anchor there): {missing:?}"
    );
}

#[test]
fn the_citation_scanner_finds_what_it_should() {
    let text = "the fit (3.17), (3.10)-(3.16), beta (4.6)/(4.27); not Some(2.0) or (1.5) \
                or (2.123); Theorem 4.1, Remark 4.2, Algorithm 2 and Theorem X";
    assert_eq!(
        citations(text),
        [
            "eq-3-17",
            "eq-3-10",
            "eq-3-16",
            "eq-4-6",
            "eq-4-27",
            "theorem-4-1",
            "remark-4-2",
            "alg-2"
        ]
    );
}

/// The prose of a Markdown file: every line outside fenced code blocks,
/// with inline code spans blanked (a citation in code is not prose).
fn markdown_prose(text: &str) -> Vec<String> {
    let mut fenced = false;
    let mut out = Vec::new();
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        let prose: String = line
            .split('`')
            .enumerate()
            .map(|(i, part)| {
                if i % 2 == 0 {
                    part.to_string()
                } else {
                    " ".repeat(part.len() + 2)
                }
            })
            .collect();
        out.push(prose);
    }
    out
}

/// Citations of a line that are not written as a link to their anchor in
/// theory.md (`[(3.17)](theory.md#eq-3-17)`, `[Theorem 4.1](theory.md#theorem-4-1)`).
fn unlinked(line: &str) -> Vec<String> {
    let mut bad = Vec::new();
    for c in citations(line) {
        let linked = line.contains(&format!("theory.md#{c})"));
        if !linked {
            bad.push(c);
        }
    }
    bad
}

#[test]
fn every_citation_in_the_docs_links_to_its_statement() {
    let root = workspace();
    let mut files = vec![root.join("README.md")];
    let mut docs: Vec<PathBuf> = fs::read_dir(root.join("docs"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "md") && !p.ends_with("theory.md"))
        .collect();
    docs.sort();
    files.extend(docs);
    let mut bad = Vec::new();
    let mut linked = 0;
    for p in &files {
        let text = fs::read_to_string(p).unwrap();
        for (i, line) in markdown_prose(&text).iter().enumerate() {
            let u = unlinked(line);
            linked += citations(line).len() - u.len();
            for c in u {
                bad.push(format!("{}:{}: {c}", p.display(), i + 1));
            }
        }
    }
    assert!(
        linked > 50,
        "only {linked} linked citations: is the check broken?"
    );
    assert!(
        bad.is_empty(),
        "citations that are not links to docs/theory.md (run tools/link_citations.py): {bad:#?}"
    );
    // The check itself: a bare citation is caught, a linked one and one in
    // code are not.
    assert_eq!(unlinked("the fit (3.17) here"), ["eq-3-17"]);
    assert!(unlinked("the fit [(3.17)](theory.md#eq-3-17)").is_empty());
    assert!(markdown_prose("a `(3.17)` b")
        .iter()
        .all(|l| unlinked(l).is_empty()));
}

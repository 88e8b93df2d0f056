//! Logged-trial CSV files: a header row, then one row per sample, every cell
//! a finite number within fbilc's magnitude bound (`|x| <= 1e150`). Read
//! with the `csv` crate: a UTF-8 byte-order mark, CRLF line ends, quoted
//! cells, blank lines and `#` comment lines are accepted. Errors name the
//! file, the line and the column.

use anyhow::{bail, Result};
use fbilc::error::MAX_MAGNITUDE;
use std::collections::BTreeMap;

/// Columns by name, each with one value per data row.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub columns: BTreeMap<String, Vec<f64>>,
    pub rows: usize,
    /// The file line of each data row (comments and blank lines skipped).
    pub lines: Vec<u64>,
}

impl Table {
    pub fn get(&self, name: &str) -> Option<&[f64]> {
        self.columns.get(name).map(Vec::as_slice)
    }

    /// A required column (the parser guarantees it is there).
    pub fn column(&self, name: &str) -> Result<&[f64]> {
        match self.get(name) {
            Some(c) => Ok(c),
            None => bail!("missing column `{name}`"),
        }
    }
}

/// The most bytes a trial file of `rows` data rows may have: 512 per row
/// plus 64 KiB for the header and comments.
pub fn byte_cap(rows: usize) -> u64 {
    (rows as u64 + 16)
        .saturating_mul(512)
        .saturating_add(64 << 10)
}

/// Parses `text` with exactly the `required` columns and any of `optional`,
/// and at most `max_rows` data rows (reading stops there).
pub fn parse(
    text: &str,
    origin: &str,
    required: &[&str],
    optional: &[&str],
    max_rows: Option<usize>,
) -> Result<Table> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let expected = || {
        let mut s = required.join(", ");
        if !optional.is_empty() {
            s.push_str(&format!(" and optionally {}", optional.join(", ")));
        }
        s
    };
    if text.lines().all(|l| {
        let l = l.trim();
        l.is_empty() || l.starts_with('#')
    }) {
        bail!(
            "{origin}: the file is empty; expected a header row ({}) and one row per sample",
            required.join(",")
        );
    }
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(text.as_bytes());
    let header = match reader.headers() {
        Ok(h) => h.clone(),
        Err(e) => bail!("{origin}: cannot read the header row: {e}"),
    };
    let header_line = header.position().map_or(1, |p| p.line());
    let names: Vec<String> = header.iter().map(str::to_string).collect();
    for (i, n) in names.iter().enumerate() {
        if !required.contains(&n.as_str()) && !optional.contains(&n.as_str()) {
            bail!(
                "{origin}: line {header_line}: unknown column `{n}`; expected {}",
                expected()
            );
        }
        if names[..i].contains(n) {
            bail!("{origin}: line {header_line}: column `{n}` appears twice");
        }
    }
    for r in required {
        if !names.iter().any(|n| n == r) {
            bail!(
                "{origin}: line {header_line}: missing column `{r}`; expected {}",
                expected()
            );
        }
    }
    let mut columns: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let mut rows = 0;
    let mut lines = Vec::new();
    let mut record = csv::StringRecord::new();
    loop {
        match reader.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => bail!("{origin}: {e}"),
        }
        let lineno = record.position().map_or(0, |p| p.line());
        if record.iter().all(str::is_empty) {
            continue;
        }
        if let Some(max) = max_rows {
            if rows == max {
                bail!("{origin}: line {lineno}: more than the {max} data rows expected (one per sample t = 0..N)");
            }
        }
        if record.len() != names.len() {
            bail!(
                "{origin}: line {lineno}: {} cells, expected {} ({})",
                record.len(),
                names.len(),
                names.join(",")
            );
        }
        for ((name, cell), col) in names.iter().zip(record.iter()).zip(&mut columns) {
            let v: f64 = match cell.parse() {
                Ok(v) => v,
                Err(_) => {
                    bail!("{origin}: line {lineno}, column `{name}`: `{cell}` is not a number")
                }
            };
            if !v.is_finite() {
                bail!("{origin}: line {lineno}, column `{name}`: {v} is not finite");
            }
            if v.abs() > MAX_MAGNITUDE {
                bail!(
                    "{origin}: line {lineno}, column `{name}`: {v:e} is beyond the magnitude bound {MAX_MAGNITUDE:e} (its square would overflow); check the units"
                );
            }
            col.push(v);
        }
        lines.push(lineno);
        rows += 1;
    }
    if rows == 0 {
        bail!("{origin}: no data rows after the header");
    }
    Ok(Table {
        columns: names.into_iter().zip(columns).collect(),
        rows,
        lines,
    })
}

impl Table {
    /// Checks that column `t` is `0, Ts, 2 Ts, ...` (to 1e-6 Ts).
    pub fn check_time(&self, ts: f64, origin: &str) -> Result<()> {
        let t = self.column("t")?;
        for (k, &tk) in t.iter().enumerate() {
            let want = k as f64 * ts;
            if (tk - want).abs() > 1e-6 * ts + 1e-12 * want.abs() {
                bail!(
                    "{origin}: line {}: t = {tk}, but sample {k} with Ts = {ts} s is at t = {want}: the time column must start at 0 and be evenly spaced by Ts",
                    self.lines[k]
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn good_file_parses() {
        let t = parse("t,y\n0,1.5\n0.1,2\n", "f.csv", &["t", "y"], &["u_ff"], None).unwrap();
        assert_eq!(t.rows, 2);
        assert_eq!(t.get("y"), Some(&[1.5, 2.0][..]));
        t.check_time(0.1, "f.csv").unwrap();
        let bad = parse("t,y\n# c\n0,1\n0.2,2\n", "f.csv", &["t", "y"], &[], None).unwrap();
        assert_eq!(
            bad.check_time(0.1, "f.csv").unwrap_err().to_string(),
            "f.csv: line 4: t = 0.2, but sample 1 with Ts = 0.1 s is at t = 0.1: the time column must start at 0 and be evenly spaced by Ts"
        );
    }

    #[test]
    fn bom_crlf_quotes_and_comments_are_accepted() {
        let text =
            "\u{feff}# logged by the drive\r\nt,\"y\"\r\n0,\"1.5\"\r\n\r\n# mid\r\n0.1,2\r\n";
        let t = parse(text, "f.csv", &["t", "y"], &[], None).unwrap();
        assert_eq!(t.get("y"), Some(&[1.5, 2.0][..]));
    }

    #[test]
    fn errors_name_line_and_column() {
        let e = parse("t,y\n0,1\n0.1,abc\n", "f.csv", &["t", "y"], &[], None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "f.csv: line 3, column `y`: `abc` is not a number"
        );
        let e = parse("t,y,z\n", "f.csv", &["t", "y"], &["u_ff"], None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "f.csv: line 1: unknown column `z`; expected t, y and optionally u_ff"
        );
        let e = parse("t,y\n0,1e160\n", "f.csv", &["t", "y"], &[], None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "f.csv: line 2, column `y`: 1e160 is beyond the magnitude bound 1e150 (its square would overflow); check the units"
        );
        let e = parse("t,y\n0,1\n1,2\n2,3\n", "f.csv", &["t", "y"], &[], Some(2)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "f.csv: line 4: more than the 2 data rows expected (one per sample t = 0..N)"
        );
    }

    proptest! {
        /// Arbitrary bytes never panic the CSV parser.
        #[test]
        fn csv_parser_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            let text = String::from_utf8_lossy(&bytes);
            if let Ok(t) = parse(&text, "fuzz", &["t", "y"], &["u_ff", "y_d"], Some(50)) {
                let _ = t.check_time(0.01, "fuzz");
            }
        }

        /// Near-valid files (numbers, commas and newlines only) never panic either.
        #[test]
        fn near_valid_csv_never_panics(body in "[0-9.,eE+\\-\\n naif\"#\r]{0,200}") {
            let text = format!("t,y,u_ff\n{body}");
            let _ = parse(&text, "fuzz", &["t", "y"], &["u_ff", "y_d"], Some(50));
        }
    }
}

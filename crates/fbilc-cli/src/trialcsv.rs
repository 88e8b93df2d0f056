//! Logged-trial CSV files: a header row, then one row per sample, every cell
//! a finite number. Errors name the file, the line and the column.

use anyhow::{bail, Result};
use std::collections::BTreeMap;

/// Columns by name, each with one value per data row.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub columns: BTreeMap<String, Vec<f64>>,
    pub rows: usize,
}

impl Table {
    pub fn get(&self, name: &str) -> Option<&[f64]> {
        self.columns.get(name).map(Vec::as_slice)
    }
}

/// Parses `text` with exactly the `required` columns and any of `optional`.
pub fn parse(text: &str, origin: &str, required: &[&str], optional: &[&str]) -> Result<Table> {
    if text.trim().is_empty() {
        bail!(
            "{origin}: the file is empty; expected a header row ({}) and one row per sample",
            required.join(",")
        );
    }
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().expect("non-empty");
    let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
    let expected = || {
        let mut s = required.join(", ");
        if !optional.is_empty() {
            s.push_str(&format!(" and optionally {}", optional.join(", ")));
        }
        s
    };
    for (i, n) in names.iter().enumerate() {
        if !required.contains(&n.as_str()) && !optional.contains(&n.as_str()) {
            bail!(
                "{origin}: line 1: unknown column `{n}`; expected {}",
                expected()
            );
        }
        if names[..i].contains(n) {
            bail!("{origin}: line 1: column `{n}` appears twice");
        }
    }
    for r in required {
        if !names.iter().any(|n| n == r) {
            bail!(
                "{origin}: line 1: missing column `{r}`; expected {}",
                expected()
            );
        }
    }
    let mut columns: BTreeMap<String, Vec<f64>> =
        names.iter().map(|n| (n.clone(), Vec::new())).collect();
    let mut rows = 0;
    for (idx, line) in lines {
        let lineno = idx + 1;
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != names.len() {
            bail!(
                "{origin}: line {lineno}: {} cells, expected {} ({})",
                cells.len(),
                names.len(),
                names.join(",")
            );
        }
        for (name, cell) in names.iter().zip(&cells) {
            let v: f64 = cell.parse().map_err(|_| {
                anyhow::anyhow!(
                    "{origin}: line {lineno}, column `{name}`: `{cell}` is not a number"
                )
            })?;
            if !v.is_finite() {
                bail!("{origin}: line {lineno}, column `{name}`: {v} is not finite");
            }
            columns.get_mut(name).expect("known column").push(v);
        }
        rows += 1;
    }
    if rows == 0 {
        bail!("{origin}: no data rows after the header");
    }
    Ok(Table { columns, rows })
}

/// Checks that `t` is `0, Ts, 2 Ts, ...` (to 1e-6 Ts).
pub fn check_time(t: &[f64], ts: f64, origin: &str) -> Result<()> {
    for (k, &tk) in t.iter().enumerate() {
        let want = k as f64 * ts;
        if (tk - want).abs() > 1e-6 * ts + 1e-12 * want.abs() {
            bail!(
                "{origin}: line {}: t = {tk}, but sample {k} with Ts = {ts} s is at t = {want}: the time column must start at 0 and be evenly spaced by Ts",
                k + 2
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn good_file_parses() {
        let t = parse("t,y\n0,1.5\n0.1,2\n", "f.csv", &["t", "y"], &["u_ff"]).unwrap();
        assert_eq!(t.rows, 2);
        assert_eq!(t.get("y"), Some(&[1.5, 2.0][..]));
        check_time(t.get("t").unwrap(), 0.1, "f.csv").unwrap();
    }

    #[test]
    fn errors_name_line_and_column() {
        let e = parse("t,y\n0,1\n0.1,abc\n", "f.csv", &["t", "y"], &[]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "f.csv: line 3, column `y`: `abc` is not a number"
        );
        let e = parse("t,y,z\n", "f.csv", &["t", "y"], &["u_ff"]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "f.csv: line 1: unknown column `z`; expected t, y and optionally u_ff"
        );
    }

    proptest! {
        /// Arbitrary bytes never panic the CSV parser.
        #[test]
        fn csv_parser_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            let text = String::from_utf8_lossy(&bytes);
            if let Ok(t) = parse(&text, "fuzz", &["t", "y"], &["u_ff", "y_d"]) {
                let _ = check_time(t.get("t").unwrap(), 0.01, "fuzz");
            }
        }

        /// Near-valid files (numbers, commas and newlines only) never panic either.
        #[test]
        fn near_valid_csv_never_panics(body in "[0-9.,eE+\\-\\n naif]{0,200}") {
            let text = format!("t,y,u_ff\n{body}");
            let _ = parse(&text, "fuzz", &["t", "y"], &["u_ff", "y_d"]);
        }
    }
}

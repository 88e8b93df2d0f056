//! The rule for every text a config gives that reaches an output (the
//! experiment's `name` and `description`, `[units]`, task names), and the
//! escaping of text that comes from elsewhere (paths) at each sink.
//!
//! **The rule** (docs/config.md, "Names and text"): a label is at most
//! [`LABEL_MAX`] characters (a description [`DESCRIPTION_MAX`], a unit
//! [`UNIT_MAX`]) and holds no control character (Unicode category Cc: NUL,
//! newline, tab, ESC, BEL, DEL, C1) and no invisible formatting character
//! that reorders or hides text (bidirectional overrides and isolates,
//! zero-width spaces and joiners, the line and paragraph separators, the
//! byte-order mark, soft hyphen, interlinear annotation). Such text cannot
//! start a new line in a CSV comment, move the terminal's cursor, break
//! XML, or show a different order than it has. The characters HTML, SVG and
//! CSV give meaning to (`<`, `>`, `&`, `"`, `,`) are allowed and escaped by
//! each sink. A task name is stricter still: it is part of file names
//! ([`fbilc::experiment::check_task_name`]).

use anyhow::{bail, Result};

/// The longest experiment name, in characters.
pub const LABEL_MAX: usize = 100;
/// The longest description, in characters.
pub const DESCRIPTION_MAX: usize = 500;
/// The longest unit name (`[units] output`, `input`, `time`), in characters.
pub const UNIT_MAX: usize = 32;

/// True for a character no label may hold (see the module docs).
pub fn is_forbidden(c: char) -> bool {
    c.is_control()
        || matches!(
            c,
            '\u{00AD}'
                | '\u{061C}'
                | '\u{180E}'
                | '\u{200B}'..='\u{200F}'
                | '\u{2028}'..='\u{202E}'
                | '\u{2060}'..='\u{206F}'
                | '\u{FEFF}'
                | '\u{FFF9}'..='\u{FFFB}'
        )
}

/// Errors unless `value` keeps the rule, naming `key` and the first
/// offending character by its code point (never the character itself).
pub fn check_label(key: &str, value: &str, max_chars: usize) -> Result<()> {
    if let Some((i, c)) = value.chars().enumerate().find(|(_, c)| is_forbidden(*c)) {
        bail!(
            "{key}: character {} is U+{:04X}, a control or invisible formatting character; \
             labels are plain text on one line (docs/config.md, \"Names and text\")",
            i + 1,
            c as u32
        );
    }
    let n = value.chars().count();
    if n > max_chars {
        bail!("{key}: {n} characters, over the limit of {max_chars}");
    }
    Ok(())
}

/// `s` with every forbidden character written as `\u{XXXX}`: what a sink
/// shows of text that did not pass [`check_label`] (a path, a message that
/// quotes one). Text that keeps the rule is returned unchanged.
pub fn escape(s: &str) -> String {
    if !s.chars().any(is_forbidden) {
        return s.to_string();
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        if is_forbidden(c) {
            out.push_str(&format!("\\u{{{:04X}}}", c as u32));
        } else {
            out.push(c);
        }
    }
    out
}

/// [`escape`] that keeps line breaks: for a multi-line message on a
/// terminal, where only the other control characters are harmful.
pub fn escape_keeping_lines(s: &str) -> String {
    s.split('\n').map(escape).collect::<Vec<_>>().join("\n")
}

/// One gain with `decimals` decimals, flagged ` (negative)` when below
/// zero: a negative gain acts against the sense its name says (a negative
/// Kd brakes the opposite way), so it is never printed without a word.
pub fn gain_text(value: f64, decimals: usize) -> String {
    if value < 0.0 {
        format!("{value:.decimals$} (negative)")
    } else {
        format!("{value:.decimals$}")
    }
}

/// `Kp = .., Ki = .., Kd = ..` with each negative gain flagged.
pub fn gains_text(g: fbilc::plant::PidGains, decimals: usize) -> String {
    format!(
        "Kp = {}, Ki = {}, Kd = {}",
        gain_text(g.kp, decimals),
        gain_text(g.ki, decimals),
        gain_text(g.kd, decimals)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_negative_gain_is_flagged_beside_its_value() {
        let g = fbilc::plant::PidGains::new(6.0, 0.95, -0.42);
        assert_eq!(
            gains_text(g, 3),
            "Kp = 6.000, Ki = 0.950, Kd = -0.420 (negative)"
        );
        assert_eq!(gain_text(0.0, 2), "0.00");
    }

    #[test]
    fn the_rule_refuses_what_forges_a_line_or_hides_text() {
        for bad in [
            "N\nt,u_ff",
            "a\rb",
            "\u{1b}[2J",
            "bell\u{7}",
            "nul\0",
            "\u{202E}dar",
            "zw\u{200B}sp",
            "\u{FEFF}bom",
            "ls\u{2028}x",
            "c1\u{85}",
        ] {
            let e = check_label("units.input", bad, UNIT_MAX)
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("units.input: character "), "{e}");
            assert!(
                !e.contains(bad),
                "the message must not carry the character: {e:?}"
            );
        }
        assert_eq!(
            check_label("units.input", "N\nt", UNIT_MAX)
                .unwrap_err()
                .to_string(),
            "units.input: character 2 is U+000A, a control or invisible formatting character; \
             labels are plain text on one line (docs/config.md, \"Names and text\")"
        );
        for good in ["rad", "N·m", "µm/s²", "<b>&\"x\"</b>, y", "°C", "ラジアン"] {
            check_label("units.output", good, UNIT_MAX).unwrap();
        }
        let long = "x".repeat(UNIT_MAX + 1);
        assert_eq!(
            check_label("units.time", &long, UNIT_MAX)
                .unwrap_err()
                .to_string(),
            "units.time: 33 characters, over the limit of 32"
        );
    }

    #[test]
    fn escape_writes_code_points_and_leaves_plain_text_alone() {
        assert_eq!(
            escape("a\nb\u{1b}c\u{202E}"),
            "a\\u{000A}b\\u{001B}c\\u{202E}"
        );
        assert_eq!(escape("plain <text>"), "plain <text>");
        assert_eq!(escape_keeping_lines("one\ntwo\u{7}"), "one\ntwo\\u{0007}");
    }
}

//! `[units]`: names of the output's, the input's and time's units.

use serde::Deserialize;

/// `[units]`: names of the output's, the input's and time's units.
#[derive(Debug, Deserialize, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Units {
    #[serde(default = "default_output_unit")]
    pub output: String,
    #[serde(default = "default_input_unit")]
    pub input: String,
    #[serde(default = "default_time_unit")]
    pub time: String,
}

// Without `[units]` the output and the input have no unit: nothing is
// printed where one would stand (never a placeholder such as "output").
fn default_output_unit() -> String {
    String::new()
}
fn default_input_unit() -> String {
    String::new()
}
fn default_time_unit() -> String {
    "s".into()
}

impl Default for Units {
    fn default() -> Self {
        Units {
            output: default_output_unit(),
            input: default_input_unit(),
            time: default_time_unit(),
        }
    }
}

impl Units {
    /// ` rad` after an output value, nothing without a unit.
    pub fn out(&self) -> String {
        suffix(&self.output)
    }
    /// ` N` after an input value, nothing without a unit.
    pub fn inp(&self) -> String {
        suffix(&self.input)
    }
    /// `name [N]`, or `name` without an input unit (an axis label).
    pub fn input_label(&self, name: &str) -> String {
        label(name, &self.input)
    }
    /// `name [rad]`, or `name` without an output unit (an axis label).
    pub fn output_label(&self, name: &str) -> String {
        label(name, &self.output)
    }
    /// `y [rad]`-style axis label of the output.
    pub fn y(&self) -> String {
        self.output_label("y")
    }
    /// `RMSE [rad]`.
    pub fn rmse(&self) -> String {
        self.output_label("RMSE")
    }
    /// `t [s]`.
    pub fn t(&self) -> String {
        format!("t [{}]", self.time)
    }
    /// One CSV comment line naming the units of every column.
    pub fn csv_comment(&self) -> String {
        format!(
            "# units: t in {}; y_d, y, e {}; u_ff, u_fb, u {}",
            self.time,
            in_unit(&self.output),
            in_unit(&self.input)
        )
    }
    /// The comment line of a feedforward file.
    pub fn uff_comment(&self) -> String {
        format!("# units: t in {}; u_ff {}", self.time, in_unit(&self.input))
    }
}

fn suffix(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    }
}

fn label(name: &str, unit: &str) -> String {
    if unit.is_empty() {
        name.to_string()
    } else {
        format!("{name} [{unit}]")
    }
}

fn in_unit(unit: &str) -> String {
    if unit.is_empty() {
        "without a unit (none given in [units])".into()
    } else {
        format!("in {unit}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_unit_prints_no_placeholder() {
        let none = Units::default();
        assert_eq!(format!("RMSE 6.14{}", none.out()), "RMSE 6.14");
        assert_eq!(none.y(), "y");
        assert_eq!(none.input_label("u_ff"), "u_ff");
        assert_eq!(
            none.uff_comment(),
            "# units: t in s; u_ff without a unit (none given in [units])"
        );
        let si = Units {
            output: "m".into(),
            input: "N".into(),
            time: "s".into(),
        };
        assert_eq!(format!("RMSE 6.14{}", si.out()), "RMSE 6.14 m");
        assert_eq!(si.input_label("u_ff"), "u_ff [N]");
        assert_eq!(
            si.csv_comment(),
            "# units: t in s; y_d, y, e in m; u_ff, u_fb, u in N"
        );
    }
}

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

fn default_output_unit() -> String {
    "output".into()
}
fn default_input_unit() -> String {
    "input".into()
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
    /// `y [rad]`-style axis label of the output.
    pub fn y(&self) -> String {
        format!("y [{}]", self.output)
    }
    /// `RMSE [rad]`.
    pub fn rmse(&self) -> String {
        format!("RMSE [{}]", self.output)
    }
    /// `t [s]`.
    pub fn t(&self) -> String {
        format!("t [{}]", self.time)
    }
    /// One CSV comment line naming the units of every column.
    pub fn csv_comment(&self) -> String {
        format!(
            "# units: t in {}; y_d, y, e in {}; u_ff, u_fb, u in {}",
            self.time, self.output, self.input
        )
    }
}

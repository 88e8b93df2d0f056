//! The `fbilc` command line's library: the between-trials rig workflow,
//! figures, the report, output files and the terminal. The binary
//! (`src/main.rs`) is a thin face over it; experiment files and
//! `summary.json` are `fbilc-config`'s, the numerics the `fbilc` crate's.

#[macro_use]
pub mod out;
pub mod analyze;
pub mod bench;
pub mod bench_law;
pub mod bench_mimo;
pub mod figures;
pub mod fsio;
pub mod guard_state;
pub mod mimo;
pub mod mimo_noise;
pub mod mimo_report;
pub mod plot;
pub mod print;
pub mod report;
pub mod rig;
pub mod run;
pub mod signals;
pub mod state;
pub mod studies;

pub use fbilc_config::{config, summary, trialcsv};

//! Batch experiments: TOML config -> jobs -> `results/<name>/` (JSON, CSV, PNG), written atomically.
//!
//! - [`config`]: experiment files (a list of `cuspidal` command lines with variables).

pub mod config;

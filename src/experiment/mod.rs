//! Batch experiments: TOML config -> jobs -> `results/<name>/` (JSON, CSV, PNG), written atomically.
//!
//! - [`config`]: experiment files (a list of `cuspidal` command lines with variables).
//! - [`io`]: atomic file writes.

pub mod config;
pub mod io;

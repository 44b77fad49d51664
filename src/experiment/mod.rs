//! Batch experiments: TOML config -> jobs -> `results/<name>/` (JSON, CSV, PNG), written atomically.
//!
//! - [`config`]: experiment files (a list of `cuspidal` command lines with variables).
//! - [`runner`]: running the jobs and committing `results/<name>/` atomically (lock, staging,
//!   crash recovery, `--only`, timings kept apart).

pub mod config;
pub mod runner;

//! Batch experiments: TOML config -> jobs -> `results/<name>/` (JSON, CSV, PNG), written atomically.

pub mod io;

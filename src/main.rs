//! The `cuspidal` command-line tool. Errors are printed to stderr; exit code 0 on success,
//! 1 when some jobs failed, 2 on errors (bad input, bad files).

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    match cli::run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

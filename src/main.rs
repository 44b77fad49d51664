//! The `cuspidal` command-line tool. Errors are printed to stderr; exit code 0 on success,
//! 1 when some jobs failed, 2 on errors (bad input, bad files).

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    // A closed stdout pipe (`cuspidal robot list | head -c1`) ends the process quietly, as for
    // other command-line tools, instead of a panic in `println!` (Rust ignores SIGPIPE).
    #[cfg(unix)]
    // SAFETY: restoring a signal's default disposition before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    match cli::run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

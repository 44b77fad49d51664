//! Command-line interface: argument parsing (clap) and the commands. Each command calls the
//! same library functions a user of the crate would call.

mod common;
mod robotcmd;

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Time-optimal motion planning and assembly-mode change for cuspidal robots.
#[derive(Parser, Debug)]
#[command(name = "cuspidal", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Inspect robot descriptions.
    Robot {
        #[command(subcommand)]
        cmd: robotcmd::RobotCmd,
    },
    /// Forward kinematics: tool pose, det J and manipulability of a configuration.
    Fk(robotcmd::FkArgs),
}

/// Parse the command line and run the command.
pub fn run() -> Result<ExitCode> {
    let cli = Cli::parse();
    match cli.command {
        Command::Robot { cmd } => robotcmd::robot(cmd),
        Command::Fk(a) => robotcmd::fk(a),
    }
}

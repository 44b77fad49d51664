//! Command-line interface: argument parsing (clap) and the commands. Each command calls the
//! same library functions a user of the crate would call.

mod aspectscmd;
mod common;
mod ikcmd;
mod ocpexport;
mod plancmd;
mod robotcmd;
mod runcmd;
mod scancmd;

use anyhow::Result;
use clap::Subcommand;
use std::process::ExitCode;

/// Time-optimal motion planning and assembly-mode change for cuspidal robots.
#[derive(clap::Parser, Debug)]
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
    /// Every inverse-kinematic solution of a position (3R) or pose (6R), with det J, mu and copies.
    Ik(ikcmd::IkArgs),
    /// Aspect map: components of the singularity-free set per sign, sizes, memory and time.
    Aspects(aspectscmd::AspectsArgs),
    /// Workspace section of a 3R robot: critical values and regions coloured by IKS count.
    Workspace(aspectscmd::WorkspaceArgs),
    /// Which IKS of a target can be reached from q0 without crossing a singularity.
    Connect(aspectscmd::ConnectArgs),
    /// Time-optimal singularity-free trajectories (OCP of paper eq. 7).
    Plan {
        #[command(subcommand)]
        cmd: plancmd::PlanCmd,
    },
    /// Workspace-wide cuspidality scan of one robot (map verdict, and cusp verdict for 3R).
    Scan(scancmd::ScanArgs),
    /// Cuspidality of every robot of a family file, one CSV row per robot (resumable, shardable).
    Sweep(scancmd::SweepArgs),
    /// Merge sweep shard CSVs, checking completeness and duplicates.
    Merge(scancmd::MergeArgs),
    /// Classification map (PNG) of a sweep CSV over two parameters.
    PlotSweep(scancmd::PlotSweepArgs),
    /// Run an experiment file: every job, results under results/<name>/ (exit 1 if any failed).
    Run(runcmd::RunArgs),
}

/// The command-line definition with negative numbers accepted as option values everywhere
/// (`--eps -1` is then a value that validation refuses by name, not "unexpected argument").
fn command() -> clap::Command {
    fn negative_numbers(c: clap::Command) -> clap::Command {
        c.allow_negative_numbers(true).mut_subcommands(negative_numbers)
    }
    negative_numbers(<Cli as clap::CommandFactory>::command())
}

/// Parse an argument list (program name first) as the CLI does.
pub fn parse_from<I, T>(argv: I) -> Result<Cli, clap::Error>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let m = command().try_get_matches_from(argv)?;
    <Cli as clap::FromArgMatches>::from_arg_matches(&m)
}

/// Parse the command line and run the command.
pub fn run() -> Result<ExitCode> {
    let cli = match parse_from(std::env::args_os()) {
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    match cli.command {
        Command::Robot { cmd } => robotcmd::robot(cmd),
        Command::Fk(a) => robotcmd::fk(a),
        Command::Ik(a) => ikcmd::ik(a),
        Command::Aspects(a) => aspectscmd::aspects_cmd(a),
        Command::Workspace(a) => aspectscmd::workspace_cmd(a),
        Command::Connect(a) => aspectscmd::connect_cmd(a),
        Command::Plan { cmd } => plancmd::plan(cmd),
        Command::Scan(a) => scancmd::scan(a),
        Command::Sweep(a) => scancmd::sweep_cmd(a),
        Command::Merge(a) => scancmd::merge_cmd(a),
        Command::PlotSweep(a) => scancmd::plot_sweep_cmd(a),
        Command::Run(a) => runcmd::run(a),
    }
}

//! The `trilimb` command line: parses arguments, calls the library, maps the outcome
//! to an exit code (0 pass, 1 fail, 2 bad input).

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "trilimb",
    version,
    about = "Physics-simulated test bench for a three-limb wall-climbing robot"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run one scenario and judge it: exit 0 pass, 1 fail, 2 bad input.
    Run {
        /// Scenario file (worlds/*.toml).
        scenario: PathBuf,
        /// Seed (overrides the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// No progress on stderr.
        #[arg(long, short)]
        quiet: bool,
    },
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    match cli.command {
        Cmd::Run {
            scenario,
            seed,
            quiet,
        } => ExitCode::from(trilimb::cli::run(&scenario, seed, !quiet)),
    }
}

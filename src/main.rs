//! `aeroplant`: the plant server and its analysis commands. See README.md.

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "aeroplant",
    version,
    about = "Real-time aeroelastic plant server for very flexible aircraft"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Vibration modes of the structure about its undeformed state.
    Modes(aeroplant::cli::beam::ModesArgs),
    /// Nonlinear static solution of the structure under its applied loads and weight.
    Static(aeroplant::cli::beam::StaticArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Modes(args) => aeroplant::cli::beam::run_modes(&args),
        Command::Static(args) => aeroplant::cli::beam::run_static(&args),
    }
}

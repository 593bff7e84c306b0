//! `aeroplant`: the plant server and its analysis commands. See README.md.

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "aeroplant", version, about = "Real-time aeroelastic plant server for very flexible aircraft")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Steady vortex-lattice solution of the rigid configuration (lift, induced drag, moment).
    Aero(aeroplant::cli::aero::AeroArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Aero(args) => aeroplant::cli::aero::run(&args),
    }
}

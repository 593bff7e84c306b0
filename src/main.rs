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
enum Command {}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {}
}

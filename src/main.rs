//! `aeroplant`: the plant server and its analysis commands. See README.md.

use aeroplant::cli::server;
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
    /// Serve the plant over iceoryx2 at a fixed step (realtime, lockstep or fast).
    Serve(server::ServeArgs),
    /// Every state and input variable (name, unit, type, offset, causality, limits) and the services.
    Describe(server::DescribeArgs),
    /// Measure this machine's wake-up lateness with empty ticks.
    TimerFloor(server::TimerFloorArgs),
    /// Run the server and the gust-damper controller as two processes; print both reports.
    Demo(server::DemoArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Serve(a) => server::run_serve(&a),
        Command::Describe(a) => server::run_describe(&a),
        Command::TimerFloor(a) => server::run_timer_floor(&a),
        Command::Demo(a) => server::run_demo(&a),
    }
}

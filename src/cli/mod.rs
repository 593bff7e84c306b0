//! Command-line subcommands. Each lives in its own file with its own `Args` and `run`.

use clap::Args;
use std::path::PathBuf;

pub mod aero;
pub mod beam;
pub mod bridge;
pub mod calibrate;
pub mod coupled;
pub mod linear;
pub mod monitor;
pub mod plot;
pub mod server;

/// Options every subcommand that reads a config takes.
#[derive(Debug, Clone, Args)]
pub struct ConfigArgs {
    /// TOML configuration file.
    pub config: PathBuf,
    /// Override one config key by its dotted path, e.g. `--set flight.airspeed_m_s=40`
    /// (repeatable; validated like the file).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Print the result as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

impl ConfigArgs {
    /// Loads and validates the configuration with its overrides.
    pub fn load(&self) -> anyhow::Result<crate::config::Config> {
        Ok(crate::config::load_with_overrides(
            &self.config,
            &self.overrides,
        )?)
    }
}

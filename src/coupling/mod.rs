//! See the crate documentation.

pub mod flutter;
pub mod mapping;
pub mod motion;
pub mod plant;
pub mod vtk;

use crate::config::Config;
use crate::plant_io::Plant;

/// Builds the coupled aeroelastic plant from a validated configuration.
///
/// Placeholder until the coupled-step issue lands: always returns an error.
pub fn build_plant(config: &Config) -> anyhow::Result<Box<dyn Plant + Send>> {
    anyhow::bail!(
        "{}: the coupled plant is not built yet (coupled-step issue)",
        config.origin
    )
}

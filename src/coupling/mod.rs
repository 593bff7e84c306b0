//! The coupled aeroelastic plant (Sections IV–V of the paper) and the analyses built on it:
//! the beam–lattice [`mapping`], the prescribed [`motion`], the [`plant`] step, static
//! equilibrium, [`analysis`] (trim, flutter sweep) with its [`flutter`] fit, and [`vtk`] output.

pub mod analysis;
pub mod flutter;
pub mod mapping;
pub mod motion;
pub mod plant;
pub mod vtk;

use crate::config::Config;
use crate::plant_io::Plant;

/// Builds the coupled aeroelastic plant from a validated configuration and brings it to its
/// initial state (the static aeroelastic equilibrium at the config's angle of attack).
pub fn build_plant(config: &Config) -> Result<Box<dyn Plant + Send>, plant::PlantError> {
    Ok(Box::new(plant::build(config)?))
}

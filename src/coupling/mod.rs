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

/// Builds and initialises the coupled plant: trimmed first when `coupling.trim.at_start`, then
/// the static equilibrium at α0 with its steady wake.
pub fn build(config: &Config) -> Result<plant::CoupledPlant, plant::PlantError> {
    let mut plant = plant::CoupledPlant::new(config)?;
    if config.coupling.trim.as_ref().is_some_and(|t| t.at_start) {
        analysis::trim(&mut plant)?;
    }
    plant.initialise()?;
    Ok(plant)
}

/// [`build`], boxed as the [`Plant`] a server steps.
pub fn build_plant(config: &Config) -> Result<Box<dyn Plant + Send>, plant::PlantError> {
    Ok(Box::new(build(config)?))
}

/// The text of the stiffened HALE aircraft configuration shipped as `config/hale-aircraft.toml`.
pub const HALE_AIRCRAFT_TOML: &str = include_str!("../../config/hale-aircraft.toml");

/// Overrides that turn the shipped HALE aircraft into the server's built-in default: level flight
/// at 25 m/s trimmed at start (no prescribed motion: controllers and gusts drive it), on a lattice
/// and wake sized to keep up in real time on a 2-core machine with margin:
/// - the wing on 4 x 16 panels per half-span and the tail on 2 x 4 (Table 6 has 6 x 20 and 4 x 8:
///   that lattice steps in about 6–9 ms on this machine, more than its 6.7 ms time step, until
///   the far-field acceleration of the real-time issue lands), so dt = 0.25 m / 25 m/s = 10 ms
///   and a step costs about 1.5 ms;
/// - 12 wake rows (3 chords) ended by a semi-infinite horseshoe, which removes the steady
///   truncation error (`/work/shared/REFERENCE.md`, wake truncation). The wake then no longer
///   reaches the tail; the tail's downwash comes from the horseshoe legs;
/// - a 1 ms spin before each tick (10% of a core at dt 10 ms): a 60 s run here woke late by
///   p99 12 µs with it, against 143 µs with the 200 µs default;
/// - the step thread alone on CPU 0 and the server's helper threads on CPU 1
///   (`server.cpu_affinity = [1, 0]`; one CPU online: no placement): with the controller and the
///   report thread free to land on the step's CPU, 60 s runs here woke late by p99 212 µs against
///   a floor of 7–14 µs, with the placement by p99 22–36 µs, inside the floor measured during
///   serving (`benches/realtime-check.sh`);
/// - memory locked (`server.lock_memory = true`: no page fault on the step path; skipped, and
///   said in the report's `environment.refused`, when the process may not lock without limit).
pub const DEFAULT_OVERRIDES: &[&str] = &[
    "flight.airspeed_m_s=25.0",
    "coupling.motion.kind=\"none\"",
    "coupling.trim.at_start=true",
    "aero.surfaces.0.chordwise_panels=4",
    "aero.surfaces.0.spanwise_panels=16",
    "aero.surfaces.1.chordwise_panels=2",
    "aero.surfaces.1.spanwise_panels=4",
    "aero.wake_rows=12",
    "aero.wake_horseshoe=true",
    "server.spin_us=1000",
    "server.cpu_affinity=[1, 0]",
    "server.lock_memory=true",
];

/// The server's built-in default configuration (see [`DEFAULT_OVERRIDES`]).
pub fn default_config() -> Result<Config, crate::config::ConfigError> {
    default_config_with_overrides(&[])
}

/// The built-in default with further `KEY=VALUE` overrides applied after its own.
pub fn default_config_with_overrides(
    overrides: &[String],
) -> Result<Config, crate::config::ConfigError> {
    let all: Vec<String> = DEFAULT_OVERRIDES
        .iter()
        .map(|s| s.to_string())
        .chain(overrides.iter().cloned())
        .collect();
    crate::config::from_str_with_overrides(
        HALE_AIRCRAFT_TOML,
        "built-in:hale-aircraft-realtime",
        &all,
    )
}

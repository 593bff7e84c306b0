//! The server's built-in default configuration: the shipped HALE aircraft with the overrides that
//! make it a real-time plant on a small machine.

use crate::config::{Config, ConfigError};

/// The text of the stiffened HALE aircraft configuration shipped as `config/hale-aircraft.toml`.
pub const HALE_AIRCRAFT_TOML: &str = include_str!("../../config/hale-aircraft.toml");

/// Overrides that turn the shipped HALE aircraft into the server's built-in default: free flight
/// (`coupling.motion.kind = "free"`: the rigid-body motion is a degree of freedom), trimmed at
/// start for steady level flight at 25 m/s (body pitch, elevator and thrust from
/// [`crate::coupling::analysis::trim_free`]; controllers, the engine and gusts then fly it), on a
/// lattice and wake sized to keep up in real time on a 2-core machine with margin:
/// - the wing on 4 x 16 panels per half-span and the tail on 2 x 4 (Table 6 has 6 x 20 and 4 x 8,
///   whose step does not fit in its own time step on such a machine), so dt = 0.25 m / 25 m/s
///   = 10 ms with a step that uses a small part of it;
/// - 12 wake rows (3 chords) ended by a semi-infinite horseshoe, which removes the steady
///   truncation error (`docs/verification.md`, wake truncation). The wake then no longer
///   reaches the tail; the tail's downwash comes from the horseshoe legs;
/// - a 1 ms spin before each tick (10% of a core at dt 10 ms): the timer's wake-up errors are
///   mostly longer than the 200 µs default spin, and a longer spin absorbs them;
/// - the step thread alone on CPU 0 and the server's helper threads on CPU 1
///   (`server.cpu_affinity = [1, 0]`; one CPU online: no placement): a controller or the report
///   thread that lands on the step's CPU delays its wake-ups far beyond the timer floor, so they
///   are kept apart (`benches/realtime-check.sh` compares the lateness with the floor measured
///   during serving);
/// - the wake calibrated at start (`server.calibrate = true`): on a machine too slow for the 12
///   rows the realtime server shortens the wake, says what it gave up, or refuses to start;
/// - memory locked (`server.lock_memory = true`: no page fault on the step path; skipped, and
///   said in the report's `environment.refused`, when the process may not lock without limit).
pub const DEFAULT_OVERRIDES: &[&str] = &[
    "flight.airspeed_m_s=25.0",
    "coupling.motion.kind=\"free\"",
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
    "server.calibrate=true",
];

/// The server's built-in default configuration (see [`DEFAULT_OVERRIDES`]).
pub fn default_config() -> Result<Config, ConfigError> {
    default_config_with_overrides(&[])
}

/// The built-in default with further `KEY=VALUE` overrides applied after its own.
pub fn default_config_with_overrides(overrides: &[String]) -> Result<Config, ConfigError> {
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

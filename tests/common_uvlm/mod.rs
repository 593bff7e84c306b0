//! Helpers shared by the UVLM verification tests.
#![allow(dead_code)]

use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::config::{self, Config};

/// Parses a TOML configuration text (panics with the violations on a bad test config).
pub fn config(text: &str) -> Config {
    match config::from_str(text, "test") {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    }
}

/// A flat rectangular wing of chord 1 m and aspect ratio `ar`, mirrored, `m x n` panels
/// (n per half-span), with extra `[aero]` lines.
pub fn rect_wing_toml(
    ar: f64,
    m: usize,
    n_half: usize,
    spanwise_spacing: &str,
    aero_extra: &str,
) -> String {
    format!(
        r#"
[flight]
airspeed_m_s = 10.0
air_density_kg_m3 = 1.0
alpha_deg = 1.0
sideslip_deg = 0.0
gravity_m_s2 = 0.0

[aero]
{aero_extra}

[[aero.surfaces]]
name = "wing"
stations = [
  {{ leading_edge_m = [0.0, 0.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }},
  {{ leading_edge_m = [0.0, {half}, 0.0], chord_m = 1.0, twist_deg = 0.0 }},
]
chordwise_panels = {m}
spanwise_panels = {n_half}
spanwise_spacing = "{spanwise_spacing}"
mirror = true
"#,
        half = ar / 2.0
    )
}

/// Builds the model of a configuration.
pub fn uvlm(cfg: &Config) -> Uvlm {
    let aero = cfg.aero.as_ref().expect("[aero]");
    let flight = cfg.flight.as_ref().expect("[flight]");
    Uvlm::new(aero, flight).expect("lattice")
}

/// Steady lift slope per rad from CL at the config's alpha (small), dt = panel chord / speed.
pub fn steady_cl_alpha(cfg: &Config, alpha_deg: f64) -> f64 {
    let mut u = uvlm(cfg);
    let flight = cfg.flight.unwrap();
    let flow = FlowState::at_alpha(&flight, alpha_deg.to_radians());
    let (m, _) = u.grid_shape(0);
    let dt = u.reference_chord_m(0) / m as f64 / flight.airspeed_m_s;
    u.solve_steady(&flow, dt).expect("steady");
    u.surface_loads(0).cl / alpha_deg.to_radians()
}

//! The UVLM benchmark wing of issue 3 (`config/rect-wing-ar8.toml`: chord 1 m, aspect ratio 8,
//! 8 x 32 panels, α = 2°), built with `--set`-style overrides: the case of the treecode and
//! thread tests.

use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::config;

/// The wing with `overrides` applied in order, its steady flow, and dt = panel chord / speed.
pub fn rect_wing(overrides: &[&str]) -> (Uvlm, FlowState, f64) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/rect-wing-ar8.toml");
    let all: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let cfg = config::load_with_overrides(std::path::Path::new(path), &all).expect("config");
    let flight = cfg.flight.expect("flight");
    let uvlm = Uvlm::new(cfg.aero.as_ref().expect("aero"), &flight).expect("lattice");
    let flow = FlowState::steady(&flight);
    let dt = 1.0 / 8.0 / flight.airspeed_m_s;
    (uvlm, flow, dt)
}

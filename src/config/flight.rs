//! `[flight]`: the flight condition shared by the aerodynamics and the coupled plant.

use super::Violations;
use serde::Deserialize;

/// `[flight]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFlight {
    /// Free-stream speed, m/s (> 0).
    pub airspeed_m_s: f64,
    /// Air density, kg/m³ (> 0).
    pub air_density_kg_m3: f64,
    /// Angle of attack of the body frame to the free stream, degrees (|α| ≤ 90).
    pub alpha_deg: f64,
    /// Sideslip angle, degrees (|β| ≤ 90).
    pub sideslip_deg: f64,
    /// Gravitational acceleration, m/s² (≥ 0; 0 switches gravity off), acting along −z of G.
    pub gravity_m_s2: f64,
}

/// A validated flight condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flight {
    pub airspeed_m_s: f64,
    pub air_density_kg_m3: f64,
    pub alpha_rad: f64,
    pub sideslip_rad: f64,
    pub gravity_m_s2: f64,
}

pub fn validate(raw: &RawFlight, path: &str, v: &mut Violations) -> Option<Flight> {
    let n = v.len();
    v.positive(
        &format!("{path}.airspeed_m_s"),
        raw.airspeed_m_s,
        "metres per second",
    );
    v.positive(
        &format!("{path}.air_density_kg_m3"),
        raw.air_density_kg_m3,
        "kilograms per cubic metre",
    );
    v.in_range(
        &format!("{path}.alpha_deg"),
        raw.alpha_deg,
        -90.0,
        90.0,
        "degrees",
    );
    v.in_range(
        &format!("{path}.sideslip_deg"),
        raw.sideslip_deg,
        -90.0,
        90.0,
        "degrees",
    );
    v.non_negative(
        &format!("{path}.gravity_m_s2"),
        raw.gravity_m_s2,
        "metres per second squared",
    );
    (v.len() == n).then(|| Flight {
        airspeed_m_s: raw.airspeed_m_s,
        air_density_kg_m3: raw.air_density_kg_m3,
        alpha_rad: raw.alpha_deg.to_radians(),
        sideslip_rad: raw.sideslip_deg.to_radians(),
        gravity_m_s2: raw.gravity_m_s2,
    })
}

//! Time-domain flutter as Section VI.A of the paper does it: each speed is a coupled run from the
//! static equilibrium with a small perturbation; the growth rate of the tip response tells damped
//! from growing. References: `docs/verification.md` ("Goland wing",
//! "Patil's HALE wing", "Stiffened HALE aircraft").
//!
//! The full sweeps take minutes and are `#[ignore]`d; run them with
//! `cargo test --release --test coupled_flutter -- --ignored`. The default test checks the
//! Goland wing on either side of its flutter speed only.

use aeroplant::config;
use aeroplant::coupling::analysis::{flutter_response, flutter_sweep};
use aeroplant::coupling::flutter::growth_rate;
use aeroplant::parallel::{Par, Scoped};
use std::path::Path;

fn growth_at(path: &str, overrides: &[String], speed: f64) -> (f64, f64) {
    let mut o = overrides.to_vec();
    o.push(format!("flight.airspeed_m_s={speed}"));
    let cfg = config::load_with_overrides(Path::new(path), &o).unwrap();
    let discard = cfg.coupling.flutter.as_ref().unwrap().discard_s;
    let (h, dt) = flutter_response(&cfg).unwrap();
    let g = growth_rate(&h, dt, discard).expect("an oscillating response");
    (g.growth_rate_1_s, g.frequency_rad_s)
}

/// Goland wing (Table 2 of the paper: time-domain UVLM 165 m/s at 69 rad/s; the table spans
/// 163.8–177 m/s): damped at 155 m/s, growing at 180 m/s, and the growing mode within 10% of
/// 69 rad/s.
#[test]
fn goland_is_damped_below_and_flutters_above() {
    let (s_low, _) = growth_at("config/goland.toml", &[], 155.0);
    let (s_high, w_high) = growth_at("config/goland.toml", &[], 180.0);
    eprintln!(
        "Goland: sigma(155) = {s_low:.3} 1/s, sigma(180) = {s_high:.3} 1/s at {w_high:.2} rad/s"
    );
    assert!(s_low < 0.0);
    assert!(s_high > 0.0);
    assert!((w_high - 69.0).abs() / 69.0 < 0.10);
}

fn sweep(path: &str, overrides: &[String], speeds: &[f64]) -> (f64, f64) {
    let text = std::fs::read_to_string(path).unwrap();
    let s = flutter_sweep(
        &text,
        path,
        overrides,
        speeds,
        Par::team(&mut Scoped::new(2)),
        &|| {},
    )
    .unwrap();
    for p in &s.points {
        eprintln!(
            "  {:6.1} m/s: {:?}",
            p.speed_m_s,
            p.growth.map(|g| (g.growth_rate_1_s, g.frequency_rad_s))
        );
    }
    s.onset.expect("a flutter onset inside the sweep")
}

/// Goland wing sweep: onset between 163 and 177 m/s (the spread of Table 2) at a frequency within
/// 10% of 69 rad/s. Measured here: 168.9 m/s at 68.6 rad/s (35 s on 2 cores).
#[test]
#[ignore = "about 35 s: cargo test --release --test coupled_flutter -- --ignored"]
fn goland_flutter_speed_and_frequency() {
    let (v, w) = sweep(
        "config/goland.toml",
        &[],
        &[150.0, 155.0, 160.0, 165.0, 170.0, 175.0, 180.0],
    );
    eprintln!("Goland flutter: {v:.2} m/s at {w:.2} rad/s");
    assert!((163.0..=177.0).contains(&v));
    assert!((w - 69.0).abs() / 69.0 < 0.10);
}

/// Patil's HALE wing (Patil, Hodges & Cesnik 2001: 32.21 m/s at 22.61 rad/s; the paper 33.5 m/s
/// at 22.4 rad/s): onset within 31–35 m/s at 20–25 rad/s, about the undeformed wing (no gravity,
/// zero incidence), on a 4 x 16 (per half-span) lattice with a 10-chord wake. Measured here:
/// 32.5 m/s at 22.6 rad/s (40 s).
#[test]
#[ignore = "about 40 s: cargo test --release --test coupled_flutter -- --ignored"]
fn hale_wing_flutter_speed_and_frequency() {
    let o: Vec<String> = [
        "flight.gravity_m_s2=0",
        "flight.alpha_deg=0",
        "aero.surfaces.0.chordwise_panels=4",
        "aero.surfaces.0.spanwise_panels=16",
        "aero.wake_rows=40",
    ]
    .map(String::from)
    .to_vec();
    let (v, w) = sweep("config/hale-wing.toml", &o, &[28.0, 30.0, 32.0, 34.0, 36.0]);
    eprintln!("HALE wing flutter: {v:.2} m/s at {w:.2} rad/s");
    assert!((31.0..=35.0).contains(&v));
    assert!((20.0..=25.0).contains(&w));
}

/// The stiffened HALE aircraft (paper Table 4: flutter at 74 m/s): onset within 10%, about the
/// undeformed wing (no gravity, zero incidence, no prescribed motion) with a 48-row wake.
/// Measured here: 75.0 m/s at 49.4 rad/s (145 s on 2 cores).
#[test]
#[ignore = "about 150 s: cargo test --release --test coupled_flutter -- --ignored"]
fn stiffened_hale_flutter_speed() {
    let o: Vec<String> = [
        "flight.gravity_m_s2=0",
        "flight.alpha_deg=0",
        "coupling.motion.kind=none",
        "aero.wake_rows=48",
    ]
    .map(String::from)
    .to_vec();
    let (v, w) = sweep(
        "config/hale-aircraft.toml",
        &o,
        &[66.0, 70.0, 74.0, 78.0, 82.0],
    );
    eprintln!("stiffened HALE flutter: {v:.2} m/s at {w:.2} rad/s");
    assert!((v - 74.0).abs() / 74.0 < 0.10);
}

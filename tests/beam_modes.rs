//! Vibration modes of the shipped configurations against the reference frequencies of
//! `/work/shared/REFERENCE.md`.

use aeroplant::config;
use aeroplant::structure::{modes, Beam, BeamState, Mode};
use std::path::Path;

fn modes_of(path: &str, overrides: &[String], count: usize) -> (Beam, Vec<Mode>) {
    let cfg =
        config::load_with_overrides(&Path::new(env!("CARGO_MANIFEST_DIR")).join(path), overrides)
            .expect("valid config");
    let beam = Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam");
    let state = BeamState::undeformed(&beam);
    let modes = modes::compute(&beam, &state, count).expect("modes");
    (beam, modes)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Flap,
    Edge,
    Torsion,
}

/// Classifies a mode of the HALE wing (span along y of a, flap along z, chord along x) by its
/// largest modal component: flap translation z, edgewise translation x, or twist about y (scaled
/// by the half-chord, 0.5 m, to compare with translations).
fn kind(m: &Mode) -> Kind {
    let (mut z, mut x, mut twist) = (0.0, 0.0, 0.0);
    for s in &m.shape {
        z += s[2] * s[2];
        x += s[0] * s[0];
        twist += 0.25 * s[4] * s[4];
    }
    if z >= x && z >= twist {
        Kind::Flap
    } else if x >= twist {
        Kind::Edge
    } else {
        Kind::Torsion
    }
}

/// The `n`-th (0-based) distinct frequency of a kind (the two halves give symmetric and
/// antisymmetric twins at the same frequency when the root is clamped).
fn nth(modes: &[Mode], k: Kind, n: usize) -> f64 {
    let mut seen: Vec<f64> = Vec::new();
    for m in modes.iter().filter(|m| kind(m) == k) {
        if seen
            .last()
            .is_none_or(|f| (m.frequency_rad_s - f).abs() > 1e-3 * f)
        {
            seen.push(m.frequency_rad_s);
        }
    }
    seen[n]
}

fn check(name: &str, got: f64, reference: f64, tolerance: f64) {
    let rel = (got - reference) / reference;
    println!("{name}: {got:.4} vs {reference:.4} ({:+.3}%)", rel * 100.0);
    assert!(rel.abs() < tolerance, "{name}: {got} vs {reference}");
}

/// Patil's HALE wing clamped at the root, 16 elements per half-span (config/hale-wing.toml).
/// Reference: REFERENCE.md, "Analytic frequencies of the clamped wing" (uniform Euler–Bernoulli
/// bending and St Venant torsion): flap 2.243 and 14.06 rad/s, torsion 31.05 rad/s, first
/// chordwise 31.72 rad/s. Tolerance 1% (the target for 16 elements).
#[test]
fn hale_wing_matches_analytic_frequencies() {
    let (_, modes) = modes_of("config/hale-wing.toml", &[], 12);
    check(
        "first flap (rad/s)",
        nth(&modes, Kind::Flap, 0),
        2.243,
        0.01,
    );
    check(
        "second flap (rad/s)",
        nth(&modes, Kind::Flap, 1),
        14.06,
        0.01,
    );
    check(
        "first torsion (rad/s)",
        nth(&modes, Kind::Torsion, 0),
        31.05,
        0.01,
    );
    check(
        "first edgewise (rad/s)",
        nth(&modes, Kind::Edge, 0),
        31.72,
        0.01,
    );
}

/// The stiffened HALE wing (stiffness matrix times 5, paper Section VI.C, Table 4): first bending
/// 0.81 Hz and first torsion 11.05 Hz, within 2%. The stiffness is scaled through the config
/// override API, as `--set` does.
#[test]
fn stiffened_hale_wing_matches_table_4() {
    let keys = [
        "ea_n",
        "ga_edge_n",
        "ga_flap_n",
        "gj_n_m2",
        "ei_flap_n_m2",
        "ei_edge_n_m2",
    ];
    let base = [1.0e9, 1.0e9, 1.0e9, 1.0e4, 2.0e4, 4.0e6];
    let overrides: Vec<String> = keys
        .iter()
        .zip(base)
        .map(|(k, v)| format!("structure.sections.0.{k}={:e}", 5.0 * v))
        .collect();
    let (_, modes) = modes_of("config/hale-wing.toml", &overrides, 12);
    let hz = |w: f64| w / (2.0 * std::f64::consts::PI);
    check(
        "first bending (Hz)",
        hz(nth(&modes, Kind::Flap, 0)),
        0.81,
        0.02,
    );
    check(
        "first torsion (Hz)",
        hz(nth(&modes, Kind::Torsion, 0)),
        11.05,
        0.02,
    );
}

/// Goland wing clamped at the root, 10 elements, centre of gravity 10% of chord aft of the
/// elastic axis (config/goland.toml). Reference: REFERENCE.md, coupled bending–torsion
/// frequencies 7.66 Hz (first bending), 15.24 Hz (first torsion), 38.9 Hz (second bending);
/// within 2%.
#[test]
fn goland_wing_matches_coupled_frequencies() {
    let (_, modes) = modes_of("config/goland.toml", &[], 3);
    check("first bending (Hz)", modes[0].frequency_hz, 7.66, 0.02);
    check("first torsion (Hz)", modes[1].frequency_hz, 15.24, 0.02);
    check("second bending (Hz)", modes[2].frequency_hz, 38.9, 0.02);
}

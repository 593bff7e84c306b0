//! Vibration modes of the shipped configurations against the reference frequencies of
//! `docs/verification.md` ("Patil's HALE wing", "Stiffened HALE aircraft", "Goland wing").

use aeroplant::config;
use aeroplant::structure::{modes, Beam, BeamState, Mode};
use std::path::Path;

#[path = "common/configs.rs"]
mod configs;
use configs::{Section, Straight};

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
/// Reference: docs/verification.md, "Patil's HALE wing", analytic frequencies (uniform Euler–Bernoulli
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
/// elastic axis (config/goland.toml). Reference: docs/verification.md, "Goland wing": coupled bending–torsion
/// frequencies 7.66 Hz (first bending), 15.24 Hz (first torsion), 38.9 Hz (second bending);
/// within 2%.
#[test]
fn goland_wing_matches_coupled_frequencies() {
    let (_, modes) = modes_of("config/goland.toml", &[], 3);
    check("first bending (Hz)", modes[0].frequency_hz, 7.66, 0.02);
    check("first torsion (Hz)", modes[1].frequency_hz, 15.24, 0.02);
    check("second bending (Hz)", modes[2].frequency_hz, 38.9, 0.02);
}

/// Modes about a deformed (pre-stressed) state: a cantilever under a dead compressive tip load
/// loses its first bending stiffness at Euler's buckling load `P_cr = π² EI / (4 L²)`
/// (Timoshenko & Gere, "Theory of Elastic Stability", §2.1). The load at which the lowest
/// eigenvalue about the static equilibrium crosses zero is found by bisection; within 1%
/// (16 elements).
#[test]
fn modes_about_a_compressed_state_vanish_at_the_buckling_load() {
    use aeroplant::structure::{BodyMotion, NodalLoads, StaticSolver};
    let (l, ei) = (10.0f64, 1.0e4f64);
    let beam_with_load = |p_n: f64| {
        let section = Section {
            ei_flap_n_m2: ei,
            ei_edge_n_m2: 1.0e6,
            mass_per_length_kg_m: 1.0,
            ..Section::patil()
        };
        let column = Straight {
            name: "column",
            ..Straight::cantilever(16, [l, 0.0, 0.0], [0.0, 1.0, 0.0])
        };
        let text = format!(
            "{}{}{}{}",
            configs::structure(&["root"]),
            section.toml(),
            column.toml(),
            configs::load("tip", [-p_n, 0.0, 0.0], [0.0; 3], false)
        );
        let cfg = config::from_str(&text, "test").expect("config");
        Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam")
    };
    let lowest = |p_n: f64| {
        let beam = beam_with_load(p_n);
        let mut state = BeamState::undeformed(&beam);
        StaticSolver::new(&beam, Default::default())
            .solve(
                &beam,
                &mut state,
                &NodalLoads::zeros(beam.node_count()),
                &BodyMotion::default(),
            )
            .expect("static");
        modes::compute(&beam, &state, 1).expect("modes")[0].frequency_rad_s
    };
    let p_cr = std::f64::consts::PI.powi(2) * ei / (4.0 * l * l);
    let (mut lo, mut hi) = (0.5 * p_cr, 1.5 * p_cr);
    assert!(lowest(lo) > 0.0 && lowest(hi) < 0.0);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if lowest(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let got = 0.5 * (lo + hi);
    check("buckling load (N)", got, p_cr, 0.01);
}

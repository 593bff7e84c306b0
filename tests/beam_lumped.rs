//! Lumped masses: a tip mass lowers the cantilever's first frequency, an offset mass twists it
//! under gravity.

use aeroplant::config;
use aeroplant::structure::{modes, Beam, BeamState, BodyMotion, NodalLoads, StaticSolver};
use nalgebra::Vector3;

#[path = "common/configs.rs"]
mod configs;
use configs::{Section, Straight};

const EI_N_M2: f64 = 2.0e4;
const GJ_N_M2: f64 = 1.0e4;
const MASS_KG_M: f64 = 0.75;
const LENGTH_M: f64 = 16.0;

/// A cantilever along +y of a with a lumped mass at its tip (`[[structure.lumped_masses]]`).
fn cantilever_with_tip_mass(
    mass_kg: f64,
    offset_m: [f64; 3],
    elements: usize,
    ei_flap_n_m2: f64,
    mass_per_length_kg_m: f64,
) -> Beam {
    let section = Section {
        gj_n_m2: GJ_N_M2,
        ei_flap_n_m2,
        mass_per_length_kg_m,
        inertia_flap_kg_m: 1.0e-4,
        inertia_edge_kg_m: 0.1,
        ..Section::patil()
    };
    let text = format!(
        "{}{}{}{}",
        configs::structure(&["root"]),
        section.toml(),
        Straight::cantilever(elements, [0.0, LENGTH_M, 0.0], [-1.0, 0.0, 0.0]).toml(),
        configs::point_mass("tip", mass_kg, offset_m)
    );
    let cfg = config::from_str(&text, "test").expect("config");
    Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam")
}

/// Lowest root of the frequency equation of a uniform cantilever with a point mass `μ m L` at its
/// tip (Blevins, "Formulas for Natural Frequency and Mode Shape", Table 8-1, case 4):
/// `1 + cos λ cosh λ + μ λ (cos λ sinh λ − sin λ cosh λ) = 0`, by bisection on (0, 1.8751].
fn tip_mass_lambda(mu: f64) -> f64 {
    let f = |l: f64| 1.0 + l.cos() * l.cosh() + mu * l * (l.cos() * l.sinh() - l.sin() * l.cosh());
    let (mut lo, mut hi) = (0.1, 1.8752);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(lo) * f(mid) <= 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

/// First flap frequency with a tip mass equal to the beam's own mass (μ = 1):
/// `ω = λ² √(EI / (m L⁴))` with λ from Blevins' frequency equation. Within 1% (32 elements).
#[test]
fn tip_mass_lowers_first_frequency_as_blevins() {
    let mu = 1.0;
    let beam =
        cantilever_with_tip_mass(mu * MASS_KG_M * LENGTH_M, [0.0; 3], 32, EI_N_M2, MASS_KG_M);
    let lambda = tip_mass_lambda(mu);
    let expected = lambda * lambda * (EI_N_M2 / (MASS_KG_M * LENGTH_M.powi(4))).sqrt();
    let got =
        modes::compute(&beam, &BeamState::undeformed(&beam), 1).expect("modes")[0].frequency_rad_s;
    println!("λ = {lambda:.5}: first frequency {got:.5} rad/s vs {expected:.5} rad/s");
    assert!((got - expected).abs() < 0.01 * expected);
    assert!(
        (beam.total_mass_kg() - 2.0 * MASS_KG_M * LENGTH_M).abs() < 1e-9,
        "total mass {}",
        beam.total_mass_kg()
    );
}

/// A tip mass M hung at a chordwise offset d under gravity twists the tip by `M g d L / GJ`
/// (St Venant torsion, small twist; the beam is made stiff in bending and light so that bending
/// does not tilt the torque axis). Within 1%.
#[test]
fn offset_tip_mass_twists_the_beam_under_gravity() {
    let (mass_kg, d_m, g) = (1.0, 0.5, 9.81);
    // Stiff in bending and light, so the tip barely moves (7 mm) and torsion stays linear.
    let beam = cantilever_with_tip_mass(mass_kg, [d_m, 0.0, 0.0], 16, 100.0 * EI_N_M2, 0.01);
    let mut state = BeamState::undeformed(&beam);
    StaticSolver::new(&beam, Default::default())
        .solve(
            &beam,
            &mut state,
            &NodalLoads::zeros(beam.node_count()),
            &BodyMotion::at_rest(Vector3::new(0.0, 0.0, -g)),
        )
        .expect("static");
    let tip = beam.node_index("tip").expect("tip");
    let relative = state.c_a_from_b(tip) * beam.reference_rotation(tip).transpose();
    let twist = aeroplant::structure::rotation::log_crv(&relative).y;
    let expected = mass_kg * g * d_m * LENGTH_M / GJ_N_M2;
    println!("tip twist {twist:.6e} rad vs {expected:.6e} rad");
    assert!((twist - expected).abs() < 0.01 * expected);
    // The centre of mass includes the offset.
    let total = beam.total_mass_kg();
    let x_cm = beam.centre_of_mass_a().x;
    assert!((x_cm - mass_kg * d_m / total).abs() < 1e-12);
}

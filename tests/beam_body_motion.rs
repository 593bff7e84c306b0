//! The prescribed motion of the body frame (the inertial terms of Eq. (19) of the paper):
//! acceleration, centrifugal loads and centrifugal stiffening.

use aeroplant::config;
use aeroplant::structure::{
    modes, Beam, BeamState, BodyMotion, Newmark, NewmarkOptions, NodalLoads, StaticOptions,
    StaticSolver,
};
use nalgebra::Vector3;
use std::f64::consts::PI;

#[path = "common/configs.rs"]
mod configs;
use configs::{Section, Straight};

/// A cantilever of Patil's wing section with axial stiffness `ea_n`, 16 m along +x of a,
/// clamped at the origin.
fn bar(ea_n: f64, elements: usize) -> Beam {
    let bar = Straight {
        name: "bar",
        ..Straight::cantilever(elements, [16.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    };
    let text = format!(
        "{}{}{}",
        configs::structure(&["root"]),
        Section {
            ea_n,
            ..Section::patil()
        }
        .toml(),
        bar.toml()
    );
    let cfg = config::from_str(&text, "test").expect("config");
    Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam")
}

fn static_state(beam: &Beam, body: &BodyMotion) -> BeamState {
    let mut state = BeamState::undeformed(beam);
    StaticSolver::new(beam, StaticOptions::default())
        .solve(
            beam,
            &mut state,
            &NodalLoads::zeros(beam.node_count()),
            body,
        )
        .expect("static solve");
    state
}

/// Einstein's equivalence (d'Alembert): an upward acceleration a of the body frame without
/// gravity loads the structure exactly as gravity −a does. Reference: the gravity solution,
/// to round-off (1e-9 relative).
#[test]
fn body_acceleration_is_equivalent_to_gravity() {
    let beam = bar(1.0e9, 16);
    let g = static_state(&beam, &BodyMotion::at_rest(Vector3::new(0.0, 0.0, -9.81)));
    let a = static_state(
        &beam,
        &BodyMotion {
            acceleration_a: Vector3::new(0.0, 0.0, 9.81),
            ..BodyMotion::default()
        },
    );
    let tip = beam.node_index("tip").expect("tip");
    let (dg, da) = (g.displacement_a(tip), a.displacement_a(tip));
    println!(
        "tip under gravity {:?}, under acceleration {:?}",
        dg.as_slice(),
        da.as_slice()
    );
    assert!(dg.z < -0.1);
    assert!((dg - da).norm() < 1e-9 * dg.norm());
}

/// A bar spinning at Ω about z through its root stretches under the centrifugal load:
/// N(x) = m Ω² (L² − x²)/2, tip elongation m Ω² L³ / (3 EA) (linear elasticity, small
/// elongation). Within 1%: the lumped masses' centrifugal force converges as 1/N² (0.3% at
/// N = 32) and the elongation itself adds 0.1% of centrifugal load.
#[test]
fn spinning_bar_stretches_by_centrifugal_load() {
    let (ea_n, omega, m, l): (f64, f64, f64, f64) = (1.0e5, 2.0, 0.75, 16.0);
    let beam = bar(ea_n, 32);
    let body = BodyMotion {
        angular_velocity_a: Vector3::new(0.0, 0.0, omega),
        ..BodyMotion::default()
    };
    let state = static_state(&beam, &body);
    let tip = beam.node_index("tip").expect("tip");
    let expected = m * omega * omega * l.powi(3) / (3.0 * ea_n);
    let got = state.displacement_a(tip).x;
    println!("tip elongation {got:.6} m, linear theory {expected:.6} m");
    assert!((got - expected).abs() < 0.01 * expected);
}

/// Centrifugal stiffening of a spinning cantilever's first flap mode (flap along the spin axis):
/// ω² = ω₀² + K Ω² with Southwell coefficient K = 1.1935 for a uniform cantilever rotating about
/// its root (Bielawa, "Rotary Wing Structural Dynamics and Aeroelasticity", Table 4.1; Wright et
/// al. 1982). Measured from Newmark free vibration about the spinning equilibrium, started with
/// the non-rotating first mode's velocity field. Within 2% (the starting shape is not the
/// rotating mode, and the Southwell form is itself a fit).
#[test]
fn spinning_cantilever_flap_frequency_follows_southwell() {
    let omega_spin = 2.0;
    let beam = bar(1.0e9, 20);
    let body = BodyMotion {
        angular_velocity_a: Vector3::new(0.0, 0.0, omega_spin),
        ..BodyMotion::default()
    };
    let rest = BeamState::undeformed(&beam);
    let mode = modes::compute(&beam, &rest, 1).expect("modes")[0].clone();
    let omega0 = mode.frequency_rad_s;
    let expected = (omega0 * omega0 + 1.1935 * omega_spin * omega_spin).sqrt();
    let mut state = static_state(&beam, &body);
    let tip = beam.node_index("tip").expect("tip");
    let scale = 0.01 / mode.shape[tip][2].abs();
    for node in 0..beam.node_count() {
        let s = mode.shape[node] * scale * omega0;
        state.set_velocity(
            node,
            Vector3::new(s[0], s[1], s[2]),
            Vector3::new(s[3], s[4], s[5]),
        );
    }
    let period_guess = 2.0 * PI / expected;
    let dt = period_guess / 200.0;
    let mut newmark = Newmark::new(&beam, NewmarkOptions::new(dt, 0.0));
    let loads = NodalLoads::zeros(beam.node_count());
    newmark
        .initialise_accelerations(&beam, &mut state, &loads, &body)
        .expect("accelerations");
    let mut crossings = Vec::new();
    let mut z_prev = state.position_a(tip).z;
    for n in 1..=200 * 10 {
        newmark
            .step(&beam, &mut state, &loads, &body)
            .expect("step");
        let z = state.position_a(tip).z;
        if z_prev < 0.0 && z >= 0.0 {
            crossings.push(((n - 1) as f64 + z_prev / (z_prev - z)) * dt);
        }
        z_prev = z;
    }
    let period = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
    let got = 2.0 * PI / period;
    println!(
        "flap frequency spinning {got:.4} rad/s, Southwell {expected:.4} rad/s, at rest {omega0:.4} rad/s"
    );
    assert!((got - expected).abs() < 0.02 * expected);
}

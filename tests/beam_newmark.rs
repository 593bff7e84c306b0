//! Free vibration of an undamped cantilever by the Newmark integrator.

use aeroplant::config;
use aeroplant::structure::newmark::total_energy;
use aeroplant::structure::{
    modes, Beam, BeamState, BeamStepError, BodyMotion, Newmark, NewmarkOptions, NodalLoads,
};
use nalgebra::Vector3;
use std::f64::consts::PI;

#[path = "common/configs.rs"]
mod configs;
use configs::{Section, Straight};

/// Patil's wing section on a 16 m cantilever along +y of a, 16 elements.
fn cantilever() -> String {
    format!(
        "{}{}{}",
        configs::structure(&["root"]),
        Section::patil().toml(),
        Straight::cantilever(16, [0.0, 16.0, 0.0], [-1.0, 0.0, 0.0]).toml()
    )
}

fn beam() -> Beam {
    let cfg = config::from_str(&cantilever(), "test").expect("valid config");
    Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam")
}

/// Free vibration in the first flap mode (Patil's wing section, 16 m cantilever), started with
/// the mode's velocity field and a tip amplitude of 1 cm (linear regime). References: the modal
/// frequency of the same model (`modes::compute`), and conservation of energy, which the
/// undamped Newmark trapezoidal rule (damping 0: γ = ½, β = ¼) keeps for a linear system.
/// Tolerances: period within 1% (the scheme's period elongation at 100 steps a period is
/// (ωΔt)²/12 ≈ 0.03%); kinetic plus strain energy within 0.5% over 50 periods.
#[test]
fn free_vibration_period_and_energy() {
    let beam = beam();
    let state0 = BeamState::undeformed(&beam);
    let mode = &modes::compute(&beam, &state0, 1).expect("modes")[0];
    let omega = mode.frequency_rad_s;
    let period_s = 2.0 * PI / omega;
    let tip = beam.node_index("tip").expect("tip");
    let scale = 0.01 / mode.shape[tip][2].abs();
    let mut state = state0.clone();
    for node in 0..beam.node_count() {
        let s = mode.shape[node] * scale * omega;
        state.set_velocity(
            node,
            Vector3::new(s[0], s[1], s[2]),
            Vector3::new(s[3], s[4], s[5]),
        );
    }
    let steps_per_period = 100;
    let dt = period_s / steps_per_period as f64;
    let mut newmark = Newmark::new(&beam, NewmarkOptions::new(dt, 0.0));
    let loads = NodalLoads::zeros(beam.node_count());
    let body = BodyMotion::default();
    newmark
        .initialise_accelerations(&beam, &mut state, &loads, &body)
        .expect("accelerations");
    let e0 = total_energy(&beam, &state, &body);
    let mut worst_drift = 0.0f64;
    let mut crossings = Vec::new();
    let mut z_prev = state.displacement_a(tip).z;
    let periods = 50;
    for n in 1..=periods * steps_per_period {
        newmark
            .step(&beam, &mut state, &loads, &body)
            .expect("step converges");
        let z = state.displacement_a(tip).z;
        if z_prev < 0.0 && z >= 0.0 {
            // Upward zero crossing, linearly interpolated in the step.
            crossings.push(((n - 1) as f64 + z_prev / (z_prev - z)) * dt);
        }
        z_prev = z;
        let e = total_energy(&beam, &state, &body);
        worst_drift = worst_drift.max((e - e0).abs() / e0);
    }
    let measured = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
    let rel = (measured - period_s) / period_s;
    println!(
        "period {measured:.6} s vs modal {period_s:.6} s ({:+.4}%), {} crossings, worst energy drift {:.3e}% of {e0:.4e} J",
        rel * 100.0,
        crossings.len(),
        worst_drift * 100.0
    );
    assert!(crossings.len() >= periods - 1);
    assert!(rel.abs() < 0.01, "period {measured} vs {period_s}");
    assert!(worst_drift < 0.005, "energy drift {worst_drift}");
}

/// A step that cannot converge (one Newton iteration allowed, a sudden large load) returns the
/// small `Copy` error with its iteration count and residual, and leaves the state as it was.
#[test]
fn non_converged_step_is_an_error() {
    let beam = beam();
    let mut state = BeamState::undeformed(&beam);
    let mut options = NewmarkOptions::new(0.01, 0.0);
    options.max_iterations = 1;
    let mut newmark = Newmark::new(&beam, options);
    let mut loads = NodalLoads::zeros(beam.node_count());
    loads.force_a[beam.node_index("tip").expect("tip")] = Vector3::new(0.0, 0.0, 1.0e4);
    let err = newmark
        .step(&beam, &mut state, &loads, &BodyMotion::default())
        .expect_err("one iteration cannot converge");
    assert!(
        matches!(err, BeamStepError::NotConverged { iterations: 1, residual_norm } if residual_norm > 0.0)
    );
    assert_eq!(state, BeamState::undeformed(&beam));
}

/// Patil's HALE wing (config/hale-wing.toml) released from its undeformed shape under gravity
/// falls through large deflections (tip sag about 3 m, 18% of the half-span) and, with strong
/// numerical damping, settles on the static equilibrium of the same model. Reference: the
/// nonlinear static solution (`StaticSolver`); within 0.5% of its tip sag after 100 s. This
/// checks that dynamics and statics share one set of equations, and that Newton stays robust
/// through large rotations.
#[test]
fn hale_wing_falling_under_gravity_settles_on_the_static_solution() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/hale-wing.toml");
    let cfg = config::load(&path).expect("config");
    let beam = Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam");
    let body = BodyMotion::at_rest(Vector3::new(0.0, 0.0, -9.81));
    let loads = NodalLoads::zeros(beam.node_count());
    let tip = beam.node_index("right_tip").expect("tip");
    let mut statics = BeamState::undeformed(&beam);
    aeroplant::structure::StaticSolver::new(&beam, Default::default())
        .solve(&beam, &mut statics, &loads, &body)
        .expect("static");
    let mut state = BeamState::undeformed(&beam);
    // A large step (1/28 of the first period) and strong numerical damping (γ = 0.8) settle the
    // motion within the run.
    let mut newmark = Newmark::new(&beam, NewmarkOptions::new(0.1, 0.3));
    newmark
        .initialise_accelerations(&beam, &mut state, &loads, &body)
        .expect("accelerations");
    let mut lowest = 0.0f64;
    for _ in 0..1000 {
        newmark
            .step(&beam, &mut state, &loads, &body)
            .expect("step converges");
        lowest = lowest.min(state.displacement_a(tip).z);
    }
    let (got, expected) = (state.displacement_a(tip).z, statics.displacement_a(tip).z);
    println!("tip sag after 100 s {got:.5} m, static {expected:.5} m, lowest {lowest:.3} m");
    assert!(
        lowest < 1.3 * expected,
        "the wing must overshoot its equilibrium"
    );
    assert!((got - expected).abs() < 0.005 * expected.abs());
}

/// Determinism: the same steps from the same state give bit-identical states (no hidden state,
/// no threads). And a NaN handed in with the loads is caught at the step boundary as
/// `NonFinite`, leaving the state as it was.
#[test]
fn steps_are_deterministic_and_nan_loads_are_caught() {
    let beam = beam();
    let body = BodyMotion::at_rest(Vector3::new(0.0, 0.0, -9.81));
    let loads = NodalLoads::zeros(beam.node_count());
    let run = || {
        let mut state = BeamState::undeformed(&beam);
        let mut newmark = Newmark::new(&beam, NewmarkOptions::new(0.02, 0.01));
        for _ in 0..200 {
            newmark
                .step(&beam, &mut state, &loads, &body)
                .expect("step converges");
        }
        (state, newmark)
    };
    let (a, mut newmark) = run();
    let (b, _) = run();
    assert_eq!(a, b);
    let mut bad = loads.clone();
    bad.force_a[3].z = f64::NAN;
    let mut state = a.clone();
    let err = newmark
        .step(&beam, &mut state, &bad, &body)
        .expect_err("NaN load");
    assert!(matches!(err, BeamStepError::NonFinite { iteration: 0 }));
    assert_eq!(state, a);
}

//! A Newmark step allocates nothing: this test binary counts every heap allocation.

use aeroplant::config;
use aeroplant::structure::free_body::free_structure_config;
use aeroplant::structure::{
    Beam, BeamState, BodyMotion, FreeNewmark, Newmark, NewmarkOptions, NodalLoads, RigidBodyState,
};
use nalgebra::Vector3;
use std::path::Path;

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations_during;

/// The step path's rule (common rules, "Step path"): the workspace is built once in
/// `Newmark::new`, and neither a step nor a state snapshot by `clone_from` allocates. Reference:
/// zero allocations counted over 50 steps of the HALE wing under gravity and nodal loads with a
/// prescribed body motion.
fn newmark_step_does_not_allocate() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/hale-wing.toml");
    let cfg = config::load(&path).expect("config");
    let beam = Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam");
    let mut state = BeamState::undeformed(&beam);
    let mut snapshot = state.clone();
    let mut newmark = Newmark::new(&beam, NewmarkOptions::new(0.01, 1e-3));
    let mut loads = NodalLoads::zeros(beam.node_count());
    let body = BodyMotion {
        velocity_a: Vector3::new(-25.0, 0.0, 0.0),
        angular_velocity_a: Vector3::new(0.0, 0.05, 0.0),
        acceleration_a: Vector3::new(0.0, 0.0, 0.5),
        angular_acceleration_a: Vector3::new(0.0, 0.01, 0.0),
        gravity_a: Vector3::new(0.0, 0.0, -9.81),
    };
    // Warm up (first use of every buffer).
    newmark
        .step(&beam, &mut state, &loads, &body)
        .expect("step");
    let mut iterations = 0;
    let ((), allocations) = allocations_during(|| {
        for k in 0..50 {
            loads.clear();
            for f in loads.force_a.iter_mut() {
                f.z = 5.0 * (1.0 + 0.1 * (k as f64 * 0.1).sin());
            }
            iterations += newmark
                .step(&beam, &mut state, &loads, &body)
                .expect("step")
                .iterations;
            snapshot.clone_from(&state);
        }
    });
    assert!(iterations > 50, "the steps must iterate ({iterations})");
    assert_eq!(allocations, 0, "allocations during 50 steps");
    // The counter does see allocations (the check above is not vacuous).
    let (probe, seen) = allocations_during(|| std::hint::black_box(Vec::<u8>::with_capacity(64)));
    drop(probe);
    assert_eq!(seen, 1);
}

/// The free body's step (issue 14) likewise: its workspace, the coupling blocks and the Schur
/// complement included, is built once in `FreeNewmark::new`. Reference: zero allocations over 50
/// steps of the HALE wing flying free under gravity and nodal loads.
fn free_body_step_does_not_allocate() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/hale-wing.toml");
    let cfg = config::load(&path).expect("config");
    let structure = free_structure_config(cfg.structure.as_ref().expect("structure"));
    let beam = Beam::from_config(&structure).expect("beam");
    let mut state = BeamState::undeformed(&beam);
    let mut snapshot = state.clone();
    let mut integrator = FreeNewmark::new(
        &beam,
        NewmarkOptions::new(0.01, 1e-3),
        Vector3::new(0.0, 0.0, -9.81),
    )
    .expect("integrator");
    let mut body = RigidBodyState::at_rest();
    body.velocity_a = Vector3::new(-25.0, 0.0, 0.0);
    body.angular_velocity_a = Vector3::new(0.01, 0.05, 0.0);
    let mut loads = NodalLoads::zeros(beam.node_count());
    integrator
        .step(&beam, &mut state, &mut body, &loads)
        .expect("step");
    let mut iterations = 0;
    let ((), allocations) = allocations_during(|| {
        for k in 0..50 {
            loads.clear();
            for f in loads.force_a.iter_mut() {
                f.z = 0.2 * (1.0 + 0.1 * (k as f64 * 0.1).sin());
            }
            iterations += integrator
                .step(&beam, &mut state, &mut body, &loads)
                .expect("step")
                .iterations;
            snapshot.clone_from(&state);
        }
    });
    assert!(iterations > 50, "the steps must iterate ({iterations})");
    assert_eq!(allocations, 0, "allocations during 50 free-body steps");
}

/// Without the libtest harness (`harness = false` in `Cargo.toml`): the counting allocator
/// counts every thread, and libtest's main thread allocates its bookkeeping of a test just after
/// spawning the test's thread, which a loaded machine now and then lets land inside the counted
/// steps. Here the check runs on the main thread alone.
fn main() {
    newmark_step_does_not_allocate();
    println!("newmark_step_does_not_allocate ... ok");
    free_body_step_does_not_allocate();
    println!("free_body_step_does_not_allocate ... ok");
}

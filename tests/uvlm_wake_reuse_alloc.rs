//! The frozen-wake step through the cached wake influence (`aero.wake_reuse`) allocates nothing:
//! a counting global allocator watches `step` on a rigid wing in a steady stream (blocks
//! reused, far rows from the block computed ahead, a gust) and `set_grid` + `step` on a
//! flapping wing with a tolerance (near blocks renewed every step), after a warm-up that has run
//! every path once.

use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::parallel::Par;
use aeroplant::plant_io::{GustCommand, GustKind};

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations_during;

fn model(tolerance: f64) -> (Uvlm, FlowState) {
    let text = format!(
        r#"
[flight]
airspeed_m_s = 10.0
air_density_kg_m3 = 1.2
alpha_deg = 3.0
sideslip_deg = 0.0
gravity_m_s2 = 0.0
[aero]
wake_rows = 30
wake_convection = "frozen"
wake_horseshoe = true
wake_core_radius_m = 0.01
wake_reuse = true
wake_reuse_tolerance = {tolerance}
[[aero.surfaces]]
name = "wing"
stations = [{{ leading_edge_m = [0.0, 0.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }},
            {{ leading_edge_m = [0.0, 3.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }}]
chordwise_panels = 4
spanwise_panels = 6
mirror = true
[[aero.surfaces]]
name = "tail"
stations = [{{ leading_edge_m = [4.0, 0.0, 0.3], chord_m = 0.5, twist_deg = 0.0 }},
            {{ leading_edge_m = [4.0, 1.0, 0.3], chord_m = 0.5, twist_deg = 0.0 }}]
chordwise_panels = 2
spanwise_panels = 2
mirror = true
"#
    );
    let cfg = match aeroplant::config::from_str(&text, "alloc") {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    };
    let flight = cfg.flight.unwrap();
    let mut flow = FlowState::steady(&flight);
    flow.gust = GustCommand {
        kind: GustKind::OneMinusCosine,
        amplitude_m_s: 0.5,
        length_m: 5.0,
        front_x_m: 0.0,
    };
    (
        Uvlm::new(cfg.aero.as_ref().unwrap(), &flight).unwrap(),
        flow,
    )
}

fn rigid_wing_reuse_does_not_allocate() {
    let (mut u, mut flow) = model(0.0);
    let dt = 0.025;
    let mut n = 0;
    let mut step = |u: &mut Uvlm, flow: &mut FlowState| {
        flow.time_s = n as f64 * dt;
        n += 1;
        u.step(flow, dt, Par::seq()).unwrap();
    };
    for _ in 0..60 {
        step(&mut u, &mut flow);
    }
    let before = u.wake_reuse_stats().unwrap();
    let ((), count) = allocations_during(|| {
        for _ in 0..40 {
            step(&mut u, &mut flow);
        }
    });
    let after = u.wake_reuse_stats().unwrap();
    assert_eq!(count, 0, "rigid: {count} allocations in 40 steps");
    assert!(
        after.far_ahead - before.far_ahead >= 30,
        "{before:?} {after:?}"
    );
}

fn flapping_wing_with_a_tolerance_does_not_allocate() {
    let (mut u, mut flow) = model(1e-3);
    let dt = 0.025;
    let reference = u.reference_grid_a(0).to_vec();
    let mut grid = reference.clone();
    let mut vel = vec![nalgebra::Vector3::zeros(); grid.len()];
    let mut step = |u: &mut Uvlm, flow: &mut FlowState, n: usize| {
        let t = n as f64 * dt;
        for ((p, v), p0) in grid.iter_mut().zip(vel.iter_mut()).zip(&reference) {
            let eta = (p0.y / 3.0).powi(2);
            p.z = p0.z + 0.05 * eta * (4.0 * t).sin();
            v.z = 0.2 * eta * (4.0 * t).cos();
        }
        u.set_grid(0, &grid, &vel).unwrap();
        flow.time_s = t;
        u.step(flow, dt, Par::seq()).unwrap();
    };
    for n in 0..60 {
        step(&mut u, &mut flow, n);
    }
    let before = u.wake_reuse_stats().unwrap();
    let ((), count) = allocations_during(|| {
        for n in 60..100 {
            step(&mut u, &mut flow, n);
        }
    });
    let after = u.wake_reuse_stats().unwrap();
    assert_eq!(count, 0, "flapping: {count} allocations in 40 steps");
    assert!(
        after.renewed_blocks > before.renewed_blocks,
        "{before:?} {after:?}"
    );
}

/// Without the libtest harness (`harness = false` in `Cargo.toml`), as `tests/uvlm_alloc.rs`:
/// the counting allocator counts every thread.
fn main() {
    rigid_wing_reuse_does_not_allocate();
    println!("rigid_wing_reuse_does_not_allocate ... ok");
    flapping_wing_with_a_tolerance_does_not_allocate();
    println!("flapping_wing_with_a_tolerance_does_not_allocate ... ok");
}

//! The step path allocates nothing (issue 3, "no allocation per step"; common rules: the step
//! path has no allocation): a counting global allocator watches `set_grid`,
//! `set_control_deflections` and `step` — frozen and free wake, with a horseshoe, a cut-off,
//! a gust, a control deflection and a deformed grid that forces re-assembly and
//! re-factorisation — after construction and one warm-up step.

use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::parallel::Par;
use aeroplant::plant_io::{GustCommand, GustKind};

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations_during;

fn step_path_does_not_allocate() {
    for convection in ["frozen", "free"] {
        let text = format!(
            r#"
[flight]
airspeed_m_s = 15.0
air_density_kg_m3 = 1.1
alpha_deg = 3.0
sideslip_deg = 2.0
gravity_m_s2 = 0.0
[aero]
wake_rows = 12
wake_convection = "{convection}"
wake_horseshoe = true
cutoff_distance_m = 30.0
wake_core_radius_m = 0.02
[[aero.surfaces]]
name = "wing"
stations = [{{ leading_edge_m = [0.0, 0.0, 0.0], chord_m = 1.0, twist_deg = 1.0 }},
            {{ leading_edge_m = [0.3, 3.0, 0.3], chord_m = 0.6, twist_deg = -1.0 }}]
chordwise_panels = 4
spanwise_panels = 5
mirror = true
[[aero.surfaces.controls]]
name = "aileron"
hinge_chord_fraction = 0.75
span_fraction = [0.5, 1.0]
antisymmetric = true
[[aero.surfaces]]
name = "tail"
stations = [{{ leading_edge_m = [4.0, 0.0, 0.2], chord_m = 0.5, twist_deg = 0.0 }},
            {{ leading_edge_m = [4.0, 1.0, 0.2], chord_m = 0.5, twist_deg = 0.0 }}]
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
        let mut u = Uvlm::new(cfg.aero.as_ref().unwrap(), &flight).unwrap();
        let mut grid = u.reference_grid_a(0).to_vec();
        let mut vel = vec![nalgebra::Vector3::zeros(); grid.len()];
        let mut flow = FlowState::steady(&flight);
        flow.gust = GustCommand {
            kind: GustKind::OneMinusCosine,
            amplitude_m_s: 1.0,
            length_m: 5.0,
            front_x_m: 0.0,
        };
        u.step(&flow, 0.02, Par::seq()).unwrap();
        let ((), count) = allocations_during(|| {
            for n in 0..20 {
                for (k, (p, v)) in grid.iter_mut().zip(vel.iter_mut()).enumerate() {
                    p.z += 1e-3 * (k as f64 * 0.1 + n as f64).sin();
                    v.z = 0.01 * (n as f64).cos();
                }
                u.set_grid(0, &grid, &vel).unwrap();
                u.set_control_deflections(&[0.01 * n as f64]);
                flow.time_s = n as f64 * 0.02;
                let info = u.step(&flow, 0.02, Par::seq()).unwrap();
                assert!(info.refactored);
            }
        });
        assert_eq!(count, 0, "{convection}: {count} allocations in 20 steps");
    }
}

/// Without the libtest harness (`harness = false` in `Cargo.toml`): the counting allocator
/// counts every thread, and libtest's main thread allocates its bookkeeping of a test just after
/// spawning the test's thread, which a loaded machine now and then lets land inside the counted
/// steps. Here the check runs on the main thread alone.
fn main() {
    step_path_does_not_allocate();
    println!("step_path_does_not_allocate ... ok");
}

//! The step path allocates nothing with a coarse far wake either (issue 6: "a step that
//! allocates nothing after start-up, proved by a test with a counting global allocator"; the
//! common rules: no allocation on the step path). A counting global allocator watches
//! `Uvlm::step` while rows leave the near wake, merge into coarse rows, open new ones and the
//! oldest coarse rows are dropped — frozen and free wake, with and without the horseshoe, the
//! wake velocities through the treecode on two threads — after construction and one warm-up step.
//! Alone in its binary, as `tests/common/counting_alloc.rs` asks, and without the libtest
//! harness (`harness = false` in `Cargo.toml`, so `main` runs the check on the main thread): the
//! counter counts every thread, and libtest's main thread allocates its bookkeeping of a test
//! (a hash-map insert) just after it spawns the test's thread — on a loaded machine that lands
//! inside the counted steps now and then (seen as 4 allocations in `tests/uvlm_alloc.rs`, about
//! one run in four here). Run: `cargo test --test uvlm_far_wake_alloc`.

use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::parallel::{team_for, Par};

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations_during;

fn main() {
    far_wake_step_path_does_not_allocate();
    println!("far_wake_step_path_does_not_allocate ... ok");
}

fn far_wake_step_path_does_not_allocate() {
    // The first case has no far wake: the first model stepped in this binary on two threads,
    // it would catch the worker thread's start-up allocating inside the first steps, so it
    // runs first.
    for (convection, horseshoe, far) in [
        ("free", true, 0),
        ("frozen", true, 3),
        ("free", false, 3),
        ("free", true, 3),
    ] {
        let text = format!(
            r#"
[flight]
airspeed_m_s = 15.0
air_density_kg_m3 = 1.1
alpha_deg = 3.0
sideslip_deg = 0.0
gravity_m_s2 = 0.0
[aero]
wake_rows = 4
far_wake_rows = {far}
far_wake_merge = 2
wake_convection = "{convection}"
wake_horseshoe = {horseshoe}
wake_core_radius_m = 0.02
treecode = true
treecode_min_segments = 16
threads = 2
[[aero.surfaces]]
name = "wing"
stations = [{{ leading_edge_m = [0.0, 0.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }},
            {{ leading_edge_m = [0.0, 3.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }}]
chordwise_panels = 3
spanwise_panels = 6
mirror = true
"#
        );
        let cfg = match aeroplant::config::from_str(&text, "far-wake-alloc") {
            Ok(c) => c,
            Err(e) => panic!("{e}"),
        };
        let flight = cfg.flight.unwrap();
        let mut u = Uvlm::new(cfg.aero.as_ref().unwrap(), &flight).unwrap();
        let mut flow = FlowState::steady(&flight);
        assert!(u.treecode_active() && u.threads() == 2);
        let mut team = team_for(u.threads());
        u.step(&flow, 0.02, Par::optional(team.as_mut())).unwrap();
        let ((), count) = allocations_during(|| {
            for n in 0..30 {
                flow.time_s = n as f64 * 0.02;
                u.step(&flow, 0.02, Par::optional(team.as_mut())).unwrap();
            }
        });
        // 31 steps, 30 sheds: 26 rows passed on from the 4 near rows, 13 coarse rows of 2
        // opened, the newest 3 kept.
        assert_eq!(u.far_wake_rows(0), far);
        assert_eq!(u.wake_rows(0), 4 + far);
        assert_eq!(
            count, 0,
            "{convection}, horseshoe {horseshoe}, far {far}: {count} allocations in 30 steps"
        );
    }
}

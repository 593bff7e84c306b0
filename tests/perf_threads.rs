//! Two threads give bit-identical results and the step allocates nothing (issue 6: "results
//! identical whatever the thread count"; "a step that allocates nothing after start-up, proved
//! by a test with a counting global allocator").
//!
//! Reference: the same run with `[aero] threads = 1`; the comparison is exact (`==` on every
//! wake point, circulation and panel force), because each evaluation point's sum is the same
//! arithmetic on either thread. The counting allocator counts every thread's allocations,
//! so the persistent worker is watched too.

use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::parallel::{team_for, Par};
#[path = "common/rect_wing.rs"]
mod rect_wing;
use rect_wing::rect_wing;

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations_during;

/// The UVLM benchmark wing (`config/rect-wing-ar8.toml`, 8 x 32 panels), free wake of up to
/// 60 rows with the horseshoe ending, from its steady state.
fn build(extra: &[&str]) -> (Uvlm, FlowState, f64) {
    let mut all = vec![
        "aero.wake_rows=60",
        "aero.wake_convection=\"free\"",
        "aero.wake_core_radius_m=0.02",
    ];
    all.extend_from_slice(extra);
    let (mut uvlm, mut flow, dt) = rect_wing(&all);
    // A roll rate, so that the solution is not symmetric and every point differs.
    flow.body_rate_a.x = 0.2;
    uvlm.solve_steady(&flow, dt).expect("steady");
    (uvlm, flow, dt)
}

fn run(extra: &[&str], steps: usize) -> Uvlm {
    let (mut uvlm, flow, dt) = build(extra);
    let mut team = team_for(uvlm.threads());
    for _ in 0..steps {
        uvlm.step(&flow, dt, Par::optional(team.as_mut()))
            .expect("step");
    }
    uvlm
}

fn two_threads_are_bit_identical_and_allocation_free() {
    for tree in ["true", "false"] {
        let t = format!("aero.treecode={tree}");
        let one = run(&[&t, "aero.threads=1"], 12);
        let two = run(&[&t, "aero.threads=2"], 12);
        assert_eq!((one.threads(), two.threads()), (1, 2));
        assert_eq!(one.treecode_active(), tree == "true");
        assert!(
            one.wake_grid_a(0) == two.wake_grid_a(0),
            "wake points, treecode {tree}"
        );
        assert!(
            one.circulation(0) == two.circulation(0),
            "circulation, treecode {tree}"
        );
        assert!(
            one.panel_forces_a(0) == two.panel_forces_a(0),
            "forces, treecode {tree}"
        );
    }
    // In the same test: the counting allocator is global, a test running beside it would count.
    two_thread_treecode_step_does_not_allocate();
}

fn two_thread_treecode_step_does_not_allocate() {
    let (mut uvlm, flow, dt) = build(&["aero.treecode=true", "aero.threads=2"]);
    let mut team = team_for(uvlm.threads());
    uvlm.step(&flow, dt, Par::optional(team.as_mut()))
        .expect("warm-up");
    let ((), allocations) = allocations_during(|| {
        for _ in 0..5 {
            uvlm.step(&flow, dt, Par::optional(team.as_mut()))
                .expect("step");
        }
    });
    assert!(uvlm.treecode_active() && uvlm.threads() == 2);
    assert_eq!(allocations, 0);
}

/// Without the libtest harness (`harness = false` in `Cargo.toml`): the counting allocator
/// counts every thread, and libtest's main thread allocates its bookkeeping of a test just after
/// spawning the test's thread, which a loaded machine now and then lets land inside the counted
/// steps. Here the check runs on the main thread alone.
fn main() {
    two_threads_are_bit_identical_and_allocation_free();
    println!("two_threads_are_bit_identical_and_allocation_free ... ok");
}

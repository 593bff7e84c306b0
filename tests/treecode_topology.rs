//! Reusing the treecode's k-d partition across steps (`aero.treecode_topology_steps`,
//! `Treecode::set_topology_steps`) keeps the treecode's accuracy, and a copied UVLM continues
//! bit-identically (the partition in use is part of the copy).
//!
//! Reference: the direct Biot–Savart sum (Eq. (10) of the paper over every bound and wake
//! segment), `aero.treecode=false`, from the same steady state. Case: the UVLM benchmark wing of
//! issue 3 (`config/rect-wing-ar8.toml`, 8 x 32 panels, α = 2°) with a full 40-row free wake
//! from its steady state, rolled for 30 steps at dt = panel chord / speed, so the wake count is
//! constant and the partition is reused for up to 10 builds. Criterion (issue 6, 0.1%): the
//! largest wake-point difference from the direct sum is below 0.1% of the largest roll-up
//! displacement (free minus frozen position), for the reused partition as for a fresh one.

use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::parallel::{team_for, Par};
#[path = "common/rect_wing.rs"]
mod rect_wing;
use rect_wing::rect_wing;

#[path = "common/points.rs"]
mod points;
use points::max_dist;

const STEPS: usize = 30;

fn build(overrides: &[&str]) -> (Uvlm, FlowState, f64) {
    let mut all = vec![
        "aero.wake_rows=40",
        "aero.wake_horseshoe=false",
        "aero.wake_core_radius_m=0.02",
        // Below the default minimum the direct sum would be used instead of the tree.
        "aero.treecode_min_segments=256",
    ];
    all.extend_from_slice(overrides);
    let (mut uvlm, mut flow, dt) = rect_wing(&all);
    flow.body_rate_a.x = 0.2;
    uvlm.solve_steady(&flow, dt).expect("steady");
    (uvlm, flow, dt)
}

fn run(overrides: &[&str]) -> Uvlm {
    let (mut u, flow, dt) = build(overrides);
    for _ in 0..STEPS {
        u.step(&flow, dt, Par::seq()).expect("step");
    }
    u
}

#[test]
fn reused_partition_keeps_the_treecode_accuracy() {
    let direct = run(&["aero.wake_convection=\"free\"", "aero.treecode=false"]);
    let frozen = run(&["aero.wake_convection=\"frozen\"", "aero.treecode=false"]);
    let fresh = run(&[
        "aero.wake_convection=\"free\"",
        "aero.treecode=true",
        "aero.treecode_topology_steps=1",
    ]);
    let reused = run(&[
        "aero.wake_convection=\"free\"",
        "aero.treecode=true",
        "aero.treecode_topology_steps=10",
    ]);
    assert!(fresh.treecode_active() && reused.treecode_active());
    let roll = max_dist(direct.wake_grid_a(0), frozen.wake_grid_a(0));
    let e_fresh = max_dist(direct.wake_grid_a(0), fresh.wake_grid_a(0)) / roll;
    let e_reused = max_dist(direct.wake_grid_a(0), reused.wake_grid_a(0)) / roll;
    println!("roll-up {roll:.3e} m; error fresh {e_fresh:.2e}, reused {e_reused:.2e}");
    assert!(roll > 1e-3, "the wake must actually roll up ({roll:e} m)");
    assert!(e_fresh < 1e-3, "fresh partition: {e_fresh:e}");
    assert!(e_reused < 1e-3, "reused partition: {e_reused:e}");
    let dl = (reused.surface_loads(0).lift_n - direct.surface_loads(0).lift_n).abs()
        / direct.surface_loads(0).lift_n.abs();
    assert!(dl < 1e-3, "lift differs by {dl:e}");
}

#[test]
fn a_copy_taken_mid_partition_continues_bit_identically() {
    let o = [
        "aero.wake_convection=\"free\"",
        "aero.treecode=true",
        "aero.treecode_topology_steps=10",
        "aero.threads=2",
    ];
    let (mut a, flow, dt) = build(&o);
    let mut team = team_for(a.threads());
    for _ in 0..13 {
        a.step(&flow, dt, Par::optional(team.as_mut()))
            .expect("step");
    }
    let mut b = a.clone();
    for _ in 0..12 {
        a.step(&flow, dt, Par::optional(team.as_mut()))
            .expect("original");
        b.step(&flow, dt, Par::optional(team.as_mut()))
            .expect("copy");
    }
    assert!(a.wake_grid_a(0) == b.wake_grid_a(0), "wake points");
    assert!(a.circulation(0) == b.circulation(0), "circulation");
    assert!(a.panel_forces_a(0) == b.panel_forces_a(0), "forces");
}

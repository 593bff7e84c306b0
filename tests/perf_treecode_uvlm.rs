//! The free-wake roll-up through the treecode agrees with the direct sum (issue 6: "at the
//! default setting the induced velocities differ by at most 0.1% of the largest, and loads by
//! at most 0.1%").
//!
//! Reference: the same UVLM run with `[aero] treecode = false` (the direct Biot–Savart sum of
//! Eq. (10) of the paper over every bound and wake segment). Case: the UVLM benchmark wing of
//! issue 3 (`config/rect-wing-ar8.toml`: chord 1 m, aspect ratio 8, 8 x 32 panels, α = 2°),
//! started impulsively with a free wake, dt = panel chord / speed, 60 steps (59 rows rolled up).
//! Criteria (issue 6, 0.1%):
//! - wake points: the largest position difference is below 0.1% of the largest roll-up
//!   displacement (free-wake position minus where the frozen wake would have carried the point);
//! - loads: lift and induced drag within 0.1%, every panel force within 0.1% of the largest.

use aeroplant::aero::Uvlm;
use aeroplant::parallel::Par;
#[path = "common/rect_wing.rs"]
mod rect_wing;
use rect_wing::rect_wing;

#[path = "common/points.rs"]
mod points;
use points::max_dist;

const STEPS: usize = 60;

fn run(overrides: &[&str]) -> Uvlm {
    let mut all = vec![
        "aero.wake_rows=80",
        "aero.wake_horseshoe=false",
        "aero.wake_core_radius_m=0.02",
    ];
    all.extend_from_slice(overrides);
    let (mut uvlm, flow, dt) = rect_wing(&all);
    for _ in 0..STEPS {
        uvlm.step(&flow, dt, Par::seq()).expect("step");
    }
    uvlm
}

#[test]
fn treecode_free_wake_matches_direct_sum() {
    let direct = run(&["aero.wake_convection=\"free\"", "aero.treecode=false"]);
    let tree = run(&["aero.wake_convection=\"free\"", "aero.treecode=true"]);
    let frozen = run(&["aero.wake_convection=\"frozen\""]);
    assert!(tree.treecode_active() && !direct.treecode_active());
    // The first step of an impulsive start sheds nothing (no previous circulation).
    assert_eq!(direct.wake_rows(0), STEPS - 1);
    assert_eq!(tree.wake_rows(0), STEPS - 1);

    let (wd, wt, wf) = (
        direct.wake_grid_a(0),
        tree.wake_grid_a(0),
        frozen.wake_grid_a(0),
    );
    let roll_up = max_dist(wd, wf);
    let diff = max_dist(wd, wt);
    println!(
        "largest roll-up displacement {roll_up:.4e} m, treecode - direct {diff:.3e} m ({:.2e})",
        diff / roll_up
    );
    assert!(roll_up > 1e-3, "the wake did roll up ({roll_up} m)");
    assert!(
        diff <= 1e-3 * roll_up,
        "wake points: {diff} m vs 0.1% of {roll_up} m"
    );

    let (ld, lt) = (direct.surface_loads(0), tree.surface_loads(0));
    let rel = |a: f64, b: f64| ((a - b) / a).abs();
    println!(
        "lift {:.6} / {:.6} N ({:.2e}), induced drag {:.6} / {:.6} N ({:.2e})",
        ld.lift_n,
        lt.lift_n,
        rel(ld.lift_n, lt.lift_n),
        ld.drag_induced_n,
        lt.drag_induced_n,
        rel(ld.drag_induced_n, lt.drag_induced_n)
    );
    assert!(rel(ld.lift_n, lt.lift_n) <= 1e-3);
    assert!(rel(ld.drag_induced_n, lt.drag_induced_n) <= 1e-3);
    let (fd, ft) = (direct.panel_forces_a(0), tree.panel_forces_a(0));
    let fmax = fd.iter().map(|f| f.norm()).fold(0.0, f64::max);
    let fdiff = max_dist(fd, ft);
    println!(
        "panel forces: largest {fmax:.4e} N, largest difference {fdiff:.3e} N ({:.2e})",
        fdiff / fmax
    );
    assert!(fdiff <= 1e-3 * fmax);
}

/// A frozen wake with `treecode = true`: only the wake-on-collocation velocities go through the
/// treecode. Reference: the direct sum (`treecode = false`, the frozen default); lift, induced
/// drag and every panel force within 0.1% (issue 6).
#[test]
fn treecode_frozen_wake_loads_match_direct_sum() {
    let direct = run(&["aero.wake_convection=\"frozen\""]);
    let tree = run(&["aero.wake_convection=\"frozen\"", "aero.treecode=true"]);
    assert!(tree.treecode_active() && !direct.treecode_active());
    let (ld, lt) = (direct.surface_loads(0), tree.surface_loads(0));
    let rel = |a: f64, b: f64| ((a - b) / a).abs();
    println!(
        "frozen: lift {:.2e}, induced drag {:.2e} relative difference",
        rel(ld.lift_n, lt.lift_n),
        rel(ld.drag_induced_n, lt.drag_induced_n)
    );
    assert!(rel(ld.lift_n, lt.lift_n) <= 1e-3);
    assert!(rel(ld.drag_induced_n, lt.drag_induced_n) <= 1e-3);
    let (fd, ft) = (direct.panel_forces_a(0), tree.panel_forces_a(0));
    let fmax = fd.iter().map(|f| f.norm()).fold(0.0, f64::max);
    assert!(max_dist(fd, ft) <= 1e-3 * fmax);
}

//! The treecode's per-step calls allocate nothing after construction (issue 6: "a step that
//! allocates nothing after start-up, proved by a test with a counting global allocator").
//!
//! The counting allocator counts only on threads that opted in (a thread-local flag), so the test
//! harness's own threads do not disturb the count.

use aeroplant::aero::simd::VelocitySlicesMut;
use aeroplant::aero::treecode::{SyntheticWake, Treecode, DEFAULT_LEAF_SIZE, DEFAULT_THETA};
use aeroplant::parallel::End;

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations_during;

/// Construct once for the largest wake, then run `build` + `velocities` (single thread) and the
/// caller-threaded path (`prepare_targets`, `evaluate_shared`, `finish`, here on the same
/// thread) on wakes of growing size up to the capacity, with every input pre-made:
/// zero allocations counted.
fn build_and_velocities_allocate_nothing() {
    let sizes = [20, 57, 100];
    let wakes: Vec<SyntheticWake> = sizes
        .iter()
        .map(|&rows| SyntheticWake::rolled_up(rows, 32, 8.0, 0.125))
        .collect();
    let segs: Vec<_> = wakes.iter().map(SyntheticWake::segments).collect();
    let max_s = segs.iter().map(|s| s.len()).max().unwrap_or(0);
    let max_t = wakes.iter().map(|w| w.x.len()).max().unwrap_or(0);
    let mut tc = Treecode::with_capacities(max_s, max_t, DEFAULT_LEAF_SIZE);
    let mut outs: Vec<[Vec<f64>; 3]> = wakes
        .iter()
        .map(|w| {
            [
                vec![0.0; w.x.len()],
                vec![0.0; w.x.len()],
                vec![0.0; w.x.len()],
            ]
        })
        .collect();

    let ((), counted) = allocations_during(|| {
        for step in 0..3 {
            for k in 0..wakes.len() {
                tc.build(&segs[k].as_slices()).expect("build");
                let [u, v, w] = &mut outs[k];
                let mut out = VelocitySlicesMut { u, v, w };
                tc.velocities(&wakes[k].corners(), DEFAULT_THETA, 0.025, &mut out)
                    .expect("velocities");
                if step == 2 {
                    let n = wakes[k].x.len();
                    tc.prepare_targets(&wakes[k].corners(), n).expect("prepare");
                    tc.evaluate_shared(DEFAULT_THETA, 0.025, &mut |job: &(dyn Fn(End) + Sync)| {
                        job(End::Front)
                    })
                    .expect("evaluate_shared");
                    tc.finish(&mut out);
                }
            }
        }
    });
    assert_eq!(counted, 0, "{counted} allocations on the step path");
    // The work was real: the largest wake has non-zero induced velocities.
    assert!(outs[2][2].iter().any(|&w| w != 0.0));
}

/// Without the libtest harness (`harness = false` in `Cargo.toml`): the counting allocator
/// counts every thread, and libtest's main thread allocates its bookkeeping of a test just after
/// spawning the test's thread, which a loaded machine now and then lets land inside the counted
/// steps. Here the check runs on the main thread alone.
fn main() {
    build_and_velocities_allocate_nothing();
    println!("build_and_velocities_allocate_nothing ... ok");
}

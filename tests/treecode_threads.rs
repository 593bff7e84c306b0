//! Thread-count independence (issue 6: "results identical whatever the thread count"): every
//! target's sum is done by one thread in an order fixed by the trees, so the velocities must be
//! bit-for-bit the same for 1, 2, 3 and 5 threads and through the caller-threaded API.

use aeroplant::aero::simd::VelocitySlicesMut;
use aeroplant::aero::treecode::{SyntheticWake, Treecode, DEFAULT_LEAF_SIZE, DEFAULT_THETA};
use aeroplant::parallel::{End, Par, Scoped};

fn run(tc: &mut Treecode, wake: &SyntheticWake, threads: usize) -> [Vec<f64>; 3] {
    let n = wake.x.len();
    let (mut u, mut v, mut w) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut out = VelocitySlicesMut {
        u: &mut u,
        v: &mut v,
        w: &mut w,
    };
    tc.velocities_par(
        &wake.corners(),
        DEFAULT_THETA,
        0.025,
        &mut out,
        Par::team(&mut Scoped::new(threads)),
    )
    .expect("velocities");
    [u, v, w]
}

/// The evaluated velocities of `n` targets ([`Treecode::finish`]) as bits.
fn finished(tc: &mut Treecode, n: usize) -> Vec<u64> {
    let (mut u, mut v, mut w) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    tc.finish(&mut VelocitySlicesMut {
        u: &mut u,
        v: &mut v,
        w: &mut w,
    });
    bits(&[u, v, w])
}

fn bits(a: &[Vec<f64>; 3]) -> Vec<u64> {
    a.iter()
        .flat_map(|c| c.iter().map(|x| x.to_bits()))
        .collect()
}

/// 1 thread is the reference; 2, 3 and 5 threads and the `evaluate_shared` path (the
/// allocation-free one for persistent workers) must reproduce its bits exactly.
#[test]
fn velocities_bit_identical_for_any_thread_count() {
    let wake = SyntheticWake::rolled_up(60, 32, 8.0, 0.125);
    let segs = wake.segments();
    let mut tc = Treecode::with_capacities(segs.len(), wake.x.len(), DEFAULT_LEAF_SIZE);
    tc.build(&segs.as_slices()).expect("build");
    let reference = bits(&run(&mut tc, &wake, 1));
    assert!(reference.iter().any(|&b| b != 0));
    for threads in [2, 3, 5] {
        assert_eq!(
            bits(&run(&mut tc, &wake, threads)),
            reference,
            "{threads} threads"
        );
    }

    let n = wake.x.len();
    // Chunks claimed as they go (`evaluate_shared`): on this thread alone, on two threads,
    // and with the second thread made slow (it then claims fewer chunks): the same bits and
    // the same work counts every time.
    let mut counts = None;
    for mode in ["one thread", "two threads", "slow second thread"] {
        tc.prepare_targets(&wake.corners(), n).expect("prepare");
        let mut share = |job: &(dyn Fn(End) + Sync)| match mode {
            "one thread" => job(End::Front),
            _ => std::thread::scope(|s| {
                s.spawn(|| {
                    if mode == "slow second thread" {
                        std::thread::sleep(std::time::Duration::from_millis(5));
                    }
                    job(End::Back)
                });
                job(End::Front);
            }),
        };
        let stats = tc
            .evaluate_shared(DEFAULT_THETA, 0.025, &mut share)
            .expect("evaluate_shared");
        assert_eq!(finished(&mut tc, n), reference, "evaluate_shared, {mode}");
        assert!(
            stats.near_pairs + stats.near_pairs_f32 > 0,
            "{mode}: no work"
        );
        let c = (
            stats.near_pairs,
            stats.near_pairs_f32,
            stats.far_evaluations,
        );
        assert_eq!(*counts.get_or_insert(c), c, "work counts, {mode}");
    }
    // A `share` that never runs the job: `evaluate_shared` does all of it itself.
    tc.prepare_targets(&wake.corners(), n).expect("prepare");
    tc.evaluate_shared(DEFAULT_THETA, 0.025, &mut |_: &(dyn Fn(End) + Sync)| {})
        .expect("evaluate_shared");
    let (mut u, mut v, mut w) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    tc.finish(&mut VelocitySlicesMut {
        u: &mut u,
        v: &mut v,
        w: &mut w,
    });
    assert_eq!(
        bits(&[u, v, w]),
        reference,
        "evaluate_shared, share skipped"
    );

    // Rebuilding from the same input reproduces the same bits (determinism across steps).
    tc.build(&segs.as_slices()).expect("rebuild");
    assert_eq!(bits(&run(&mut tc, &wake, 2)), reference, "after rebuild");
}

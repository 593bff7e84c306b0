//! Treecode against the direct sum (issue 6: "at the default setting the induced velocities differ
//! by at most 0.1% of the largest").
//!
//! The reference is the direct O(N M) sum of the same offset-core segment kernel
//! (`aero::simd::add_velocities`, itself checked against the scalar law and closed forms in
//! `tests/treecode_kernel.rs`). The treecode's far field is a truncated Taylor series, so its
//! error is a property of θ and the geometry; the cases are the two named in the issue brief: a
//! rolled-up wake sheet of 32 spanwise × 160 rows of rings (the UVLM benchmark's wake, 8 × 32
//! wing, chord 1 m, aspect ratio 8, row length = panel chord 0.125 m) and a random cloud.

use aeroplant::aero::simd::{add_velocities, PointSlices, SegmentSlices};
use aeroplant::aero::treecode::{
    SegmentBuffer, SyntheticWake, Treecode, TreecodeError, TreecodeStats, DEFAULT_LEAF_SIZE,
    DEFAULT_THETA, DEFAULT_THETA_MAX, DEFAULT_TOLERANCE,
};

#[path = "common/velocities.rs"]
mod velocities;
use velocities::Vel;

fn direct(segs: &SegmentSlices<'_>, targets: &PointSlices<'_>, rc: f64) -> Vel {
    let mut out = Vel::zeros(targets.len());
    add_velocities(pulp::Arch::new(), segs, targets, rc, &mut out.view());
    out
}

fn tree(segs: &SegmentSlices<'_>, targets: &PointSlices<'_>, theta: f64, rc: f64) -> Vel {
    tree_grouped(segs, 1, targets, theta, rc)
}

fn tree_grouped(
    segs: &SegmentSlices<'_>,
    group_len: usize,
    targets: &PointSlices<'_>,
    theta: f64,
    rc: f64,
) -> Vel {
    let mut tc = Treecode::with_capacities(segs.len(), targets.len(), DEFAULT_LEAF_SIZE);
    tc.build_grouped(segs, group_len).expect("build");
    let mut out = Vel::zeros(targets.len());
    // Twice, as a stepping plant does: the first evaluation's largest speed is the velocity
    // scale of the second's error-controlled acceptance (module docs of `aero::treecode`).
    for _ in 0..2 {
        tc.set_velocity_scale(tc.last_max_speed());
        tc.velocities(targets, theta, rc, &mut out.view())
            .expect("velocities");
    }
    out
}

/// Wake of the UVLM benchmark: 8 x 32 wing, span 8 m, 160 rows of 0.125 m. Core 10% of the
/// spanwise panel width (0.025 m), targets at the wake's own corners (wake-on-wake roll-up).
fn wake_case() -> (SyntheticWake, SegmentBuffer) {
    let wake = SyntheticWake::rolled_up(160, 32, 8.0, 0.125);
    let segs = wake.segments();
    (wake, segs)
}

const WAKE_CORE_M: f64 = 0.025;

/// Deterministic xorshift generator (no dependency needed for a test cloud).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Random cloud: 4,000 segments of length up to 0.1 in a unit cube with circulations in
/// [−1, 1], seen by 3,000 random targets in a 1.2 cube around it.
fn cloud_case() -> (SegmentBuffer, [Vec<f64>; 3]) {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut segs = SegmentBuffer::with_capacity(4000);
    for _ in 0..4000 {
        let a = [rng.next(), rng.next(), rng.next()];
        let b = [
            a[0] + 0.1 * (rng.next() - 0.5),
            a[1] + 0.1 * (rng.next() - 0.5),
            a[2] + 0.1 * (rng.next() - 0.5),
        ];
        segs.push(a, b, 2.0 * rng.next() - 1.0);
    }
    let mut t = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..3000 {
        for c in &mut t {
            c.push(1.2 * rng.next() - 0.1);
        }
    }
    (segs, t)
}

/// Issue 6 criterion on the rolled-up wake sheet: at the default θ the treecode's wake-on-wake
/// velocities differ from the direct sum by at most 0.1% of the largest velocity.
#[test]
fn wake_sheet_default_theta_within_tenth_of_percent() {
    let (wake, segs) = wake_case();
    let targets = wake.corners();
    let reference = direct(&segs.as_slices(), &targets, WAKE_CORE_M);
    let approx = tree(&segs.as_slices(), &targets, DEFAULT_THETA, WAKE_CORE_M);
    let err = approx.error_vs(&reference);
    eprintln!("wake sheet: theta {DEFAULT_THETA}, max error / max |v| = {err:.3e}");
    assert!(
        err <= 1e-3,
        "error {err:.3e} exceeds 0.1% of the largest velocity"
    );
}

/// Same criterion on a random cloud of segments (no structure for the tree to exploit).
#[test]
fn random_cloud_default_theta_within_tenth_of_percent() {
    let (segs, t) = cloud_case();
    let targets = PointSlices {
        x: &t[0],
        y: &t[1],
        z: &t[2],
    };
    let reference = direct(&segs.as_slices(), &targets, 0.005);
    let approx = tree(&segs.as_slices(), &targets, DEFAULT_THETA, 0.005);
    let err = approx.error_vs(&reference);
    eprintln!("random cloud: theta {DEFAULT_THETA}, max error / max |v| = {err:.3e}");
    assert!(err <= 1e-3, "error {err:.3e}");
}

/// The error of a quadrupole-order expansion scales like θ³ (octupole remainder): it must fall
/// monotonically as θ decreases, by at least a factor 10 from θ = 0.8 to θ = 0.3.
#[test]
fn wake_sheet_error_falls_with_theta() {
    let (wake, segs) = wake_case();
    let targets = wake.corners();
    let reference = direct(&segs.as_slices(), &targets, WAKE_CORE_M);
    let thetas = [0.8, 0.6, 0.45, 0.3];
    let errs: Vec<f64> = thetas
        .iter()
        .map(|&th| tree(&segs.as_slices(), &targets, th, WAKE_CORE_M).error_vs(&reference))
        .collect();
    eprintln!("theta {thetas:?} -> error {errs:?}");
    for k in 1..errs.len() {
        assert!(errs[k] < errs[k - 1], "not decreasing: {errs:?}");
    }
    assert!(errs[0] / errs[3] > 10.0, "{errs:?}");
}

/// The error-controlled acceptance (a cell failing `b < θ d` is still expanded when its error
/// bound is within the tolerance of the velocity scale) takes part of the near field off the
/// wake sheet, where most cells carry weak shed or trailing vorticity, and keeps the error
/// within the 0.1% of the largest velocity. The tolerance off is the plain Barnes-Hut
/// walk at θ; the work counts and errors are printed (measured at the default 5e-4: 18 % fewer
/// pairs, error 3.8e-4 against 4.1e-4).
#[test]
fn error_controlled_acceptance_cuts_work_within_tolerance() {
    let (wake, segs) = wake_case();
    let targets = wake.corners();
    let reference = direct(&segs.as_slices(), &targets, WAKE_CORE_M);
    let run = |tolerance: f64| {
        let mut tc = Treecode::with_capacities(segs.len(), targets.len(), DEFAULT_LEAF_SIZE);
        tc.set_error_tolerance(tolerance, DEFAULT_THETA_MAX);
        tc.build(&segs.as_slices()).expect("build");
        let mut out = Vel::zeros(targets.len());
        let first = tc
            .velocities(&targets, DEFAULT_THETA, WAKE_CORE_M, &mut out.view())
            .expect("first");
        tc.set_velocity_scale(tc.last_max_speed());
        let second = tc
            .velocities(&targets, DEFAULT_THETA, WAKE_CORE_M, &mut out.view())
            .expect("second");
        (first, second, out.error_vs(&reference))
    };
    let (plain_first, plain, e_plain) = run(0.0);
    let (first, controlled, e_controlled) = run(DEFAULT_TOLERANCE);
    let pairs = |s: &TreecodeStats| s.near_pairs + s.near_pairs_f32;
    eprintln!(
        "theta {DEFAULT_THETA}: plain {} pairs, error {e_plain:.3e}; tolerance {DEFAULT_TOLERANCE:e} \
         (theta_max {DEFAULT_THETA_MAX}): {} pairs, error {e_controlled:.3e}",
        pairs(&plain),
        pairs(&controlled)
    );
    // Without a velocity scale the first evaluation is the plain walk.
    assert_eq!(first, plain_first);
    assert_eq!(plain, plain_first);
    assert!(
        (pairs(&controlled) as f64) < 0.9 * pairs(&plain) as f64,
        "{controlled:?} vs {plain:?}"
    );
    assert!(e_controlled <= 1e-3, "error {e_controlled:.3e}");
}

/// The default mixed precision (f32 far-field expansions and f32 direct sums for source leaves
/// with `b < θ_f32 d`, both with f64 accumulation) changes the wake-sheet velocities by less
/// than 1e-5 of the largest against f64 throughout (f32 rounding, 6e-8, amplified by
/// cancellation in the sums; the measured value is printed), with and without a core.
#[test]
fn mixed_precision_keeps_accuracy() {
    let (wake, segs) = wake_case();
    let targets = wake.corners();
    for core_m in [WAKE_CORE_M, 0.0] {
        let mut tc = Treecode::with_capacities(segs.len(), targets.len(), DEFAULT_LEAF_SIZE);
        tc.build(&segs.as_slices()).expect("build");
        let mut mixed = Vel::zeros(targets.len());
        let st = tc
            .velocities(&targets, DEFAULT_THETA, core_m, &mut mixed.view())
            .expect("mixed");
        tc.set_f32_theta(0.0);
        tc.set_f32_far_field(false);
        let mut full = Vel::zeros(targets.len());
        let st64 = tc
            .velocities(&targets, DEFAULT_THETA, core_m, &mut full.view())
            .expect("f64");
        assert!(st.near_pairs_f32 > 0 && st64.near_pairs_f32 == 0);
        let d = mixed.error_vs(&full);
        eprintln!("core {core_m}: mixed vs f64: {d:.3e} of max |v| ({st:?})");
        assert!(d < 1e-5, "{d:.3e}");
    }
}

/// Why the source packing is unique segments, not whole rings: with four segments per ring
/// (`build_grouped(.., 4)`, every cell closed, zero monopole) each shared edge appears twice
/// with the full ring circulation, and the two copies cancel only in the exact sum, not in two
/// different cells' truncated expansions; unique segments carry only the small difference of
/// neighbouring circulations. At θ = 0.5 and 0.25 the ring packing's error must be larger.
#[test]
fn unique_segments_beat_ring_packing() {
    let (wake, segs) = wake_case();
    let rings = wake.ring_segments();
    let targets = wake.corners();
    let reference = direct(&segs.as_slices(), &targets, WAKE_CORE_M);
    for theta in [0.5, DEFAULT_THETA] {
        let e_seg = tree(&segs.as_slices(), &targets, theta, WAKE_CORE_M).error_vs(&reference);
        let e_ring =
            tree_grouped(&rings.as_slices(), 4, &targets, theta, WAKE_CORE_M).error_vs(&reference);
        eprintln!("theta {theta}: unique segments {e_seg:.3e}, rings {e_ring:.3e}");
        assert!(e_seg < e_ring);
    }
}

/// Bad input gives errors, not NaN: non-finite segments, too many segments, invalid θ and core.
#[test]
fn bad_input_is_reported() {
    let mut tc = Treecode::with_capacity(2, DEFAULT_LEAF_SIZE);
    let mut segs = SegmentBuffer::with_capacity(3);
    segs.push([0.0; 3], [1.0, 0.0, 0.0], 1.0);
    segs.push([0.0; 3], [f64::NAN, 0.0, 0.0], 1.0);
    assert_eq!(
        tc.build(&segs.as_slices()),
        Err(TreecodeError::NonFiniteSegment { index: 1 })
    );
    segs.push([0.0; 3], [1.0, 0.0, 0.0], 1.0);
    assert!(matches!(
        tc.build(&segs.as_slices()),
        Err(TreecodeError::CapacityExceeded { needed: 3, .. })
    ));
    let mut ok = SegmentBuffer::with_capacity(1);
    ok.push([0.0; 3], [1.0, 0.0, 0.0], 1.0);
    let t = PointSlices {
        x: &[0.0],
        y: &[1.0],
        z: &[0.0],
    };
    let mut out = Vel::zeros(1);
    assert_eq!(
        tc.velocities(&t, 0.5, 0.0, &mut out.view()),
        Err(TreecodeError::NotBuilt)
    );
    tc.build(&ok.as_slices()).expect("build");
    assert!(matches!(
        tc.velocities(&t, f64::NAN, 0.0, &mut out.view()),
        Err(TreecodeError::InvalidTheta { .. })
    ));
    assert!(matches!(
        tc.velocities(&t, 0.5, -1.0, &mut out.view()),
        Err(TreecodeError::InvalidCoreRadius { .. })
    ));
    tc.velocities(&t, 0.5, 0.0, &mut out.view()).expect("ok");
    assert!(out.w[0].is_finite() && out.w[0] > 0.0);
}

/// Per-segment offset-core terms (`build_with_core_params`, the UVLM's storage): with the terms
/// `rc² |r0|²` of one radius the result is bit-identical to `build` with that radius; with two
/// radii (the sheet's spanwise and streamwise edges, 0.01 m and 0.05 m) the treecode agrees with
/// the direct sum of the two segment sets, each with its own radius, within 0.1% of the largest
/// velocity.
#[test]
fn per_segment_core_parameters() {
    let wake = SyntheticWake::rolled_up(80, 32, 8.0, 0.125);
    let segs = wake.segments();
    let targets = wake.corners();
    let n = segs.len();
    let len2 = |k: usize| {
        let (dx, dy, dz) = (
            segs.x2[k] - segs.x1[k],
            segs.y2[k] - segs.y1[k],
            segs.z2[k] - segs.z1[k],
        );
        dx * dx + dy * dy + dz * dz
    };
    let rc2 = WAKE_CORE_M * WAKE_CORE_M;
    let uniform: Vec<f64> = (0..n).map(|k| rc2 * len2(k)).collect();
    let mut tc = Treecode::with_capacities(n, targets.len(), DEFAULT_LEAF_SIZE);
    tc.build(&segs.as_slices()).expect("build");
    let mut a = Vel::zeros(targets.len());
    tc.velocities(&targets, DEFAULT_THETA, WAKE_CORE_M, &mut a.view())
        .expect("a");
    tc.build_with_core_params(&segs.as_slices(), &uniform)
        .expect("build params");
    let mut b = Vel::zeros(targets.len());
    tc.velocities(&targets, DEFAULT_THETA, 123.0, &mut b.view())
        .expect("b");
    assert!(a
        .u
        .iter()
        .zip(&b.u)
        .all(|(x, y)| x.to_bits() == y.to_bits()));
    assert!(a
        .w
        .iter()
        .zip(&b.w)
        .all(|(x, y)| x.to_bits() == y.to_bits()));

    // Two radii: spanwise edges come first in the packing ((rows + 1) * cols of them).
    let n_span = 81 * 32;
    let rcs = |k: usize| if k < n_span { 0.01 } else { 0.05 };
    let mixed: Vec<f64> = (0..n).map(|k| rcs(k) * rcs(k) * len2(k)).collect();
    tc.build_with_core_params(&segs.as_slices(), &mixed)
        .expect("mixed");
    let mut c = Vel::zeros(targets.len());
    tc.velocities(&targets, DEFAULT_THETA, 0.0, &mut c.view())
        .expect("c");
    let split = |lo: usize, hi: usize| SegmentSlices {
        x1: &segs.x1[lo..hi],
        y1: &segs.y1[lo..hi],
        z1: &segs.z1[lo..hi],
        x2: &segs.x2[lo..hi],
        y2: &segs.y2[lo..hi],
        z2: &segs.z2[lo..hi],
        gamma: &segs.gamma[lo..hi],
    };
    let mut reference = Vel::zeros(targets.len());
    let arch = pulp::Arch::new();
    add_velocities(
        arch,
        &split(0, n_span),
        &targets,
        0.01,
        &mut reference.view(),
    );
    add_velocities(
        arch,
        &split(n_span, n),
        &targets,
        0.05,
        &mut reference.view(),
    );
    let err = c.error_vs(&reference);
    eprintln!("two core radii: error {err:.3e}");
    assert!(err <= 1e-3, "{err:.3e}");
    let bad = vec![-1.0; n];
    assert_eq!(
        tc.build_with_core_params(&segs.as_slices(), &bad),
        Err(TreecodeError::InvalidCoreParameter { index: 0 })
    );
}

/// Empty inputs are not errors: no segments give zero velocity, no targets give no output.
#[test]
fn empty_inputs() {
    let mut tc = Treecode::with_capacity(8, DEFAULT_LEAF_SIZE);
    let none = SegmentBuffer::with_capacity(0);
    tc.build(&none.as_slices()).expect("empty build");
    let t = PointSlices {
        x: &[0.0, 1.0],
        y: &[0.0, 0.0],
        z: &[0.0, 0.5],
    };
    let mut out = Vel::zeros(2);
    out.u[0] = 7.0;
    tc.velocities(&t, DEFAULT_THETA, 0.0, &mut out.view())
        .expect("no sources");
    assert!(out.u.iter().chain(&out.v).chain(&out.w).all(|&x| x == 0.0));
    let mut one = SegmentBuffer::with_capacity(1);
    one.push([0.0; 3], [1.0, 0.0, 0.0], 1.0);
    tc.build(&one.as_slices()).expect("build");
    let empty = PointSlices {
        x: &[],
        y: &[],
        z: &[],
    };
    let mut out0 = Vel::zeros(0);
    tc.velocities(&empty, DEFAULT_THETA, 0.0, &mut out0.view())
        .expect("no targets");
}

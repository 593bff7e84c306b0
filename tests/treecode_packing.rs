//! Ring-lattice packing: unique segments (each shared edge once, Katz & Plotkin §12.3) must
//! induce the same velocity as the rings themselves (four edges each), since the segment law is
//! linear in Γ and two coincident segments of circulations Γ1 and −Γ2 equal one of Γ1 − Γ2, core
//! included (the core term depends only on the segment's geometry).

use aeroplant::aero::simd::{add_velocities_scalar, PointSlices, VelocitySlicesMut};
use aeroplant::aero::treecode::{
    append_ring_lattice, lattice_segment_count, pack_ring_lattice, CapacityKind, SegmentBuffer,
    SyntheticWake, TreecodeError,
};

fn velocities(segs: &SegmentBuffer, t: &PointSlices<'_>) -> [Vec<f64>; 3] {
    let n = t.len();
    let (mut u, mut v, mut w) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    add_velocities_scalar(
        &segs.as_slices(),
        t,
        0.02,
        &mut VelocitySlicesMut {
            u: &mut u,
            v: &mut v,
            w: &mut w,
        },
    );
    [u, v, w]
}

/// Unique-segment and four-per-ring packings agree to 1e-12 of the largest velocity at points
/// off the sheet; the unique packing has `(rows+1) cols + rows (cols+1)` segments; the lattice's
/// total vorticity `Σ Γ dl` is zero (every ring is closed).
#[test]
fn unique_segments_equal_rings() {
    let wake = SyntheticWake::rolled_up(12, 8, 4.0, 0.25);
    let uniq = wake.segments();
    let rings = wake.ring_segments();
    assert_eq!(uniq.len(), lattice_segment_count(12, 8));
    assert_eq!(uniq.len(), 13 * 8 + 12 * 9);
    let mut total = [0.0_f64; 3];
    for k in 0..uniq.len() {
        total[0] += uniq.gamma[k] * (uniq.x2[k] - uniq.x1[k]);
        total[1] += uniq.gamma[k] * (uniq.y2[k] - uniq.y1[k]);
        total[2] += uniq.gamma[k] * (uniq.z2[k] - uniq.z1[k]);
    }
    assert!(total.iter().all(|c| c.abs() < 1e-12), "{total:?}");
    let t = PointSlices {
        x: &[0.3, 1.1, 2.0, -0.5],
        y: &[0.1, -1.7, 1.9, 0.0],
        z: &[0.4, -0.2, 0.05, 1.0],
    };
    let a = velocities(&uniq, &t);
    let b = velocities(&rings, &t);
    let vmax = (0..4)
        .map(|i| (b[0][i].powi(2) + b[1][i].powi(2) + b[2][i].powi(2)).sqrt())
        .fold(0.0, f64::max);
    assert!(vmax > 0.0);
    for c in 0..3 {
        for i in 0..4 {
            assert!((a[c][i] - b[c][i]).abs() < 1e-12 * vmax, "{c} {i}");
        }
    }
}

/// Appending two lattices (wing and tail wakes) gives the sum of their segment lists, and a
/// buffer too small reports `CapacityExceeded` without reallocating.
#[test]
fn append_and_capacity() {
    let w1 = SyntheticWake::rolled_up(3, 4, 2.0, 0.5);
    let w2 = SyntheticWake::rolled_up(2, 2, 1.0, 0.5);
    let n = lattice_segment_count(3, 4) + lattice_segment_count(2, 2);
    let mut buf = SegmentBuffer::with_capacity(n);
    pack_ring_lattice(&w1.corners(), 3, 4, &w1.gamma, &mut buf).expect("first");
    append_ring_lattice(&w2.corners(), 2, 2, &w2.gamma, &mut buf).expect("second");
    assert_eq!(buf.len(), n);
    let err = append_ring_lattice(&w2.corners(), 2, 2, &w2.gamma, &mut buf);
    assert_eq!(
        err,
        Err(TreecodeError::CapacityExceeded {
            kind: CapacityKind::Segments,
            needed: n + lattice_segment_count(2, 2),
            capacity: buf.capacity(),
        })
    );
    assert_eq!(buf.len(), n);
}

//! The Biot–Savart segment kernels of `aero::simd` against closed forms and against each other.

use aeroplant::aero::simd::{
    add_velocities, add_velocities_f32, add_velocities_scalar, PointSlices,
};
use aeroplant::aero::treecode::SegmentBuffer;
use std::f64::consts::PI;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[path = "common/velocities.rs"]
mod velocities;
use velocities::Vel;

/// Random cloud: 600 segments in a unit cube, 203 targets (not a multiple of any lane count, so
/// the masked tails are exercised), a tenth of them placed exactly on segment end points, on a
/// segment's interior and on its extension (the kernel's degenerate cases).
fn cloud() -> (SegmentBuffer, [Vec<f64>; 3]) {
    let mut rng = Rng(0x2545_F491_4F6C_DD1D);
    let mut segs = SegmentBuffer::with_capacity(600);
    for _ in 0..600 {
        let a = [rng.next(), rng.next(), rng.next()];
        let b = [
            a[0] + 0.2 * (rng.next() - 0.5),
            a[1] + 0.2 * (rng.next() - 0.5),
            a[2] + 0.2 * (rng.next() - 0.5),
        ];
        segs.push(a, b, 2.0 * rng.next() - 1.0);
    }
    let mut t = [Vec::new(), Vec::new(), Vec::new()];
    for i in 0..203 {
        let p = match i % 10 {
            0 => [segs.x1[i], segs.y1[i], segs.z1[i]],
            1 => {
                let s = 0.3;
                [
                    segs.x1[i] + s * (segs.x2[i] - segs.x1[i]),
                    segs.y1[i] + s * (segs.y2[i] - segs.y1[i]),
                    segs.z1[i] + s * (segs.z2[i] - segs.z1[i]),
                ]
            }
            2 => {
                let s = 1.7;
                [
                    segs.x1[i] + s * (segs.x2[i] - segs.x1[i]),
                    segs.y1[i] + s * (segs.y2[i] - segs.y1[i]),
                    segs.z1[i] + s * (segs.z2[i] - segs.z1[i]),
                ]
            }
            _ => [
                1.2 * rng.next() - 0.1,
                1.2 * rng.next() - 0.1,
                1.2 * rng.next() - 0.1,
            ],
        };
        for d in 0..3 {
            t[d].push(p[d]);
        }
    }
    (segs, t)
}

/// SIMD f64 kernel equals the scalar reference within 1e-12 relative (issue 6 brief). Both sum
/// segments in the same order; the only difference is fused multiply-add rounding, a few ulps per
/// term. The scale per target is the sum of the magnitudes of the individual contributions
/// (what rounding acts on), so a target where contributions cancel is judged fairly.
#[test]
fn simd_matches_scalar_within_1e_12() {
    let (segs, t) = cloud();
    let targets = PointSlices {
        x: &t[0],
        y: &t[1],
        z: &t[2],
    };
    for core_m in [0.0, 0.01, 0.05] {
        let mut scalar = Vel::zeros(t[0].len());
        let mut simd = Vel::zeros(t[0].len());
        add_velocities_scalar(&segs.as_slices(), &targets, core_m, &mut scalar.view());
        add_velocities(
            pulp::Arch::new(),
            &segs.as_slices(),
            &targets,
            core_m,
            &mut simd.view(),
        );
        let mut worst: f64 = 0.0;
        for i in 0..t[0].len() {
            // Sum of contribution magnitudes at target i.
            let mut scale = 0.0;
            for k in 0..segs.len() {
                let mut one = Vel::zeros(1);
                let seg = aeroplant::aero::simd::SegmentSlices {
                    x1: &segs.x1[k..k + 1],
                    y1: &segs.y1[k..k + 1],
                    z1: &segs.z1[k..k + 1],
                    x2: &segs.x2[k..k + 1],
                    y2: &segs.y2[k..k + 1],
                    z2: &segs.z2[k..k + 1],
                    gamma: &segs.gamma[k..k + 1],
                };
                let p = PointSlices {
                    x: &t[0][i..i + 1],
                    y: &t[1][i..i + 1],
                    z: &t[2][i..i + 1],
                };
                add_velocities_scalar(&seg, &p, core_m, &mut one.view());
                scale += one.norm(0);
            }
            assert!(simd.u[i].is_finite() && simd.v[i].is_finite() && simd.w[i].is_finite());
            worst = worst.max(simd.diff(&scalar, i) / scale);
        }
        eprintln!("core {core_m}: worst SIMD vs scalar relative difference {worst:.3e}");
        assert!(worst <= 1e-12, "core {core_m}: {worst:.3e}");
    }
}

/// Closed forms (Katz & Plotkin, Low-Speed Aerodynamics, Eqs. 2.68–2.69 and 10.115):
/// a long straight vortex (length 2000 h) at distance h gives Γ/(2π h) to within (h/L)² relative,
/// and a square ring of side a gives 2√2 Γ/(π a) at its centre, along the normal by the right-hand
/// rule.
#[test]
fn closed_forms() {
    let h = 0.3;
    let mut segs = SegmentBuffer::with_capacity(5);
    segs.push([-300.0, 0.0, 0.0], [300.0, 0.0, 0.0], 2.0);
    let t = PointSlices {
        x: &[0.0],
        y: &[h],
        z: &[0.0],
    };
    let mut out = Vel::zeros(1);
    add_velocities(
        pulp::Arch::new(),
        &segs.as_slices(),
        &t,
        0.0,
        &mut out.view(),
    );
    let expected = 2.0 / (2.0 * PI * h);
    assert!(
        (out.w[0] - expected).abs() / expected < 1e-6,
        "{} {expected}",
        out.w[0]
    );

    let a = 0.8;
    let mut ring = SegmentBuffer::with_capacity(4);
    let c = [
        [-a / 2.0, -a / 2.0, 0.0],
        [a / 2.0, -a / 2.0, 0.0],
        [a / 2.0, a / 2.0, 0.0],
        [-a / 2.0, a / 2.0, 0.0],
    ];
    for k in 0..4 {
        ring.push(c[k], c[(k + 1) % 4], 1.5);
    }
    let t = PointSlices {
        x: &[0.0],
        y: &[0.0],
        z: &[0.0],
    };
    let mut out = Vel::zeros(1);
    add_velocities(
        pulp::Arch::new(),
        &ring.as_slices(),
        &t,
        0.0,
        &mut out.view(),
    );
    let expected = 2.0 * 2.0_f64.sqrt() * 1.5 / (PI * a);
    assert!((out.w[0] - expected).abs() < 1e-13 * expected);
    assert!(out.u[0].abs() < 1e-15 && out.v[0].abs() < 1e-15);
}

/// The offset core regularises: on the segment and at its end points the velocity is exactly
/// zero (r1 × r2 = 0), and with no core the degenerate pairs give zero instead of NaN.
#[test]
fn degenerate_pairs_are_finite_and_zero() {
    let mut segs = SegmentBuffer::with_capacity(1);
    segs.push([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 1.0);
    let t = PointSlices {
        x: &[0.0, 0.5, 1.0, 2.0],
        y: &[0.0; 4],
        z: &[0.0; 4],
    };
    for core_m in [0.0, 0.1] {
        let mut out = Vel::zeros(4);
        add_velocities(
            pulp::Arch::new(),
            &segs.as_slices(),
            &t,
            core_m,
            &mut out.view(),
        );
        for i in 0..4 {
            assert_eq!(out.norm(i), 0.0, "core {core_m}, target {i}");
        }
    }
}

/// f32 far-field variant: for targets separated from the sources (a source cloud in a unit cube,
/// targets in a unit cube centred 3 units away) the mixed f32/f64 kernel agrees with the f64
/// kernel to 1e-5 of the largest velocity (f32 epsilon 1.2e-7 times the summation of 2,000 terms
/// with cancellation; the measured value is printed).
#[test]
fn f32_far_field_within_tolerance() {
    let mut rng = Rng(0xDEAD_BEEF_CAFE_F00D);
    let mut segs = SegmentBuffer::with_capacity(2000);
    for _ in 0..2000 {
        let a = [rng.next(), rng.next(), rng.next()];
        let b = [
            a[0] + 0.1 * (rng.next() - 0.5),
            a[1] + 0.1 * (rng.next() - 0.5),
            a[2] + 0.1 * (rng.next() - 0.5),
        ];
        segs.push(a, b, 2.0 * rng.next() - 1.0);
    }
    let mut t = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..301 {
        t[0].push(3.0 + rng.next());
        t[1].push(rng.next() + 0.5);
        t[2].push(rng.next() - 0.5);
    }
    let targets = PointSlices {
        x: &t[0],
        y: &t[1],
        z: &t[2],
    };
    let mut exact = Vel::zeros(301);
    let mut mixed = Vel::zeros(301);
    let arch = pulp::Arch::new();
    add_velocities(arch, &segs.as_slices(), &targets, 0.01, &mut exact.view());
    add_velocities_f32(arch, &segs.as_slices(), &targets, 0.01, &mut mixed.view());
    let vmax = (0..301).map(|i| exact.norm(i)).fold(0.0, f64::max);
    let err = (0..301).map(|i| mixed.diff(&exact, i)).fold(0.0, f64::max) / vmax;
    eprintln!("f32 far field: max error / max |v| = {err:.3e}");
    assert!(err < 1e-5, "{err:.3e}");
}

//! The far-field expansion of a cell (module docs, "Far-field expansion"), written once over the
//! lane type and used in both precisions: f64 on absolute coordinates into the f64 output, and
//! f32 on coordinates relative to the target leaf into the f32 partial sums.

use super::moments::Moments;
use crate::aero::simd::fast;
use pulp::Simd;

/// A float type and its pulp vector type under the instruction set `S`: the few lane-wise
/// operations the expansion uses, each one pulp operation of that precision (`mul_add` is the
/// fused multiply-add of [`Simd::mul_add_f64s`] or [`Simd::mul_add_f32s`]), so that the generic
/// expansion performs exactly the operations the two precisions' own code would.
pub(super) trait Lane<S: Simd>: Copy {
    /// The vector of `Self` lanes.
    type V: Copy;
    /// Lanes per vector.
    const LANES: usize;
    /// `x` in every lane.
    fn splat(simd: S, x: Self) -> Self::V;
    /// The constant `c` (exact in both precisions) in every lane.
    fn constant(simd: S, c: f64) -> Self::V;
    fn add(simd: S, a: Self::V, b: Self::V) -> Self::V;
    fn sub(simd: S, a: Self::V, b: Self::V) -> Self::V;
    fn mul(simd: S, a: Self::V, b: Self::V) -> Self::V;
    /// `a b + c`, fused.
    fn mul_add(simd: S, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// The first `x.len()` (at most [`Lane::LANES`]) lanes from `x`, the rest zero.
    fn load(simd: S, x: &[Self]) -> Self::V;
    /// The first `x.len()` lanes into `x`.
    fn store(simd: S, x: &mut [Self], v: Self::V);
    /// `1/√x` ([`fast::inv_sqrt_f64s`], [`fast::inv_sqrt_f32s`]).
    fn inv_sqrt(simd: S, t: Option<fast::Token>, x: Self::V) -> Self::V;
}

impl<S: Simd> Lane<S> for f64 {
    type V = S::f64s;
    const LANES: usize = S::F64_LANES;
    #[inline(always)]
    fn splat(simd: S, x: f64) -> S::f64s {
        simd.splat_f64s(x)
    }
    #[inline(always)]
    fn constant(simd: S, c: f64) -> S::f64s {
        simd.splat_f64s(c)
    }
    #[inline(always)]
    fn add(simd: S, a: S::f64s, b: S::f64s) -> S::f64s {
        simd.add_f64s(a, b)
    }
    #[inline(always)]
    fn sub(simd: S, a: S::f64s, b: S::f64s) -> S::f64s {
        simd.sub_f64s(a, b)
    }
    #[inline(always)]
    fn mul(simd: S, a: S::f64s, b: S::f64s) -> S::f64s {
        simd.mul_f64s(a, b)
    }
    #[inline(always)]
    fn mul_add(simd: S, a: S::f64s, b: S::f64s, c: S::f64s) -> S::f64s {
        simd.mul_add_f64s(a, b, c)
    }
    #[inline(always)]
    fn load(simd: S, x: &[f64]) -> S::f64s {
        simd.partial_load_f64s(x)
    }
    #[inline(always)]
    fn store(simd: S, x: &mut [f64], v: S::f64s) {
        simd.partial_store_f64s(x, v)
    }
    #[inline(always)]
    fn inv_sqrt(simd: S, t: Option<fast::Token>, x: S::f64s) -> S::f64s {
        fast::inv_sqrt_f64s(simd, t, x)
    }
}

impl<S: Simd> Lane<S> for f32 {
    type V = S::f32s;
    const LANES: usize = S::F32_LANES;
    #[inline(always)]
    fn splat(simd: S, x: f32) -> S::f32s {
        simd.splat_f32s(x)
    }
    #[inline(always)]
    fn constant(simd: S, c: f64) -> S::f32s {
        simd.splat_f32s(c as f32)
    }
    #[inline(always)]
    fn add(simd: S, a: S::f32s, b: S::f32s) -> S::f32s {
        simd.add_f32s(a, b)
    }
    #[inline(always)]
    fn sub(simd: S, a: S::f32s, b: S::f32s) -> S::f32s {
        simd.sub_f32s(a, b)
    }
    #[inline(always)]
    fn mul(simd: S, a: S::f32s, b: S::f32s) -> S::f32s {
        simd.mul_f32s(a, b)
    }
    #[inline(always)]
    fn mul_add(simd: S, a: S::f32s, b: S::f32s, c: S::f32s) -> S::f32s {
        simd.mul_add_f32s(a, b, c)
    }
    #[inline(always)]
    fn load(simd: S, x: &[f32]) -> S::f32s {
        simd.partial_load_f32s(x)
    }
    #[inline(always)]
    fn store(simd: S, x: &mut [f32], v: S::f32s) {
        simd.partial_store_f32s(x, v)
    }
    #[inline(always)]
    fn inv_sqrt(simd: S, t: Option<fast::Token>, x: S::f32s) -> S::f32s {
        fast::inv_sqrt_f32s(simd, t, x)
    }
}

/// Three vectors: the x, y and z lanes of a group of points.
type V3<S, T> = (<T as Lane<S>>::V, <T as Lane<S>>::V, <T as Lane<S>>::V);

/// `a × b` lane-wise.
#[inline(always)]
fn cross<S: Simd, T: Lane<S>>(simd: S, a: V3<S, T>, b: V3<S, T>) -> V3<S, T> {
    (
        T::sub(simd, T::mul(simd, a.1, b.2), T::mul(simd, a.2, b.1)),
        T::sub(simd, T::mul(simd, a.2, b.0), T::mul(simd, a.0, b.2)),
        T::sub(simd, T::mul(simd, a.0, b.1), T::mul(simd, a.1, b.0)),
    )
}

/// `r · (c0, c1, c2)` lane-wise with broadcast coefficients.
#[inline(always)]
fn dot_splat<S: Simd, T: Lane<S>>(simd: S, r: V3<S, T>, c: [T; 3]) -> T::V {
    T::mul_add(
        simd,
        r.2,
        T::splat(simd, c[2]),
        T::mul_add(
            simd,
            r.1,
            T::splat(simd, c[1]),
            T::mul(simd, r.0, T::splat(simd, c[0])),
        ),
    )
}

/// `c` broadcast, one vector per component.
#[inline(always)]
pub(super) fn splat3<S: Simd, T: Lane<S>>(simd: S, c: [T; 3]) -> V3<S, T> {
    (
        T::splat(simd, c[0]),
        T::splat(simd, c[1]),
        T::splat(simd, c[2]),
    )
}

/// Adds 4π × the quadrupole-order far field of the moments `cell` about `centre` (module docs)
/// to `out` at the targets `range` of `tx`, `ty`, `tz`:
/// `(M0 × R − A)/R³ + 3 (P × R)/R⁵ − (3/(2R⁵)) (2 a(V) + tr × R) + (15/(2R⁷)) (q × R)`.
/// About 170 flops per target. In f64 the coordinates and the centre are absolute and `out` is
/// the result; in f32 both are relative to the target leaf's origin and `out` holds the partial
/// sums that the walk adds into f64 every few cells.
#[inline(always)]
pub(super) fn far_field<S: Simd, T: Lane<S>>(
    simd: S,
    cell: &Moments<T>,
    centre: [T; 3],
    [tx, ty, tz]: [&[T]; 3],
    range: core::ops::Range<usize>,
    [out_u, out_v, out_w]: [&mut [T]; 3],
) {
    let lanes = T::LANES;
    let (cx, cy, cz) = splat3(simd, centre);
    let fast = fast::token(simd);
    let m0 = splat3(simd, cell.m0);
    let anti = splat3(simd, cell.anti);
    let trace = splat3(simd, cell.trace);
    let m1 = &cell.m1;
    let m1_col = |a: usize| [m1[0][a], m1[1][a], m1[2][a]];
    let (m1x, m1y, m1z) = (m1_col(0), m1_col(1), m1_col(2));
    let q_rows = |a: usize| {
        let q = &cell.m2[a];
        ([q[0], q[1], q[2]], [q[1], q[3], q[4]], [q[2], q[4], q[5]])
    };
    let (qx, qy, qz) = (q_rows(0), q_rows(1), q_rows(2));
    let (add, sub, mul, mul_add) = (T::add, T::sub, T::mul, T::mul_add);
    let mut i = range.start;
    while i < range.end {
        let m = lanes.min(range.end - i);
        let rx = sub(simd, T::load(simd, &tx[i..i + m]), cx);
        let ry = sub(simd, T::load(simd, &ty[i..i + m]), cy);
        let rz = sub(simd, T::load(simd, &tz[i..i + m]), cz);
        let r = (rx, ry, rz);
        let r2 = mul_add(simd, rz, rz, mul_add(simd, ry, ry, mul(simd, rx, rx)));
        let inv_r = T::inv_sqrt(simd, fast, r2);
        let inv_r2 = mul(simd, inv_r, inv_r);
        let inv_r3 = mul(simd, inv_r2, inv_r);
        let inv_r5 = mul(simd, inv_r3, inv_r2);
        let inv_r7 = mul(simd, inv_r5, inv_r2);
        // Monopole and antisymmetric dipole: (M0 × R − A) / R³.
        let mc = cross::<S, T>(simd, m0, r);
        let mut ux = mul(simd, sub(simd, mc.0, anti.0), inv_r3);
        let mut uy = mul(simd, sub(simd, mc.1, anti.1), inv_r3);
        let mut uz = mul(simd, sub(simd, mc.2, anti.2), inv_r3);
        // Dipole: + 3 (P × R) / R⁵ with P_a = R_j M1_ja.
        let p = (
            dot_splat(simd, r, m1x),
            dot_splat(simd, r, m1y),
            dot_splat(simd, r, m1z),
        );
        let pc = cross::<S, T>(simd, p, r);
        let c5 = mul(simd, T::constant(simd, 3.0), inv_r5);
        ux = mul_add(simd, pc.0, c5, ux);
        uy = mul_add(simd, pc.1, c5, uy);
        uz = mul_add(simd, pc.2, c5, uz);
        // Quadrupole: V_a = M2_a R, q_a = R · V_a, a(V)_i = ε_iab (V_a)_b.
        let vx = (
            dot_splat(simd, r, qx.0),
            dot_splat(simd, r, qx.1),
            dot_splat(simd, r, qx.2),
        );
        let vy = (
            dot_splat(simd, r, qy.0),
            dot_splat(simd, r, qy.1),
            dot_splat(simd, r, qy.2),
        );
        let vz = (
            dot_splat(simd, r, qz.0),
            dot_splat(simd, r, qz.1),
            dot_splat(simd, r, qz.2),
        );
        let q = (
            mul_add(simd, rz, vx.2, mul_add(simd, ry, vx.1, mul(simd, rx, vx.0))),
            mul_add(simd, rz, vy.2, mul_add(simd, ry, vy.1, mul(simd, rx, vy.0))),
            mul_add(simd, rz, vz.2, mul_add(simd, ry, vz.1, mul(simd, rx, vz.0))),
        );
        let av = (
            sub(simd, vy.2, vz.1),
            sub(simd, vz.0, vx.2),
            sub(simd, vx.1, vy.0),
        );
        let tc = cross::<S, T>(simd, trace, r);
        let qc = cross::<S, T>(simd, q, r);
        let two = T::constant(simd, 2.0);
        let k5 = mul(simd, T::constant(simd, -1.5), inv_r5);
        let k7 = mul(simd, T::constant(simd, 7.5), inv_r7);
        ux = mul_add(simd, mul_add(simd, two, av.0, tc.0), k5, ux);
        uy = mul_add(simd, mul_add(simd, two, av.1, tc.1), k5, uy);
        uz = mul_add(simd, mul_add(simd, two, av.2, tc.2), k5, uz);
        ux = mul_add(simd, qc.0, k7, ux);
        uy = mul_add(simd, qc.1, k7, uy);
        uz = mul_add(simd, qc.2, k7, uz);
        let ou = T::load(simd, &out_u[i..i + m]);
        let ov = T::load(simd, &out_v[i..i + m]);
        let ow = T::load(simd, &out_w[i..i + m]);
        T::store(simd, &mut out_u[i..i + m], add(simd, ou, ux));
        T::store(simd, &mut out_v[i..i + m], add(simd, ov, uy));
        T::store(simd, &mut out_w[i..i + m], add(simd, ow, uz));
        i += m;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aero::simd::{add_velocities_scalar, PointSlices, VelocitySlicesMut, INV_FOUR_PI};
    use crate::aero::treecode::moments::leaf_cell;
    use crate::aero::treecode::SegmentBuffer;

    /// Far field of one segment against the exact segment law: the quadrupole expansion leaves
    /// an octupole-order error, so the relative error must fall by about 2³ = 8 each time the
    /// distance doubles (Taylor remainder of the expansion in the module docs).
    #[test]
    fn expansion_error_is_third_order() {
        let mut buf = SegmentBuffer::with_capacity(3);
        buf.push([-0.3, 0.1, 0.0], [0.4, -0.2, 0.15], 1.3);
        buf.push([0.4, -0.2, 0.15], [0.1, 0.3, -0.2], -0.7);
        buf.push([0.1, 0.3, -0.2], [-0.2, -0.1, 0.3], 0.4);
        let cell = leaf_cell(&buf.as_slices(), 0, 3);
        let dir = [0.48, 0.6, -0.64];
        let mut errs = [0.0; 3];
        for (e, dist) in errs.iter_mut().zip([4.0, 8.0, 16.0]) {
            let p = [
                cell.centre[0] + dist * dir[0],
                cell.centre[1] + dist * dir[1],
                cell.centre[2] + dist * dir[2],
            ];
            let (mut u, mut v, mut w) = ([0.0], [0.0], [0.0]);
            let mut out = VelocitySlicesMut {
                u: &mut u,
                v: &mut v,
                w: &mut w,
            };
            let tgt = PointSlices {
                x: &[p[0]],
                y: &[p[1]],
                z: &[p[2]],
            };
            add_velocities_scalar(&buf.as_slices(), &tgt, 0.0, &mut out);
            let exact = [u[0], v[0], w[0]];
            let (mut fu, mut fv, mut fw) = ([0.0], [0.0], [0.0]);
            far_field(
                pulp::Scalar::new(),
                &cell.mom,
                cell.centre,
                [&[p[0]], &[p[1]], &[p[2]]],
                0..1,
                [&mut fu, &mut fv, &mut fw],
            );
            let far = [
                fu[0] * INV_FOUR_PI,
                fv[0] * INV_FOUR_PI,
                fw[0] * INV_FOUR_PI,
            ];
            let n = (exact[0].powi(2) + exact[1].powi(2) + exact[2].powi(2)).sqrt();
            let d = ((far[0] - exact[0]).powi(2)
                + (far[1] - exact[1]).powi(2)
                + (far[2] - exact[2]).powi(2))
            .sqrt();
            *e = d / n;
        }
        eprintln!("expansion errors {errs:?}");
        let r1 = errs[0] / errs[1];
        let r2 = errs[1] / errs[2];
        assert!(errs[0] < 1e-2, "{errs:?}");
        assert!(r1 > 6.0 && r2 > 6.5, "ratios {r1} {r2} errs {errs:?}");
    }
}

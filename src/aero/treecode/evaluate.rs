//! The evaluation: each target leaf walks the source tree, using a cell's expansion when it is
//! accepted and summing a leaf's segments directly otherwise, in f64 or in mixed precision
//! (module docs, "Acceptance criterion" and "Precision").

use super::build::SourceTree;
use super::expansion::{far_field, splat3};
use super::kd::{Node, NO_CHILD};
use super::moments::Cell;
use super::segments::Segments32;
use super::targets::TargetTree;
use super::{TreecodeError, TreecodeStats, F32_CORE_RATIO_MAX};
use crate::aero::simd::{
    add_velocities_f32_range_simd, add_velocities_simd, fast, pair_f32, CoreTerm, Segment32,
    SegmentSlices, VelocitySlicesMut, INV_FOUR_PI,
};
use pulp::{Arch, Simd, WithSimd};

/// Largest target leaf handled by the f32 far field (larger leaves use the f64 far field).
pub(super) const F32_FAR_MAX_LEAF: usize = 256;

/// Far-field cells summed in f32 before the partial sums are added into the f64 output.
pub(super) const F32_FAR_FLUSH: usize = 16;

/// Settings of the error-controlled acceptance for one evaluation.
#[derive(Debug, Clone, Copy)]
pub(super) struct ErrorControl {
    /// `π τ U` (m/s); 0 turns the test off.
    pub(super) scale: f64,
    /// `theta_max²`.
    pub(super) theta_max2: f64,
}

/// Everything the walk needs besides the trees and outputs.
#[derive(Debug, Clone, Copy)]
pub(super) struct Knobs {
    theta2: f64,
    f32_theta2: f64,
    f32_theta: f64,
    f32_far: bool,
    tol: ErrorControl,
}

impl Knobs {
    pub(super) fn new(theta: f64, f32_theta: f64, f32_far: bool, tol: ErrorControl) -> Self {
        let theta2 = theta * theta;
        Self {
            theta2,
            f32_theta2: f32_theta * f32_theta,
            f32_theta,
            f32_far,
            tol: ErrorControl {
                scale: tol.scale,
                theta_max2: tol.theta_max2.max(theta2),
            },
        }
    }

    /// Whether cell `c` may be used through its expansion for targets at least `sqrt(d2)`
    /// from its centre: `b < θ d`, or the strength test (`S b³ ≤ π τ U d³ (d − b)²`, the
    /// octupole-and-beyond remainder bounded with `|M_n| ≤ S bⁿ`, within `b < theta_max d`).
    #[inline(always)]
    fn accept(&self, c: &Cell, d2: f64) -> bool {
        let b2 = c.radius * c.radius;
        if b2 < self.theta2 * d2 {
            return true;
        }
        if self.tol.scale > 0.0 && b2 < self.tol.theta_max2 * d2 {
            let d = d2.sqrt();
            let gap = d - c.radius;
            return c.strength * b2 * c.radius <= self.tol.scale * d2 * d * gap * gap;
        }
        false
    }
}

/// θ and the core radius checked before an evaluation.
pub(super) fn check_knobs(theta: f64, core_radius_m: f64) -> Result<(), TreecodeError> {
    if !(theta > 0.0 && theta <= 1.0) {
        return Err(TreecodeError::InvalidTheta { value: theta });
    }
    if !(core_radius_m.is_finite() && core_radius_m >= 0.0) {
        return Err(TreecodeError::InvalidCoreRadius {
            value: core_radius_m,
        });
    }
    Ok(())
}

/// Distance from `c` to the box `[lo, hi]` (zero inside).
#[inline(always)]
fn box_distance_sq(c: &[f64; 3], lo: &[f64; 3], hi: &[f64; 3]) -> f64 {
    let mut d2 = 0.0;
    for d in 0..3 {
        let e = (lo[d] - c[d]).max(c[d] - hi[d]).max(0.0);
        d2 += e * e;
    }
    d2
}

/// Walks the source tree for every target leaf in `leaves`, writing the velocities of their
/// targets into `ou`, `ov`, `ow` (indexed from the first target of the first leaf).
#[allow(clippy::too_many_arguments)]
pub(super) fn evaluate_range(
    arch: Arch,
    src: &SourceTree,
    tgt: &TargetTree,
    leaves: core::ops::Range<usize>,
    knobs: Knobs,
    core_radius_m: f64,
    ou: &mut [f64],
    ov: &mut [f64],
    ow: &mut [f64],
) -> TreecodeStats {
    arch.dispatch(Op {
        src,
        tgt,
        leaves,
        knobs,
        rc2: core_radius_m * core_radius_m,
        ou,
        ov,
        ow,
    })
}

/// The arguments of [`evaluate_range`], dispatched to the machine's instruction set.
struct Op<'a> {
    src: &'a SourceTree,
    tgt: &'a TargetTree,
    leaves: core::ops::Range<usize>,
    knobs: Knobs,
    rc2: f64,
    ou: &'a mut [f64],
    ov: &'a mut [f64],
    ow: &'a mut [f64],
}

impl WithSimd for Op<'_> {
    type Output = TreecodeStats;
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> TreecodeStats {
        walk(simd, self)
    }
}

/// What every target leaf's walk reads: the source tree, the settings, and the targets of the
/// range in tree order (indexed as the outputs).
struct Walk<'a> {
    src: &'a SourceTree,
    knobs: Knobs,
    rc2: f64,
    tx: &'a [f64],
    ty: &'a [f64],
    tz: &'a [f64],
}

/// One target leaf: its box, its targets `range` of the outputs, and whether its expansions
/// run in f32 about `origin`, its first target.
struct Group {
    lo: [f64; 3],
    hi: [f64; 3],
    range: core::ops::Range<usize>,
    n_t: u64,
    use32: bool,
    origin: [f64; 3],
}

impl Group {
    /// `c` relative to the group's origin, rounded to f32 (the subtraction in f64).
    #[inline(always)]
    fn rel(&self, c: &[f64; 3]) -> [f32; 3] {
        [
            (c[0] - self.origin[0]) as f32,
            (c[1] - self.origin[1]) as f32,
            (c[2] - self.origin[2]) as f32,
        ]
    }
}

/// The f32 side of a group's walk: its targets relative to the origin, the partial sums of the
/// f32 far and near fields, and the work in them since they were last added into f64 (in
/// far-field cells; a near leaf counts half of [`F32_FAR_FLUSH`]).
struct Sums32 {
    loc: [[f32; F32_FAR_MAX_LEAF]; 3],
    acc: [[f32; F32_FAR_MAX_LEAF]; 3],
    pending: usize,
}

impl Sums32 {
    /// Adds the partial sums into `out` after `pending` reached `at`.
    #[inline(always)]
    fn flush_at(&mut self, at: usize, out: &mut VelocitySlicesMut<'_>, g: &Group) {
        if self.pending >= at {
            flush_f32(&mut self.acc, out, g.range.start, g.range.len());
            self.pending = 0;
        }
    }
}

#[inline(always)]
fn walk<S: Simd>(simd: S, op: Op<'_>) -> TreecodeStats {
    let mut stats = TreecodeStats::default();
    let Op {
        src,
        tgt,
        leaves,
        knobs,
        rc2,
        ou,
        ov,
        ow,
    } = op;
    if leaves.is_empty() || src.nodes.is_empty() {
        ou.fill(0.0);
        ov.fill(0.0);
        ow.fill(0.0);
        return stats;
    }
    let base = tgt.nodes[tgt.leaves[leaves.start] as usize].start as usize;
    let w = Walk {
        src,
        knobs,
        rc2,
        tx: &tgt.pts[0][base..base + ou.len()],
        ty: &tgt.pts[1][base..base + ou.len()],
        tz: &tgt.pts[2][base..base + ou.len()],
    };
    let mut out = VelocitySlicesMut {
        u: ou,
        v: ov,
        w: ow,
    };
    let mut stack = [0u32; 128];
    let mut s32 = Sums32 {
        loc: [[0.0; F32_FAR_MAX_LEAF]; 3],
        acc: [[0.0; F32_FAR_MAX_LEAF]; 3],
        pending: 0,
    };
    for li in leaves {
        let g = begin_group(
            &w,
            &tgt.nodes[tgt.leaves[li] as usize],
            base,
            &mut s32,
            &mut out,
        );
        walk_group(simd, &w, &g, &mut stack, &mut s32, &mut out, &mut stats);
        end_group(&g, &mut s32, &mut out);
    }
    stats
}

/// Clears the outputs of the target leaf `leaf` (targets from `base` on) and, for the f32
/// path, its f32 coordinates and sums.
#[inline(always)]
fn begin_group(
    w: &Walk<'_>,
    leaf: &Node,
    base: usize,
    s32: &mut Sums32,
    out: &mut VelocitySlicesMut<'_>,
) -> Group {
    let range = leaf.start as usize - base..leaf.end as usize - base;
    for i in range.clone() {
        out.u[i] = 0.0;
        out.v[i] = 0.0;
        out.w[i] = 0.0;
    }
    let len = range.len();
    let use32 = w.knobs.f32_far && len <= F32_FAR_MAX_LEAF;
    let origin = [w.tx[range.start], w.ty[range.start], w.tz[range.start]];
    if use32 {
        for l in 0..len {
            let i = range.start + l;
            s32.loc[0][l] = (w.tx[i] - origin[0]) as f32;
            s32.loc[1][l] = (w.ty[i] - origin[1]) as f32;
            s32.loc[2][l] = (w.tz[i] - origin[2]) as f32;
            s32.acc[0][l] = 0.0;
            s32.acc[1][l] = 0.0;
            s32.acc[2][l] = 0.0;
        }
    }
    s32.pending = 0;
    Group {
        lo: leaf.lo,
        hi: leaf.hi,
        n_t: len as u64,
        range,
        use32,
        origin,
    }
}

/// The walk of one target leaf, depth first from the root: an accepted cell through its
/// expansion, a source leaf that is not accepted directly, otherwise the children.
#[inline(always)]
fn walk_group<S: Simd>(
    simd: S,
    w: &Walk<'_>,
    g: &Group,
    stack: &mut [u32; 128],
    s32: &mut Sums32,
    out: &mut VelocitySlicesMut<'_>,
    stats: &mut TreecodeStats,
) {
    let src = w.src;
    let mut sp = 1;
    stack[0] = 0;
    while sp > 0 {
        sp -= 1;
        let ni = stack[sp] as usize;
        let cell = &src.cells[ni];
        let node = &src.nodes[ni];
        // `b < θ d` compared squared: no square root per visited cell.
        let d2 = box_distance_sq(&cell.centre, &g.lo, &g.hi);
        if w.knobs.accept(cell, d2) {
            far_cell(simd, w, g, ni, s32, out);
            stats.far_evaluations += g.n_t;
        } else if node.left == NO_CHILD || sp + 2 > stack.len() {
            near_cell(simd, w, g, ni, d2, s32, out, stats);
        } else {
            stack[sp] = node.right;
            stack[sp + 1] = node.left;
            sp += 2;
        }
    }
}

/// Adds the expansion of source cell `ni`: in f32 into the partial sums (added into f64 every
/// [`F32_FAR_FLUSH`] cells) or in f64 into the output.
#[inline(always)]
fn far_cell<S: Simd>(
    simd: S,
    w: &Walk<'_>,
    g: &Group,
    ni: usize,
    s32: &mut Sums32,
    out: &mut VelocitySlicesMut<'_>,
) {
    let cell = &w.src.cells[ni];
    if g.use32 {
        let Sums32 { loc, acc, .. } = s32;
        let [ax, ay, az] = acc;
        far_field(
            simd,
            &w.src.cells32[ni],
            g.rel(&cell.centre),
            [&loc[0][..], &loc[1][..], &loc[2][..]],
            0..g.range.len(),
            [&mut ax[..], &mut ay[..], &mut az[..]],
        );
        s32.pending += 1;
        s32.flush_at(F32_FAR_FLUSH, out, g);
    } else {
        far_field(
            simd,
            &cell.mom,
            cell.centre,
            [w.tx, w.ty, w.tz],
            g.range.clone(),
            [&mut *out.u, &mut *out.v, &mut *out.w],
        );
    }
}

/// Sums the segments of source node `ni` (a leaf that is not accepted, at squared distance
/// `d2`) directly: in f32 when the leaf is far enough (`b < θ_f32 d`) or every segment is well
/// cored ([`F32_CORE_RATIO_MAX`]), into the f32 partial sums on the f32 path, else in f64.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn near_cell<S: Simd>(
    simd: S,
    w: &Walk<'_>,
    g: &Group,
    ni: usize,
    d2: f64,
    s32: &mut Sums32,
    out: &mut VelocitySlicesMut<'_>,
    stats: &mut TreecodeStats,
) {
    let (src, rc2) = (w.src, w.rc2);
    let (cell, node) = (&src.cells[ni], &src.nodes[ni]);
    let b2 = cell.radius * cell.radius;
    let (a, b) = (node.start as usize, node.end as usize);
    let s = &src.segs;
    let segs = SegmentSlices {
        x1: &s.x1[a..b],
        y1: &s.y1[a..b],
        z1: &s.z1[a..b],
        x2: &s.x2[a..b],
        y2: &s.y2[a..b],
        z2: &s.z2[a..b],
        gamma: &s.gamma[a..b],
    };
    let core_term = if src.per_segment_core {
        CoreTerm::PerSegment {
            param: &src.core_param[a..b],
        }
    } else {
        CoreTerm::Radius { rc2 }
    };
    let cored = if src.per_segment_core {
        src.core_ratio[ni] <= F32_CORE_RATIO_MAX
    } else {
        src.core_ratio[ni] <= F32_CORE_RATIO_MAX * rc2
    };
    let Knobs {
        f32_theta,
        f32_theta2,
        ..
    } = w.knobs;
    let near32 = b2 < f32_theta2 * d2 || (f32_theta > 0.0 && cored);
    let pairs = g.n_t * (b - a) as u64;
    let (tx, ty, tz) = (w.tx, w.ty, w.tz);
    if near32 && g.use32 {
        let scale = if src.per_segment_core { 1.0 } else { rc2 };
        let len = g.range.len();
        near_field_f32_simd(
            simd,
            &src.segs32,
            a..b,
            scale,
            g.rel(&cell.centre),
            &s32.loc,
            len,
            &mut s32.acc,
        );
        stats.near_pairs_f32 += pairs;
        s32.pending += F32_FAR_FLUSH / 2;
        s32.flush_at(F32_FAR_FLUSH, out, g);
    } else if near32 {
        let range = g.range.clone();
        add_velocities_f32_range_simd(simd, &segs, tx, ty, tz, range, core_term, 1.0, out);
        stats.near_pairs_f32 += pairs;
    } else {
        let range = g.range.clone();
        add_velocities_simd(simd, &segs, tx, ty, tz, range, core_term, 1.0, out);
        stats.near_pairs += pairs;
    }
}

/// Adds what is left in the f32 partial sums and scales the group's velocities by `1/(4π)`.
#[inline(always)]
fn end_group(g: &Group, s32: &mut Sums32, out: &mut VelocitySlicesMut<'_>) {
    s32.flush_at(1, out, g);
    for i in g.range.clone() {
        out.u[i] *= INV_FOUR_PI;
        out.v[i] *= INV_FOUR_PI;
        out.w[i] *= INV_FOUR_PI;
    }
}

/// Adds the f32 far-field partial sums of a leaf into the f64 output and clears them.
#[inline(always)]
fn flush_f32(
    acc: &mut [[f32; F32_FAR_MAX_LEAF]; 3],
    out: &mut VelocitySlicesMut<'_>,
    start: usize,
    len: usize,
) {
    for l in 0..len {
        out.u[start + l] += f64::from(acc[0][l]);
        out.v[start + l] += f64::from(acc[1][l]);
        out.w[start + l] += f64::from(acc[2][l]);
        acc[0][l] = 0.0;
        acc[1][l] = 0.0;
        acc[2][l] = 0.0;
    }
}

/// Adds 4π × the velocity of the f32 source segments `segs` (one leaf, relative to its centre,
/// which lies at `centre_rel` from the target origin) at the `len` targets `loc` (relative to the
/// target origin) into the f32 accumulators: the segment law of [`crate::aero::simd`] with the
/// offset core, `core[k] · core_scale` the core term (`core_scale` = 1 with per-segment terms,
/// `rc²` with `core[k] = |r0|²`). Targets are shifted once per lane group, `p − centre_rel`, so
/// that nothing per segment is converted on the fly.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn near_field_f32_simd<S: Simd>(
    simd: S,
    s32: &Segments32,
    segs: core::ops::Range<usize>,
    core_scale: f64,
    centre_rel: [f32; 3],
    loc: &[[f32; F32_FAR_MAX_LEAF]; 3],
    len: usize,
    acc: &mut [[f32; F32_FAR_MAX_LEAF]; 3],
) {
    let lanes = S::F32_LANES;
    let fast = fast::token(simd);
    let zero = simd.splat_f32s(0.0);
    let (cx, cy, cz) = splat3::<S, f32>(simd, centre_rel);
    let [ax, ay, az] = &s32.a;
    let [bx, by, bz] = &s32.b;
    let [r0x, r0y, r0z] = &s32.r0;
    let (g, core) = (&s32.gamma[segs.clone()], &s32.core[segs.clone()]);
    let (ax, ay, az) = (&ax[segs.clone()], &ay[segs.clone()], &az[segs.clone()]);
    let (bx, by, bz) = (&bx[segs.clone()], &by[segs.clone()], &bz[segs.clone()]);
    let (r0x, r0y, r0z) = (&r0x[segs.clone()], &r0y[segs.clone()], &r0z[segs.clone()]);
    let n_s = g.len();
    let mut i = 0;
    while i < len {
        let m = lanes.min(len - i);
        let px = simd.sub_f32s(simd.partial_load_f32s(&loc[0][i..i + m]), cx);
        let py = simd.sub_f32s(simd.partial_load_f32s(&loc[1][i..i + m]), cy);
        let pz = simd.sub_f32s(simd.partial_load_f32s(&loc[2][i..i + m]), cz);
        let mut au = zero;
        let mut av = zero;
        let mut aw = zero;
        for k in 0..n_s {
            let (f, (cxk, cyk, czk)) = pair_f32::<S, false>(
                simd,
                fast,
                (px, py, pz),
                Segment32 {
                    a: [ax[k], ay[k], az[k]],
                    b: [bx[k], by[k], bz[k]],
                    r0: [r0x[k], r0y[k], r0z[k]],
                    gamma: g[k],
                    core: (core[k] * core_scale) as f32,
                },
            );
            au = simd.mul_add_f32s(f, cxk, au);
            av = simd.mul_add_f32s(f, cyk, av);
            aw = simd.mul_add_f32s(f, czk, aw);
        }
        for (d, a) in [au, av, aw].into_iter().enumerate() {
            let prev = simd.partial_load_f32s(&acc[d][i..i + m]);
            simd.partial_store_f32s(&mut acc[d][i..i + m], simd.add_f32s(prev, a));
        }
        i += m;
    }
}

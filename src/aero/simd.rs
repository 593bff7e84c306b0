//! Vectorised Biot–Savart kernel for straight vortex segments with the offset (van Garrel) core.
//!
//! The induced velocity of a straight segment from `x1` to `x2` with circulation `Γ` at a point `p` is
//! (`docs/verification.md`, Biot–Savart kernel; van Garrel 2003, as used by
//! OpenFAST's free vortex wake):
//!
//! ```text
//! v = Γ/(4π) · (|r1| + |r2|) / (|r1| |r2| (|r1| |r2| + r1·r2) + (rc |r0|)²) · (r1 × r2),
//! r1 = p − x1,  r2 = p − x2,  r0 = x2 − x1,
//! ```
//!
//! which is Katz & Plotkin Eq. 10.115 rewritten so that it needs two square roots and one division,
//! with the regularising term `(rc |r0|)²` added to the denominator (`rc` = core radius in metres;
//! `rc = 0` gives the singular law, Eq. (10) of the paper).
//!
//! Data are structure-of-arrays slices ([`SegmentSlices`], [`PointSlices`], [`VelocitySlicesMut`]) so
//! the same buffers serve the scalar reference, the SIMD kernel and the treecode. The SIMD kernels put
//! targets in the vector lanes and broadcast one segment at a time, so each target's sum runs over the
//! segments in the same order as the scalar reference: results are independent of how targets are
//! chunked or split across threads. SIMD is reached through [`pulp`] with run-time dispatch
//! ([`pulp::Arch`] picks AVX2+FMA, SSE or scalar on x86-64, NEON on aarch64), never
//! `target-cpu=native`.
//!
//! All functions *add* the induced velocity to the output (so several source sets can be summed
//! into one buffer); clear the output first for a fresh sum.
//!
//! Degenerate pairs (a target on the segment or its extension, at an end point, or a zero-length
//! segment) give exactly zero when `rc = 0` instead of a NaN or rounding noise: the kernel sets the
//! factor to zero when the denominator is below [`DEGENERATE_RATIO`] `× (|r1| |r2|)²` (the target
//! lies within about 1e-6 rad of the segment, between its ends). With a core the denominator is at
//! least `(rc |r0|)²` and the cut-off only acts at the end points, where `r1 × r2 = 0` anyway.

// Kernels index several coupled arrays with one counter; iterator chains would obscure them.
#![allow(clippy::needless_range_loop)]

use pulp::{Arch, Simd, WithSimd};

/// Square roots and divisions without the divider unit, on AVX-512.
///
/// The segment kernels need two square roots and one division per pair, and on x86 those run
/// on the one divider unit, so a pair's time is mostly spent waiting for `vsqrtpd`/`vdivpd`
/// while the multiply and FMA ports idle. AVX-512F
/// has 14-bit estimates of `1/√x` and `1/x` (`vrsqrt14`, `vrcp14`, relative error < 2⁻¹⁴,
/// Intel SDM) that run on the multiply ports; Newton–Raphson steps on the FMA units then double
/// the correct bits each (`y ← y (3/2 − x y²/2)` for `1/√x`, `y ← y + y (1 − x y)` for `1/x`;
/// Muller et al., *Handbook of Floating-Point Arithmetic*, 2nd ed., §4.2.4 and §5.3): two steps
/// give f64 to a few ulp (2⁻¹⁴ → 2⁻²⁷ → 2⁻⁵³ plus rounding), one gives f32 to about one ulp.
/// `√x` is then `x · (1/√x)` and `a / b` is `a · (1/b)`.
///
/// Only pulp's AVX-512 level takes this path: it is recognised by type (`TypeId` of the
/// dispatched token, folded at compile time after monomorphisation). Every other level keeps the
/// exact `sqrt` and `div`, so AVX2, SSE, NEON and scalar results are those of the exact
/// operations, and on any one machine the results are deterministic and independent of the
/// thread split.
pub(crate) mod fast {
    use pulp::Simd;

    /// The AVX-512 token, or an uninhabited type off x86-64.
    #[cfg(target_arch = "x86_64")]
    pub(crate) type Token = pulp::x86::V4;
    /// The AVX-512 token, or an uninhabited type off x86-64.
    #[cfg(not(target_arch = "x86_64"))]
    #[derive(Clone, Copy)]
    pub(crate) enum Token {}

    /// `Some` when `S` is pulp's AVX-512 level.
    #[inline(always)]
    pub(crate) fn token<S: Simd>(simd: S) -> Option<Token> {
        #[cfg(target_arch = "x86_64")]
        if core::any::TypeId::of::<S>() == core::any::TypeId::of::<Token>() {
            // SAFETY: `S` is `Token` (same `TypeId`), so this copies a value of its own type.
            return Some(unsafe { core::mem::transmute_copy::<S, Token>(&simd) });
        }
        let _ = simd;
        None
    }

    /// Reinterprets a vector of `S` as one of `T` (same type when `S` is the AVX-512 level).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn same<A, B>(a: A) -> B {
        assert!(core::mem::size_of::<A>() == core::mem::size_of::<B>());
        // SAFETY: called only with `S::f64s` = `f64x8` ↔ `__m512d` and `S::f32s` = `f32x16` ↔
        // `__m512` once `token` has established that `S` is the AVX-512 level: equal sizes
        // (checked above) and every bit pattern valid for both.
        unsafe { core::mem::transmute_copy::<A, B>(&a) }
    }

    /// `1/√x`, f64 lanes (two Newton steps). `x` must be positive and finite.
    #[inline(always)]
    pub(crate) fn rsqrt_f64s<S: Simd>(simd: S, t: Token, x: S::f64s) -> S::f64s {
        #[cfg(target_arch = "x86_64")]
        {
            let mut y: S::f64s = same(t.avx512f._mm512_rsqrt14_pd(same(x)));
            let mhx = simd.mul_f64s(x, simd.splat_f64s(-0.5));
            let c = simd.splat_f64s(1.5);
            for _ in 0..2 {
                y = simd.mul_f64s(y, simd.mul_add_f64s(mhx, simd.mul_f64s(y, y), c));
            }
            y
        }
        #[cfg(not(target_arch = "x86_64"))]
        match t {}
    }

    /// `1/x`, f64 lanes (two Newton steps).
    #[inline(always)]
    pub(crate) fn recip_f64s<S: Simd>(simd: S, t: Token, x: S::f64s) -> S::f64s {
        #[cfg(target_arch = "x86_64")]
        {
            let mut y: S::f64s = same(t.avx512f._mm512_rcp14_pd(same(x)));
            let mx = simd.neg_f64s(x);
            let one = simd.splat_f64s(1.0);
            for _ in 0..2 {
                y = simd.mul_add_f64s(y, simd.mul_add_f64s(mx, y, one), y);
            }
            y
        }
        #[cfg(not(target_arch = "x86_64"))]
        match t {}
    }

    /// `1/√x`, f32 lanes (one Newton step). `x` must be positive and finite.
    #[inline(always)]
    pub(crate) fn rsqrt_f32s<S: Simd>(simd: S, t: Token, x: S::f32s) -> S::f32s {
        #[cfg(target_arch = "x86_64")]
        {
            let y: S::f32s = same(t.avx512f._mm512_rsqrt14_ps(same(x)));
            let mhx = simd.mul_f32s(x, simd.splat_f32s(-0.5));
            simd.mul_f32s(
                y,
                simd.mul_add_f32s(mhx, simd.mul_f32s(y, y), simd.splat_f32s(1.5)),
            )
        }
        #[cfg(not(target_arch = "x86_64"))]
        match t {}
    }

    /// `1/x`, f32 lanes (one Newton step).
    #[inline(always)]
    pub(crate) fn recip_f32s<S: Simd>(simd: S, t: Token, x: S::f32s) -> S::f32s {
        #[cfg(target_arch = "x86_64")]
        {
            let y: S::f32s = same(t.avx512f._mm512_rcp14_ps(same(x)));
            simd.mul_add_f32s(
                y,
                simd.mul_add_f32s(simd.neg_f32s(x), y, simd.splat_f32s(1.0)),
                y,
            )
        }
        #[cfg(not(target_arch = "x86_64"))]
        match t {}
    }

    /// `√x` (x ≥ 0) through `x · 1/√max(x, tiny)` on AVX-512, else the exact square root.
    #[inline(always)]
    pub(crate) fn sqrt_f64s<S: Simd>(simd: S, t: Option<Token>, x: S::f64s) -> S::f64s {
        match t {
            Some(t) => simd.mul_f64s(
                x,
                rsqrt_f64s(
                    simd,
                    t,
                    simd.max_f64s(x, simd.splat_f64s(f64::MIN_POSITIVE)),
                ),
            ),
            None => simd.sqrt_f64s(x),
        }
    }

    /// `a / b` through `a · 1/b` on AVX-512, else the exact division. A zero `b` gives a NaN
    /// (not an infinity) on the fast path: callers mask degenerate lanes by a comparison.
    #[inline(always)]
    pub(crate) fn div_f64s<S: Simd>(simd: S, t: Option<Token>, a: S::f64s, b: S::f64s) -> S::f64s {
        match t {
            Some(t) => simd.mul_f64s(a, recip_f64s(simd, t, b)),
            None => simd.div_f64s(a, b),
        }
    }

    /// `1/√x` (x > 0) on AVX-512 or through the exact square root and division.
    #[inline(always)]
    pub(crate) fn inv_sqrt_f64s<S: Simd>(simd: S, t: Option<Token>, x: S::f64s) -> S::f64s {
        match t {
            Some(t) => rsqrt_f64s(simd, t, x),
            None => simd.div_f64s(simd.splat_f64s(1.0), simd.sqrt_f64s(x)),
        }
    }

    /// f32 [`sqrt_f64s`].
    #[inline(always)]
    pub(crate) fn sqrt_f32s<S: Simd>(simd: S, t: Option<Token>, x: S::f32s) -> S::f32s {
        match t {
            Some(t) => simd.mul_f32s(
                x,
                rsqrt_f32s(
                    simd,
                    t,
                    simd.max_f32s(x, simd.splat_f32s(f32::MIN_POSITIVE)),
                ),
            ),
            None => simd.sqrt_f32s(x),
        }
    }

    /// f32 `√x` without the clamp of [`sqrt_f32s`]: on the fast path `x = 0` gives a NaN, for
    /// callers whose comparison mask drops such lanes anyway (one operation less a pair).
    #[inline(always)]
    pub(crate) fn sqrt_f32s_masked<S: Simd>(simd: S, t: Option<Token>, x: S::f32s) -> S::f32s {
        match t {
            Some(t) => simd.mul_f32s(x, rsqrt_f32s(simd, t, x)),
            None => simd.sqrt_f32s(x),
        }
    }

    /// f32 [`div_f64s`].
    #[inline(always)]
    pub(crate) fn div_f32s<S: Simd>(simd: S, t: Option<Token>, a: S::f32s, b: S::f32s) -> S::f32s {
        match t {
            Some(t) => simd.mul_f32s(a, recip_f32s(simd, t, b)),
            None => simd.div_f32s(a, b),
        }
    }

    /// f32 [`inv_sqrt_f64s`].
    #[inline(always)]
    pub(crate) fn inv_sqrt_f32s<S: Simd>(simd: S, t: Option<Token>, x: S::f32s) -> S::f32s {
        match t {
            Some(t) => rsqrt_f32s(simd, t, x),
            None => simd.div_f32s(simd.splat_f32s(1.0), simd.sqrt_f32s(x)),
        }
    }
}

/// Relative denominator below which a pair is treated as degenerate (f64 kernels).
pub const DEGENERATE_RATIO: f64 = 1e-12;

/// Relative degenerate threshold of the f32 kernel (about f32 epsilon: below it the f32
/// denominator is rounding noise).
pub const DEGENERATE_RATIO_F32: f32 = 1e-7;

/// The regularising term `(rc |r0|)²` of the offset core, per segment.
#[derive(Debug, Clone, Copy)]
pub enum CoreTerm<'a> {
    /// One core radius for every segment: the term is `rc2 |r0|²` (`rc2` = radius², m²).
    Radius { rc2: f64 },
    /// A stored term per segment, `param[k]` = `(rc_k |r0_k|)²` in m⁴ (the offset-core
    /// parameter of the UVLM's segment sets), indexed like the segment slices.
    PerSegment { param: &'a [f64] },
}

impl CoreTerm<'_> {
    /// The term for segment `k` of squared length `r0_sq`.
    #[inline(always)]
    pub fn value(&self, k: usize, r0_sq: f64) -> f64 {
        match self {
            CoreTerm::Radius { rc2 } => rc2 * r0_sq,
            CoreTerm::PerSegment { param } => param[k],
        }
    }
}

/// 1 / (4π).
pub const INV_FOUR_PI: f64 = 0.25 / core::f64::consts::PI;

/// Floating-point operations per target–segment pair in the vectorised part of the f64 kernel,
/// counting a fused multiply-add as two, a square root and a division as one each: 6 subtractions
/// for `r1`, `r2`; 10 for `|r1|²`, `|r2|²`; 2 square roots; 5 for `r1·r2`; 9 for `r1 × r2`; 4 for the
/// denominator; 2 for `Γ (|r1| + |r2|)`; 1 division; 6 for the three accumulating FMAs. The
/// per-segment scalar work (`rc² |r0|²`, 9 flops, shared by all lanes) and the final `1/(4π)` scaling
/// (per target) are not counted.
pub const FLOPS_PER_PAIR: u64 = 45;

/// Segments as structure-of-arrays: segment `k` runs from `(x1[k], y1[k], z1[k])` to
/// `(x2[k], y2[k], z2[k])` (metres) and carries circulation `gamma[k]` (m²/s), positive by the
/// right-hand rule about the direction `x1 → x2`. All slices must have the same length.
#[derive(Debug, Clone, Copy)]
pub struct SegmentSlices<'a> {
    pub x1: &'a [f64],
    pub y1: &'a [f64],
    pub z1: &'a [f64],
    pub x2: &'a [f64],
    pub y2: &'a [f64],
    pub z2: &'a [f64],
    pub gamma: &'a [f64],
}

impl SegmentSlices<'_> {
    /// Number of segments (the length of the shortest slice, so a mismatch can never read out of
    /// bounds; [`SegmentSlices::is_consistent`] tells whether the lengths agree).
    pub fn len(&self) -> usize {
        self.x1
            .len()
            .min(self.y1.len())
            .min(self.z1.len())
            .min(self.x2.len())
            .min(self.y2.len())
            .min(self.z2.len())
            .min(self.gamma.len())
    }

    /// True when there are no segments.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// True when all seven slices have the same length.
    pub fn is_consistent(&self) -> bool {
        let n = self.x1.len();
        [
            self.y1.len(),
            self.z1.len(),
            self.x2.len(),
            self.y2.len(),
            self.z2.len(),
            self.gamma.len(),
        ]
        .iter()
        .all(|&m| m == n)
    }
}

/// Points (metres) as structure-of-arrays.
#[derive(Debug, Clone, Copy)]
pub struct PointSlices<'a> {
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub z: &'a [f64],
}

impl PointSlices<'_> {
    /// Number of points (shortest slice).
    pub fn len(&self) -> usize {
        self.x.len().min(self.y.len()).min(self.z.len())
    }

    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Velocity output (m/s) as structure-of-arrays, one entry per target point.
#[derive(Debug)]
pub struct VelocitySlicesMut<'a> {
    pub u: &'a mut [f64],
    pub v: &'a mut [f64],
    pub w: &'a mut [f64],
}

impl VelocitySlicesMut<'_> {
    /// Number of entries (shortest slice).
    pub fn len(&self) -> usize {
        self.u.len().min(self.v.len()).min(self.w.len())
    }

    /// True when there are no entries.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Sets every component to zero.
    pub fn fill_zero(&mut self) {
        self.u.fill(0.0);
        self.v.fill(0.0);
        self.w.fill(0.0);
    }
}

/// Scalar reference: adds to `out` the velocity induced at every target by every segment, with the
/// offset core of radius `core_radius_m` (module docs). Plain IEEE operations, no FMA: the
/// yardstick the vectorised kernels are tested against.
pub fn add_velocities_scalar(
    segments: &SegmentSlices<'_>,
    targets: &PointSlices<'_>,
    core_radius_m: f64,
    out: &mut VelocitySlicesMut<'_>,
) {
    let n_t = targets.len().min(out.len());
    let rc2 = core_radius_m * core_radius_m;
    for i in 0..n_t {
        let (px, py, pz) = (targets.x[i], targets.y[i], targets.z[i]);
        let (mut u, mut v, mut w) = (0.0, 0.0, 0.0);
        for k in 0..segments.len() {
            let (du, dv, dw) = segment_velocity_scalar(segments, k, px, py, pz, rc2);
            u += du;
            v += dv;
            w += dw;
        }
        out.u[i] += u * INV_FOUR_PI;
        out.v[i] += v * INV_FOUR_PI;
        out.w[i] += w * INV_FOUR_PI;
    }
}

/// Velocity of segment `k` at `(px, py, pz)` times 4π (scalar, no FMA); `rc2` = core radius².
#[allow(clippy::many_single_char_names)]
#[inline]
fn segment_velocity_scalar(
    s: &SegmentSlices<'_>,
    k: usize,
    px: f64,
    py: f64,
    pz: f64,
    rc2: f64,
) -> (f64, f64, f64) {
    let (r1x, r1y, r1z) = (px - s.x1[k], py - s.y1[k], pz - s.z1[k]);
    let (r2x, r2y, r2z) = (px - s.x2[k], py - s.y2[k], pz - s.z2[k]);
    let (r0x, r0y, r0z) = (s.x2[k] - s.x1[k], s.y2[k] - s.y1[k], s.z2[k] - s.z1[k]);
    let r1 = (r1x * r1x + r1y * r1y + r1z * r1z).sqrt();
    let r2 = (r2x * r2x + r2y * r2y + r2z * r2z).sqrt();
    let dot = r1x * r2x + r1y * r2y + r1z * r2z;
    let r1r2 = r1 * r2;
    let denom = r1r2 * (r1r2 + dot) + rc2 * (r0x * r0x + r0y * r0y + r0z * r0z);
    let f = if denom > DEGENERATE_RATIO * r1r2 * r1r2 {
        s.gamma[k] * (r1 + r2) / denom
    } else {
        0.0
    };
    (
        f * (r1y * r2z - r1z * r2y),
        f * (r1z * r2x - r1x * r2z),
        f * (r1x * r2y - r1y * r2x),
    )
}

/// Vectorised f64 kernel with run-time dispatch: same result as [`add_velocities_scalar`] up to
/// rounding (FMA contraction), in the same summation order.
pub fn add_velocities(
    arch: Arch,
    segments: &SegmentSlices<'_>,
    targets: &PointSlices<'_>,
    core_radius_m: f64,
    out: &mut VelocitySlicesMut<'_>,
) {
    struct Op<'a, 'b, 'c> {
        segments: &'a SegmentSlices<'a>,
        targets: &'b PointSlices<'b>,
        rc2: f64,
        out: &'c mut VelocitySlicesMut<'c>,
    }
    impl WithSimd for Op<'_, '_, '_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: Simd>(self, simd: S) {
            let n = self.targets.len().min(self.out.len());
            add_velocities_simd(
                simd,
                self.segments,
                self.targets.x,
                self.targets.y,
                self.targets.z,
                0..n,
                CoreTerm::Radius { rc2: self.rc2 },
                INV_FOUR_PI,
                self.out,
            );
        }
    }
    // Reborrow `out` for the dispatch; lifetimes are unified by the struct.
    let mut out_local = VelocitySlicesMut {
        u: &mut *out.u,
        v: &mut *out.v,
        w: &mut *out.w,
    };
    let segs = *segments;
    let tgts = *targets;
    arch.dispatch(Op {
        segments: &segs,
        targets: &tgts,
        rc2: core_radius_m * core_radius_m,
        out: &mut out_local,
    });
}

/// The offset-core law's shared pieces for lanes of `r1 = p − a`, `r2 = p − b`:
/// `(|r1|, |r2|, |r1||r2|, |r1||r2| (|r1||r2| + r1·r2) + core)`, the last the denominator of the
/// Katz & Plotkin form with van Garrel's offset core (`biot_savart::kernel`). One sequence of
/// operations for the target-lane kernel here and the influence matrix's segment-lane kernel
/// (`biot_savart::unit_velocities`), so that both round alike.
#[inline(always)]
pub(crate) fn offset_terms<S: Simd>(
    simd: S,
    fast: Option<fast::Token>,
    [r1x, r1y, r1z]: [S::f64s; 3],
    [r2x, r2y, r2z]: [S::f64s; 3],
    core: S::f64s,
) -> (S::f64s, S::f64s, S::f64s, S::f64s) {
    let sq = |x: S::f64s, y: S::f64s, z: S::f64s| {
        simd.mul_add_f64s(z, z, simd.mul_add_f64s(y, y, simd.mul_f64s(x, x)))
    };
    let r1 = fast::sqrt_f64s(simd, fast, sq(r1x, r1y, r1z));
    let r2 = fast::sqrt_f64s(simd, fast, sq(r2x, r2y, r2z));
    let dot = simd.mul_add_f64s(
        r1z,
        r2z,
        simd.mul_add_f64s(r1y, r2y, simd.mul_f64s(r1x, r2x)),
    );
    let r1r2 = simd.mul_f64s(r1, r2);
    let denom = simd.mul_add_f64s(r1r2, simd.add_f64s(r1r2, dot), core);
    (r1, r2, r1r2, denom)
}

/// The lane-parallel f64 kernel, generic over the instruction set: adds `scale ×` (4π × velocity)
/// of all `segments` at the targets with indices in `range` (into the target and output slices),
/// with the offset-core term `core`. Inlined into the caller's dispatched function (the treecode calls it with
/// the SIMD token it already holds).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn add_velocities_simd<S: Simd>(
    simd: S,
    segments: &SegmentSlices<'_>,
    tx: &[f64],
    ty: &[f64],
    tz: &[f64],
    range: core::ops::Range<usize>,
    core_term: CoreTerm<'_>,
    scale: f64,
    out: &mut VelocitySlicesMut<'_>,
) {
    let lanes = S::F64_LANES;
    let n_s = segments.len();
    let (x1, y1, z1) = (
        &segments.x1[..n_s],
        &segments.y1[..n_s],
        &segments.z1[..n_s],
    );
    let (x2, y2, z2) = (
        &segments.x2[..n_s],
        &segments.y2[..n_s],
        &segments.z2[..n_s],
    );
    let gamma = &segments.gamma[..n_s];
    let zero = simd.splat_f64s(0.0);
    let degenerate = simd.splat_f64s(DEGENERATE_RATIO);
    let scale_v = simd.splat_f64s(scale);
    let fast = fast::token(simd);
    let mut i = range.start;
    while i < range.end {
        let m = lanes.min(range.end - i);
        let px = simd.partial_load_f64s(&tx[i..i + m]);
        let py = simd.partial_load_f64s(&ty[i..i + m]);
        let pz = simd.partial_load_f64s(&tz[i..i + m]);
        let mut au = zero;
        let mut av = zero;
        let mut aw = zero;
        for k in 0..n_s {
            let (ax, ay, az) = (x1[k], y1[k], z1[k]);
            let (bx, by, bz) = (x2[k], y2[k], z2[k]);
            let (r0x, r0y, r0z) = (bx - ax, by - ay, bz - az);
            let core = simd.splat_f64s(core_term.value(k, r0x * r0x + r0y * r0y + r0z * r0z));
            let r1x = simd.sub_f64s(px, simd.splat_f64s(ax));
            let r1y = simd.sub_f64s(py, simd.splat_f64s(ay));
            let r1z = simd.sub_f64s(pz, simd.splat_f64s(az));
            let r2x = simd.sub_f64s(px, simd.splat_f64s(bx));
            let r2y = simd.sub_f64s(py, simd.splat_f64s(by));
            let r2z = simd.sub_f64s(pz, simd.splat_f64s(bz));
            let (r1, r2, r1r2, denom) =
                offset_terms(simd, fast, [r1x, r1y, r1z], [r2x, r2y, r2z], core);
            let num = simd.mul_f64s(simd.splat_f64s(gamma[k]), simd.add_f64s(r1, r2));
            let f = fast::div_f64s(simd, fast, num, denom);
            let cut = simd.mul_f64s(simd.mul_f64s(r1r2, r1r2), degenerate);
            let f = simd.select_f64s(simd.greater_than_f64s(denom, cut), f, zero);
            // r1 × r2 = r1 × (r1 − r0) = r0 × r1: two operations a component with r0 broadcast,
            // and no cancellation between two long, nearly parallel vectors for a distant target.
            let cx = simd.mul_add_f64s(
                simd.splat_f64s(r0y),
                r1z,
                simd.mul_f64s(simd.splat_f64s(-r0z), r1y),
            );
            let cy = simd.mul_add_f64s(
                simd.splat_f64s(r0z),
                r1x,
                simd.mul_f64s(simd.splat_f64s(-r0x), r1z),
            );
            let cz = simd.mul_add_f64s(
                simd.splat_f64s(r0x),
                r1y,
                simd.mul_f64s(simd.splat_f64s(-r0y), r1x),
            );
            au = simd.mul_add_f64s(f, cx, au);
            av = simd.mul_add_f64s(f, cy, av);
            aw = simd.mul_add_f64s(f, cz, aw);
        }
        let ou = simd.partial_load_f64s(&out.u[i..i + m]);
        let ov = simd.partial_load_f64s(&out.v[i..i + m]);
        let ow = simd.partial_load_f64s(&out.w[i..i + m]);
        simd.partial_store_f64s(&mut out.u[i..i + m], simd.mul_add_f64s(au, scale_v, ou));
        simd.partial_store_f64s(&mut out.v[i..i + m], simd.mul_add_f64s(av, scale_v, ov));
        simd.partial_store_f64s(&mut out.w[i..i + m], simd.mul_add_f64s(aw, scale_v, ow));
        i += m;
    }
}

/// Largest number of segments summed in f32 before the partial sum is added to the f64
/// accumulator in [`add_velocities_f32`].
pub const F32_BLOCK: usize = 64;

/// Mixed-precision variant for far-field use: coordinates are shifted to a local origin (the first
/// target of each lane group) in f64 and rounded to f32, the kernel runs in f32 (twice the lanes
/// of f64), partial sums over blocks of at most [`F32_BLOCK`] segments are kept in f32 and then
/// added to f64 accumulators. Runs of [`F32_TARGET_RUN`] consecutive targets share the origin, so
/// pass targets in a spatially coherent order (as a treecode leaf or a lattice row gives them).
/// Intended for segments well separated from the targets (distance a
/// few times the segment length or more), where the relative error stays near f32 rounding
/// (~1e-6; see `tests/treecode_kernel.rs`). Close to a segment the f32 cancellation in
/// `|r1||r2| + r1·r2` degrades it: use [`add_velocities`] there.
pub fn add_velocities_f32(
    arch: Arch,
    segments: &SegmentSlices<'_>,
    targets: &PointSlices<'_>,
    core_radius_m: f64,
    out: &mut VelocitySlicesMut<'_>,
) {
    struct Op<'a, 'b, 'c> {
        segments: &'a SegmentSlices<'a>,
        targets: &'b PointSlices<'b>,
        rc2: f64,
        out: &'c mut VelocitySlicesMut<'c>,
    }
    impl WithSimd for Op<'_, '_, '_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: Simd>(self, simd: S) {
            add_velocities_f32_simd(simd, self.segments, self.targets, self.rc2, self.out);
        }
    }
    let mut out_local = VelocitySlicesMut {
        u: &mut *out.u,
        v: &mut *out.v,
        w: &mut *out.w,
    };
    let segs = *segments;
    let tgts = *targets;
    arch.dispatch(Op {
        segments: &segs,
        targets: &tgts,
        rc2: core_radius_m * core_radius_m,
        out: &mut out_local,
    });
}

/// Targets sharing one local origin in [`add_velocities_f32`].
pub const F32_TARGET_RUN: usize = 64;

/// Largest f32 lane count handled (AVX-512 has 16).
const MAX_F32_LANES: usize = 16;

/// Standalone driver: runs of [`F32_TARGET_RUN`] targets share one local origin (their first
/// target), so the per-segment f64 → f32 conversion is amortised over several lane groups while
/// the origin stays within the targets' own neighbourhood.
#[inline(always)]
fn add_velocities_f32_simd<S: Simd>(
    simd: S,
    segments: &SegmentSlices<'_>,
    targets: &PointSlices<'_>,
    rc2: f64,
    out: &mut VelocitySlicesMut<'_>,
) {
    let n_t = targets.len().min(out.len());
    let mut i = 0;
    while i < n_t {
        let m = F32_TARGET_RUN.min(n_t - i);
        add_velocities_f32_range_simd(
            simd,
            segments,
            targets.x,
            targets.y,
            targets.z,
            i..i + m,
            CoreTerm::Radius { rc2 },
            INV_FOUR_PI,
            out,
        );
        i += m;
    }
}

/// Three f32 lane vectors (x, y, z).
pub(crate) type Vec3s<S> = (<S as Simd>::f32s, <S as Simd>::f32s, <S as Simd>::f32s);

/// One segment of the f32 kernels, in the targets' local coordinates.
#[derive(Clone, Copy)]
pub(crate) struct Segment32 {
    pub a: [f32; 3],
    pub b: [f32; 3],
    /// `b − a`, rounded from the f64 difference.
    pub r0: [f32; 3],
    pub gamma: f32,
    /// The offset-core term `(rc |r0|)²`.
    pub core: f32,
}

/// The segment law of the module docs in f32 for one segment and a lane group of targets `p`:
/// returns `(f, r0 × r1)` with `f = Γ (|r1| + |r2|) / (|r1||r2| (|r1||r2| + r1·r2) + core)`,
/// so that the caller accumulates `f · (r0 × r1)` (= `f · (r1 × r2)`, two operations a component
/// with `r0` broadcast) with fused multiply-adds. `GUARDED`: the general kernel, with the square
/// roots' arguments clamped and the relative degenerate cut-off ([`DEGENERATE_RATIO_F32`]);
/// without it the lanes are kept where the denominator is positive, which is enough where the
/// caller knows every segment is well cored or far from every target (the treecode's f32 near
/// field) and saves four operations a pair.
#[inline(always)]
pub(crate) fn pair_f32<S: Simd, const GUARDED: bool>(
    simd: S,
    fast: Option<fast::Token>,
    (px, py, pz): (S::f32s, S::f32s, S::f32s),
    sg: Segment32,
) -> (S::f32s, Vec3s<S>) {
    let zero = simd.splat_f32s(0.0);
    let r1x = simd.sub_f32s(px, simd.splat_f32s(sg.a[0]));
    let r1y = simd.sub_f32s(py, simd.splat_f32s(sg.a[1]));
    let r1z = simd.sub_f32s(pz, simd.splat_f32s(sg.a[2]));
    let r2x = simd.sub_f32s(px, simd.splat_f32s(sg.b[0]));
    let r2y = simd.sub_f32s(py, simd.splat_f32s(sg.b[1]));
    let r2z = simd.sub_f32s(pz, simd.splat_f32s(sg.b[2]));
    let r1sq = simd.mul_add_f32s(
        r1z,
        r1z,
        simd.mul_add_f32s(r1y, r1y, simd.mul_f32s(r1x, r1x)),
    );
    let r2sq = simd.mul_add_f32s(
        r2z,
        r2z,
        simd.mul_add_f32s(r2y, r2y, simd.mul_f32s(r2x, r2x)),
    );
    let (r1, r2) = if GUARDED {
        (
            fast::sqrt_f32s(simd, fast, r1sq),
            fast::sqrt_f32s(simd, fast, r2sq),
        )
    } else {
        (
            fast::sqrt_f32s_masked(simd, fast, r1sq),
            fast::sqrt_f32s_masked(simd, fast, r2sq),
        )
    };
    let dot = simd.mul_add_f32s(
        r1z,
        r2z,
        simd.mul_add_f32s(r1y, r2y, simd.mul_f32s(r1x, r2x)),
    );
    let r1r2 = simd.mul_f32s(r1, r2);
    let denom = simd.mul_add_f32s(r1r2, simd.add_f32s(r1r2, dot), simd.splat_f32s(sg.core));
    let num = simd.mul_f32s(simd.splat_f32s(sg.gamma), simd.add_f32s(r1, r2));
    let f = fast::div_f32s(simd, fast, num, denom);
    let keep = if GUARDED {
        let cut = simd.mul_f32s(
            simd.mul_f32s(r1r2, r1r2),
            simd.splat_f32s(DEGENERATE_RATIO_F32),
        );
        simd.greater_than_f32s(denom, cut)
    } else {
        simd.greater_than_f32s(denom, zero)
    };
    let f = simd.select_f32s(keep, f, zero);
    let r0 = sg.r0;
    let cx = simd.mul_add_f32s(
        simd.splat_f32s(r0[1]),
        r1z,
        simd.mul_f32s(simd.splat_f32s(-r0[2]), r1y),
    );
    let cy = simd.mul_add_f32s(
        simd.splat_f32s(r0[2]),
        r1x,
        simd.mul_f32s(simd.splat_f32s(-r0[0]), r1z),
    );
    let cz = simd.mul_add_f32s(
        simd.splat_f32s(r0[0]),
        r1y,
        simd.mul_f32s(simd.splat_f32s(-r0[1]), r1x),
    );
    (f, (cx, cy, cz))
}

/// Mixed-precision kernel over the targets `range`: coordinates relative to the first target of
/// the range (f64 subtraction, then rounded to f32), f32 arithmetic over blocks of at most
/// [`F32_BLOCK`] segments, each block's partial sums added to the f64 output times `scale`. The
/// targets of `range` should be close together (a treecode leaf, or one lane group).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn add_velocities_f32_range_simd<S: Simd>(
    simd: S,
    segments: &SegmentSlices<'_>,
    tx: &[f64],
    ty: &[f64],
    tz: &[f64],
    range: core::ops::Range<usize>,
    core_term: CoreTerm<'_>,
    scale: f64,
    out: &mut VelocitySlicesMut<'_>,
) {
    if range.is_empty() {
        return;
    }
    let lanes = S::F32_LANES.min(MAX_F32_LANES);
    let n_s = segments.len();
    let zero = simd.splat_f32s(0.0);
    let fast = fast::token(simd);
    let (ox, oy, oz) = (tx[range.start], ty[range.start], tz[range.start]);
    let mut sa = [[0.0_f32; F32_BLOCK]; 3];
    let mut sb = [[0.0_f32; F32_BLOCK]; 3];
    let mut sr = [[0.0_f32; F32_BLOCK]; 3];
    let mut sg = [0.0_f32; F32_BLOCK];
    let mut sc = [0.0_f32; F32_BLOCK];
    let mut local = [[0.0_f32; MAX_F32_LANES]; 3];
    let mut block = [[0.0_f32; MAX_F32_LANES]; 3];
    let mut k0 = 0;
    while k0 < n_s {
        let k1 = (k0 + F32_BLOCK).min(n_s);
        for k in k0..k1 {
            let q = k - k0;
            let a = [
                segments.x1[k] - ox,
                segments.y1[k] - oy,
                segments.z1[k] - oz,
            ];
            let b = [
                segments.x2[k] - ox,
                segments.y2[k] - oy,
                segments.z2[k] - oz,
            ];
            for d in 0..3 {
                sa[d][q] = a[d] as f32;
                sb[d][q] = b[d] as f32;
            }
            let r0 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            for d in 0..3 {
                sr[d][q] = r0[d] as f32;
            }
            sc[q] = core_term.value(k, r0[0] * r0[0] + r0[1] * r0[1] + r0[2] * r0[2]) as f32;
            sg[q] = segments.gamma[k] as f32;
        }
        let mut i = range.start;
        while i < range.end {
            let m = lanes.min(range.end - i);
            for l in 0..m {
                local[0][l] = (tx[i + l] - ox) as f32;
                local[1][l] = (ty[i + l] - oy) as f32;
                local[2][l] = (tz[i + l] - oz) as f32;
            }
            let px = simd.partial_load_f32s(&local[0][..m]);
            let py = simd.partial_load_f32s(&local[1][..m]);
            let pz = simd.partial_load_f32s(&local[2][..m]);
            let mut au = zero;
            let mut av = zero;
            let mut aw = zero;
            for q in 0..k1 - k0 {
                let (f, (cx, cy, cz)) = pair_f32::<S, true>(
                    simd,
                    fast,
                    (px, py, pz),
                    Segment32 {
                        a: [sa[0][q], sa[1][q], sa[2][q]],
                        b: [sb[0][q], sb[1][q], sb[2][q]],
                        r0: [sr[0][q], sr[1][q], sr[2][q]],
                        gamma: sg[q],
                        core: sc[q],
                    },
                );
                au = simd.mul_add_f32s(f, cx, au);
                av = simd.mul_add_f32s(f, cy, av);
                aw = simd.mul_add_f32s(f, cz, aw);
            }
            simd.partial_store_f32s(&mut block[0][..m], au);
            simd.partial_store_f32s(&mut block[1][..m], av);
            simd.partial_store_f32s(&mut block[2][..m], aw);
            for l in 0..m {
                out.u[i + l] += f64::from(block[0][l]) * scale;
                out.v[i + l] += f64::from(block[1][l]) * scale;
                out.w[i + l] += f64::from(block[2][l]) * scale;
            }
            i += m;
        }
        k0 = k1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit-circulation segment of length 2 along x, centred at the origin, seen from (0, 1, 0):
    /// Katz & Plotkin Eq. 2.68 gives |v| = Γ/(4π h) (cos θ1 − cos θ2) = (1/(4π)) · 2/√2, along +z
    /// for a target on +y (right-hand rule about +x), with no core.
    #[test]
    fn single_segment_matches_closed_form() {
        let seg = SegmentSlices {
            x1: &[-1.0],
            y1: &[0.0],
            z1: &[0.0],
            x2: &[1.0],
            y2: &[0.0],
            z2: &[0.0],
            gamma: &[1.0],
        };
        let tgt = PointSlices {
            x: &[0.0],
            y: &[1.0],
            z: &[0.0],
        };
        let (mut u, mut v, mut w) = ([0.0], [0.0], [0.0]);
        let mut out = VelocitySlicesMut {
            u: &mut u,
            v: &mut v,
            w: &mut w,
        };
        add_velocities_scalar(&seg, &tgt, 0.0, &mut out);
        let expected = INV_FOUR_PI * 2.0 / 2.0_f64.sqrt();
        assert!((w[0] - expected).abs() < 1e-15, "{} vs {expected}", w[0]);
        assert_eq!(u[0], 0.0);
        assert_eq!(v[0], 0.0);
    }
}

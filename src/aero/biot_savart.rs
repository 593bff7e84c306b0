//! The Biot–Savart law for straight vortex segments (Eq. (10) of the paper) with a vortex core,
//! evaluated over structure-of-arrays segment sets.
//!
//! A segment from `a` to `b` of circulation Γ induces at `p`, with `r1 = p − a`, `r2 = p − b`,
//! `r0 = b − a`:
//!
//! `v = Γ/(4π) · (r1 × r2) · r0·(r1/|r1| − r2/|r2|) / |r1 × r2|²` (Katz & Plotkin Eq. 10.115),
//!
//! or in the equivalent form used by the offset core (Bertin & Smith; van Garrel),
//! `v = Γ/(4π) · (|r1| + |r2|) (r1 × r2) / (|r1||r2| (|r1||r2| + r1·r2))`.
//!
//! Cores ([`CoreModel`]), with `h` the distance from `p` to the segment's line and `r_c` the core
//! radius:
//! - `Offset` (van Garrel, used by OpenFAST's free vortex wake; `docs/verification.md`,
//!   Biot–Savart kernel): `(r_c |r0|)²` added to the denominator of the second form;
//! - `Vatistas` (n = 2): the singular velocity times `h² / sqrt(r_c⁴ + h⁴)`;
//! - `LambOseen`: times `1 − exp(−1.25643 h² / r_c²)`;
//! - `Rankine`: times `min(1, h² / r_c²)` (solid-body rotation inside the core).
//!
//! All four vanish on the segment's axis, so a point on a filament (a wake crossing a surface)
//! gets a finite velocity. With `r_c = 0` every form reduces to the plain law, and points on the
//! axis get zero (the usual cut-off of the singularity).
//!
//! The evaluation loops run over segments in fixed-width lanes with independent accumulators so
//! that the compiler vectorises them; every shared segment of a lattice is stored once with its
//! net circulation.

use crate::config::aero::CoreModel;

/// 1 / (4π).
pub const INV_FOUR_PI: f64 = 0.25 / std::f64::consts::PI;
/// Lamb–Oseen constant α in `1 − exp(−α h²/r_c²)` (velocity peak at `h = r_c`).
pub const LAMB_OSEEN_ALPHA: f64 = 1.25643;
/// Width of the unrolled lanes of the evaluation loops.
pub const LANES: usize = 8;
/// Relative size below which a kernel denominator counts as zero (point on a filament, no core).
const TINY: f64 = 1e-300;

/// The vortex-core model and the per-segment parameter it needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Core {
    pub model: CoreModel,
}

impl Core {
    /// The per-segment core parameter stored with a segment of length `len_m` and core radius
    /// `rc_m`: `(r_c |r0|)²` (offset), `r_c⁴` (Vatistas), `α / r_c²` (Lamb–Oseen; 0 for no core),
    /// `r_c²` (Rankine).
    pub fn parameter(&self, rc_m: f64, len_m: f64) -> f64 {
        match self.model {
            CoreModel::Offset => (rc_m * len_m) * (rc_m * len_m),
            CoreModel::Vatistas => rc_m.powi(4),
            CoreModel::LambOseen => {
                if rc_m > 0.0 {
                    LAMB_OSEEN_ALPHA / (rc_m * rc_m)
                } else {
                    0.0
                }
            }
            CoreModel::Rankine => rc_m * rc_m,
        }
    }
}

/// A set of straight vortex segments, structure of arrays, with net circulation and core
/// parameter per segment. Capacity is fixed at construction; `push` beyond it is a logic error
/// reported by returning `false`.
#[derive(Debug, Clone, Default)]
pub struct Segments {
    pub xa: Vec<f64>,
    pub ya: Vec<f64>,
    pub za: Vec<f64>,
    pub xb: Vec<f64>,
    pub yb: Vec<f64>,
    pub zb: Vec<f64>,
    /// Net circulation, m²/s.
    pub gamma: Vec<f64>,
    /// Core parameter ([`Core::parameter`]).
    pub core: Vec<f64>,
    len: usize,
    padded: usize,
}

impl Segments {
    /// Room for `capacity` segments (rounded up to whole lanes).
    pub fn with_capacity(capacity: usize) -> Self {
        let cap = capacity.div_ceil(LANES) * LANES + LANES;
        let z = || vec![0.0; cap];
        Self {
            xa: z(),
            ya: z(),
            za: z(),
            xb: z(),
            yb: z(),
            zb: z(),
            gamma: z(),
            core: z(),
            len: 0,
            padded: 0,
        }
    }
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    pub fn capacity(&self) -> usize {
        self.xa.len()
    }
    pub fn clear(&mut self) {
        self.len = 0;
        self.padded = 0;
    }
    /// Appends a segment; returns `false` (and stores nothing) when full.
    #[inline]
    pub fn push(&mut self, a: [f64; 3], b: [f64; 3], gamma: f64, core: f64) -> bool {
        let i = self.len;
        if i >= self.xa.len() {
            return false;
        }
        self.xa[i] = a[0];
        self.ya[i] = a[1];
        self.za[i] = a[2];
        self.xb[i] = b[0];
        self.yb[i] = b[1];
        self.zb[i] = b[2];
        self.gamma[i] = gamma;
        self.core[i] = core;
        self.len = i + 1;
        true
    }
    /// Pads with zero-circulation segments up to a whole number of lanes, so that evaluation
    /// loops need no remainder. Call after the last `push` and before evaluating.
    pub fn seal(&mut self) {
        let n = self.len.div_ceil(LANES) * LANES;
        for i in self.len..n {
            self.xa[i] = 0.0;
            self.ya[i] = 0.0;
            self.za[i] = 0.0;
            self.xb[i] = 1.0;
            self.yb[i] = 0.0;
            self.zb[i] = 0.0;
            self.gamma[i] = 0.0;
            self.core[i] = 1.0;
        }
        self.padded = n;
    }
}

/// Velocity per unit circulation (already divided by 4π) induced at `p` by the segment `a → b`
/// with core parameter `core`; scalar reference version of the lane kernels.
#[inline]
pub fn segment_velocity(
    model: CoreModel,
    p: [f64; 3],
    a: [f64; 3],
    b: [f64; 3],
    core: f64,
) -> [f64; 3] {
    let r = match model {
        CoreModel::Offset => {
            kernel::<OFFSET>(p[0], p[1], p[2], a[0], a[1], a[2], b[0], b[1], b[2], core)
        }
        CoreModel::Vatistas => {
            kernel::<VATISTAS>(p[0], p[1], p[2], a[0], a[1], a[2], b[0], b[1], b[2], core)
        }
        CoreModel::LambOseen => {
            kernel::<LAMB_OSEEN>(p[0], p[1], p[2], a[0], a[1], a[2], b[0], b[1], b[2], core)
        }
        CoreModel::Rankine => {
            kernel::<RANKINE>(p[0], p[1], p[2], a[0], a[1], a[2], b[0], b[1], b[2], core)
        }
    };
    [r.0 * INV_FOUR_PI, r.1 * INV_FOUR_PI, r.2 * INV_FOUR_PI]
}

const OFFSET: u8 = 0;
const VATISTAS: u8 = 1;
const LAMB_OSEEN: u8 = 2;
const RANKINE: u8 = 3;

/// The regularised kernel without the 1/(4π) factor; `MODEL` is a compile-time constant so
/// that each lane loop is specialised and branch-free.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn kernel<const MODEL: u8>(
    px: f64,
    py: f64,
    pz: f64,
    ax: f64,
    ay: f64,
    az: f64,
    bx: f64,
    by: f64,
    bz: f64,
    core: f64,
) -> (f64, f64, f64) {
    let (r1x, r1y, r1z) = (px - ax, py - ay, pz - az);
    let (r2x, r2y, r2z) = (px - bx, py - by, pz - bz);
    let cx = r1y * r2z - r1z * r2y;
    let cy = r1z * r2x - r1x * r2z;
    let cz = r1x * r2y - r1y * r2x;
    let n1 = (r1x * r1x + r1y * r1y + r1z * r1z).sqrt();
    let n2 = (r2x * r2x + r2y * r2y + r2z * r2z).sqrt();
    let f = if MODEL == OFFSET {
        let d = n1 * n2 * (n1 * n2 + r1x * r2x + r1y * r2y + r1z * r2z) + core;
        let f = (n1 + n2) / d;
        if d > TINY {
            f
        } else {
            0.0
        }
    } else {
        let (r0x, r0y, r0z) = (bx - ax, by - ay, bz - az);
        let l2 = r0x * r0x + r0y * r0y + r0z * r0z;
        let c2 = cx * cx + cy * cy + cz * cz;
        let i1 = 1.0 / n1.max(TINY);
        let i2 = 1.0 / n2.max(TINY);
        let dot =
            r0x * (r1x * i1 - r2x * i2) + r0y * (r1y * i1 - r2y * i2) + r0z * (r1z * i1 - r2z * i2);
        // h² = |r1 × r2|² / |r0|²; the factor is g(h)/(h² |r0|²).
        let h2 = c2 / l2.max(TINY);
        let q = if MODEL == VATISTAS {
            let den = (core + h2 * h2).sqrt() * l2;
            let q = 1.0 / den;
            if den > TINY {
                q
            } else {
                0.0
            }
        } else if MODEL == RANKINE {
            let den = h2.max(core) * l2;
            let q = 1.0 / den;
            if den > TINY {
                q
            } else {
                0.0
            }
        } else {
            // Lamb–Oseen; core = α / r_c² (0: no core).
            if c2 > TINY {
                let g = if core > 0.0 {
                    -(-core * h2).exp_m1()
                } else {
                    1.0
                };
                g / c2
            } else if core > 0.0 {
                core / l2.max(TINY)
            } else {
                0.0
            }
        };
        dot * q
    };
    (cx * f, cy * f, cz * f)
}

/// Velocity per unit circulation (divided by 4π) induced at `p` by a semi-infinite filament
/// starting at `a` and running to infinity along the unit vector `d`:
/// `v = (d × r1)(1 + d·r1/|r1|) / |d × r1|²` (the finite law with the far end at infinity),
/// regularised with the same core model acting on the distance `h = |d × r1|` (the offset core
/// becomes `h² + r_c²`).
#[inline]
pub fn semi_infinite_velocity(
    model: CoreModel,
    p: [f64; 3],
    a: [f64; 3],
    d: [f64; 3],
    rc_m: f64,
) -> [f64; 3] {
    let r1 = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let c = [
        d[1] * r1[2] - d[2] * r1[1],
        d[2] * r1[0] - d[0] * r1[2],
        d[0] * r1[1] - d[1] * r1[0],
    ];
    let h2 = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
    let n1 = (r1[0] * r1[0] + r1[1] * r1[1] + r1[2] * r1[2]).sqrt();
    if n1 <= TINY {
        return [0.0; 3];
    }
    let along = 1.0 + (d[0] * r1[0] + d[1] * r1[1] + d[2] * r1[2]) / n1;
    let rc2 = rc_m * rc_m;
    let q = match model {
        CoreModel::Offset => 1.0 / (h2 + rc2).max(TINY),
        CoreModel::Vatistas => 1.0 / (rc2 * rc2 + h2 * h2).sqrt().max(TINY),
        CoreModel::Rankine => 1.0 / h2.max(rc2).max(TINY),
        CoreModel::LambOseen => {
            if rc2 > 0.0 {
                if h2 > TINY {
                    -(-LAMB_OSEEN_ALPHA * h2 / rc2).exp_m1() / h2
                } else {
                    LAMB_OSEEN_ALPHA / rc2
                }
            } else if h2 > TINY {
                1.0 / h2
            } else {
                0.0
            }
        }
    };
    let f = along * q * INV_FOUR_PI;
    [c[0] * f, c[1] * f, c[2] * f]
}

/// Velocity that every segment of `segs` induces at `p`, m/s. Segments whose midpoint is
/// farther than `cutoff_m` from `p` are left out (far-field cut-off, Section III of the paper);
/// `None` evaluates all. `segs` must be sealed.
pub fn velocity_at(
    model: CoreModel,
    segs: &Segments,
    p: [f64; 3],
    cutoff_m: Option<f64>,
) -> [f64; 3] {
    let mut out = [[0.0; 3]];
    add_velocities(model, segs, &[p], cutoff_m, &mut out);
    out[0]
}

/// Induced velocities at many points: `out[k] += v(points[k])`. Uses AVX2 when the processor
/// has it (detected at run time), the portable lane loop otherwise.
pub fn add_velocities(
    model: CoreModel,
    segs: &Segments,
    points: &[[f64; 3]],
    cutoff_m: Option<f64>,
    out: &mut [[f64; 3]],
) {
    let cut2 = cutoff_m.map(|c| c * c).unwrap_or(f64::INFINITY);
    macro_rules! go {
        ($m:expr) => {
            if cutoff_m.is_some() {
                dispatch_points::<{ $m }, true>(segs, points, cut2, out)
            } else {
                dispatch_points::<{ $m }, false>(segs, points, cut2, out)
            }
        };
    }
    match model {
        CoreModel::Offset => go!(OFFSET),
        CoreModel::Vatistas => go!(VATISTAS),
        CoreModel::LambOseen => go!(LAMB_OSEEN),
        CoreModel::Rankine => go!(RANKINE),
    }
}

#[inline(always)]
fn dispatch_points<const MODEL: u8, const CUT: bool>(
    s: &Segments,
    points: &[[f64; 3]],
    cut2: f64,
    out: &mut [[f64; 3]],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the processor supports AVX2 and FMA (checked just above).
            unsafe { points_avx2::<MODEL, CUT>(s, points, cut2, out) };
            return;
        }
    }
    points_lanes::<MODEL, CUT>(s, points, cut2, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn points_avx2<const MODEL: u8, const CUT: bool>(
    s: &Segments,
    points: &[[f64; 3]],
    cut2: f64,
    out: &mut [[f64; 3]],
) {
    if MODEL == OFFSET {
        let n = s.padded;
        for (p, o) in points.iter().zip(out.iter_mut()) {
            // SAFETY: AVX2 and FMA are enabled for this function; `n` is a multiple of LANES
            // within the arrays' length (see `Segments::seal`).
            let v = unsafe { offset_sum_avx2::<CUT>(s, n, *p, cut2) };
            o[0] += v[0];
            o[1] += v[1];
            o[2] += v[2];
        }
    } else {
        points_lanes::<MODEL, CUT>(s, points, cut2, out)
    }
}

/// Smallest and largest arguments of the vector reciprocal square root and reciprocal (their
/// single-precision seeds): squared distances and kernel denominators are clamped into this
/// range, and a denominator below `VEC_LO` counts as zero (a point on a filament), as `TINY`
/// does in the scalar kernel.
#[cfg(target_arch = "x86_64")]
const VEC_LO: f64 = 1e-30;
#[cfg(target_arch = "x86_64")]
const VEC_HI: f64 = 1e30;

/// `1/sqrt(x)` to about 1e-13: single-precision seed refined by two Newton steps
/// `y ← y (3/2 − x y²/2)`.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
fn inv_sqrt(
    x: std::arch::x86_64::__m256d,
    lo: std::arch::x86_64::__m256d,
    hi: std::arch::x86_64::__m256d,
    three_halves: std::arch::x86_64::__m256d,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let x = _mm256_min_pd(_mm256_max_pd(x, lo), hi);
    let mut y = _mm256_cvtps_pd(_mm_rsqrt_ps(_mm256_cvtpd_ps(x)));
    let hx = _mm256_mul_pd(x, _mm256_set1_pd(0.5));
    for _ in 0..2 {
        let t = _mm256_fnmadd_pd(hx, _mm256_mul_pd(y, y), three_halves);
        y = _mm256_mul_pd(y, t);
    }
    y
}

/// `1/x` to about 1e-13: single-precision seed refined by two Newton steps `y ← y (2 − x y)`.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
fn reciprocal(
    x: std::arch::x86_64::__m256d,
    lo: std::arch::x86_64::__m256d,
    hi: std::arch::x86_64::__m256d,
    two: std::arch::x86_64::__m256d,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let x = _mm256_min_pd(_mm256_max_pd(x, lo), hi);
    let mut y = _mm256_cvtps_pd(_mm_rcp_ps(_mm256_cvtpd_ps(x)));
    for _ in 0..2 {
        y = _mm256_mul_pd(y, _mm256_fnmadd_pd(x, y, two));
    }
    y
}

/// The offset-core kernel summed over all segments with explicit AVX2/FMA vectors, four
/// segments per vector, two vectors per iteration; square roots and the division use
/// single-precision seeds refined by Newton steps (relative error about 1e-13).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn offset_sum_avx2<const CUT: bool>(
    s: &Segments,
    n: usize,
    p: [f64; 3],
    cut2: f64,
) -> [f64; 3] {
    use std::arch::x86_64::*;
    debug_assert!(n.is_multiple_of(8) && n <= s.xa.len());
    let px = _mm256_set1_pd(p[0]);
    let py = _mm256_set1_pd(p[1]);
    let pz = _mm256_set1_pd(p[2]);
    let half = _mm256_set1_pd(0.5);
    let lo = _mm256_set1_pd(VEC_LO);
    let hi = _mm256_set1_pd(VEC_HI);
    let three_halves = _mm256_set1_pd(1.5);
    let two = _mm256_set1_pd(2.0);
    let cut = _mm256_set1_pd(cut2);
    let mut acc = [_mm256_setzero_pd(); 6];
    let mut i = 0;
    while i < n {
        for u in 0..2 {
            let o = i + 4 * u;
            // SAFETY: o + 4 <= n <= len of every array.
            let (ax, ay, az, bx, by, bz, g, k) = unsafe {
                (
                    _mm256_loadu_pd(s.xa.as_ptr().add(o)),
                    _mm256_loadu_pd(s.ya.as_ptr().add(o)),
                    _mm256_loadu_pd(s.za.as_ptr().add(o)),
                    _mm256_loadu_pd(s.xb.as_ptr().add(o)),
                    _mm256_loadu_pd(s.yb.as_ptr().add(o)),
                    _mm256_loadu_pd(s.zb.as_ptr().add(o)),
                    _mm256_loadu_pd(s.gamma.as_ptr().add(o)),
                    _mm256_loadu_pd(s.core.as_ptr().add(o)),
                )
            };
            let r1x = _mm256_sub_pd(px, ax);
            let r1y = _mm256_sub_pd(py, ay);
            let r1z = _mm256_sub_pd(pz, az);
            let r2x = _mm256_sub_pd(px, bx);
            let r2y = _mm256_sub_pd(py, by);
            let r2z = _mm256_sub_pd(pz, bz);
            let cx = _mm256_fmsub_pd(r1y, r2z, _mm256_mul_pd(r1z, r2y));
            let cy = _mm256_fmsub_pd(r1z, r2x, _mm256_mul_pd(r1x, r2z));
            let cz = _mm256_fmsub_pd(r1x, r2y, _mm256_mul_pd(r1y, r2x));
            let x1 = _mm256_fmadd_pd(r1x, r1x, _mm256_fmadd_pd(r1y, r1y, _mm256_mul_pd(r1z, r1z)));
            let x2 = _mm256_fmadd_pd(r2x, r2x, _mm256_fmadd_pd(r2y, r2y, _mm256_mul_pd(r2z, r2z)));
            let n1 = _mm256_mul_pd(x1, inv_sqrt(x1, lo, hi, three_halves));
            let n2 = _mm256_mul_pd(x2, inv_sqrt(x2, lo, hi, three_halves));
            let n12 = _mm256_mul_pd(n1, n2);
            let r12 = _mm256_fmadd_pd(r1x, r2x, _mm256_fmadd_pd(r1y, r2y, _mm256_mul_pd(r1z, r2z)));
            let d = _mm256_fmadd_pd(n12, _mm256_add_pd(n12, r12), k);
            let mut mask = _mm256_cmp_pd::<_CMP_GT_OQ>(d, lo);
            if CUT {
                let mx = _mm256_fmsub_pd(half, _mm256_add_pd(ax, bx), px);
                let my = _mm256_fmsub_pd(half, _mm256_add_pd(ay, by), py);
                let mz = _mm256_fmsub_pd(half, _mm256_add_pd(az, bz), pz);
                let m2 = _mm256_fmadd_pd(mx, mx, _mm256_fmadd_pd(my, my, _mm256_mul_pd(mz, mz)));
                mask = _mm256_and_pd(mask, _mm256_cmp_pd::<_CMP_LE_OQ>(m2, cut));
            }
            let rd = reciprocal(d, lo, hi, two);
            let f = _mm256_and_pd(
                mask,
                _mm256_mul_pd(_mm256_mul_pd(_mm256_add_pd(n1, n2), g), rd),
            );
            acc[3 * u] = _mm256_fmadd_pd(cx, f, acc[3 * u]);
            acc[3 * u + 1] = _mm256_fmadd_pd(cy, f, acc[3 * u + 1]);
            acc[3 * u + 2] = _mm256_fmadd_pd(cz, f, acc[3 * u + 2]);
        }
        i += 8;
    }
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let v = _mm256_add_pd(acc[c], acc[3 + c]);
        let mut lanes = [0.0f64; 4];
        // SAFETY: `lanes` holds four f64.
        unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), v) };
        *o = (lanes[0] + lanes[1] + lanes[2] + lanes[3]) * INV_FOUR_PI;
    }
    out
}

#[inline(always)]
fn points_lanes<const MODEL: u8, const CUT: bool>(
    s: &Segments,
    points: &[[f64; 3]],
    cut2: f64,
    out: &mut [[f64; 3]],
) {
    let n = s.padded;
    for (p, o) in points.iter().zip(out.iter_mut()) {
        let v = sum_lanes::<MODEL, CUT>(s, n, *p, cut2);
        o[0] += v[0];
        o[1] += v[1];
        o[2] += v[2];
    }
}

#[inline(always)]
fn sum_lanes<const MODEL: u8, const CUT: bool>(
    s: &Segments,
    n: usize,
    p: [f64; 3],
    cut2: f64,
) -> [f64; 3] {
    let mut ax = [0.0f64; LANES];
    let mut ay = [0.0f64; LANES];
    let mut az = [0.0f64; LANES];
    let xa = s.xa[..n].chunks_exact(LANES);
    let ya = s.ya[..n].chunks_exact(LANES);
    let za = s.za[..n].chunks_exact(LANES);
    let xb = s.xb[..n].chunks_exact(LANES);
    let yb = s.yb[..n].chunks_exact(LANES);
    let zb = s.zb[..n].chunks_exact(LANES);
    let g = s.gamma[..n].chunks_exact(LANES);
    let k = s.core[..n].chunks_exact(LANES);
    for (((((((xa, ya), za), xb), yb), zb), g), k) in
        xa.zip(ya).zip(za).zip(xb).zip(yb).zip(zb).zip(g).zip(k)
    {
        for l in 0..LANES {
            let (vx, vy, vz) = kernel::<MODEL>(
                p[0], p[1], p[2], xa[l], ya[l], za[l], xb[l], yb[l], zb[l], k[l],
            );
            let mut w = g[l];
            if CUT {
                let mx = 0.5 * (xa[l] + xb[l]) - p[0];
                let my = 0.5 * (ya[l] + yb[l]) - p[1];
                let mz = 0.5 * (za[l] + zb[l]) - p[2];
                if mx * mx + my * my + mz * mz > cut2 {
                    w = 0.0;
                }
            }
            ax[l] += vx * w;
            ay[l] += vy * w;
            az[l] += vz * w;
        }
    }
    let sx: f64 = ax.iter().sum();
    let sy: f64 = ay.iter().sum();
    let sz: f64 = az.iter().sum();
    [sx * INV_FOUR_PI, sy * INV_FOUR_PI, sz * INV_FOUR_PI]
}

/// Velocity per unit circulation of each segment at `p`, written to `vx, vy, vz` (used to
/// assemble influence matrices segment by segment).
pub fn unit_velocities(
    model: CoreModel,
    segs: &Segments,
    p: [f64; 3],
    vx: &mut [f64],
    vy: &mut [f64],
    vz: &mut [f64],
) {
    match model {
        CoreModel::Offset => dispatch_unit::<OFFSET>(segs, p, vx, vy, vz),
        CoreModel::Vatistas => dispatch_unit::<VATISTAS>(segs, p, vx, vy, vz),
        CoreModel::LambOseen => dispatch_unit::<LAMB_OSEEN>(segs, p, vx, vy, vz),
        CoreModel::Rankine => dispatch_unit::<RANKINE>(segs, p, vx, vy, vz),
    }
}

#[inline(always)]
fn dispatch_unit<const MODEL: u8>(
    s: &Segments,
    p: [f64; 3],
    vx: &mut [f64],
    vy: &mut [f64],
    vz: &mut [f64],
) {
    if MODEL == OFFSET {
        unit_offset_dispatch(s, p, vx, vy, vz);
        return;
    }
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor supports AVX2 (checked just above).
            unsafe { unit_avx2::<MODEL>(s, p, vx, vy, vz) };
            return;
        }
    }
    unit_lanes::<MODEL>(s, p, vx, vy, vz)
}

/// The offset-core unit velocities through pulp's dispatch: on AVX-512 eight lanes and the
/// square roots and division from `vrsqrt14`/`vrcp14` refined by Newton steps
/// ([`crate::aero::simd::fast`], a few ulp), elsewhere the exact instructions. The formula is
/// [`kernel`]'s with `r1 × r2` formed as `r0 × r1` (as the treecode's near field). The influence
/// matrix is assembled from these each time the geometry changes (every step with a free wake
/// or a flexible surface), so this evaluation keeps off the divider, which would otherwise
/// bound it.
fn unit_offset_dispatch(s: &Segments, p: [f64; 3], vx: &mut [f64], vy: &mut [f64], vz: &mut [f64]) {
    struct Op<'a> {
        s: &'a Segments,
        p: [f64; 3],
        vx: &'a mut [f64],
        vy: &'a mut [f64],
        vz: &'a mut [f64],
    }
    impl pulp::WithSimd for Op<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) {
            unit_offset_simd(simd, self.s, self.p, self.vx, self.vy, self.vz)
        }
    }
    pulp::Arch::new().dispatch(Op { s, p, vx, vy, vz })
}

#[inline(always)]
fn unit_offset_simd<S: pulp::Simd>(
    simd: S,
    s: &Segments,
    p: [f64; 3],
    vx: &mut [f64],
    vy: &mut [f64],
    vz: &mut [f64],
) {
    use crate::aero::simd::fast;
    let n = s.padded.min(vx.len()).min(vy.len()).min(vz.len());
    let lanes = S::F64_LANES;
    let fast = fast::token(simd);
    let (px, py, pz) = (
        simd.splat_f64s(p[0]),
        simd.splat_f64s(p[1]),
        simd.splat_f64s(p[2]),
    );
    let zero = simd.splat_f64s(0.0);
    let tiny = simd.splat_f64s(TINY);
    let scale = simd.splat_f64s(INV_FOUR_PI);
    let mut i = 0;
    while i < n {
        let m = lanes.min(n - i);
        let r = i..i + m;
        let (ax, ay, az) = (
            simd.partial_load_f64s(&s.xa[r.clone()]),
            simd.partial_load_f64s(&s.ya[r.clone()]),
            simd.partial_load_f64s(&s.za[r.clone()]),
        );
        let (bx, by, bz) = (
            simd.partial_load_f64s(&s.xb[r.clone()]),
            simd.partial_load_f64s(&s.yb[r.clone()]),
            simd.partial_load_f64s(&s.zb[r.clone()]),
        );
        let core = simd.partial_load_f64s(&s.core[r.clone()]);
        let (r1x, r1y, r1z) = (
            simd.sub_f64s(px, ax),
            simd.sub_f64s(py, ay),
            simd.sub_f64s(pz, az),
        );
        let (r2x, r2y, r2z) = (
            simd.sub_f64s(px, bx),
            simd.sub_f64s(py, by),
            simd.sub_f64s(pz, bz),
        );
        let (r0x, r0y, r0z) = (
            simd.sub_f64s(bx, ax),
            simd.sub_f64s(by, ay),
            simd.sub_f64s(bz, az),
        );
        let (n1, n2, _, d) =
            crate::aero::simd::offset_terms(simd, fast, [r1x, r1y, r1z], [r2x, r2y, r2z], core);
        let ok = simd.greater_than_f64s(d, tiny);
        // A zero denominator is kept away from the division's estimate; its lane is zeroed.
        let d = simd.select_f64s(ok, d, simd.splat_f64s(1.0));
        let f = fast::div_f64s(simd, fast, simd.add_f64s(n1, n2), d);
        let f = simd.mul_f64s(simd.select_f64s(ok, f, zero), scale);
        // r1 × r2 = r0 × r1.
        let cx = simd.mul_add_f64s(r0y, r1z, simd.mul_f64s(simd.neg_f64s(r0z), r1y));
        let cy = simd.mul_add_f64s(r0z, r1x, simd.mul_f64s(simd.neg_f64s(r0x), r1z));
        let cz = simd.mul_add_f64s(r0x, r1y, simd.mul_f64s(simd.neg_f64s(r0y), r1x));
        simd.partial_store_f64s(&mut vx[r.clone()], simd.mul_f64s(f, cx));
        simd.partial_store_f64s(&mut vy[r.clone()], simd.mul_f64s(f, cy));
        simd.partial_store_f64s(&mut vz[r], simd.mul_f64s(f, cz));
        i += m;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn unit_avx2<const MODEL: u8>(
    s: &Segments,
    p: [f64; 3],
    vx: &mut [f64],
    vy: &mut [f64],
    vz: &mut [f64],
) {
    unit_lanes::<MODEL>(s, p, vx, vy, vz)
}

#[inline(always)]
fn unit_lanes<const MODEL: u8>(
    s: &Segments,
    p: [f64; 3],
    vx: &mut [f64],
    vy: &mut [f64],
    vz: &mut [f64],
) {
    let n = s.padded.min(vx.len()).min(vy.len()).min(vz.len());
    for i in 0..n {
        let (x, y, z) = kernel::<MODEL>(
            p[0], p[1], p[2], s.xa[i], s.ya[i], s.za[i], s.xb[i], s.yb[i], s.zb[i], s.core[i],
        );
        vx[i] = x * INV_FOUR_PI;
        vy[i] = y * INV_FOUR_PI;
        vz[i] = z * INV_FOUR_PI;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MODELS: [CoreModel; 4] = [
        CoreModel::Offset,
        CoreModel::Vatistas,
        CoreModel::LambOseen,
        CoreModel::Rankine,
    ];

    /// The per-segment unit velocities of the influence matrix (every core model; the offset
    /// core through the dispatched SIMD path) agree with the scalar law to 1e-13 of the
    /// largest, including a target on a segment's axis, a zero-length segment and the lane
    /// padding.
    #[test]
    fn unit_velocities_match_the_scalar_law() {
        let mut rng = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for m in MODELS {
            let core = Core { model: m };
            let mut segs = Segments::with_capacity(37);
            let p = [0.05, -0.02, 0.01];
            let mut ends = Vec::new();
            for k in 0..37 {
                let a = [next(), next(), next()];
                let b = match k {
                    // p on the segment's axis beyond `b`; a zero-length segment.
                    0 => [
                        0.5 * (a[0] + p[0]),
                        0.5 * (a[1] + p[1]),
                        0.5 * (a[2] + p[2]),
                    ],
                    1 => a,
                    _ => [next(), next(), next()],
                };
                let rc = if k % 3 == 0 { 0.0 } else { 0.02 };
                let len =
                    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
                segs.push(a, b, 1.0, core.parameter(rc, len));
                ends.push((a, b, core.parameter(rc, len)));
            }
            segs.seal();
            let n = segs.padded;
            let (mut vx, mut vy, mut vz) = (vec![9.0; n], vec![9.0; n], vec![9.0; n]);
            unit_velocities(m, &segs, p, &mut vx, &mut vy, &mut vz);
            let reference: Vec<[f64; 3]> = ends
                .iter()
                .map(|&(a, b, c)| segment_velocity(m, p, a, b, c))
                .collect();
            let big = reference
                .iter()
                .map(|v| v.iter().map(|x| x.abs()).fold(0.0, f64::max))
                .fold(0.0, f64::max);
            for (k, v) in reference.iter().enumerate() {
                for (c, got) in [vx[k], vy[k], vz[k]].into_iter().enumerate() {
                    assert!(
                        (got - v[c]).abs() <= 1e-13 * big,
                        "{m:?} segment {k}: {got} vs {}",
                        v[c]
                    );
                }
            }
            for k in ends.len()..n {
                let a = [segs.xa[k], segs.ya[k], segs.za[k]];
                let b = [segs.xb[k], segs.yb[k], segs.zb[k]];
                let v = segment_velocity(m, p, a, b, segs.core[k]);
                for (c, got) in [vx[k], vy[k], vz[k]].into_iter().enumerate() {
                    assert!((got - v[c]).abs() <= 1e-13 * big, "{m:?} padding {k}");
                }
            }
        }
    }

    /// Infinite straight vortex at distance h: v = Γ/(2π h) (Katz & Plotkin Eq. 2.71); a long
    /// segment approaches it, and every core model with r_c = 0 gives the plain law.
    #[test]
    fn long_segment_matches_infinite_line() {
        for m in MODELS {
            let core = Core { model: m };
            let a = [0.0, -1e4, 0.0];
            let b = [0.0, 1e4, 0.0];
            let v = segment_velocity(m, [2.0, 0.0, 0.0], a, b, core.parameter(0.0, 2e4));
            let exact = 1.0 / (2.0 * std::f64::consts::PI * 2.0);
            assert!((v[2] + exact).abs() < 1e-7, "{m:?}: {v:?}");
            assert!(v[0].abs() < 1e-15 && v[1].abs() < 1e-15);
        }
    }

    /// Both kernel forms agree away from the core; on the axis they give zero.
    #[test]
    fn forms_agree_and_axis_is_finite() {
        let a = [0.1, 0.2, -0.3];
        let b = [1.3, 0.7, 0.2];
        let p = [0.4, -0.5, 0.9];
        let reference = segment_velocity(CoreModel::Vatistas, p, a, b, 0.0);
        for m in MODELS {
            let v = segment_velocity(m, p, a, b, Core { model: m }.parameter(0.0, 1.0));
            for c in 0..3 {
                assert!((v[c] - reference[c]).abs() < 1e-13, "{m:?}");
            }
            let on_axis = segment_velocity(
                m,
                [0.7, 0.45, -0.05],
                a,
                b,
                Core { model: m }.parameter(0.05, 1.4),
            );
            assert!(
                on_axis.iter().all(|x| x.is_finite() && x.abs() < 1e-9),
                "{m:?} {on_axis:?}"
            );
        }
    }

    /// The vectorised sum over a segment set equals the scalar reference kernel summed (the
    /// AVX2/FMA path differs by round-off only), with and without the cut-off.
    #[test]
    fn lane_sum_matches_scalar_reference() {
        for m in MODELS {
            let core = Core { model: m };
            let mut segs = Segments::with_capacity(37);
            let mut raw = Vec::new();
            for i in 0..37 {
                let t = i as f64;
                let a = [0.3 * t.sin(), 0.1 * t, 0.2 * (0.7 * t).cos()];
                let b = [a[0] + 0.4, a[1] + 0.1 * (t * 1.3).sin(), a[2] - 0.05];
                let g = 1.0 + 0.1 * t;
                let c = core.parameter(0.02, 0.4);
                segs.push(a, b, g, c);
                raw.push((a, b, g, c));
            }
            segs.seal();
            let p = [0.5, 1.7, 0.1];
            for cutoff in [None, Some(1.0)] {
                let v = velocity_at(m, &segs, p, cutoff);
                let mut r = [0.0; 3];
                for (a, b, g, c) in &raw {
                    let mid = [
                        0.5 * (a[0] + b[0]) - p[0],
                        0.5 * (a[1] + b[1]) - p[1],
                        0.5 * (a[2] + b[2]) - p[2],
                    ];
                    if let Some(cut) = cutoff {
                        if mid[0] * mid[0] + mid[1] * mid[1] + mid[2] * mid[2] > cut * cut {
                            continue;
                        }
                    }
                    let u = segment_velocity(m, p, *a, *b, *c);
                    for q in 0..3 {
                        r[q] += g * u[q];
                    }
                }
                for q in 0..3 {
                    assert!(
                        (v[q] - r[q]).abs() < 1e-12 * (1.0 + r[q].abs()),
                        "{m:?} {cutoff:?}: {v:?} vs {r:?}"
                    );
                }
            }
        }
    }

    /// Semi-infinite filament at its start: half the infinite line, Γ/(4π h).
    #[test]
    fn semi_infinite_is_half_a_line() {
        let v = semi_infinite_velocity(
            CoreModel::Offset,
            [0.0, 0.0, 3.0],
            [0.0; 3],
            [1.0, 0.0, 0.0],
            0.0,
        );
        assert!((v[1] + INV_FOUR_PI / 3.0).abs() < 1e-15);
    }
}

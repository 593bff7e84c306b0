//! The cells' multipole moments: a leaf's from its segments, a parent's by shifting its
//! children's to its own centre (module docs, "Moments").

use crate::aero::simd::SegmentSlices;

/// The moments of a cell about its centre in precision `T` (see the module docs for the
/// symbols): f64 as built, f32 for the mixed-precision far field.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Moments<T> {
    /// `M0_a`.
    pub(super) m0: [T; 3],
    /// `M1_ja` as `m1[j][a]`.
    pub(super) m1: [[T; 3]; 3],
    /// `M2_jka` as `m2[a][jk]`, jk in xx, xy, xz, yy, yz, zz.
    pub(super) m2: [[T; 6]; 3],
    /// `A_i = ε_iab M1_ba`.
    pub(super) anti: [T; 3],
    /// `tr_a = M2_jja`.
    pub(super) trace: [T; 3],
}

/// The moments of a [`Cell`] rounded to f32 for the mixed-precision far field.
pub(super) type CellF32 = Moments<f32>;

impl Moments<f64> {
    /// The moments rounded to f32.
    pub(super) fn rounded(&self) -> CellF32 {
        let v3 = |a: [f64; 3]| a.map(|x| x as f32);
        let v6 = |a: [f64; 6]| a.map(|x| x as f32);
        Moments {
            m0: v3(self.m0),
            m1: self.m1.map(v3),
            m2: self.m2.map(v6),
            anti: v3(self.anti),
            trace: v3(self.trace),
        }
    }

    /// The derived terms `A` and `tr` from `M1` and `M2`.
    #[inline(always)]
    fn finish(&mut self) {
        let m1 = &self.m1;
        self.anti = [
            m1[2][1] - m1[1][2],
            m1[0][2] - m1[2][0],
            m1[1][0] - m1[0][1],
        ];
        for a in 0..3 {
            self.trace[a] = self.m2[a][0] + self.m2[a][3] + self.m2[a][5];
        }
    }
}

/// Expansion of one source cell about `centre` (see the module docs for the symbols).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Cell {
    /// Bounding box of the cell's segment end points.
    pub(super) lo: [f64; 3],
    pub(super) hi: [f64; 3],
    pub(super) centre: [f64; 3],
    pub(super) radius: f64,
    /// `Σ |Γ| |d|` over the cell's segments (m³/s): bounds every moment, `|M_n| ≤ S bⁿ`, and so
    /// the truncation error of the expansion (the error-controlled acceptance test).
    pub(super) strength: f64,
    pub(super) mom: Moments<f64>,
}

/// `a.min(b)` for numbers known to be finite: a compare and a select, without `f64::min`'s NaN
/// handling (the build checks every coordinate first).
#[inline(always)]
pub(super) fn fmin(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

/// `a.max(b)` for finite numbers (see [`fmin`]).
#[inline(always)]
pub(super) fn fmax(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

/// Moments of the segments `start..end` about their end-point box centre.
#[inline(always)]
pub(super) fn leaf_cell(s: &SegmentSlices<'_>, start: usize, end: usize) -> Cell {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for k in start..end {
        let a = [s.x1[k], s.y1[k], s.z1[k]];
        let b = [s.x2[k], s.y2[k], s.z2[k]];
        for d in 0..3 {
            lo[d] = fmin(fmin(lo[d], a[d]), b[d]);
            hi[d] = fmax(fmax(hi[d], a[d]), b[d]);
        }
    }
    let c = [
        0.5 * (lo[0] + hi[0]),
        0.5 * (lo[1] + hi[1]),
        0.5 * (lo[2] + hi[2]),
    ];
    let mut cell = Cell {
        lo,
        hi,
        centre: c,
        ..Cell::default()
    };
    let mut r2max: f64 = 0.0;
    for k in start..end {
        let a = [s.x1[k] - c[0], s.y1[k] - c[1], s.z1[k] - c[2]];
        let b = [s.x2[k] - c[0], s.y2[k] - c[1], s.z2[k] - c[2]];
        r2max = fmax(
            fmax(r2max, a[0] * a[0] + a[1] * a[1] + a[2] * a[2]),
            b[0] * b[0] + b[1] * b[1] + b[2] * b[2],
        );
        let g = s.gamma[k];
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        cell.strength += g.abs() * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        // `d / 12` once per segment, so that the 18-term loop below has no division.
        let d12 = [d[0] / 12.0, d[1] / 12.0, d[2] / 12.0];
        let m = [
            0.5 * (a[0] + b[0]),
            0.5 * (a[1] + b[1]),
            0.5 * (a[2] + b[2]),
        ];
        for ax in 0..3 {
            let gd = g * d[ax];
            cell.mom.m0[ax] += gd;
            for j in 0..3 {
                cell.mom.m1[j][ax] += gd * m[j];
            }
            let mut q = 0;
            for j in 0..3 {
                for kk in j..3 {
                    cell.mom.m2[ax][q] += gd * (m[j] * m[kk] + d[j] * d12[kk]);
                    q += 1;
                }
            }
        }
    }
    cell.radius = r2max.sqrt();
    cell.mom.finish();
    cell
}

/// Parent expansion from its two children by shifting their moments to the parent centre.
#[inline(always)]
pub(super) fn parent_cell(l: &Cell, r: &Cell) -> Cell {
    // Parent centre: centre of the union of the children's end-point boxes.
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    for d in 0..3 {
        lo[d] = l.lo[d].min(r.lo[d]);
        hi[d] = l.hi[d].max(r.hi[d]);
    }
    let c = [
        0.5 * (lo[0] + hi[0]),
        0.5 * (lo[1] + hi[1]),
        0.5 * (lo[2] + hi[2]),
    ];
    let mut cell = Cell {
        lo,
        hi,
        centre: c,
        ..Cell::default()
    };
    let mut radius: f64 = 0.0;
    for ch in [l, r] {
        let t = [
            ch.centre[0] - c[0],
            ch.centre[1] - c[1],
            ch.centre[2] - c[2],
        ];
        radius = radius.max((t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt() + ch.radius);
        cell.strength += ch.strength;
        for a in 0..3 {
            cell.mom.m0[a] += ch.mom.m0[a];
            for j in 0..3 {
                cell.mom.m1[j][a] += ch.mom.m1[j][a] + t[j] * ch.mom.m0[a];
            }
            let mut q = 0;
            for j in 0..3 {
                for k in j..3 {
                    cell.mom.m2[a][q] += ch.mom.m2[a][q]
                        + t[j] * ch.mom.m1[k][a]
                        + t[k] * ch.mom.m1[j][a]
                        + t[j] * t[k] * ch.mom.m0[a];
                    q += 1;
                }
            }
        }
    }
    // Every end point lies in the box, so half its diagonal bounds the radius too.
    let half_diag =
        0.5 * ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt();
    cell.radius = radius.min(half_diag);
    cell.mom.finish();
    cell
}

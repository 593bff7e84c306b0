//! The build's segment columns: the f32 copies of the mixed-precision near field, and mutable
//! views of runs of segments that let the root's two subtrees be filled at once.

use super::packing::SegmentBuffer;
use crate::aero::simd::SegmentSlices;

/// The source segments in tree order rounded to f32 for the mixed-precision near field, end
/// points relative to the centre of their leaf's cell (the subtraction done in f64).
#[derive(Debug, Clone, Default)]
pub(super) struct Segments32 {
    pub(super) a: [Vec<f32>; 3],
    pub(super) b: [Vec<f32>; 3],
    /// `b − a`, rounded from the f64 difference.
    pub(super) r0: [Vec<f32>; 3],
    pub(super) gamma: Vec<f32>,
    /// The per-segment core term, or `|r0|²` (times `rc²` at evaluation) without one; kept in
    /// f64 so that the product with `rc²` rounds exactly as the per-segment term `rc² |r0|²`.
    pub(super) core: Vec<f64>,
}

impl Segments32 {
    /// The ten f32 columns.
    fn columns(&mut self) -> impl Iterator<Item = &mut Vec<f32>> {
        self.a
            .iter_mut()
            .chain(self.b.iter_mut())
            .chain(self.r0.iter_mut())
            .chain([&mut self.gamma])
    }

    pub(super) fn reserve(&mut self, n: usize) {
        for v in self.columns() {
            v.reserve(n.saturating_sub(v.len()));
        }
        self.core.reserve(n.saturating_sub(self.core.len()));
    }

    /// Sets the length to `n` (within the capacity: no allocation on the step path).
    pub(super) fn resize(&mut self, n: usize) {
        for v in self.columns() {
            v.resize(n, 0.0);
        }
        self.core.resize(n, 0.0);
    }
}

/// Mutable view of a run of a [`SegmentBuffer`]'s segments.
pub(super) struct SegmentsMut<'a> {
    pub(super) x1: &'a mut [f64],
    pub(super) y1: &'a mut [f64],
    pub(super) z1: &'a mut [f64],
    pub(super) x2: &'a mut [f64],
    pub(super) y2: &'a mut [f64],
    pub(super) z2: &'a mut [f64],
    pub(super) gamma: &'a mut [f64],
}

impl<'a> SegmentsMut<'a> {
    pub(super) fn of(b: &'a mut SegmentBuffer) -> Self {
        Self {
            x1: &mut b.x1,
            y1: &mut b.y1,
            z1: &mut b.z1,
            x2: &mut b.x2,
            y2: &mut b.y2,
            z2: &mut b.z2,
            gamma: &mut b.gamma,
        }
    }

    /// The segments before and after `mid`.
    pub(super) fn split_at_mut(self, mid: usize) -> (Self, Self) {
        let (x1a, x1b) = self.x1.split_at_mut(mid);
        let (y1a, y1b) = self.y1.split_at_mut(mid);
        let (z1a, z1b) = self.z1.split_at_mut(mid);
        let (x2a, x2b) = self.x2.split_at_mut(mid);
        let (y2a, y2b) = self.y2.split_at_mut(mid);
        let (z2a, z2b) = self.z2.split_at_mut(mid);
        let (ga, gb) = self.gamma.split_at_mut(mid);
        (
            Self {
                x1: x1a,
                y1: y1a,
                z1: z1a,
                x2: x2a,
                y2: y2a,
                z2: z2a,
                gamma: ga,
            },
            Self {
                x1: x1b,
                y1: y1b,
                z1: z1b,
                x2: x2b,
                y2: y2b,
                z2: z2b,
                gamma: gb,
            },
        )
    }

    pub(super) fn as_slices(&self) -> SegmentSlices<'_> {
        SegmentSlices {
            x1: self.x1,
            y1: self.y1,
            z1: self.z1,
            x2: self.x2,
            y2: self.y2,
            z2: self.z2,
            gamma: self.gamma,
        }
    }
}

/// Mutable views of a run of [`Segments32`].
pub(super) struct Segments32Mut<'a> {
    pub(super) a: [&'a mut [f32]; 3],
    pub(super) b: [&'a mut [f32]; 3],
    pub(super) r0: [&'a mut [f32]; 3],
    pub(super) gamma: &'a mut [f32],
    pub(super) core: &'a mut [f64],
}

impl Segments32 {
    /// The segments before and after `mid`.
    pub(super) fn split_at_mut(&mut self, mid: usize) -> (Segments32Mut<'_>, Segments32Mut<'_>) {
        fn three(v: &mut [Vec<f32>; 3], mid: usize) -> ([&mut [f32]; 3], [&mut [f32]; 3]) {
            let [x, y, z] = v;
            let (x0, x1) = x.split_at_mut(mid);
            let (y0, y1) = y.split_at_mut(mid);
            let (z0, z1) = z.split_at_mut(mid);
            ([x0, y0, z0], [x1, y1, z1])
        }
        let (a0, a1) = three(&mut self.a, mid);
        let (b0, b1) = three(&mut self.b, mid);
        let (r0, r1) = three(&mut self.r0, mid);
        let (g0, g1) = self.gamma.split_at_mut(mid);
        let (c0, c1) = self.core.split_at_mut(mid);
        (
            Segments32Mut {
                a: a0,
                b: b0,
                r0,
                gamma: g0,
                core: c0,
            },
            Segments32Mut {
                a: a1,
                b: b1,
                r0: r1,
                gamma: g1,
                core: c1,
            },
        )
    }
}

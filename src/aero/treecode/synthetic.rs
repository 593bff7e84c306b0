//! A synthetic rolled-up wake for the treecode's tests and benchmarks.

use super::packing::{lattice_segment_count, pack_ring_lattice, pack_rings, SegmentBuffer};
use crate::aero::simd::PointSlices;

/// treecode (not a physical solution: a prescribed shape with the features that stress a
/// treecode). `rows × cols` rings, rows of length `row_length_m` shed from a trailing edge of span
/// `span_m` along `y` at `x = 0`. The sheet descends slowly and its outer 45% of each semi-span
/// rolls up about a tip-vortex centre at 78% of the semi-span (the centroid of an elliptic load,
/// π/4), with a winding angle growing downstream and like `ρ^-1.5` towards the centre (a
/// Kaden-type spiral), so the far sheet holds tightly wound, stretched segments. Ring
/// circulations follow an elliptic span load modulated along the wake (as shed by an unsteady
/// wing), so spanwise and streamwise edges both carry circulation.
#[derive(Debug, Clone)]
pub struct SyntheticWake {
    pub rows: usize,
    pub cols: usize,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    pub gamma: Vec<f64>,
}

impl SyntheticWake {
    /// Builds the wake described in the type docs.
    pub fn rolled_up(rows: usize, cols: usize, span_m: f64, row_length_m: f64) -> Self {
        let semi = 0.5 * span_m;
        let y_c = core::f64::consts::FRAC_PI_4 * semi;
        let n = (rows + 1) * (cols + 1);
        let (mut x, mut y, mut z) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for i in 0..=rows {
            let xi = i as f64 * row_length_m;
            let wind = 3.0 * (1.0 - (-xi / (2.0 * semi)).exp());
            let z_c = -0.02 * xi;
            for j in 0..=cols {
                let y0 = -semi + span_m * j as f64 / cols as f64;
                let s = y0.abs() / semi;
                let sign = if y0 < 0.0 { -1.0 } else { 1.0 };
                let blend = ((s - 0.45) / 0.1).clamp(0.0, 1.0);
                let blend = blend * blend * (3.0 - 2.0 * blend);
                let r = y0.abs() - y_c;
                let rho = r.abs() + 0.02 * semi;
                let phi =
                    (blend * wind * (0.1 * semi / rho).powf(1.5)).min(6.0 * core::f64::consts::PI);
                x.push(xi);
                y.push(sign * (y_c + r * phi.cos()));
                z.push(z_c + r * phi.sin());
            }
        }
        let mut gamma = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            for j in 0..cols {
                let yc = -semi + span_m * (j as f64 + 0.5) / cols as f64;
                let e = (1.0 - (yc / semi).powi(2)).max(0.0).sqrt();
                gamma.push(e * (1.0 + 0.2 * (0.15 * i as f64).sin()));
            }
        }
        Self {
            rows,
            cols,
            x,
            y,
            z,
            gamma,
        }
    }

    /// The corner points as slices.
    pub fn corners(&self) -> PointSlices<'_> {
        PointSlices {
            x: &self.x,
            y: &self.y,
            z: &self.z,
        }
    }

    /// The wake packed as four segments per ring ([`pack_rings`]).
    pub fn ring_segments(&self) -> SegmentBuffer {
        let mut buf = SegmentBuffer::with_capacity(4 * self.rows * self.cols);
        // The capacity and lengths are right by construction.
        let _ = pack_rings(&self.corners(), self.rows, self.cols, &self.gamma, &mut buf);
        buf
    }

    /// The wake packed into unique segments ([`pack_ring_lattice`]).
    pub fn segments(&self) -> SegmentBuffer {
        let mut buf = SegmentBuffer::with_capacity(lattice_segment_count(self.rows, self.cols));
        // The capacity and lengths are right by construction.
        let _ = pack_ring_lattice(&self.corners(), self.rows, self.cols, &self.gamma, &mut buf);
        buf
    }
}

//! Segment packing: the owned segment buffer and the packings of a structured ring lattice
//! into segments (each shared edge once, or four per ring).

use super::{CapacityKind, TreecodeError};
use crate::aero::simd::{PointSlices, SegmentSlices};

/// Owned structure-of-arrays segment buffer (see [`SegmentSlices`] for the meaning of the fields).
#[derive(Debug, Clone, Default)]
pub struct SegmentBuffer {
    pub x1: Vec<f64>,
    pub y1: Vec<f64>,
    pub z1: Vec<f64>,
    pub x2: Vec<f64>,
    pub y2: Vec<f64>,
    pub z2: Vec<f64>,
    pub gamma: Vec<f64>,
}

impl SegmentBuffer {
    /// Empty buffer able to hold `n` segments without reallocating.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            x1: Vec::with_capacity(n),
            y1: Vec::with_capacity(n),
            z1: Vec::with_capacity(n),
            x2: Vec::with_capacity(n),
            y2: Vec::with_capacity(n),
            z2: Vec::with_capacity(n),
            gamma: Vec::with_capacity(n),
        }
    }

    /// Segments that fit without reallocating.
    pub fn capacity(&self) -> usize {
        self.x1
            .capacity()
            .min(self.y1.capacity())
            .min(self.z1.capacity())
            .min(self.x2.capacity())
            .min(self.y2.capacity())
            .min(self.z2.capacity())
            .min(self.gamma.capacity())
    }

    /// Number of segments held.
    pub fn len(&self) -> usize {
        self.x1.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.x1.is_empty()
    }

    /// Removes all segments, keeping the memory.
    pub fn clear(&mut self) {
        self.x1.clear();
        self.y1.clear();
        self.z1.clear();
        self.x2.clear();
        self.y2.clear();
        self.z2.clear();
        self.gamma.clear();
    }

    /// Appends a segment from `p1` to `p2` (metres) of circulation `gamma_m2_s`. Reallocates only
    /// past the capacity.
    pub fn push(&mut self, p1: [f64; 3], p2: [f64; 3], gamma_m2_s: f64) {
        self.x1.push(p1[0]);
        self.y1.push(p1[1]);
        self.z1.push(p1[2]);
        self.x2.push(p2[0]);
        self.y2.push(p2[1]);
        self.z2.push(p2[2]);
        self.gamma.push(gamma_m2_s);
    }

    /// Sets the length to `n` (new entries zero), keeping the memory.
    pub fn resize(&mut self, n: usize) {
        for v in [
            &mut self.x1,
            &mut self.y1,
            &mut self.z1,
            &mut self.x2,
            &mut self.y2,
            &mut self.z2,
            &mut self.gamma,
        ] {
            v.resize(n, 0.0);
        }
    }

    /// Borrowed view.
    pub fn as_slices(&self) -> SegmentSlices<'_> {
        SegmentSlices {
            x1: &self.x1,
            y1: &self.y1,
            z1: &self.z1,
            x2: &self.x2,
            y2: &self.y2,
            z2: &self.z2,
            gamma: &self.gamma,
        }
    }
}

/// Number of unique segments of a lattice of `rows × cols` vortex rings:
/// `(rows + 1) cols` spanwise plus `rows (cols + 1)` chordwise/streamwise edges.
pub fn lattice_segment_count(rows: usize, cols: usize) -> usize {
    (rows + 1) * cols + rows * (cols + 1)
}

/// Fails when `out` cannot take `needed` segments or the lattice's corners and circulations
/// do not fit `rows × cols` rings.
fn check_lattice(
    corners: &PointSlices<'_>,
    rows: usize,
    cols: usize,
    gamma: &[f64],
    out: &SegmentBuffer,
    needed: usize,
) -> Result<(), TreecodeError> {
    if needed > out.capacity() {
        return Err(TreecodeError::CapacityExceeded {
            kind: CapacityKind::Segments,
            needed,
            capacity: out.capacity(),
        });
    }
    if corners.len() != (rows + 1) * (cols + 1) || gamma.len() != rows * cols {
        return Err(TreecodeError::InconsistentLengths);
    }
    Ok(())
}

/// Corner `(i, j)` of a lattice with `cols` rings a row (`cols + 1` corners).
fn corner<'a>(corners: &'a PointSlices<'_>, cols: usize) -> impl Fn(usize, usize) -> [f64; 3] + 'a {
    move |i, j| {
        let k = i * (cols + 1) + j;
        [corners.x[k], corners.y[k], corners.z[k]]
    }
}

/// Packs a structured lattice of vortex rings into unique segments, each shared edge once with
/// the difference of its two rings' circulations (Katz & Plotkin §12.3: a ring's edge shared with
/// its neighbour carries `Γ_k − Γ_neighbour`).
///
/// `corners` holds `(rows + 1) × (cols + 1)` points, row-major: corner `(i, j)` at
/// `i (cols + 1) + j`, `i` the streamwise row (0 at the trailing edge), `j` spanwise. Ring `(i, j)`
/// (circulation `gamma[i cols + j]`) runs `(i, j) → (i, j+1) → (i+1, j+1) → (i+1, j) → (i, j)`.
/// Clears `out` first; fails rather than reallocate when `out` is too small. Use
/// [`append_ring_lattice`] to put several lattices (wing and tail wakes) in one buffer.
pub fn pack_ring_lattice(
    corners: &PointSlices<'_>,
    rows: usize,
    cols: usize,
    gamma: &[f64],
    out: &mut SegmentBuffer,
) -> Result<(), TreecodeError> {
    out.clear();
    append_ring_lattice(corners, rows, cols, gamma, out)
}

/// As [`pack_ring_lattice`], appending to what `out` already holds (no clear). Fails, leaving
/// `out` unchanged, rather than reallocate.
pub fn append_ring_lattice(
    corners: &PointSlices<'_>,
    rows: usize,
    cols: usize,
    gamma: &[f64],
    out: &mut SegmentBuffer,
) -> Result<(), TreecodeError> {
    check_lattice(
        corners,
        rows,
        cols,
        gamma,
        out,
        out.len() + lattice_segment_count(rows, cols),
    )?;
    let p = corner(corners, cols);
    let g = |i: isize, j: isize| {
        if i < 0 || j < 0 || i as usize >= rows || j as usize >= cols {
            0.0
        } else {
            gamma[i as usize * cols + j as usize]
        }
    };
    // Spanwise edges (i, j) → (i, j+1): forward in ring (i, j), backward in ring (i−1, j).
    for i in 0..=rows {
        for j in 0..cols {
            let (ii, jj) = (i as isize, j as isize);
            out.push(p(i, j), p(i, j + 1), g(ii, jj) - g(ii - 1, jj));
        }
    }
    // Streamwise edges (i, j) → (i+1, j): forward in ring (i, j−1), backward in ring (i, j).
    for i in 0..rows {
        for j in 0..=cols {
            let (ii, jj) = (i as isize, j as isize);
            out.push(p(i, j), p(i + 1, j), g(ii, jj - 1) - g(ii, jj));
        }
    }
    Ok(())
}

/// Packs a structured lattice of vortex rings (layout as [`pack_ring_lattice`]) as four segments
/// per ring, in ring order `(i, j)` row-major, each carrying the ring's own circulation: the
/// input of [`super::Treecode::build_grouped`] with `group_len = 4`. Shared edges appear twice (once
/// per ring), which doubles the near-field work against [`pack_ring_lattice`] but keeps every
/// tree cell closed (zero monopole). Clears `out` first; fails rather than reallocate.
pub fn pack_rings(
    corners: &PointSlices<'_>,
    rows: usize,
    cols: usize,
    gamma: &[f64],
    out: &mut SegmentBuffer,
) -> Result<(), TreecodeError> {
    check_lattice(corners, rows, cols, gamma, out, 4 * rows * cols)?;
    let p = corner(corners, cols);
    out.clear();
    for i in 0..rows {
        for j in 0..cols {
            let g = gamma[i * cols + j];
            let (a, b, c, d) = (p(i, j), p(i, j + 1), p(i + 1, j + 1), p(i + 1, j));
            out.push(a, b, g);
            out.push(b, c, g);
            out.push(c, d, g);
            out.push(d, a, g);
        }
    }
    Ok(())
}

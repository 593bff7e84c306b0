//! Barnes–Hut treecode for the velocity induced by many straight vortex segments (issue 6).
//!
//! # Method
//! - **Sources are unique segments.** Each segment is a line vortex of circulation `Γ` from `x1`
//!   to `x2`; its vorticity is `ω dV = Γ dl`. Segments (not rings or particles) are kept so that
//!   the near field is the exact segment law of [`crate::aero::simd`] and each shared lattice edge
//!   is evaluated once, carrying the difference of its two rings' circulations
//!   ([`pack_ring_lattice`]). This is also the more accurate packing: keeping rings whole
//!   ([`pack_rings`] + [`Treecode::build_grouped`], zero monopole per cell) was tried and is
//!   worse, because each shared edge then appears twice with the full ring circulation and the
//!   two copies cancel only in an exact sum, not across two cells' truncated expansions; on the
//!   32 × 160 wake sheet the ring packing's error is 8× (θ = 0.5) to 16× (θ = 0.25) larger
//!   (`tests/treecode_accuracy.rs`, `unique_segments_beat_ring_packing`).
//! - **Tree.** A balanced binary space partition (k-d tree) over the segment midpoints: every node
//!   is split at the median along the longest side of its midpoint bounding box, until a node holds
//!   at most `leaf_size` segments. Median splits bound the depth by `log2(N / leaf_size) + 1` and the
//!   node count by `2 ⌈N / ⌈leaf_size/2⌉⌉`, whatever the geometry (coincident points included),
//!   which is what lets every buffer be sized at construction. Targets get their own k-d tree with
//!   the same rule; its leaves are the target groups that walk the source tree together.
//! - **Moments** about each cell's centre `c` (the centre of the bounding box of its segments' end
//!   points), with `s = y − c`, to quadrupole order:
//!   `M0_a = Σ Γ d_a` (monopole, `d = x2 − x1`), `M1_ja = Σ ∫ s_j ω_a = Σ Γ m_j d_a` (dipole, `m` the
//!   midpoint relative to `c`), `M2_jka = Σ ∫ s_j s_k ω_a = Σ Γ d_a (m_j m_k + d_j d_k / 12)`
//!   (quadrupole; the `1/12` is the exact second moment of a uniform line). Leaf moments come
//!   from the segments, parent moments by shifting the children's (`M1' = M1 + t M0`,
//!   `M2' = M2 + t M1 + M1 t + t t M0`, `t` = child centre − parent centre).
//! - **Far-field expansion.** With `K(R) = R/|R|³` and `R = x − c`, the Biot–Savart law
//!   `u = 1/(4π) ∫ ω × K(x − y) dV` (Saffman, *Vortex Dynamics*, Eq. 2.3.1) expanded in `s` gives
//!   `4π u = M0 × K − ε_iab M1_ja ∂_j K_b + ½ ε_iab M2_jka ∂_j ∂_k K_b`, evaluated as
//!   `4π u = (M0 × R)/R³ − A/R³ + 3 (P × R)/R⁵ − (3/(2R⁵)) (2 a(V) + tr × R) + (15/(2R⁷)) (q × R)`
//!   with `A_i = ε_iab M1_ba`, `P_a = R_j M1_ja`, `V_ab = (M2_a R)_b`, `a(V)_i = ε_iab V_ab`,
//!   `tr_a = M2_jja`, `q_a = R·M2_a·R` (see `far_field_simd`). The truncation error is of
//!   octupole order, `O((b/d)³)` relative to the cell's own field.
//! - **Acceptance criterion.** A source cell of radius `b` (largest distance of any of its segment
//!   end points from `c`, bounded through the children and the box diagonal) is used through its
//!   expansion for a whole target leaf when `b < θ d`, `d` the distance from `c` to the target
//!   leaf's bounding box, so that every target of the group satisfies the classic `b/|R| < θ`.
//!   Otherwise its children are visited; a leaf that is not accepted is summed directly with the
//!   SIMD segment kernel and the core. The far field uses the singular kernel (no core): at
//!   `d > b/θ` the core term `(rc r0)²` is negligible for cores much smaller than the cell.
//! - **Error-controlled acceptance** ([`Treecode::set_error_tolerance`], on by default with a
//!   velocity scale). `b < θ d` treats every cell alike, but a wake's cells differ in strength
//!   by orders of magnitude: the tip vortices carry the large spanwise jumps of circulation,
//!   the rest of the sheet the small row-to-row (shed) and strip-to-strip (trailing)
//!   differences. With `S = Σ |Γ| |d|` over the cell, every moment is bounded by
//!   `|M_n| ≤ S bⁿ`, and the Taylor remainder of `K` after the quadrupole term by
//!   `S b³ / (π d³ (d − b)²)` up to a factor of order one (the series of `∂ⁿK ~ (n+1)! / dⁿ⁺²`
//!   summed from `n = 3`). A cell that fails `b < θ d` is still expanded when that bound is
//!   at most `τ U` (`U` the velocity scale: in the UVLM the largest roll-up velocity of the
//!   previous step) and `b < θ_max d` keeps the series well inside its convergence radius.
//!   This is the idea of the error-based opening criteria of gravitational treecodes (Salmon &
//!   Warren, *J. Comput. Phys.* 111, 1994, the `B_n` moment bound; GADGET-2's relative
//!   criterion, Springel, *MNRAS* 364, 2005, §3.1, which uses the previous step's
//!   acceleration as the scale). The bound is conservative, so τ is a tuning constant. With
//!   [`DEFAULT_TOLERANCE`] = 5e-4 and [`DEFAULT_THETA_MAX`] = 0.6 the wake sheet's near-field
//!   pairs fall by 18 % at an error of 3.8e-4 (4.1e-4 plain;
//!   `error_controlled_acceptance_cuts_work_within_tolerance`), the free-wake HALE aircraft's
//!   roll-up pairs by 36 %. At 2e-3 the sheet loses 39 % of its pairs at 5.2e-4, but the UVLM
//!   benchmark's wake points after 20 free steps from the steady state then differ from the
//!   direct sum's by 2.3e-3 of their roll-up displacement (8.7e-4 at 5e-4, 8.2e-4 plain;
//!   `cargo bench --bench plant_step`, case c): errors that stay within 0.1 % per evaluation
//!   add up over steps where every cell is weak, as in a sheet just released flat.
//!
//! # Precision
//! Issue 6 allows f32 for far-field terms with f64 accumulation where results stay within
//! tolerance. By default ([`DEFAULT_F32_FAR_FIELD`], [`DEFAULT_F32_THETA`],
//! [`F32_CORE_RATIO_MAX`]):
//! - far-field expansions run in f32 on coordinates relative to the target leaf's first target
//!   (the subtraction done in f64), their partial sums over 16 cells added into the f64 result;
//! - source leaves that fail the θ test but satisfy `b < 0.5 d` (every target at least `b` from
//!   every point of the leaf's segments) are summed directly in f32;
//! - so are adjacent and overlapping leaves whose every segment has an offset core of at least
//!   1/32 of its length: the core bounds the f32 cancellation next to a segment
//!   ([`F32_CORE_RATIO_MAX`]);
//! - the remaining near field (adjacent and overlapping leaves with a core-free or thin-cored
//!   segment) is summed in f64.
//!
//! The f32 near field reads each segment from an f32 copy made at build, relative to its leaf's
//! centre, and shifts the targets once per lane group, so no segment is converted during the
//! walk; its partial sums join the far field's f32 accumulators, flushed into f64 at least
//! every two leaves. Against f64 throughout this changes the wake-sheet velocities by 3.9e-6 of
//! the largest with the 0.025 m core (every near pair in f32) and 1.1e-8 without a core
//! (`tests/treecode_accuracy.rs`, `mixed_precision_keeps_accuracy`), far below the 4e-4
//! truncation error at the default θ.
//!
//! Target leaves are split at multiples of 16 next to the median ([`split_at`]) so that they
//! fill whole vector lane groups.
//!
//! # Accuracy and defaults
//! Error = largest |treecode − direct| over all targets / largest |direct|. Rolled-up wake sheet
//! ([`SyntheticWake`], 32 × 160 rings, 10,432 segments, 5,313 targets, core 0.025 m):
//! θ = 0.5: 7.1e-3, 0.4: 1.7e-3, 0.3: 1.0e-3, **0.25 (default): 3.0e-4**, 0.2: 2.2e-4,
//! 0.1: 8.9e-6, 0.05: 6.0e-7 (about θ³, the octupole remainder). Random cloud (4,000 segments):
//! 2.1e-3 at θ = 0.5, 1.0e-4 at 0.25. The issue's criterion (0.1% of the largest velocity) needs
//! θ ≤ 0.3 on the wake sheet; the default 0.25 keeps a 3× margin. Leaf size 32 was the fastest
//! at that accuracy among 16–96. Since the target leaves are split on lane multiples
//! ([`split_at`]) the partition differs and the figures moved: the sheet's error at θ = 0.25 is
//! 4.1e-4 (a 2.4× margin), at 0.3 5.7e-4, at 0.45 2.9e-3, and the random cloud's 8.4e-5
//! (`cargo test --release --test treecode_accuracy -- --nocapture`).
//! These are the plain walk's. With the error-controlled acceptance at its default (every
//! accuracy test evaluates twice, the first evaluation's largest speed being the second's
//! velocity scale, as in a stepping plant) the sheet's error is 3.8e-4 and the cloud's
//! 8.4e-5.
//!
//! # Segments that do not belong in the tree
//! A cell's radius is set by its longest segment, so one very long segment (the legs of a
//! semi-infinite horseshoe closing the wake, a far-field cut-off segment) makes its leaf and all
//! its ancestors fail every acceptance test and the treecode degrades towards the direct sum.
//! Keep such segments out of [`Treecode::build`] and add their velocity with
//! [`crate::aero::simd::add_velocities`] (there are only `cols + 1` of them).
//!
//! # Determinism and threads
//! A target's velocity depends only on its target leaf's walk of the source tree, which is fixed
//! by the two trees; threads receive contiguous runs of target leaves and never share a sum, so the
//! result is bit-identical whatever the thread count ([`Treecode::velocities_threaded`]) and
//! whichever thread ran which run ([`Treecode::evaluate_shared`], where the threads claim
//! [`SHARED_CHUNKS`] runs one at a time, so that a thread the machine slows does fewer).
//!
//! # Memory
//! [`Treecode::with_capacities`] sizes every buffer for `max_segments` and `max_targets`; after
//! that [`Treecode::build`] and [`Treecode::velocities`] allocate nothing (tested with a counting
//! allocator in `tests/treecode_alloc.rs`). Exceeding a capacity is an error
//! ([`TreecodeError::CapacityExceeded`]), never a silent reallocation on the step path; grow with
//! [`Treecode::reserve`] outside the step. [`Treecode::velocities_threaded`] spawns scoped threads,
//! and spawning a thread allocates its stack: the allocation-free two-core path is
//! [`Treecode::prepare_targets`], [`Treecode::evaluate_shared`] on the caller's own persistent
//! worker threads, then [`Treecode::finish`] (`tests/treecode_threads.rs` and
//! `tests/treecode_alloc.rs` run this sequence).

// Kernels index several coupled arrays with one counter; iterator chains would obscure them.
#![allow(clippy::needless_range_loop)]

use crate::aero::simd::{
    add_velocities_f32_range_simd, add_velocities_simd, fast, pair_f32, CoreTerm, PointSlices,
    Segment32, SegmentSlices, VelocitySlicesMut, INV_FOUR_PI,
};
use crate::parallel::{Claims, End};
use pulp::{Arch, Simd, WithSimd};

/// Default leaf size (segments or targets per leaf): the fastest of 16, 24, 32, 48, 64 and 96 at
/// equal accuracy on the 32 × 160 wake sheet (module docs).
pub const DEFAULT_LEAF_SIZE: usize = 32;

/// Default opening parameter θ: the wake-sheet velocity error is 4.1e-4 of the largest velocity,
/// a 2.4× margin on issue 6's 0.1% (`tests/treecode_accuracy.rs`; module docs for the θ table).
pub const DEFAULT_THETA: f64 = 0.25;

/// Default opening parameter of the mixed-precision near field: a source leaf that fails the
/// θ test but has `b < θ_f32 d` is summed directly in f32 with f64 accumulation
/// ([`crate::aero::simd::add_velocities_f32`]). At `θ_f32 = 0.5` every target is at least `b`
/// from every point of the leaf's segments, so the f32 cancellation of a near-collinear target
/// cannot occur and the relative error stays near f32 rounding. 0 turns it off. Measured on the
/// 32 × 160 wake sheet against f64 throughout: 1.4e-8 of the largest velocity at 0.5, 1.9e-8 at
/// 1.0 (about 8% faster); infinity (every non-overlapping leaf in f32) gives 1.1e-7 with the
/// 0.025 m core but 7.4e-5 without one, which is why the default stays at the provable 0.5
/// (these figures predate the core rule of [`F32_CORE_RATIO_MAX`], which now sends every
/// well-cored leaf to f32 whatever `θ_f32`, as long as it is positive).
pub const DEFAULT_F32_THETA: f64 = 0.5;

/// Default per-cell tolerance of the error-controlled acceptance ([`Treecode::set_error_tolerance`]).
pub const DEFAULT_TOLERANCE: f64 = 5e-4;

/// Default widest opening of the error-controlled acceptance ([`Treecode::set_error_tolerance`]).
pub const DEFAULT_THETA_MAX: f64 = 0.6;

/// Largest `(l / rc)²` (segment length over its offset-core radius, squared) of every segment of
/// a source leaf for the leaf to be summed in f32 at any distance, adjacent and overlapping leaves
/// included (with the f32 near field on, `θ_f32 > 0`).
///
/// Why the core makes this safe: f32 loses accuracy close to a segment, where the denominator
/// `|r1||r2| (|r1||r2| + r1·r2) + (rc l)²` of the kernel ([`crate::aero::simd`]) is a difference of
/// terms of size `|r1|²|r2|²`: its absolute rounding error is about `ε |r1|²|r2|²` with
/// `ε = 2⁻²⁴`. The core term keeps the denominator at least `(rc l)²`, and at the worst place
/// (the middle of the segment, `|r1| = |r2| = l/2`) the relative error is about
/// `ε (l/rc)² / 16`: 4e-6 at this limit (`l = 32 rc`), three orders below issue 6's 0.1% and
/// far below the treecode's own truncation error. Without a core (`rc = 0`, the singular law)
/// the error is unbounded next to the segment, so such leaves keep the `θ_f32` rule. On the
/// free-wake HALE aircraft (wake core 0.05 m, wake segments 0.17–0.8 m) this moves the adjacent
/// wake leaves, about 40% of the roll-up's direct pairs, from the f64 kernel to the f32 one.
pub const F32_CORE_RATIO_MAX: f64 = 1024.0;

/// Default precision of the far-field expansions: f32 arithmetic on coordinates relative to the
/// target leaf, partial sums over 16 cells added into the f64 result (issue 6: "f32 arithmetic
/// allowed for far-field terms with f64 accumulation where it keeps results within tolerance";
/// `tests/treecode_accuracy.rs` checks it changes the velocities by < 1e-5 of the largest).
pub const DEFAULT_F32_FAR_FIELD: bool = true;

/// Which capacity was exceeded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CapacityKind {
    Segments,
    Targets,
}

/// Errors of the treecode. Small `Copy` values: they can be raised on the step path.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TreecodeError {
    /// More segments or targets than the capacity given at construction.
    #[error("{kind:?}: {needed} exceed the capacity {capacity} given at construction")]
    CapacityExceeded {
        kind: CapacityKind,
        needed: usize,
        capacity: usize,
    },
    /// The seven segment slices (or three point slices) do not have the same length.
    #[error("structure-of-arrays slices have different lengths")]
    InconsistentLengths,
    /// A segment end point or circulation is NaN or infinite.
    #[error("segment {index} has a non-finite coordinate or circulation")]
    NonFiniteSegment { index: usize },
    /// A target coordinate is NaN or infinite.
    #[error("target {index} has a non-finite coordinate")]
    NonFiniteTarget { index: usize },
    /// The output does not have one entry per target.
    #[error("output has {got} entries for {expected} targets")]
    OutputLength { got: usize, expected: usize },
    /// A per-segment core parameter is negative or not finite.
    #[error("core parameter of segment {index} must be finite and non-negative")]
    InvalidCoreParameter { index: usize },
    /// θ outside (0, 1].
    #[error("opening parameter theta must be in (0, 1] (got {value})")]
    InvalidTheta { value: f64 },
    /// Core radius negative or not finite.
    #[error("core radius must be a finite non-negative length in metres (got {value})")]
    InvalidCoreRadius { value: f64 },
    /// A leaf size of zero.
    #[error("leaf size must be at least 1")]
    InvalidLeafSize,
    /// `velocities` before any `build`.
    #[error("velocities requested before the source tree was built")]
    NotBuilt,
}

/// Work counts of one evaluation (sums of integers: independent of the thread split).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TreecodeStats {
    /// Target–segment pairs summed directly in f64.
    pub near_pairs: u64,
    /// Target–segment pairs summed directly in mixed f32/f64 precision.
    pub near_pairs_f32: u64,
    /// Target–cell expansion evaluations.
    pub far_evaluations: u64,
}

impl core::ops::AddAssign for TreecodeStats {
    fn add_assign(&mut self, o: Self) {
        self.near_pairs += o.near_pairs;
        self.near_pairs_f32 += o.near_pairs_f32;
        self.far_evaluations += o.far_evaluations;
    }
}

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
    let needed = out.len() + lattice_segment_count(rows, cols);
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
    let p = |i: usize, j: usize| {
        let k = i * (cols + 1) + j;
        [corners.x[k], corners.y[k], corners.z[k]]
    };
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
/// input of [`Treecode::build_grouped`] with `group_len = 4`. Shared edges appear twice (once
/// per ring), which doubles the near-field work against [`pack_ring_lattice`] but keeps every
/// tree cell closed (zero monopole). Clears `out` first; fails rather than reallocate.
pub fn pack_rings(
    corners: &PointSlices<'_>,
    rows: usize,
    cols: usize,
    gamma: &[f64],
    out: &mut SegmentBuffer,
) -> Result<(), TreecodeError> {
    let needed = 4 * rows * cols;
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
    let p = |i: usize, j: usize| {
        let k = i * (cols + 1) + j;
        [corners.x[k], corners.y[k], corners.z[k]]
    };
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

/// One k-d tree node: items `start..end` of the permuted order; `left == NO_CHILD` for a leaf.
#[derive(Debug, Clone, Copy, Default)]
struct Node {
    start: u32,
    end: u32,
    left: u32,
    right: u32,
    lo: [f64; 3],
    hi: [f64; 3],
}

const NO_CHILD: u32 = u32::MAX;

/// Expansion of one source cell about `centre` (see the module docs for the symbols).
#[derive(Debug, Clone, Copy, Default)]
struct Cell {
    /// Bounding box of the cell's segment end points.
    lo: [f64; 3],
    hi: [f64; 3],
    centre: [f64; 3],
    radius: f64,
    /// `Σ |Γ| |d|` over the cell's segments (m³/s): bounds every moment, `|M_n| ≤ S bⁿ`, and so
    /// the truncation error of the expansion (the error-controlled acceptance test).
    strength: f64,
    /// `M0_a`.
    m0: [f64; 3],
    /// `M1_ja` as `m1[j][a]`.
    m1: [[f64; 3]; 3],
    /// `M2_jka` as `m2[a][jk]`, jk in xx, xy, xz, yy, yz, zz.
    m2: [[f64; 6]; 3],
    /// `A_i = ε_iab M1_ba`.
    anti: [f64; 3],
    /// `tr_a = M2_jja`.
    trace: [f64; 3],
}

/// The moments of a [`Cell`] rounded to f32 for the mixed-precision far field.
#[derive(Debug, Clone, Copy, Default)]
struct CellF32 {
    m0: [f32; 3],
    m1: [[f32; 3]; 3],
    m2: [[f32; 6]; 3],
    anti: [f32; 3],
    trace: [f32; 3],
}

impl CellF32 {
    fn from_cell(c: &Cell) -> Self {
        let v3 = |a: [f64; 3]| [a[0] as f32, a[1] as f32, a[2] as f32];
        let v6 = |a: [f64; 6]| {
            [
                a[0] as f32,
                a[1] as f32,
                a[2] as f32,
                a[3] as f32,
                a[4] as f32,
                a[5] as f32,
            ]
        };
        Self {
            m0: v3(c.m0),
            m1: [v3(c.m1[0]), v3(c.m1[1]), v3(c.m1[2])],
            m2: [v6(c.m2[0]), v6(c.m2[1]), v6(c.m2[2])],
            anti: v3(c.anti),
            trace: v3(c.trace),
        }
    }
}

/// Largest target leaf handled by the f32 far field (larger leaves use the f64 far field).
const F32_FAR_MAX_LEAF: usize = 256;

/// Far-field cells summed in f32 before the partial sums are added into the f64 output.
const F32_FAR_FLUSH: usize = 16;

/// Node-count bound for `n` items and leaves of at most `leaf` items: median splits of a node
/// of more than `leaf` items leave at least `⌊(leaf + 1)/2⌋` in each child, so there are at most
/// `n / ⌊(leaf + 1)/2⌋` leaves and twice as many nodes.
fn node_bound(n: usize, leaf: usize) -> usize {
    2 * n.div_ceil(leaf.div_ceil(2).max(1)) + 2
}

/// Source node capacity reserved for `n` segments: enough for groups of 1 to 4 segments
/// ([`Treecode::build_grouped`]); longer groups may report `CapacityExceeded`.
fn source_node_bound(n: usize, leaf: usize) -> usize {
    (1..=4)
        .map(|g| node_bound(n / g, (leaf / g).max(1)))
        .max()
        .unwrap_or(2)
}

/// Lane alignment of the target tree's splits: the f32 lane count of AVX-512 (16), a multiple
/// of every narrower f32 and f64 width.
const TARGET_ALIGN: usize = 16;

/// Where a node of `n > leaf` items splits: the median, or with `align > 1` the multiple of
/// `align` nearest to it when both children keep at least `⌈leaf/2⌉` items (so
/// [`node_bound`] holds). Aligned target leaves fill whole vector lane groups: with plain
/// median splits the free-wake HALE aircraft's 4,466 wake points fell into leaves of 17–18
/// points, two 16-lane f32 groups of which the second carried one or two targets.
fn split_at(n: usize, leaf: usize, align: usize) -> usize {
    let half = n / 2;
    if align <= 1 {
        return half;
    }
    let a = (half + align / 2) / align * align;
    let min = leaf.div_ceil(2).max(1);
    if a >= min && n - a >= min {
        a
    } else {
        half
    }
}

/// A key point and the item (segment group or target) it stands for: the k-d build partitions
/// these in place, so that the selection compares contiguous keys instead of chasing indices.
#[derive(Debug, Clone, Copy, Default)]
struct KeyItem {
    k: [f64; 3],
    i: u32,
}

/// Nodes of the k-d tree over `n` items: fixed by `n` alone (the splits depend only on counts),
/// which is what lets the root's two subtrees be built at once into disjoint runs of nodes.
fn kd_node_count(n: usize, leaf: usize, align: usize) -> usize {
    if n <= leaf {
        1
    } else {
        let h = split_at(n, leaf, align);
        1 + kd_node_count(h, leaf, align) + kd_node_count(n - h, leaf, align)
    }
}

/// Makes the node for `items` (global item offset `start`) at `nodes[0]`, global index
/// `base`, and partitions `items` at its split; returns the split (`None` for a leaf).
fn kd_node(
    nodes: &mut [Node],
    items: &mut [KeyItem],
    start: usize,
    leaf: usize,
    align: usize,
) -> Option<usize> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for it in items.iter() {
        for d in 0..3 {
            lo[d] = fmin(lo[d], it.k[d]);
            hi[d] = fmax(hi[d], it.k[d]);
        }
    }
    let n = items.len();
    nodes[0] = Node {
        start: start as u32,
        end: (start + n) as u32,
        left: NO_CHILD,
        right: NO_CHILD,
        lo,
        hi,
    };
    if n <= leaf {
        return None;
    }
    let ext = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    let dim = if ext[0] >= ext[1] && ext[0] >= ext[2] {
        0
    } else if ext[1] >= ext[2] {
        1
    } else {
        2
    };
    let half = split_at(n, leaf, align);
    items.select_nth_unstable_by(half, |a, b| {
        a.k[dim].total_cmp(&b.k[dim]).then(a.i.cmp(&b.i))
    });
    Some(half)
}

/// Builds the k-d tree over `items` into `nodes` (exactly [`kd_node_count`] of them, global
/// index of `nodes[0]` = `base`) in pre-order, split at the median or the lane-aligned point
/// next to it ([`split_at`]), along the longest side of each node's key box. Recursion depth is
/// at most about `log2(n / leaf) + 2`.
fn build_kd(
    nodes: &mut [Node],
    base: usize,
    items: &mut [KeyItem],
    start: usize,
    leaf: usize,
    align: usize,
) {
    if let Some(half) = kd_node(nodes, items, start, leaf, align) {
        let nl = kd_node_count(half, leaf, align);
        let (me, rest) = nodes.split_at_mut(1);
        let (nodes_l, nodes_r) = rest.split_at_mut(nl);
        let (items_l, items_r) = items.split_at_mut(half);
        build_kd(nodes_l, base + 1, items_l, start, leaf, align);
        build_kd(nodes_r, base + 1 + nl, items_r, start + half, leaf, align);
        me[0].left = (base + 1) as u32;
        me[0].right = (base + 1 + nl) as u32;
    }
}

/// [`build_kd`] of a whole tree (`nodes` sized to [`kd_node_count`]), the root's two subtrees
/// through `fork` (on two threads when it has them; the tree is the same either way).
fn build_kd_forked(
    nodes: &mut [Node],
    items: &mut [KeyItem],
    leaf: usize,
    align: usize,
    fork: &mut Fork<'_>,
) {
    if items.is_empty() {
        return;
    }
    if let Some(half) = kd_node(nodes, items, 0, leaf, align) {
        let nl = kd_node_count(half, leaf, align);
        let (me, rest) = nodes.split_at_mut(1);
        let (nodes_l, nodes_r) = rest.split_at_mut(nl);
        let (items_l, items_r) = items.split_at_mut(half);
        me[0].left = 1;
        me[0].right = (1 + nl) as u32;
        let mut right = Some((nodes_r, items_r));
        let mut left = Some((nodes_l, items_l));
        fork(
            &mut || {
                if let Some((nd, it)) = right.take() {
                    build_kd(nd, 1 + nl, it, half, leaf, align);
                }
            },
            &mut || {
                if let Some((nd, it)) = left.take() {
                    build_kd(nd, 1, it, 0, leaf, align);
                }
            },
        );
    }
}

/// The source segments in tree order rounded to f32 for the mixed-precision near field, end
/// points relative to the centre of their leaf's cell (the subtraction done in f64).
#[derive(Debug, Clone, Default)]
struct Segments32 {
    a: [Vec<f32>; 3],
    b: [Vec<f32>; 3],
    /// `b − a`, rounded from the f64 difference.
    r0: [Vec<f32>; 3],
    gamma: Vec<f32>,
    /// The per-segment core term, or `|r0|²` (times `rc²` at evaluation) without one; kept in
    /// f64 so that the product with `rc²` rounds exactly as the per-segment term `rc² |r0|²`.
    core: Vec<f64>,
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

    fn reserve(&mut self, n: usize) {
        for v in self.columns() {
            v.reserve(n.saturating_sub(v.len()));
        }
        self.core.reserve(n.saturating_sub(self.core.len()));
    }

    /// Sets the length to `n` (within the capacity: no allocation on the step path).
    fn resize(&mut self, n: usize) {
        for v in self.columns() {
            v.resize(n, 0.0);
        }
        self.core.resize(n, 0.0);
    }
}

/// Runs two closures and returns when both have run: the first may go to another thread
/// ([`Treecode::build_with_core_params_forked`]).
pub type Fork<'f> = dyn FnMut(&mut (dyn FnMut() + Send), &mut dyn FnMut()) + 'f;

/// The one-thread [`Fork`]: the second closure, then the first.
fn sequential(other: &mut (dyn FnMut() + Send), mine: &mut dyn FnMut()) {
    mine();
    other();
}

/// Mutable view of a run of a [`SegmentBuffer`]'s segments.
struct SegmentsMut<'a> {
    x1: &'a mut [f64],
    y1: &'a mut [f64],
    z1: &'a mut [f64],
    x2: &'a mut [f64],
    y2: &'a mut [f64],
    z2: &'a mut [f64],
    gamma: &'a mut [f64],
}

impl<'a> SegmentsMut<'a> {
    fn of(b: &'a mut SegmentBuffer) -> Self {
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
    fn split_at_mut(self, mid: usize) -> (Self, Self) {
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

    fn as_slices(&self) -> SegmentSlices<'_> {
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
struct Segments32Mut<'a> {
    a: [&'a mut [f32]; 3],
    b: [&'a mut [f32]; 3],
    r0: [&'a mut [f32]; 3],
    gamma: &'a mut [f32],
    core: &'a mut [f64],
}

impl Segments32 {
    /// The segments before and after `mid`.
    fn split_at_mut(&mut self, mid: usize) -> (Segments32Mut<'_>, Segments32Mut<'_>) {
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

/// The caller's segments (in its order) and their per-segment core terms, in groups of
/// `group_len` that the tree keeps together.
struct Source<'a> {
    segs: &'a SegmentSlices<'a>,
    core: Option<&'a [f64]>,
    group_len: usize,
}

/// One of the root's two subtrees during a build: its groups (`perm`), its run of nodes (from
/// global index `node_base`) and of tree-ordered segments (from `seg_base`), and the per-node and
/// per-segment outputs for them.
struct Half<'a> {
    perm: &'a [u32],
    segs: SegmentsMut<'a>,
    core: &'a mut [f64],
    nodes: &'a [Node],
    node_base: usize,
    cells: &'a mut [Cell],
    cells32: &'a mut [CellF32],
    ratio: &'a mut [f64],
    s32: Segments32Mut<'a>,
    seg_base: usize,
}

/// Fills one [`Half`]: its segments in tree order, then per leaf the expansion, the core measure
/// of the f32 near field and the f32 segment copies relative to the leaf's centre, then its
/// parents (the root, shared by both halves, is left to the caller).
fn fill_half(arch: Arch, input: &Source<'_>, h: Half<'_>) {
    struct Job<'a, 'b> {
        input: &'a Source<'b>,
        h: Half<'a>,
    }
    impl WithSimd for Job<'_, '_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: Simd>(self, _: S) {
            fill_half_impl(self.input, self.h)
        }
    }
    // Compiled for the dispatched instruction set (FMA and wider registers for the moment
    // sums); the arithmetic is the same at every level.
    arch.dispatch(Job { input, h })
}

#[inline(always)]
fn fill_half_impl(input: &Source<'_>, h: Half<'_>) {
    let Half {
        perm,
        segs,
        core: core_out,
        nodes,
        node_base,
        cells,
        cells32,
        ratio,
        s32,
        seg_base,
    } = h;
    let g = input.group_len;
    let src = input.segs;
    for (qi, &q) in perm.iter().enumerate() {
        for j in 0..g {
            let (k, o) = (q as usize * g + j, qi * g + j);
            segs.x1[o] = src.x1[k];
            segs.y1[o] = src.y1[k];
            segs.z1[o] = src.z1[k];
            segs.x2[o] = src.x2[k];
            segs.y2[o] = src.y2[k];
            segs.z2[o] = src.z2[k];
            segs.gamma[o] = src.gamma[k];
            if let Some(c) = input.core {
                core_out[o] = c[k];
            }
        }
    }
    let segs = segs.as_slices();
    let core = input.core.map(|_| &*core_out);
    let Segments32Mut {
        a: sa,
        b: sb,
        r0: sr,
        gamma: sg,
        core: sc,
    } = s32;
    for (i, node) in nodes.iter().enumerate() {
        if node.left != NO_CHILD {
            continue;
        }
        let (start, end) = (node.start as usize - seg_base, node.end as usize - seg_base);
        let cell = leaf_cell(&segs, start, end);
        let c = cell.centre;
        cells[i] = cell;
        let mut worst = 0.0_f64;
        for q in start..end {
            let a = [segs.x1[q], segs.y1[q], segs.z1[q]];
            let b = [segs.x2[q], segs.y2[q], segs.z2[q]];
            let r0 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let l2 = r0[0] * r0[0] + r0[1] * r0[1] + r0[2] * r0[2];
            for d in 0..3 {
                sa[d][q] = (a[d] - c[d]) as f32;
                sb[d][q] = (b[d] - c[d]) as f32;
                sr[d][q] = r0[d] as f32;
            }
            sg[q] = segs.gamma[q] as f32;
            let r = match core {
                Some(param) => {
                    let cp = param[q];
                    sc[q] = cp;
                    if cp > 0.0 {
                        l2 * l2 / cp
                    } else if l2 > 0.0 {
                        f64::INFINITY
                    } else {
                        0.0
                    }
                }
                None => {
                    sc[q] = l2;
                    l2
                }
            };
            worst = fmax(worst, r);
        }
        ratio[i] = worst;
    }
    for i in (0..nodes.len()).rev() {
        let node = nodes[i];
        if node.left != NO_CHILD {
            if node_base + i == 0 {
                continue;
            }
            let (l, r) = (
                node.left as usize - node_base,
                node.right as usize - node_base,
            );
            cells[i] = parent_cell(&cells[l], &cells[r]);
            ratio[i] = ratio[l].max(ratio[r]);
        }
        cells32[i] = CellF32::from_cell(&cells[i]);
    }
}

/// The source side: segments in tree order, nodes and their expansions.
#[derive(Debug)]
struct SourceTree {
    segs: SegmentBuffer,
    /// The k-d build's scratch (one key per segment group).
    items: Vec<KeyItem>,
    perm: Vec<u32>,
    nodes: Vec<Node>,
    cells: Vec<Cell>,
    cells32: Vec<CellF32>,
    /// Per node, the core measure of the f32 near field ([`F32_CORE_RATIO_MAX`]): with
    /// per-segment cores the largest `l⁴ / (rc l)²` = `(l / rc)²` of its segments (infinite if one
    /// has no core), else the largest `l²` (compared with `F32_CORE_RATIO_MAX · rc²`).
    core_ratio: Vec<f64>,
    /// The segments in f32 relative to their leaf's centre.
    segs32: Segments32,
    /// Per-segment offset-core terms in tree order, when given at build.
    core_param: Vec<f64>,
    per_segment_core: bool,
    built: bool,
    /// Topology (permutation and nodes) kept for reuse: for `topo_n` segments in groups of
    /// `topo_g`, used by `topo_age` builds so far.
    topo_n: usize,
    topo_g: usize,
    topo_age: u32,
    /// Builds taken off the next partition's life, once ([`Treecode::set_topology_phase`]).
    topo_phase: u32,
}

/// The target side: targets in tree order and the leaves (groups) of their tree.
#[derive(Debug)]
struct TargetTree {
    pts: [Vec<f64>; 3],
    /// The k-d build's scratch.
    items: Vec<KeyItem>,
    perm: Vec<u32>,
    nodes: Vec<Node>,
    leaves: Vec<u32>,
    /// Topology kept for reuse: for `topo_n` targets, used by `topo_age` preparations so far.
    topo_n: usize,
    topo_age: u32,
    /// Preparations taken off the next partition's life, once.
    topo_phase: u32,
}

/// Barnes–Hut treecode over vortex segments (module docs). Build once per step with
/// [`Treecode::build`], then evaluate any number of target sets.
#[derive(Debug)]
pub struct Treecode {
    arch: Arch,
    leaf_size: usize,
    max_segments: usize,
    max_targets: usize,
    f32_theta: f64,
    f32_far: bool,
    /// Per-cell error tolerance of the strength test, relative to `velocity_scale` (0: off).
    tolerance: f64,
    /// Widest opening the strength test may accept.
    theta_max: f64,
    /// Velocity scale `U` of the strength test (m/s; 0 turns it off).
    velocity_scale: f64,
    /// Largest speed of the last evaluation (0 before the first).
    last_max_speed: f64,
    /// Builds (and target preparations) that share one tree topology (1: rebuild every time).
    topology_steps: u32,
    src: SourceTree,
    tgt: TargetTree,
    out_sorted: [Vec<f64>; 3],
}

/// A copy of the same capacities and settings that carries the tree topology (the partition
/// reused by [`Treecode::set_topology_steps`]), so that a copied plant continues exactly as the
/// original; everything else is rebuilt from the geometry at the next build.
impl Clone for Treecode {
    fn clone(&self) -> Self {
        let mut c = Treecode::with_capacities(self.max_segments, self.max_targets, self.leaf_size);
        c.f32_theta = self.f32_theta;
        c.f32_far = self.f32_far;
        c.tolerance = self.tolerance;
        c.theta_max = self.theta_max;
        c.velocity_scale = self.velocity_scale;
        c.last_max_speed = self.last_max_speed;
        c.topology_steps = self.topology_steps;
        c.src.perm.clone_from(&self.src.perm);
        c.src.nodes.clone_from(&self.src.nodes);
        c.src.topo_n = self.src.topo_n;
        c.src.topo_g = self.src.topo_g;
        c.src.topo_age = self.src.topo_age;
        c.src.topo_phase = self.src.topo_phase;
        c.tgt.perm.clone_from(&self.tgt.perm);
        c.tgt.nodes.clone_from(&self.tgt.nodes);
        c.tgt.leaves.clone_from(&self.tgt.leaves);
        c.tgt.topo_n = self.tgt.topo_n;
        c.tgt.topo_age = self.tgt.topo_age;
        c.tgt.topo_phase = self.tgt.topo_phase;
        c
    }
}

impl Treecode {
    /// Treecode for up to `max_segments` segments and as many targets, `leaf_size` items per
    /// leaf (values below 1 are raised to 1; [`DEFAULT_LEAF_SIZE`] is a good choice).
    pub fn with_capacity(max_segments: usize, leaf_size: usize) -> Self {
        Self::with_capacities(max_segments, max_segments, leaf_size)
    }

    /// Treecode for up to `max_segments` sources and `max_targets` targets. All memory is
    /// allocated here.
    pub fn with_capacities(max_segments: usize, max_targets: usize, leaf_size: usize) -> Self {
        let leaf_size = leaf_size.max(1);
        let mut tc = Self {
            arch: Arch::new(),
            leaf_size,
            max_segments: 0,
            max_targets: 0,
            f32_theta: DEFAULT_F32_THETA,
            tolerance: DEFAULT_TOLERANCE,
            theta_max: DEFAULT_THETA_MAX,
            velocity_scale: 0.0,
            last_max_speed: 0.0,
            f32_far: DEFAULT_F32_FAR_FIELD,
            topology_steps: 1,
            src: SourceTree {
                segs: SegmentBuffer::default(),
                items: Vec::new(),
                perm: Vec::new(),
                nodes: Vec::new(),
                cells: Vec::new(),
                cells32: Vec::new(),
                core_ratio: Vec::new(),
                segs32: Segments32::default(),
                core_param: Vec::new(),
                per_segment_core: false,
                built: false,
                topo_n: 0,
                topo_g: 0,
                topo_age: 0,
                topo_phase: 0,
            },
            tgt: TargetTree {
                pts: [Vec::new(), Vec::new(), Vec::new()],
                items: Vec::new(),
                perm: Vec::new(),
                nodes: Vec::new(),
                leaves: Vec::new(),
                topo_n: 0,
                topo_age: 0,
                topo_phase: 0,
            },
            out_sorted: [Vec::new(), Vec::new(), Vec::new()],
        };
        tc.reserve(max_segments, max_targets);
        tc
    }

    /// Grows the capacities to at least the given counts (allocates: call outside the step path).
    pub fn reserve(&mut self, max_segments: usize, max_targets: usize) {
        let leaf = self.leaf_size;
        if max_segments > self.max_segments {
            let n = max_segments;
            let nb = source_node_bound(n, leaf);
            let s = &mut self.src;
            let grow = |v: &mut Vec<f64>| v.reserve(n.saturating_sub(v.len()));
            grow(&mut s.segs.x1);
            grow(&mut s.segs.y1);
            grow(&mut s.segs.z1);
            grow(&mut s.segs.x2);
            grow(&mut s.segs.y2);
            grow(&mut s.segs.z2);
            grow(&mut s.segs.gamma);
            grow(&mut s.core_param);
            s.items.reserve(n.saturating_sub(s.items.len()));
            s.perm.reserve(n.saturating_sub(s.perm.len()));
            s.nodes.reserve(nb.saturating_sub(s.nodes.len()));
            s.cells.reserve(nb.saturating_sub(s.cells.len()));
            s.cells32.reserve(nb.saturating_sub(s.cells32.len()));
            s.core_ratio.reserve(nb.saturating_sub(s.core_ratio.len()));
            s.segs32.reserve(n);
            self.max_segments = n;
        }
        if max_targets > self.max_targets {
            let n = max_targets;
            let nb = node_bound(n, leaf);
            let t = &mut self.tgt;
            for k in t.pts.iter_mut().chain(self.out_sorted.iter_mut()) {
                k.reserve(n.saturating_sub(k.len()));
            }
            t.perm.reserve(n.saturating_sub(t.perm.len()));
            t.items.reserve(n.saturating_sub(t.items.len()));
            t.nodes.reserve(nb.saturating_sub(t.nodes.len()));
            t.leaves.reserve(nb.saturating_sub(t.leaves.len()));
            self.max_targets = n;
        }
    }

    /// Sets the mixed-precision near-field parameter `θ_f32` ([`DEFAULT_F32_THETA`]): source
    /// leaves with `b < θ_f32 d` are summed in f32. Infinity sends every leaf not overlapping the
    /// target group to f32; 0, a negative value or NaN turns the f32 path off.
    pub fn set_f32_theta(&mut self, f32_theta: f64) {
        self.f32_theta = if f32_theta >= 0.0 { f32_theta } else { 0.0 };
    }

    /// Chooses f32 arithmetic for the far-field expansions (partial sums over
    /// `F32_FAR_FLUSH` = 16 cells added into f64), or f64 throughout.
    pub fn set_f32_far_field(&mut self, on: bool) {
        self.f32_far = on;
    }

    /// Reuses a tree's topology (the k-d partition: which segments, or targets, share a cell)
    /// for `steps` consecutive builds (target preparations) of the same count before
    /// partitioning afresh; 0 or 1 partitions at every build. A lattice wake is stored in a
    /// fixed order (row, column) whose positions move little from one step to the next, so the
    /// old partition still groups neighbours; the cells' centres, radii, boxes and moments are
    /// always recomputed from the current geometry, so the acceptance test, and with it the
    /// accuracy, is that of a fresh build: only the efficiency drifts, slowly, until the next
    /// partition. The schedule counts builds only, so results stay deterministic and the
    /// same whatever the thread count.
    pub fn set_topology_steps(&mut self, steps: u32) {
        self.topology_steps = steps.max(1);
    }

    /// Staggers the partition schedule: the next source partition lives `source` builds fewer,
    /// and the next target partition `target` preparations fewer, than
    /// [`Treecode::set_topology_steps`] says (later ones the full count). A fresh k-d partition
    /// costs more than a build on a kept one (the median selections); giving the source and
    /// target trees, and several treecodes in one step, different phases spreads those costs
    /// over different steps instead of stacking them on one. Deterministic: a schedule of
    /// counts, carried by a copy.
    pub fn set_topology_phase(&mut self, source: u32, target: u32) {
        self.src.topo_phase = source;
        self.tgt.topo_phase = target;
    }

    /// Builds (target preparations) that share one topology.
    pub fn topology_steps(&self) -> u32 {
        self.topology_steps
    }

    /// Whether the far field runs in f32.
    pub fn f32_far_field(&self) -> bool {
        self.f32_far
    }

    /// The mixed-precision near-field parameter in use.
    pub fn f32_theta(&self) -> f64 {
        self.f32_theta
    }

    /// Capacity for segments.
    pub fn max_segments(&self) -> usize {
        self.max_segments
    }

    /// Capacity for targets.
    pub fn max_targets(&self) -> usize {
        self.max_targets
    }

    /// Items per leaf.
    pub fn leaf_size(&self) -> usize {
        self.leaf_size
    }

    /// Number of source nodes of the last build.
    pub fn source_node_count(&self) -> usize {
        self.src.nodes.len()
    }

    /// Builds the source tree and the expansions of every cell from free segments (copied, in tree
    /// order). Allocation-free within the capacity. Same as [`Treecode::build_grouped`] with
    /// groups of one.
    pub fn build(&mut self, segments: &SegmentSlices<'_>) -> Result<(), TreecodeError> {
        self.build_grouped(segments, 1)
    }

    /// Builds the source tree over groups of `group_len` consecutive segments that stay together
    /// in one leaf: `group_len = 4` with [`pack_rings`] keeps every vortex ring whole, so every
    /// cell's monopole `Σ Γ dl` is exactly zero and its far field starts at the dipole (the ring's
    /// `Γ × vector area`), which is what keeps the expansion accurate on a wake sheet
    /// (`tests/treecode_accuracy.rs` compares the two packings). The tree is built over the group
    /// centroids with `max(1, leaf_size / group_len)` groups per leaf. Allocation-free within the
    /// capacity.
    pub fn build_grouped(
        &mut self,
        segments: &SegmentSlices<'_>,
        group_len: usize,
    ) -> Result<(), TreecodeError> {
        self.build_impl(segments, group_len, None, &mut sequential)
    }

    /// As [`Treecode::build`], with one offset-core term per segment, `core_param[k]` =
    /// `(rc_k |r0_k|)²` (m⁴; the van Garrel core with a radius of its own per segment, as the
    /// UVLM stores it). The near field then ignores the `core_radius_m` argument of
    /// [`Treecode::velocities`]; the far field is core-free either way.
    pub fn build_with_core_params(
        &mut self,
        segments: &SegmentSlices<'_>,
        core_param: &[f64],
    ) -> Result<(), TreecodeError> {
        self.build_with_core_params_forked(segments, core_param, &mut sequential)
    }

    /// As [`Treecode::build_with_core_params`], with the per-leaf part of the build (the
    /// leaves' expansions and f32 copies, about half the build) split in two: `fork(a, b)` must
    /// run both closures, on two threads or one after the other, and return when both are
    /// done. The result is the same either way (each leaf is computed by one closure).
    pub fn build_with_core_params_forked(
        &mut self,
        segments: &SegmentSlices<'_>,
        core_param: &[f64],
        fork: &mut Fork<'_>,
    ) -> Result<(), TreecodeError> {
        if core_param.len() != segments.len() {
            return Err(TreecodeError::InconsistentLengths);
        }
        if let Some(index) = core_param
            .iter()
            .position(|c| !(c.is_finite() && *c >= 0.0))
        {
            return Err(TreecodeError::InvalidCoreParameter { index });
        }
        self.build_impl(segments, 1, Some(core_param), fork)
    }

    fn build_impl(
        &mut self,
        segments: &SegmentSlices<'_>,
        group_len: usize,
        core_param: Option<&[f64]>,
        fork: &mut Fork<'_>,
    ) -> Result<(), TreecodeError> {
        if !segments.is_consistent() || group_len == 0 || !segments.len().is_multiple_of(group_len)
        {
            return Err(TreecodeError::InconsistentLengths);
        }
        let n = segments.len();
        if n > self.max_segments {
            return Err(TreecodeError::CapacityExceeded {
                kind: CapacityKind::Segments,
                needed: n,
                capacity: self.max_segments,
            });
        }
        for k in 0..n {
            let ok = segments.x1[k].is_finite()
                && segments.y1[k].is_finite()
                && segments.z1[k].is_finite()
                && segments.x2[k].is_finite()
                && segments.y2[k].is_finite()
                && segments.z2[k].is_finite()
                && segments.gamma[k].is_finite();
            if !ok {
                return Err(TreecodeError::NonFiniteSegment { index: k });
            }
        }
        let g = group_len;
        let n_groups = n / g;
        let leaf_groups = (self.leaf_size / g).max(1);
        let arch = self.arch;
        let s = &mut self.src;
        if node_bound(n_groups, leaf_groups) > s.nodes.capacity() {
            return Err(TreecodeError::CapacityExceeded {
                kind: CapacityKind::Segments,
                needed: n,
                capacity: self.max_segments,
            });
        }
        s.built = false;
        let reuse =
            s.topo_age > 0 && s.topo_age < self.topology_steps && s.topo_n == n && s.topo_g == g;
        if reuse {
            s.topo_age += 1;
        } else {
            s.items.clear();
            let inv = 0.5 / g as f64;
            for q in 0..n_groups {
                let (mut kx, mut ky, mut kz) = (0.0, 0.0, 0.0);
                for k in q * g..(q + 1) * g {
                    kx += segments.x1[k] + segments.x2[k];
                    ky += segments.y1[k] + segments.y2[k];
                    kz += segments.z1[k] + segments.z2[k];
                }
                s.items.push(KeyItem {
                    k: [kx * inv, ky * inv, kz * inv],
                    i: q as u32,
                });
            }
            s.nodes.clear();
            if n_groups > 0 {
                s.nodes
                    .resize(kd_node_count(n_groups, leaf_groups, 1), Node::default());
            }
            build_kd_forked(&mut s.nodes, &mut s.items, leaf_groups, 1, fork);
            s.perm.clear();
            s.perm.extend(s.items.iter().map(|it| it.i));
            // Node ranges from groups to segments.
            for node in &mut s.nodes {
                node.start *= g as u32;
                node.end *= g as u32;
            }
            s.topo_n = n;
            s.topo_g = g;
            s.topo_age = 1 + core::mem::take(&mut s.topo_phase);
        }
        // Everything per node below runs in two halves, the root's two subtrees, which own
        // disjoint runs of nodes and segments (pre-order): the segments copied into tree order
        // (each group's segments in their given order), the leaves' expansions, core measures
        // and f32 copies, then the parents, children before parents (pre-order reversed). The
        // root is joined last. Every entry is written, so the buffers are only sized.
        let nn = s.nodes.len();
        s.per_segment_core = core_param.is_some();
        s.segs.resize(n);
        s.core_param
            .resize(if s.per_segment_core { n } else { 0 }, 0.0);
        s.cells.resize(nn, Cell::default());
        s.cells32.resize(nn, CellF32::default());
        s.core_ratio.resize(nn, 0.0);
        s.segs32.resize(n);
        let root_internal = nn > 1 && s.nodes[0].left != NO_CHILD;
        let (split, seg_split) = if root_internal {
            let r = s.nodes[0].right as usize;
            (r, s.nodes[r].start as usize)
        } else {
            (nn, n)
        };
        {
            let SourceTree {
                segs,
                perm,
                nodes,
                cells,
                cells32,
                core_ratio,
                segs32,
                core_param: core_out,
                ..
            } = s;
            let (segs_l, segs_r) = SegmentsMut::of(segs).split_at_mut(seg_split);
            let (core_l, core_r) = if core_param.is_some() {
                core_out.split_at_mut(seg_split)
            } else {
                (&mut [][..], &mut [][..])
            };
            let (perm_l, perm_r) = perm.split_at(seg_split / g);
            let (cells_l, cells_r) = cells.split_at_mut(split);
            let (c32_l, c32_r) = cells32.split_at_mut(split);
            let (ratio_l, ratio_r) = core_ratio.split_at_mut(split);
            let (s32_l, s32_r) = segs32.split_at_mut(seg_split);
            let (nodes_l, nodes_r) = nodes.split_at(split);
            let input = Source {
                segs: segments,
                core: core_param,
                group_len: g,
            };
            let mut right = Some(Half {
                perm: perm_r,
                segs: segs_r,
                core: core_r,
                nodes: nodes_r,
                node_base: split,
                cells: cells_r,
                cells32: c32_r,
                ratio: ratio_r,
                s32: s32_r,
                seg_base: seg_split,
            });
            let mut left = Some(Half {
                perm: perm_l,
                segs: segs_l,
                core: core_l,
                nodes: nodes_l,
                node_base: 0,
                cells: cells_l,
                cells32: c32_l,
                ratio: ratio_l,
                s32: s32_l,
                seg_base: 0,
            });
            fork(
                &mut || {
                    if let Some(h) = right.take() {
                        fill_half(arch, &input, h);
                    }
                },
                &mut || {
                    if let Some(h) = left.take() {
                        fill_half(arch, &input, h);
                    }
                },
            );
        }
        if root_internal {
            let (l, r) = (s.nodes[0].left as usize, s.nodes[0].right as usize);
            s.cells[0] = parent_cell(&s.cells[l], &s.cells[r]);
            s.core_ratio[0] = s.core_ratio[l].max(s.core_ratio[r]);
            s.cells32[0] = CellF32::from_cell(&s.cells[0]);
        }
        s.built = true;
        Ok(())
    }

    /// Velocities (m/s) induced by the built segments at `targets`, written (not added) to `out`.
    /// `theta` is the opening parameter (module docs), `core_radius_m` the offset core of the near
    /// field. Single thread; allocation-free within the capacity.
    pub fn velocities(
        &mut self,
        targets: &PointSlices<'_>,
        theta: f64,
        core_radius_m: f64,
        out: &mut VelocitySlicesMut<'_>,
    ) -> Result<TreecodeStats, TreecodeError> {
        self.velocities_threaded(targets, theta, core_radius_m, out, 1)
    }

    /// As [`Treecode::velocities`], on `n_threads` threads: the calling thread and
    /// `n_threads − 1` scoped threads claim the chunks of [`Treecode::evaluate_shared`].
    /// Bit-identical to the single-thread result for any `n_threads`. Spawning allocates; see
    /// the module docs.
    pub fn velocities_threaded(
        &mut self,
        targets: &PointSlices<'_>,
        theta: f64,
        core_radius_m: f64,
        out: &mut VelocitySlicesMut<'_>,
        n_threads: usize,
    ) -> Result<TreecodeStats, TreecodeError> {
        self.prepare_targets(targets, out.len())?;
        let helpers = n_threads.max(1) - 1;
        let mut share = |job: &(dyn Fn(End) + Sync)| {
            if helpers == 0 {
                return job(End::Front);
            }
            std::thread::scope(|scope| {
                for _ in 0..helpers {
                    scope.spawn(|| job(End::Back));
                }
                job(End::Front);
            });
        };
        let stats = self.evaluate_shared(theta, core_radius_m, &mut share)?;
        self.scatter(out);
        Ok(stats)
    }

    /// First half of an evaluation for callers with their own threads: copies `targets` into tree
    /// order and builds the target tree. `out_len` is the length of the output the caller will
    /// pass to [`Treecode::finish`] (checked here).
    pub fn prepare_targets(
        &mut self,
        targets: &PointSlices<'_>,
        out_len: usize,
    ) -> Result<(), TreecodeError> {
        self.prepare_targets_forked(targets, out_len, &mut sequential)
    }

    /// [`Treecode::prepare_targets`] with a new partition's two halves through `fork` (see
    /// [`Treecode::build_with_core_params_forked`]); the same tree either way.
    pub fn prepare_targets_forked(
        &mut self,
        targets: &PointSlices<'_>,
        out_len: usize,
        fork: &mut Fork<'_>,
    ) -> Result<(), TreecodeError> {
        if !self.src.built {
            return Err(TreecodeError::NotBuilt);
        }
        if targets.x.len() != targets.y.len() || targets.x.len() != targets.z.len() {
            return Err(TreecodeError::InconsistentLengths);
        }
        let n = targets.len();
        if n > self.max_targets {
            return Err(TreecodeError::CapacityExceeded {
                kind: CapacityKind::Targets,
                needed: n,
                capacity: self.max_targets,
            });
        }
        if out_len != n {
            return Err(TreecodeError::OutputLength {
                got: out_len,
                expected: n,
            });
        }
        for i in 0..n {
            if !(targets.x[i].is_finite() && targets.y[i].is_finite() && targets.z[i].is_finite()) {
                return Err(TreecodeError::NonFiniteTarget { index: i });
            }
        }
        let t = &mut self.tgt;
        let reuse = t.topo_age > 0 && t.topo_age < self.topology_steps && t.topo_n == n;
        if reuse {
            t.topo_age += 1;
        } else {
            t.items.clear();
            t.items.extend((0..n).map(|i| KeyItem {
                k: [targets.x[i], targets.y[i], targets.z[i]],
                i: i as u32,
            }));
            t.nodes.clear();
            t.leaves.clear();
            if n > 0 {
                t.nodes.resize(
                    kd_node_count(n, self.leaf_size, TARGET_ALIGN),
                    Node::default(),
                );
            }
            build_kd_forked(
                &mut t.nodes,
                &mut t.items,
                self.leaf_size,
                TARGET_ALIGN,
                fork,
            );
            t.perm.clear();
            t.perm.extend(t.items.iter().map(|it| it.i));
            for (ni, node) in t.nodes.iter().enumerate() {
                if node.left == NO_CHILD {
                    t.leaves.push(ni as u32);
                }
            }
            t.topo_n = n;
            t.topo_age = 1 + core::mem::take(&mut t.topo_phase);
        }
        // Pre-order visits leaves left to right, so the leaves tile 0..n in order.
        for d in 0..3 {
            t.pts[d].clear();
        }
        let src = [targets.x, targets.y, targets.z];
        for &p in &t.perm {
            for d in 0..3 {
                t.pts[d].push(src[d][p as usize]);
            }
        }
        if reuse {
            // The boxes (the acceptance test's distance) from the current points, children
            // before parents (pre-order reversed).
            for ni in (0..t.nodes.len()).rev() {
                let node = t.nodes[ni];
                let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
                if node.left == NO_CHILD {
                    for i in node.start as usize..node.end as usize {
                        for d in 0..3 {
                            lo[d] = lo[d].min(t.pts[d][i]);
                            hi[d] = hi[d].max(t.pts[d][i]);
                        }
                    }
                } else {
                    let (l, r) = (t.nodes[node.left as usize], t.nodes[node.right as usize]);
                    for d in 0..3 {
                        lo[d] = l.lo[d].min(r.lo[d]);
                        hi[d] = l.hi[d].max(r.hi[d]);
                    }
                }
                t.nodes[ni].lo = lo;
                t.nodes[ni].hi = hi;
            }
        }
        for v in &mut self.out_sorted {
            v.clear();
            v.resize(n, 0.0);
        }
        Ok(())
    }

    /// Number of target groups (leaves) of the prepared targets.
    pub fn target_group_count(&self) -> usize {
        self.tgt.leaves.len()
    }

    /// Writes the internal sorted output into `out` in the caller's target order.
    pub fn finish(&mut self, out: &mut VelocitySlicesMut<'_>) {
        self.scatter(out);
    }

    /// Also records the largest speed ([`Treecode::last_max_speed`]).
    fn scatter(&mut self, out: &mut VelocitySlicesMut<'_>) {
        let [ou, ov, ow] = &self.out_sorted;
        let mut max2: f64 = 0.0;
        for (i, &p) in self.tgt.perm.iter().enumerate() {
            let p = p as usize;
            out.u[p] = ou[i];
            out.v[p] = ov[i];
            out.w[p] = ow[i];
            max2 = max2.max(ou[i] * ou[i] + ov[i] * ov[i] + ow[i] * ow[i]);
        }
        self.last_max_speed = if max2.is_finite() { max2.sqrt() } else { 0.0 };
    }

    /// The strength test's settings for the next evaluation.
    fn error_control(&self) -> ErrorControl {
        ErrorControl {
            scale: core::f64::consts::PI * self.tolerance * self.velocity_scale,
            theta_max2: self.theta_max * self.theta_max,
        }
    }

    /// Settings of the error-controlled acceptance (module docs): a cell that fails `b < θ d`
    /// is still used through its expansion when `b < theta_max d` and its error bound
    /// `S b³ / (π d³ (d − b)²)` is at most `tolerance` times the velocity scale
    /// ([`Treecode::set_velocity_scale`]). `tolerance` 0 turns it off; `theta_max` is clamped
    /// to `[θ, 0.9]` at use. A new treecode has [`DEFAULT_TOLERANCE`] and
    /// [`DEFAULT_THETA_MAX`] but no velocity scale, so it uses `b < θ d` alone until given one.
    pub fn set_error_tolerance(&mut self, tolerance: f64, theta_max: f64) {
        self.tolerance = if tolerance > 0.0 && tolerance.is_finite() {
            tolerance
        } else {
            0.0
        };
        self.theta_max = if theta_max.is_finite() {
            theta_max.clamp(0.0, 0.9)
        } else {
            0.0
        };
    }

    /// The velocity scale `U` the strength test's tolerance is relative to (m/s): the largest
    /// velocity of the result, as well as it is known beforehand; a stepping caller passes
    /// the previous step's [`Treecode::last_max_speed`]. 0 (or a non-finite value) turns the
    /// test off.
    pub fn set_velocity_scale(&mut self, u_m_s: f64) {
        self.velocity_scale = if u_m_s.is_finite() && u_m_s > 0.0 {
            u_m_s
        } else {
            0.0
        };
    }

    /// The velocity scale in use (m/s).
    pub fn velocity_scale(&self) -> f64 {
        self.velocity_scale
    }

    /// Largest speed among the targets of the last evaluation (m/s; 0 before the first).
    pub fn last_max_speed(&self) -> f64 {
        self.last_max_speed
    }

    /// Forgets the last evaluation's largest speed and the velocity scale, as for a new
    /// treecode (for a caller that starts its run over).
    pub fn forget_speeds(&mut self) {
        self.last_max_speed = 0.0;
        self.velocity_scale = 0.0;
    }
}

/// Runs one closure on every thread the caller has, telling each the [`End`] of the work it
/// claims from (the calling thread [`End::Front`]), and returns when each has finished with it;
/// a thread that has not started it by then may skip it ([`Treecode::evaluate_shared`]). The
/// one-thread form is `|job| job(End::Front)`.
pub type Share<'f> = dyn FnMut(&(dyn Fn(End) + Sync)) + 'f;

/// Target chunks of [`Treecode::evaluate_shared`]: each about 1/16 of the targets, so that a
/// thread that falls behind (a vCPU the host has paused, or one running slowly) holds up the
/// others by at most one chunk's work (0.1–0.2 ms on the free-wake HALE aircraft's roll-up)
/// instead of a half.
pub const SHARED_CHUNKS: usize = 16;

impl Treecode {
    /// Evaluates the prepared targets ([`Treecode::prepare_targets_forked`]) in
    /// [`SHARED_CHUNKS`] contiguous runs of target leaves that the threads behind `share` claim
    /// one at a time ([`crate::aero::share`]), then leaves the result for [`Treecode::finish`].
    /// A thread takes the next chunk when it is done with its last, so the work follows the
    /// speed each thread actually gets: on a virtual machine one vCPU is often slowed or paused
    /// for milliseconds while the other runs on, and a fixed split into halves waits for the
    /// slow one. Each target's sum is its leaf's walk whichever thread runs it, so the result
    /// is bit-identical to [`Treecode::velocities`] for any thread count and any claim order;
    /// the work counts are summed per chunk and so are the same too.
    pub fn evaluate_shared(
        &mut self,
        theta: f64,
        core_radius_m: f64,
        share: &mut Share<'_>,
    ) -> Result<TreecodeStats, TreecodeError> {
        use core::sync::atomic::{AtomicU64, Ordering};
        check_knobs(theta, core_radius_m)?;
        if !self.src.built {
            return Err(TreecodeError::NotBuilt);
        }
        let knobs = Knobs::new(theta, self.f32_theta, self.f32_far, self.error_control());
        let arch = self.arch;
        let (src, tgt) = (&self.src, &self.tgt);
        let n = tgt.pts[0].len();
        let [ou, ov, ow] = &mut self.out_sorted;
        let (mut ru, mut rv, mut rw) = (&mut ou[..n], &mut ov[..n], &mut ow[..n]);
        let chunks = Claims::new(core::array::from_fn::<_, SHARED_CHUNKS, _>(|c| {
            // `part_leaves` gives consecutive leaf runs, so the chunks take the outputs in turn.
            let leaves = part_leaves(tgt, c, SHARED_CHUNKS);
            let n_t = targets_in(tgt, &leaves);
            let (u, r) = core::mem::take(&mut ru).split_at_mut(n_t);
            ru = r;
            let (v, r) = core::mem::take(&mut rv).split_at_mut(n_t);
            rv = r;
            let (w, r) = core::mem::take(&mut rw).split_at_mut(n_t);
            rw = r;
            (n_t > 0).then_some((leaves, u, v, w))
        }));
        debug_assert!(ru.is_empty() && rv.is_empty() && rw.is_empty());
        let counts = [const { AtomicU64::new(0) }; 3];
        let job = |end: End| {
            while let Some((leaves, u, v, w)) = chunks.claim(end) {
                let st = evaluate_range(arch, src, tgt, leaves, knobs, core_radius_m, u, v, w);
                counts[0].fetch_add(st.near_pairs, Ordering::Relaxed);
                counts[1].fetch_add(st.near_pairs_f32, Ordering::Relaxed);
                counts[2].fetch_add(st.far_evaluations, Ordering::Relaxed);
            }
        };
        share(&job);
        // Every chunk is claimed by now if `share` ran `job` here; if it did not, this run
        // does the rest (nothing when nothing is left).
        job(End::Front);
        Ok(TreecodeStats {
            near_pairs: counts[0].load(Ordering::Relaxed),
            near_pairs_f32: counts[1].load(Ordering::Relaxed),
            far_evaluations: counts[2].load(Ordering::Relaxed),
        })
    }
}

fn check_knobs(theta: f64, core_radius_m: f64) -> Result<(), TreecodeError> {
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

/// Target leaves of part `part` of `n_parts`: contiguous runs holding about equal numbers of
/// targets (split by cumulative count, so it depends only on the target tree).
fn part_leaves(t: &TargetTree, part: usize, n_parts: usize) -> core::ops::Range<usize> {
    let n = t.pts[0].len();
    let bound = |p: usize| -> usize {
        if p == 0 {
            return 0;
        }
        if p >= n_parts {
            return t.leaves.len();
        }
        let target = n * p / n_parts;
        // First leaf whose start is at or past `target`.
        t.leaves
            .partition_point(|&li| (t.nodes[li as usize].start as usize) < target)
    };
    bound(part)..bound(part + 1)
}

fn targets_in(t: &TargetTree, leaves: &core::ops::Range<usize>) -> usize {
    if leaves.is_empty() {
        return 0;
    }
    let first = t.nodes[t.leaves[leaves.start] as usize].start as usize;
    let last = t.nodes[t.leaves[leaves.end - 1] as usize].end as usize;
    last - first
}

/// Moments of the segments `start..end` about their end-point box centre.
/// `a.min(b)` for numbers known to be finite: a compare and a select, without `f64::min`'s NaN
/// handling (the build checks every coordinate first).
#[inline(always)]
fn fmin(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

/// `a.max(b)` for finite numbers (see [`fmin`]).
#[inline(always)]
fn fmax(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

#[inline(always)]
fn leaf_cell(s: &SegmentSlices<'_>, start: usize, end: usize) -> Cell {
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
        // `d / 12` once per segment: a division in the 18-term loop below was a third of the
        // build.
        let d12 = [d[0] / 12.0, d[1] / 12.0, d[2] / 12.0];
        let m = [
            0.5 * (a[0] + b[0]),
            0.5 * (a[1] + b[1]),
            0.5 * (a[2] + b[2]),
        ];
        for ax in 0..3 {
            let gd = g * d[ax];
            cell.m0[ax] += gd;
            for j in 0..3 {
                cell.m1[j][ax] += gd * m[j];
            }
            let mut q = 0;
            for j in 0..3 {
                for kk in j..3 {
                    cell.m2[ax][q] += gd * (m[j] * m[kk] + d[j] * d12[kk]);
                    q += 1;
                }
            }
        }
    }
    cell.radius = r2max.sqrt();
    finish_cell(&mut cell);
    cell
}

/// Parent expansion from its two children by shifting their moments to the parent centre.
#[inline(always)]
fn parent_cell(l: &Cell, r: &Cell) -> Cell {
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
            cell.m0[a] += ch.m0[a];
            for j in 0..3 {
                cell.m1[j][a] += ch.m1[j][a] + t[j] * ch.m0[a];
            }
            let mut q = 0;
            for j in 0..3 {
                for k in j..3 {
                    cell.m2[a][q] += ch.m2[a][q]
                        + t[j] * ch.m1[k][a]
                        + t[k] * ch.m1[j][a]
                        + t[j] * t[k] * ch.m0[a];
                    q += 1;
                }
            }
        }
    }
    // Every end point lies in the box, so half its diagonal bounds the radius too.
    let half_diag =
        0.5 * ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt();
    cell.radius = radius.min(half_diag);
    finish_cell(&mut cell);
    cell
}

#[inline(always)]
fn finish_cell(c: &mut Cell) {
    let m1 = &c.m1;
    c.anti = [
        m1[2][1] - m1[1][2],
        m1[0][2] - m1[2][0],
        m1[1][0] - m1[0][1],
    ];
    for a in 0..3 {
        c.trace[a] = c.m2[a][0] + c.m2[a][3] + c.m2[a][5];
    }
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

/// Settings of the error-controlled acceptance for one evaluation.
#[derive(Debug, Clone, Copy)]
struct ErrorControl {
    /// `π τ U` (m/s); 0 turns the test off.
    scale: f64,
    /// `theta_max²`.
    theta_max2: f64,
}

/// Everything the walk needs besides the trees and outputs.
#[derive(Debug, Clone, Copy)]
struct Knobs {
    theta2: f64,
    f32_theta2: f64,
    f32_theta: f64,
    f32_far: bool,
    tol: ErrorControl,
}

impl Knobs {
    fn new(theta: f64, f32_theta: f64, f32_far: bool, tol: ErrorControl) -> Self {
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

/// Walks the source tree for every target leaf in `leaves`, writing the velocities of their
/// targets into `ou`, `ov`, `ow` (indexed from the first target of the first leaf).
#[allow(clippy::too_many_arguments)]
fn evaluate_range(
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
        let Knobs {
            f32_theta,
            f32_theta2,
            f32_far,
            ..
        } = knobs;
        if leaves.is_empty() || src.nodes.is_empty() {
            ou.fill(0.0);
            ov.fill(0.0);
            ow.fill(0.0);
            return stats;
        }
        let base = tgt.nodes[tgt.leaves[leaves.start] as usize].start as usize;
        let tx = &tgt.pts[0][base..base + ou.len()];
        let ty = &tgt.pts[1][base..base + ou.len()];
        let tz = &tgt.pts[2][base..base + ou.len()];
        let mut out = VelocitySlicesMut {
            u: ou,
            v: ov,
            w: ow,
        };
        let mut stack = [0u32; 128];
        let mut loc32 = [[0.0_f32; F32_FAR_MAX_LEAF]; 3];
        let mut acc32 = [[0.0_f32; F32_FAR_MAX_LEAF]; 3];
        for li in leaves {
            let leaf = tgt.nodes[tgt.leaves[li] as usize];
            let range = leaf.start as usize - base..leaf.end as usize - base;
            let n_t = range.len() as u64;
            for i in range.clone() {
                out.u[i] = 0.0;
                out.v[i] = 0.0;
                out.w[i] = 0.0;
            }
            let len = range.len();
            let use32 = f32_far && len <= F32_FAR_MAX_LEAF;
            let origin = [tx[range.start], ty[range.start], tz[range.start]];
            if use32 {
                for l in 0..len {
                    let i = range.start + l;
                    loc32[0][l] = (tx[i] - origin[0]) as f32;
                    loc32[1][l] = (ty[i] - origin[1]) as f32;
                    loc32[2][l] = (tz[i] - origin[2]) as f32;
                    acc32[0][l] = 0.0;
                    acc32[1][l] = 0.0;
                    acc32[2][l] = 0.0;
                }
            }
            let mut pending = 0usize;
            let mut sp = 1;
            stack[0] = 0;
            while sp > 0 {
                sp -= 1;
                let ni = stack[sp] as usize;
                let cell = &src.cells[ni];
                let node = &src.nodes[ni];
                // `b < θ d` compared squared: no square root per visited cell (it was a tenth
                // of the walk).
                let d2 = box_distance_sq(&cell.centre, &leaf.lo, &leaf.hi);
                let b2 = cell.radius * cell.radius;
                if knobs.accept(cell, d2) {
                    if use32 {
                        let rel = [
                            (cell.centre[0] - origin[0]) as f32,
                            (cell.centre[1] - origin[1]) as f32,
                            (cell.centre[2] - origin[2]) as f32,
                        ];
                        far_field_f32_simd(
                            simd,
                            &src.cells32[ni],
                            rel,
                            &loc32[0],
                            &loc32[1],
                            &loc32[2],
                            0..len,
                            &mut acc32,
                        );
                        pending += 1;
                        if pending == F32_FAR_FLUSH {
                            flush_f32(&mut acc32, &mut out, range.start, len);
                            pending = 0;
                        }
                    } else {
                        far_field_simd(simd, cell, tx, ty, tz, range.clone(), &mut out);
                    }
                    stats.far_evaluations += n_t;
                } else if node.left == NO_CHILD || sp + 2 > stack.len() {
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
                    let near32 = b2 < f32_theta2 * d2 || (f32_theta > 0.0 && cored);
                    if near32 && use32 {
                        let rel = [
                            (cell.centre[0] - origin[0]) as f32,
                            (cell.centre[1] - origin[1]) as f32,
                            (cell.centre[2] - origin[2]) as f32,
                        ];
                        let scale = if src.per_segment_core { 1.0 } else { rc2 };
                        near_field_f32_simd(
                            simd,
                            &src.segs32,
                            a..b,
                            scale,
                            rel,
                            &loc32,
                            len,
                            &mut acc32,
                        );
                        stats.near_pairs_f32 += n_t * (b - a) as u64;
                        pending += F32_FAR_FLUSH / 2;
                        if pending >= F32_FAR_FLUSH {
                            flush_f32(&mut acc32, &mut out, range.start, len);
                            pending = 0;
                        }
                    } else if near32 {
                        add_velocities_f32_range_simd(
                            simd,
                            &segs,
                            tx,
                            ty,
                            tz,
                            range.clone(),
                            core_term,
                            1.0,
                            &mut out,
                        );
                        stats.near_pairs_f32 += n_t * (b - a) as u64;
                    } else {
                        add_velocities_simd(
                            simd,
                            &segs,
                            tx,
                            ty,
                            tz,
                            range.clone(),
                            core_term,
                            1.0,
                            &mut out,
                        );
                        stats.near_pairs += n_t * (b - a) as u64;
                    }
                } else {
                    stack[sp] = node.right;
                    stack[sp + 1] = node.left;
                    sp += 2;
                }
            }
            if pending > 0 {
                flush_f32(&mut acc32, &mut out, range.start, len);
            }
            for i in range {
                out.u[i] *= INV_FOUR_PI;
                out.v[i] *= INV_FOUR_PI;
                out.w[i] *= INV_FOUR_PI;
            }
        }
        stats
    }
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

/// `a × b` lane-wise.
#[inline(always)]
fn cross_simd<S: Simd>(
    simd: S,
    a: (S::f64s, S::f64s, S::f64s),
    b: (S::f64s, S::f64s, S::f64s),
) -> (S::f64s, S::f64s, S::f64s) {
    (
        simd.sub_f64s(simd.mul_f64s(a.1, b.2), simd.mul_f64s(a.2, b.1)),
        simd.sub_f64s(simd.mul_f64s(a.2, b.0), simd.mul_f64s(a.0, b.2)),
        simd.sub_f64s(simd.mul_f64s(a.0, b.1), simd.mul_f64s(a.1, b.0)),
    )
}

/// `r · (c0, c1, c2)` lane-wise with broadcast coefficients.
#[inline(always)]
fn dot_splat<S: Simd>(simd: S, r: (S::f64s, S::f64s, S::f64s), c: [f64; 3]) -> S::f64s {
    simd.mul_add_f64s(
        r.2,
        simd.splat_f64s(c[2]),
        simd.mul_add_f64s(
            r.1,
            simd.splat_f64s(c[1]),
            simd.mul_f64s(r.0, simd.splat_f64s(c[0])),
        ),
    )
}

#[inline(always)]
fn splat3<S: Simd>(simd: S, c: [f64; 3]) -> (S::f64s, S::f64s, S::f64s) {
    (
        simd.splat_f64s(c[0]),
        simd.splat_f64s(c[1]),
        simd.splat_f64s(c[2]),
    )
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
    let (cx, cy, cz) = splat3_32(simd, centre_rel);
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

/// Adds 4π × the quadrupole-order far field of `cell` (module docs) at targets `range`:
/// `(M0 × R − A)/R³ + 3 (P × R)/R⁵ − (3/(2R⁵)) (2 a(V) + tr × R) + (15/(2R⁷)) (q × R)`.
/// About 170 flops per target.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn far_field_simd<S: Simd>(
    simd: S,
    cell: &Cell,
    tx: &[f64],
    ty: &[f64],
    tz: &[f64],
    range: core::ops::Range<usize>,
    out: &mut VelocitySlicesMut<'_>,
) {
    let lanes = S::F64_LANES;
    let (cx, cy, cz) = splat3(simd, cell.centre);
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
    let mut i = range.start;
    while i < range.end {
        let m = lanes.min(range.end - i);
        let rx = simd.sub_f64s(simd.partial_load_f64s(&tx[i..i + m]), cx);
        let ry = simd.sub_f64s(simd.partial_load_f64s(&ty[i..i + m]), cy);
        let rz = simd.sub_f64s(simd.partial_load_f64s(&tz[i..i + m]), cz);
        let r = (rx, ry, rz);
        let r2 = simd.mul_add_f64s(rz, rz, simd.mul_add_f64s(ry, ry, simd.mul_f64s(rx, rx)));
        let inv_r = fast::inv_sqrt_f64s(simd, fast, r2);
        let inv_r2 = simd.mul_f64s(inv_r, inv_r);
        let inv_r3 = simd.mul_f64s(inv_r2, inv_r);
        let inv_r5 = simd.mul_f64s(inv_r3, inv_r2);
        let inv_r7 = simd.mul_f64s(inv_r5, inv_r2);
        // Monopole and antisymmetric dipole: (M0 × R − A) / R³.
        let mc = cross_simd(simd, m0, r);
        let mut ux = simd.mul_f64s(simd.sub_f64s(mc.0, anti.0), inv_r3);
        let mut uy = simd.mul_f64s(simd.sub_f64s(mc.1, anti.1), inv_r3);
        let mut uz = simd.mul_f64s(simd.sub_f64s(mc.2, anti.2), inv_r3);
        // Dipole: + 3 (P × R) / R⁵ with P_a = R_j M1_ja.
        let p = (
            dot_splat(simd, r, m1x),
            dot_splat(simd, r, m1y),
            dot_splat(simd, r, m1z),
        );
        let pc = cross_simd(simd, p, r);
        let c5 = simd.mul_f64s(simd.splat_f64s(3.0), inv_r5);
        ux = simd.mul_add_f64s(pc.0, c5, ux);
        uy = simd.mul_add_f64s(pc.1, c5, uy);
        uz = simd.mul_add_f64s(pc.2, c5, uz);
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
            simd.mul_add_f64s(
                rz,
                vx.2,
                simd.mul_add_f64s(ry, vx.1, simd.mul_f64s(rx, vx.0)),
            ),
            simd.mul_add_f64s(
                rz,
                vy.2,
                simd.mul_add_f64s(ry, vy.1, simd.mul_f64s(rx, vy.0)),
            ),
            simd.mul_add_f64s(
                rz,
                vz.2,
                simd.mul_add_f64s(ry, vz.1, simd.mul_f64s(rx, vz.0)),
            ),
        );
        let av = (
            simd.sub_f64s(vy.2, vz.1),
            simd.sub_f64s(vz.0, vx.2),
            simd.sub_f64s(vx.1, vy.0),
        );
        let tc = cross_simd(simd, trace, r);
        let qc = cross_simd(simd, q, r);
        let two = simd.splat_f64s(2.0);
        let k5 = simd.mul_f64s(simd.splat_f64s(-1.5), inv_r5);
        let k7 = simd.mul_f64s(simd.splat_f64s(7.5), inv_r7);
        ux = simd.mul_add_f64s(simd.mul_add_f64s(two, av.0, tc.0), k5, ux);
        uy = simd.mul_add_f64s(simd.mul_add_f64s(two, av.1, tc.1), k5, uy);
        uz = simd.mul_add_f64s(simd.mul_add_f64s(two, av.2, tc.2), k5, uz);
        ux = simd.mul_add_f64s(qc.0, k7, ux);
        uy = simd.mul_add_f64s(qc.1, k7, uy);
        uz = simd.mul_add_f64s(qc.2, k7, uz);
        let ou = simd.partial_load_f64s(&out.u[i..i + m]);
        let ov = simd.partial_load_f64s(&out.v[i..i + m]);
        let ow = simd.partial_load_f64s(&out.w[i..i + m]);
        simd.partial_store_f64s(&mut out.u[i..i + m], simd.add_f64s(ou, ux));
        simd.partial_store_f64s(&mut out.v[i..i + m], simd.add_f64s(ov, uy));
        simd.partial_store_f64s(&mut out.w[i..i + m], simd.add_f64s(ow, uz));
        i += m;
    }
}

/// `a × b` lane-wise.
#[inline(always)]
fn cross_simd32<S: Simd>(
    simd: S,
    a: (S::f32s, S::f32s, S::f32s),
    b: (S::f32s, S::f32s, S::f32s),
) -> (S::f32s, S::f32s, S::f32s) {
    (
        simd.sub_f32s(simd.mul_f32s(a.1, b.2), simd.mul_f32s(a.2, b.1)),
        simd.sub_f32s(simd.mul_f32s(a.2, b.0), simd.mul_f32s(a.0, b.2)),
        simd.sub_f32s(simd.mul_f32s(a.0, b.1), simd.mul_f32s(a.1, b.0)),
    )
}

/// `r · (c0, c1, c2)` lane-wise with broadcast coefficients.
#[inline(always)]
fn dot_splat32<S: Simd>(simd: S, r: (S::f32s, S::f32s, S::f32s), c: [f32; 3]) -> S::f32s {
    simd.mul_add_f32s(
        r.2,
        simd.splat_f32s(c[2]),
        simd.mul_add_f32s(
            r.1,
            simd.splat_f32s(c[1]),
            simd.mul_f32s(r.0, simd.splat_f32s(c[0])),
        ),
    )
}

#[inline(always)]
fn splat3_32<S: Simd>(simd: S, c: [f32; 3]) -> (S::f32s, S::f32s, S::f32s) {
    (
        simd.splat_f32s(c[0]),
        simd.splat_f32s(c[1]),
        simd.splat_f32s(c[2]),
    )
}

/// f32 twin of `far_field_simd`: adds 4π × the far field of `cell` to the f32 accumulators
/// `out` at f32 target coordinates relative to the target leaf's origin, the cell centre given
/// relative to the same origin (`centre_rel`). The caller adds the f32 sums into f64 every few
/// cells (`F32_FAR_FLUSH`). Same expansion:
/// `(M0 × R − A)/R³ + 3 (P × R)/R⁵ − (3/(2R⁵)) (2 a(V) + tr × R) + (15/(2R⁷)) (q × R)`.
/// About 170 flops per target.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn far_field_f32_simd<S: Simd>(
    simd: S,
    cell: &CellF32,
    centre_rel: [f32; 3],
    tx: &[f32],
    ty: &[f32],
    tz: &[f32],
    range: core::ops::Range<usize>,
    out: &mut [[f32; F32_FAR_MAX_LEAF]; 3],
) {
    let lanes = S::F32_LANES;
    let (cx, cy, cz) = splat3_32(simd, centre_rel);
    let fast = fast::token(simd);
    let m0 = splat3_32(simd, cell.m0);
    let anti = splat3_32(simd, cell.anti);
    let trace = splat3_32(simd, cell.trace);
    let m1 = &cell.m1;
    let m1_col = |a: usize| [m1[0][a], m1[1][a], m1[2][a]];
    let (m1x, m1y, m1z) = (m1_col(0), m1_col(1), m1_col(2));
    let q_rows = |a: usize| {
        let q = &cell.m2[a];
        ([q[0], q[1], q[2]], [q[1], q[3], q[4]], [q[2], q[4], q[5]])
    };
    let (qx, qy, qz) = (q_rows(0), q_rows(1), q_rows(2));
    let mut i = range.start;
    while i < range.end {
        let m = lanes.min(range.end - i);
        let rx = simd.sub_f32s(simd.partial_load_f32s(&tx[i..i + m]), cx);
        let ry = simd.sub_f32s(simd.partial_load_f32s(&ty[i..i + m]), cy);
        let rz = simd.sub_f32s(simd.partial_load_f32s(&tz[i..i + m]), cz);
        let r = (rx, ry, rz);
        let r2 = simd.mul_add_f32s(rz, rz, simd.mul_add_f32s(ry, ry, simd.mul_f32s(rx, rx)));
        let inv_r = fast::inv_sqrt_f32s(simd, fast, r2);
        let inv_r2 = simd.mul_f32s(inv_r, inv_r);
        let inv_r3 = simd.mul_f32s(inv_r2, inv_r);
        let inv_r5 = simd.mul_f32s(inv_r3, inv_r2);
        let inv_r7 = simd.mul_f32s(inv_r5, inv_r2);
        // Monopole and antisymmetric dipole: (M0 × R − A) / R³.
        let mc = cross_simd32(simd, m0, r);
        let mut ux = simd.mul_f32s(simd.sub_f32s(mc.0, anti.0), inv_r3);
        let mut uy = simd.mul_f32s(simd.sub_f32s(mc.1, anti.1), inv_r3);
        let mut uz = simd.mul_f32s(simd.sub_f32s(mc.2, anti.2), inv_r3);
        // Dipole: + 3 (P × R) / R⁵ with P_a = R_j M1_ja.
        let p = (
            dot_splat32(simd, r, m1x),
            dot_splat32(simd, r, m1y),
            dot_splat32(simd, r, m1z),
        );
        let pc = cross_simd32(simd, p, r);
        let c5 = simd.mul_f32s(simd.splat_f32s(3.0), inv_r5);
        ux = simd.mul_add_f32s(pc.0, c5, ux);
        uy = simd.mul_add_f32s(pc.1, c5, uy);
        uz = simd.mul_add_f32s(pc.2, c5, uz);
        // Quadrupole: V_a = M2_a R, q_a = R · V_a, a(V)_i = ε_iab (V_a)_b.
        let vx = (
            dot_splat32(simd, r, qx.0),
            dot_splat32(simd, r, qx.1),
            dot_splat32(simd, r, qx.2),
        );
        let vy = (
            dot_splat32(simd, r, qy.0),
            dot_splat32(simd, r, qy.1),
            dot_splat32(simd, r, qy.2),
        );
        let vz = (
            dot_splat32(simd, r, qz.0),
            dot_splat32(simd, r, qz.1),
            dot_splat32(simd, r, qz.2),
        );
        let q = (
            simd.mul_add_f32s(
                rz,
                vx.2,
                simd.mul_add_f32s(ry, vx.1, simd.mul_f32s(rx, vx.0)),
            ),
            simd.mul_add_f32s(
                rz,
                vy.2,
                simd.mul_add_f32s(ry, vy.1, simd.mul_f32s(rx, vy.0)),
            ),
            simd.mul_add_f32s(
                rz,
                vz.2,
                simd.mul_add_f32s(ry, vz.1, simd.mul_f32s(rx, vz.0)),
            ),
        );
        let av = (
            simd.sub_f32s(vy.2, vz.1),
            simd.sub_f32s(vz.0, vx.2),
            simd.sub_f32s(vx.1, vy.0),
        );
        let tc = cross_simd32(simd, trace, r);
        let qc = cross_simd32(simd, q, r);
        let two = simd.splat_f32s(2.0);
        let k5 = simd.mul_f32s(simd.splat_f32s(-1.5), inv_r5);
        let k7 = simd.mul_f32s(simd.splat_f32s(7.5), inv_r7);
        ux = simd.mul_add_f32s(simd.mul_add_f32s(two, av.0, tc.0), k5, ux);
        uy = simd.mul_add_f32s(simd.mul_add_f32s(two, av.1, tc.1), k5, uy);
        uz = simd.mul_add_f32s(simd.mul_add_f32s(two, av.2, tc.2), k5, uz);
        ux = simd.mul_add_f32s(qc.0, k7, ux);
        uy = simd.mul_add_f32s(qc.1, k7, uy);
        uz = simd.mul_add_f32s(qc.2, k7, uz);
        let ou = simd.partial_load_f32s(&out[0][i..i + m]);
        let ov = simd.partial_load_f32s(&out[1][i..i + m]);
        let ow = simd.partial_load_f32s(&out[2][i..i + m]);
        simd.partial_store_f32s(&mut out[0][i..i + m], simd.add_f32s(ou, ux));
        simd.partial_store_f32s(&mut out[1][i..i + m], simd.add_f32s(ov, uy));
        simd.partial_store_f32s(&mut out[2][i..i + m], simd.add_f32s(ow, uz));
        i += m;
    }
}

/// A synthetic rolled-up wake behind a rectangular wing, for tests and benchmarks of the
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aero::simd::add_velocities_scalar;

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
            let mut fout = VelocitySlicesMut {
                u: &mut fu,
                v: &mut fv,
                w: &mut fw,
            };
            far_field_simd(
                pulp::Scalar::new(),
                &cell,
                &[p[0]],
                &[p[1]],
                &[p[2]],
                0..1,
                &mut fout,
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

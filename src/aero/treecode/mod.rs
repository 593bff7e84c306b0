//! Barnes–Hut treecode for the velocity induced by many straight vortex segments.
//!
//! # Method
//! - **Sources are unique segments.** Each segment is a line vortex of circulation `Γ` from `x1`
//!   to `x2`; its vorticity is `ω dV = Γ dl`. Segments (not rings or particles) are kept so that
//!   the near field is the exact segment law of [`crate::aero::simd`] and each shared lattice edge
//!   is evaluated once, carrying the difference of its two rings' circulations
//!   ([`pack_ring_lattice`]). This is also the more accurate packing. Keeping rings whole
//!   ([`pack_rings`] + [`Treecode::build_grouped`], zero monopole per cell) puts each shared
//!   edge in twice with the full ring circulation, and the two copies cancel only in an exact
//!   sum, not across two cells' truncated expansions (`tests/treecode_accuracy.rs`,
//!   `unique_segments_beat_ring_packing`, compares the two).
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
//!   `tr_a = M2_jja`, `q_a = R·M2_a·R` (see `expansion::far_field`). The truncation error is of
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
//!   acceleration as the scale). The bound is conservative, so τ is a tuning constant; the
//!   default [`DEFAULT_TOLERANCE`] is kept small because errors that stay small in one
//!   evaluation add up over the steps of a stepping plant where every cell is weak, as in a
//!   sheet just released flat (`error_controlled_acceptance_cuts_work_within_tolerance` in
//!   `tests/treecode_accuracy.rs` prints the work saved and the error).
//!
//! # Precision
//! f32 arithmetic is used where the results stay within tolerance, always with f64
//! accumulation. By default ([`DEFAULT_F32_FAR_FIELD`], [`DEFAULT_F32_THETA`],
//! [`F32_CORE_RATIO_MAX`]):
//! - far-field expansions run in f32 on coordinates relative to the target leaf's first target
//!   (the subtraction done in f64), their partial sums over 16 cells added into the f64 result;
//!   it is the same expansion as in f64, written once over the lane type;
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
//! every two leaves. The change against f64 throughout stays far below the truncation error at
//! the default θ (`mixed_precision_keeps_accuracy` in `tests/treecode_accuracy.rs` prints it).
//!
//! Target leaves are split at multiples of 16 next to the median (`kd::split_at`) so that they
//! fill whole vector lane groups.
//!
//! # Accuracy and defaults
//! Error = largest |treecode − direct| over all targets / largest |direct|. It falls about as
//! θ³ (the octupole remainder). The default θ ([`DEFAULT_THETA`]) keeps the error on the rolled-up
//! wake sheet ([`SyntheticWake`]) and on a random segment cloud below 0.1 % of the largest
//! velocity with a margin; the accuracy tests (`tests/treecode_accuracy.rs`, run with
//! `cargo test --release --test treecode_accuracy -- --nocapture`) assert this and print the
//! errors against θ, of the plain walk and with the error-controlled acceptance at its default
//! (every accuracy test evaluates twice, the first evaluation's largest speed being the
//! second's velocity scale, as in a stepping plant).
//!
//! # Segments that do not belong in the tree
//! A cell's radius is set by its longest segment, so one very long segment (the legs of a
//! semi-infinite horseshoe closing the wake, a far-field cut-off segment) makes its leaf and all
//! its ancestors fail every acceptance test and the treecode degrades towards the direct sum.
//! Keep such segments out of [`Treecode::build`] and add their velocity with
//! [`crate::aero::simd::add_velocities`] (there are only `cols + 1` of them).
//!
//! # Determinism and threads
//! The module starts no threads: the caller brings its own through [`Fork`] (the two halves of
//! a build or a target partition) and [`Share`] (the evaluation). A target's velocity depends
//! only on its target leaf's walk of the source tree, which is fixed by the two trees; threads
//! receive contiguous runs of target leaves and never share a sum, so the result is
//! bit-identical whatever the thread count and whichever thread ran which run
//! ([`Treecode::evaluate_shared`], where the threads claim [`SHARED_CHUNKS`] runs one at a
//! time, so that a thread the machine slows does fewer).
//!
//! # Memory
//! [`Treecode::with_capacities`] sizes every buffer for `max_segments` and `max_targets`; after
//! that [`Treecode::build`] and [`Treecode::velocities`] allocate nothing (tested with a counting
//! allocator in `tests/treecode_alloc.rs`). Exceeding a capacity is an error
//! ([`TreecodeError::CapacityExceeded`]), never a silent reallocation on the step path; grow with
//! [`Treecode::reserve`] outside the step. The allocation-free multi-threaded path is
//! [`Treecode::prepare_targets`], [`Treecode::evaluate_shared`] on the caller's own persistent
//! worker threads, then [`Treecode::finish`] (`tests/treecode_threads.rs` and
//! `tests/treecode_alloc.rs` run this sequence).
//!
//! # Files
//! `packing` (segment buffers and lattice packings), `kd` (the k-d tree), `moments` (the
//! cells' moments), `build` (the source tree's build), `targets` (the target tree),
//! `expansion` (the far-field expansion), `evaluate` (the walk), `shared` (the evaluation
//! shared between threads), `synthetic` (the test wake).

// Kernels index several coupled arrays with one counter; iterator chains would obscure them.
#![allow(clippy::needless_range_loop)]

mod build;
mod evaluate;
mod expansion;
mod kd;
mod moments;
mod packing;
mod segments;
mod shared;
mod synthetic;
mod targets;

use crate::aero::simd::VelocitySlicesMut;
/// The treecode's numerical defaults, documented with the `[aero]` keys that set them.
pub use crate::config::aero::{
    DEFAULT_TREECODE_LEAF_SIZE as DEFAULT_LEAF_SIZE, DEFAULT_TREECODE_THETA as DEFAULT_THETA,
    DEFAULT_TREECODE_THETA_MAX as DEFAULT_THETA_MAX,
    DEFAULT_TREECODE_TOLERANCE as DEFAULT_TOLERANCE,
};
use build::SourceTree;
use evaluate::ErrorControl;
pub use packing::{
    append_ring_lattice, lattice_segment_count, pack_ring_lattice, pack_rings, SegmentBuffer,
};
use pulp::Arch;
pub use shared::{Share, SHARED_CHUNKS};
pub use synthetic::SyntheticWake;
use targets::TargetTree;

/// Default opening parameter of the mixed-precision near field: a source leaf that fails the
/// θ test but has `b < θ_f32 d` is summed directly in f32 with f64 accumulation
/// ([`crate::aero::simd::add_velocities_f32`]). At `θ_f32 = 0.5` every target is at least `b`
/// from every point of the leaf's segments, so the f32 cancellation of a near-collinear target
/// cannot occur and the relative error stays near f32 rounding. 0 turns it off. Larger values
/// send closer leaves to f32, where without a core the cancellation next to a segment is no
/// longer bounded, so the default stays at the provable 0.5; well-cored leaves go to f32
/// whatever `θ_f32` by the core rule of [`F32_CORE_RATIO_MAX`], as long as `θ_f32` is positive.
pub const DEFAULT_F32_THETA: f64 = 0.5;

/// Largest `(l / rc)²` (segment length over its offset-core radius, squared) of every segment of
/// a source leaf for the leaf to be summed in f32 at any distance, adjacent and overlapping leaves
/// included (with the f32 near field on, `θ_f32 > 0`).
///
/// Why the core makes this safe: f32 loses accuracy close to a segment, where the denominator
/// `|r1||r2| (|r1||r2| + r1·r2) + (rc l)²` of the kernel ([`crate::aero::simd`]) is a difference of
/// terms of size `|r1|²|r2|²`: its absolute rounding error is about `ε |r1|²|r2|²` with
/// `ε = 2⁻²⁴`. The core term keeps the denominator at least `(rc l)²`, and at the worst place
/// (the middle of the segment, `|r1| = |r2| = l/2`) the relative error is about
/// `ε (l/rc)² / 16`: about 4e-6 at this limit (`l = 32 rc`), far below the treecode's own
/// truncation error. Without a core (`rc = 0`, the singular law) the error is unbounded next to
/// the segment, so such leaves keep the `θ_f32` rule. A wake whose segments are at most 32
/// core radii long thus has its adjacent leaves summed in f32 too.
pub const F32_CORE_RATIO_MAX: f64 = 1024.0;

/// Default precision of the far-field expansions: f32 arithmetic on coordinates relative to the
/// target leaf, partial sums over 16 cells added into the f64 result
/// (`tests/treecode_accuracy.rs` checks it changes the velocities by < 1e-5 of the largest).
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

/// Runs two closures and returns when both have run: the first may go to another thread
/// ([`Treecode::build_with_core_params_forked`]).
pub type Fork<'f> = dyn FnMut(&mut (dyn FnMut() + Send), &mut dyn FnMut()) + 'f;

/// The one-thread [`Fork`]: the second closure, then the first.
fn sequential(other: &mut (dyn FnMut() + Send), mine: &mut dyn FnMut()) {
    mine();
    other();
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
            src: SourceTree::default(),
            tgt: TargetTree::default(),
            out_sorted: [Vec::new(), Vec::new(), Vec::new()],
        };
        tc.reserve(max_segments, max_targets);
        tc
    }

    /// Grows the capacities to at least the given counts (allocates: call outside the step path).
    pub fn reserve(&mut self, max_segments: usize, max_targets: usize) {
        let leaf = self.leaf_size;
        if max_segments > self.max_segments {
            self.src.reserve(max_segments, leaf);
            self.max_segments = max_segments;
        }
        if max_targets > self.max_targets {
            let n = max_targets;
            self.tgt.reserve(n, leaf);
            for k in &mut self.out_sorted {
                k.reserve(n.saturating_sub(k.len()));
            }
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
    /// Writes the internal sorted output into `out` in the caller's target order and records
    /// the largest speed ([`Treecode::last_max_speed`]).
    pub fn finish(&mut self, out: &mut VelocitySlicesMut<'_>) {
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

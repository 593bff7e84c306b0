//! Reuse across steps of a prescribed (frozen) wake's influence on the collocation points.
//!
//! A frozen wake moves with the air: each step every point is carried by the same convection
//! velocity, the rows shift one place aft and a new row 0 is attached to the trailing edge. For
//! a rigid lattice in a steady stream the ring that sits in place `r` after the shift lies
//! exactly where ring `r` lay a step earlier, so the velocity that wake ring `(r, j)` induces
//! per unit circulation at collocation point `k`, `U(k; r, j)`, does not change, and the wake's
//! velocity at the collocation points is one fixed matrix applied to the (shifted) ring
//! circulations:
//!
//! `v_wake(x_k) = Σ_{r,j} U(k; r, j) Γ_w(r, j)` (+ the horseshoe legs, which act directly).
//!
//! This is the ring form of the segment sum of Eq. (10): every ring's four segments are taken
//! with the ring's own circulation, so a segment between two rings enters twice with opposite
//! signs where the direct sum takes it once with the net circulation; the two differ by the
//! rounding of a few additions (`tests/uvlm_wake_reuse.rs` checks agreement with the direct sum
//! to 1e-12 of the largest velocity).
//!
//! # What is cached and when it is renewed
//! `U` is held per block: one ring row of one surface against every collocation point, with the
//! wake points it was computed from. A block is recomputed when its ring row is not where it was
//! (compared bit for bit), or when any collocation point moved. That is exact wherever the cache
//! is used. With `aero.wake_reuse_tolerance = ε > 0` a block is also kept while its estimated
//! relative error stays below `ε`: the block's corners moved by `δ_w`, the collocation points by
//! `δ_c` (both since the block was computed, largest over points; each block keeps the
//! collocation points it was computed with), and the block lies at least
//! `d` from every collocation point (distance between bounding boxes when computed); a ring's
//! unit velocity changes relatively by about `3 (δ_w + δ_c) / d` (the `1/d³` decay of its
//! far field), so the block is kept while `3 (δ_w + δ_c) ≤ ε d`. Near rows (small `d`) are then
//! renewed every step on a deforming wing and far rows seldom; the error this leaves against the
//! direct sum is measured (`docs/verification.md`, Frozen-wake influence reuse). A step that has
//! to renew more than half of the blocks (a manoeuvring body, whose frozen wake turns with it, or
//! a lattice deforming beyond the tolerance) costs about a direct sum, so the next
//! [`BYPASS_STEPS`] steps take the direct sum and the cache is then tried afresh.
//!
//! # Far rows a block of steps ahead
//! Reading `U` (three components, `3k × R n` values) costs more than the arithmetic once it no
//! longer fits the cache. The far rows are therefore applied to several steps at once: with the
//! circulations shifting one row a step, the far rows (`r ≥ 2B`) at the steps `t + B … t + 2B − 1`
//! carry circulations that rows `B … R − 1` hold at step `t`. At the start of each block of `B`
//! steps those rows are copied, and in each of the next `B` steps one `B`-th of the far rows of
//! `U` is multiplied with all `B` shifted copies at once (a matrix–matrix product, `U` read once
//! per `B` steps), giving the far part of the next block's `B` steps. When a step uses a far part
//! it first checks that the wake's far circulations are the ones it was computed with (bit for
//! bit) and that no far block was renewed since; otherwise (a reset, a deforming wake, a far wake
//! of merged rows, the start while the wake fills) that step applies the far rows directly.

use super::biot_savart::{self, Core, Segments};
use super::lattice::{norm, sub, P3};
use super::Uvlm;
use faer::reborrow::ReborrowMut;
use faer::{MatMut, MatRef};
use nalgebra::Vector3;

/// Steps left to the direct sum after a step that had to renew more than half of the blocks.
const BYPASS_STEPS: u32 = 16;
/// Fewest blocks for which that rule applies (a wake still filling renews one row a step).
const BYPASS_MIN_BLOCKS: usize = 8;

/// Most ring rows whose blocks are recomputed from one segment set.
const RUN_ROWS: usize = 8;

/// Steps per block of the far rows' matrix–matrix product (the configuration's, whose memory
/// estimate counts the blocks).
pub use crate::config::aero::WAKE_REUSE_FAR_BLOCK_STEPS as FAR_BLOCK_STEPS;

/// Cached unit influences of the wake rings on the collocation points ([module docs](self)).
#[derive(Debug, Clone)]
pub(crate) struct WakeInfluence {
    /// Collocation points (all surfaces).
    k: usize,
    /// Columns of one ring row: the spanwise panels of every surface.
    width: usize,
    /// Ring rows per surface the cache can hold.
    max_rows: usize,
    /// First column of each surface within a ring row.
    col_offset: Vec<usize>,
    /// `3k × (max_rows · width)`, row-major, row `c · k + kp`, column `r · width + col`.
    u: Vec<f64>,
    /// Per surface, per ring row: the `2 (n + 1)` corners the block was computed from.
    corners: Vec<Vec<Vector3<f64>>>,
    /// Per surface, per ring row: whether the block holds a computed influence.
    valid: Vec<Vec<bool>>,
    /// Per surface, per ring row: distance from the block to the collocation points when it
    /// was computed, m.
    distance: Vec<Vec<f64>>,
    /// Per surface: the collocation points each block was computed with, `max_rows × k`
    /// (kept only with a tolerance).
    colloc_snap: Vec<Vec<P3>>,
    /// Per surface, per ring row: whether the collocation points moved since the block was
    /// computed.
    colloc_moved: Vec<Vec<bool>>,
    /// Per surface, per ring row: renewals of the block, to tell whether a far part is stale.
    version: Vec<Vec<u64>>,
    /// The collocation points of the last evaluation.
    colloc_ref: Vec<P3>,
    /// Relative tolerance ε (0: exact reuse only).
    tolerance: f64,
    /// Ring circulations in the cache's column order, `max_rows · width`.
    g: Vec<f64>,
    /// `3k` velocities of the product.
    out: Vec<f64>,
    /// Ring rows of one surface to recompute this step.
    renew: Vec<bool>,
    /// Steps the cache still leaves to the direct sum ([`BYPASS_STEPS`]).
    bypass: u32,
    /// The unit segments of a run of ring rows and their velocities at one point.
    segs: Segments,
    vx: Vec<f64>,
    vy: Vec<f64>,
    vz: Vec<f64>,
    /// Closing segments the ring form adds under a horseshoe ending (cancelled directly).
    tail: Segments,
    /// Far part ([module docs](self), "Far rows a block of steps ahead").
    far: FarBlocks,
    /// Blocks recomputed since construction (diagnostics).
    pub(crate) renewed_blocks: u64,
    /// Steps whose far rows were applied from a far part computed ahead (diagnostics).
    pub(crate) far_hits: u64,
}

/// The far part computed a block of steps ahead ([module docs](self)). `B` is
/// [`FAR_BLOCK_STEPS`]; the far rows are `2B .. max_rows`.
#[derive(Debug, Clone)]
struct FarBlocks {
    /// Evaluations so far; its phase modulo `B` says which slice of the product a step does.
    step: u64,
    /// The circulations the product of the current block reads: column `b` (the next block's
    /// step `b`) holds rows `B − b .. max_rows − B − b` of the block's first step, column-major
    /// `((max_rows − 2B) · width) × B`.
    shifted: Vec<f64>,
    /// Whether `shifted` was taken from a full wake (every surface holding `max_rows` rows).
    shifted_ok: bool,
    /// Far-block version sum when `shifted` was taken.
    shifted_versions: u64,
    /// `3k × B` column-major: the far velocities of the next block's steps, being filled.
    filling: Vec<f64>,
    /// The same for the current block's steps, complete.
    ready: Vec<f64>,
    ready_ok: bool,
    ready_versions: u64,
    /// The circulations `ready` was computed with, as `shifted`.
    ready_shifted: Vec<f64>,
}

impl WakeInfluence {
    /// A cache for surfaces of `(m, n)` rings each keeping up to `max_rows` ring rows; nothing
    /// is computed yet. `tolerance` is `aero.wake_reuse_tolerance`.
    pub(crate) fn new(shapes: &[(usize, usize)], max_rows: usize, tolerance: f64) -> Self {
        let k: usize = shapes.iter().map(|(m, n)| m * n).sum();
        let width: usize = shapes.iter().map(|s| s.1).sum();
        let mut col_offset = Vec::with_capacity(shapes.len());
        let mut o = 0;
        for &(_, n) in shapes {
            col_offset.push(o);
            o += n;
        }
        let n_max = shapes.iter().map(|s| s.1).max().unwrap_or(0);
        let run_segments = (RUN_ROWS + 1) * n_max + RUN_ROWS * (n_max + 1);
        let lanes =
            run_segments.div_ceil(biot_savart::LANES) * biot_savart::LANES + biot_savart::LANES;
        let cols = max_rows * width;
        let b = FAR_BLOCK_STEPS;
        let far_cols = max_rows.saturating_sub(2 * b) * width;
        Self {
            k,
            width,
            max_rows,
            col_offset,
            u: vec![0.0; 3 * k * cols],
            corners: shapes
                .iter()
                .map(|&(_, n)| vec![Vector3::zeros(); max_rows * 2 * (n + 1)])
                .collect(),
            valid: shapes.iter().map(|_| vec![false; max_rows]).collect(),
            distance: shapes.iter().map(|_| vec![0.0; max_rows]).collect(),
            colloc_snap: shapes
                .iter()
                .map(|_| vec![[0.0; 3]; if tolerance > 0.0 { max_rows * k } else { 0 }])
                .collect(),
            colloc_moved: shapes.iter().map(|_| vec![false; max_rows]).collect(),
            version: shapes.iter().map(|_| vec![0; max_rows]).collect(),
            colloc_ref: vec![[f64::NAN; 3]; k],
            tolerance,
            g: vec![0.0; cols],
            out: vec![0.0; 3 * k],
            segs: Segments::with_capacity(run_segments),
            renew: vec![false; max_rows],
            bypass: 0,
            vx: vec![0.0; lanes],
            vy: vec![0.0; lanes],
            vz: vec![0.0; lanes],
            tail: Segments::with_capacity(width),
            far: FarBlocks {
                step: 0,
                shifted: vec![0.0; far_cols * b],
                shifted_ok: false,
                shifted_versions: 0,
                filling: vec![0.0; 3 * k * b],
                ready: vec![0.0; 3 * k * b],
                ready_ok: false,
                ready_versions: 0,
                ready_shifted: vec![0.0; far_cols * b],
            },
            renewed_blocks: 0,
            far_hits: 0,
        }
    }

    /// Forgets every block and far part (a run started over, or a new geometry).
    pub(crate) fn forget(&mut self) {
        for v in &mut self.valid {
            v.fill(false);
        }
        self.far.shifted_ok = false;
        self.far.ready_ok = false;
        self.bypass = 0;
        self.colloc_ref.fill([f64::NAN; 3]);
    }
}

/// Counters of [`WakeInfluence`] ([`Uvlm::wake_reuse_stats`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WakeReuseStats {
    /// Evaluations at the collocation points through the cache.
    pub evaluations: u64,
    /// Blocks (one ring row of one surface against every collocation point) computed.
    pub renewed_blocks: u64,
    /// Evaluations whose far rows came from the part computed a block of steps ahead.
    pub far_ahead: u64,
}

impl WakeInfluence {
    /// The counters since construction.
    pub(crate) fn stats(&self) -> WakeReuseStats {
        WakeReuseStats {
            evaluations: self.far.step,
            renewed_blocks: self.renewed_blocks,
            far_ahead: self.far_hits,
        }
    }

    /// Sum of the versions of the far blocks (rows `2B ..`): unchanged means no far block was
    /// renewed.
    fn far_versions(&self) -> u64 {
        let b2 = 2 * FAR_BLOCK_STEPS;
        self.version
            .iter()
            .map(|v| v.iter().skip(b2).sum::<u64>())
            .sum()
    }

    /// `out = U g` over the first `cols` columns, the far rows taken from the part computed a
    /// block ahead where it is valid for this step; then this step's slice of the next block's
    /// far part. `full`: every surface holds `max_rows` rows.
    fn apply(&mut self, cols: usize, full: bool) {
        let k = self.k;
        let bsteps = FAR_BLOCK_STEPS;
        let stride = self.max_rows * self.width;
        let near_cols = 2 * bsteps * self.width;
        let far_cols = stride.saturating_sub(near_cols);
        let phase = (self.far.step % bsteps as u64) as usize;
        self.far.step += 1;
        if far_cols == 0 {
            product(&self.u, stride, 3 * k, 0, cols, &self.g, &mut self.out);
            return;
        }
        let versions = self.far_versions();
        if phase == 0 {
            // The next block's far part is complete: it becomes this block's.
            std::mem::swap(&mut self.far.ready, &mut self.far.filling);
            std::mem::swap(&mut self.far.ready_shifted, &mut self.far.shifted);
            self.far.ready_ok = self.far.shifted_ok;
            self.far.ready_versions = self.far.shifted_versions;
            // The circulations the far rows will carry at each step of the next block.
            self.far.shifted_ok = full;
            self.far.shifted_versions = versions;
            if full {
                for b in 0..bsteps {
                    let from = (bsteps - b) * self.width;
                    self.far.shifted[b * far_cols..(b + 1) * far_cols]
                        .copy_from_slice(&self.g[from..from + far_cols]);
                }
            }
        }
        // This step's far rows: from the part computed ahead if it was computed with these
        // circulations and blocks, else directly.
        let ahead = self.far.ready_ok
            && full
            && self.far.ready_versions == versions
            && self.g[near_cols..near_cols + far_cols]
                == self.far.ready_shifted[phase * far_cols..(phase + 1) * far_cols];
        if ahead {
            product(&self.u, stride, 3 * k, 0, near_cols, &self.g, &mut self.out);
            for (o, f) in self
                .out
                .iter_mut()
                .zip(&self.far.ready[phase * 3 * k..(phase + 1) * 3 * k])
            {
                *o += f;
            }
            self.far_hits += 1;
        } else {
            product(&self.u, stride, 3 * k, 0, cols, &self.g, &mut self.out);
        }
        // One B-th of the rows of the next block's far part.
        if self.far.shifted_ok && self.far.shifted_versions == versions {
            let rows = 3 * k;
            let (r0, r1) = (rows * phase / bsteps, rows * (phase + 1) / bsteps);
            if r1 > r0 {
                let a = MatRef::from_row_major_slice_with_stride(
                    &self.u[r0 * stride + near_cols..],
                    r1 - r0,
                    far_cols,
                    stride,
                );
                let t = MatRef::from_column_major_slice(&self.far.shifted, far_cols, bsteps);
                let mut f =
                    MatMut::from_column_major_slice_mut(&mut self.far.filling, rows, bsteps);
                let o = f.rb_mut().submatrix_mut(r0, 0, r1 - r0, bsteps);
                faer::linalg::matmul::matmul(o, faer::Accum::Replace, a, t, 1.0, faer::Par::Seq);
            }
        } else {
            self.far.shifted_ok = false;
        }
    }
}

/// `out[..rows] = U[..rows, first..first + cols] g[first..first + cols]`, `U` row-major with row
/// stride `stride`.
fn product(
    u: &[f64],
    stride: usize,
    rows: usize,
    first: usize,
    cols: usize,
    g: &[f64],
    out: &mut [f64],
) {
    let a = MatRef::from_row_major_slice_with_stride(&u[first..], rows, cols, stride);
    let g = MatRef::from_column_major_slice(&g[first..first + cols], cols, 1);
    let o = MatMut::from_column_major_slice_mut(&mut out[..rows], rows, 1);
    faer::linalg::matmul::matmul(o, faer::Accum::Replace, a, g, 1.0, faer::Par::Seq);
}

/// Largest distance between corresponding points, m.
fn max_displacement(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0f64, |acc, (p, q)| acc.max((p - q).norm()))
}

/// Whether every point of `a` lies within `limit` of the corresponding point of `b` (stops at
/// the first that does not).
fn within(a: &[P3], b: &[P3], limit: f64) -> bool {
    let l2 = limit * limit;
    limit >= 0.0
        && a.iter().zip(b).all(|(p, q)| {
            let d = sub(*p, *q);
            d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= l2
        })
}

/// Distance between the axis-aligned boxes of two point sets, m (0 when they overlap).
fn box_distance(lo_a: P3, hi_a: P3, lo_b: P3, hi_b: P3) -> f64 {
    let mut d2 = 0.0;
    for c in 0..3 {
        let gap = (lo_b[c] - hi_a[c]).max(lo_a[c] - hi_b[c]).max(0.0);
        d2 += gap * gap;
    }
    d2.sqrt()
}

/// Axis-aligned bounding box of `points`: (lowest, highest) corner.
fn bounds(points: impl Iterator<Item = P3>) -> (P3, P3) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for c in 0..3 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    (lo, hi)
}

impl Uvlm {
    /// Whether the wake's velocity at the collocation points comes from the cached influences
    /// ([`WakeInfluence`]): configured (`aero.wake_reuse`), a frozen wake, no far-field cut-off
    /// (the cache takes every segment) and not the treecode (a configured treecode keeps the
    /// wake-on-wing evaluation).
    pub(crate) fn uses_wake_reuse(&self) -> bool {
        self.influence.is_some()
            && self.convection == crate::config::aero::WakeConvection::Frozen
            && self.cutoff_m.is_none()
            && !self.uses_treecode()
    }

    /// Renews the blocks whose ring row moved (or, with a tolerance, moved too far) since they
    /// were computed. Returns `false`, having renewed nothing, when the collocation points moved
    /// and no tolerance allows reuse (every block is then marked stale). Allocation-free.
    fn renew_blocks(&mut self, on_step: bool) -> bool {
        let Some(inf) = self.influence.as_mut() else {
            return false;
        };
        if on_step && inf.bypass > 0 {
            // Recently most blocks had to be renewed: the direct sum is cheaper for a while.
            inf.bypass -= 1;
            for v in &mut inf.valid {
                v.fill(false);
            }
            return false;
        }
        let (mut blocks, mut renewed) = (0usize, 0usize);
        let k = inf.k;
        let width = inf.width;
        let stride = inf.max_rows * width;
        let tol = inf.tolerance;
        // Collocation points: exact reuse needs them unchanged. With a tolerance, each block
        // compares them with the ones it was computed with.
        let mut colloc_changed = false;
        let mut colloc_finite = true;
        {
            let mut kg = 0;
            for s in &self.surfaces {
                for c in &s.rings.colloc {
                    if *c != inf.colloc_ref[kg] {
                        colloc_changed = true;
                        colloc_finite &= inf.colloc_ref[kg].iter().all(|x| x.is_finite());
                        inf.colloc_ref[kg] = *c;
                    }
                    kg += 1;
                }
            }
        }
        if colloc_changed {
            let exact = tol == 0.0 || !colloc_finite;
            for (valid, moved) in inf.valid.iter_mut().zip(&mut inf.colloc_moved) {
                if exact {
                    valid.fill(false);
                } else {
                    moved.fill(true);
                }
            }
            if exact {
                // Every block is stale. Rebuilding them costs more than one direct sum (unit
                // velocities stored per segment and gathered per ring), so a lattice that moves
                // every step (a flexible wing without a tolerance) is left to the direct sum,
                // and the blocks are rebuilt once the collocation points hold still.
                return false;
            }
        }
        let (clo, chi) = bounds(
            self.surfaces
                .iter()
                .flat_map(|s| s.rings.colloc.iter().copied()),
        );
        for (si, s) in self.surfaces.iter().enumerate() {
            let (n, rows) = (s.n, s.wake.rows.min(inf.max_rows));
            let w = n + 1;
            blocks += rows;
            for r in 0..rows {
                let now = &s.wake.points[r * w..(r + 2) * w];
                let cached = &inf.corners[si][r * 2 * w..(r + 1) * 2 * w];
                let exact_here = now == cached && !inf.colloc_moved[si][r];
                let keep = inf.valid[si][r]
                    && (exact_here
                        || tol > 0.0 && {
                            // Largest displacement the block may see: `ε d / 3` in all.
                            let budget = tol * inf.distance[si][r] / 3.0;
                            let wake_moved = max_displacement(now, cached);
                            wake_moved <= budget
                                && (!inf.colloc_moved[si][r]
                                    || within(
                                        &inf.colloc_ref,
                                        &inf.colloc_snap[si][r * k..(r + 1) * k],
                                        budget - wake_moved,
                                    ))
                        });
                inf.renew[r] = !keep;
                if keep {
                    continue;
                }
                inf.corners[si][r * 2 * w..(r + 1) * 2 * w].copy_from_slice(now);
                let (lo, hi) = bounds(now.iter().map(|p| [p.x, p.y, p.z]));
                inf.distance[si][r] = box_distance(lo, hi, clo, chi);
                inf.colloc_moved[si][r] = false;
                if tol > 0.0 {
                    inf.colloc_snap[si][r * k..(r + 1) * k].copy_from_slice(&inf.colloc_ref);
                }
                inf.valid[si][r] = true;
                inf.version[si][r] += 1;
                inf.renewed_blocks += 1;
                renewed += 1;
            }
            // Recompute the renewed blocks in runs of consecutive ring rows, each run's
            // segments evaluated once (a spanwise segment between two renewed rows serves both).
            let mut r = 0;
            while r < rows {
                if !inf.renew[r] {
                    r += 1;
                    continue;
                }
                let mut r1 = r + 1;
                while r1 < rows && r1 - r < RUN_ROWS && inf.renew[r1] {
                    r1 += 1;
                }
                let len = r1 - r;
                fill_run_segments(
                    &mut inf.segs,
                    self.core,
                    &s.wake.points[r * w..(r1 + 1) * w],
                    n,
                    r,
                    self.surface_core_m,
                    self.wake_core_m,
                );
                let chord0 = (len + 1) * n;
                let mut kg = 0;
                for t in &self.surfaces {
                    for c in &t.rings.colloc {
                        biot_savart::unit_velocities(
                            self.model,
                            &inf.segs,
                            *c,
                            &mut inf.vx,
                            &mut inf.vy,
                            &mut inf.vz,
                        );
                        for (comp, v) in [&inf.vx, &inf.vy, &inf.vz].into_iter().enumerate() {
                            let out = &mut inf.u[(comp * k + kg) * stride..];
                            for q in 0..len {
                                let col0 = (r + q) * width + inf.col_offset[si];
                                let front = &v[q * n..(q + 1) * n];
                                let back = &v[(q + 1) * n..(q + 2) * n];
                                let side = &v[chord0 + q * w..chord0 + (q + 1) * w];
                                // Ring j: front j − back j + side j+1 − side j.
                                for (j, o) in out[col0..col0 + n].iter_mut().enumerate() {
                                    *o = front[j] - back[j] + (side[j + 1] - side[j]);
                                }
                            }
                        }
                        kg += 1;
                    }
                }
                r = r1;
            }
        }
        if on_step && blocks >= BYPASS_MIN_BLOCKS && 2 * renewed > blocks {
            // Renewing most blocks costs about a direct sum (a manoeuvring body, a deforming
            // lattice beyond the tolerance): leave the next steps to the direct sum.
            inf.bypass = BYPASS_STEPS;
        }
        true
    }

    /// Computes every block of the current wake, off the step path (after a steady solution),
    /// so that the first step does not pay for them.
    pub(crate) fn prepare_wake_reuse(&mut self) {
        if !self.uses_wake_reuse() {
            return;
        }
        if let Some(inf) = self.influence.as_mut() {
            let mut kg = 0;
            for s in &self.surfaces {
                inf.colloc_ref[kg..kg + s.rings.colloc.len()].copy_from_slice(&s.rings.colloc);
                kg += s.rings.colloc.len();
            }
            for v in &mut inf.valid {
                v.fill(false);
            }
        }
        self.renew_blocks(false);
    }

    /// Adds the wakes' velocity (without the horseshoe legs) at every collocation point to
    /// `self.point_velocity[..k]` from the cached influences, renewing the blocks whose ring row
    /// moved (or, with a tolerance, moved too far). Returns `false`, having added nothing, when
    /// the collocation points moved and no tolerance allows reuse: the caller then takes the
    /// direct sum. Allocation-free.
    pub(crate) fn add_wake_velocities_reused(&mut self) -> bool {
        if !self.renew_blocks(true) {
            return false;
        }
        let Some(inf) = self.influence.as_mut() else {
            return false;
        };
        let k = inf.k;
        let width = inf.width;
        let rows_max = self
            .surfaces
            .iter()
            .map(|s| s.wake.rows.min(inf.max_rows))
            .max()
            .unwrap_or(0);
        if rows_max == 0 {
            return true;
        }
        // Circulations in column order; rows a surface does not hold are zero.
        let cols = rows_max * width;
        for (si, s) in self.surfaces.iter().enumerate() {
            let (n, rows) = (s.n, s.wake.rows.min(inf.max_rows));
            let o = inf.col_offset[si];
            for r in 0..rows_max {
                let dst = &mut inf.g[r * width + o..r * width + o + n];
                if r < rows {
                    dst.copy_from_slice(&s.wake.gamma[r * n..(r + 1) * n]);
                } else {
                    dst.fill(0.0);
                }
            }
        }
        let full = self.surfaces.iter().all(|s| s.wake.rows == inf.max_rows);
        inf.apply(cols, full);
        for (kp, v) in self.point_velocity[..k].iter_mut().enumerate() {
            v[0] += inf.out[kp];
            v[1] += inf.out[k + kp];
            v[2] += inf.out[2 * k + kp];
        }
        // Under a horseshoe ending the direct sum has no closing segment behind the last row,
        // the ring form does (with −Γ of that row): add it back with +Γ.
        if self.horseshoe {
            let tail = &mut inf.tail;
            tail.clear();
            for s in &self.surfaces {
                let (n, rows) = (s.n, s.wake.rows);
                if rows == 0 || rows > inf.max_rows {
                    continue;
                }
                let w = n + 1;
                for j in 0..n {
                    let a = s.wake.points[rows * w + j];
                    let b = s.wake.points[rows * w + j + 1];
                    let (a, b) = ([a.x, a.y, a.z], [b.x, b.y, b.z]);
                    let len = norm(sub(b, a));
                    tail.push(
                        a,
                        b,
                        s.wake.gamma[(rows - 1) * n + j],
                        self.core.parameter(self.wake_core_m, len),
                    );
                }
            }
            tail.seal();
            let np = k;
            biot_savart::add_velocities(
                self.model,
                tail,
                &self.points[..np],
                None,
                &mut self.point_velocity[..np],
            );
        }
        true
    }
}

/// The unit segments of the ring rows `r .. r + L` of a wake whose point rows `r ..= r + L` are
/// `pts` (`(L + 1)(n + 1)` points): the spanwise segments of point row `r + q` at `q n + j`
/// (`q = 0..=L`), then the chordwise sides of ring row `r + q` at `(L + 1) n + q (n + 1) + c`,
/// all in the grid's positive directions, with the cores the direct sum gives them (point row 0
/// lies on the bound trailing edge: surface core).
fn fill_run_segments(
    segs: &mut Segments,
    core: Core,
    pts: &[Vector3<f64>],
    n: usize,
    r: usize,
    surface_rc: f64,
    wake_rc: f64,
) {
    let w = n + 1;
    let len = pts.len() / w - 1;
    let p = |i: usize| -> P3 {
        let q = pts[i];
        [q.x, q.y, q.z]
    };
    segs.clear();
    let mut push = |a: P3, b: P3, rc: f64| {
        let l = norm(sub(b, a));
        segs.push(a, b, 1.0, core.parameter(rc, l));
    };
    for q in 0..=len {
        let rc = if r + q == 0 { surface_rc } else { wake_rc };
        for j in 0..n {
            push(p(q * w + j), p(q * w + j + 1), rc);
        }
    }
    for q in 0..len {
        for c in 0..w {
            push(p(q * w + c), p((q + 1) * w + c), wake_rc);
        }
    }
    segs.seal();
}

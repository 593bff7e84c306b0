//! The source tree's build: the k-d partition of the segments (kept for several builds when
//! asked), the segments copied into tree order, every cell's moments and the f32 copies of the
//! mixed-precision near field.

use super::kd::{build_kd_forked, kd_node_count, node_bound, KeyItem, Node, NO_CHILD};
use super::moments::{fmax, leaf_cell, parent_cell, Cell, CellF32};
use super::packing::SegmentBuffer;
use super::segments::{Segments32, Segments32Mut, SegmentsMut};
use super::{sequential, CapacityKind, Fork, Treecode, TreecodeError};
use crate::aero::simd::SegmentSlices;
use pulp::{Arch, Simd, WithSimd};

/// The source side: segments in tree order, nodes and their expansions.
#[derive(Debug, Default)]
pub(super) struct SourceTree {
    pub(super) segs: SegmentBuffer,
    /// The k-d build's scratch (one key per segment group).
    pub(super) items: Vec<KeyItem>,
    pub(super) perm: Vec<u32>,
    pub(super) nodes: Vec<Node>,
    pub(super) cells: Vec<Cell>,
    pub(super) cells32: Vec<CellF32>,
    /// Per node, the core measure of the f32 near field ([`super::F32_CORE_RATIO_MAX`]): with
    /// per-segment cores the largest `l⁴ / (rc l)²` = `(l / rc)²` of its segments (infinite if one
    /// has no core), else the largest `l²` (compared with `F32_CORE_RATIO_MAX · rc²`).
    pub(super) core_ratio: Vec<f64>,
    /// The segments in f32 relative to their leaf's centre.
    pub(super) segs32: Segments32,
    /// Per-segment offset-core terms in tree order, when given at build.
    pub(super) core_param: Vec<f64>,
    pub(super) per_segment_core: bool,
    pub(super) built: bool,
    /// Topology (permutation and nodes) kept for reuse: for `topo_n` segments in groups of
    /// `topo_g`, used by `topo_age` builds so far.
    pub(super) topo_n: usize,
    pub(super) topo_g: usize,
    pub(super) topo_age: u32,
    /// Builds taken off the next partition's life, once ([`Treecode::set_topology_phase`]).
    pub(super) topo_phase: u32,
}

impl SourceTree {
    /// Grows every buffer for `n` segments in leaves of `leaf` (allocates).
    pub(super) fn reserve(&mut self, n: usize, leaf: usize) {
        let nb = super::kd::source_node_bound(n, leaf);
        let grow = |v: &mut Vec<f64>| v.reserve(n.saturating_sub(v.len()));
        let s = &mut self.segs;
        for v in [
            &mut s.x1,
            &mut s.y1,
            &mut s.z1,
            &mut s.x2,
            &mut s.y2,
            &mut s.z2,
            &mut s.gamma,
            &mut self.core_param,
        ] {
            grow(v);
        }
        self.items.reserve(n.saturating_sub(self.items.len()));
        self.perm.reserve(n.saturating_sub(self.perm.len()));
        self.nodes.reserve(nb.saturating_sub(self.nodes.len()));
        self.cells.reserve(nb.saturating_sub(self.cells.len()));
        self.cells32.reserve(nb.saturating_sub(self.cells32.len()));
        self.core_ratio
            .reserve(nb.saturating_sub(self.core_ratio.len()));
        self.segs32.reserve(n);
    }

    /// A fresh k-d partition of the `segments` in groups of `g` (over the group centroids,
    /// `leaf_groups` groups per leaf): the nodes, with ranges in segments, and the permutation.
    fn partition(
        &mut self,
        segments: &SegmentSlices<'_>,
        g: usize,
        leaf_groups: usize,
        fork: &mut Fork<'_>,
    ) {
        let n = segments.len();
        let n_groups = n / g;
        self.items.clear();
        let inv = 0.5 / g as f64;
        for q in 0..n_groups {
            let (mut kx, mut ky, mut kz) = (0.0, 0.0, 0.0);
            for k in q * g..(q + 1) * g {
                kx += segments.x1[k] + segments.x2[k];
                ky += segments.y1[k] + segments.y2[k];
                kz += segments.z1[k] + segments.z2[k];
            }
            self.items.push(KeyItem {
                k: [kx * inv, ky * inv, kz * inv],
                i: q as u32,
            });
        }
        self.nodes.clear();
        if n_groups > 0 {
            self.nodes
                .resize(kd_node_count(n_groups, leaf_groups, 1), Node::default());
        }
        build_kd_forked(&mut self.nodes, &mut self.items, leaf_groups, 1, fork);
        self.perm.clear();
        self.perm.extend(self.items.iter().map(|it| it.i));
        // Node ranges from groups to segments.
        for node in &mut self.nodes {
            node.start *= g as u32;
            node.end *= g as u32;
        }
        self.topo_n = n;
        self.topo_g = g;
        self.topo_age = 1 + core::mem::take(&mut self.topo_phase);
    }

    /// Everything per node on the partition: it runs in two halves, the root's two subtrees,
    /// which own disjoint runs of nodes and segments (pre-order): the segments copied into tree
    /// order (each group's segments in their given order), the leaves' expansions, core
    /// measures and f32 copies, then the parents, children before parents (pre-order reversed).
    /// The root is joined last. Every entry is written, so the buffers are only sized.
    fn fill(
        &mut self,
        arch: Arch,
        segments: &SegmentSlices<'_>,
        g: usize,
        core_param: Option<&[f64]>,
        fork: &mut Fork<'_>,
    ) {
        let n = segments.len();
        let nn = self.nodes.len();
        self.per_segment_core = core_param.is_some();
        self.segs.resize(n);
        self.core_param
            .resize(if self.per_segment_core { n } else { 0 }, 0.0);
        self.cells.resize(nn, Cell::default());
        self.cells32.resize(nn, CellF32::default());
        self.core_ratio.resize(nn, 0.0);
        self.segs32.resize(n);
        let root_internal = nn > 1 && self.nodes[0].left != NO_CHILD;
        let (split, seg_split) = if root_internal {
            let r = self.nodes[0].right as usize;
            (r, self.nodes[r].start as usize)
        } else {
            (nn, n)
        };
        {
            let input = Source {
                segs: segments,
                core: core_param,
                group_len: g,
            };
            let (left, right) = self.halves(split, seg_split, g);
            let (mut left, mut right) = (Some(left), Some(right));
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
            let (l, r) = (self.nodes[0].left as usize, self.nodes[0].right as usize);
            self.cells[0] = parent_cell(&self.cells[l], &self.cells[r]);
            self.core_ratio[0] = self.core_ratio[l].max(self.core_ratio[r]);
            self.cells32[0] = self.cells[0].mom.rounded();
        }
    }

    /// The buffers split into the root's two subtrees: nodes before and from `split`, segments
    /// before and from `seg_split` (groups of `g`).
    fn halves(&mut self, split: usize, seg_split: usize, g: usize) -> (Half<'_>, Half<'_>) {
        let SourceTree {
            segs,
            perm,
            nodes,
            cells,
            cells32,
            core_ratio,
            segs32,
            core_param: core_out,
            per_segment_core,
            ..
        } = self;
        let (segs_l, segs_r) = SegmentsMut::of(segs).split_at_mut(seg_split);
        let (core_l, core_r) = if *per_segment_core {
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
        (
            Half {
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
            },
            Half {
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
            },
        )
    }
}

impl Treecode {
    /// Builds the source tree and the expansions of every cell from free segments (copied, in tree
    /// order). Allocation-free within the capacity. Same as [`Treecode::build_grouped`] with
    /// groups of one.
    pub fn build(&mut self, segments: &SegmentSlices<'_>) -> Result<(), TreecodeError> {
        self.build_grouped(segments, 1)
    }

    /// Builds the source tree over groups of `group_len` consecutive segments that stay together
    /// in one leaf: `group_len = 4` with [`super::pack_rings`] keeps every vortex ring whole, so every
    /// cell's monopole `Σ Γ dl` is exactly zero and its far field starts at the dipole (the ring's
    /// `Γ × vector area`; `tests/treecode_accuracy.rs` compares this packing with the unique
    /// segments of [`super::pack_ring_lattice`]). The tree is built over the group centroids with
    /// `max(1, leaf_size / group_len)` groups per leaf. Allocation-free within the capacity.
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
        check_segments(segments, group_len, self.max_segments)?;
        let n = segments.len();
        let g = group_len;
        let n_groups = n / g;
        let leaf_groups = (self.leaf_size / g).max(1);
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
            s.partition(segments, g, leaf_groups, fork);
        }
        s.fill(self.arch, segments, g, core_param, fork);
        s.built = true;
        Ok(())
    }
}

/// Checks the segments of a build: consistent lengths in whole groups of `group_len`, within
/// the capacity `max_segments`, every coordinate and circulation finite.
fn check_segments(
    segments: &SegmentSlices<'_>,
    group_len: usize,
    max_segments: usize,
) -> Result<(), TreecodeError> {
    if !segments.is_consistent() || group_len == 0 || !segments.len().is_multiple_of(group_len) {
        return Err(TreecodeError::InconsistentLengths);
    }
    let n = segments.len();
    if n > max_segments {
        return Err(TreecodeError::CapacityExceeded {
            kind: CapacityKind::Segments,
            needed: n,
            capacity: max_segments,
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
    Ok(())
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
        mut segs,
        core: core_out,
        nodes,
        node_base,
        cells,
        cells32,
        ratio,
        mut s32,
        seg_base,
    } = h;
    copy_in_tree_order(input, perm, &mut segs, core_out);
    let segs = segs.as_slices();
    let core = input.core.map(|_| &*core_out);
    for (i, node) in nodes.iter().enumerate() {
        if node.left != NO_CHILD {
            continue;
        }
        let (start, end) = (node.start as usize - seg_base, node.end as usize - seg_base);
        let cell = leaf_cell(&segs, start, end);
        let c = cell.centre;
        cells[i] = cell;
        ratio[i] = leaf_f32_copies(&segs, core, start..end, c, &mut s32);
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
        cells32[i] = cells[i].mom.rounded();
    }
}

/// Copies the half's groups `perm` of the caller's segments (and core terms) into tree order.
#[inline(always)]
fn copy_in_tree_order(
    input: &Source<'_>,
    perm: &[u32],
    segs: &mut SegmentsMut<'_>,
    core_out: &mut [f64],
) {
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
}

/// Writes the f32 copies of the leaf's segments `range` (end points relative to its centre
/// `c`) and their core terms; returns the leaf's core measure ([`SourceTree::core_ratio`]).
#[inline(always)]
fn leaf_f32_copies(
    segs: &SegmentSlices<'_>,
    core: Option<&[f64]>,
    range: core::ops::Range<usize>,
    c: [f64; 3],
    s32: &mut Segments32Mut<'_>,
) -> f64 {
    let mut worst = 0.0_f64;
    for q in range {
        let a = [segs.x1[q], segs.y1[q], segs.z1[q]];
        let b = [segs.x2[q], segs.y2[q], segs.z2[q]];
        let r0 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let l2 = r0[0] * r0[0] + r0[1] * r0[1] + r0[2] * r0[2];
        for d in 0..3 {
            s32.a[d][q] = (a[d] - c[d]) as f32;
            s32.b[d][q] = (b[d] - c[d]) as f32;
            s32.r0[d][q] = r0[d] as f32;
        }
        s32.gamma[q] = segs.gamma[q] as f32;
        let r = match core {
            Some(param) => {
                let cp = param[q];
                s32.core[q] = cp;
                if cp > 0.0 {
                    l2 * l2 / cp
                } else if l2 > 0.0 {
                    f64::INFINITY
                } else {
                    0.0
                }
            }
            None => {
                s32.core[q] = l2;
                l2
            }
        };
        worst = fmax(worst, r);
    }
    worst
}

//! The target side: the targets copied into tree order and their own k-d tree, whose leaves
//! are the groups that walk the source tree together.

use super::kd::{
    build_kd_forked, kd_node_count, node_bound, KeyItem, Node, NO_CHILD, TARGET_ALIGN,
};
use super::{sequential, CapacityKind, Fork, Treecode, TreecodeError};
use crate::aero::simd::PointSlices;

/// The target side: targets in tree order and the leaves (groups) of their tree.
#[derive(Debug, Default)]
pub(super) struct TargetTree {
    pub(super) pts: [Vec<f64>; 3],
    /// The k-d build's scratch.
    pub(super) items: Vec<KeyItem>,
    pub(super) perm: Vec<u32>,
    pub(super) nodes: Vec<Node>,
    pub(super) leaves: Vec<u32>,
    /// Topology kept for reuse: for `topo_n` targets, used by `topo_age` preparations so far.
    pub(super) topo_n: usize,
    pub(super) topo_age: u32,
    /// Preparations taken off the next partition's life, once.
    pub(super) topo_phase: u32,
}

impl TargetTree {
    /// Grows every buffer for `n` targets in leaves of `leaf` (allocates).
    pub(super) fn reserve(&mut self, n: usize, leaf: usize) {
        let nb = node_bound(n, leaf);
        for k in &mut self.pts {
            k.reserve(n.saturating_sub(k.len()));
        }
        self.perm.reserve(n.saturating_sub(self.perm.len()));
        self.items.reserve(n.saturating_sub(self.items.len()));
        self.nodes.reserve(nb.saturating_sub(self.nodes.len()));
        self.leaves.reserve(nb.saturating_sub(self.leaves.len()));
    }

    /// A fresh k-d partition of the targets (leaves of `leaf`, splits aligned to
    /// [`TARGET_ALIGN`]): the nodes, the permutation and the list of leaves.
    fn partition(&mut self, targets: &PointSlices<'_>, leaf: usize, fork: &mut Fork<'_>) {
        let n = targets.len();
        self.items.clear();
        self.items.extend((0..n).map(|i| KeyItem {
            k: [targets.x[i], targets.y[i], targets.z[i]],
            i: i as u32,
        }));
        self.nodes.clear();
        self.leaves.clear();
        if n > 0 {
            self.nodes
                .resize(kd_node_count(n, leaf, TARGET_ALIGN), Node::default());
        }
        build_kd_forked(&mut self.nodes, &mut self.items, leaf, TARGET_ALIGN, fork);
        self.perm.clear();
        self.perm.extend(self.items.iter().map(|it| it.i));
        for (ni, node) in self.nodes.iter().enumerate() {
            if node.left == NO_CHILD {
                self.leaves.push(ni as u32);
            }
        }
        self.topo_n = n;
        self.topo_age = 1 + core::mem::take(&mut self.topo_phase);
    }

    /// The targets copied into tree order.
    fn gather(&mut self, targets: &PointSlices<'_>) {
        for d in 0..3 {
            self.pts[d].clear();
        }
        let src = [targets.x, targets.y, targets.z];
        for &p in &self.perm {
            for d in 0..3 {
                self.pts[d].push(src[d][p as usize]);
            }
        }
    }

    /// The boxes (the acceptance test's distance) of a kept partition from the current points,
    /// children before parents (pre-order reversed).
    fn refit_boxes(&mut self) {
        for ni in (0..self.nodes.len()).rev() {
            let node = self.nodes[ni];
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            if node.left == NO_CHILD {
                for i in node.start as usize..node.end as usize {
                    for d in 0..3 {
                        lo[d] = lo[d].min(self.pts[d][i]);
                        hi[d] = hi[d].max(self.pts[d][i]);
                    }
                }
            } else {
                let (l, r) = (
                    self.nodes[node.left as usize],
                    self.nodes[node.right as usize],
                );
                for d in 0..3 {
                    lo[d] = l.lo[d].min(r.lo[d]);
                    hi[d] = l.hi[d].max(r.hi[d]);
                }
            }
            self.nodes[ni].lo = lo;
            self.nodes[ni].hi = hi;
        }
    }
}

impl Treecode {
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
        self.check_targets(targets, out_len)?;
        let n = targets.len();
        let t = &mut self.tgt;
        let reuse = t.topo_age > 0 && t.topo_age < self.topology_steps && t.topo_n == n;
        if reuse {
            t.topo_age += 1;
        } else {
            t.partition(targets, self.leaf_size, fork);
        }
        // Pre-order visits leaves left to right, so the leaves tile 0..n in order.
        t.gather(targets);
        if reuse {
            t.refit_boxes();
        }
        for v in &mut self.out_sorted {
            v.clear();
            v.resize(n, 0.0);
        }
        Ok(())
    }

    /// Checks the targets of a preparation: built sources, consistent lengths within the
    /// capacity, an output of one entry per target, every coordinate finite.
    fn check_targets(
        &self,
        targets: &PointSlices<'_>,
        out_len: usize,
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
        Ok(())
    }

    /// Number of target groups (leaves) of the prepared targets.
    pub fn target_group_count(&self) -> usize {
        self.tgt.leaves.len()
    }
}

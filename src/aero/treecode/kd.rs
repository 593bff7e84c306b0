//! The k-d tree (balanced binary space partition) shared by the source and the target side:
//! node counts and bounds, the lane-aligned split, and the in-place build.

use super::moments::{fmax, fmin};
use super::Fork;

/// One k-d tree node: items `start..end` of the permuted order; `left == NO_CHILD` for a leaf.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Node {
    pub(super) start: u32,
    pub(super) end: u32,
    pub(super) left: u32,
    pub(super) right: u32,
    pub(super) lo: [f64; 3],
    pub(super) hi: [f64; 3],
}

pub(super) const NO_CHILD: u32 = u32::MAX;

/// Node-count bound for `n` items and leaves of at most `leaf` items: median splits of a node
/// of more than `leaf` items leave at least `⌊(leaf + 1)/2⌋` in each child, so there are at most
/// `n / ⌊(leaf + 1)/2⌋` leaves and twice as many nodes.
pub(super) fn node_bound(n: usize, leaf: usize) -> usize {
    2 * n.div_ceil(leaf.div_ceil(2).max(1)) + 2
}

/// Source node capacity reserved for `n` segments: enough for groups of 1 to 4 segments
/// ([`super::Treecode::build_grouped`]); longer groups may report `CapacityExceeded`.
pub(super) fn source_node_bound(n: usize, leaf: usize) -> usize {
    (1..=4)
        .map(|g| node_bound(n / g, (leaf / g).max(1)))
        .max()
        .unwrap_or(2)
}

/// Lane alignment of the target tree's splits: the f32 lane count of AVX-512 (16), a multiple
/// of every narrower f32 and f64 width.
pub(super) const TARGET_ALIGN: usize = 16;

/// Where a node of `n > leaf` items splits: the median, or with `align > 1` the multiple of
/// `align` nearest to it when both children keep at least `⌈leaf/2⌉` items (so
/// [`node_bound`] holds). Aligned target leaves fill whole vector lane groups: a plain median
/// split can leave leaves of 17 or 18 targets, two 16-lane f32 groups of which the second
/// carries one or two targets.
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
pub(super) struct KeyItem {
    pub(super) k: [f64; 3],
    pub(super) i: u32,
}

/// Nodes of the k-d tree over `n` items: fixed by `n` alone (the splits depend only on counts),
/// which is what lets the root's two subtrees be built at once into disjoint runs of nodes.
pub(super) fn kd_node_count(n: usize, leaf: usize, align: usize) -> usize {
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
pub(super) fn build_kd_forked(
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

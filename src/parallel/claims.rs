//! Work shared by the step's two threads in pieces that each claims as it goes.
//!
//! A parallel section prepares its pieces up front (disjoint output slices with the inputs
//! they need) in a [`Claims`]; both threads then run the same job, which claims pieces until
//! none is left. The thread that the machine slows (on a virtual machine one vCPU is often
//! paused or slowed for milliseconds while the other runs on) simply does fewer, where a fixed
//! split into halves waits for it. The calling thread claims from the front and the helper
//! from the back ([`End`]), so in an even run each keeps to the same half from one step to
//! the next, and the rows it wrote in one stage are still in its own cache in the next; only
//! the pieces around the meeting point move between the threads.
//!
//! Every piece is the same arithmetic whichever thread runs it, and the pieces do not depend
//! on the thread count, so the results are bit-identical for one or two threads and any claim
//! order. Nothing here allocates: a [`Claims`] lives on the stack for one section.

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicU64, Ordering};

/// The end of a [`Claims`] a thread takes its pieces from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// The calling (step) thread: pieces in order from the first.
    Front,
    /// The helper thread: pieces in reverse order from the last.
    Back,
}

/// Pieces of one parallel section, each handed to exactly one thread.
pub struct Claims<T, const K: usize> {
    /// The next piece from the front (low 32 bits) and one past the next from the back (high
    /// 32 bits); the pieces between are unclaimed.
    ends: AtomicU64,
    items: [UnsafeCell<Option<T>>; K],
}

// SAFETY: a piece's index is handed out by one successful compare-exchange of `ends`, which
// moves the front past it or the back below it; the unclaimed range only shrinks, so no index
// is handed out twice, and each item is taken only by the thread that won its index. The
// items move to that thread, hence `T: Send`.
unsafe impl<T: Send, const K: usize> Sync for Claims<T, K> {}

impl<T, const K: usize> Claims<T, K> {
    /// Pieces `items` (a `None` is an empty piece, skipped by [`Claims::claim`]).
    pub fn new(items: [Option<T>; K]) -> Self {
        const { assert!(K <= u32::MAX as usize) };
        Self {
            ends: AtomicU64::new((K as u64) << 32),
            items: items.map(UnsafeCell::new),
        }
    }

    /// The next unclaimed piece from `end`, `None` when every piece is taken.
    pub fn claim(&self, end: End) -> Option<T> {
        let mut e = self.ends.load(Ordering::Relaxed);
        loop {
            let (front, back) = (e as u32, (e >> 32) as u32);
            if front >= back {
                return None;
            }
            let (i, next) = match end {
                End::Front => (front, u64::from(front + 1) | (u64::from(back) << 32)),
                End::Back => (back - 1, u64::from(front) | (u64::from(back - 1) << 32)),
            };
            match self
                .ends
                .compare_exchange_weak(e, next, Ordering::Relaxed, Ordering::Relaxed)
            {
                Ok(_) => {
                    // SAFETY: index `i` was won by this exchange alone (see the `Sync` impl).
                    if let Some(t) = unsafe { (*self.items[i as usize].get()).take() } {
                        return Some(t);
                    }
                    e = next;
                }
                Err(now) => e = now,
            }
        }
    }
}

/// Pieces of the shared sections of the step: enough that a thread that falls behind holds
/// the other up by at most about an eighth of the section.
pub const PIECES: usize = 8;

/// `(first, len)` of piece `c` of [`PIECES`] over `n` items, every length a multiple of `align`
/// but the last; the pieces past the end are empty when `n` is small.
pub fn piece(n: usize, c: usize, align: usize) -> (usize, usize) {
    let per = n.div_ceil(PIECES).div_ceil(align.max(1)) * align.max(1);
    let first = (c * per).min(n);
    (first, per.min(n - first))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_ends_meet_without_overlap() {
        let c = Claims::new(std::array::from_fn::<_, 7, _>(|i| (i != 3).then_some(i)));
        let mut got = vec![];
        let ends = [End::Front, End::Back, End::Back, End::Front];
        for k in 0.. {
            match c.claim(ends[k % 4]) {
                Some(i) => got.push((ends[k % 4], i)),
                None => break,
            }
        }
        assert_eq!(
            got,
            [
                (End::Front, 0),
                (End::Back, 6),
                (End::Back, 5),
                (End::Front, 1),
                (End::Front, 2),
                (End::Back, 4),
            ]
        );
        assert_eq!(c.claim(End::Front), None);
        assert_eq!(c.claim(End::Back), None);
    }

    #[test]
    fn pieces_cover_the_range_in_aligned_runs() {
        for n in [0, 1, 7, 8, 9, 63, 64, 100, 304, 4466] {
            let mut next = 0;
            for c in 0..PIECES {
                let (first, len) = piece(n, c, 8);
                assert_eq!(first, next.min(n), "n {n} piece {c}");
                if first + len < n {
                    assert_eq!(len % 8, 0, "n {n} piece {c}");
                }
                next = first + len;
            }
            assert_eq!(next, n, "n {n}");
        }
    }
}

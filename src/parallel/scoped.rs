//! [`Scoped`]: threads made for one call.

use super::{End, Team};

/// A team of `threads − 1` scoped threads beside the caller, made anew for every call. For
/// tests and benchmarks (more than two threads, or no persistent thread to keep): spawning
/// allocates, so a real-time step uses a [`WorkerPair`].
#[derive(Debug, Clone, Copy)]
pub struct Scoped {
    threads: usize,
}

impl Scoped {
    /// `threads` in all, the calling one included (at least one).
    pub fn new(threads: usize) -> Self {
        Self {
            threads: threads.max(1),
        }
    }
}

impl Team for Scoped {
    fn threads(&self) -> usize {
        self.threads
    }
    fn fork_join(&mut self, other: &mut (dyn FnMut() + Send), mine: &mut dyn FnMut()) {
        if self.threads < 2 {
            mine();
            other();
            return;
        }
        std::thread::scope(|s| {
            s.spawn(other);
            mine();
        });
    }
    fn share(&mut self, job: &(dyn Fn(End) + Sync)) {
        std::thread::scope(|s| {
            for _ in 1..self.threads {
                s.spawn(|| job(End::Back));
            }
            job(End::Front);
        });
    }
}

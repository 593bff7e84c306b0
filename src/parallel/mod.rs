//! The threads the runtime lends the physics, and the pieces of work they claim.
//!
//! The physics never starts, places or times a thread. A step that can use a second thread
//! takes a [`Par`] argument, as faer's routines take their `Par`: [`Par::seq`] runs everything
//! on the calling thread, [`Par::team`] lends it a [`Team`], which the runtime owns, places on
//! its CPUs and reads the CPU time of. Whichever it is given, the physics splits its work the
//! same way ([`claims`]), so its results are bit-identical for one thread or two.
//!
//! - [`claims`]: pieces of one parallel section, claimed by the threads as they go.
//! - [`pair`]: [`WorkerPair`], the persistent second step thread of the real-time plant
//!   (no allocation, lock or system call per job).
//! - [`Scoped`]: a team of scoped threads made for each call, for tests and benchmarks that
//!   want more than two threads (spawning allocates: never on a real-time step path).

pub mod claims;
pub mod pair;
mod scoped;

pub use claims::{piece, Claims, End, PIECES};
pub use pair::WorkerPair;
pub use scoped::Scoped;

/// The second step thread a configuration that asks for `threads` (its `[aero] threads`) is
/// lent: a [`WorkerPair`] for two or more, none for one.
pub fn team_for(threads: usize) -> Option<WorkerPair> {
    (threads >= 2).then(WorkerPair::new)
}

/// Threads that can run work beside the calling thread. Every method is called on the
/// calling (step) thread.
pub trait Team {
    /// Threads that run a [`Team::share`]d job, the calling one included.
    fn threads(&self) -> usize;
    /// Runs `other` on another thread and `mine` on this one, and returns when both have run
    /// (an implementation may run `other` here too, when no other thread has started it by
    /// the time `mine` is done).
    fn fork_join(&mut self, other: &mut (dyn FnMut() + Send), mine: &mut dyn FnMut());
    /// Runs `job` on every thread at once, this one with [`End::Front`] and the others with
    /// [`End::Back`], and returns when this thread's run is done and every other thread has
    /// either finished its run or will never start it. `job` claims its work from a
    /// [`Claims`], so a thread that does not run it leaves its pieces to the others.
    fn share(&mut self, job: &(dyn Fn(End) + Sync));
}

/// A [`Team`] as the runtime that owns it watches it: the CPU time its threads have used (a
/// step slowed because the machine took a helper's CPU is told from one that had too much
/// work) and how often the calling thread took back work they had not started.
pub trait StepThreads: Team {
    /// CPU time the team's own threads have used so far, ns (`None` when the system cannot
    /// tell).
    fn cpu_ns(&self) -> Option<u64>;
    /// Pieces of work the calling thread took back because no other thread had started them
    /// when it was done with its own.
    fn takeovers(&self) -> u64;
}

/// The parallelism lent to one call: the calling thread alone, or a [`Team`] beside it.
pub struct Par<'a> {
    team: Option<&'a mut dyn Team>,
}

impl Default for Par<'_> {
    fn default() -> Self {
        Self::seq()
    }
}

impl std::fmt::Debug for Par<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Par({} threads)", self.threads())
    }
}

impl<'a> Par<'a> {
    /// The calling thread alone.
    pub fn seq() -> Self {
        Self { team: None }
    }
    /// The calling thread with `team` beside it.
    pub fn team(team: &'a mut dyn Team) -> Self {
        Self { team: Some(team) }
    }
    /// `team` when there is one, else the calling thread alone.
    pub fn optional<T: Team>(team: Option<&'a mut T>) -> Self {
        Self {
            team: team.map(|t| t as &mut dyn Team),
        }
    }
    /// A shorter borrow of the same parallelism, to pass to one call and keep this one.
    pub fn reborrow(&mut self) -> Par<'_> {
        Par {
            team: match self.team.as_mut() {
                Some(t) => Some(&mut **t),
                None => None,
            },
        }
    }
    /// This parallelism when `worth_it` (a section big enough to split), else the calling
    /// thread alone.
    pub fn when(self, worth_it: bool) -> Self {
        if worth_it {
            self
        } else {
            Self::seq()
        }
    }
    /// Threads a shared job runs on, the calling one included.
    pub fn threads(&self) -> usize {
        self.team.as_ref().map_or(1, |t| t.threads())
    }
    /// Runs `other` beside `mine` and returns when both have run; on the calling thread
    /// alone, `mine` first. Callers split work whose parts are independent, so the result is
    /// the same either way.
    pub fn fork_join(&mut self, other: impl FnOnce() + Send, mine: impl FnOnce()) {
        match self.team.as_mut() {
            Some(team) => {
                let mut other = Some(other);
                let mut other = || {
                    if let Some(f) = other.take() {
                        f();
                    }
                };
                let mut mine = Some(mine);
                let mut mine = || {
                    if let Some(f) = mine.take() {
                        f();
                    }
                };
                team.fork_join(&mut other, &mut mine);
            }
            None => {
                mine();
                other();
            }
        }
    }
    /// Runs `job` on every thread ([`Team::share`]); on the calling thread alone,
    /// `job(End::Front)`.
    pub fn share(&mut self, job: &(dyn Fn(End) + Sync)) {
        match self.team.as_mut() {
            Some(team) => team.share(job),
            None => job(End::Front),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Mutex;

    /// On the calling thread alone, `mine` runs before `other`, and a shared job runs once,
    /// from the front.
    #[test]
    fn the_calling_thread_alone_runs_mine_first() {
        let order = Mutex::new(Vec::new());
        Par::seq().fork_join(
            || order.lock().unwrap().push("other"),
            || order.lock().unwrap().push("mine"),
        );
        assert_eq!(*order.lock().unwrap(), ["mine", "other"]);
        let ends = Mutex::new(Vec::new());
        Par::seq().share(&|end| ends.lock().unwrap().push(end));
        assert_eq!(*ends.lock().unwrap(), [End::Front]);
    }

    /// Every piece of a shared section is claimed once, whatever the team.
    #[test]
    fn every_team_claims_each_piece_once() {
        for threads in [1, 2, 3, 5] {
            let mut scoped = Scoped::new(threads);
            let mut pair = WorkerPair::new();
            let teams: [&mut dyn Team; 2] = [&mut scoped, &mut pair];
            for team in teams {
                let hits = [const { AtomicUsize::new(0) }; PIECES];
                let pieces = Claims::new(std::array::from_fn::<_, PIECES, _>(Some));
                let mut par = Par::team(team);
                par.reborrow().share(&|end| {
                    while let Some(c) = pieces.claim(end) {
                        hits[c].fetch_add(1, Ordering::Relaxed);
                    }
                });
                assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == 1));
                let runs = AtomicUsize::new(0);
                par.fork_join(
                    || {
                        runs.fetch_add(1, Ordering::Relaxed);
                    },
                    || {
                        runs.fetch_add(10, Ordering::Relaxed);
                    },
                );
                assert_eq!(runs.load(Ordering::Relaxed), 11);
            }
        }
    }

    /// `when(false)` keeps the work on the calling thread.
    #[test]
    fn a_small_section_stays_on_the_calling_thread() {
        let mut scoped = Scoped::new(4);
        let n = AtomicUsize::new(0);
        Par::team(&mut scoped).when(false).share(&|end| {
            assert_eq!(end, End::Front);
            n.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(n.load(Ordering::Relaxed), 1);
        assert_eq!(Par::team(&mut scoped).when(true).threads(), 4);
    }
}

//! [`WorkerPair`]: the step's persistent second thread, with one preallocated job slot.
//!
//! The caller publishes a closure, runs its own part, and waits until the worker has run the
//! closure, or takes the closure back and runs it itself when the worker has not started it by
//! then (the machine paused or slowed the worker's CPU), so a late worker holds the step up by
//! at most the piece it is in. Hand-off is an atomic state word plus crossbeam's `Parker` (a
//! futex on Linux): no allocation, no lock and no system call per job once both threads spin.
//! The thread is created (and allocates) only in [`WorkerPair::new`].

use super::{End, StepThreads, Team};
use crate::timing::clock::monotonic_now_ns;
use crate::timing::env::set_thread_affinity;
use crossbeam::sync::{Parker, Unparker};
use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::Arc;

const IDLE: u8 = 0;
/// A job is published and no thread has claimed it yet.
const JOB: u8 = 1;
const DONE: u8 = 2;
const QUIT: u8 = 3;
/// The worker has claimed the published job (`JOB → RUNNING`) and runs it.
const RUNNING: u8 = 4;

/// A job handed to the worker: a type-erased pointer to the caller's closure, valid while
/// [`WorkerPair::run`] waits for it.
struct JobPtr(*mut (dyn FnMut() + Send + 'static));

/// State shared by the caller and the worker.
struct PairShared {
    state: AtomicU8,
    panicked: AtomicBool,
    /// Jobs the caller withdrew before the worker claimed them ([`WorkerPair::takeovers`]).
    takeovers: AtomicU64,
    /// How long the worker spins after a job before it parks, ns ([`SPIN_BEFORE_PARK_NS`] until
    /// [`WorkerPair::set_spin`]).
    spin_ns: AtomicU64,
    job: UnsafeCell<Option<JobPtr>>,
    worker_unparker: Unparker,
    caller_unparker: Unparker,
}

// SAFETY: `job` is written only by the caller while the state is IDLE (the worker does not read
// it then) and read only by the worker after its compare-exchange JOB → RUNNING succeeded (the
// caller does not touch it again until the state is DONE; a caller that withdraws the job
// moves JOB → IDLE first, after which the worker's claim fails); the Release/Acquire state
// transitions order the accesses. The closure behind the pointer is `Send`.
unsafe impl Sync for PairShared {}
unsafe impl Send for PairShared {}

/// A persistent second thread with one preallocated job slot: the caller publishes a closure,
/// runs its own part, and waits until the worker has run the closure. Hand-off is an atomic
/// state word plus crossbeam's `Parker` (a futex on Linux): no allocation, no lock, per job.
/// Threads are created (and allocate) only in [`WorkerPair::new`].
pub struct WorkerPair {
    shared: Arc<PairShared>,
    caller_parker: Parker,
    handle: Option<std::thread::JoinHandle<()>>,
    /// The worker's CPU-time clock (`pthread_getcpuclockid`), if the system gave one.
    cpu_clock: Option<libc::clockid_t>,
}

impl WorkerPair {
    /// Starts the second thread (the only allocation: its stack and handle).
    pub fn new() -> Self {
        let worker_parker = Parker::new();
        let caller_parker = Parker::new();
        let shared = Arc::new(PairShared {
            state: AtomicU8::new(IDLE),
            panicked: AtomicBool::new(false),
            takeovers: AtomicU64::new(0),
            spin_ns: AtomicU64::new(SPIN_BEFORE_PARK_NS),
            job: UnsafeCell::new(None),
            worker_unparker: worker_parker.unparker().clone(),
            caller_unparker: caller_parker.unparker().clone(),
        });
        let sh = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name("aero-worker".into())
            .spawn(move || worker_loop(&sh, &worker_parker))
            .ok();
        let cpu_clock = handle.as_ref().and_then(|h| {
            use std::os::unix::thread::JoinHandleExt;
            let mut id: libc::clockid_t = 0;
            // SAFETY: the pthread handle belongs to the live worker thread; `id` is a valid
            // out-pointer.
            let rc = unsafe { libc::pthread_getcpuclockid(h.as_pthread_t(), &mut id) };
            (rc == 0).then_some(id)
        });
        let mut pair = Self {
            shared,
            caller_parker,
            handle,
            cpu_clock,
        };
        // Hand the worker one empty job before returning: a new thread allocates while it
        // starts (its handle and thread-local bookkeeping), and without this that start-up can
        // fall into the first steps (the counting-allocator test caught one allocation there
        // with `threads = 2`).
        // (Not withdrawable: the worker itself must run it.)
        pair.publish_and(&mut || {}, || {}, false);
        pair
    }

    /// Restricts the worker thread to `cpus` (a real-time server keeps it off the step
    /// thread's CPU). The worker sets its own affinity, through the same call the server uses
    /// for its other threads ([`set_thread_affinity`]).
    pub fn set_affinity(&mut self, cpus: &[usize]) -> Result<(), String> {
        if self.handle.is_none() {
            return Err("no worker thread".into());
        }
        let mut result = Ok(());
        let mut job = || result = set_thread_affinity(cpus);
        // Not withdrawable: the worker itself must run it.
        self.publish_and(&mut job, || {}, false);
        result
    }

    /// CPU time the worker thread has used, ns (`None` without a worker or its clock). A
    /// `clock_gettime` on another thread's clock: no allocation, no lock.
    pub fn cpu_ns(&self) -> Option<u64> {
        let id = self.cpu_clock?;
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid out-pointer; the clock id names the live worker thread.
        let rc = unsafe { libc::clock_gettime(id, &mut ts) };
        (rc == 0).then(|| ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64)
    }

    /// How long the worker spins after a job before it parks (the real-time server sets a
    /// period, so that the worker spins through the gap between two steps).
    pub fn set_spin(&self, spin: std::time::Duration) {
        self.shared.spin_ns.store(
            spin.as_nanos().min(u64::MAX as u128) as u64,
            Ordering::Relaxed,
        );
    }

    /// Runs `job` on the worker and `mine` on the calling thread at once; returns when both are
    /// done. Without a worker thread (it failed to start) both run here, one after the other.
    /// When `mine` is done before the worker has even started `job` (its vCPU paused or not yet
    /// woken), this thread takes the job back and runs it itself: the worker would finish it
    /// later still.
    fn run(&mut self, job: &mut (dyn FnMut() + Send), mine: impl FnOnce()) {
        if self.publish_and(job, mine, true) {
            job();
        }
    }

    /// Runs `job` on both threads at once (the work inside is claimed piece by piece, as in
    /// [`Treecode::evaluate_shared`]); returns when this thread's run is done and the worker has
    /// either finished its run or not started it (then it never will: the job is taken back).
    /// So a worker that the host has paused holds the caller up by at most the piece it was in.
    fn run_shared(&mut self, job: &(dyn Fn(End) + Sync)) {
        let mut on_worker = || job(End::Back);
        self.publish_and(&mut on_worker, || job(End::Front), true);
    }

    /// Jobs taken back from the worker because it had not started them when the caller was
    /// done with its own part (diagnostics: how often the second thread was late).
    pub fn takeovers(&self) -> u64 {
        self.shared.takeovers.load(Ordering::Relaxed)
    }

    /// Publishes `job` to the worker, runs `mine`, then either waits until the worker has run
    /// `job` or, if the worker has not claimed it yet and `withdrawable`, withdraws it. Returns
    /// whether `job` was withdrawn (it has not run then). Without a worker thread only `mine`
    /// runs, and `job` is reported withdrawn.
    fn publish_and(
        &mut self,
        job: &mut (dyn FnMut() + Send),
        mine: impl FnOnce(),
        withdrawable: bool,
    ) -> bool {
        if self.handle.is_none() {
            mine();
            return true;
        }
        let ptr: *mut (dyn FnMut() + Send + '_) = job;
        // SAFETY: only the lifetime is erased; the guard below waits for the worker to finish
        // with the closure before this function returns or unwinds, so the pointer never
        // outlives the borrow.
        let ptr: *mut (dyn FnMut() + Send + 'static) = unsafe { std::mem::transmute(ptr) };
        // SAFETY: state is IDLE: the worker does not read the slot (see `PairShared`).
        unsafe { *self.shared.job.get() = Some(JobPtr(ptr)) };
        self.shared.state.store(JOB, Ordering::Release);
        self.shared.worker_unparker.unpark();
        // Finishes on return and on unwinding alike: the closure behind the slot must be out of
        // the worker's hands before this frame's borrow of it ends.
        struct Wait<'a> {
            sh: &'a PairShared,
            parker: &'a Parker,
            withdrawable: bool,
            finished: bool,
        }
        impl Wait<'_> {
            /// Withdraws the job if the worker has not claimed it (returns true), else waits
            /// until the worker is done with it.
            fn finish(&mut self) -> bool {
                self.finished = true;
                let sh = self.sh;
                if self.withdrawable
                    && sh
                        .state
                        .compare_exchange(JOB, IDLE, Ordering::AcqRel, Ordering::Acquire)
                        .is_ok()
                {
                    // The worker claims only from JOB, so it never reads the slot now.
                    // SAFETY: state is IDLE (see `PairShared`).
                    unsafe { *sh.job.get() = None };
                    sh.takeovers.fetch_add(1, Ordering::Relaxed);
                    return true;
                }
                let t0 = monotonic_now_ns();
                while sh.state.load(Ordering::Acquire) != DONE {
                    if monotonic_now_ns().saturating_sub(t0) > SPIN_BEFORE_PARK_NS {
                        self.parker
                            .park_timeout(std::time::Duration::from_millis(1));
                    } else {
                        std::hint::spin_loop();
                    }
                }
                sh.state.store(IDLE, Ordering::Release);
                false
            }
        }
        impl Drop for Wait<'_> {
            fn drop(&mut self) {
                if !self.finished {
                    self.finish();
                }
            }
        }
        let mut wait = Wait {
            sh: &self.shared,
            parker: &self.caller_parker,
            withdrawable,
            finished: false,
        };
        mine();
        let withdrawn = wait.finish();
        drop(wait);
        if self.shared.panicked.swap(false, Ordering::AcqRel) {
            // A panic in the worker's part is a bug of this module; pass it on.
            panic!("aero worker thread panicked");
        }
        withdrawn
    }
}

/// How long either thread of a [`WorkerPair`] spins for the other before it parks, ns. A parked
/// thread costs a futex wake-up, and on a virtual machine waking an idle vCPU costs an
/// inter-processor interrupt to the host; worse, a vCPU left idle is given to other guests, and
/// the step after it starts on cold caches. A step hands work over a dozen times with short
/// serial stretches in between, so both threads spin across those stretches; outside a step
/// loop the worker parks this long after its last job. The real-time server widens the
/// worker's window to its period ([`WorkerPair::set_spin`]) so that it spins through the gap
/// between two steps; the caller's side keeps this window.
const SPIN_BEFORE_PARK_NS: u64 = 2_000_000;

fn worker_loop(sh: &PairShared, parker: &Parker) {
    let mut idle_since = monotonic_now_ns();
    let mut spin_ns = sh.spin_ns.load(Ordering::Relaxed);
    loop {
        match sh.state.load(Ordering::Acquire) {
            JOB => {
                // Claim the job; the caller may have withdrawn it meanwhile (then it is IDLE).
                if sh
                    .state
                    .compare_exchange(JOB, RUNNING, Ordering::AcqRel, Ordering::Acquire)
                    .is_err()
                {
                    continue;
                }
                // SAFETY: state is RUNNING: the caller published the slot and waits for DONE
                // (see `PairShared`).
                let job = unsafe { (*sh.job.get()).take() };
                if let Some(JobPtr(f)) = job {
                    // SAFETY: the closure outlives this call (the caller waits for DONE).
                    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| unsafe {
                        (*f)()
                    }));
                    if r.is_err() {
                        sh.panicked.store(true, Ordering::Release);
                    }
                }
                sh.state.store(DONE, Ordering::Release);
                sh.caller_unparker.unpark();
                idle_since = monotonic_now_ns();
                spin_ns = sh.spin_ns.load(Ordering::Relaxed);
            }
            QUIT => return,
            _ => {
                if monotonic_now_ns().saturating_sub(idle_since) > spin_ns {
                    parker.park();
                    idle_since = monotonic_now_ns();
                } else {
                    std::hint::spin_loop();
                }
            }
        }
    }
}

impl Drop for WorkerPair {
    fn drop(&mut self) {
        if let Some(h) = self.handle.take() {
            self.shared.state.store(QUIT, Ordering::Release);
            self.shared.worker_unparker.unpark();
            let _ = h.join();
        }
    }
}

impl Default for WorkerPair {
    fn default() -> Self {
        Self::new()
    }
}

impl StepThreads for WorkerPair {
    fn cpu_ns(&self) -> Option<u64> {
        WorkerPair::cpu_ns(self)
    }
    fn takeovers(&self) -> u64 {
        WorkerPair::takeovers(self)
    }
}

impl Team for WorkerPair {
    fn threads(&self) -> usize {
        if self.handle.is_some() {
            2
        } else {
            1
        }
    }
    fn fork_join(&mut self, other: &mut (dyn FnMut() + Send), mine: &mut dyn FnMut()) {
        self.run(other, mine);
    }
    fn share(&mut self, job: &(dyn Fn(End) + Sync)) {
        self.run_shared(job);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parallel::{piece, Claims, Par, PIECES};
    use std::sync::atomic::AtomicUsize;

    /// Every piece goes to exactly one thread, whichever threads run the job.
    #[test]
    fn shared_pieces_are_each_claimed_once() {
        let mut pair = WorkerPair::new();
        for round in 0..300 {
            let hits = [const { AtomicUsize::new(0) }; PIECES];
            let mut out = [0usize; 100];
            let mut rest = &mut out[..];
            let pieces = Claims::new(std::array::from_fn::<_, PIECES, _>(|c| {
                let (first, len) = piece(100, c, 8);
                let (o, r) = std::mem::take(&mut rest).split_at_mut(len);
                rest = r;
                (len > 0).then_some((c, first, o))
            }));
            pair.run_shared(&|end| {
                while let Some((c, first, o)) = pieces.claim(end) {
                    hits[c].fetch_add(1, Ordering::Relaxed);
                    for (i, x) in o.iter_mut().enumerate() {
                        *x += first + i + round;
                    }
                }
            });
            for (c, h) in hits.iter().enumerate() {
                let (_, len) = piece(100, c, 8);
                assert_eq!(h.load(Ordering::Relaxed), usize::from(len > 0), "piece {c}");
            }
            assert!(out.iter().enumerate().all(|(i, &x)| x == i + round));
        }
    }

    /// A worker that has not started its half when the caller is done with its own (here: it
    /// parks after every job, and waking it takes longer than the caller's empty half) has the
    /// half taken back; every half still runs exactly once.
    #[test]
    fn a_late_worker_has_its_job_taken_back() {
        let mut pair = WorkerPair::new();
        pair.set_spin(std::time::Duration::ZERO);
        let before = pair.takeovers();
        for _ in 0..500 {
            let runs = AtomicUsize::new(0);
            Par::team(&mut pair).fork_join(
                || {
                    runs.fetch_add(1, Ordering::Relaxed);
                },
                || {},
            );
            assert_eq!(runs.load(Ordering::Relaxed), 1);
        }
        assert!(
            pair.takeovers() > before,
            "no job was taken back from a parked worker in 500 tries"
        );
        // A shared job is not run again by this thread after a take-over, and the worker
        // never runs a job it lost.
        for _ in 0..500 {
            let entries = AtomicUsize::new(0);
            pair.run_shared(&|_| {
                entries.fetch_add(1, Ordering::Relaxed);
            });
            let e = entries.load(Ordering::Relaxed);
            assert!((1..=2).contains(&e), "{e} entries");
        }
    }
}

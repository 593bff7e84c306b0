//! The clock injected into the executive.

use std::cell::Cell;

/// A monotonic clock in nanoseconds, with an absolute-deadline wait.
///
/// The executive never sleeps "for a period": it waits until an absolute time
/// (`next = previous + period`), so that wake-up errors do not accumulate.
pub trait Clock {
    /// Now, ns on this clock's monotonic time line.
    fn now_ns(&self) -> u64;
    /// Returns at or after `deadline_ns`: sleeps until `deadline_ns - spin_ns`, then spins.
    fn wait_until_ns(&self, deadline_ns: u64, spin_ns: u64);
    /// CPU time consumed by the calling thread, ns, when the clock can tell (it lets a step
    /// that took long because the machine took the CPU away be told from one that computed
    /// long). `None` by default (mock clocks).
    fn thread_cpu_ns(&self) -> Option<u64> {
        None
    }
    /// [`Clock::wait_until_ns`], telling how the wait went ([`WaitTrace`]). The default knows
    /// nothing of it.
    fn wait_traced(&self, deadline_ns: u64, spin_ns: u64) -> WaitTrace {
        self.wait_until_ns(deadline_ns, spin_ns);
        WaitTrace::default()
    }
}

/// How one wait for a tick went: what made a tick start late, when it did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WaitTrace {
    /// The sleep returned at or after the deadline itself: the timer woke the thread later
    /// than the spin margin.
    pub overslept: bool,
    /// Longest time between two clock reads of the spin, ns: the CPU was taken away or
    /// interrupted for that long while the thread spun for the tick.
    pub max_gap_ns: u64,
    /// The clock read that found the deadline passed (ns), when the clock tells: the moment
    /// the tick began. The executive and the timer floor both take their tick's start from it,
    /// so that nothing the caller touches after the wait (after a sleep of most of a period,
    /// on a VM, its first loads can miss the caches and the TLB) counts as lateness in one and
    /// not in the other; it counts in the step's time instead.
    pub woke_ns: Option<u64>,
}

impl WaitTrace {
    /// When the tick began: [`WaitTrace::woke_ns`], or `clock`'s now when the wait did not tell.
    pub fn start_ns<C: Clock + ?Sized>(&self, clock: &C) -> u64 {
        self.woke_ns.unwrap_or_else(|| clock.now_ns())
    }
}

/// `CLOCK_MONOTONIC`, the clock every process on the machine shares: a publish time taken in
/// the server compares with a receive time taken in a controller.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

/// Reads `CLOCK_MONOTONIC`, ns.
pub fn monotonic_now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the absolute `CLOCK_MONOTONIC` time `deadline_ns` (`clock_nanosleep` with
/// `TIMER_ABSTIME`, restarted after a signal).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            break;
        }
    }
}

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_now_ns()
    }
    fn thread_cpu_ns(&self) -> Option<u64> {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid, writable timespec; the clock id is a Linux constant.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        (rc == 0).then(|| ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64)
    }
    fn wait_until_ns(&self, deadline_ns: u64, spin_ns: u64) {
        self.wait_traced(deadline_ns, spin_ns);
    }
    fn wait_traced(&self, deadline_ns: u64, spin_ns: u64) -> WaitTrace {
        let wake = deadline_ns.saturating_sub(spin_ns);
        if monotonic_now_ns() < wake {
            sleep_until_ns(wake);
        }
        let mut prev = monotonic_now_ns();
        let overslept = prev >= deadline_ns && spin_ns > 0;
        let mut max_gap_ns = 0;
        while prev < deadline_ns {
            std::hint::spin_loop();
            let t = monotonic_now_ns();
            max_gap_ns = max_gap_ns.max(t.saturating_sub(prev));
            prev = t;
        }
        WaitTrace {
            overslept,
            max_gap_ns,
            woke_ns: Some(prev),
        }
    }
}

/// A clock that only moves when told: `wait_until_ns` jumps to the deadline (plus an injected
/// wake-up delay), and [`MockClock::advance_ns`] moves it by hand, e.g. from inside a test plant's
/// step to simulate compute time.
#[derive(Debug, Default)]
pub struct MockClock {
    now: Cell<u64>,
    wake_delay: Cell<u64>,
}

impl MockClock {
    pub fn new(start_ns: u64) -> Self {
        Self {
            now: Cell::new(start_ns),
            wake_delay: Cell::new(0),
        }
    }
    pub fn advance_ns(&self, dt_ns: u64) {
        self.now.set(self.now.get() + dt_ns);
    }
    /// Every later wait wakes this late.
    pub fn set_wake_delay_ns(&self, delay_ns: u64) {
        self.wake_delay.set(delay_ns);
    }
}

impl Clock for MockClock {
    fn now_ns(&self) -> u64 {
        self.now.get()
    }
    fn wait_until_ns(&self, deadline_ns: u64, spin_ns: u64) {
        self.wait_traced(deadline_ns, spin_ns);
    }
    /// An injected wake-up delay longer than the spin margin is an overslept wait.
    fn wait_traced(&self, deadline_ns: u64, spin_ns: u64) -> WaitTrace {
        let waited = self.now.get() < deadline_ns;
        if waited {
            self.now.set(deadline_ns + self.wake_delay.get());
        }
        WaitTrace {
            overslept: waited && self.wake_delay.get() > 0 && spin_ns > 0,
            max_gap_ns: 0,
            woke_ns: Some(self.now.get()),
        }
    }
}

impl<C: Clock + ?Sized> Clock for &C {
    fn now_ns(&self) -> u64 {
        (**self).now_ns()
    }
    fn wait_until_ns(&self, deadline_ns: u64, spin_ns: u64) {
        (**self).wait_until_ns(deadline_ns, spin_ns)
    }
    fn wait_traced(&self, deadline_ns: u64, spin_ns: u64) -> WaitTrace {
        (**self).wait_traced(deadline_ns, spin_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CLOCK_MONOTONIC never goes backwards (POSIX clock_gettime definition).
    #[test]
    fn monotonic_never_goes_back() {
        let c = MonotonicClock;
        let mut prev = c.now_ns();
        for _ in 0..1000 {
            let t = c.now_ns();
            assert!(t >= prev);
            prev = t;
        }
        c.wait_until_ns(prev + 100_000, 50_000);
        assert!(c.now_ns() >= prev + 100_000);
    }

    /// The wait tells when it saw the deadline pass: at or after the deadline, before the
    /// caller's next read, after a sleep and a spin as well as for a deadline already past.
    #[test]
    fn wait_tells_when_the_tick_began() {
        let c = MonotonicClock;
        for (ahead_ns, spin_ns) in [(2_000_000, 500_000), (300_000, 0), (0, 100_000)] {
            let deadline = c.now_ns() + ahead_ns;
            let w = c.wait_traced(deadline, spin_ns);
            let after = c.now_ns();
            let woke = w.woke_ns.expect("the monotonic clock tells");
            assert!(
                woke >= deadline,
                "woke {woke} before the deadline {deadline}"
            );
            assert!(woke <= after, "woke {woke} after the next read {after}");
            assert_eq!(w.start_ns(&c), woke);
        }
        // A clock whose wait does not tell: the start is now.
        struct Mute;
        impl Clock for Mute {
            fn now_ns(&self) -> u64 {
                42
            }
            fn wait_until_ns(&self, _: u64, _: u64) {}
        }
        assert_eq!(Mute.wait_traced(10, 0).start_ns(&Mute), 42);
    }

    /// The mock jumps to the deadline plus the injected delay and never back.
    #[test]
    fn mock_clock_jumps_to_deadline() {
        let c = MockClock::new(10);
        c.wait_until_ns(100, 0);
        assert_eq!(c.now_ns(), 100);
        c.set_wake_delay_ns(7);
        c.wait_until_ns(200, 0);
        assert_eq!(c.now_ns(), 207);
        c.wait_until_ns(150, 0);
        assert_eq!(c.now_ns(), 207);
    }
}

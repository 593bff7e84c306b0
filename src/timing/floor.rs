//! The machine's timer floor: empty ticks at the serving period, measuring how late the wake-up
//! is with nothing else to do. Any program on the machine sees at least this lateness, so the
//! server's own lateness is read against it. Two floors, both with the executive's wait
//! (absolute `clock_nanosleep` to `deadline - spin`, then a spin on the clock):
//!
//! - [`timer_floor`], *before serving*: a few seconds of empty ticks on the step thread itself
//!   (same CPU and policy), with the report thread running but no states published, so no
//!   controller traffic. It is short (300 ticks at 10 ms for 3 s: its p99 is its third-worst
//!   tick) and it is taken at another time than the run, so on a machine whose load changes
//!   (other jobs compiling) it can be far from what the run met.
//! - [`ConcurrentFloor`], *during serving*: a thread of its own, on the step thread's CPUs,
//!   running empty ticks at the serving period for the whole run, its deadlines half a period
//!   after the step thread's ticks, so that its spin window and the step thread's never meet.
//!   It sees the same machine load, the same controller process and report thread, at the
//!   same time and with as many ticks as the server: what any program with this wait would
//!   have seen beside the server. Whatever lateness the server has beyond it is the server's
//!   own. When its wake-up finds the step thread still working (a step longer than half a
//!   period), it does not spin (it would take the CPU from the step): that tick is counted
//!   in `skipped_busy` and not recorded, because it measures the server's step, not the
//!   machine.

use super::clock::Clock;
use super::histograms::{fixed_histogram, record_ns, Percentiles};
use super::TimingError;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

/// What the floor measurement found.
#[derive(Debug, Clone, Serialize)]
pub struct FloorReport {
    pub period_us: f64,
    pub seconds: f64,
    pub spin_us: f64,
    /// Tick start versus scheduled tick, µs.
    pub lateness_us: Percentiles,
    /// Wake-ups later than 100 µs.
    pub late_over_100us: u64,
    #[serde(skip)]
    pub histogram: Histogram<u64>,
}

/// Runs empty ticks for `seconds` at `period_ns` with the same absolute-deadline wait
/// (`next = previous + period`, sleep then spin `spin_ns`) the executive uses.
pub fn timer_floor<C: Clock>(
    clock: &C,
    period_ns: u64,
    seconds: f64,
    spin_ns: u64,
    highest_ns: u64,
) -> Result<FloorReport, TimingError> {
    let mut h = fixed_histogram(highest_ns)?;
    let period_ns = period_ns.max(1);
    let ticks = ((seconds * 1e9) / period_ns as f64).ceil() as u64;
    let mut late_over_100us = 0;
    let mut next = clock.now_ns() + period_ns;
    for _ in 0..ticks {
        let start = clock.wait_traced(next, spin_ns).start_ns(clock);
        record_lateness(&mut h, start.saturating_sub(next), &mut late_over_100us);
        next = following_tick(next, period_ns, clock.now_ns());
    }
    Ok(FloorReport {
        period_us: period_ns as f64 / 1000.0,
        seconds,
        spin_us: spin_ns as f64 / 1000.0,
        lateness_us: Percentiles::of(&h),
        late_over_100us,
        histogram: h,
    })
}

/// What the floor measured during serving found.
#[derive(Debug, Clone, Serialize)]
pub struct ConcurrentFloorReport {
    pub period_us: f64,
    pub spin_us: f64,
    /// Its deadlines after the step thread's ticks, µs.
    pub offset_us: f64,
    /// Tick start versus scheduled tick, µs.
    pub lateness_us: Percentiles,
    pub late_over_100us: u64,
    /// Ticks not measured because the step thread was still working at the wake-up.
    pub skipped_busy: u64,
    /// CPUs the floor thread ran on, as granted.
    pub cpu_affinity: Vec<usize>,
    #[serde(skip)]
    pub histogram: Histogram<u64>,
}

/// The floor measured during serving (see the module docs): a thread started before the run
/// and stopped after it.
pub struct ConcurrentFloor {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<ConcurrentFloorReport>>,
}

impl ConcurrentFloor {
    /// Starts the floor thread on `cpus` (empty: anywhere), with deadlines at
    /// `origin_ns + period_ns / 2 + k · period_ns`, the same wait as the step thread
    /// (`spin_ns`), and `busy` the step thread's work flag. Refused (`None`) when the two spin
    /// windows could meet (`2 · spin_ns ≥ period_ns`). The histogram is made here, before the
    /// thread starts, so the thread never allocates.
    #[allow(clippy::too_many_arguments)]
    pub fn spawn<C: Clock + Send + 'static>(
        clock: C,
        origin_ns: u64,
        period_ns: u64,
        spin_ns: u64,
        highest_ns: u64,
        cpus: Vec<usize>,
        busy: Arc<AtomicBool>,
    ) -> Result<Option<Self>, TimingError> {
        if period_ns == 0 || spin_ns.saturating_mul(2) >= period_ns {
            return Ok(None);
        }
        let mut h = fixed_histogram(highest_ns)?;
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = stop.clone();
        let offset_ns = period_ns / 2;
        let handle = std::thread::Builder::new()
            .name("aeroplant-floor".into())
            .spawn(move || {
                let _ = super::env::set_thread_affinity(&cpus);
                let cpu_affinity = super::env::current_affinity();
                let (mut late_over_100us, mut skipped_busy) = (0u64, 0u64);
                let mut next = origin_ns + offset_ns;
                let now = clock.now_ns();
                if now > next {
                    next += (now - next).div_ceil(period_ns) * period_ns;
                }
                while !stop2.load(Ordering::Relaxed) {
                    // The executive's wait, with a look at the step thread between the sleep
                    // and the spin.
                    clock.wait_until_ns(next.saturating_sub(spin_ns), 0);
                    if busy.load(Ordering::Relaxed) {
                        skipped_busy += 1;
                    } else {
                        // Past `next - spin_ns` already: no sleep, only the spin.
                        let start = clock.wait_traced(next, spin_ns).start_ns(&clock);
                        let late = start.saturating_sub(next);
                        record_lateness(&mut h, late, &mut late_over_100us);
                    }
                    next = following_tick(next, period_ns, clock.now_ns());
                }
                ConcurrentFloorReport {
                    period_us: period_ns as f64 / 1000.0,
                    spin_us: spin_ns as f64 / 1000.0,
                    offset_us: offset_ns as f64 / 1000.0,
                    lateness_us: Percentiles::of(&h),
                    late_over_100us,
                    skipped_busy,
                    cpu_affinity,
                    histogram: h,
                }
            })
            .map_err(|source| TimingError::Thread { source })?;
        Ok(Some(Self {
            stop,
            handle: Some(handle),
        }))
    }

    /// Stops the thread (within a period) and returns what it measured.
    pub fn finish(mut self) -> Option<ConcurrentFloorReport> {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.take().and_then(|h| h.join().ok())
    }
}

impl Drop for ConcurrentFloor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Records one tick's lateness and counts it when over 100 µs.
fn record_lateness(h: &mut Histogram<u64>, late_ns: u64, over_100us: &mut u64) {
    record_ns(h, late_ns);
    if late_ns > 100_000 {
        *over_100us += 1;
    }
}

/// The tick after `next`: a wake-up more than a period late skips the ticks it missed, as the
/// executive's `skip` policy does, so that one stall is counted once.
fn following_tick(next: u64, period_ns: u64, now_ns: u64) -> u64 {
    let next = next + period_ns;
    if now_ns > next {
        next + (now_ns - next).div_ceil(period_ns) * period_ns
    } else {
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::timing::MockClock;

    /// A mock clock that always wakes 30 µs late gives exactly 30 µs at every percentile,
    /// one sample per tick (1 s at 1 ms = 1000 ticks).
    #[test]
    fn mock_floor_is_the_injected_delay() {
        let c = MockClock::new(0);
        c.set_wake_delay_ns(30_000);
        let r = timer_floor(&c, 1_000_000, 1.0, 0, 1_000_000_000).unwrap();
        assert_eq!(r.lateness_us.count, 1000);
        assert!(
            (r.lateness_us.p50 - 30.0).abs() < 0.05,
            "{:?}",
            r.lateness_us
        );
        assert!(
            (r.lateness_us.max - 30.0).abs() < 0.05,
            "{:?}",
            r.lateness_us
        );
        assert_eq!(r.late_over_100us, 0);
    }

    /// The floor during serving records a tick only when the step thread is waiting: with the
    /// work flag always clear, every wake-up is measured (one per period, none skipped); with
    /// it always set, none is and every one is counted as skipped (module docs). Only counts
    /// are asserted, never times.
    #[test]
    fn concurrent_floor_respects_the_busy_flag() {
        use crate::timing::MonotonicClock;
        let run = |busy: bool| {
            let origin = MonotonicClock.now_ns();
            let f = ConcurrentFloor::spawn(
                MonotonicClock,
                origin,
                2_000_000,
                200_000,
                1_000_000_000,
                Vec::new(),
                Arc::new(AtomicBool::new(busy)),
            )
            .unwrap()
            .expect("spin fits in half a period");
            std::thread::sleep(std::time::Duration::from_millis(60));
            f.finish().unwrap()
        };
        let idle = run(false);
        assert!(idle.lateness_us.count >= 5, "{:?}", idle.lateness_us);
        assert_eq!(idle.skipped_busy, 0);
        assert_eq!(idle.offset_us, 1000.0);
        let busy = run(true);
        assert_eq!(busy.lateness_us.count, 0);
        assert!(busy.skipped_busy >= 5, "{}", busy.skipped_busy);
    }

    /// Two spin windows of half a period or more would overlap: refused.
    #[test]
    fn concurrent_floor_refuses_overlapping_spins() {
        let f = ConcurrentFloor::spawn(
            crate::timing::MonotonicClock,
            0,
            1_000_000,
            500_000,
            1_000_000_000,
            Vec::new(),
            Arc::new(AtomicBool::new(false)),
        )
        .unwrap();
        assert!(f.is_none());
    }
}

/// What a busy loop sees of the machine: every gap between two consecutive reads of the
/// monotonic clock longer than a threshold, split by what the thread's own CPU-time clock
/// (`CLOCK_THREAD_CPUTIME_ID`) did during it, so that a pause can be told apart by its cause.
///
/// - **Descheduled**: the thread's CPU time advanced by less than half the gap: the kernel ran
///   something else (another task, an interrupt handler charged elsewhere). Placement, memory
///   locking and real-time priority act on these.
/// - **Charged stalls**: the thread's CPU time advanced by at least 90% of the gap: for the
///   guest kernel the thread was running all along, yet it made no progress. On a virtual
///   machine this is the host stopping the vCPU without reporting it as steal time; nothing
///   inside the guest can prevent it, and a step it hits shows as a long step with a long CPU
///   time, exactly like a step that did too much work. Such stalls can hit several vCPUs at
///   once, so probing each CPU (`taskset`) tells whether moving the step thread would help.
/// - The rest (between half and 90%) are counted in `gaps` only.
#[derive(Debug, Clone, Serialize)]
pub struct BusyProbe {
    pub seconds: f64,
    pub threshold_us: f64,
    /// Loop iterations (clock read pairs) per second.
    pub reads_per_s: f64,
    pub gaps: u64,
    pub max_gap_us: f64,
    pub descheduled: u64,
    pub descheduled_max_us: f64,
    pub charged: u64,
    pub charged_max_us: f64,
    pub charged_total_us: f64,
}

fn clock_ns(id: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec for the call to write.
    unsafe { libc::clock_gettime(id, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Spins for `seconds` on the calling thread, reading the monotonic clock and the thread's
/// CPU-time clock, and classifies every gap longer than `threshold_ns` ([`BusyProbe`]). Takes a
/// whole CPU for that long: pin the caller (or `taskset`) to the CPU to examine.
pub fn busy_probe(seconds: f64, threshold_ns: u64) -> BusyProbe {
    let duration_ns = (seconds.max(0.0) * 1e9) as u64;
    let t0 = clock_ns(libc::CLOCK_MONOTONIC);
    let (mut last, mut last_cpu) = (t0, clock_ns(libc::CLOCK_THREAD_CPUTIME_ID));
    let mut p = BusyProbe {
        seconds,
        threshold_us: threshold_ns as f64 / 1e3,
        reads_per_s: 0.0,
        gaps: 0,
        max_gap_us: 0.0,
        descheduled: 0,
        descheduled_max_us: 0.0,
        charged: 0,
        charged_max_us: 0.0,
        charged_total_us: 0.0,
    };
    let mut reads = 0u64;
    loop {
        let t = clock_ns(libc::CLOCK_MONOTONIC);
        let cpu = clock_ns(libc::CLOCK_THREAD_CPUTIME_ID);
        reads += 1;
        let gap = t.saturating_sub(last);
        if gap > threshold_ns {
            let ran = cpu.saturating_sub(last_cpu) as f64;
            let (gap_f, gap_us) = (gap as f64, gap as f64 / 1e3);
            p.gaps += 1;
            p.max_gap_us = p.max_gap_us.max(gap_us);
            if ran < 0.5 * gap_f {
                p.descheduled += 1;
                p.descheduled_max_us = p.descheduled_max_us.max(gap_us);
            } else if ran >= 0.9 * gap_f {
                p.charged += 1;
                p.charged_max_us = p.charged_max_us.max(gap_us);
                p.charged_total_us += gap_us;
            }
        }
        last = t;
        last_cpu = cpu;
        if t.saturating_sub(t0) >= duration_ns {
            break;
        }
    }
    let elapsed_s = (last.saturating_sub(t0)) as f64 / 1e9;
    p.reads_per_s = if elapsed_s > 0.0 {
        reads as f64 / elapsed_s
    } else {
        0.0
    };
    p
}

//! The machine's timer floor: empty ticks at the serving period, measuring how late the wake-up
//! is with nothing else to do. Any program on this machine sees at least this lateness, so the
//! server's own lateness is read against it.

use super::clock::Clock;
use super::histograms::{fixed_histogram, record_ns, Percentiles};
use super::TimingError;
use hdrhistogram::Histogram;
use serde::Serialize;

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
        clock.wait_until_ns(next, spin_ns);
        let late = clock.now_ns().saturating_sub(next);
        record_ns(&mut h, late);
        if late > 100_000 {
            late_over_100us += 1;
        }
        next += period_ns;
        // A wake-up more than a period late skips the ticks it missed, as the executive's
        // `skip` policy does, so that one stall is counted once.
        let now = clock.now_ns();
        if now > next {
            next += (now - next).div_ceil(period_ns) * period_ns;
        }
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
}

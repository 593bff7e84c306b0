//! Latency recorders: hdrhistogram with fixed bounds, created once at start-up.
//!
//! Every value is recorded in nanoseconds with 3 significant figures between 1 ns and the
//! configured upper bound; a larger value saturates at the bound (counted as the bound), so a
//! record never resizes, never allocates and never fails. Reports are in microseconds.

use super::TimingError;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::fmt::Write as _;

/// Builds one fixed-bound histogram (1 ns ..= `highest_ns`, 3 significant figures).
pub fn fixed_histogram(highest_ns: u64) -> Result<Histogram<u64>, TimingError> {
    let mut h = Histogram::<u64>::new_with_bounds(1, highest_ns.max(2), 3).map_err(|source| {
        TimingError::Histogram {
            highest: highest_ns,
            source,
        }
    })?;
    h.auto(false);
    Ok(h)
}

/// Records `value_ns` clamped into the histogram's range (no allocation, cannot fail).
#[inline]
pub fn record_ns(h: &mut Histogram<u64>, value_ns: u64) {
    h.saturating_record(value_ns.max(1));
}

/// Records `value_ns` corrected for coordinated omission: when a tick starts `k` periods late,
/// the ticks that should have started meanwhile are counted too, at `value - period`,
/// `value - 2 period`, … (hdrhistogram's `record_correct`, after Tene's "How NOT to measure
/// latency"). Clamped into range; no allocation.
#[inline]
pub fn record_corrected_ns(h: &mut Histogram<u64>, value_ns: u64, period_ns: u64) {
    let v = value_ns.clamp(1, h.high());
    // In range by construction, so this cannot fail.
    let _ = h.record_correct(v, period_ns.max(1));
}

/// The percentile table of one histogram, µs (or of a set of samples, in their unit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Percentiles {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p99_9: f64,
    pub max: f64,
    pub count: u64,
}

impl Percentiles {
    /// Reads the table off a histogram recorded in ns.
    pub fn of(h: &Histogram<u64>) -> Self {
        if h.is_empty() {
            return Self::default();
        }
        let us = |ns: u64| ns as f64 / 1000.0;
        Self {
            p50: us(h.value_at_quantile(0.5)),
            p90: us(h.value_at_quantile(0.9)),
            p99: us(h.value_at_quantile(0.99)),
            p99_9: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
            count: h.len(),
        }
    }

    /// The table of a set of timed samples, in the samples' own unit (e.g. ms): each
    /// percentile is the nearest-rank sample, the one at index `round((n - 1) · q)` once
    /// sorted, and `max` the largest. Sorts `samples` in place; an empty set gives zeros.
    /// For the offline tools (calibration, benches), which keep every sample.
    pub fn of_samples(samples: &mut [f64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        samples.sort_by(f64::total_cmp);
        let q = |p: f64| samples[(((samples.len() - 1) as f64) * p).round() as usize];
        Self {
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            p99_9: q(0.999),
            max: samples[samples.len() - 1],
            count: samples.len() as u64,
        }
    }
}

/// Index of each recorder in [`Recorders`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Whole step: inputs, plant step, state fill and publish.
    Step,
    AeroSolve,
    Wake,
    Structure,
    Publish,
    /// Tick start (the wait's clock read that saw the deadline pass,
    /// [`crate::timing::WaitTrace::woke_ns`]) versus scheduled tick.
    Lateness,
    /// Lateness corrected for coordinated omission.
    LatenessCorrected,
    /// Longest pause in the spin before each tick (realtime): how long the machine took the
    /// CPU away, or interrupted it, while the loop waited ([`crate::timing::WaitTrace`]).
    SpinGap,
    /// State published to the matching input, ended by the controller's send stamp on the
    /// shared CLOCK_MONOTONIC (the receive time when the stamp is implausible).
    RoundTrip,
}

impl Metric {
    pub const ALL: [Metric; 9] = [
        Metric::Step,
        Metric::AeroSolve,
        Metric::Wake,
        Metric::Structure,
        Metric::Publish,
        Metric::Lateness,
        Metric::LatenessCorrected,
        Metric::SpinGap,
        Metric::RoundTrip,
    ];
    /// The report key (`step_us`, …).
    pub fn key(self) -> &'static str {
        match self {
            Metric::Step => "step_us",
            Metric::AeroSolve => "aero_solve_us",
            Metric::Wake => "wake_us",
            Metric::Structure => "structure_us",
            Metric::Publish => "publish_us",
            Metric::Lateness => "lateness_us",
            Metric::LatenessCorrected => "lateness_corrected_us",
            Metric::SpinGap => "spin_gap_us",
            Metric::RoundTrip => "round_trip_us",
        }
    }
}

/// Every recorder of the server, built once with fixed bounds.
#[derive(Debug, Clone)]
pub struct Recorders {
    hist: [Histogram<u64>; Metric::ALL.len()],
}

impl Recorders {
    pub fn new(highest_ns: u64) -> Result<Self, TimingError> {
        let h = fixed_histogram(highest_ns)?;
        Ok(Self {
            hist: std::array::from_fn(|_| h.clone()),
        })
    }
    #[inline]
    pub fn record(&mut self, m: Metric, value_ns: u64) {
        record_ns(&mut self.hist[m as usize], value_ns);
    }
    #[inline]
    pub fn record_corrected(&mut self, m: Metric, value_ns: u64, period_ns: u64) {
        record_corrected_ns(&mut self.hist[m as usize], value_ns, period_ns);
    }
    pub fn get(&self, m: Metric) -> &Histogram<u64> {
        &self.hist[m as usize]
    }
    pub fn percentiles(&self, m: Metric) -> Percentiles {
        Percentiles::of(self.get(m))
    }
}

/// The histogram as an HdrHistogram percentile-distribution text (`.hgrm`), values in µs
/// (the format HdrHistogram's plotter reads: Value, Percentile, TotalCount, 1/(1-Percentile)).
pub fn hgrm_text(h: &Histogram<u64>) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    if h.is_empty() {
        let _ = writeln!(
            out,
            "#[Mean    = 0, StdDeviation = 0]\n#[Max     = 0, Total count = 0]"
        );
        return out;
    }
    let mut total = 0u64;
    for v in h.iter_quantiles(5) {
        total += v.count_since_last_iteration();
        let q = v.quantile_iterated_to();
        let value_us = h.highest_equivalent(v.value_iterated_to()) as f64 / 1000.0;
        if q < 1.0 {
            let _ = writeln!(
                out,
                "{value_us:>12.3} {q:>14.12} {total:>10} {:>14.2}",
                1.0 / (1.0 - q)
            );
        } else {
            let _ = writeln!(out, "{value_us:>12.3} {q:>14.12} {total:>10}");
        }
    }
    let _ = writeln!(
        out,
        "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]",
        h.mean() / 1000.0,
        h.stdev() / 1000.0
    );
    let _ = writeln!(
        out,
        "#[Max     = {:>12.3}, Total count    = {:>12}]",
        h.max() as f64 / 1000.0,
        h.len()
    );
    let _ = writeln!(
        out,
        "#[Buckets = {:>12}, SubBuckets     = {:>12}]",
        h.buckets(),
        h.distinct_values()
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1..=1000 µs uniformly: p50 = 500 µs, p99 = 990 µs, max = 1000 µs within the 3-significant-
    /// figure resolution (hdrhistogram's value-equivalence, 0.1%).
    #[test]
    fn uniform_percentiles() {
        let mut r = Recorders::new(10_000_000_000).unwrap();
        for i in 1..=1000u64 {
            r.record(Metric::Step, i * 1000);
        }
        let p = r.percentiles(Metric::Step);
        assert_eq!(p.count, 1000);
        assert!((p.p50 - 500.0).abs() <= 0.5, "{p:?}");
        assert!((p.p99 - 990.0).abs() <= 1.0, "{p:?}");
        assert!((p.max - 1000.0).abs() <= 1.0, "{p:?}");
    }

    /// Coordinated-omission correction: one 10-period stall at period 1 ms adds the 9 ticks it
    /// hid, at 9, 8, …, 1 ms (Tene; hdrhistogram `record_correct` docs).
    #[test]
    fn coordinated_omission_adds_hidden_ticks() {
        let mut r = Recorders::new(10_000_000_000).unwrap();
        r.record_corrected(Metric::LatenessCorrected, 10_000_000, 1_000_000);
        assert_eq!(r.get(Metric::LatenessCorrected).len(), 10);
        let p = r.percentiles(Metric::LatenessCorrected);
        assert!((p.p50 - 5000.0).abs() < 10.0, "{p:?}");
    }

    /// Samples 1..=1000 in any order: the nearest-rank percentiles are the samples at index
    /// round(999 q) once sorted (p50 = 501, p90 = 900, p99 = 990, p99.9 = 999), max 1000;
    /// no samples give zeros.
    #[test]
    fn sample_percentiles_are_nearest_rank() {
        let mut v: Vec<f64> = (1..=1000).rev().map(f64::from).collect();
        let p = Percentiles::of_samples(&mut v);
        assert_eq!(
            (p.p50, p.p90, p.p99, p.p99_9, p.max, p.count),
            (501.0, 900.0, 990.0, 999.0, 1000.0, 1000)
        );
        assert_eq!(Percentiles::of_samples(&mut []), Percentiles::default());
    }

    /// Out-of-range values saturate at the bound instead of failing or resizing.
    #[test]
    fn saturates_without_resizing() {
        let mut r = Recorders::new(1_000_000).unwrap();
        r.record(Metric::Step, u64::MAX / 2);
        let p = r.percentiles(Metric::Step);
        assert_eq!(p.count, 1);
        assert!(p.max <= 1001.0 && p.max >= 999.0, "{p:?}");
        assert!(hgrm_text(r.get(Metric::Step)).contains("Total count"));
    }
}

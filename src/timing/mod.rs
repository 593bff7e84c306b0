//! Clocks, latency histograms, the machine's timer floor and the environment record.
//!
//! - [`clock`]: the monotonic clock the executive is given ([`Clock`]); [`MonotonicClock`] reads
//!   `CLOCK_MONOTONIC` (the same clock in every process, so publish times compare across
//!   processes), [`MockClock`] is advanced by hand in tests.
//! - [`histograms`]: [`Recorders`], hdrhistogram recorders built once with fixed bounds that record
//!   without allocating, and [`Percentiles`] (p50, p90, p99, p99.9, max, count).
//! - [`floor`]: the timer floor, empty ticks at the serving period measuring wake-up lateness,
//!   before serving ([`timer_floor`]) and during serving on a thread of its own ([`ConcurrentFloor`]).
//! - [`env`](mod@self::env): kernel, real-time patch, scheduling policy, CPU affinity and memory locking actually
//!   granted.
//! - [`writer`]: the report thread; everything written to files goes through its crossbeam channel,
//!   never from the step thread.

pub mod clock;
pub mod cpu;
pub mod env;
pub mod floor;
pub mod histograms;
pub mod speed;
pub mod writer;

pub use clock::{Clock, MockClock, MonotonicClock, WaitTrace};
pub use cpu::CpuInfo;
pub use env::Environment;
pub use floor::{timer_floor, ConcurrentFloor, ConcurrentFloorReport, FloorReport};
pub use histograms::{Percentiles, Recorders};
pub use speed::{CpuSpeedProbe, SpeedGauge};

/// Errors of the timing area.
#[derive(Debug, thiserror::Error)]
pub enum TimingError {
    /// A histogram could not be created with the requested bounds.
    #[error(
        "cannot create a histogram with bounds 1..={highest} and 3 significant figures: {source}"
    )]
    Histogram {
        highest: u64,
        #[source]
        source: hdrhistogram::CreationError,
    },
    /// A measuring thread could not be started.
    #[error("cannot start a timing thread: {source}")]
    Thread {
        #[source]
        source: std::io::Error,
    },
    /// A report file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
}

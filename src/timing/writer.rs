//! The report thread. The step thread only `try_send`s fixed-size values (or moves preallocated
//! histograms) through bounded crossbeam channels, which never allocate and never block; this
//! thread does the formatting, the printing and the file writing.
//!
//! When it has CPUs of its own (pinned to helper CPUs the step thread does not use), the thread
//! polls its channel ([`POLL_INTERVAL`]) instead of blocking on it: a blocked receiver makes
//! the step thread's `try_send` a `futex` wake-up system call plus a rescheduling IPI to the
//! CPU the report thread sleeps on, while with a poller that never parks on the channel
//! crossbeam's sender finds no waiter and the send is a few atomic operations. Unpinned, it
//! blocks instead: a poller's own wake-ups (200 a second, at any phase of the period) could then
//! land on the step thread's CPU inside its spin window and take the CPU from it, which is worse
//! than one wake-up per status interval sent right after a step, when the next tick is most of
//! a period away.

use super::TimingError;
use crossbeam::channel::{bounded, Receiver, Sender, TrySendError};
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use std::io::Write;
use std::path::PathBuf;
use std::thread::JoinHandle;
use std::time::Duration;

/// How often the report thread looks at its channel: status lines come once per status
/// interval (≥ 10 ms), so 5 ms adds no visible delay and costs a wake-up 200 times a second
/// on a helper CPU.
pub const POLL_INTERVAL: Duration = Duration::from_millis(5);

/// The once-a-second status, a plain value.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StatusLine {
    pub sim_time_s: f64,
    /// Simulated time over wall time since the first step.
    pub achieved_rtf: f64,
    pub steps: u64,
    pub overruns: u64,
    pub compute_overruns: u64,
    pub p99_step_us: f64,
    pub controllers_connected: u32,
    pub inputs_rejected: u64,
}

impl StatusLine {
    pub fn text(&self) -> String {
        format!(
            "t={:9.3} s  rtf {:5.2}  steps {:8}  overruns {} (compute {})  p99 step {:8.1} µs  controllers {}  rejected {}",
            self.sim_time_s,
            self.achieved_rtf,
            self.steps,
            self.overruns,
            self.compute_overruns,
            self.p99_step_us,
            self.controllers_connected,
            self.inputs_rejected
        )
    }
}

/// One interval histogram on its way to the log; sent back empty for reuse.
#[derive(Debug)]
pub struct Interval {
    pub tag: &'static str,
    pub start_s: f64,
    pub duration_s: f64,
    pub hist: Box<Histogram<u64>>,
}

enum Msg {
    Status(StatusLine),
    Interval(Interval),
    File(PathBuf, String),
}

/// Handle of the report thread, held by the executive's owner.
pub struct ReportWriter {
    tx: Sender<Msg>,
    spare_rx: Receiver<Box<Histogram<u64>>>,
    handle: Option<JoinHandle<Result<(), TimingError>>>,
    dropped: u64,
    affinity: Vec<usize>,
    affinity_refused: Option<String>,
}

impl ReportWriter {
    /// Starts the thread. `interval_log`: where to write the HdrHistogram interval log, if
    /// asked; `spares` empty histograms are handed back and forth for it; `cpus`: the CPUs the
    /// thread restricts itself to (empty: where it was started); `poll`: poll the channel
    /// instead of blocking on it (see the module docs). Returns once the thread runs and has
    /// read back the affinity it was granted ([`Self::affinity`]).
    pub fn spawn(
        print_status: bool,
        interval_log: Option<PathBuf>,
        spares: Vec<Box<Histogram<u64>>>,
        cpus: &[usize],
        poll: bool,
    ) -> Self {
        let (tx, rx) = bounded::<Msg>(64);
        let (spare_tx, spare_rx) = bounded::<Box<Histogram<u64>>>(spares.len().max(1));
        for s in spares {
            let _ = spare_tx.try_send(s);
        }
        let (ready_tx, ready_rx) = bounded::<(Vec<usize>, Option<String>)>(1);
        let cpus = cpus.to_vec();
        let handle = std::thread::Builder::new()
            .name("aeroplant-report".into())
            .spawn(move || {
                let refused = super::env::set_thread_affinity(&cpus).err();
                let _ = ready_tx.send((super::env::current_affinity(), refused));
                run(rx, spare_tx, print_status, interval_log, poll)
            })
            .expect("spawning the report thread");
        let (affinity, affinity_refused) = ready_rx
            .recv()
            .unwrap_or_else(|_| (Vec::new(), Some("report thread ended at start".into())));
        Self {
            tx,
            spare_rx,
            handle: Some(handle),
            dropped: 0,
            affinity,
            affinity_refused,
        }
    }

    /// CPUs the report thread may run on, as granted.
    pub fn affinity(&self) -> &[usize] {
        &self.affinity
    }

    /// The refused CPU request of the report thread, in words.
    pub fn affinity_refused(&self) -> Option<&str> {
        self.affinity_refused.as_deref()
    }

    /// Step path: hands over the status line; drops it (counted) if the thread is behind.
    pub fn status(&mut self, line: StatusLine) {
        if let Err(TrySendError::Full(_)) = self.tx.try_send(Msg::Status(line)) {
            self.dropped += 1;
        }
    }

    /// Step path: takes an empty histogram for the next interval, if one is back.
    pub fn take_spare(&self) -> Option<Box<Histogram<u64>>> {
        self.spare_rx.try_recv().ok()
    }

    /// Step path: sends a filled interval histogram to the log.
    pub fn interval(&mut self, iv: Interval) {
        if self.tx.try_send(Msg::Interval(iv)).is_err() {
            self.dropped += 1;
        }
    }

    /// Off the step path: writes a whole file (blocks until queued).
    pub fn file(&self, path: PathBuf, text: String) {
        let _ = self.tx.send(Msg::File(path, text));
    }

    /// Messages dropped because the thread was behind.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Flushes everything and joins the thread.
    pub fn finish(mut self) -> Result<(), TimingError> {
        let handle = self.handle.take();
        drop(self);
        match handle {
            Some(h) => h.join().unwrap_or(Ok(())),
            None => Ok(()),
        }
    }
}

fn run(
    rx: Receiver<Msg>,
    spare_tx: Sender<Box<Histogram<u64>>>,
    print_status: bool,
    interval_log: Option<PathBuf>,
    poll: bool,
) -> Result<(), TimingError> {
    let mut log_file = match &interval_log {
        Some(p) => Some(std::fs::File::create(p).map_err(|source| TimingError::Io {
            path: p.clone(),
            source,
        })?),
        None => None,
    };
    let mut serializer = V2DeflateSerializer::new();
    let mut sink = Vec::<u8>::new();
    let mut log = match log_file.as_mut() {
        Some(_) => {
            let mut b = IntervalLogWriterBuilder::new();
            b.add_comment("aeroplant interval log, values in ns");
            b.with_max_value_divisor(1000.0);
            Some(
                b.begin_log_with(&mut sink, &mut serializer)
                    .map_err(|source| TimingError::Io {
                        path: interval_log.clone().unwrap_or_default(),
                        source,
                    })?,
            )
        }
        None => None,
    };
    let mut first_error: Option<TimingError> = None;
    loop {
        let msg = if poll {
            // Never park on the channel (see the module docs).
            match rx.try_recv() {
                Ok(m) => m,
                Err(crossbeam::channel::TryRecvError::Empty) => {
                    std::thread::sleep(POLL_INTERVAL);
                    continue;
                }
                Err(crossbeam::channel::TryRecvError::Disconnected) => break,
            }
        } else {
            match rx.recv() {
                Ok(m) => m,
                Err(_) => break,
            }
        };
        match msg {
            Msg::Status(s) => {
                if print_status {
                    eprintln!("{}", s.text());
                }
            }
            Msg::Interval(mut iv) => {
                if let Some(l) = log.as_mut() {
                    let _ = l.write_histogram(
                        &iv.hist,
                        std::time::Duration::from_secs_f64(iv.start_s.max(0.0)),
                        std::time::Duration::from_secs_f64(iv.duration_s.max(0.0)),
                        Tag::new(iv.tag),
                    );
                }
                iv.hist.reset();
                let _ = spare_tx.try_send(iv.hist);
            }
            Msg::File(path, text) => {
                if let Err(source) = std::fs::write(&path, text) {
                    first_error.get_or_insert(TimingError::Io { path, source });
                }
            }
        }
    }
    drop(log);
    if let (Some(f), Some(p)) = (log_file.as_mut(), interval_log) {
        if let Err(source) = f.write_all(&sink) {
            first_error.get_or_insert(TimingError::Io { path: p, source });
        }
    }
    match first_error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::timing::histograms::{fixed_histogram, record_ns};

    /// The report thread, polling or blocking, delivers every message: 20 interval histograms all reach the
    /// HdrHistogram interval log (one `Tag=` line each, the log format of HdrHistogram's
    /// `HistogramLogWriter`) and every spare comes back; 5 files are all written; nothing is
    /// dropped. The thread pinned to one allowed CPU reports exactly that CPU.
    #[test]
    fn report_thread_delivers_every_record() {
        delivers_every_record(true);
        delivers_every_record(false);
    }

    fn delivers_every_record(poll: bool) {
        let dir =
            std::env::temp_dir().join(format!("aeroplant-writer-{}-{poll}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("intervals.hlog");
        let spares = (0..2)
            .map(|_| Box::new(fixed_histogram(1_000_000_000).unwrap()))
            .collect();
        let cpu = *crate::timing::env::current_affinity().last().unwrap();
        let mut w = ReportWriter::spawn(false, Some(log.clone()), spares, &[cpu], poll);
        assert_eq!(w.affinity(), &[cpu]);
        assert!(w.affinity_refused().is_none());
        for k in 0..20u64 {
            let mut h = loop {
                if let Some(h) = w.take_spare() {
                    break h;
                }
                std::thread::sleep(Duration::from_millis(1));
            };
            record_ns(&mut h, 1000 + k);
            w.status(StatusLine::default());
            w.interval(Interval {
                tag: "step",
                start_s: k as f64,
                duration_s: 1.0,
                hist: h,
            });
        }
        for k in 0..5 {
            w.file(dir.join(format!("f{k}.txt")), format!("{k}"));
        }
        assert_eq!(w.dropped(), 0);
        w.finish().unwrap();
        let text = std::fs::read_to_string(&log).unwrap();
        assert_eq!(text.matches("Tag=step").count(), 20, "{text}");
        for k in 0..5 {
            assert_eq!(
                std::fs::read_to_string(dir.join(format!("f{k}.txt"))).unwrap(),
                format!("{k}")
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

//! A CPU speedometer: how fast this vCPU runs right now against its best measured speed.
//!
//! On a virtual machine the host can run a vCPU slower for seconds or minutes (time-sliced with
//! other guests, or clocked down) without telling the guest: no steal time, and the thread's
//! CPU clock runs on. A step that overruns then looks like one that had too much work. The
//! probe is a fixed block of vector multiply-adds (no memory traffic, so caches and the
//! plant's data do not change its time): timed when the CPU is at
//! its best (the minimum over a calibration), its time at any later moment gives the speed the
//! machine grants the thread then. The executive runs it after an overrun only, so it costs
//! nothing on a step that kept its deadline. The probe loads the vector units as the plant's
//! kernels do, rather than timing a latency-bound scalar chain: a step can slow while the
//! clock keeps its rate, when a shared resource such as the vector units is taken (a busy
//! sibling hyperthread on the host), and only a probe that uses that resource sees it.
//!
//! Why it matters: a step that overran while a fixed-work stage (the structure, the same work
//! each step) also ran slow was slowed by the machine, not by more work; the speed reading
//! tells the executive which of the two it was.

use std::time::Instant;

/// Something that tells the executive the current speed of the CPU as a fraction of its best.
pub trait SpeedGauge: Send + Sync + std::fmt::Debug {
    /// Current speed / best speed (1 = full speed; `None` when it cannot tell).
    fn speed(&self) -> Option<f64>;
}

/// Rounds of the probe's multiply-add block: long enough for a steady time, short next to a
/// step (the calibrated time is `environment.speed_probe_best_us` in the server's report).
pub const PROBE_ITERATIONS: u32 = 4_000;

/// The fixed probe ([`SpeedGauge`]) with its calibrated best time.
#[derive(Debug, Clone, Copy)]
pub struct CpuSpeedProbe {
    best_ns: u64,
}

/// One probe: [`PROBE_ITERATIONS`] rounds of eight independent vector multiply-add chains at
/// the dispatched instruction level (enough chains to fill the FMA pipelines, so the probe is
/// bound by the vector units' throughput, as the plant's kernels are: a sibling hyperthread on
/// the host that takes them slows it like it slows the step).
fn probe_ns() -> u64 {
    struct Op;
    impl pulp::WithSimd for Op {
        type Output = f64;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) -> f64 {
            let a = simd.splat_f64s(std::hint::black_box(0.999_999_9));
            let b = simd.splat_f64s(std::hint::black_box(1e-7));
            let mut acc = [simd.splat_f64s(std::hint::black_box(1.0)); 8];
            for _ in 0..PROBE_ITERATIONS {
                for x in &mut acc {
                    *x = simd.mul_add_f64s(*x, a, b);
                }
            }
            let mut t = simd.splat_f64s(0.0);
            for x in acc {
                t = simd.add_f64s(t, x);
            }
            simd.reduce_sum_f64s(t)
        }
    }
    let arch = pulp::Arch::new();
    let t0 = Instant::now();
    std::hint::black_box(arch.dispatch(Op));
    t0.elapsed().as_nanos() as u64
}

impl CpuSpeedProbe {
    /// Calibrates on the calling thread: the fastest of `rounds` probes (the CPU at its best).
    /// Run it on the thread (and CPU) that will use the gauge.
    pub fn calibrate(rounds: usize) -> Self {
        let best_ns = (0..rounds.max(1))
            .map(|_| probe_ns())
            .min()
            .unwrap_or(1)
            .max(1);
        Self { best_ns }
    }

    /// The calibrated best time of one probe, ns.
    pub fn best_ns(&self) -> u64 {
        self.best_ns
    }
}

impl SpeedGauge for CpuSpeedProbe {
    fn speed(&self) -> Option<f64> {
        let t = probe_ns();
        (t > 0).then(|| (self.best_ns as f64 / t as f64).min(1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On an idle CPU the probe reads close to full speed right after calibrating, and never
    /// above 1.
    #[test]
    fn reads_full_speed_after_calibration() {
        let p = CpuSpeedProbe::calibrate(50);
        assert!(p.best_ns() > 0);
        let best = (0..20).filter_map(|_| p.speed()).fold(0.0, f64::max);
        assert!(best > 0.5 && best <= 1.0, "{best}");
    }
}

//! Segment-kernel throughput: segment evaluations per second on one core, and what fraction of
//! the CPU's peak that is.
//!
//! Run: `cargo bench --bench biot_savart`. One thread; 4,096 segments × 4,099 targets per
//! evaluation, best of 7 repetitions. The flop count per pair is
//! `aeroplant::aero::simd::FLOPS_PER_PAIR` (45: FMA = 2, sqrt and division = 1 each; see its
//! doc comment). The peak is `aeroplant::timing::CpuInfo`'s: /proc/cpuinfo's model, nominal MHz
//! and SIMD flags, pulp's dispatched width and two FMA ports per core; the nominal clock is used,
//! not the turbo clock, so the fraction is an upper bound.

use aeroplant::aero::simd::{
    add_velocities, add_velocities_f32, add_velocities_scalar, PointSlices, VelocitySlicesMut,
    FLOPS_PER_PAIR,
};
use aeroplant::aero::treecode::SegmentBuffer;
use aeroplant::timing::cpu::{CpuInfo, FMA_PORTS};
use std::time::Instant;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn best_of<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t0 = Instant::now();
        f();
        best = best.min(t0.elapsed().as_secs_f64());
    }
    best
}

fn main() {
    let cpu = CpuInfo::read();
    let n_s = 4096;
    let n_t = 4099;
    let mut rng = Rng(0x1234_5678_9ABC_DEF1);
    let mut segs = SegmentBuffer::with_capacity(n_s);
    for _ in 0..n_s {
        let a = [rng.next(), rng.next(), rng.next()];
        let b = [a[0] + 0.05, a[1] + 0.02 * rng.next(), a[2]];
        segs.push(a, b, rng.next() - 0.5);
    }
    let t: Vec<Vec<f64>> = (0..3)
        .map(|_| (0..n_t).map(|_| 2.0 * rng.next()).collect())
        .collect();
    let targets = PointSlices {
        x: &t[0],
        y: &t[1],
        z: &t[2],
    };
    let (mut u, mut v, mut w) = (vec![0.0; n_t], vec![0.0; n_t], vec![0.0; n_t]);
    let arch = pulp::Arch::new();
    let pairs = (n_s * n_t) as f64;

    let mut run = |kind: u8| {
        let mut out = VelocitySlicesMut {
            u: &mut u,
            v: &mut v,
            w: &mut w,
        };
        match kind {
            0 => add_velocities_scalar(&segs.as_slices(), &targets, 0.01, &mut out),
            1 => add_velocities(arch, &segs.as_slices(), &targets, 0.01, &mut out),
            _ => add_velocities_f32(arch, &segs.as_slices(), &targets, 0.01, &mut out),
        }
    };
    let t_scalar = best_of(3, || run(0));
    let t_simd = best_of(7, || run(1));
    let t_f32 = best_of(7, || run(2));

    let peak_used = cpu.peak_fp64_gflops();
    let peak_512 = if cpu.avx512f {
        peak_used * 8.0 / cpu.f64_lanes as f64
    } else {
        peak_used
    };
    println!("{cpu}");
    println!(
        "peak FP64 per core ({FMA_PORTS} FMA ports x lanes x 2 flops x nominal clock): {peak_used:.1} GFLOP/s at the dispatched width, {peak_512:.1} GFLOP/s with AVX-512"
    );
    println!("{n_s} segments x {n_t} targets, one thread, best of repetitions:");
    println!("| kernel | time ms | segment evaluations / s | GFLOP/s ({FLOPS_PER_PAIR} flop/pair) | of dispatched peak | of AVX-512 peak |");
    println!("| --- | --- | --- | --- | --- | --- |");
    // f32 has twice the lanes, so its peak is twice the f64 peak.
    for (name, tm, width) in [
        ("scalar reference (f64)", t_scalar, 1.0),
        ("SIMD f64", t_simd, 1.0),
        ("SIMD f32, f64 accumulation (vs f32 peak)", t_f32, 2.0),
    ] {
        let rate = pairs / tm;
        let gflops = rate * FLOPS_PER_PAIR as f64 / 1e9;
        println!(
            "| {name} | {:.2} | {:.3e} | {gflops:.2} | {:.1}% | {:.1}% |",
            tm * 1e3,
            rate,
            100.0 * gflops / (width * peak_used),
            100.0 * gflops / (width * peak_512)
        );
    }
    println!(
        "(45 flop/pair is the algorithmic count: 2 square roots and 1 division, which on AVX-512 run as 14-bit estimates refined by Newton steps on the FMA ports (simd::fast), so the instructions issued exceed it)"
    );
    std::hint::black_box((&u, &v, &w));
}

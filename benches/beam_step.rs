//! One Newmark step of Patil's HALE wing (config/hale-wing.toml) with 20 elements (10 per
//! half-span, the paper's Table 6 wing) and with 40 (20 per half-span), under gravity and
//! time-varying nodal loads of the size of the wing's lift, so that every step takes real Newton
//! iterations. Latency percentiles from an HDR histogram.
//!
//! Run: `cargo bench --bench beam_step`.

use aeroplant::config;
use aeroplant::structure::{
    Beam, BeamState, BodyMotion, Newmark, NewmarkOptions, NodalLoads, StaticSolver,
};
use aeroplant::timing::Percentiles;
use hdrhistogram::Histogram;
use nalgebra::Vector3;
use std::path::Path;
use std::time::Instant;

/// CPU time of this thread so far, ns (first field of `/proc/thread-self/schedstat`), so that the
/// mean is meaningful on a shared, oversubscribed machine where wall-clock percentiles include
/// time spent descheduled.
fn thread_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

fn run(elements_per_half: usize) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/hale-wing.toml");
    let overrides = vec![
        format!("structure.members.0.elements={elements_per_half}"),
        format!("structure.members.1.elements={elements_per_half}"),
    ];
    let cfg = config::load_with_overrides(&path, &overrides).expect("config");
    let beam = Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam");
    let body = BodyMotion::at_rest(Vector3::new(0.0, 0.0, -9.81));
    let n = beam.node_count();
    // Lift of about the weight (0.75 kg/m * 9.81 m/s^2 * 32 m), spread over the nodes.
    let lift_per_node_n = 0.75 * 9.81 * 32.0 / n as f64;
    let mut loads = NodalLoads::zeros(n);
    for f in loads.force_a.iter_mut() {
        *f = Vector3::new(0.0, 0.0, lift_per_node_n);
    }
    let mut state = BeamState::undeformed(&beam);
    StaticSolver::new(&beam, Default::default())
        .solve(&beam, &mut state, &loads, &body)
        .expect("static trim");
    let dt_s = 0.01;
    let mut newmark = Newmark::new(&beam, NewmarkOptions::new(dt_s, 1e-3));
    let mut hist = Histogram::<u64>::new_with_bounds(1, 1_000_000_000, 3).expect("histogram");
    let mut iterations = 0usize;
    let mut tangents = 0usize;
    let steps = 3000;
    let warm_up = 200;
    let mut cpu_start = None;
    for k in 0..steps + warm_up {
        if k == warm_up {
            cpu_start = thread_cpu_ns();
        }
        let t = k as f64 * dt_s;
        // A 1 Hz, 20% modulation of the lift, as a gust or a plunge would give.
        let factor = 1.0 + 0.2 * (2.0 * std::f64::consts::PI * t).sin();
        for f in loads.force_a.iter_mut() {
            f.z = lift_per_node_n * factor;
        }
        let start = Instant::now();
        let report = newmark
            .step(&beam, &mut state, &loads, &body)
            .expect("step");
        let ns = start.elapsed().as_nanos() as u64;
        if k >= warm_up {
            hist.record(ns.max(1)).expect("record");
            iterations += report.iterations;
            tangents += report.tangent_updates;
        }
    }
    let cpu_us_per_step = match (cpu_start, thread_cpu_ns()) {
        (Some(a), Some(b)) => format!("{:.1} us", (b - a) as f64 / steps as f64 / 1e3),
        _ => "n/a".to_string(),
    };
    let p = Percentiles::of(&hist);
    println!(
        "HALE wing, {} elements ({} nodes, {} equations): one Newmark step p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us; CPU time {} a step (mean, includes the loop's own work); {:.2} Newton iterations and {:.2} tangent updates a step",
        beam.element_count(),
        n,
        beam.equation_count(),
        p.p50,
        p.p99,
        p.p99_9,
        p.max,
        cpu_us_per_step,
        iterations as f64 / steps as f64,
        tangents as f64 / steps as f64
    );
}

fn main() {
    println!("{}", aeroplant::timing::CpuInfo::read());
    run(10);
    run(20);
}

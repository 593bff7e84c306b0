//! One UVLM time step of a rectangular wing, chord 1 m, AR 8, 8 x 32 panels, dt = panel chord
//! / speed, with 40, 80 and 160 wake rows (kept full: the oldest row is dropped every step),
//! frozen and free wake. Single thread.
//!
//! Run: `cargo bench --bench uvlm_step`. Reports, per case, the mean step time of the best of
//! three runs of 100 steps (SHARPy's protocol), the p50 / p99 / max of all 300 steps, and the
//! process CPU time per step of the best run (from `/proc/self/stat`, 10 ms ticks over a run),
//! which is what to read on a machine shared with other jobs: wall time then includes waiting
//! for a core.
//! The SHARPy column holds SHARPy 2.4's step times for the same cases (2 threads), the reference
//! the speed-up is computed against.

use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::config;
use aeroplant::parallel::Par;
use aeroplant::timing::Percentiles;
use std::time::Instant;

/// User + system CPU time of this process, s (Linux; 0 elsewhere).
fn cpu_time_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the parenthesised command name: state is field 3; utime 14, stime 15.
    let Some(rest) = stat.rsplit_once(')').map(|x| x.1) else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

fn main() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/rect-wing-ar8.toml");
    let sharpy_frozen = [27.0, 40.0, 65.0];
    let sharpy_free = [50.0, 122.0, 386.0];
    println!("case               wall best-of-3   p50      p99      max    CPU/step   SHARPy(2 thr)  speed-up (CPU)");
    for (convection, sharpy) in [("frozen", sharpy_frozen), ("free", sharpy_free)] {
        for (c, rows) in [40usize, 80, 160].into_iter().enumerate() {
            let overrides = vec![
                format!("aero.wake_rows={rows}"),
                format!("aero.wake_convection=\"{convection}\""),
                "aero.wake_horseshoe=false".to_string(),
            ];
            let cfg = match config::load_with_overrides(std::path::Path::new(path), &overrides) {
                Ok(c) => c,
                Err(e) => panic!("{e}"),
            };
            let flight = cfg.flight.expect("flight");
            let mut uvlm = Uvlm::new(cfg.aero.as_ref().expect("aero"), &flight).expect("lattice");
            let flow = FlowState::steady(&flight);
            let dt = 1.0 / 8.0 / flight.airspeed_m_s;
            uvlm.solve_steady(&flow, dt).expect("steady");
            let mut all = Vec::with_capacity(300);
            let mut best = f64::INFINITY;
            let mut best_cpu = f64::INFINITY;
            for _run in 0..3 {
                let t_run = Instant::now();
                let c_run = cpu_time_s();
                for _ in 0..100 {
                    let t = Instant::now();
                    uvlm.step(&flow, dt, Par::seq()).expect("step");
                    all.push(t.elapsed().as_secs_f64() * 1e3);
                }
                best = best.min(t_run.elapsed().as_secs_f64() * 1e3 / 100.0);
                best_cpu = best_cpu.min((cpu_time_s() - c_run) * 1e3 / 100.0);
            }
            let p = Percentiles::of_samples(&mut all);
            println!(
                "{convection:6} {rows:3} rows   {best:8.3} ms  {:7.3}  {:7.3}  {:7.3}  {best_cpu:7.2} ms   {:6.1} ms     {:6.1}x",
                p.p50,
                p.p99,
                p.max,
                sharpy[c],
                sharpy[c] / best_cpu
            );
        }
    }
}

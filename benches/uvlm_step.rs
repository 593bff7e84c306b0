//! One UVLM time step of a rectangular wing, chord 1 m, AR 8, 8 x 32 panels, dt = panel chord
//! / speed, with 40, 80 and 160 wake rows (kept full: the oldest row is dropped every step),
//! frozen and free wake. Single thread. The frozen cases run twice in the same run: with the
//! cached wake influence (`aero.wake_reuse`, the default; `src/aero/wake_influence.rs`) and with
//! the direct sum it replaces, and the two are compared (speed-up and the difference of the
//! circulations, lift and induced drag after the same steps). `UVLM_STEP_CASES=frozen` (or
//! `free`) runs only those cases; `patil` adds Patil's HALE wing coupled (`config/hale-wing.toml`:
//! 8 x 64 panels, 80 frozen rows, flexible, through a 1 − cos gust) with the direct sum, the
//! cache at its default tolerance 0 and at `aero.wake_reuse_tolerance` 1e-2 and 3e-2, and the
//! treecode (`aero.treecode = true`) instead, each against the direct sum's tip deflection, lift
//! and induced drag (`UVLM_STEP_PATIL_STEPS`, default
//! 300 timed steps after 20 warm-up steps).
//!
//! Run: `cargo bench --bench uvlm_step`. Reports, per case, the mean step time of the best of
//! three runs of 100 steps (SHARPy's protocol), the p50 / p99 / max of all 300 steps, and the
//! process CPU time per step of the best run (from `/proc/self/stat`, 10 ms ticks over a run),
//! which is what to read on a machine shared with other jobs: wall time then includes waiting
//! for a core.
//! SHARPy 2.4's step times for the same cases were measured on two machines ([`SHARPY`]); each is
//! printed with the CPU it came from, and a speed-up is computed only against the reference from
//! the same kind of CPU as the one running the bench (its model name starts the same way).
//! Elsewhere the ratio is left out: run SHARPy on the machine at hand to make one.

use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::config;
use aeroplant::parallel::Par;
use aeroplant::plant_io::{GustCommand, GustKind, Plant, PlantInputs, PlantOutputs, StepContext};
use aeroplant::timing::{CpuInfo, MonotonicClock, Percentiles};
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

/// A set of SHARPy step times, ms, for 40, 80 and 160 wake rows, with where they were measured.
struct SharpyReference {
    /// The CPU they were measured on, as its model name begins.
    cpu_model_prefix: &'static str,
    machine: &'static str,
    threads: usize,
    frozen_ms: Option<[f64; 3]>,
    free_ms: Option<[f64; 3]>,
}

/// SHARPy 2.4 on the same cases, with the machine each figure came from.
const SHARPY: [SharpyReference; 2] = [
    SharpyReference {
        cpu_model_prefix: "Intel",
        machine: "Intel Sapphire Rapids VM (AVX-512)",
        threads: 2,
        frozen_ms: Some([27.0, 40.0, 65.0]),
        free_ms: Some([50.0, 122.0, 386.0]),
    },
    SharpyReference {
        cpu_model_prefix: "AMD EPYC",
        machine: "AMD EPYC VM at 2.45 GHz (AVX2)",
        threads: 1,
        frozen_ms: Some([60.7, 93.9, 163.3]),
        free_ms: None,
    },
];

fn main() {
    let cpu = CpuInfo::read();
    println!("{cpu}");
    for r in &SHARPY {
        println!(
            "SHARPy reference: {} ({} thread{}): frozen {:?} ms, free {:?} ms",
            r.machine,
            r.threads,
            if r.threads == 1 { "" } else { "s" },
            r.frozen_ms,
            r.free_ms
        );
    }
    let same_cpu = SHARPY
        .iter()
        .find(|r| cpu.model.starts_with(r.cpu_model_prefix));
    match same_cpu {
        Some(r) => println!("speed-ups against the {} reference", r.machine),
        None => println!("no SHARPy reference from this kind of CPU: no speed-up is computed"),
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/rect-wing-ar8.toml");
    // `UVLM_STEP_CASES=frozen` (or `free`) runs only those cases.
    let only = std::env::var("UVLM_STEP_CASES").unwrap_or_default();
    println!("frozen: the cached wake influence (aero.wake_reuse, the default) and, in the same run, the direct sum it replaces (aero.wake_reuse=false)");
    println!("case                      wall best-of-3   p50      p99      max    CPU/step   SHARPy same CPU  speed-up (CPU)");
    let mut accuracy = Vec::new();
    for (convection, reuse) in [("frozen", true), ("frozen", false), ("free", true)] {
        if !only.is_empty() && !only.contains(convection) {
            continue;
        }
        let sharpy = same_cpu.and_then(|r| match convection {
            "frozen" => r.frozen_ms,
            _ => r.free_ms,
        });
        for (c, rows) in [40usize, 80, 160].into_iter().enumerate() {
            let overrides = vec![
                format!("aero.wake_rows={rows}"),
                format!("aero.wake_convection=\"{convection}\""),
                "aero.wake_horseshoe=false".to_string(),
                format!("aero.wake_reuse={reuse}"),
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
            let (reference, ratio) = match sharpy {
                Some(ms) => (
                    format!("{:6.1} ms", ms[c]),
                    format!("{:6.1}x", ms[c] / best_cpu),
                ),
                None => ("     –   ".to_string(), "    –".to_string()),
            };
            let label = match (convection, reuse) {
                ("frozen", true) => "frozen",
                ("frozen", false) => "frozen direct",
                _ => "free",
            };
            println!(
                "{label:13} {rows:3} rows   {best:8.3} ms  {:7.3}  {:7.3}  {:7.3}  {best_cpu:7.2} ms   {reference}        {ratio}",
                p.p50, p.p99, p.max,
            );
            if convection == "frozen" {
                accuracy.push((rows, reuse, best, uvlm));
            }
        }
    }
    // Old against new in this run, and the cached path's agreement with the direct sum after
    // the same 300 steps from the same steady start.
    if accuracy.iter().any(|a| a.1) && accuracy.iter().any(|a| !a.1) {
        println!(
            "frozen wake, cached influence against the direct sum (same run, same 300 steps):"
        );
        println!("rows   direct ms   cached ms   speed-up   |dΓ|/|Γ|max   |dL|/L      |dD|/D");
        for rows in [40usize, 80, 160] {
            let find = |reuse: bool| accuracy.iter().find(|a| a.0 == rows && a.1 == reuse);
            let (Some(new), Some(old)) = (find(true), find(false)) else {
                continue;
            };
            let (ga, gb) = (new.3.circulation(0), old.3.circulation(0));
            let gmax = gb.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let dg = ga
                .iter()
                .zip(gb)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
                / gmax;
            let (la, lb) = (new.3.surface_loads(0), old.3.surface_loads(0));
            let dl = (la.lift_n - lb.lift_n).abs() / lb.lift_n.abs();
            let dd = (la.drag_induced_n - lb.drag_induced_n).abs() / lb.drag_induced_n.abs();
            println!(
                "{rows:4}   {:9.3}   {:9.3}   {:7.2}x   {dg:11.2e}   {dl:9.2e}   {dd:9.2e}",
                old.2,
                new.2,
                old.2 / new.2
            );
        }
    }
    if only.contains("patil") {
        patil();
    }
}

/// One coupled run of Patil's wing through a 1 − cos gust: step times (ms) and, per step, the
/// tip deflection (m, the larger |z| of the two tips), lift and induced drag (N).
fn patil_run(overrides: &[&str], warm: usize, steps: usize) -> (Vec<f64>, Vec<[f64; 3]>) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/hale-wing.toml");
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let cfg = match config::load_with_overrides(std::path::Path::new(path), &o) {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    };
    let mut plant = aeroplant::coupling::build(&cfg).expect("plant");
    let v = cfg.flight.map(|f| f.airspeed_m_s).unwrap_or(25.0);
    let inputs = PlantInputs {
        gust: GustCommand {
            kind: GustKind::OneMinusCosine,
            amplitude_m_s: 1.0,
            length_m: 10.0,
            front_x_m: -0.2 * v - (warm as f64) * plant.dt_s() * v,
        },
        ..PlantInputs::default()
    };
    let mut out = PlantOutputs::default();
    let mut times = Vec::with_capacity(steps);
    let mut history = Vec::with_capacity(steps);
    for k in 0..warm + steps {
        let t0 = Instant::now();
        let ctx = StepContext::new(Par::seq(), &MonotonicClock);
        plant.step(&inputs, &mut out, ctx).expect("step");
        if k >= warm {
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            let s = &out.surfaces[0];
            let tip = s.tip_displacement_m[2].abs();
            history.push([tip, s.lift_n, s.cd_induced]);
        }
    }
    (times, history)
}

/// Patil's wing coupled on one thread: the direct sum against the cache ([`patil_run`]).
fn patil() {
    let steps = std::env::var("UVLM_STEP_PATIL_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(300usize);
    let warm = 20;
    println!("Patil HALE wing (config/hale-wing.toml), coupled, 80 frozen rows, 1 thread, 1-cos gust 1 m/s over 10 m, {steps} steps after {warm}:");
    let (t_direct, h_direct) = patil_run(&["aero.wake_reuse=false", "aero.threads=1"], warm, steps);
    let p_direct = Percentiles::of_samples(&mut t_direct.clone());
    println!("variant                          p50 ms   p99 ms   speed-up p50   tip err/swing   lift err/max   CDi err/max");
    println!(
        "direct sum                      {:7.3}  {:7.3}          1.00x",
        p_direct.p50, p_direct.p99
    );
    let swing = |i: usize| {
        let (lo, hi) = h_direct
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), h| {
                (lo.min(h[i]), hi.max(h[i]))
            });
        (hi - lo).max(1e-30)
    };
    let max_abs = |i: usize| h_direct.iter().fold(0.0f64, |m, h| m.max(h[i].abs()));
    for (label, set) in [
        (
            "cached, tolerance 0 (default)",
            "aero.wake_reuse_tolerance=0",
        ),
        ("cached, tolerance 1e-2", "aero.wake_reuse_tolerance=1e-2"),
        ("cached, tolerance 3e-2", "aero.wake_reuse_tolerance=3e-2"),
        ("treecode (aero.treecode=true)", "aero.treecode=true"),
    ] {
        let (t, h) = patil_run(
            &["aero.wake_reuse=true", "aero.threads=1", set],
            warm,
            steps,
        );
        let p = Percentiles::of_samples(&mut t.clone());
        let err = |i: usize| {
            h.iter()
                .zip(&h_direct)
                .fold(0.0f64, |m, (a, b)| m.max((a[i] - b[i]).abs()))
        };
        println!(
            "{label:30}  {:7.3}  {:7.3}        {:6.2}x   {:13.2e}   {:12.2e}   {:11.2e}",
            p.p50,
            p.p99,
            p_direct.p50 / p.p50,
            err(0) / swing(0),
            err(1) / max_abs(1),
            err(2) / max_abs(2)
        );
    }
}

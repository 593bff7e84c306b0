//! Step-time distributions of the real-time cases, in `fast` mode (steps back to
//! back, no timer): after a warm-up, `CoupledPlant::step` (or `Uvlm::step`) is timed one call at
//! a time and the p50 / p90 / p99 / p99.9 / max of the compute time are printed with their
//! fraction of the case's dt.
//!
//! (a) `config/hale-aircraft-free-wake.toml`: the stiffened HALE aircraft, free wake 100 rows
//!     long (64 full + 12 coarse rows of 3), treecode, 2 threads, plunging (target: p99.9 < dt, goal dt/2);
//! (b) Patil's HALE wing as SHARPy ran it, `config/hale-wing.toml` as shipped (8 x 32 panels and
//!     16 elements per half-span, 80 frozen rows, dt 5 ms) flying through a 1-cos gust
//!     (target: p99.9 < 5 ms);
//! (b') the same with `--set aero.treecode=true aero.threads=2` (wake-on-wing through the
//!     treecode, both cores);
//! (c) the UVLM benchmark alone: 8 x 32 rectangular wing, 160 free rows, treecode,
//!     with 1 and 2 threads, with a coarse far wake of the same length (40 full rows then 40
//!     coarse rows of 3), and the direct sum for the treecode's error (target: < 3.9 ms,
//!     a hundredth of SHARPy's step for the same case).
//!
//! Run: `cargo bench --bench plant_step`. `PLANT_STEP_STEPS=N` changes the
//! timed steps per case (default 2000 for (a) and (b), at most 300 for (c));
//! `PLANT_STEP_CASES=a` (any of `abc`; `B` is (b') alone) runs only those cases; `PLANT_STEP_A_SET=key=value,...`
//! adds `--set`-style overrides to case (a) (e.g. `aero.threads=1`), `PLANT_STEP_B_SET` to (b')
//! (after its own, so `aero.threads=1` wins); `PLANT_STEP_DUMP=FILE` writes
//! every timed step of the coupled cases (total and per stage, ms) to FILE (the last case run);
//! `PLANT_STEP_HOG=CPU` runs a competing busy thread on that CPU throughout.

use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::config;
use aeroplant::parallel::{team_for, Par};
use aeroplant::plant_io::{GustCommand, GustKind, Plant, PlantInputs, PlantOutputs, StepContext};
use aeroplant::timing::{MonotonicClock, Percentiles};
use std::path::Path;
use std::time::Instant;

fn root(p: &str) -> String {
    format!("{}/{p}", env!("CARGO_MANIFEST_DIR"))
}

fn steps_env(default: usize) -> usize {
    std::env::var("PLANT_STEP_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// Prints one row of percentiles (ms) and their fraction of dt.
fn report(name: &str, mut t_ms: Vec<f64>, dt_ms: f64) {
    let p = Percentiles::of_samples(&mut t_ms);
    let (p50, p90, p99, p999, max) = (p.p50, p.p90, p.p99, p.p99_9, p.max);
    println!(
        "{name:44} n={:5} dt={dt_ms:6.3} ms | p50 {p50:7.3} p90 {p90:7.3} p99 {p99:7.3} p99.9 {p999:7.3} max {max:7.3} ms | p99.9/dt {:5.2} max/dt {:5.2}",
        t_ms.len(),
        p999 / dt_ms,
        max / dt_ms
    );
}

/// CPU time of this process (all threads), s: with the machine shared, the CPU time per step
/// is the load-independent measure of the work done (wall time is what the deadline sees).
fn process_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec for the call to write.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Times `steps` coupled steps after `warm` untimed ones.
fn coupled(name: &str, cfg_path: &str, overrides: &[&str], gust: bool, warm: usize, steps: usize) {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let cfg = match config::load_with_overrides(Path::new(&root(cfg_path)), &o) {
        Ok(c) => c,
        Err(e) => panic!("{cfg_path}: {e}"),
    };
    let t_build = Instant::now();
    let mut plant = match aeroplant::coupling::build(&cfg) {
        Ok(p) => p,
        Err(e) => panic!("{cfg_path}: {e}"),
    };
    let build_s = t_build.elapsed().as_secs_f64();
    let dt_ms = plant.dt_s() * 1e3;
    let mut inputs = PlantInputs::default();
    if gust {
        // A 1-cos gust of 10 chords (10 m), 1 m/s, whose front reaches the wing after 0.2 s
        // and which takes 0.4 s to pass: the timed window covers it (2000 steps = 10 s).
        let v = cfg.flight.map(|f| f.airspeed_m_s).unwrap_or(25.0);
        inputs.gust = GustCommand {
            kind: GustKind::OneMinusCosine,
            amplitude_m_s: 1.0,
            length_m: 10.0,
            front_x_m: -0.2 * v - (warm as f64) * plant.dt_s() * v,
        };
    }
    let mut out = PlantOutputs::default();
    // The plant's second step thread, lent by the bench as the server lends it.
    let mut team = team_for(plant.threads());
    for k in 0..warm {
        let ctx = StepContext::new(Par::optional(team.as_mut()), &MonotonicClock);
        if let Err(e) = plant.step(&inputs, &mut out, ctx) {
            panic!("{name}: warm-up step {k}: {e:?}");
        }
    }
    let mut t = Vec::with_capacity(steps);
    let (mut aero_ns, mut struct_ns, mut wake_ns) = (0u64, 0u64, 0u64);
    let mut per_step = Vec::with_capacity(steps);
    let cpu0 = process_cpu_s();
    let takeovers0 = team.as_ref().map_or(0, |t| t.takeovers());
    for k in 0..steps {
        let t0 = Instant::now();
        let ctx = StepContext::new(Par::optional(team.as_mut()), &MonotonicClock);
        if let Err(e) = plant.step(&inputs, &mut out, ctx) {
            panic!("{name}: timed step {k} (after {warm} warm-up steps): {e:?}");
        }
        t.push(t0.elapsed().as_secs_f64() * 1e3);
        aero_ns += out.stage_times.aero_solve_ns;
        struct_ns += out.stage_times.structure_ns;
        wake_ns += out.stage_times.wake_ns;
        per_step.push(out.stage_times);
    }
    if let Some(path) = std::env::var_os("PLANT_STEP_DUMP") {
        let mut text = String::from("step total_ms aero_ms wake_ms structure_ms\n");
        for (k, (ms, st)) in t.iter().zip(&per_step).enumerate() {
            text += &format!(
                "{k} {ms:.4} {:.4} {:.4} {:.4}\n",
                st.aero_solve_ns as f64 * 1e-6,
                st.wake_ns as f64 * 1e-6,
                st.structure_ns as f64 * 1e-6
            );
        }
        std::fs::write(&path, text).expect("PLANT_STEP_DUMP: write");
    }
    let cpu_ms = (process_cpu_s() - cpu0) / steps as f64 * 1e3;
    let u = plant.uvlm();
    let takeovers = team.as_ref().map_or(0, |t| t.takeovers()) - takeovers0;
    println!(
        "{name}: built in {build_s:.2} s; wake rows {:?}; treecode {}, threads {}; mean aero solve {:.3} ms, wake {:.3} ms, structure {:.3} ms; CPU {cpu_ms:.3} ms/step (all threads); worker jobs taken back {:.2}/step; solver {:?}",
        (0..u.surface_count()).map(|s| u.wake_rows(s)).collect::<Vec<_>>(),
        u.treecode_active(),
        u.threads(),
        aero_ns as f64 / steps as f64 * 1e-6,
        wake_ns as f64 / steps as f64 * 1e-6,
        struct_ns as f64 / steps as f64 * 1e-6,
        takeovers as f64 / steps as f64,
        u.solver_stats()
    );
    let (roll, colloc) = u.treecode_stats();
    let per = |x: u64| x as f64 / (steps + warm) as f64;
    if u.treecode_active() {
        println!(
            "{name}: treecode work per step: roll-up {:.0} f64 + {:.0} f32 direct pairs, {:.0} expansions; \
             collocation {:.0} + {:.0} pairs, {:.0} expansions",
            per(roll.near_pairs),
            per(roll.near_pairs_f32),
            per(roll.far_evaluations),
            per(colloc.near_pairs),
            per(colloc.near_pairs_f32),
            per(colloc.far_evaluations)
        );
    }
    report(name, t, dt_ms);
}

/// The UVLM benchmark wing alone: 8 x 32, dt = panel chord / speed, `rows` free rows
/// kept full from the steady state.
fn uvlm_case(rows: usize, extra: &[&str]) -> (Uvlm, FlowState, f64) {
    let mut o = vec![
        format!("aero.wake_rows={rows}"),
        "aero.wake_convection=\"free\"".to_string(),
        "aero.wake_horseshoe=false".to_string(),
    ];
    o.extend(extra.iter().map(|s| s.to_string()));
    let cfg = config::load_with_overrides(Path::new(&root("config/rect-wing-ar8.toml")), &o)
        .expect("config");
    let flight = cfg.flight.expect("flight");
    let mut uvlm = Uvlm::new(cfg.aero.as_ref().expect("aero"), &flight).expect("lattice");
    let flow = FlowState::steady(&flight);
    let dt = 1.0 / 8.0 / flight.airspeed_m_s;
    uvlm.solve_steady(&flow, dt).expect("steady");
    (uvlm, flow, dt)
}

fn uvlm_bench(steps: usize) {
    let rows = 160;
    for (label, extra) in [
        (
            "treecode, 1 thread",
            vec!["aero.treecode=true", "aero.threads=1"],
        ),
        (
            "treecode, 2 threads",
            vec!["aero.treecode=true", "aero.threads=2"],
        ),
        (
            "treecode, 2 threads, 40 full + 40 coarse x 3 rows",
            vec![
                "aero.treecode=true",
                "aero.threads=2",
                "aero.wake_rows=40",
                "aero.far_wake_rows=40",
                "aero.far_wake_merge=3",
            ],
        ),
    ] {
        let (mut uvlm, flow, dt) = uvlm_case(rows, &extra);
        let mut team = team_for(uvlm.threads());
        for _ in 0..10 {
            uvlm.step(&flow, dt, Par::optional(team.as_mut()))
                .expect("warm-up");
        }
        let mut t = Vec::with_capacity(steps);
        for _ in 0..steps {
            let t0 = Instant::now();
            uvlm.step(&flow, dt, Par::optional(team.as_mut()))
                .expect("step");
            t.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        report(
            &format!("(c) UVLM 8x32, {rows} free rows, {label}"),
            t,
            dt * 1e3,
        );
    }
    // Treecode error: the same number of steps from the same steady state with the direct sum.
    let n_err = 20;
    let (mut direct, flow, dt) = uvlm_case(rows, &["aero.treecode=false"]);
    let (mut tree, _, _) = uvlm_case(rows, &["aero.treecode=true"]);
    let mut t_direct = Vec::with_capacity(n_err);
    for _ in 0..n_err {
        let t0 = Instant::now();
        direct.step(&flow, dt, Par::seq()).expect("direct");
        t_direct.push(t0.elapsed().as_secs_f64() * 1e3);
        tree.step(&flow, dt, Par::seq()).expect("tree");
    }
    report(
        &format!("(c) UVLM 8x32, {rows} free rows, direct sum"),
        t_direct,
        dt * 1e3,
    );
    let (wd, wt) = (direct.wake_grid_a(0), tree.wake_grid_a(0));
    let mut frozen = uvlm_case(rows, &["aero.wake_convection=\"frozen\""]);
    for _ in 0..n_err {
        frozen
            .0
            .step(&frozen.1, frozen.2, Par::seq())
            .expect("frozen");
    }
    let wf = frozen.0.wake_grid_a(0);
    let dmax = |a: &[nalgebra::Vector3<f64>], b: &[nalgebra::Vector3<f64>]| {
        a.iter()
            .zip(b)
            .map(|(p, q)| (p - q).norm())
            .fold(0.0, f64::max)
    };
    let roll = dmax(wd, wf);
    let diff = dmax(wd, wt);
    let (ld, lt) = (direct.surface_loads(0), tree.surface_loads(0));
    let (mut coarse, _, _) = uvlm_case(
        rows,
        &[
            "aero.treecode=true",
            "aero.wake_rows=40",
            "aero.far_wake_rows=40",
            "aero.far_wake_merge=3",
        ],
    );
    for _ in 0..n_err {
        coarse.step(&flow, dt, Par::seq()).expect("coarse");
    }
    let lc = coarse.surface_loads(0);
    println!(
        "(c) 40 full + 40 coarse x 3 rows with the treecode against 160 full rows summed directly, after {n_err} steps: lift {:.2e}, induced drag {:.2e} (relative)",
        ((lc.lift_n - ld.lift_n) / ld.lift_n).abs(),
        ((lc.drag_induced_n - ld.drag_induced_n) / ld.drag_induced_n).abs()
    );
    println!(
        "(c) treecode error after {n_err} steps: wake points {diff:.2e} m = {:.2e} of the largest roll-up displacement ({roll:.3e} m); lift {:.2e}, induced drag {:.2e} (relative)",
        diff / roll,
        ((lt.lift_n - ld.lift_n) / ld.lift_n).abs(),
        ((lt.drag_induced_n - ld.drag_induced_n) / ld.drag_induced_n).abs()
    );
}

/// A busy thread pinned to one CPU until dropped.
struct Hog(
    std::sync::Arc<std::sync::atomic::AtomicBool>,
    Option<std::thread::JoinHandle<()>>,
);

impl Hog {
    fn start(cpu: usize) -> Self {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let s = stop.clone();
        let h = std::thread::spawn(move || {
            if let Err(e) = aeroplant::timing::env::set_thread_affinity(&[cpu]) {
                eprintln!("plant_step: the busy thread stays unpinned: {e}");
            }
            while !s.load(std::sync::atomic::Ordering::Relaxed) {
                std::hint::spin_loop();
            }
        });
        println!("plant_step: a busy thread competes on CPU {cpu}");
        Self(stop, Some(h))
    }
}

impl Drop for Hog {
    fn drop(&mut self) {
        self.0.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(h) = self.1.take() {
            let _ = h.join();
        }
    }
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else is read from the command line.
    println!("{}", aeroplant::timing::CpuInfo::read());
    let steps = steps_env(2000);
    println!("plant_step: fast mode, compute time per step (Instant around step), {steps} timed steps per coupled case");
    let overrides = |var: &str| -> Vec<String> {
        std::env::var(var)
            .map(|s| s.split(',').map(String::from).collect())
            .unwrap_or_default()
    };
    let extra_a = overrides("PLANT_STEP_A_SET");
    let extra_a: Vec<&str> = extra_a.iter().map(|s| s.as_str()).collect();
    let extra_b = overrides("PLANT_STEP_B_SET");
    let mut set_b = vec!["aero.treecode=true", "aero.threads=2"];
    set_b.extend(extra_b.iter().map(|s| s.as_str()));
    // `PLANT_STEP_CASES=ab` runs only the cases named (default: all three).
    let cases = std::env::var("PLANT_STEP_CASES").unwrap_or_else(|_| "abc".into());
    let want = |c: char| cases.contains(c);
    // `PLANT_STEP_HOG=CPU`: a competing busy thread pinned to that CPU for the whole run (the
    // load a second process puts on one core), to see how the two-thread step copes with one
    // thread getting only part of a CPU.
    let _hog = std::env::var("PLANT_STEP_HOG")
        .ok()
        .and_then(|c| c.parse::<usize>().ok())
        .map(Hog::start);
    if want('a') {
        coupled(
            "(a) HALE aircraft, free wake (config)",
            "config/hale-aircraft-free-wake.toml",
            &extra_a,
            false,
            150,
            steps,
        );
    }
    if want('b') {
        coupled(
            "(b) Patil HALE wing, 80 frozen rows, 1-cos gust",
            "config/hale-wing.toml",
            &[],
            true,
            100,
            steps,
        );
    }
    if want('b') || want('B') {
        coupled(
            "(b') same, treecode on, 2 threads",
            "config/hale-wing.toml",
            &set_b,
            true,
            100,
            steps,
        );
    }
    if want('c') {
        uvlm_bench(steps_env(300).min(300));
    }
}

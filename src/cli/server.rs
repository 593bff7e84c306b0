//! `aeroplant serve`, `describe`, `timer-floor` and `demo`.
//!
//! [`serve_with_plant`] is the whole server around any [`Plant`]: environment requests and record,
//! ctrlc (SIGINT/SIGTERM) handling, iceoryx2 ports, the timer floor, the executive, and the
//! reports (percentile table, `.hgrm` files, interval log, `--report-json`). `serve` calls it with
//! the coupled plant from [`crate::coupling::build_plant`]; the IPC tests call it with their own
//! test plant.

use crate::config::server::ServeMode;
use crate::config::Config;
use crate::executive::{self, RunReport, RunSettings};
use crate::ipc::describe::describe;
use crate::ipc::{IpcOptions, ServerPorts};
use crate::parallel;
use crate::plant_io::Plant;
use crate::timing::histograms::{fixed_histogram, hgrm_text, Metric};
use crate::timing::writer::ReportWriter;
use crate::timing::{
    env, timer_floor, Clock, ConcurrentFloor, ConcurrentFloorReport, CpuSpeedProbe, Environment,
    FloorReport, MonotonicClock, Percentiles,
};
use anyhow::Context;
use clap::{Args, ValueEnum};
use serde_json::json;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// `--mode` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    Realtime,
    Lockstep,
    Fast,
}

impl From<ModeArg> for ServeMode {
    fn from(m: ModeArg) -> Self {
        match m {
            ModeArg::Realtime => ServeMode::Realtime,
            ModeArg::Lockstep => ServeMode::Lockstep,
            ModeArg::Fast => ServeMode::Fast,
        }
    }
}

/// Options shared by every process that opens the services.
#[derive(Debug, Clone, Args)]
pub struct IpcArgs {
    /// Instance name: the services are `aeroplant/<INSTANCE>/state|input|telemetry`
    /// (default: `server.instance` of the config, itself "default").
    #[arg(long)]
    pub instance: Option<String>,
    /// iceoryx2 file prefix, to separate whole groups of processes (tests use one each).
    #[arg(long, value_name = "PREFIX")]
    pub ipc_prefix: Option<String>,
}

/// `aeroplant serve`.
#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    /// TOML configuration (default: the built-in HALE aircraft at 25 m/s, trimmed).
    pub config: Option<PathBuf>,
    /// Pacing mode (overrides `server.mode`).
    #[arg(long, value_enum)]
    pub mode: Option<ModeArg>,
    /// Simulated seconds to run (overrides `server.duration_s`; default: until Ctrl-C).
    #[arg(long, value_name = "S")]
    pub duration_s: Option<f64>,
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// Directory for the `.hgrm` files, the interval log and `report.json`.
    #[arg(long, value_name = "DIR")]
    pub report_dir: Option<PathBuf>,
    /// Write the summary report as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub report_json: Option<PathBuf>,
    /// Override one config key, e.g. `--set server.real_time_factor=0.5` (repeatable; needs CONFIG
    /// until the built-in default can take overrides).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// No status line on stderr.
    #[arg(long)]
    pub quiet: bool,
}

/// `aeroplant describe`.
#[derive(Debug, Clone, Args)]
pub struct DescribeArgs {
    /// TOML configuration (default: the built-in one).
    pub config: Option<PathBuf>,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Print JSON on stdout (default: a table).
    #[arg(long)]
    pub json: bool,
    /// Instance name for the service names.
    #[arg(long, default_value = "default")]
    pub instance: String,
}

/// `aeroplant timer-floor`.
#[derive(Debug, Clone, Args)]
pub struct TimerFloorArgs {
    /// Tick period, µs.
    #[arg(long, default_value_t = 1000.0)]
    pub period_us: f64,
    /// Seconds of empty ticks.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Spin before each tick, µs.
    #[arg(long, default_value_t = 200.0)]
    pub spin_us: f64,
    /// Print JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Busy-loop probe instead of timer ticks: spin for --seconds and sort every pause longer
    /// than --threshold-us into "descheduled" (the kernel ran something else) and "charged
    /// stalls" (the thread's CPU time ran on while it made no progress: the host stopped the
    /// vCPU).
    #[arg(long)]
    pub busy: bool,
    /// Pause threshold of --busy, µs.
    #[arg(long, default_value_t = 100.0)]
    pub threshold_us: f64,
    /// Pin the measuring thread to this CPU first.
    #[arg(long)]
    pub cpu: Option<usize>,
}

/// `aeroplant demo`.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// Simulated seconds to run.
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// TOML configuration (default: the built-in one).
    pub config: Option<PathBuf>,
    /// Instance name (default: `demo-<pid>`).
    #[arg(long)]
    pub instance: Option<String>,
    /// Where both processes put their reports (default: a temporary directory).
    #[arg(long, value_name = "DIR")]
    pub report_dir: Option<PathBuf>,
}

/// The configuration from `path`, or the built-in default
/// ([`crate::coupling::default_config_with_overrides`]), with the `--set` overrides.
fn load_config(path: &Option<PathBuf>, overrides: &[String]) -> anyhow::Result<Config> {
    match path {
        Some(p) => Ok(crate::config::load_with_overrides(p, overrides)?),
        None => Ok(crate::coupling::default_config_with_overrides(overrides)?),
    }
}

/// Reporting options of one serve run.
#[derive(Debug, Clone, Default)]
pub struct ServeOptions {
    pub ipc_prefix: Option<String>,
    pub report_dir: Option<PathBuf>,
    pub report_json: Option<PathBuf>,
    pub print_status: bool,
    pub print_table: bool,
}

/// The installed stop flag (ctrlc can be installed once per process).
fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let f = Arc::new(AtomicBool::new(false));
        let g = f.clone();
        // SIGINT and SIGTERM ("termination" feature); if a handler exists already the flag
        // simply never fires from a signal.
        let _ = ctrlc::set_handler(move || g.store(true, Ordering::SeqCst));
        f
    })
    .clone()
}

/// Everything a serve run produced.
#[derive(Debug, Clone)]
pub struct ServeSummary {
    pub report: RunReport,
    /// The floor measured before serving.
    pub floor: Option<FloorReport>,
    /// The floor measured during serving (see [`crate::timing::floor`]).
    pub concurrent_floor: Option<ConcurrentFloorReport>,
    pub environment: Environment,
    pub json: serde_json::Value,
}

/// The floors measured in one run, for the table and the JSON.
#[derive(Debug, Clone, Copy, Default)]
pub struct Floors<'a> {
    pub before: Option<&'a FloorReport>,
    pub concurrent: Option<&'a ConcurrentFloorReport>,
}

fn table_line(name: &str, p: &Percentiles) -> String {
    format!(
        "{name:<28} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10}",
        p.p50, p.p90, p.p99, p.p99_9, p.max, p.count
    )
}

/// The percentile table printed at exit, µs: the server's histograms, then the floor before
/// serving (`floor_lateness_us`) and the floor during serving (`floor_concurrent_lateness_us`).
pub fn percentile_table(report: &RunReport, floors: Floors) -> String {
    let mut out = format!(
        "{:<28} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}\n",
        "histogram (µs)", "p50", "p90", "p99", "p99.9", "max", "count"
    );
    for (k, p) in &report.histograms {
        out.push_str(&table_line(k, p));
        out.push('\n');
    }
    if let Some(f) = floors.before {
        out.push_str(&table_line("floor_lateness_us", &f.lateness_us));
        out.push('\n');
    }
    if let Some(f) = floors.concurrent {
        out.push_str(&table_line("floor_concurrent_lateness_us", &f.lateness_us));
        out.push('\n');
    }
    out
}

/// The overrun log as CSV, one row per overrun (µs): what its class was decided from and
/// where the step's time went.
fn overrun_csv(log: &[crate::executive::OverrunRecord]) -> String {
    let us = |ns: u64| ns as f64 * 1e-3;
    let mut t = String::from(
        "step,class,late_us,over_us,wall_us,cpu_us,worker_cpu_us,aero_solve_us,wake_us,structure_us,cpu_speed\n",
    );
    for r in log {
        t += &format!(
            "{},{},{:.1},{:.1},{:.1},{:.1},{:.1},{:.1},{:.1},{:.1},{:.3}\n",
            r.step,
            r.class.as_str(),
            us(r.late_ns),
            us(r.over_ns),
            us(r.wall_ns),
            us(r.cpu_ns),
            us(r.worker_cpu_ns),
            us(r.aero_solve_ns),
            us(r.wake_ns),
            us(r.structure_ns),
            r.cpu_speed
        );
    }
    t
}

/// The summary as JSON: the documented keys (`dt_s`, `steps`, `overruns`, `compute_overruns`,
/// `histograms.{step_us,lateness_us,round_trip_us,floor_lateness_us}`) plus more:
/// `histograms.floor_concurrent_lateness_us` (the floor measured during serving),
/// `lateness_over_floor` and `lateness_over_concurrent_floor` (p99 and p99.9 ratios), the
/// floors' own reports, the environment and the step loop's faults and context switches.
pub fn report_json(
    report: &RunReport,
    floors: Floors,
    environment: &Environment,
) -> serde_json::Value {
    let floor = floors.before;
    let mut hist = serde_json::Map::new();
    for (k, p) in &report.histograms {
        hist.insert(
            (*k).to_string(),
            serde_json::to_value(p).unwrap_or_default(),
        );
    }
    let floor_p = floor.map(|f| f.lateness_us).unwrap_or_default();
    hist.insert(
        "floor_lateness_us".into(),
        serde_json::to_value(floor_p).unwrap_or_default(),
    );
    let cfloor_p = floors.concurrent.map(|f| f.lateness_us).unwrap_or_default();
    hist.insert(
        "floor_concurrent_lateness_us".into(),
        serde_json::to_value(cfloor_p).unwrap_or_default(),
    );
    let lat = report
        .histograms
        .get("lateness_us")
        .copied()
        .unwrap_or_default();
    let ratio = |a: f64, b: f64| if b > 0.0 { Some(a / b) } else { None };
    json!({
        "dt_s": report.dt_s,
        "steps": report.counters.steps,
        "overruns": report.counters.overruns,
        "compute_overruns": report.counters.compute_overruns,
        "late_start_overruns": report.counters.late_start_overruns,
        "preempted_overruns": report.counters.preempted_overruns,
        "worker_preempted_overruns": report.counters.worker_preempted_overruns,
        "slowed_overruns": report.counters.slowed_overruns,
        "grace_overruns": report.counters.grace_overruns,
        "histograms": hist,
        "mode": report.mode,
        "period_us": report.period_us,
        "sim_time_s": report.sim_time_s,
        "wall_s": report.wall_s,
        "achieved_rtf": report.achieved_rtf,
        "counters": report.counters,
        "lateness_over_floor": {
            "p99": ratio(lat.p99, floor_p.p99),
            "p99_9": ratio(lat.p99_9, floor_p.p99_9),
        },
        "lateness_over_concurrent_floor": {
            "p99": ratio(lat.p99, cfloor_p.p99),
            "p99_9": ratio(lat.p99_9, cfloor_p.p99_9),
        },
        "controllers": report.controllers,
        "stop_reason": report.stop_reason,
        "floor": floor,
        "concurrent_floor": floors.concurrent,
        "environment": environment,
        "step_loop_usage": report.loop_usage,
    })
}

/// Serves `plant` as configured until the duration, a signal (exit cleanly) or an error.
/// Returns the summary also when the run ended on an error (`report.error`).
pub fn serve_with_plant(
    plant: &mut (dyn Plant + Send),
    config: &Config,
    opts: &ServeOptions,
) -> anyhow::Result<ServeSummary> {
    let sc = &config.server;
    let placement = env::Placement::from_config(&sc.cpu_affinity);
    // Helpers first: this thread takes the helper CPUs so that the threads started from here
    // on (ctrlc's signal thread, the report thread) inherit them; it moves to the step CPU
    // once they run, and only then asks for the priority (so that they do not inherit it).
    let mut refused = Vec::new();
    if let Err(e) = env::set_thread_affinity(&placement.helper_cpus) {
        refused.push(format!("helper threads: {e}"));
    }
    // The plant's second step thread, when its configuration asks for two, is the server's
    // to start and place: it joins the helpers, so that the two halves of a step never queue
    // on the step thread's CPU.
    let mut team = parallel::team_for(plant.threads());
    let mut worker_cpus = Vec::new();
    if let Some(t) = team.as_mut().filter(|_| !placement.helper_cpus.is_empty()) {
        match t.set_affinity(&placement.helper_cpus) {
            Ok(()) => worker_cpus = placement.helper_cpus.clone(),
            Err(e) => refused.push(format!("plant worker thread: {e}")),
        }
    }
    let stop = stop_flag();
    let free_stream = config.flight.map(|f| f.airspeed_m_s).unwrap_or(0.0);
    let mut settings = RunSettings::new(sc, plant.description(), free_stream)?;
    // By default the plant's worker spins through a whole period between jobs instead of
    // sleeping after 2 ms: an idle vCPU is given to other guests and the next step starts cold
    // (a step that takes half of dt leaves a gap longer than 2 ms). `server.worker_spin_us`
    // sets another window.
    if settings.mode == ServeMode::Realtime {
        let spin_ns = sc
            .worker_spin_us
            .map_or(settings.period_ns, |us| (us * 1e3) as u64);
        if let Some(t) = team.as_ref() {
            t.set_spin(std::time::Duration::from_nanos(spin_ns));
        }
    }
    let ipc = IpcOptions {
        instance: sc.instance.clone(),
        prefix: opts.ipc_prefix.clone(),
    };
    let mut ports = ServerPorts::open(&ipc)
        .with_context(|| format!("opening the services of instance {:?}", sc.instance))?;
    if let Some(d) = &opts.report_dir {
        std::fs::create_dir_all(d)
            .with_context(|| format!("creating report directory {}", d.display()))?;
    }
    let interval_path = match (&opts.report_dir, sc.interval_log) {
        (Some(d), true) => Some(d.join("intervals.hlog")),
        (None, true) => Some(PathBuf::from("intervals.hlog")),
        _ => None,
    };
    let mut spares = Vec::new();
    if interval_path.is_some() {
        for _ in 0..4 {
            spares.push(Box::new(fixed_histogram(settings.histogram_highest_ns)?));
        }
    }
    // The report thread polls only when it has CPUs the step thread does not use.
    let helpers_apart = !placement.helper_cpus.is_empty()
        && placement
            .helper_cpus
            .iter()
            .all(|c| !placement.step_cpus.contains(c));
    let mut writer = ReportWriter::spawn(
        opts.print_status,
        interval_path,
        spares,
        &placement.helper_cpus,
        helpers_apart,
    );
    let mut grant =
        env::request_step_thread(sc.realtime_priority, sc.lock_memory, &placement.step_cpus);
    refused.append(&mut grant.refused);
    if let Some(r) = writer.affinity_refused() {
        refused.push(format!("report thread: {r}"));
    }
    grant.refused = refused;
    let mut environment = Environment::capture_with(grant);
    environment.helper_cpu_affinity = writer.affinity().to_vec();
    environment.plant_worker_cpu_affinity = worker_cpus;
    environment.report_thread_polls = helpers_apart;
    if opts.print_status {
        eprintln!(
            "aeroplant serve: {} mode, dt {} s, period {:.1} µs, services {}; {}",
            sc.mode.as_str(),
            settings.dt_s,
            settings.period_ns as f64 * 1e-3,
            ports.names.state.trim_end_matches("/state"),
            environment.summary()
        );
    }
    let measure_floor = sc.mode == ServeMode::Realtime && sc.timer_floor_s > 0.0;
    let floor = if measure_floor {
        Some(timer_floor(
            &MonotonicClock,
            settings.period_ns,
            sc.timer_floor_s,
            settings.spin_ns,
            settings.histogram_highest_ns,
        )?)
    } else {
        None
    };
    if let Some(f) = &floor {
        settings.floor_lateness_us = f.lateness_us;
    }
    // The CPU speedometer, calibrated on the step thread (now on its CPU): read after each
    // overrun to tell a machine that ran the step slowly from a step with too much work.
    let speed_probe = (sc.mode == ServeMode::Realtime).then(|| CpuSpeedProbe::calibrate(400));
    if let Some(p) = speed_probe {
        settings.speed_gauge = Some(std::sync::Arc::new(p));
        environment.speed_probe_best_us = Some(p.best_ns() as f64 * 1e-3);
    }
    // The floor during serving: its own thread on the step thread's CPUs, half a period out
    // of phase with the ticks, on a grid the executive is told to keep.
    let concurrent = if measure_floor {
        let origin = MonotonicClock.now_ns() + settings.period_ns;
        let busy = Arc::new(AtomicBool::new(true));
        let f = ConcurrentFloor::spawn(
            MonotonicClock,
            origin,
            settings.period_ns,
            settings.spin_ns,
            settings.histogram_highest_ns,
            placement.step_cpus.clone(),
            busy.clone(),
        )?;
        if f.is_some() {
            settings.tick_origin_ns = Some(origin);
            settings.busy = Some(busy);
        }
        f
    } else {
        None
    };
    let report = executive::run(
        plant,
        &MonotonicClock,
        &mut ports,
        &settings,
        &stop,
        Some(&mut writer),
        team.as_mut().map(|t| t as &mut dyn parallel::StepThreads),
    );
    let concurrent_floor = concurrent.and_then(|f| f.finish());
    let report = report?;
    let floors = Floors {
        before: floor.as_ref(),
        concurrent: concurrent_floor.as_ref(),
    };
    let json = report_json(&report, floors, &environment);
    if let Some(d) = &opts.report_dir {
        for m in Metric::ALL {
            writer.file(
                d.join(format!("{}.hgrm", m.key())),
                hgrm_text(report.recorders.get(m)),
            );
        }
        if let Some(f) = &floor {
            writer.file(d.join("floor_lateness_us.hgrm"), hgrm_text(&f.histogram));
        }
        writer.file(d.join("overruns.csv"), overrun_csv(&report.overrun_log));
        if let Some(f) = &concurrent_floor {
            writer.file(
                d.join("floor_concurrent_lateness_us.hgrm"),
                hgrm_text(&f.histogram),
            );
        }
        writer.file(d.join("report.json"), serde_json::to_string_pretty(&json)?);
    }
    if let Some(p) = &opts.report_json {
        writer.file(p.clone(), serde_json::to_string_pretty(&json)?);
    }
    writer.finish()?;
    if opts.print_table {
        println!("{}", percentile_table(&report, floors));
        println!(
            "steps {}  overruns {} (compute {}, preempted {} of which worker {}, slowed {}, late start {}, in grace {})  skipped ticks {}  overslept ticks {}  worker jobs taken back {}  inputs accepted {} rejected {}  stop: {}",
            report.counters.steps,
            report.counters.overruns,
            report.counters.compute_overruns,
            report.counters.preempted_overruns,
            report.counters.worker_preempted_overruns,
            report.counters.slowed_overruns,
            report.counters.late_start_overruns,
            report.counters.grace_overruns,
            report.counters.skipped_ticks,
            report.counters.overslept_ticks,
            report.counters.worker_takeovers,
            report.counters.inputs_accepted,
            report.counters.inputs_rejected,
            report.stop_reason
        );
        let u = &report.loop_usage;
        println!(
            "step loop: {} minor / {} major page faults, {} voluntary / {} involuntary context switches; {}",
            u.minor_faults,
            u.major_faults,
            u.voluntary_switches,
            u.involuntary_switches,
            environment.summary()
        );
    }
    Ok(ServeSummary {
        report,
        floor,
        concurrent_floor,
        environment,
        json,
    })
}

/// `aeroplant serve`.
pub fn run_serve(args: &ServeArgs) -> anyhow::Result<()> {
    let mut config = load_config(&args.config, &args.overrides)?;
    if let Some(m) = args.mode {
        config.server.mode = m.into();
    }
    if let Some(d) = args.duration_s {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration-s must be a positive number of seconds (got {d})"
        );
        config.server.duration_s = Some(d);
    }
    if let Some(i) = &args.ipc.instance {
        config.server.instance = i.clone();
    }
    let mut plant = crate::coupling::build_plant(&config)?;
    let summary = serve_with_plant(
        plant.as_mut(),
        &config,
        &ServeOptions {
            ipc_prefix: args.ipc.ipc_prefix.clone(),
            report_dir: args.report_dir.clone(),
            report_json: args.report_json.clone(),
            print_status: !args.quiet,
            print_table: true,
        },
    )?;
    match summary.report.error {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}

/// `aeroplant describe`.
pub fn run_describe(args: &DescribeArgs) -> anyhow::Result<()> {
    let plant = match load_config(&args.config, &args.overrides)
        .and_then(|c| Ok(crate::coupling::build_plant(&c)?))
    {
        Ok(p) => Some(p),
        Err(e) => {
            eprintln!("aeroplant describe: no plant ({e:#}); limits and element names left out");
            None
        }
    };
    let d = describe(&args.instance, plant.as_ref().map(|p| p.description()));
    if args.json {
        println!("{}", serde_json::to_string_pretty(&d)?);
        return Ok(());
    }
    println!(
        "services: {} | {} | {}",
        d.services.state, d.services.input, d.services.telemetry
    );
    for m in [&d.state, &d.input, &d.telemetry] {
        println!("\n{} ({} bytes, align {})", m.type_name, m.size, m.align);
        println!(
            "{:<34} {:>6} {:>5} {:>6} {:<9} {:<7} limits",
            "name", "offset", "type", "count", "causality", "unit"
        );
        for v in &m.variables {
            let lim = match (v.min, v.max) {
                (Some(a), Some(b)) => format!("[{a}, {b}]"),
                _ => String::new(),
            };
            println!(
                "{:<34} {:>6} {:>5} {:>6} {:<9} {:<7} {lim}",
                v.name, v.offset, v.ty, v.count, v.causality, v.unit
            );
        }
    }
    Ok(())
}

/// `aeroplant timer-floor`.
pub fn run_timer_floor(args: &TimerFloorArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.period_us.is_finite() && args.period_us >= 1.0,
        "--period-us must be at least 1 (got {})",
        args.period_us
    );
    anyhow::ensure!(
        args.seconds.is_finite() && args.seconds > 0.0,
        "--seconds must be positive (got {})",
        args.seconds
    );
    anyhow::ensure!(
        args.spin_us.is_finite() && args.spin_us >= 0.0,
        "--spin-us must be non-negative (got {})",
        args.spin_us
    );
    if let Some(cpu) = args.cpu {
        crate::timing::env::set_thread_affinity(&[cpu])
            .map_err(|e| anyhow::anyhow!("--cpu {cpu}: {e}"))?;
    }
    let env = Environment::capture(Vec::new());
    if !args.json {
        println!("{}", env.summary());
    }
    if args.busy {
        anyhow::ensure!(
            args.threshold_us.is_finite() && args.threshold_us >= 1.0,
            "--threshold-us must be at least 1 (got {})",
            args.threshold_us
        );
        let p = crate::timing::floor::busy_probe(args.seconds, (args.threshold_us * 1e3) as u64);
        if args.json {
            println!(
                "{}",
                serde_json::to_string_pretty(&json!({"busy_probe": p, "environment": env}))?
            );
        } else {
            println!(
                "busy probe: {} s on CPUs {:?}, {:.2e} clock reads/s; {} pauses over {} µs ({:.1}/s), longest {:.0} µs",
                p.seconds,
                crate::timing::env::current_affinity(),
                p.reads_per_s,
                p.gaps,
                p.threshold_us,
                p.gaps as f64 / p.seconds,
                p.max_gap_us
            );
            println!(
                "  descheduled (thread CPU time stood still):  {:6}  longest {:9.0} µs",
                p.descheduled, p.descheduled_max_us
            );
            println!(
                "  charged stalls (CPU time ran on, no progress): {:4}  longest {:9.0} µs  total {:.0} µs",
                p.charged, p.charged_max_us, p.charged_total_us
            );
        }
        return Ok(());
    }
    let f = timer_floor(
        &MonotonicClock,
        (args.period_us * 1e3) as u64,
        args.seconds,
        (args.spin_us * 1e3) as u64,
        10_000_000_000,
    )?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({"floor": f, "environment": env}))?
        );
    } else {
        println!(
            "timer floor: {} s of empty ticks at {} µs (spin {} µs), {} wake-ups later than 100 µs",
            f.seconds, f.period_us, f.spin_us, f.late_over_100us
        );
        println!(
            "{:<22} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}",
            "lateness (µs)", "p50", "p90", "p99", "p99.9", "max", "count"
        );
        println!("{}", table_line("floor_lateness_us", &f.lateness_us));
    }
    Ok(())
}

fn sibling_binary(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let dir = exe
        .parent()
        .context("current executable has no directory")?;
    let p = dir.join(name);
    anyhow::ensure!(
        p.exists(),
        "{} not found next to {} (build the workspace: cargo build --workspace)",
        name,
        exe.display()
    );
    Ok(p)
}

/// `aeroplant demo`: the server and the Rust gust-damper controller as two processes.
pub fn run_demo(args: &DemoArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.seconds.is_finite() && args.seconds > 0.0,
        "--seconds must be positive (got {})",
        args.seconds
    );
    let instance = args
        .instance
        .clone()
        .unwrap_or_else(|| format!("demo-{}", std::process::id()));
    let dir = args
        .report_dir
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("aeroplant-{instance}")));
    std::fs::create_dir_all(&dir)?;
    let server_json = dir.join("server.json");
    let damper_json = dir.join("gust-damper.json");
    let me = std::env::current_exe()?;
    let damper = sibling_binary("aeroplant-gust-damper")?;
    // The damper's two gust phases (2 s settling, then open and closed loop) fill the run.
    let window_s = ((args.seconds - 3.0) / 2.0).max(1.0);
    anyhow::ensure!(
        args.seconds >= 5.0,
        "--seconds must be at least 5 for the damper's two gust phases (got {})",
        args.seconds
    );
    let mut serve = std::process::Command::new(&me);
    serve.arg("serve");
    if let Some(c) = &args.config {
        serve.arg(c);
    }
    serve
        .args([
            "--duration-s",
            &args.seconds.to_string(),
            "--instance",
            &instance,
            "--report-dir",
        ])
        .arg(&dir)
        .arg("--report-json")
        .arg(&server_json);
    let mut server = serve.spawn().context("starting the server")?;
    let mut controller = std::process::Command::new(&damper)
        .args([
            "--instance",
            &instance,
            "--window-s",
            &window_s.to_string(),
            "--report-json",
        ])
        .arg(&damper_json)
        .spawn()
        .context("starting the gust damper")?;
    let server_status = server.wait()?;
    // The damper ends after its two phases or at the server's final state; give it a moment,
    // and stop it at once if the server failed.
    let grace = if server_status.success() { 10.0 } else { 0.0 };
    let t0 = std::time::Instant::now();
    let controller_status = loop {
        if let Some(s) = controller.try_wait()? {
            break Some(s);
        }
        if t0.elapsed().as_secs_f64() >= grace {
            let _ = controller.kill();
            let _ = controller.wait();
            break None;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    anyhow::ensure!(
        server_status.success(),
        "the server exited with {server_status}"
    );
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&server_json)?)?;
    let c: serde_json::Value = std::fs::read_to_string(&damper_json)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    let combined = json!({"server": s, "gust_damper": c, "controller_exit": controller_status.and_then(|s| s.code())});
    println!("{}", serde_json::to_string_pretty(&combined)?);
    eprintln!("reports in {}", dir.display());
    Ok(())
}

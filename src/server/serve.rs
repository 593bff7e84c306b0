//! The serve loop around any [`Plant`]: thread placement and environment requests, ctrlc
//! (SIGINT/SIGTERM) handling, the iceoryx2 ports, the report thread, the timer floors, the
//! executive, and the reports at the end.

use super::report::{print_summary, report_json, write_report_dir, Floors};
use crate::config::server::{ServeMode, ServerConfig};
use crate::config::{Config, ConfigError, Violations};
use crate::executive::{self, RunReport, RunSettings};
use crate::ipc::{IpcOptions, ServerPorts};
use crate::parallel::{self, StepThreads, WorkerPair};
use crate::plant_io::Plant;
use crate::timing::env::{self, Placement};
use crate::timing::histograms::fixed_histogram;
use crate::timing::writer::ReportWriter;
use crate::timing::{
    timer_floor, Clock, ConcurrentFloor, ConcurrentFloorReport, CpuSpeedProbe, Environment,
    FloorReport, MonotonicClock,
};
use anyhow::Context;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// Reporting options of one serve run.
#[derive(Debug, Clone, Default)]
pub struct ServeOptions {
    pub ipc_prefix: Option<String>,
    pub report_dir: Option<PathBuf>,
    pub report_json: Option<PathBuf>,
    pub print_status: bool,
    pub print_table: bool,
    /// The start-up calibration's outcome ([`super::Calibration::json`]), written into the
    /// report under `calibration`.
    pub calibration: Option<serde_json::Value>,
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

/// Serves `plant` as configured until the duration, a signal (exit cleanly) or an error.
/// Returns the summary also when the run ended on an error (`report.error`).
pub fn serve_with_plant(
    plant: &mut (dyn Plant + Send),
    config: &Config,
    opts: &ServeOptions,
) -> anyhow::Result<ServeSummary> {
    let sc = &config.server;
    let placement = Placement::from_config(&sc.cpu_affinity);
    // The plant's second step thread, when its configuration asks for two, is the server's to
    // start, place and lend to every step.
    let mut team = parallel::team_for(plant.threads());
    let helpers = place_helpers(team.as_mut(), &placement);
    let stop = stop_flag();
    let free_stream = config.flight.map(|f| f.airspeed_m_s).unwrap_or(0.0);
    check_run(plant.description().dt_s, config)?;
    let mut settings = RunSettings::new(sc, plant.description(), free_stream)?;
    set_worker_spin(team.as_ref(), sc, &settings);
    let ipc = IpcOptions {
        instance: sc.instance.clone(),
        prefix: opts.ipc_prefix.clone(),
    };
    let mut ports = ServerPorts::open(&ipc)
        .with_context(|| format!("opening the services of instance {:?}", sc.instance))?;
    let mut writer = spawn_report_writer(sc, opts, &settings, &placement)?;
    let mut environment = take_step_thread(sc, &placement, &writer, helpers);
    if opts.print_status {
        print_start(config, &settings, &ports, &environment);
    }
    let floor = measure_floor_before(sc, &mut settings)?;
    calibrate_speed(sc, &mut settings, &mut environment);
    let concurrent = start_concurrent_floor(sc, &mut settings, &placement)?;
    let report = executive::run(
        plant,
        &MonotonicClock,
        &mut ports,
        &settings,
        &stop,
        Some(&mut writer),
        team.as_mut().map(|t| t as &mut dyn StepThreads),
    );
    let concurrent_floor = concurrent.and_then(|f| f.finish());
    let report = report?;
    let floors = Floors {
        before: floor.as_ref(),
        concurrent: concurrent_floor.as_ref(),
    };
    let mut json = report_json(&report, floors, &environment);
    json["dt_source"] = config.coupling.time_step_source().into();
    if let Some(c) = &opts.calibration {
        json["calibration"] = c.clone();
    }
    if let Some(d) = &opts.report_dir {
        write_report_dir(&mut writer, d, &report, floors, &json)?;
    }
    if let Some(p) = &opts.report_json {
        writer.file(p.clone(), serde_json::to_string_pretty(&json)?);
    }
    writer.finish()?;
    if opts.print_table {
        print_summary(&report, floors, &environment);
    }
    Ok(ServeSummary {
        report,
        floor,
        concurrent_floor,
        environment,
        json,
    })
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

/// Where the helper threads went: what the system refused, and the CPUs of the plant's worker
/// thread (empty: left where the plant made it).
struct HelperPlacement {
    refused: Vec<String>,
    worker_cpus: Vec<usize>,
}

/// Puts this thread, and with it the threads started from here on (ctrlc's signal thread, the
/// report thread), on the helper CPUs, and the plant's second step thread with them. This
/// thread moves to the step CPU once they run, and only then asks for the priority (so that
/// they do not inherit it).
fn place_helpers(team: Option<&mut WorkerPair>, placement: &Placement) -> HelperPlacement {
    let mut refused = Vec::new();
    if let Err(e) = env::set_thread_affinity(&placement.helper_cpus) {
        refused.push(format!("helper threads: {e}"));
    }
    // The plant's second step thread joins the helpers, so that the two halves of a step
    // never queue on the step thread's CPU.
    let mut worker_cpus = Vec::new();
    if let Some(t) = team.filter(|_| !placement.helper_cpus.is_empty()) {
        match t.set_affinity(&placement.helper_cpus) {
            Ok(()) => worker_cpus = placement.helper_cpus.clone(),
            Err(e) => refused.push(format!("plant worker thread: {e}")),
        }
    }
    HelperPlacement {
        refused,
        worker_cpus,
    }
}

/// Realtime: how long the plant's worker thread spins for its next job before it sleeps
/// (`server.worker_spin_us`, default the whole period). A worker that sleeps between jobs
/// leaves its vCPU idle, which the host may give to other guests, and the next step then
/// starts cold.
fn set_worker_spin(team: Option<&WorkerPair>, sc: &ServerConfig, settings: &RunSettings) {
    if let Some(t) = team.filter(|_| settings.mode == ServeMode::Realtime) {
        let spin_ns = sc
            .worker_spin_us
            .map_or(settings.period_ns, |us| (us * 1e3) as u64);
        t.set_spin(std::time::Duration::from_nanos(spin_ns));
    }
}

/// Whether the helper CPUs are all apart from the step thread's: only then does the report
/// thread poll.
fn helpers_apart(placement: &Placement) -> bool {
    !placement.helper_cpus.is_empty()
        && placement
            .helper_cpus
            .iter()
            .all(|c| !placement.step_cpus.contains(c))
}

/// Creates the report directory and starts the report thread on the helper CPUs, with spare
/// histograms for the interval log when it is on.
fn spawn_report_writer(
    sc: &ServerConfig,
    opts: &ServeOptions,
    settings: &RunSettings,
    placement: &Placement,
) -> anyhow::Result<ReportWriter> {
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
    Ok(ReportWriter::spawn(
        opts.print_status,
        interval_path,
        spares,
        &placement.helper_cpus,
        helpers_apart(placement),
    ))
}

/// Moves this thread to the step CPUs with the requested priority and memory lock, and records
/// the environment with everything that was refused on the way.
fn take_step_thread(
    sc: &ServerConfig,
    placement: &Placement,
    writer: &ReportWriter,
    helpers: HelperPlacement,
) -> Environment {
    let mut refused = helpers.refused;
    let mut grant =
        env::request_step_thread(sc.realtime_priority, sc.lock_memory, &placement.step_cpus);
    refused.append(&mut grant.refused);
    if let Some(r) = writer.affinity_refused() {
        refused.push(format!("report thread: {r}"));
    }
    grant.refused = refused;
    let mut environment = Environment::capture_with(grant);
    environment.helper_cpu_affinity = writer.affinity().to_vec();
    environment.plant_worker_cpu_affinity = helpers.worker_cpus;
    environment.report_thread_polls = helpers_apart(placement);
    environment
}

/// Refuses, as a configuration error listing each, a step period the executive cannot keep or a
/// run too short for one step ([`crate::config::server::check_run`]), before anything starts.
fn check_run(dt_s: f64, config: &Config) -> Result<(), ConfigError> {
    let mut v = Violations::new();
    crate::config::server::check_run(
        dt_s,
        config.coupling.time_step_key(),
        &config.server,
        &mut v,
    );
    if v.is_empty() {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            origin: config.origin.clone(),
            violations: v,
        })
    }
}

/// The status line printed when serving starts; it says how dt was chosen.
fn print_start(
    config: &Config,
    settings: &RunSettings,
    ports: &ServerPorts,
    environment: &Environment,
) {
    let sc = &config.server;
    eprintln!(
        "aeroplant serve: {} mode, dt {} s ({}), period {:.1} µs, services {}; {}",
        sc.mode.as_str(),
        settings.dt_s,
        config.coupling.time_step_source(),
        settings.period_ns as f64 * 1e-3,
        ports.names.state.trim_end_matches("/state"),
        environment.summary()
    );
}

/// Whether this run measures the timer floor (before and during serving).
fn measures_floor(sc: &ServerConfig) -> bool {
    sc.mode == ServeMode::Realtime && sc.timer_floor_s > 0.0
}

/// Realtime: the timer floor of empty ticks before serving, carried in the telemetry.
fn measure_floor_before(
    sc: &ServerConfig,
    settings: &mut RunSettings,
) -> anyhow::Result<Option<FloorReport>> {
    if !measures_floor(sc) {
        return Ok(None);
    }
    let f = timer_floor(
        &MonotonicClock,
        settings.period_ns,
        sc.timer_floor_s,
        settings.spin_ns,
        settings.histogram_highest_ns,
    )?;
    settings.floor_lateness_us = f.lateness_us;
    Ok(Some(f))
}

/// Realtime: the CPU speedometer, calibrated on the step thread (now on its CPU): read after
/// each overrun to tell a machine that ran the step slowly from a step with too much work.
fn calibrate_speed(sc: &ServerConfig, settings: &mut RunSettings, environment: &mut Environment) {
    let speed_probe = (sc.mode == ServeMode::Realtime).then(|| CpuSpeedProbe::calibrate(400));
    if let Some(p) = speed_probe {
        settings.speed_gauge = Some(Arc::new(p));
        environment.speed_probe_best_us = Some(p.best_ns() as f64 * 1e-3);
    }
}

/// Realtime: the floor during serving, on its own thread on the step thread's CPUs, half a
/// period out of phase with the ticks, on a grid the executive is told to keep.
fn start_concurrent_floor(
    sc: &ServerConfig,
    settings: &mut RunSettings,
    placement: &Placement,
) -> anyhow::Result<Option<ConcurrentFloor>> {
    if !measures_floor(sc) {
        return Ok(None);
    }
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
    Ok(f)
}

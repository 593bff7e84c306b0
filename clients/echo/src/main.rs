//! Echo controller: answers each state at once with an input that commands nothing, for latency
//! measurement. Blocks on a WaitSet attached to the state event. Reports the one-way latency
//! (state publish time to receive time, both CLOCK_MONOTONIC) as percentiles at exit.

use aeroplant::ipc::messages::flags;
use aeroplant::ipc::{ControllerPorts, InputMsg, IpcOptions, Liveness};
use aeroplant::timing::clock::monotonic_now_ns;
use aeroplant::timing::histograms::{fixed_histogram, record_ns};
use aeroplant::timing::Percentiles;
use clap::Parser;
use iceoryx2::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, Parser)]
#[command(
    name = "aeroplant-echo",
    about = "Answers every aeroplant state at once (latency measurement)"
)]
struct Args {
    /// Server instance name.
    #[arg(long, default_value = "default")]
    instance: String,
    /// iceoryx2 file prefix (as given to the server).
    #[arg(long)]
    ipc_prefix: Option<String>,
    /// Controller id (unique among the server's controllers).
    #[arg(long, default_value_t = 100)]
    controller_id: u32,
    /// Give up after this many wall-clock seconds.
    #[arg(long, default_value_t = 3600.0)]
    seconds: f64,
    /// CPUs to run on, e.g. `--cpus 1`. Default: every online CPU but CPU 0, the step thread's
    /// CPU in the server's built-in default (`server.cpu_affinity = [1, 0]`), when there are two
    /// or more; anywhere otherwise. Keep the echo off the server's step CPU: a state
    /// notification wakes it on the waker's CPU, where it would take the CPU from the step thread
    /// for the length of its answer.
    #[arg(long, value_delimiter = ',')]
    cpus: Vec<usize>,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let cpus = if args.cpus.is_empty() {
        let online = aeroplant::timing::env::online_cpus();
        if online >= 2 {
            (1..online).collect()
        } else {
            Vec::new()
        }
    } else {
        args.cpus.clone()
    };
    if let Err(e) = aeroplant::timing::env::set_thread_affinity(&cpus) {
        eprintln!("aeroplant-echo: {e}; running unpinned");
    }
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    ctrlc::set_handler(move || s2.store(true, Ordering::SeqCst)).ok();
    let opts = IpcOptions {
        instance: args.instance.clone(),
        prefix: args.ipc_prefix.clone(),
    };
    let ports = ControllerPorts::connect(&opts, args.controller_id)?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()?;
    let _guard = waitset.attach_notification(&ports.state_listener)?;
    let mut latency = fixed_histogram(10_000_000_000)?;
    let (mut answered, mut last_step) = (0u64, None::<u64>);
    let t0 = Instant::now();
    let mut done = false;
    while !done && !stop.load(Ordering::SeqCst) && t0.elapsed().as_secs_f64() < args.seconds {
        let mut failure = None;
        waitset.wait_and_process_once_with_timeout(
            |_| {
                if let Err(e) = ports.consume_events() {
                    failure = Some(e);
                }
                CallbackProgression::Continue
            },
            Duration::from_millis(100),
        )?;
        if let Some(e) = failure {
            return Err(e.into());
        }
        if let Some(s) = ports.latest_state()? {
            let now = monotonic_now_ns();
            if last_step == Some(s.header.step) && s.header.flags & flags::SHUTTING_DOWN == 0 {
                continue;
            }
            last_step = Some(s.header.step);
            record_ns(&mut latency, now.saturating_sub(s.header.publish_time_ns));
            if s.header.flags & flags::SHUTTING_DOWN != 0 {
                done = true;
                continue;
            }
            ports.send(InputMsg {
                step_answered: s.header.step,
                ..Default::default()
            })?;
            answered += 1;
        } else if let Liveness::Gone { silent_s } = ports.server_liveness()? {
            // No new state and the heartbeat stood still: the server died.
            anyhow::bail!(
                "aeroplant-echo: the server is gone (heartbeat still for {silent_s:.2} s) after {answered} answers"
            );
        }
    }
    let p = Percentiles::of(&latency);
    println!(
        "echo: on CPUs {:?}; answered {answered} states; state latency µs p50 {:.2} p90 {:.2} p99 {:.2} p99.9 {:.2} max {:.2} (count {})",
        aeroplant::timing::env::current_affinity(),
        p.p50,
        p.p90,
        p.p99,
        p.p99_9,
        p.max,
        p.count
    );
    Ok(())
}

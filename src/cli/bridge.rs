//! `aeroplant bridge` (one instance's services over Zenoh, [`crate::bridge`]) and
//! `aeroplant list` (the instances on this machine, [`crate::bridge::list`]).

use crate::bridge::{BridgeOptions, DEFAULT_LISTEN};
use crate::ipc::IpcOptions;
use clap::Args;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// `aeroplant bridge`.
#[derive(Debug, Clone, Args)]
pub struct BridgeArgs {
    /// Instance whose services to carry (`aeroplant/<INSTANCE>/...` in iceoryx2 and in Zenoh).
    #[arg(long, default_value = "default")]
    pub instance: String,
    /// iceoryx2 file prefix of the server's group of processes.
    #[arg(long, value_name = "PREFIX")]
    pub ipc_prefix: Option<String>,
    /// Zenoh endpoint to listen on (repeatable). Default: tcp/127.0.0.1:7447, this machine
    /// only; another interface (e.g. tcp/0.0.0.0:7447) only when named here.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh endpoint to connect to (repeatable): a router, or a remote controller's peer.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Zenoh configuration file (JSON5): TLS, access control, credentials. The endpoints always
    /// come from --listen / --connect.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

/// Runs the bridge until Ctrl-C or SIGTERM; prints its counts at exit.
pub fn run_bridge(args: &BridgeArgs) -> anyhow::Result<()> {
    if !crate::config::server::valid_instance(&args.instance) {
        anyhow::bail!(
            "--instance must be 1 to 64 characters of letters, digits, '_', '-' or '.' (got {:?})",
            args.instance
        );
    }
    let opts = BridgeOptions {
        ipc: IpcOptions {
            instance: args.instance.clone(),
            prefix: args.ipc_prefix.clone(),
        },
        listen: args.listen.clone(),
        connect: args.connect.clone(),
        zenoh_config: args.zenoh_config.clone(),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    ctrlc::set_handler(move || s2.store(true, Ordering::SeqCst))?;
    let listen = if args.listen.is_empty() {
        DEFAULT_LISTEN.to_string()
    } else {
        args.listen.join(", ")
    };
    eprintln!(
        "aeroplant bridge: instance {} on Zenoh {listen} (keys aeroplant/{}/state|telemetry|input)",
        args.instance, args.instance
    );
    let status = crate::bridge::run(&opts, &stop, &|line| eprintln!("aeroplant bridge: {line}"))?;
    eprintln!(
        "aeroplant bridge: forwarded {} states, {} telemetry, {} inputs; refused {} inputs{}",
        status.forwarded_states,
        status.forwarded_telemetry,
        status.forwarded_inputs,
        status.refused_inputs,
        status
            .last_refusal
            .as_ref()
            .map(|r| format!(" (last: {r})"))
            .unwrap_or_default()
    );
    Ok(())
}

/// `aeroplant list`.
#[derive(Debug, Clone, Args)]
pub struct ListArgs {
    /// iceoryx2 file prefix to look under (default: iceoryx2's).
    #[arg(long, value_name = "PREFIX")]
    pub ipc_prefix: Option<String>,
    /// How long to wait for each server's telemetry (its controller table), ms.
    #[arg(long, default_value_t = 500)]
    pub wait_ms: u64,
    /// Print JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Prints the instances on this machine with their processes and controllers.
pub fn run_list(args: &ListArgs) -> anyhow::Result<()> {
    let found = crate::bridge::list::instances(
        args.ipc_prefix.as_deref(),
        std::time::Duration::from_millis(args.wait_ms),
    )?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&found)?);
        return Ok(());
    }
    if found.is_empty() {
        println!("no aeroplant instance on this machine");
        return Ok(());
    }
    for i in &found {
        let state = if i.server_alive {
            match i.step {
                Some(s) => format!("served, step {s}"),
                None => "served, no telemetry yet".to_string(),
            }
        } else {
            "no server running".to_string()
        };
        println!("{}: {state}", i.instance);
        for c in &i.controllers {
            println!(
                "  controller {}: {} accepted, {} rejected",
                c.id, c.accepted, c.rejected
            );
        }
        for p in &i.processes {
            println!(
                "  process {} {} ({})",
                p.pid,
                p.node,
                if p.alive { "alive" } else { "dead" }
            );
        }
    }
    Ok(())
}

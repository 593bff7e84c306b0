//! `aeroplant list`: the instances served on this machine, found by iceoryx2's service discovery
//! (every `aeroplant/<instance>/state` service under the iceoryx2 prefix), each with the
//! processes attached to its services and the server's controller table from its newest
//! telemetry (remote controllers behind a bridge included: to the server they are controllers
//! like the others).

use crate::ipc::services::{create_node, iceoryx2_config, newest_subscriber, port_err};
use crate::ipc::{IpcError, IpcOptions, ServiceNames, TelemetryMsg};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// A process attached to one of an instance's services (an iceoryx2 node).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Process {
    /// Node name: `aeroplant-server`, `aeroplant-controller-<id>`, `aeroplant-bridge`, ...
    pub node: String,
    pub pid: String,
    /// Whether the process is alive (a dead one left its resources behind).
    pub alive: bool,
}

/// One entry of the server's controller table.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Controller {
    pub id: u32,
    pub accepted: u64,
    pub rejected: u64,
}

/// One instance found on this machine.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Instance {
    pub instance: String,
    /// Every process attached to its state or input service.
    pub processes: Vec<Process>,
    /// Whether a live `aeroplant-server` node holds it.
    pub server_alive: bool,
    /// From the newest telemetry (empty when none came within the wait).
    pub controllers: Vec<Controller>,
    /// The server's step in that telemetry.
    pub step: Option<u64>,
}

/// Finds the instances under `prefix` (iceoryx2 `global.prefix`, default iceoryx2's) and
/// waits at most `telemetry_wait` for each live one's telemetry.
pub fn instances(
    prefix: Option<&str>,
    telemetry_wait: Duration,
) -> Result<Vec<Instance>, IpcError> {
    let opts = IpcOptions {
        instance: "list".to_string(),
        prefix: prefix.map(str::to_string),
    };
    let mut config = iceoryx2_config();
    if let Some(p) = prefix {
        config.global.prefix = FileName::new(p.as_bytes()).map_err(|_| IpcError::BadName {
            what: "iceoryx2 prefix",
            name: p.to_string(),
        })?;
    }
    let mut found: BTreeMap<String, Vec<Process>> = BTreeMap::new();
    ipc::Service::list(&config, |details| {
        let name = details.static_details.name().as_str().to_string();
        let parts: Vec<&str> = name.split('/').collect();
        if parts.len() == 3
            && parts[0] == "aeroplant"
            && (parts[2] == "state" || parts[2] == "input")
        {
            let procs = found.entry(parts[1].to_string()).or_default();
            for n in details.dynamic_details.iter().flat_map(|d| d.nodes.iter()) {
                let (alive, view_id, view_details) = match n {
                    NodeState::Alive(v) => (true, v.id(), v.details().clone()),
                    NodeState::Dead(v) => (false, v.id(), v.details().clone()),
                    _ => continue,
                };
                let pid = view_id
                    .pid::<ipc::Service>()
                    .map(|p| p.value().to_string())
                    .unwrap_or_else(|_| "?".to_string());
                let node = view_details
                    .map(|d| d.name().to_string())
                    .unwrap_or_else(|| "unnamed".to_string());
                let p = Process { node, pid, alive };
                if !procs.contains(&p) {
                    procs.push(p);
                }
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::Service {
        service: "aeroplant/*".to_string(),
        detail: format!("service discovery failed: {e:?}"),
    })?;
    if found.is_empty() {
        return Ok(Vec::new());
    }
    let node = create_node(&opts, "aeroplant-list")?;
    let mut out = Vec::new();
    for (instance, mut processes) in found {
        processes.sort_by(|a, b| a.node.cmp(&b.node).then(a.pid.cmp(&b.pid)));
        let server_alive = processes
            .iter()
            .any(|p| p.alive && p.node == "aeroplant-server");
        let telemetry = if server_alive {
            newest_telemetry(&node, &instance, telemetry_wait)
        } else {
            None
        };
        let controllers = telemetry
            .as_ref()
            .map(|t| {
                let n = (t.controller_count as usize).min(t.controller_id.len());
                (0..n)
                    .map(|k| Controller {
                        id: t.controller_id[k],
                        accepted: t.controller_accepted[k],
                        rejected: t.controller_rejected[k].iter().sum(),
                    })
                    .collect()
            })
            .unwrap_or_default();
        out.push(Instance {
            instance,
            processes,
            server_alive,
            controllers,
            step: telemetry.map(|t| t.step),
        });
    }
    Ok(out)
}

/// The newest telemetry of `instance` within `wait` (opened, never created).
fn newest_telemetry(
    node: &Node<ipc::Service>,
    instance: &str,
    wait: Duration,
) -> Option<TelemetryMsg> {
    let names = ServiceNames::new(instance);
    let service = node
        .service_builder(&ServiceName::new(&names.telemetry).ok()?)
        .publish_subscribe::<TelemetryMsg>()
        .open()
        .ok()?;
    let sub = newest_subscriber(&service, &names.telemetry)
        .map_err(|e| port_err(&names.telemetry, e))
        .ok()?;
    let t0 = Instant::now();
    while t0.elapsed() < wait {
        if let Ok(Some(t)) = sub.receive() {
            return Some(*t);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

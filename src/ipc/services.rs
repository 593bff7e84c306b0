//! The services and the ONE definition of their settings. Whoever opens a service first creates
//! it with these settings, and every later opener asks for exactly the same, so that the server
//! and its controllers (Rust or Python) never disagree on history, buffers or port counts.
//!
//! | service | payload | settings |
//! | --- | --- | --- |
//! | `aeroplant/<instance>/state` | [`StateMsg`] | history 1, subscriber buffer 1, safe overflow, 1 publisher, 16 subscribers |
//! | `aeroplant/<instance>/input` | [`InputMsg`] | history 0, subscriber buffer 4, safe overflow, 16 publishers, 2 subscribers |
//! | `aeroplant/<instance>/telemetry` | [`TelemetryMsg`] | history 1, subscriber buffer 1, safe overflow, 1 publisher, 16 subscribers |
//!
//! Each has an event service of the same name (16 notifiers, 16 listeners): the server notifies
//! [`STATE_EVENT`] after each state, a controller notifies [`INPUT_EVENT`] after each input.
//!
//! A controller opens the telemetry too: its `heartbeat` moves at least every
//! `heartbeat_interval_ns` while the server runs, also while it waits in lockstep, so that
//! [`ControllerPorts::server_liveness`] sees a server that died (SIGKILL, crash) within
//! [`HEARTBEAT_MISSES`] intervals.
//!
//! Safe overflow means the newest sample replaces the oldest in a full buffer, so a slow
//! subscriber never makes a publisher wait (no backpressure on the step path).

use super::messages::{
    InputMsg, StateMsg, TelemetryMsg, HEARTBEAT_INTERVAL_NS, HEARTBEAT_MISSES, INPUT_TYPE_NAME,
    LAYOUT_VERSION,
};
use super::IpcError;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::port_factory::{event as ev_factory, publish_subscribe as ps_factory};
use std::time::Duration;

/// Event id the server notifies after publishing a state.
pub const STATE_EVENT: usize = 1;
/// Event id a controller notifies after sending an input.
pub const INPUT_EVENT: usize = 2;
/// Event id the server notifies after publishing telemetry.
pub const TELEMETRY_EVENT: usize = 3;

/// Settings of one publish-subscribe service (serialised as they are into `describe --json`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct PubSubSettings {
    pub history_size: usize,
    pub subscriber_max_buffer_size: usize,
    pub subscriber_max_borrowed_samples: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
}

/// Every publish-subscribe service overwrites its oldest sample in a full subscriber buffer.
pub const SAFE_OVERFLOW: bool = true;

/// The state service's settings.
pub const STATE_SETTINGS: PubSubSettings = PubSubSettings {
    history_size: 1,
    subscriber_max_buffer_size: 1,
    subscriber_max_borrowed_samples: 2,
    max_publishers: 1,
    max_subscribers: 16,
    max_nodes: 40,
};
/// The input service's settings.
pub const INPUT_SETTINGS: PubSubSettings = PubSubSettings {
    history_size: 0,
    subscriber_max_buffer_size: 4,
    subscriber_max_borrowed_samples: 2,
    max_publishers: 16,
    max_subscribers: 2,
    max_nodes: 40,
};
/// The telemetry service's settings.
pub const TELEMETRY_SETTINGS: PubSubSettings = STATE_SETTINGS;
/// Every event service: most notifiers, listeners and nodes.
pub const EVENT_MAX_PORTS: usize = 16;
pub const EVENT_MAX_NODES: usize = 40;

/// The names of one instance's services.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    pub state: String,
    pub input: String,
    pub telemetry: String,
}

impl ServiceNames {
    pub fn new(instance: &str) -> Self {
        Self {
            state: format!("aeroplant/{instance}/state"),
            input: format!("aeroplant/{instance}/input"),
            telemetry: format!("aeroplant/{instance}/telemetry"),
        }
    }
}

/// Where the services live: the instance name and, optionally, an iceoryx2 file prefix that
/// separates whole groups of processes (tests use one per test).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IpcOptions {
    pub instance: String,
    /// iceoryx2 `global.prefix` (default `iox2_`).
    pub prefix: Option<String>,
}

impl IpcOptions {
    pub fn new(instance: &str) -> Self {
        Self {
            instance: instance.to_string(),
            prefix: None,
        }
    }
}

/// The iceoryx2 configuration: the file iceoryx2 itself would load (`config/iceoryx2.toml` under
/// the working directory, the user's or the system's), or its defaults when there is none, taken
/// silently instead of with iceoryx2's "no config file" warning at every start.
pub fn iceoryx2_config() -> Config {
    let home = std::env::var_os("HOME").map(std::path::PathBuf::from);
    let candidates = [
        Some(std::path::PathBuf::from("config/iceoryx2.toml")),
        home.as_ref()
            .map(|h| h.join(".config/iceoryx2/iceoryx2.toml")),
        Some(std::path::PathBuf::from("/etc/iceoryx2/iceoryx2.toml")),
    ];
    // Loaded directly (iceoryx2's own lookup logs which file it used at every start).
    candidates
        .iter()
        .flatten()
        .find(|p| p.exists())
        .and_then(|p| FilePath::new(p.to_string_lossy().as_bytes()).ok())
        .and_then(|p| Config::from_file(&p).ok())
        .unwrap_or_default()
}

/// Creates a node with iceoryx2's signal handling off (the process's own ctrlc handler is in
/// charge) and the requested prefix. A new node also removes dead nodes' stale resources.
pub fn create_node(opts: &IpcOptions, name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let mut config = iceoryx2_config();
    if let Some(p) = &opts.prefix {
        config.global.prefix = FileName::new(p.as_bytes()).map_err(|_| IpcError::BadName {
            what: "iceoryx2 prefix",
            name: p.clone(),
        })?;
    }
    let node_name = NodeName::new(name).map_err(|_| IpcError::BadName {
        what: "node name",
        name: name.to_string(),
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| IpcError::Node(format!("{e:?}")))
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|_| IpcError::BadName {
        what: "service name",
        name: name.to_string(),
    })
}

fn map_pubsub_error<T: iceoryx2::prelude::ZeroCopySend>(
    service: &str,
    e: PublishSubscribeOpenOrCreateError,
) -> IpcError {
    let text = format!("{e:?}");
    if text.contains("IncompatibleTypes") || text.contains("VersionMismatch") {
        // SAFETY: type_name only returns a static string.
        let ours = unsafe { <T as iceoryx2::prelude::ZeroCopySend>::type_name() };
        IpcError::IncompatibleLayout {
            service: service.to_string(),
            ours: ours.to_string(),
            size: std::mem::size_of::<T>(),
            align: std::mem::align_of::<T>(),
            detail: text,
        }
    } else {
        IpcError::Service {
            service: service.to_string(),
            detail: text,
        }
    }
}

/// Whether an open-or-create failure says the existing service was created with other settings
/// than ours (fewer ports, a smaller buffer or history, another overflow behaviour).
fn settings_mismatch(text: &str) -> bool {
    text.contains("DoesNotSupport") || text.contains("IncompatibleOverflowBehavior")
}

/// The existing service `name`, opened without requirements, described for an error: each
/// setting it has beside the one this project needs, and the processes (nodes) that hold it.
/// `None` when it cannot be opened.
fn describe_existing<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
    node: &Node<ipc::Service>,
    name: &str,
    ours: &PubSubSettings,
) -> Option<String> {
    use iceoryx2::node::NodeView;
    let existing = node
        .service_builder(&service_name(name).ok()?)
        .publish_subscribe::<T>()
        .open()
        .ok()?;
    let c = existing.static_config();
    let rows = [
        ("history_size", c.history_size(), ours.history_size),
        (
            "subscriber_max_buffer_size",
            c.subscriber_max_buffer_size(),
            ours.subscriber_max_buffer_size,
        ),
        (
            "subscriber_max_borrowed_samples",
            c.subscriber_max_borrowed_samples(),
            ours.subscriber_max_borrowed_samples,
        ),
        ("max_publishers", c.max_publishers(), ours.max_publishers),
        ("max_subscribers", c.max_subscribers(), ours.max_subscribers),
        ("max_nodes", c.max_nodes(), ours.max_nodes),
    ];
    let mut settings: Vec<String> = rows
        .iter()
        .map(|(key, has, needs)| {
            let mark = if has == needs { "" } else { " (differs)" };
            format!("{key} {has}, needs {needs}{mark}")
        })
        .collect();
    let overflow = c.has_safe_overflow();
    settings.push(format!(
        "safe_overflow {overflow}, needs true{}",
        if overflow { "" } else { " (differs)" }
    ));
    let mut holders = Vec::new();
    let _ = existing.nodes(|state| {
        let who = match &state {
            NodeState::Alive(v) => Some(("alive", v.id(), v.details().clone())),
            NodeState::Dead(v) => Some(("dead", v.id(), v.details().clone())),
            _ => None,
        };
        if let Some((life, id, details)) = who {
            let pid = id
                .pid::<ipc::Service>()
                .map(|p| p.value().to_string())
                .unwrap_or_else(|_| "?".to_string());
            let node_name = details
                .map(|d| d.name().to_string())
                .unwrap_or_else(|| "unnamed".to_string());
            holders.push(format!("node `{node_name}` of process {pid} ({life})"));
        }
        CallbackProgression::Continue
    });
    // Our own node opened it just now to read these settings.
    let holders = if holders.is_empty() {
        "no other node".to_string()
    } else {
        holders.join(", ")
    };
    Some(format!(
        "the service exists with other settings than the server's: {}; held by {holders}. \
         The server creates the services with these settings: a controller must `open` them \
         (iceoryx2's `open`, not `open_or_create` or `create`, after the server has started), \
         or ask for exactly these settings",
        settings.join(", ")
    ))
}

/// Opens (or creates) a publish-subscribe service with its one shared definition. When the
/// service exists with other settings (a controller created it first with iceoryx2's defaults),
/// the error names each setting it has and the one needed, and who holds it.
pub fn open_pubsub<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
    node: &Node<ipc::Service>,
    name: &str,
    s: &PubSubSettings,
) -> Result<ps_factory::PortFactory<ipc::Service, T, ()>, IpcError> {
    let opened = open_pubsub_as_defined::<T>(node, name, s);
    match opened {
        Err(IpcError::Service { service, detail }) if settings_mismatch(&detail) => {
            let detail = match describe_existing::<T>(node, name, s) {
                Some(d) => format!("{d} ({detail})"),
                None => detail,
            };
            Err(IpcError::Service { service, detail })
        }
        other => other,
    }
}

fn open_pubsub_as_defined<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
    node: &Node<ipc::Service>,
    name: &str,
    s: &PubSubSettings,
) -> Result<ps_factory::PortFactory<ipc::Service, T, ()>, IpcError> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .enable_safe_overflow(SAFE_OVERFLOW)
        .history_size(s.history_size)
        .subscriber_max_buffer_size(s.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(s.subscriber_max_borrowed_samples)
        .max_publishers(s.max_publishers)
        .max_subscribers(s.max_subscribers)
        .max_nodes(s.max_nodes)
        .open_or_create()
        .map_err(|e| map_pubsub_error::<T>(name, e))
}

/// Opens (or creates) the event service beside a data service.
pub fn open_event(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<ev_factory::PortFactory<ipc::Service>, IpcError> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_notifiers(EVENT_MAX_PORTS)
        .max_listeners(EVENT_MAX_PORTS)
        .max_nodes(EVENT_MAX_NODES)
        .open_or_create()
        .map_err(|e| IpcError::Service {
            service: name.to_string(),
            detail: format!("{e:?}"),
        })
}

/// A subscriber to `service` (named `name`) that keeps only the newest sample and is handed
/// the newest one when it connects (buffer 1, history 1): how controllers and the monitor read
/// states and telemetry.
pub fn newest_subscriber<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
    service: &ps_factory::PortFactory<ipc::Service, T, ()>,
    name: &str,
) -> Result<Subscriber<ipc::Service, T, ()>, IpcError> {
    service
        .subscriber_builder()
        .buffer_size(1)
        .history_request(1)
        .create()
        .map_err(|e| port_err(name, e))
}

/// A port of `service` that could not be made, with iceoryx2's reason.
pub(crate) fn port_err(service: &str, e: impl std::fmt::Debug) -> IpcError {
    IpcError::Port {
        service: service.to_string(),
        detail: format!("{e:?}"),
    }
}

type PubSub<T> = ps_factory::PortFactory<ipc::Service, T, ()>;
type Events = ev_factory::PortFactory<ipc::Service>;
type ServerFactories = (
    PubSub<StateMsg>,
    PubSub<InputMsg>,
    PubSub<TelemetryMsg>,
    Events,
    Events,
    Events,
);
type ControllerFactories = (
    PubSub<StateMsg>,
    PubSub<InputMsg>,
    PubSub<TelemetryMsg>,
    Events,
    Events,
);

/// The server's ports: publishes states and telemetry, receives inputs.
pub struct ServerPorts {
    pub node: Node<ipc::Service>,
    pub names: ServiceNames,
    state_pub: Publisher<ipc::Service, StateMsg, ()>,
    state_notifier: Notifier<ipc::Service>,
    telemetry_pub: Publisher<ipc::Service, TelemetryMsg, ()>,
    telemetry_notifier: Notifier<ipc::Service>,
    input_sub: Subscriber<ipc::Service, InputMsg, ()>,
    input_listener: Listener<ipc::Service>,
    /// The state subscribers seen by the last [`Self::rejoin_subscribers`] (iceoryx2 ids).
    known_subscribers: [u128; STATE_SETTINGS.max_subscribers],
    known_len: usize,
    /// Further rejoin checks that notify the state event after a new subscriber was seen (its
    /// listener may be created just after its subscriber).
    wake_rounds: u32,
    // Keep the factories alive as long as the ports.
    _factories: ServerFactories,
}

impl ServerPorts {
    /// Opens the three services and their events for the server.
    pub fn open(opts: &IpcOptions) -> Result<Self, IpcError> {
        let names = ServiceNames::new(&opts.instance);
        let node = create_node(opts, "aeroplant-server")?;
        let state = open_pubsub::<StateMsg>(&node, &names.state, &STATE_SETTINGS)?;
        let input = open_pubsub::<InputMsg>(&node, &names.input, &INPUT_SETTINGS)?;
        let telemetry = open_pubsub::<TelemetryMsg>(&node, &names.telemetry, &TELEMETRY_SETTINGS)?;
        let state_ev = open_event(&node, &names.state)?;
        let input_ev = open_event(&node, &names.input)?;
        let telemetry_ev = open_event(&node, &names.telemetry)?;
        let state_pub = state
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| match format!("{e:?}") {
                t if t.contains("ExceedsMaxSupportedPublishers") => IpcError::AlreadyServed {
                    service: names.state.clone(),
                },
                t => port_err(&names.state, t),
            })?;
        let state_notifier = state_ev
            .notifier_builder()
            .default_event_id(EventId::new(STATE_EVENT))
            .create()
            .map_err(|e| port_err(&names.state, e))?;
        let telemetry_pub = telemetry
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| port_err(&names.telemetry, e))?;
        let telemetry_notifier = telemetry_ev
            .notifier_builder()
            .default_event_id(EventId::new(TELEMETRY_EVENT))
            .create()
            .map_err(|e| port_err(&names.telemetry, e))?;
        let input_sub = input
            .subscriber_builder()
            .buffer_size(INPUT_SETTINGS.subscriber_max_buffer_size)
            .create()
            .map_err(|e| port_err(&names.input, e))?;
        let input_listener = input_ev
            .listener_builder()
            .create()
            .map_err(|e| port_err(&names.input, e))?;
        Ok(Self {
            node,
            names,
            state_pub,
            state_notifier,
            telemetry_pub,
            telemetry_notifier,
            input_sub,
            input_listener,
            known_subscribers: [0; STATE_SETTINGS.max_subscribers],
            known_len: 0,
            wake_rounds: 0,
            _factories: (state, input, telemetry, state_ev, input_ev, telemetry_ev),
        })
    }
}

/// Where the server's ports failed on the step path: small and `Copy`, so that a failure
/// allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PortFailure {
    /// Receiving an input failed.
    Receive,
    /// No sample could be loaned.
    Loan,
    /// Sending a loaned sample failed.
    Send,
    /// Waiting on the input event failed (the listener cannot block).
    Wait,
}

/// The server's side of the services on the step path: none of these allocates.
impl ServerPorts {
    /// Calls `f` for every input that arrived, oldest first.
    #[inline]
    pub fn receive_inputs(&self, f: &mut dyn FnMut(&InputMsg)) -> Result<(), PortFailure> {
        loop {
            match self.input_sub.receive() {
                Ok(Some(sample)) => f(&sample),
                Ok(None) => return Ok(()),
                Err(_) => return Err(PortFailure::Receive),
            }
        }
    }

    /// Publishes one state and notifies the state event.
    #[inline]
    pub fn send_state(&self, state: &StateMsg) -> Result<(), PortFailure> {
        let sample = self
            .state_pub
            .loan_uninit()
            .map_err(|_| PortFailure::Loan)?;
        sample
            .write_payload(*state)
            .send()
            .map_err(|_| PortFailure::Send)?;
        let _ = self.state_notifier.notify();
        Ok(())
    }

    /// Publishes a timing summary and notifies the telemetry event, best effort: nothing is sent
    /// when no sample can be loaned.
    #[inline]
    pub fn send_telemetry(&self, t: &TelemetryMsg) {
        if let Ok(sample) = self.telemetry_pub.loan_uninit() {
            let _ = sample.write_payload(*t).send();
            let _ = self.telemetry_notifier.notify();
        }
    }

    /// Blocks until an input event arrives (`Ok(true)`) or `timeout` passes (`Ok(false)`).
    #[inline]
    pub fn wait_input_event(&self, timeout: Duration) -> Result<bool, PortFailure> {
        match self.input_listener.timed_wait(|_| {}, timeout) {
            Ok(0) => Ok(false),
            Ok(_) => Ok(true),
            Err(_) => Err(PortFailure::Wait),
        }
    }

    /// Lets late subscribers of the state and telemetry connect (and get the history) without
    /// a send; remembers the state subscribers it connected.
    #[inline]
    pub fn refresh_connections(&mut self) {
        self.list_new_subscribers();
        let _ = self.state_pub.update_connections();
        let _ = self.telemetry_pub.update_connections();
    }

    /// Updates the list of known state subscribers; returns whether one was not known.
    fn list_new_subscribers(&mut self) -> bool {
        let mut ids = [0u128; STATE_SETTINGS.max_subscribers];
        let mut len = 0;
        let mut new = false;
        let known = &self.known_subscribers[..self.known_len];
        self._factories.0.dynamic_config().list_subscribers(|d| {
            let id = d.subscriber_id.value();
            if len < ids.len() {
                ids[len] = id;
                len += 1;
            }
            new |= !known.contains(&id);
            CallbackProgression::Continue
        });
        self.known_subscribers = ids;
        self.known_len = len;
        new
    }

    /// A controller that (re)connects while the server waits in lockstep gets the pending
    /// state: new state subscribers are connected (iceoryx2 hands them the history, the last
    /// state) and woken with the state event, for a few checks after each new one. Returns
    /// whether a new subscriber was seen. Allocates nothing.
    pub fn rejoin_subscribers(&mut self) -> bool {
        let new = self.list_new_subscribers();
        if new {
            self.wake_rounds = REJOIN_WAKE_ROUNDS;
        }
        if self.wake_rounds > 0 {
            self.wake_rounds -= 1;
            let _ = self.state_pub.update_connections();
            let _ = self.telemetry_pub.update_connections();
            let _ = self.state_notifier.notify();
        }
        new
    }
}

/// Rejoin checks after a new state subscriber that notify the state event again.
const REJOIN_WAKE_ROUNDS: u32 = 5;

/// A controller's ports: receives states, sends inputs, blocks on the state event.
pub struct ControllerPorts {
    pub node: Node<ipc::Service>,
    pub names: ServiceNames,
    pub controller_id: u32,
    state_sub: Subscriber<ipc::Service, StateMsg, ()>,
    pub state_listener: Listener<ipc::Service>,
    input_pub: Publisher<ipc::Service, InputMsg, ()>,
    input_notifier: Notifier<ipc::Service>,
    telemetry_sub: Subscriber<ipc::Service, TelemetryMsg, ()>,
    watch: std::cell::Cell<HeartbeatWatch>,
    _factories: ControllerFactories,
}

/// What a controller knows of the server's life ([`ControllerPorts::server_liveness`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Liveness {
    /// The heartbeat moved within the allowed time.
    Alive,
    /// No heartbeat seen yet (the server has not started its loop, or never ran).
    NotSeen,
    /// The heartbeat stood still for `silent_s` seconds, longer than
    /// [`HEARTBEAT_MISSES`] × its interval: the server is gone.
    Gone { silent_s: f64 },
}

/// The last heartbeat a controller saw and when (its own CLOCK_MONOTONIC): the liveness rule
/// every controller's ports apply, local ([`ControllerPorts`]) or remote
/// ([`crate::bridge::RemotePorts`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct HeartbeatWatch {
    seen: bool,
    heartbeat: u64,
    interval_ns: u64,
    changed_ns: u64,
}

impl HeartbeatWatch {
    /// Takes in a telemetry message read at `now_ns`: a new heartbeat restarts the watch.
    pub fn observe(&mut self, t: &TelemetryMsg, now_ns: u64) {
        if !self.seen || t.heartbeat != self.heartbeat {
            *self = HeartbeatWatch {
                seen: true,
                heartbeat: t.heartbeat,
                interval_ns: t.heartbeat_interval_ns,
                changed_ns: now_ns,
            };
        }
    }

    /// The server is gone once its heartbeat has stood still for [`HEARTBEAT_MISSES`] ×
    /// `heartbeat_interval_ns` (the default interval when the server sent none).
    pub fn liveness(&self, now_ns: u64) -> Liveness {
        if !self.seen {
            return Liveness::NotSeen;
        }
        let interval = if self.interval_ns > 0 {
            self.interval_ns
        } else {
            HEARTBEAT_INTERVAL_NS
        };
        let silent = now_ns.saturating_sub(self.changed_ns);
        if silent > HEARTBEAT_MISSES * interval {
            Liveness::Gone {
                silent_s: silent as f64 * 1e-9,
            }
        } else {
            Liveness::Alive
        }
    }
}

impl ControllerPorts {
    /// Opens the state and input services as a controller with id `controller_id`. A controller
    /// built against another message layout is refused here with [`IpcError::IncompatibleLayout`].
    pub fn connect(opts: &IpcOptions, controller_id: u32) -> Result<Self, IpcError> {
        let names = ServiceNames::new(&opts.instance);
        let node = create_node(opts, &format!("aeroplant-controller-{controller_id}"))?;
        let state = open_pubsub::<StateMsg>(&node, &names.state, &STATE_SETTINGS)?;
        let input = open_pubsub::<InputMsg>(&node, &names.input, &INPUT_SETTINGS)?;
        let telemetry = open_pubsub::<TelemetryMsg>(&node, &names.telemetry, &TELEMETRY_SETTINGS)?;
        let state_ev = open_event(&node, &names.state)?;
        let input_ev = open_event(&node, &names.input)?;
        let telemetry_sub = newest_subscriber(&telemetry, &names.telemetry)?;
        let state_sub = newest_subscriber(&state, &names.state)?;
        let state_listener = state_ev
            .listener_builder()
            .create()
            .map_err(|e| port_err(&names.state, e))?;
        let input_pub = input
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| port_err(&names.input, e))?;
        let input_notifier = input_ev
            .notifier_builder()
            .default_event_id(EventId::new(INPUT_EVENT))
            .create()
            .map_err(|e| port_err(&names.input, e))?;
        Ok(Self {
            node,
            names,
            controller_id,
            state_sub,
            state_listener,
            input_pub,
            input_notifier,
            telemetry_sub,
            watch: std::cell::Cell::new(HeartbeatWatch::default()),
            _factories: (state, input, telemetry, state_ev, input_ev),
        })
    }

    /// The newest telemetry that arrived, if any; it also feeds [`Self::server_liveness`].
    pub fn latest_telemetry(&self) -> Result<Option<TelemetryMsg>, IpcError> {
        let mut last = None;
        loop {
            match self.telemetry_sub.receive() {
                Ok(Some(t)) => last = Some(*t),
                Ok(None) => break,
                Err(e) => return Err(port_err(&self.names.telemetry, e)),
            }
        }
        if let Some(t) = &last {
            let mut w = self.watch.get();
            w.observe(t, crate::timing::clock::monotonic_now_ns());
            self.watch.set(w);
        }
        Ok(last)
    }

    /// Whether the server is alive, from the telemetry's heartbeat: gone once it has stood
    /// still for [`HEARTBEAT_MISSES`] × `heartbeat_interval_ns` (0.4 s with the server's
    /// defaults). Reads the telemetry; call it whenever a wait for a state times out (every
    /// 100 ms, say), so that a server that died is seen within a second.
    pub fn server_liveness(&self) -> Result<Liveness, IpcError> {
        self.latest_telemetry()?;
        Ok(self
            .watch
            .get()
            .liveness(crate::timing::clock::monotonic_now_ns()))
    }

    /// The newest state that arrived, if any (older ones in the buffer are skipped).
    pub fn latest_state(&self) -> Result<Option<StateMsg>, IpcError> {
        let mut last = None;
        loop {
            match self.state_sub.receive() {
                Ok(Some(s)) => last = Some(*s),
                Ok(None) => return Ok(last),
                Err(e) => return Err(port_err(&self.names.state, e)),
            }
        }
    }

    /// Blocks until the state event fires or `timeout` passes, consumes the events, and returns
    /// the newest state (None on timeout or if the event brought none).
    pub fn wait_state(&self, timeout: Duration) -> Result<Option<StateMsg>, IpcError> {
        if let Some(s) = self.latest_state()? {
            return Ok(Some(s));
        }
        self.state_listener
            .timed_wait(|_| {}, timeout)
            .map_err(|e| port_err(&self.names.state, e))?;
        self.latest_state()
    }

    /// Consumes the pending state events (call after a WaitSet wake-up, before
    /// [`Self::latest_state`]; an unconsumed event wakes the WaitSet again at once).
    pub fn consume_events(&self) -> Result<(), IpcError> {
        self.state_listener
            .try_wait(|_| {})
            .map(|_| ())
            .map_err(|e| port_err(&self.names.state, e))
    }

    /// Sends an input (fills in layout version, controller id and send time) and notifies.
    pub fn send(&self, mut input: InputMsg) -> Result<(), IpcError> {
        input.layout_version = LAYOUT_VERSION;
        input.controller_id = self.controller_id;
        input.send_time_ns = crate::timing::clock::monotonic_now_ns();
        self.send_raw(input)
    }

    /// Sends an input exactly as given (tests use it to send malformed inputs).
    pub fn send_raw(&self, input: InputMsg) -> Result<(), IpcError> {
        let sample = self
            .input_pub
            .loan_uninit()
            .map_err(|e| port_err(&self.names.input, e))?;
        sample
            .write_payload(input)
            .send()
            .map_err(|e| port_err(&self.names.input, e))?;
        let _ = self.input_notifier.notify();
        Ok(())
    }
}

/// A short text naming the input type and layout, for messages.
pub fn input_layout_text() -> String {
    format!(
        "{INPUT_TYPE_NAME} ({} bytes, layout version {LAYOUT_VERSION})",
        std::mem::size_of::<InputMsg>()
    )
}

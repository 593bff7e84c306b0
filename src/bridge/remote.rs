//! A controller's ports over Zenoh, for a controller on another machine: the same calls as
//! [`crate::ipc::ControllerPorts`] (newest state, wait for a state, send an input, the server's
//! liveness from the telemetry's heartbeat), against the keys a bridge serves ([`super::ZenohKeys`]).
//!
//! The session is a Zenoh client of the bridge (it listens on nothing). Every state and
//! telemetry sample is checked against this build's [`Tag`]: another layout is an error that
//! says which, as opening a local service with another layout is.

use super::{message_bytes, message_from_bytes, open_session, zenoh_config, zerr, BridgeError};
use super::{BridgeStatus, Tag, ZenohKeys};
use crate::ipc::{HeartbeatWatch, InputMsg, Liveness, StateMsg, TelemetryMsg, LAYOUT_VERSION};
use crate::timing::clock::monotonic_now_ns;
use std::cell::Cell;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::Sample;
use zenoh::Wait;

/// Where a remote controller finds the bridge.
#[derive(Debug, Clone)]
pub struct RemoteOptions {
    pub instance: String,
    /// The bridge's endpoints (`tcp/HOST:7447`).
    pub connect: Vec<String>,
    /// A Zenoh configuration file (TLS certificates, credentials).
    pub zenoh_config: Option<PathBuf>,
    /// How long to keep trying to reach the bridge.
    pub open_timeout: Duration,
}

impl RemoteOptions {
    pub fn new(instance: &str, endpoint: &str) -> Self {
        Self {
            instance: instance.to_string(),
            connect: vec![endpoint.to_string()],
            zenoh_config: None,
            open_timeout: Duration::from_secs(30),
        }
    }
}

type Sub = Subscriber<FifoChannelHandler<Sample>>;

/// A remote controller's ports.
pub struct RemotePorts {
    pub keys: ZenohKeys,
    pub controller_id: u32,
    session: zenoh::Session,
    state_sub: Sub,
    telemetry_sub: Sub,
    status_sub: Sub,
    input_pub: Publisher<'static>,
    input_tag: String,
    state_tag: Tag,
    telemetry_tag: Tag,
    watch: Cell<HeartbeatWatch>,
}

impl RemotePorts {
    /// Connects to the bridge, retrying until `open_timeout`, and declares the subscribers and
    /// the input publisher.
    pub fn connect(opts: &RemoteOptions, controller_id: u32) -> Result<Self, BridgeError> {
        let keys = ZenohKeys::new(&opts.instance);
        let t0 = Instant::now();
        let session = loop {
            let config = zenoh_config(opts.zenoh_config.as_deref(), "client", &[], &opts.connect)?;
            match open_session(
                config,
                &format!("connecting to {}", opts.connect.join(", ")),
            ) {
                Ok(s) => break s,
                Err(e) if t0.elapsed() >= opts.open_timeout => return Err(e),
                Err(_) => std::thread::sleep(Duration::from_millis(100)),
            }
        };
        let sub = |key: &str| {
            session
                .declare_subscriber(key.to_string())
                .wait()
                .map_err(|e| zerr("subscriber", key, e))
        };
        let state_sub = sub(&keys.state)?;
        let telemetry_sub = sub(&keys.telemetry)?;
        let status_sub = sub(&keys.bridge)?;
        let input_pub = session
            .declare_publisher(keys.input.clone())
            .encoding(zenoh::bytes::Encoding::APPLICATION_OCTET_STREAM)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|e| zerr("publisher", &keys.input, e))?;
        Ok(Self {
            keys,
            controller_id,
            session,
            state_sub,
            telemetry_sub,
            status_sub,
            input_pub,
            input_tag: Tag::input().text(),
            state_tag: Tag::state(),
            telemetry_tag: Tag::telemetry(),
            watch: Cell::new(HeartbeatWatch::default()),
        })
    }

    fn decode<T: super::Message>(key: &str, tag: &Tag, s: &Sample) -> Result<T, BridgeError> {
        let payload = s.payload().to_bytes();
        let attachment = s.attachment().map(|a| a.to_bytes());
        tag.check(attachment.as_deref(), payload.len())
            .map_err(|refusal| BridgeError::Refused {
                key: key.to_string(),
                refusal,
            })?;
        message_from_bytes::<T>(&payload).ok_or_else(|| BridgeError::Refused {
            key: key.to_string(),
            refusal: super::Refusal::Length {
                got: payload.len(),
                expected: tag.size,
            },
        })
    }

    /// The newest state that arrived, if any (older ones are skipped).
    pub fn latest_state(&self) -> Result<Option<StateMsg>, BridgeError> {
        let mut last = None;
        while let Ok(Some(s)) = self.state_sub.try_recv() {
            last = Some(Self::decode(&self.keys.state, &self.state_tag, &s)?);
        }
        Ok(last)
    }

    /// Waits at most `timeout` for a state; returns the newest one that arrived.
    pub fn wait_state(&self, timeout: Duration) -> Result<Option<StateMsg>, BridgeError> {
        if let Some(s) = self.latest_state()? {
            return Ok(Some(s));
        }
        match self.state_sub.recv_timeout(timeout) {
            Ok(Some(s)) => {
                let first = Self::decode(&self.keys.state, &self.state_tag, &s)?;
                Ok(Some(self.latest_state()?.unwrap_or(first)))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(zerr("receive", &self.keys.state, e)),
        }
    }

    /// The newest telemetry that arrived, if any; it also feeds [`Self::server_liveness`].
    pub fn latest_telemetry(&self) -> Result<Option<TelemetryMsg>, BridgeError> {
        let mut last: Option<TelemetryMsg> = None;
        while let Ok(Some(s)) = self.telemetry_sub.try_recv() {
            last = Some(Self::decode(&self.keys.telemetry, &self.telemetry_tag, &s)?);
        }
        if let Some(t) = &last {
            let mut w = self.watch.get();
            w.observe(t, monotonic_now_ns());
            self.watch.set(w);
        }
        Ok(last)
    }

    /// Whether the server (and the bridge between) is alive, from the telemetry's heartbeat,
    /// with the same rule as [`crate::ipc::ControllerPorts::server_liveness`].
    pub fn server_liveness(&self) -> Result<Liveness, BridgeError> {
        self.latest_telemetry()?;
        Ok(self.watch.get().liveness(monotonic_now_ns()))
    }

    /// The bridge's newest status, if one arrived (it is published once a second).
    pub fn bridge_status(&self) -> Option<BridgeStatus> {
        let mut last = None;
        while let Ok(Some(s)) = self.status_sub.try_recv() {
            last = serde_json::from_slice(&s.payload().to_bytes()).ok();
        }
        last
    }

    /// Sends an input (fills in layout version, controller id and send time).
    pub fn send(&self, mut input: InputMsg) -> Result<(), BridgeError> {
        input.layout_version = LAYOUT_VERSION;
        input.controller_id = self.controller_id;
        input.send_time_ns = monotonic_now_ns();
        self.send_raw(input)
    }

    /// Sends an input exactly as given, with this build's tag.
    pub fn send_raw(&self, input: InputMsg) -> Result<(), BridgeError> {
        self.send_bytes(message_bytes(&input), self.input_tag.as_bytes())
    }

    /// Sends any bytes with any attachment on the input key (tests use it to send another
    /// layout).
    pub fn send_bytes(&self, payload: &[u8], attachment: &[u8]) -> Result<(), BridgeError> {
        self.input_pub
            .put(payload)
            .attachment(attachment)
            .wait()
            .map_err(|e| zerr("put", &self.keys.input, e))
    }

    /// Closes the session (also done on drop).
    pub fn close(self) {
        let _ = self.session.close().wait();
    }
}

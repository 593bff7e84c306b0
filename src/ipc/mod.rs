//! iceoryx2 messages and services between the plant server and its controllers.
//!
//! - [`messages`]: the `#[repr(C)]` state, input and telemetry messages with versioned type names.
//! - [`services`]: service names (`aeroplant/<instance>/state|input|telemetry`), the one shared
//!   definition of their settings, the server's and a controller's ports.
//! - [`describe`]: the FMI-like variable list (name, unit, type, byte offset, causality, limits).

pub mod describe;
pub mod messages;
pub mod services;

pub use messages::{InputMsg, StateMsg, TelemetryMsg, LAYOUT_VERSION};
pub use services::{
    ControllerPorts, HeartbeatWatch, IpcOptions, Liveness, PortFailure, ServerPorts, ServiceNames,
};

/// Errors of the IPC area.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// A name is not valid for iceoryx2.
    #[error("invalid {what} {name:?} for iceoryx2")]
    BadName { what: &'static str, name: String },
    /// The iceoryx2 node could not be created.
    #[error("cannot create the iceoryx2 node: {0}")]
    Node(String),
    /// The service exists with another message layout (a client built against another version).
    #[error(
        "service {service} exists with another message layout: this process uses {ours} \
         ({size} bytes, alignment {align}); the peer was built against another aeroplant message \
         layout, rebuild both from the same version ({detail})"
    )]
    IncompatibleLayout {
        service: String,
        ours: String,
        size: usize,
        align: usize,
        detail: String,
    },
    /// Another server already publishes this instance's state.
    #[error("another server already serves {service}; pick another --instance")]
    AlreadyServed { service: String },
    /// The service could not be opened or created.
    #[error("cannot open service {service}: {detail}")]
    Service { service: String, detail: String },
    /// A port could not be created or used.
    #[error("port on service {service}: {detail}")]
    Port { service: String, detail: String },
}

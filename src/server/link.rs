//! The iceoryx2 transport of the executive: [`ServerPorts`] as a [`Link`].
//!
//! The adapter lives here, beside the serve loop, so that the IPC area knows nothing of the
//! executive and the executive knows the IPC area only through its message types.

use crate::executive::{Link, LinkError, WaitOutcome};
use crate::ipc::{InputMsg, PortFailure, ServerPorts, StateMsg, TelemetryMsg};
use std::time::Duration;

impl Link for ServerPorts {
    fn drain_inputs(&mut self, f: &mut dyn FnMut(&InputMsg)) -> Result<(), LinkError> {
        self.receive_inputs(f).map_err(|_| LinkError::Receive)
    }
    fn publish_state(&mut self, state: &StateMsg) -> Result<(), LinkError> {
        self.send_state(state).map_err(|e| match e {
            PortFailure::Loan => LinkError::Loan,
            PortFailure::Receive | PortFailure::Send | PortFailure::Wait => LinkError::Send,
        })
    }
    fn publish_telemetry(&mut self, t: &TelemetryMsg) {
        self.send_telemetry(t);
    }
    fn wait_for_input(&mut self, timeout_ns: u64) -> WaitOutcome {
        match self.wait_input_event(Duration::from_nanos(timeout_ns)) {
            Ok(false) => WaitOutcome::TimedOut,
            Ok(true) => WaitOutcome::Woke,
            Err(_) => WaitOutcome::Unsupported,
        }
    }
    fn update_connections(&mut self) {
        self.refresh_connections();
    }
    fn rejoin(&mut self) -> bool {
        self.rejoin_subscribers()
    }
}

//! What the executive needs from the transport: drain inputs, publish a state, wait for an input.
//! [`crate::ipc::ServerPorts`] is the iceoryx2 implementation ([`crate::server::link`]);
//! [`MemoryLink`] keeps everything in the process (in-process tests with a mock clock).

use crate::ipc::{InputMsg, StateMsg, TelemetryMsg};

/// A transport failure on the step path: small and `Copy`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LinkError {
    #[error("receiving inputs failed")]
    Receive,
    #[error("no sample could be loaned for the state")]
    Loan,
    #[error("sending the state failed")]
    Send,
}

/// What a wait for an input ended with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitOutcome {
    /// An input event arrived.
    Woke,
    /// The timeout passed.
    TimedOut,
    /// This link cannot block (the executive falls back to its clock).
    Unsupported,
}

/// The transport seen from the executive. Every method is called on the step thread and must
/// not allocate.
pub trait Link {
    /// Calls `f` for every input that arrived, oldest first.
    fn drain_inputs(&mut self, f: &mut dyn FnMut(&InputMsg)) -> Result<(), LinkError>;
    /// Publishes one state and notifies the listeners.
    fn publish_state(&mut self, state: &StateMsg) -> Result<(), LinkError>;
    /// Publishes a timing summary (best effort).
    fn publish_telemetry(&mut self, t: &TelemetryMsg);
    /// Blocks until an input event arrives or `timeout_ns` passes.
    fn wait_for_input(&mut self, timeout_ns: u64) -> WaitOutcome;
    /// Lets late subscribers connect (and get the history) without a send.
    fn update_connections(&mut self);
    /// Called while the executive waits in lockstep: lets new state subscribers connect, so
    /// that they get the pending state (the history), and wakes them with the state event.
    /// Returns whether a new subscriber was found. Must not allocate.
    fn rejoin(&mut self) -> bool {
        false
    }
}

/// An in-process link: inputs are queued by the test, states are kept.
#[derive(Default)]
pub struct MemoryLink {
    pub pending: std::collections::VecDeque<InputMsg>,
    pub published: Vec<StateMsg>,
    pub telemetry: Vec<TelemetryMsg>,
    /// Called after every published state to produce the controllers' answers (a test's
    /// controller model); its inputs are queued for the next drain.
    #[allow(clippy::type_complexity)]
    pub responder: Option<Box<dyn FnMut(&StateMsg) -> Option<InputMsg>>>,
}

impl Link for MemoryLink {
    fn drain_inputs(&mut self, f: &mut dyn FnMut(&InputMsg)) -> Result<(), LinkError> {
        while let Some(i) = self.pending.pop_front() {
            f(&i);
        }
        Ok(())
    }
    fn publish_state(&mut self, state: &StateMsg) -> Result<(), LinkError> {
        self.published.push(*state);
        if let Some(r) = self.responder.as_mut() {
            if let Some(i) = r(state) {
                self.pending.push_back(i);
            }
        }
        Ok(())
    }
    fn publish_telemetry(&mut self, t: &TelemetryMsg) {
        self.telemetry.push(*t);
    }
    fn wait_for_input(&mut self, _timeout_ns: u64) -> WaitOutcome {
        WaitOutcome::Unsupported
    }
    fn update_connections(&mut self) {}
}

//! The monitor's subscriptions: telemetry, state and (when a slot is free) input, each opened with
//! the services' one shared definition (`crate::ipc::services`), the way a controller opens them,
//! but with subscribers only.

use super::MonitorState;
use crate::ipc::services::{
    create_node, newest_subscriber, open_pubsub, port_err, ServiceNames, INPUT_SETTINGS,
    STATE_SETTINGS, TELEMETRY_SETTINGS,
};
use crate::ipc::{InputMsg, IpcError, IpcOptions, StateMsg, TelemetryMsg};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe as ps_factory;

type PubSub<T> = ps_factory::PortFactory<ipc::Service, T, ()>;

/// Subscribers to one instance's services.
pub struct MonitorPorts {
    pub names: ServiceNames,
    telemetry: Subscriber<ipc::Service, TelemetryMsg, ()>,
    state: Subscriber<ipc::Service, StateMsg, ()>,
    input: Option<Subscriber<ipc::Service, InputMsg, ()>>,
    // Declared after the ports so that they are dropped first.
    _factories: (PubSub<TelemetryMsg>, PubSub<StateMsg>, PubSub<InputMsg>),
    _node: Node<ipc::Service>,
}

impl MonitorPorts {
    /// Subscribes to the instance's telemetry and state (history 1: the newest of each at once
    /// if the server runs) and, if the input service has a subscriber slot left, its inputs.
    pub fn open(opts: &IpcOptions) -> Result<Self, IpcError> {
        let names = ServiceNames::new(&opts.instance);
        let node = create_node(opts, "aeroplant-monitor")?;
        let tel = open_pubsub::<TelemetryMsg>(&node, &names.telemetry, &TELEMETRY_SETTINGS)?;
        let state = open_pubsub::<StateMsg>(&node, &names.state, &STATE_SETTINGS)?;
        let input = open_pubsub::<InputMsg>(&node, &names.input, &INPUT_SETTINGS)?;
        let telemetry = newest_subscriber(&tel, &names.telemetry)?;
        let state_sub = newest_subscriber(&state, &names.state)?;
        // The server holds one of the input service's two subscriber slots; without the other
        // the monitor runs on without the controller list.
        let input_sub = input
            .subscriber_builder()
            .buffer_size(INPUT_SETTINGS.subscriber_max_buffer_size)
            .create()
            .ok();
        Ok(Self {
            names,
            telemetry,
            state: state_sub,
            input: input_sub,
            _factories: (tel, state, input),
            _node: node,
        })
    }

    /// Whether the controllers' inputs are seen.
    pub fn sees_inputs(&self) -> bool {
        self.input.is_some()
    }

    /// Drains every subscriber into `st`; returns whether anything new arrived.
    pub fn poll(&self, st: &mut MonitorState) -> Result<bool, IpcError> {
        let mut any = false;
        loop {
            match self.state.receive() {
                Ok(Some(s)) => {
                    st.on_state(&s);
                    any = true;
                }
                Ok(None) => break,
                Err(e) => return Err(port_err(&self.names.state, e)),
            }
        }
        loop {
            match self.telemetry.receive() {
                Ok(Some(t)) => {
                    st.on_telemetry(&t);
                    any = true;
                }
                Ok(None) => break,
                Err(e) => return Err(port_err(&self.names.telemetry, e)),
            }
        }
        if let Some(sub) = &self.input {
            loop {
                match sub.receive() {
                    Ok(Some(i)) => {
                        st.on_input(&i);
                        any = true;
                    }
                    Ok(None) => break,
                    Err(e) => return Err(port_err(&self.names.input, e)),
                }
            }
        }
        st.sees_inputs = self.sees_inputs();
        Ok(any)
    }
}

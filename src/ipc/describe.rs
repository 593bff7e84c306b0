//! The model description: every state and input variable with its name, unit, type, byte offset,
//! count, causality and limits, in the spirit of an FMI `modelDescription.xml` (FMI 2.0 §2.2.7:
//! causality `output` for what the plant publishes, `input` for what it takes, `parameter` for the
//! header fields a controller must set). Offsets come from `core::mem::offset_of!`, so the table
//! cannot drift from the Rust layout; a mirror in another language is checked against it.

use super::messages::*;
use super::services::ServiceNames;
use crate::plant_io::PlantDescription;
use serde::Serialize;
use std::mem::{offset_of, size_of};

/// One variable of a message.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Variable {
    pub name: String,
    pub unit: &'static str,
    /// Element type: `u32`, `u64` or `f64`.
    #[serde(rename = "type")]
    pub ty: &'static str,
    /// Byte offset in the message.
    pub offset: usize,
    /// Number of elements (1 for a scalar; arrays are flattened row-major).
    pub count: usize,
    pub causality: &'static str,
    pub description: &'static str,
    /// Lower limit, if any (from the plant description).
    pub min: Option<f64>,
    pub max: Option<f64>,
    /// Names of the elements, where they have names (control surfaces, lifting surfaces).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub elements: Vec<String>,
}

/// One message's layout.
#[derive(Debug, Clone, Serialize)]
pub struct MessageDescription {
    pub type_name: &'static str,
    pub size: usize,
    pub align: usize,
    pub service: String,
    pub variables: Vec<Variable>,
}

/// The whole description.
#[derive(Debug, Clone, Serialize)]
pub struct ModelDescription {
    pub layout_version: u32,
    pub instance: String,
    pub services: ServicesDescription,
    pub state: MessageDescription,
    pub input: MessageDescription,
    pub telemetry: MessageDescription,
    /// The plant's time step, s (None when no plant could be built).
    pub dt_s: Option<f64>,
    pub state_flags: Vec<(&'static str, u32)>,
    pub input_channels: Vec<(&'static str, u32)>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ServicesDescription {
    pub state: String,
    pub input: String,
    pub telemetry: String,
    pub state_event_id: usize,
    pub input_event_id: usize,
    pub telemetry_event_id: usize,
}

fn var(
    name: &str,
    unit: &'static str,
    ty: &'static str,
    offset: usize,
    count: usize,
    causality: &'static str,
    description: &'static str,
) -> Variable {
    Variable {
        name: name.to_string(),
        unit,
        ty,
        offset,
        count,
        causality,
        description,
        min: None,
        max: None,
        elements: Vec::new(),
    }
}

fn state_vars(d: Option<&PlantDescription>) -> Vec<Variable> {
    use crate::plant_io::{MAX_BEAM_NODES as N, MAX_CONTROLS as C, MAX_SURFACES as S};
    let o = "output";
    let h = offset_of!(StateMsg, header);
    let mut v = vec![
        var(
            "header.layout_version",
            "1",
            "u32",
            h + offset_of!(StateHeader, layout_version),
            1,
            o,
            "message layout version",
        ),
        var(
            "header.flags",
            "1",
            "u32",
            h + offset_of!(StateHeader, flags),
            1,
            o,
            "state flag bits",
        ),
        var(
            "header.step",
            "1",
            "u64",
            h + offset_of!(StateHeader, step),
            1,
            o,
            "step index (0 = initial)",
        ),
        var(
            "header.sim_time_s",
            "s",
            "f64",
            h + offset_of!(StateHeader, sim_time_s),
            1,
            o,
            "simulation time at the end of the step",
        ),
        var(
            "header.dt_s",
            "s",
            "f64",
            h + offset_of!(StateHeader, dt_s),
            1,
            o,
            "time step",
        ),
        var(
            "header.scheduled_tick_ns",
            "ns",
            "u64",
            h + offset_of!(StateHeader, scheduled_tick_ns),
            1,
            o,
            "scheduled start, CLOCK_MONOTONIC",
        ),
        var(
            "header.publish_time_ns",
            "ns",
            "u64",
            h + offset_of!(StateHeader, publish_time_ns),
            1,
            o,
            "publish time, CLOCK_MONOTONIC",
        ),
        var(
            "header.surface_count",
            "1",
            "u32",
            h + offset_of!(StateHeader, surface_count),
            1,
            o,
            "lifting surfaces reported",
        ),
        var(
            "header.control_count",
            "1",
            "u32",
            h + offset_of!(StateHeader, control_count),
            1,
            o,
            "control surfaces accepted",
        ),
        var(
            "header.node_count",
            "1",
            "u32",
            h + offset_of!(StateHeader, node_count),
            1,
            o,
            "beam nodes reported",
        ),
        var(
            "header.controllers_connected",
            "1",
            "u32",
            h + offset_of!(StateHeader, controllers_connected),
            1,
            o,
            "controllers connected and not silent",
        ),
        var(
            "header.inputs_rejected_total",
            "1",
            "u64",
            h + offset_of!(StateHeader, inputs_rejected_total),
            1,
            o,
            "inputs rejected since start",
        ),
        var(
            "header.overruns_total",
            "1",
            "u64",
            h + offset_of!(StateHeader, overruns_total),
            1,
            o,
            "overruns since start",
        ),
        var(
            "position_m",
            "m",
            "f64",
            offset_of!(StateMsg, position_m),
            3,
            o,
            "body origin position in G",
        ),
        var(
            "velocity_m_s",
            "m/s",
            "f64",
            offset_of!(StateMsg, velocity_m_s),
            3,
            o,
            "body origin velocity in G",
        ),
        var(
            "alpha_rad",
            "rad",
            "f64",
            offset_of!(StateMsg, alpha_rad),
            1,
            o,
            "angle of attack of the body frame",
        ),
        var(
            "pitch_rate_rad_s",
            "rad/s",
            "f64",
            offset_of!(StateMsg, pitch_rate_rad_s),
            1,
            o,
            "pitch rate",
        ),
        var(
            "free_stream_m_s",
            "m/s",
            "f64",
            offset_of!(StateMsg, free_stream_m_s),
            1,
            o,
            "free-stream speed",
        ),
        var(
            "applied_control_rad",
            "rad",
            "f64",
            offset_of!(StateMsg, applied_control_rad),
            C,
            o,
            "control deflections applied this step",
        ),
        var(
            "cl",
            "1",
            "f64",
            offset_of!(StateMsg, cl),
            S,
            o,
            "per-surface lift coefficient",
        ),
        var(
            "cd",
            "1",
            "f64",
            offset_of!(StateMsg, cd),
            S,
            o,
            "per-surface induced drag coefficient",
        ),
        var(
            "cm",
            "1",
            "f64",
            offset_of!(StateMsg, cm),
            S,
            o,
            "per-surface pitching moment coefficient",
        ),
        var(
            "lift_n",
            "N",
            "f64",
            offset_of!(StateMsg, lift_n),
            S,
            o,
            "per-surface lift",
        ),
        var(
            "tip_displacement_m",
            "m",
            "f64",
            offset_of!(StateMsg, tip_displacement_m),
            3 * S,
            o,
            "per-surface tip displacement [surface][xyz], body frame a",
        ),
        var(
            "wake_rows",
            "1",
            "u32",
            offset_of!(StateMsg, wake_rows),
            S,
            o,
            "wake rows kept per surface",
        ),
        var(
            "node_displacement_m",
            "m",
            "f64",
            offset_of!(StateMsg, node_displacement_m),
            3 * N,
            o,
            "beam nodal displacements [node][xyz], body frame a",
        ),
        var(
            "node_rotation_rad",
            "rad",
            "f64",
            offset_of!(StateMsg, node_rotation_rad),
            3 * N,
            o,
            "beam nodal rotation vectors [node][xyz]",
        ),
    ];
    if let Some(d) = d {
        for x in v.iter_mut() {
            if x.name == "applied_control_rad" {
                x.elements = d.controls.iter().map(|c| c.name.clone()).collect();
            }
            if ["cl", "cd", "cm", "lift_n", "wake_rows"].contains(&x.name.as_str()) {
                x.elements = d.surfaces.clone();
            }
        }
    }
    v
}

fn input_vars(d: Option<&PlantDescription>) -> Vec<Variable> {
    use crate::plant_io::MAX_CONTROLS as C;
    let (p, i) = ("parameter", "input");
    let mut v = vec![
        var(
            "layout_version",
            "1",
            "u32",
            offset_of!(InputMsg, layout_version),
            1,
            p,
            "must equal the server's layout version",
        ),
        var(
            "controller_id",
            "1",
            "u32",
            offset_of!(InputMsg, controller_id),
            1,
            p,
            "controller identity",
        ),
        var(
            "step_answered",
            "1",
            "u64",
            offset_of!(InputMsg, step_answered),
            1,
            p,
            "state step this input answers",
        ),
        var(
            "send_time_ns",
            "ns",
            "u64",
            offset_of!(InputMsg, send_time_ns),
            1,
            p,
            "send time, CLOCK_MONOTONIC",
        ),
        var(
            "channels",
            "1",
            "u32",
            offset_of!(InputMsg, channels),
            1,
            p,
            "channel bits: controls 0..7, gust 30, motion 31",
        ),
        var(
            "gust_kind",
            "1",
            "u32",
            offset_of!(InputMsg, gust_kind),
            1,
            i,
            "0 none, 1 constant, 2 one-minus-cosine",
        ),
        var(
            "control_deflection_rad",
            "rad",
            "f64",
            offset_of!(InputMsg, control_deflection_rad),
            C,
            i,
            "control deflections, trailing edge down positive",
        ),
        var(
            "gust_amplitude_m_s",
            "m/s",
            "f64",
            offset_of!(InputMsg, gust_amplitude_m_s),
            1,
            i,
            "peak vertical gust velocity",
        ),
        var(
            "gust_length_m",
            "m",
            "f64",
            offset_of!(InputMsg, gust_length_m),
            1,
            i,
            "gust length",
        ),
        var(
            "gust_front_x_m",
            "m",
            "f64",
            offset_of!(InputMsg, gust_front_x_m),
            1,
            i,
            "inertial x of the gust front at t = 0",
        ),
        var(
            "plunge_m",
            "m",
            "f64",
            offset_of!(InputMsg, plunge_m),
            1,
            i,
            "prescribed plunge",
        ),
        var(
            "plunge_rate_m_s",
            "m/s",
            "f64",
            offset_of!(InputMsg, plunge_rate_m_s),
            1,
            i,
            "prescribed plunge rate",
        ),
        var(
            "plunge_accel_m_s2",
            "m/s2",
            "f64",
            offset_of!(InputMsg, plunge_accel_m_s2),
            1,
            i,
            "prescribed plunge acceleration",
        ),
        var(
            "pitch_rad",
            "rad",
            "f64",
            offset_of!(InputMsg, pitch_rad),
            1,
            i,
            "prescribed pitch added to trim",
        ),
        var(
            "pitch_rate_rad_s",
            "rad/s",
            "f64",
            offset_of!(InputMsg, pitch_rate_rad_s),
            1,
            i,
            "prescribed pitch rate",
        ),
        var(
            "pitch_accel_rad_s2",
            "rad/s2",
            "f64",
            offset_of!(InputMsg, pitch_accel_rad_s2),
            1,
            i,
            "prescribed pitch acceleration",
        ),
    ];
    v[5].min = Some(0.0);
    v[5].max = Some(2.0);
    if let Some(d) = d {
        let ctl = &mut v[6];
        ctl.elements = d.controls.iter().map(|c| c.name.clone()).collect();
        ctl.min = d.controls.iter().map(|c| c.min_rad).reduce(f64::max);
        ctl.max = d.controls.iter().map(|c| c.max_rad).reduce(f64::min);
        v[7].min = Some(-d.max_gust_m_s);
        v[7].max = Some(d.max_gust_m_s);
    }
    v
}

fn telemetry_vars() -> Vec<Variable> {
    let o = "output";
    let mut v = vec![
        var(
            "layout_version",
            "1",
            "u32",
            offset_of!(TelemetryMsg, layout_version),
            1,
            o,
            "message layout version",
        ),
        var(
            "controllers_connected",
            "1",
            "u32",
            offset_of!(TelemetryMsg, controllers_connected),
            1,
            o,
            "controllers connected",
        ),
        var(
            "step",
            "1",
            "u64",
            offset_of!(TelemetryMsg, step),
            1,
            o,
            "last step",
        ),
        var(
            "sim_time_s",
            "s",
            "f64",
            offset_of!(TelemetryMsg, sim_time_s),
            1,
            o,
            "simulation time",
        ),
        var(
            "achieved_rtf",
            "1",
            "f64",
            offset_of!(TelemetryMsg, achieved_rtf),
            1,
            o,
            "simulated over wall time",
        ),
        var(
            "overruns",
            "1",
            "u64",
            offset_of!(TelemetryMsg, overruns),
            1,
            o,
            "overruns",
        ),
        var(
            "compute_overruns",
            "1",
            "u64",
            offset_of!(TelemetryMsg, compute_overruns),
            1,
            o,
            "overruns caused by a long step",
        ),
        var(
            "late_start_overruns",
            "1",
            "u64",
            offset_of!(TelemetryMsg, late_start_overruns),
            1,
            o,
            "overruns caused by a late start",
        ),
        var(
            "skipped_ticks",
            "1",
            "u64",
            offset_of!(TelemetryMsg, skipped_ticks),
            1,
            o,
            "ticks skipped",
        ),
        var(
            "inputs_rejected",
            "1",
            "u64",
            offset_of!(TelemetryMsg, inputs_rejected),
            1,
            o,
            "inputs rejected",
        ),
    ];
    for (name, off) in [
        ("step_us", offset_of!(TelemetryMsg, step_us)),
        ("lateness_us", offset_of!(TelemetryMsg, lateness_us)),
        ("round_trip_us", offset_of!(TelemetryMsg, round_trip_us)),
        (
            "floor_lateness_us",
            offset_of!(TelemetryMsg, floor_lateness_us),
        ),
    ] {
        v.push(var(
            &format!("{name}.p50_us"),
            "us",
            "f64",
            off + offset_of!(PercentilesMsg, p50_us),
            1,
            o,
            "median",
        ));
        v.push(var(
            &format!("{name}.p90_us"),
            "us",
            "f64",
            off + offset_of!(PercentilesMsg, p90_us),
            1,
            o,
            "90th percentile",
        ));
        v.push(var(
            &format!("{name}.p99_us"),
            "us",
            "f64",
            off + offset_of!(PercentilesMsg, p99_us),
            1,
            o,
            "99th percentile",
        ));
        v.push(var(
            &format!("{name}.p99_9_us"),
            "us",
            "f64",
            off + offset_of!(PercentilesMsg, p99_9_us),
            1,
            o,
            "99.9th percentile",
        ));
        v.push(var(
            &format!("{name}.max_us"),
            "us",
            "f64",
            off + offset_of!(PercentilesMsg, max_us),
            1,
            o,
            "maximum",
        ));
        v.push(var(
            &format!("{name}.count"),
            "1",
            "u64",
            off + offset_of!(PercentilesMsg, count),
            1,
            o,
            "samples",
        ));
    }
    v
}

/// Builds the description of one instance, with limits from the plant when there is one.
pub fn describe(instance: &str, plant: Option<&PlantDescription>) -> ModelDescription {
    let names = ServiceNames::new(instance);
    ModelDescription {
        layout_version: LAYOUT_VERSION,
        instance: instance.to_string(),
        services: ServicesDescription {
            state: names.state.clone(),
            input: names.input.clone(),
            telemetry: names.telemetry.clone(),
            state_event_id: super::services::STATE_EVENT,
            input_event_id: super::services::INPUT_EVENT,
            telemetry_event_id: super::services::TELEMETRY_EVENT,
        },
        state: MessageDescription {
            type_name: STATE_TYPE_NAME,
            size: size_of::<StateMsg>(),
            align: std::mem::align_of::<StateMsg>(),
            service: names.state,
            variables: state_vars(plant),
        },
        input: MessageDescription {
            type_name: INPUT_TYPE_NAME,
            size: size_of::<InputMsg>(),
            align: std::mem::align_of::<InputMsg>(),
            service: names.input,
            variables: input_vars(plant),
        },
        telemetry: MessageDescription {
            type_name: TELEMETRY_TYPE_NAME,
            size: size_of::<TelemetryMsg>(),
            align: std::mem::align_of::<TelemetryMsg>(),
            service: names.telemetry,
            variables: telemetry_vars(),
        },
        dt_s: plant.map(|p| p.dt_s),
        state_flags: vec![
            ("overrun", flags::OVERRUN),
            ("controller_timeout", flags::CONTROLLER_TIMEOUT),
            ("rejected_input", flags::REJECTED_INPUT),
            ("diverged", flags::DIVERGED),
            ("shutting_down", flags::SHUTTING_DOWN),
            ("controller_silent", flags::CONTROLLER_SILENT),
            ("initial", flags::INITIAL),
        ],
        input_channels: vec![
            ("controls", channels::CONTROLS),
            ("gust", channels::GUST),
            ("motion", channels::MOTION),
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn elem_size(ty: &str) -> usize {
        if ty == "u32" {
            4
        } else {
            8
        }
    }

    /// The variables tile each message exactly: sorted by offset, each starts where the previous
    /// ends and the last ends at `size_of` (no hole, no overlap; the messages are `#[repr(C)]`
    /// with explicit padding only).
    #[test]
    fn variables_tile_every_message() {
        let d = describe("x", None);
        for m in [&d.state, &d.input, &d.telemetry] {
            let mut vars = m.variables.clone();
            vars.sort_by_key(|v| v.offset);
            let mut end = 0;
            for v in &vars {
                assert_eq!(v.offset, end, "{} in {}", v.name, m.type_name);
                end = v.offset + v.count * elem_size(v.ty);
            }
            assert_eq!(end, m.size, "{}", m.type_name);
        }
    }
}

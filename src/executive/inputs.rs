//! The controller table: a fixed array of slots (no allocation after start-up), input
//! validation against the plant's limits, silence detection and the merge into [`PlantInputs`].
//!
//! Newest value wins per controller: every accepted input replaces that controller's values for
//! the channels it commands. Two controllers commanding the same channel is resolved by the
//! lower controller id (slots are kept sorted by id, so the merge order is deterministic).
//!
//! Which inputs answer a lockstep step is [`ANSWER_RULE`]: the same for the initial state and
//! every step, so that a controller whose inputs are all rejected never hangs the run, and its
//! rejections are counted per reason (here, in the telemetry and in the report).

use crate::config::server::{SilentPolicy, MAX_CONTROLLERS};
use crate::ipc::messages::channels;
use crate::ipc::{InputMsg, LAYOUT_VERSION};
use crate::plant_io::{
    GustCommand, GustKind, MotionCommand, PlantDescription, PlantInputs, MAX_CONTROLS, MAX_ENGINES,
};
use serde::Serialize;

/// Which inputs count as a lockstep answer: part of the protocol, so it lives with the messages.
pub use crate::ipc::messages::ANSWER_RULE;

/// Why an input was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejection {
    LayoutVersion,
    UnknownChannel,
    NonFinite,
    OutOfLimits,
    TableFull,
}

pub use crate::ipc::messages::REJECTION_REASONS;

impl Rejection {
    /// Every reason, in the order of the per-reason counter arrays.
    pub const ALL: [Rejection; REJECTION_REASONS] = [
        Rejection::LayoutVersion,
        Rejection::UnknownChannel,
        Rejection::NonFinite,
        Rejection::OutOfLimits,
        Rejection::TableFull,
    ];

    /// This reason's index in the per-reason counter arrays.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The reason's key in the report and the telemetry description.
    pub fn as_str(self) -> &'static str {
        crate::ipc::messages::REJECTION_REASON_NAMES[self.index()]
    }

    /// Its code in the telemetry's `last_rejection_reason` (0 = none).
    pub fn code(self) -> u32 {
        self as u32 + 1
    }
}

/// Rejected inputs counted per reason (indexed by [`Rejection::index`]); serialized as an
/// object keyed by [`Rejection::as_str`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RejectionCounts(pub [u64; REJECTION_REASONS]);

impl RejectionCounts {
    pub fn add(&mut self, r: Rejection) {
        self.0[r.index()] += 1;
    }
    pub fn get(&self, r: Rejection) -> u64 {
        self.0[r.index()]
    }
    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }
}

impl Serialize for RejectionCounts {
    fn serialize<S: serde::Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = ser.serialize_map(Some(REJECTION_REASONS))?;
        for r in Rejection::ALL {
            m.serialize_entry(r.as_str(), &self.get(r))?;
        }
        m.end()
    }
}

/// "82 layout_version (last: layout version 5, expected 3), 1 non_finite", or "none".
impl std::fmt::Display for RejectionCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.total() == 0 {
            return write!(f, "none");
        }
        let mut first = true;
        for r in Rejection::ALL {
            let n = self.get(r);
            if n > 0 {
                write!(f, "{}{n} {}", if first { "" } else { ", " }, r.as_str())?;
                first = false;
            }
        }
        Ok(())
    }
}

/// What one controller's inputs were, for a lockstep timeout's message: `Copy`, so that the
/// error raised in the loop allocates nothing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Arrivals {
    pub accepted: u64,
    pub rejected: RejectionCounts,
    /// The `layout_version` of the last input rejected for it (0: none).
    pub last_bad_layout: u32,
}

impl std::fmt::Display for Arrivals {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} input(s) accepted, {} rejected",
            self.accepted,
            self.rejected.total()
        )?;
        if self.rejected.total() > 0 {
            write!(f, " ({}", self.rejected)?;
            if self.rejected.get(Rejection::LayoutVersion) > 0 {
                write!(
                    f,
                    "; last had layout version {}, expected {LAYOUT_VERSION}",
                    self.last_bad_layout
                )?;
            }
            write!(f, ")")?;
        }
        Ok(())
    }
}

/// Input limits and the values the plant holds where no controller commands, from the plant
/// description.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    pub control_count: usize,
    pub min_rad: [f64; MAX_CONTROLS],
    pub max_rad: [f64; MAX_CONTROLS],
    /// Deflections the plant holds (trim), rad: a control no controller commands stays there.
    pub held_rad: [f64; MAX_CONTROLS],
    pub max_gust_m_s: f64,
    pub engine_count: usize,
    pub max_thrust_n: [f64; MAX_ENGINES],
    /// Thrust the plant holds (configured or trimmed), N.
    pub held_thrust_n: [f64; MAX_ENGINES],
}

impl Limits {
    pub fn from_description(d: &PlantDescription) -> Self {
        let mut min_rad = [0.0; MAX_CONTROLS];
        let mut max_rad = [0.0; MAX_CONTROLS];
        let mut held_rad = [0.0; MAX_CONTROLS];
        let n = d.controls.len().min(MAX_CONTROLS);
        for (i, c) in d.controls.iter().take(n).enumerate() {
            min_rad[i] = c.min_rad;
            max_rad[i] = c.max_rad;
            held_rad[i] = c.held_rad;
        }
        let mut max_thrust_n = [0.0; MAX_ENGINES];
        let mut held_thrust_n = [0.0; MAX_ENGINES];
        let ne = d.engines.len().min(MAX_ENGINES);
        for (k, e) in d.engines.iter().take(ne).enumerate() {
            max_thrust_n[k] = e.max_thrust_n;
            held_thrust_n[k] = e.held_thrust_n;
        }
        Self {
            control_count: n,
            min_rad,
            max_rad,
            held_rad,
            max_gust_m_s: d.max_gust_m_s,
            engine_count: ne,
            max_thrust_n,
            held_thrust_n,
        }
    }

    /// Channel bits of the engines the plant has.
    fn engine_bits(&self) -> u32 {
        ((1u32 << self.engine_count) - 1) << channels::THRUST_SHIFT
    }

    /// Checks one input; `Ok` if every commanded value is finite and within limits.
    pub fn check(&self, i: &InputMsg) -> Result<(), Rejection> {
        if i.layout_version != LAYOUT_VERSION {
            return Err(Rejection::LayoutVersion);
        }
        let allowed = ((1u32 << self.control_count) - 1)
            | self.engine_bits()
            | channels::GUST
            | channels::MOTION;
        if i.channels & !allowed != 0 {
            return Err(Rejection::UnknownChannel);
        }
        for k in 0..self.engine_count {
            if i.channels & (1 << (channels::THRUST_SHIFT as usize + k)) != 0 {
                let t = i.thrust_n[k];
                if !t.is_finite() {
                    return Err(Rejection::NonFinite);
                }
                if !(0.0..=self.max_thrust_n[k]).contains(&t) {
                    return Err(Rejection::OutOfLimits);
                }
            }
        }
        for k in 0..self.control_count {
            if i.channels & (1 << k) != 0 {
                let d = i.control_deflection_rad[k];
                if !d.is_finite() {
                    return Err(Rejection::NonFinite);
                }
                if d < self.min_rad[k] || d > self.max_rad[k] {
                    return Err(Rejection::OutOfLimits);
                }
            }
        }
        if i.channels & channels::GUST != 0 {
            let g = [i.gust_amplitude_m_s, i.gust_length_m, i.gust_front_x_m];
            if g.iter().any(|x| !x.is_finite()) {
                return Err(Rejection::NonFinite);
            }
            if i.gust_kind > 2
                || i.gust_amplitude_m_s.abs() > self.max_gust_m_s
                || (i.gust_kind == 2 && i.gust_length_m <= 0.0)
            {
                return Err(Rejection::OutOfLimits);
            }
        }
        if i.channels & channels::MOTION != 0 {
            let m = [
                i.plunge_m,
                i.plunge_rate_m_s,
                i.plunge_accel_m_s2,
                i.pitch_rad,
                i.pitch_rate_rad_s,
                i.pitch_accel_rad_s2,
            ];
            if m.iter().any(|x| !x.is_finite()) {
                return Err(Rejection::NonFinite);
            }
            if i.pitch_rad.abs() > std::f64::consts::FRAC_PI_2 {
                return Err(Rejection::OutOfLimits);
            }
        }
        Ok(())
    }
}

/// One controller's slot.
#[derive(Debug, Clone, Copy, Default)]
pub struct Slot {
    pub used: bool,
    pub id: u32,
    /// The last accepted input (its values stay when a later input is rejected).
    pub last: InputMsg,
    pub last_answered: u64,
    /// Whether any input answered a step ([`ANSWER_RULE`]): lockstep waits for this controller.
    pub answered: bool,
    pub last_accept_ns: u64,
    pub accepted: u64,
    pub rejected: u64,
    pub rejected_by_reason: RejectionCounts,
    /// The `layout_version` of the last input rejected for it.
    pub last_bad_layout: u32,
    pub silent: bool,
    pub silent_events: u64,
}

impl Slot {
    pub fn arrivals(&self) -> Arrivals {
        Arrivals {
            accepted: self.accepted,
            rejected: self.rejected_by_reason,
            last_bad_layout: self.last_bad_layout,
        }
    }
}

/// Per-controller figures for the report.
#[derive(Debug, Clone, Serialize)]
pub struct ControllerReport {
    pub id: u32,
    pub accepted: u64,
    pub rejected: u64,
    /// `rejected` per reason (`layout_version`, `unknown_channel`, `non_finite`,
    /// `out_of_limits`; `table_full` is counted in the run's counters only).
    pub rejected_by_reason: RejectionCounts,
    pub last_answered: u64,
    pub silent: bool,
    pub silent_events: u64,
}

/// The fixed controller table.
#[derive(Debug, Clone)]
pub struct ControllerTable {
    slots: [Slot; MAX_CONTROLLERS],
    len: usize,
    pub rejected_total: u64,
    pub rejected_by_reason: RejectionCounts,
    pub accepted_total: u64,
    /// Rejected since the last state was published (flags it).
    pub rejected_since_publish: bool,
    /// The last rejection: controller id, reason and the input's layout version.
    pub last_rejection: Option<(u32, Rejection, u32)>,
}

impl Default for ControllerTable {
    fn default() -> Self {
        Self {
            slots: [Slot::default(); MAX_CONTROLLERS],
            len: 0,
            rejected_total: 0,
            rejected_by_reason: RejectionCounts::default(),
            accepted_total: 0,
            rejected_since_publish: false,
            last_rejection: None,
        }
    }
}

impl ControllerTable {
    pub fn slots(&self) -> &[Slot] {
        &self.slots[..self.len]
    }

    fn find_or_insert(&mut self, id: u32) -> Option<usize> {
        match self.slots[..self.len].binary_search_by_key(&id, |s| s.id) {
            Ok(k) => Some(k),
            Err(k) => {
                if self.len == MAX_CONTROLLERS {
                    return None;
                }
                self.slots.copy_within(k..self.len, k + 1);
                self.slots[k] = Slot {
                    used: true,
                    id,
                    ..Slot::default()
                };
                self.len += 1;
                Some(k)
            }
        }
    }

    /// Takes one arrived input: validates it and, if accepted, makes it that controller's newest.
    /// `published` is the last step whose state was published: the input answers its
    /// `step_answered` if that is no later ([`ANSWER_RULE`]). Returns whether it was accepted.
    pub fn offer(&mut self, i: &InputMsg, limits: &Limits, now_ns: u64, published: u64) -> bool {
        let verdict = limits.check(i);
        let slot = match self.find_or_insert(i.controller_id) {
            Some(k) => k,
            None => {
                self.reject(i, Rejection::TableFull);
                return false;
            }
        };
        let s = &mut self.slots[slot];
        if i.step_answered <= published {
            s.last_answered = s.last_answered.max(i.step_answered);
            s.answered = true;
        }
        match verdict {
            Ok(()) => {
                s.last = *i;
                s.last_accept_ns = now_ns;
                s.accepted += 1;
                s.silent = false;
                self.accepted_total += 1;
                true
            }
            Err(r) => {
                s.rejected += 1;
                s.rejected_by_reason.add(r);
                if r == Rejection::LayoutVersion {
                    s.last_bad_layout = i.layout_version;
                }
                self.reject(i, r);
                false
            }
        }
    }

    fn reject(&mut self, i: &InputMsg, r: Rejection) {
        self.rejected_total += 1;
        self.rejected_by_reason.add(r);
        self.rejected_since_publish = true;
        self.last_rejection = Some((i.controller_id, r, i.layout_version));
    }

    /// Controllers that answered a step ([`ANSWER_RULE`]): lockstep waits for each of them.
    pub fn answering(&self) -> impl Iterator<Item = &Slot> {
        self.slots().iter().filter(|s| s.answered)
    }

    pub fn answering_count(&self) -> usize {
        self.answering().count()
    }

    /// Registered controllers: those with at least one accepted input.
    pub fn registered(&self) -> impl Iterator<Item = &Slot> {
        self.slots().iter().filter(|s| s.accepted > 0)
    }

    pub fn registered_count(&self) -> usize {
        self.registered().count()
    }

    /// Controllers registered and not silent.
    pub fn connected_count(&self) -> u32 {
        self.registered().filter(|s| !s.silent).count() as u32
    }

    /// Marks controllers silent whose last accepted input is older than `silent_after_ns`.
    /// Returns the first controller that turned silent now, if any.
    pub fn update_silence(&mut self, now_ns: u64, silent_after_ns: u64) -> Option<(u32, u64)> {
        let mut first = None;
        for s in self.slots[..self.len].iter_mut() {
            if s.accepted > 0
                && !s.silent
                && now_ns.saturating_sub(s.last_accept_ns) > silent_after_ns
            {
                s.silent = true;
                s.silent_events += 1;
                first.get_or_insert((s.id, s.last_answered));
            }
        }
        first
    }

    pub fn any_silent(&self) -> bool {
        self.registered().any(|s| s.silent)
    }

    /// The first answering controller that has not answered `step`.
    pub fn first_behind(&self, step: u64) -> Option<&Slot> {
        self.answering().find(|s| s.last_answered < step)
    }

    /// What arrived from every slot together (accepted and rejected inputs), and the table's
    /// own `table_full` rejections.
    pub fn arrivals(&self) -> Arrivals {
        let last_bad_layout = match self.last_rejection {
            Some((_, Rejection::LayoutVersion, v)) => v,
            _ => 0,
        };
        Arrivals {
            accepted: self.accepted_total,
            rejected: self.rejected_by_reason,
            last_bad_layout,
        }
    }

    /// Merges every controller's newest values into the plant inputs, over the values the plant
    /// holds (`limits.held_rad`, `held_thrust_n`: its trim) where no controller commands. A
    /// silent controller contributes its last values under `Hold` and nothing under `Neutral`
    /// (its channels go back to the held values).
    pub fn merge(&self, policy: SilentPolicy, limits: &Limits, out: &mut PlantInputs) {
        *out = PlantInputs {
            control_deflection_rad: limits.held_rad,
            ..PlantInputs::default()
        };
        let mut claimed = 0u32;
        for s in self.registered() {
            if s.silent && policy != SilentPolicy::Hold {
                continue;
            }
            let i = &s.last;
            let fresh = i.channels & !claimed;
            for k in 0..MAX_CONTROLS {
                if fresh & (1 << k) != 0 {
                    out.control_deflection_rad[k] = i.control_deflection_rad[k];
                }
            }
            if fresh & channels::GUST != 0 {
                out.gust = GustCommand {
                    kind: match i.gust_kind {
                        1 => GustKind::Constant,
                        2 => GustKind::OneMinusCosine,
                        _ => GustKind::None,
                    },
                    amplitude_m_s: i.gust_amplitude_m_s,
                    length_m: i.gust_length_m,
                    front_x_m: i.gust_front_x_m,
                };
            }
            if fresh & channels::THRUST != 0 {
                let thrust = out.thrust_n.get_or_insert(limits.held_thrust_n);
                for (k, t) in thrust.iter_mut().enumerate() {
                    if fresh & (1 << (channels::THRUST_SHIFT as usize + k)) != 0 {
                        *t = i.thrust_n[k];
                    }
                }
            }
            if fresh & channels::MOTION != 0 {
                out.motion = Some(MotionCommand {
                    plunge_m: i.plunge_m,
                    plunge_rate_m_s: i.plunge_rate_m_s,
                    plunge_accel_m_s2: i.plunge_accel_m_s2,
                    pitch_rad: i.pitch_rad,
                    pitch_rate_rad_s: i.pitch_rate_rad_s,
                    pitch_accel_rad_s2: i.pitch_accel_rad_s2,
                });
            }
            claimed |= i.channels;
        }
    }

    pub fn report(&self) -> Vec<ControllerReport> {
        self.slots()
            .iter()
            .map(|s| ControllerReport {
                id: s.id,
                accepted: s.accepted,
                rejected: s.rejected,
                rejected_by_reason: s.rejected_by_reason,
                last_answered: s.last_answered,
                silent: s.silent,
                silent_events: s.silent_events,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant_io::{ControlDescription, EngineDescription};

    fn limits() -> Limits {
        Limits::from_description(&PlantDescription {
            dt_s: 0.01,
            surfaces: vec!["wing".into()],
            controls: vec![
                ControlDescription {
                    name: "aileron".into(),
                    min_rad: -0.3,
                    max_rad: 0.3,
                    held_rad: 0.0,
                },
                ControlDescription {
                    name: "flap".into(),
                    min_rad: -0.2,
                    max_rad: 0.4,
                    held_rad: 0.05,
                },
            ],
            engines: vec![EngineDescription {
                name: "engine".into(),
                max_thrust_n: 100.0,
                held_thrust_n: 20.0,
            }],
            node_count: 3,
            max_gust_m_s: 10.0,
        })
    }

    fn input(id: u32, d0: f64) -> InputMsg {
        let mut i = InputMsg {
            layout_version: LAYOUT_VERSION,
            controller_id: id,
            channels: 1,
            ..Default::default()
        };
        i.control_deflection_rad[0] = d0;
        i
    }

    /// NaN, out-of-limit and wrong-layout inputs are rejected and counted, and the previous
    /// value stays (issue 5, "Inputs").
    #[test]
    fn bad_inputs_keep_previous_value() {
        let l = limits();
        let mut t = ControllerTable::default();
        assert!(t.offer(&input(7, 0.1), &l, 0, 0));
        assert!(!t.offer(&input(7, f64::NAN), &l, 1, 0));
        assert!(!t.offer(&input(7, 0.31), &l, 2, 0));
        let mut wrong = input(7, 0.0);
        wrong.layout_version = 99;
        assert!(!t.offer(&wrong, &l, 3, 0));
        let mut bad_channel = input(7, 0.0);
        bad_channel.channels = 1 << 5;
        assert!(!t.offer(&bad_channel, &l, 4, 0));
        assert_eq!(t.rejected_total, 4);
        let mut out = PlantInputs::default();
        t.merge(SilentPolicy::Hold, &l, &mut out);
        assert_eq!(out.control_deflection_rad[0], 0.1);
    }

    /// Lower id wins a shared channel; silence with `Neutral` drops the controller's values.
    #[test]
    fn merge_order_and_silence() {
        let l = limits();
        let mut t = ControllerTable::default();
        t.offer(&input(9, 0.2), &l, 0, 0);
        t.offer(&input(3, -0.1), &l, 0, 0);
        let mut out = PlantInputs::default();
        t.merge(SilentPolicy::Hold, &l, &mut out);
        assert_eq!(out.control_deflection_rad[0], -0.1);
        assert_eq!(t.update_silence(1_000, 500), Some((3, 0)));
        t.merge(SilentPolicy::Neutral, &l, &mut out);
        assert_eq!(out.control_deflection_rad[0], 0.0);
        t.merge(SilentPolicy::Hold, &l, &mut out);
        assert_eq!(out.control_deflection_rad[0], -0.1);
        // A new input brings it back.
        t.offer(&input(3, 0.05), &l, 2_000, 0);
        assert_eq!(t.connected_count(), 1);
    }

    /// Where no controller commands, the plant's held values (its trim) stand; an engine's
    /// thrust is checked against its own limit and merged per engine bit.
    #[test]
    fn held_values_and_thrust() {
        let l = limits();
        let mut t = ControllerTable::default();
        let mut out = PlantInputs::default();
        t.merge(SilentPolicy::Hold, &l, &mut out);
        assert_eq!(out.control_deflection_rad[1], 0.05);
        assert_eq!(out.thrust_n, None);
        let bit = 1 << channels::THRUST_SHIFT;
        let thrust = |n: f64, channels: u32| InputMsg {
            layout_version: LAYOUT_VERSION,
            controller_id: 4,
            channels,
            thrust_n: [n, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        assert!(!t.offer(&thrust(100.5, bit), &l, 0, 0));
        assert!(!t.offer(&thrust(-1.0, bit), &l, 1, 0));
        assert!(!t.offer(&thrust(f64::NAN, bit), &l, 2, 0));
        assert!(!t.offer(&thrust(10.0, bit << 1), &l, 3, 0));
        assert_eq!(t.rejected_total, 4);
        assert!(t.offer(&thrust(60.0, bit), &l, 4, 0));
        t.merge(SilentPolicy::Hold, &l, &mut out);
        assert_eq!(out.thrust_n.map(|x| x[0]), Some(60.0));
        assert_eq!(out.control_deflection_rad[1], 0.05);
    }

    /// [`ANSWER_RULE`]: a rejected input answers its step like an accepted one, from the first
    /// input on (the initial state too), and is counted per controller and per reason; an
    /// input naming a step not yet published answers nothing.
    #[test]
    fn rejected_inputs_answer_their_step_and_are_counted_per_reason() {
        let l = limits();
        let mut t = ControllerTable::default();
        let mut wrong = input(7, 0.0);
        wrong.layout_version = LAYOUT_VERSION + 2;
        assert!(!t.offer(&wrong, &l, 0, 0));
        assert_eq!(t.answering_count(), 1);
        assert_eq!(t.registered_count(), 0);
        wrong.step_answered = 1;
        assert!(!t.offer(&wrong, &l, 1, 1));
        assert!(t.first_behind(1).is_none());
        let mut nan = input(7, f64::NAN);
        nan.step_answered = 1;
        assert!(!t.offer(&nan, &l, 2, 1));
        let mut early = input(7, 0.1);
        early.step_answered = 5;
        assert!(t.offer(&early, &l, 3, 2));
        assert_eq!(t.first_behind(3).map(|s| s.last_answered), Some(1));
        let s = t.slots()[0];
        assert_eq!(s.rejected_by_reason.get(Rejection::LayoutVersion), 2);
        assert_eq!(s.rejected_by_reason.get(Rejection::NonFinite), 1);
        assert_eq!(s.last_bad_layout, LAYOUT_VERSION + 2);
        let text = s.arrivals().to_string();
        assert!(text.contains("2 layout_version, 1 non_finite"), "{text}");
        assert!(
            text.contains(&format!(
                "layout version {}, expected {LAYOUT_VERSION}",
                LAYOUT_VERSION + 2
            )),
            "{text}"
        );
        assert_eq!(t.rejected_by_reason.total(), t.rejected_total);
    }

    /// A full table rejects the newcomer as `table_full`; it answers nothing.
    #[test]
    fn full_table_rejects_and_answers_nothing() {
        let l = limits();
        let mut t = ControllerTable::default();
        for id in 0..MAX_CONTROLLERS as u32 {
            assert!(t.offer(&input(id, 0.0), &l, 0, 0));
        }
        assert!(!t.offer(&input(999, 0.0), &l, 0, 0));
        assert_eq!(t.answering_count(), MAX_CONTROLLERS);
        assert_eq!(t.rejected_by_reason.get(Rejection::TableFull), 1);
    }
}

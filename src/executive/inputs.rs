//! The controller table: a fixed array of slots (no allocation after start-up), input
//! validation against the plant's limits, silence detection and the merge into [`PlantInputs`].
//!
//! Newest value wins per controller: every accepted input replaces that controller's values for
//! the channels it commands. Two controllers commanding the same channel is resolved by the
//! lower controller id (slots are kept sorted by id, so the merge order is deterministic).

use crate::config::server::{SilentPolicy, MAX_CONTROLLERS};
use crate::ipc::messages::channels;
use crate::ipc::{InputMsg, LAYOUT_VERSION};
use crate::plant_io::{
    GustCommand, GustKind, MotionCommand, PlantDescription, PlantInputs, MAX_CONTROLS,
};
use serde::Serialize;

/// Which inputs answer a state in lockstep: the ONE statement of the rule, published by
/// `aeroplant describe --json` (`lockstep.answer_rule`) and kept true to [`ControllerTable::offer`]
/// and the executive's waits.
pub const ANSWER_RULE: &str = "A controller registers with its first accepted input (one that \
passes every check); until then none of its inputs answers anything, so a rejected answer to the \
initial state (step 0) does not count. Before step 1 the server waits for \
server.controllers.lockstep_expected controllers to register. After that, step n starts when every \
registered controller has answered step n - 1: an input answers every step up to its \
step_answered when it is accepted, or when it is rejected for its values (non-finite, out of \
limits, unknown channel), in which case the plant goes on with that controller's previous values. \
An input with a wrong layout_version never answers, nor one refused because the controller table \
is full.";

/// Why an input was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Rejection {
    LayoutVersion,
    UnknownChannel,
    NonFinite,
    OutOfLimits,
    TableFull,
}

/// Input limits, from the plant description.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    pub control_count: usize,
    pub min_rad: [f64; MAX_CONTROLS],
    pub max_rad: [f64; MAX_CONTROLS],
    pub max_gust_m_s: f64,
}

impl Limits {
    pub fn from_description(d: &PlantDescription) -> Self {
        let mut min_rad = [0.0; MAX_CONTROLS];
        let mut max_rad = [0.0; MAX_CONTROLS];
        let n = d.controls.len().min(MAX_CONTROLS);
        for (i, c) in d.controls.iter().take(n).enumerate() {
            min_rad[i] = c.min_rad;
            max_rad[i] = c.max_rad;
        }
        Self {
            control_count: n,
            min_rad,
            max_rad,
            max_gust_m_s: d.max_gust_m_s,
        }
    }

    /// Checks one input; `Ok` if every commanded value is finite and within limits.
    pub fn check(&self, i: &InputMsg) -> Result<(), Rejection> {
        if i.layout_version != LAYOUT_VERSION {
            return Err(Rejection::LayoutVersion);
        }
        let allowed = ((1u32 << self.control_count) - 1) | channels::GUST | channels::MOTION;
        if i.channels & !allowed != 0 {
            return Err(Rejection::UnknownChannel);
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
    pub last_accept_ns: u64,
    pub accepted: u64,
    pub rejected: u64,
    pub silent: bool,
    pub silent_events: u64,
}

/// Per-controller figures for the report.
#[derive(Debug, Clone, Serialize)]
pub struct ControllerReport {
    pub id: u32,
    pub accepted: u64,
    pub rejected: u64,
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
    pub accepted_total: u64,
    /// Rejected since the last state was published (flags it).
    pub rejected_since_publish: bool,
    pub last_rejection: Option<(u32, Rejection)>,
}

impl Default for ControllerTable {
    fn default() -> Self {
        Self {
            slots: [Slot::default(); MAX_CONTROLLERS],
            len: 0,
            rejected_total: 0,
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
    /// Returns whether it was accepted.
    pub fn offer(&mut self, i: &InputMsg, limits: &Limits, now_ns: u64) -> bool {
        let verdict = limits.check(i);
        let slot = match self.find_or_insert(i.controller_id) {
            Some(k) => k,
            None => {
                self.reject(i.controller_id, Rejection::TableFull);
                return false;
            }
        };
        match verdict {
            Ok(()) => {
                let s = &mut self.slots[slot];
                s.last = *i;
                s.last_answered = s.last_answered.max(i.step_answered);
                s.last_accept_ns = now_ns;
                s.accepted += 1;
                s.silent = false;
                self.accepted_total += 1;
                true
            }
            Err(r) => {
                let s = &mut self.slots[slot];
                s.rejected += 1;
                // A registered controller did answer, with values the plant cannot take: the
                // step counts as answered (lockstep goes on with its previous values). A
                // controller whose only inputs were rejected has not registered.
                if s.accepted > 0 && r != Rejection::LayoutVersion {
                    s.last_answered = s.last_answered.max(i.step_answered);
                }
                self.reject(i.controller_id, r);
                false
            }
        }
    }

    fn reject(&mut self, id: u32, r: Rejection) {
        self.rejected_total += 1;
        self.rejected_since_publish = true;
        self.last_rejection = Some((id, r));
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

    /// The first registered controller that has not answered `step`.
    pub fn first_behind(&self, step: u64) -> Option<(u32, u64)> {
        self.registered()
            .find(|s| s.last_answered < step)
            .map(|s| (s.id, s.last_answered))
    }

    /// Merges every controller's newest values into the plant inputs. A silent controller
    /// contributes its last values under `Hold` and nothing (neutral) under `Neutral`.
    pub fn merge(&self, policy: SilentPolicy, out: &mut PlantInputs) {
        *out = PlantInputs::default();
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
    use crate::plant_io::ControlDescription;

    fn limits() -> Limits {
        Limits::from_description(&PlantDescription {
            dt_s: 0.01,
            surfaces: vec!["wing".into()],
            controls: vec![
                ControlDescription {
                    name: "aileron".into(),
                    min_rad: -0.3,
                    max_rad: 0.3,
                },
                ControlDescription {
                    name: "flap".into(),
                    min_rad: -0.2,
                    max_rad: 0.4,
                },
            ],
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
        assert!(t.offer(&input(7, 0.1), &l, 0));
        assert!(!t.offer(&input(7, f64::NAN), &l, 1));
        assert!(!t.offer(&input(7, 0.31), &l, 2));
        let mut wrong = input(7, 0.0);
        wrong.layout_version = 99;
        assert!(!t.offer(&wrong, &l, 3));
        let mut bad_channel = input(7, 0.0);
        bad_channel.channels = 1 << 5;
        assert!(!t.offer(&bad_channel, &l, 4));
        assert_eq!(t.rejected_total, 4);
        let mut out = PlantInputs::default();
        t.merge(SilentPolicy::Hold, &mut out);
        assert_eq!(out.control_deflection_rad[0], 0.1);
    }

    /// Lower id wins a shared channel; silence with `Neutral` drops the controller's values.
    #[test]
    fn merge_order_and_silence() {
        let l = limits();
        let mut t = ControllerTable::default();
        t.offer(&input(9, 0.2), &l, 0);
        t.offer(&input(3, -0.1), &l, 0);
        let mut out = PlantInputs::default();
        t.merge(SilentPolicy::Hold, &mut out);
        assert_eq!(out.control_deflection_rad[0], -0.1);
        assert_eq!(t.update_silence(1_000, 500), Some((3, 0)));
        t.merge(SilentPolicy::Neutral, &mut out);
        assert_eq!(out.control_deflection_rad[0], 0.0);
        t.merge(SilentPolicy::Hold, &mut out);
        assert_eq!(out.control_deflection_rad[0], -0.1);
        // A new input brings it back.
        t.offer(&input(3, 0.05), &l, 2_000);
        assert_eq!(t.connected_count(), 1);
    }
}

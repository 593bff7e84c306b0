//! `aeroplant monitor`: a live terminal view of a running server, drawn with `ratatui`.
//!
//! It only subscribes: to the telemetry service (timing summary once per status interval), the
//! state service (step, sim time, tip deflection, flags) and, when a subscriber slot is free,
//! the input service (which controllers answer, and to which step). It never publishes, and
//! every service is opened with its one shared definition and safe overflow, so a slow or
//! stopped monitor never makes the server wait.
//!
//! - [`MonitorState`]: what the view shows, fed message by message (and so testable from a
//!   recorded sequence).
//! - [`render`]: one frame of the view from a [`MonitorState`], on any ratatui backend.
//! - [`ports::MonitorPorts`]: the subscriptions, and [`ports::MonitorPorts::poll`] that drains
//!   them into a [`MonitorState`].
//! - [`run_terminal`]: the interactive loop (q, Esc or Ctrl-C quits and restores the terminal).

pub mod ports;

use crate::ipc::messages::{flags, REJECTION_REASONS, TELEMETRY_CONTROLLERS};
use crate::ipc::{InputMsg, StateMsg, TelemetryMsg};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Paragraph, Row, Sparkline, Table};
use ratatui::Frame;
use std::collections::{BTreeMap, VecDeque};

/// Samples kept for each sparkline.
pub const HISTORY: usize = 200;

/// What the monitor has seen of one controller, from its inputs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerSeen {
    /// The state step its newest input answers.
    pub last_step_answered: u64,
    /// Inputs seen from it.
    pub inputs_seen: u64,
    /// The newest state step when its newest input was seen.
    pub seen_at_step: u64,
}

/// Everything the view shows.
#[derive(Debug, Clone, Default)]
pub struct MonitorState {
    /// Instance name shown in the title.
    pub instance: String,
    /// The newest telemetry.
    pub telemetry: Option<TelemetryMsg>,
    /// Telemetry messages received.
    pub telemetry_count: u64,
    /// The newest state's header fields and wing tip deflection.
    pub state: Option<StateSummary>,
    /// Controllers by id, from their inputs (empty when the input service had no free slot).
    pub controllers: BTreeMap<u32, ControllerSeen>,
    /// Whether the input service could be subscribed to.
    pub sees_inputs: bool,
    /// Tick to publish of each state sampled, µs (step time plus lateness).
    pub step_history: VecDeque<f64>,
    /// Tip deflection (z) of the first surface, m, per state sampled.
    pub tip_history: VecDeque<f64>,
}

/// The fields of a state the view uses.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StateSummary {
    pub step: u64,
    pub sim_time_s: f64,
    pub dt_s: f64,
    pub flags: u32,
    pub controllers_connected: u32,
    pub inputs_rejected_total: u64,
    pub overruns_total: u64,
    /// Tip deflection (z, body frame) of the first surface, m.
    pub tip_z_m: f64,
}

fn push<T>(q: &mut VecDeque<T>, v: T) {
    if q.len() == HISTORY {
        q.pop_front();
    }
    q.push_back(v);
}

impl MonitorState {
    pub fn new(instance: &str) -> Self {
        Self {
            instance: instance.to_string(),
            ..Self::default()
        }
    }

    /// A telemetry message arrived.
    pub fn on_telemetry(&mut self, t: &TelemetryMsg) {
        self.telemetry = Some(*t);
        self.telemetry_count += 1;
    }

    /// A state arrived (the newest; older ones the monitor missed are not needed).
    pub fn on_state(&mut self, s: &StateMsg) {
        let h = &s.header;
        if self.state.is_some_and(|old| old.step == h.step) {
            return;
        }
        let tip_z_m = if h.surface_count > 0 {
            s.tip_displacement_m[0][2]
        } else {
            0.0
        };
        self.state = Some(StateSummary {
            step: h.step,
            sim_time_s: h.sim_time_s,
            dt_s: h.dt_s,
            flags: h.flags,
            controllers_connected: h.controllers_connected,
            inputs_rejected_total: h.inputs_rejected_total,
            overruns_total: h.overruns_total,
            tip_z_m,
        });
        if h.flags & flags::INITIAL == 0 && h.publish_time_ns >= h.scheduled_tick_ns {
            push(
                &mut self.step_history,
                (h.publish_time_ns - h.scheduled_tick_ns) as f64 * 1e-3,
            );
        }
        push(&mut self.tip_history, tip_z_m);
    }

    /// A controller's input arrived.
    pub fn on_input(&mut self, i: &InputMsg) {
        let seen_at_step = self.state.map_or(0, |s| s.step);
        let c = self.controllers.entry(i.controller_id).or_default();
        c.last_step_answered = c.last_step_answered.max(i.step_answered);
        c.inputs_seen += 1;
        c.seen_at_step = seen_at_step;
    }

    /// The controllers the server counts in its telemetry (id, accepted inputs, rejected
    /// inputs by reason), in its table's order.
    pub fn counted_controllers(&self) -> Vec<(u32, u64, [u64; REJECTION_REASONS])> {
        self.telemetry.map_or_else(Vec::new, |t| {
            let n = (t.controller_count as usize).min(TELEMETRY_CONTROLLERS);
            (0..n)
                .map(|k| {
                    (
                        t.controller_id[k],
                        t.controller_accepted[k],
                        t.controller_rejected[k],
                    )
                })
                .collect()
        })
    }

    /// The step count shown: the newest state's, else the newest telemetry's.
    pub fn step(&self) -> Option<u64> {
        self.state
            .map(|s| s.step)
            .or(self.telemetry.map(|t| t.step))
    }
}

fn flag_names(f: u32) -> String {
    let names = [
        (flags::OVERRUN, "overrun"),
        (flags::CONTROLLER_TIMEOUT, "controller timeout"),
        (flags::REJECTED_INPUT, "rejected input"),
        (flags::DIVERGED, "diverged"),
        (flags::SHUTTING_DOWN, "shutting down"),
        (flags::CONTROLLER_SILENT, "controller silent"),
        (flags::INITIAL, "initial"),
    ];
    let v: Vec<&str> = names
        .iter()
        .filter(|(b, _)| f & b != 0)
        .map(|(_, n)| *n)
        .collect();
    if v.is_empty() {
        "-".into()
    } else {
        v.join(", ")
    }
}

/// Sparkline bars from values: offset by the window's minimum (a tip deflection can be
/// negative) and scaled to integers.
fn bars(values: &VecDeque<f64>, width: usize) -> (Vec<u64>, f64, f64) {
    let start = values.len().saturating_sub(width);
    let v: Vec<f64> = values.iter().skip(start).copied().collect();
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if v.is_empty() {
        return (Vec::new(), 0.0, 0.0);
    }
    let span = (hi - lo).max(1e-12);
    let b = v
        .iter()
        .map(|x| (1.0 + 99.0 * (x - lo) / span).round() as u64)
        .collect();
    (b, lo, hi)
}

/// Draws one frame of the view.
pub fn render(frame: &mut Frame, st: &MonitorState) {
    let n_ctrl = st.controllers.len().max(1) as u16;
    let [head, timing, ctrl, spark_step, spark_tip, help] = Layout::vertical([
        Constraint::Length(6),
        Constraint::Length(7),
        Constraint::Length(n_ctrl + 3),
        Constraint::Length(5),
        Constraint::Length(5),
        Constraint::Min(1),
    ])
    .areas(frame.area());

    // Run: step, sim time, real-time factor, flags.
    let title = format!(" aeroplant monitor: instance {} ", st.instance);
    let mut lines = Vec::new();
    match (st.state, st.telemetry) {
        (None, None) => lines.push(Line::from(
            "waiting for the server (no state or telemetry yet)",
        )),
        (s, t) => {
            let step = st.step().unwrap_or(0);
            let sim = s
                .map(|s| s.sim_time_s)
                .or(t.map(|t| t.sim_time_s))
                .unwrap_or(0.0);
            lines.push(Line::from(format!("step {step}   sim time {sim:.3} s")));
            if let Some(t) = t {
                lines.push(Line::from(format!(
                    "real-time factor {:.3}   controllers connected {}   inputs rejected {}",
                    t.achieved_rtf, t.controllers_connected, t.inputs_rejected
                )));
            }
            if let Some(s) = s {
                lines.push(Line::from(format!(
                    "dt {:.3} ms   tip deflection {:+.4} m   flags: {}",
                    s.dt_s * 1e3,
                    s.tip_z_m,
                    flag_names(s.flags)
                )));
            }
        }
    }
    frame.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(title)),
        head,
    );

    // Timing: step and lateness percentiles against the deadline, overruns by class.
    let mut tl = Vec::new();
    if let Some(t) = st.telemetry {
        let dt_us = st.state.map(|s| s.dt_s * 1e6).unwrap_or(0.0);
        tl.push(Line::from(format!(
            "step p50 {:.1} µs   p99 {:.1} µs   max {:.1} µs   deadline (dt) {:.1} µs",
            t.step_us.p50_us, t.step_us.p99_us, t.step_us.max_us, dt_us
        )));
        tl.push(Line::from(format!(
            "lateness p50 {:.1} µs   p99 {:.1} µs   max {:.1} µs   timer floor p99 {:.1} µs",
            t.lateness_us.p50_us,
            t.lateness_us.p99_us,
            t.lateness_us.max_us,
            t.floor_lateness_us.p99_us
        )));
        tl.push(Line::from(format!(
            "round trip p50 {:.1} µs   p99 {:.1} µs   ({} samples)",
            t.round_trip_us.p50_us, t.round_trip_us.p99_us, t.round_trip_us.count
        )));
        let style = if t.compute_overruns > 0 {
            Style::default().fg(Color::Red).add_modifier(Modifier::BOLD)
        } else {
            Style::default()
        };
        tl.push(Line::styled(
            format!(
                "overruns {}: compute {}, late start {}, preempted {} (worker {}), slowed {}   in grace {}   skipped ticks {}",
                t.overruns,
                t.compute_overruns,
                t.late_start_overruns,
                t.preempted_overruns,
                t.worker_preempted_overruns,
                t.slowed_overruns,
                t.grace_overruns,
                t.skipped_ticks
            ),
            style,
        ));
        tl.push(Line::from(format!(
            "telemetry messages {}",
            st.telemetry_count
        )));
    } else {
        tl.push(Line::from(
            "no telemetry yet (sent once per server.status_interval_s)",
        ));
    }
    frame.render_widget(
        Paragraph::new(tl).block(Block::default().borders(Borders::ALL).title(" timing ")),
        timing,
    );

    // Controllers: id, the step its newest input answered, how far behind, inputs seen.
    let now = st.state.map_or(0, |s| s.step);
    let rejected = st
        .telemetry
        .map(|t| t.inputs_rejected)
        .or(st.state.map(|s| s.inputs_rejected_total))
        .unwrap_or(0);
    // The server's own counts per controller (telemetry), beside what the inputs showed.
    let counted = st.counted_controllers();
    let mut ids: Vec<u32> = st.controllers.keys().copied().collect();
    ids.extend(counted.iter().map(|c| c.0));
    ids.sort_unstable();
    ids.dedup();
    let rejections = |id: u32| {
        counted.iter().find(|c| c.0 == id).map_or_else(
            || "rejected –".to_string(),
            |(_, accepted, by_reason)| {
                let names = ["layout", "channel", "non-finite", "limits", "table"];
                let total: u64 = by_reason.iter().sum();
                let why: Vec<String> = by_reason
                    .iter()
                    .zip(names)
                    .filter(|(n, _)| **n > 0)
                    .map(|(n, name)| format!("{name} {n}"))
                    .collect();
                if why.is_empty() {
                    format!("accepted {accepted}, rejected 0")
                } else {
                    format!("accepted {accepted}, rejected {total} ({})", why.join(", "))
                }
            },
        )
    };
    let rows: Vec<Row> = if ids.is_empty() {
        vec![Row::new(vec![if st.sees_inputs {
            "no controller input seen".to_string()
        } else {
            "input service has no free subscriber slot: controllers not shown".to_string()
        }])]
    } else {
        ids.iter()
            .map(|&id| {
                let answered = st.controllers.get(&id).map_or_else(
                    || ("answered –".to_string(), "".to_string(), "".to_string()),
                    |c| {
                        (
                            format!("answered step {}", c.last_step_answered),
                            format!("{} behind", now.saturating_sub(c.last_step_answered)),
                            format!("{} inputs", c.inputs_seen),
                        )
                    },
                );
                Row::new(vec![
                    format!("controller {id}"),
                    answered.0,
                    answered.1,
                    answered.2,
                    rejections(id),
                ])
            })
            .collect()
    };
    let table = Table::new(
        rows,
        [
            Constraint::Length(16),
            Constraint::Length(22),
            Constraint::Length(12),
            Constraint::Length(12),
            Constraint::Min(20),
        ],
    )
    .block(
        Block::default()
            .borders(Borders::ALL)
            .title(format!(" controllers (inputs rejected, all: {rejected}) ")),
    );
    frame.render_widget(table, ctrl);

    // Sparklines of the newest states.
    let w = spark_step.width.saturating_sub(2) as usize;
    let (b, lo, hi) = bars(&st.step_history, w);
    frame.render_widget(
        Sparkline::default()
            .block(
                Block::default()
                    .borders(Borders::ALL)
                    .title(format!(" step, tick to publish (µs): {lo:.0} … {hi:.0} ")),
            )
            .data(b)
            .style(Style::default().fg(Color::Cyan)),
        spark_step,
    );
    let (b, lo, hi) = bars(&st.tip_history, w);
    frame.render_widget(
        Sparkline::default()
            .block(
                Block::default()
                    .borders(Borders::ALL)
                    .title(format!(" tip deflection (m): {lo:+.4} … {hi:+.4} ")),
            )
            .data(b)
            .style(Style::default().fg(Color::Green)),
        spark_tip,
    );
    frame.render_widget(Paragraph::new("q, Esc or Ctrl-C: quit"), help);
}

/// The interactive view: polls the services, redraws every `refresh`, and returns when q, Esc
/// or Ctrl-C is pressed (or SIGINT/SIGTERM arrives), with the terminal restored.
pub fn run_terminal(
    opts: &crate::ipc::IpcOptions,
    refresh: std::time::Duration,
) -> anyhow::Result<()> {
    use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    let ports = ports::MonitorPorts::open(opts)?;
    let mut st = MonitorState::new(&opts.instance);
    st.sees_inputs = ports.sees_inputs();
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // Raw mode turns Ctrl-C into a key; SIGTERM (and SIGINT from elsewhere) land here.
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst));
    }
    let mut terminal = ratatui::try_init()?;
    let result = (|| -> anyhow::Result<()> {
        while !stop.load(Ordering::SeqCst) {
            ports.poll(&mut st)?;
            terminal.draw(|f| render(f, &st))?;
            if event::poll(refresh)? {
                if let Event::Key(k) = event::read()? {
                    let ctrl_c =
                        k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL);
                    if k.kind == KeyEventKind::Press
                        && (ctrl_c || matches!(k.code, KeyCode::Char('q') | KeyCode::Esc))
                    {
                        break;
                    }
                }
            }
        }
        Ok(())
    })();
    ratatui::try_restore()?;
    result
}

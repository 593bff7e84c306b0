//! The monitor's view, headless on ratatui's TestBackend: from a recorded sequence of telemetry,
//! states and inputs, and from a real server in fast mode watched through the monitor's own
//! subscriptions.

use aeroplant::ipc::messages::{PercentilesMsg, StateHeader};
use aeroplant::ipc::{InputMsg, IpcOptions, StateMsg, TelemetryMsg, LAYOUT_VERSION};
use aeroplant::monitor::{ports::MonitorPorts, render, MonitorState};
use ratatui::backend::TestBackend;
use ratatui::Terminal;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The screen as text, one line per row.
fn screen(st: &MonitorState) -> String {
    let mut t = Terminal::new(TestBackend::new(110, 40)).unwrap();
    t.draw(|f| render(f, st)).unwrap();
    let buf = t.backend().buffer().clone();
    let w = buf.area.width as usize;
    buf.content()
        .chunks(w)
        .map(|row| row.iter().map(|c| c.symbol()).collect::<String>())
        .collect::<Vec<_>>()
        .join("\n")
}

fn telemetry(step: u64) -> TelemetryMsg {
    let p = |v: f64| PercentilesMsg {
        p50_us: v,
        p90_us: v * 1.2,
        p99_us: v * 1.5,
        p99_9_us: v * 2.0,
        max_us: v * 3.0,
        count: step,
    };
    let mut t = TelemetryMsg {
        layout_version: LAYOUT_VERSION,
        controllers_connected: 1,
        step,
        sim_time_s: step as f64 * 0.01,
        achieved_rtf: 1.0,
        overruns: 6,
        compute_overruns: 1,
        late_start_overruns: 2,
        preempted_overruns: 2,
        worker_preempted_overruns: 1,
        slowed_overruns: 1,
        skipped_ticks: 0,
        inputs_rejected: 4,
        step_us: p(250.0),
        lateness_us: p(20.0),
        round_trip_us: p(40.0),
        floor_lateness_us: p(15.0),
        ..TelemetryMsg::default()
    };
    // The server's own counts of controller 7: every input accepted but one of a wrong layout.
    t.controller_count = 1;
    t.controller_id[0] = 7;
    t.controller_accepted[0] = step - 1;
    t.controller_rejected[0][0] = 1;
    t
}

fn state(step: u64) -> StateMsg {
    let mut s = StateMsg {
        header: StateHeader {
            layout_version: LAYOUT_VERSION,
            step,
            sim_time_s: step as f64 * 0.01,
            dt_s: 0.01,
            scheduled_tick_ns: 1_000_000 * step,
            publish_time_ns: 1_000_000 * step + 300_000,
            surface_count: 2,
            controllers_connected: 1,
            ..StateHeader::default()
        },
        ..StateMsg::default()
    };
    s.tip_displacement_m[0][2] = 0.1 * (step as f64 * 0.1).sin();
    s
}

#[test]
fn recorded_sequence_shows_the_step_advancing_and_the_controller() {
    let mut st = MonitorState::new("rec");
    st.sees_inputs = true;
    assert!(screen(&st).contains("waiting for the server"));
    st.on_telemetry(&telemetry(100));
    st.on_state(&state(100));
    st.on_input(&InputMsg {
        layout_version: LAYOUT_VERSION,
        controller_id: 7,
        step_answered: 99,
        ..InputMsg::default()
    });
    let first = screen(&st);
    assert!(first.contains("step 100"), "{first}");
    assert!(first.contains("controller 7"), "{first}");
    assert!(first.contains("answered step 99"), "{first}");
    assert!(first.contains("rejected 1 (layout 1)"), "{first}");
    assert!(first.contains("compute 1"), "overruns by class: {first}");
    assert!(
        first.contains("preempted 2 (worker 1), slowed 1"),
        "overruns by class: {first}"
    );
    assert!(first.contains("deadline (dt) 10000.0"), "{first}");
    for k in 101..=200 {
        st.on_state(&state(k));
        st.on_input(&InputMsg {
            layout_version: LAYOUT_VERSION,
            controller_id: 7,
            step_answered: k,
            ..InputMsg::default()
        });
    }
    st.on_telemetry(&telemetry(200));
    let second = screen(&st);
    assert!(second.contains("step 200"), "{second}");
    assert!(second.contains("answered step 200"), "{second}");
    assert!(second.contains("101 inputs"), "{second}");
    assert_eq!(st.tip_history.len(), 101);
    assert!(second.contains("tip deflection"), "{second}");
}

#[test]
fn watches_a_real_fast_mode_server() {
    let prefix = format!("apm{}_", std::process::id());
    let instance = "monview";
    let mut server = Command::new(env!("CARGO_BIN_EXE_aeroplant"))
        .args([
            "serve",
            "--mode",
            "fast",
            "--duration-s",
            "600",
            "--quiet",
            "--instance",
            instance,
            "--ipc-prefix",
            &prefix,
            "--set",
            "server.status_interval_s=0.05",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let opts = IpcOptions {
        instance: instance.to_string(),
        prefix: Some(prefix),
    };
    let ports = MonitorPorts::open(&opts).unwrap();
    let mut st = MonitorState::new(instance);
    let t0 = Instant::now();
    let mut steps = Vec::new();
    while t0.elapsed() < Duration::from_secs(120) && (steps.len() < 2 || st.telemetry.is_none()) {
        ports.poll(&mut st).unwrap();
        if let Some(n) = st.step() {
            if steps.last() != Some(&n) && n > 0 {
                steps.push(n);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let text = screen(&st);
    let _ = server.kill();
    let _ = server.wait();
    assert!(
        steps.len() >= 2,
        "the step did not advance: {steps:?}\n{text}"
    );
    assert!(steps.windows(2).all(|w| w[1] > w[0]));
    assert!(st.telemetry.is_some(), "no telemetry arrived\n{text}");
    assert!(
        text.contains(&format!("step {}", st.step().unwrap())),
        "{text}"
    );
    assert!(text.contains("real-time factor"), "{text}");
}

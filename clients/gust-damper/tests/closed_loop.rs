//! The gust damper as a real process against a lockstep server (a child of this test serving
//! the TEST-ONLY bending plant of the root crate's tests/ipc_support, never the product's plant).

#[path = "../../../tests/ipc_support/mod.rs"]
mod ipc_support;

use aeroplant::plant_io::{GustCommand, GustKind, Plant, PlantInputs, PlantOutputs, StepContext};
use ipc_support::procs::{wait, Scope};
use ipc_support::BendingPlant;

#[test]
#[ignore = "entry point of the child processes the other tests start"]
fn child_entry() {
    ipc_support::roles::run();
}

/// Open-loop peak of |Δq| of the bending plant for the damper's first gust (A = 2 m/s,
/// L = 25 m, reaching x = 0 at t1 = 2 s at V = 25 m/s; baseline = q just before t1; peak over
/// t1 ≤ t < 6 s, the damper's phase switch), simulated in this process.
fn open_loop_reference() -> f64 {
    let mut p = BendingPlant::new(0.01);
    let inputs = PlantInputs {
        gust: GustCommand {
            kind: GustKind::OneMinusCosine,
            amplitude_m_s: 2.0,
            length_m: 25.0,
            front_x_m: -50.0,
        },
        ..PlantInputs::default()
    };
    let mut out = PlantOutputs::default();
    let (mut base, mut peak) = (0.0, 0.0f64);
    for n in 1..600u64 {
        p.step(&inputs, &mut out, StepContext::default()).unwrap();
        let t = n as f64 * 0.01;
        let q = out.surfaces[0].tip_displacement_m[2];
        if t < 2.0 {
            base = q;
        } else {
            peak = peak.max((q - base).abs());
        }
    }
    peak
}

/// In lockstep the damper's open-loop phase sees exactly the in-process open-loop response
/// (same plant, same gust, zero deflections: bit-for-bit the same peak), and its rate feedback
/// (k_d = 0.05 rad/(m/s) on both surfaces adds b_c·k_d·2 = 4 s⁻¹ to the modal damping term
/// 2ζω = 3.8 s⁻¹) lowers the peak of the second, identical gust by more than 10 %.
#[test]
fn damper_lowers_the_tip_peak_against_open_loop() {
    let sc = Scope::new("damper");
    let server = sc.spawn(
        "server",
        &[
            (
                "AEROPLANT_TEST_SERVER_TOML",
                "mode = \"lockstep\"\nduration_s = 18.0".into(),
            ),
            ("AEROPLANT_TEST_FLIGHT_V", "25".into()),
        ],
    );
    let report = sc.dir.join("damper.json");
    let damper = std::process::Command::new(env!("CARGO_BIN_EXE_aeroplant-gust-damper"))
        .args([
            "--instance",
            &sc.instance,
            "--ipc-prefix",
            &sc.prefix,
            "--timeout-s",
            "120",
            "--report-json",
        ])
        .arg(&report)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let d = wait(damper, 180.0, "gust damper");
    let s = wait(server, 180.0, "server");
    assert_eq!(d.code, Some(0), "{}\n{}", d.stdout, d.stderr);
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let open = r["open_loop_peak_tip_m"].as_f64().unwrap();
    let closed = r["closed_loop_peak_tip_m"].as_f64().unwrap();
    let reference = open_loop_reference();
    assert!(
        (open - reference).abs() <= 1e-12 * reference,
        "open loop {open} vs in-process {reference}"
    );
    assert!(closed < 0.9 * open, "closed {closed} open {open}");
    assert_eq!(r["inputs_rejected_by_server"], 0);
}

/// The damper sees a SIGKILLed server gone from the telemetry's heartbeat (shared
/// `ControllerPorts::server_liveness`), while the server waited in lockstep for a second
/// controller, and exits with an error saying so, the heartbeat still for less than a second.
#[test]
fn damper_notices_a_killed_server() {
    let sc = Scope::new("damper-kill");
    let server = sc.spawn(
        "server",
        &[
            (
                "AEROPLANT_TEST_SERVER_TOML",
                "mode = \"lockstep\"\nduration_s = 18.0\n[server.controllers]\nlockstep_expected = 2\nlockstep_timeout_s = 60.0"
                    .into(),
            ),
            ("AEROPLANT_TEST_FLIGHT_V", "25".into()),
        ],
    );
    let damper = std::process::Command::new(env!("CARGO_BIN_EXE_aeroplant-gust-damper"))
        .args([
            "--instance",
            &sc.instance,
            "--ipc-prefix",
            &sc.prefix,
            "--timeout-s",
            "60",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Long enough for the server to start and the damper to see its heartbeat.
    std::thread::sleep(std::time::Duration::from_secs(3));
    ipc_support::procs::kill9(server);
    let d = wait(damper, 60.0, "gust damper");
    assert_ne!(d.code, Some(0), "{}\n{}", d.stdout, d.stderr);
    let text = d
        .stderr
        .split("heartbeat stood still for ")
        .nth(1)
        .unwrap_or_else(|| panic!("{}", d.stderr));
    let silent: f64 = text.split(' ').next().unwrap().parse().unwrap();
    assert!(silent < 1.0, "noticed after {silent} s");
}

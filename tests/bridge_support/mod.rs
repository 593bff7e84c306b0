//! Child-process roles of the bridge tests, beside those of tests/ipc_support (the server serving
//! the TEST-ONLY bending plant): the bridge itself, a controller that runs over either transport
//! with the same control law, and a remote client that sends another layout.
#![allow(dead_code)]

use aeroplant::bridge::{BridgeOptions, RemoteOptions, RemotePorts};
use aeroplant::ipc::messages::{channels, flags};
use aeroplant::ipc::{ControllerPorts, InputMsg, IpcOptions, Liveness, StateMsg};
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

fn env(k: &str) -> Option<String> {
    std::env::var(k).ok()
}

fn opts() -> IpcOptions {
    IpcOptions {
        instance: env("AEROPLANT_TEST_INSTANCE").unwrap(),
        prefix: env("AEROPLANT_TEST_PREFIX"),
    }
}

fn dir() -> PathBuf {
    PathBuf::from(env("AEROPLANT_TEST_DIR").unwrap())
}

/// A free TCP port on loopback for one bridge (bound, read, released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The loopback endpoint of `port`.
pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// Runs a bridge role when `AEROPLANT_TEST_ROLE` names one; returns otherwise (the roles of
/// tests/ipc_support are tried next).
pub fn run() {
    let Some(role) = env("AEROPLANT_TEST_ROLE") else {
        return;
    };
    let code = match role.as_str() {
        "bridge" => bridge(),
        "zcontroller" => controller(),
        "zwrong" => wrong_layout(),
        _ => return,
    };
    std::io::stdout().flush().ok();
    std::process::exit(code);
}

/// The bridge on `AEROPLANT_TEST_ZENOH` until the file `stop-bridge` appears in the test
/// directory (or it is killed). Prints its final status as `key=value` lines.
fn bridge() -> i32 {
    let o = BridgeOptions {
        ipc: opts(),
        listen: vec![env("AEROPLANT_TEST_ZENOH").unwrap()],
        connect: Vec::new(),
        zenoh_config: None,
    };
    let stop = AtomicBool::new(false);
    let stop_file = dir().join("stop-bridge");
    let result = std::thread::scope(|s| {
        s.spawn(|| {
            while !stop.load(Ordering::SeqCst) {
                if stop_file.exists() {
                    stop.store(true, Ordering::SeqCst);
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        });
        let r = aeroplant::bridge::run(&o, &stop, &|line| eprintln!("bridge: {line}"));
        stop.store(true, Ordering::SeqCst);
        r
    });
    match result {
        Ok(st) => {
            println!("forwarded_inputs={}", st.forwarded_inputs);
            println!("refused_inputs={}", st.refused_inputs);
            println!("last_refusal={}", st.last_refusal.unwrap_or_default());
            0
        }
        Err(e) => {
            eprintln!("bridge failed: {e}");
            1
        }
    }
}

/// A controller over this machine's iceoryx2 services or over Zenoh through a bridge.
enum Ports {
    Local(Box<ControllerPorts>),
    Remote(Box<RemotePorts>),
}

impl Ports {
    fn wait_state(&self, t: Duration) -> Result<Option<StateMsg>, String> {
        match self {
            Ports::Local(p) => p.wait_state(t).map_err(|e| e.to_string()),
            Ports::Remote(p) => p.wait_state(t).map_err(|e| e.to_string()),
        }
    }
    fn send(&self, i: InputMsg) -> Result<(), String> {
        match self {
            Ports::Local(p) => p.send(i).map_err(|e| e.to_string()),
            Ports::Remote(p) => p.send(i).map_err(|e| e.to_string()),
        }
    }
    fn liveness(&self) -> Result<Liveness, String> {
        match self {
            Ports::Local(p) => p.server_liveness().map_err(|e| e.to_string()),
            Ports::Remote(p) => p.server_liveness().map_err(|e| e.to_string()),
        }
    }
}

fn connect(id: u32) -> Result<Ports, String> {
    match env("AEROPLANT_TEST_ZENOH") {
        Some(ep) => {
            let o = RemoteOptions::new(&env("AEROPLANT_TEST_INSTANCE").unwrap(), &ep);
            RemotePorts::connect(&o, id)
                .map(|p| Ports::Remote(Box::new(p)))
                .map_err(|e| e.to_string())
        }
        None => ControllerPorts::connect(&opts(), id)
            .map(|p| Ports::Local(Box::new(p)))
            .map_err(|e| e.to_string()),
    }
}

/// Answers every new state with δ = −0.5 q on the aileron and a constant 2 m/s gust, over
/// Zenoh when `AEROPLANT_TEST_ZENOH` names the bridge's endpoint, else locally; with
/// `AEROPLANT_TEST_RECORD` it writes every state's physics (as bits) to that file. Ends at the
/// server's last state, after `AEROPLANT_TEST_RUN_S` (default 30 s), or when the heartbeat says
/// the server is gone. Prints what it saw as `key=value` lines.
fn controller() -> i32 {
    let id: u32 = env("AEROPLANT_TEST_CONTROLLER_ID")
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    let run_s: f64 = env("AEROPLANT_TEST_RUN_S")
        .and_then(|v| v.parse().ok())
        .unwrap_or(30.0);
    let mut record =
        env("AEROPLANT_TEST_RECORD").map(|f| std::fs::File::create(dir().join(f)).unwrap());
    let ports = match connect(id) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            return 3;
        }
    };
    let t0 = Instant::now();
    let (mut answered, mut saw_silent, mut clean_after_answer, mut gone) =
        (0u64, false, false, false);
    let mut last_step: Option<u64> = None;
    let mut first_answer: Option<u64> = None;
    let mut last_recorded: Option<u64> = None;
    while t0.elapsed().as_secs_f64() < run_s {
        let s = match ports.wait_state(Duration::from_millis(100)) {
            Ok(Some(s)) => s,
            Ok(None) => {
                if let Ok(Liveness::Gone { .. }) = ports.liveness() {
                    gone = true;
                    break;
                }
                continue;
            }
            Err(e) => {
                eprintln!("{e}");
                return 4;
            }
        };
        let f = s.header.flags;
        saw_silent |= f & flags::CONTROLLER_SILENT != 0;
        if let Some(fa) = first_answer {
            if s.header.step > fa + 20
                && f & flags::CONTROLLER_SILENT == 0
                && s.header.controllers_connected >= 1
            {
                clean_after_answer = true;
            }
        }
        if let Some(r) = record.as_mut() {
            if last_recorded.is_none_or(|l| s.header.step > l) {
                last_recorded = Some(s.header.step);
                let mut line = format!("{}", s.header.step);
                for x in s
                    .tip_displacement_m
                    .iter()
                    .flatten()
                    .chain(s.node_displacement_m[..3].iter().flatten())
                    .chain(s.applied_control_rad.iter())
                {
                    line.push_str(&format!(" {:016x}", x.to_bits()));
                }
                writeln!(r, "{line}").unwrap();
            }
        }
        if f & flags::SHUTTING_DOWN != 0 {
            break;
        }
        if last_step == Some(s.header.step) {
            continue;
        }
        last_step = Some(s.header.step);
        let mut i = InputMsg {
            step_answered: s.header.step,
            channels: channels::GUST | 0b01,
            gust_kind: 1,
            gust_amplitude_m_s: 2.0,
            ..Default::default()
        };
        i.control_deflection_rad[0] = (-0.5 * s.tip_displacement_m[0][2]).clamp(-0.35, 0.35);
        if let Err(e) = ports.send(i) {
            eprintln!("{e}");
            return 5;
        }
        first_answer.get_or_insert(s.header.step);
        answered += 1;
    }
    println!("answered={answered}");
    println!("saw_silent={}", saw_silent as u8);
    println!("clean_after_answer={}", clean_after_answer as u8);
    println!("gone={}", gone as u8);
    0
}

/// A remote client built against another layout: sends `AEROPLANT_TEST_SENDS` inputs tagged
/// `aeroplant::Input::v1` (layout 1, 120 bytes) with 120-byte payloads, then one with this
/// build's tag but a short payload, as controller 77; then waits for the bridge's status to
/// count them and prints it.
fn wrong_layout() -> i32 {
    let sends: u64 = env("AEROPLANT_TEST_SENDS")
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    let o = RemoteOptions::new(
        &env("AEROPLANT_TEST_INSTANCE").unwrap(),
        &env("AEROPLANT_TEST_ZENOH").unwrap(),
    );
    let ports = match RemotePorts::connect(&o, 77) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            return 3;
        }
    };
    // Wait for the bridge to be serving states, so that its input subscriber is declared.
    let t0 = Instant::now();
    while ports
        .wait_state(Duration::from_millis(100))
        .ok()
        .flatten()
        .is_none()
    {
        if t0.elapsed() > Duration::from_secs(20) {
            eprintln!("no state from the bridge");
            return 6;
        }
    }
    let mut old = vec![0u8; 120];
    old[4] = 77;
    for _ in 0..sends {
        if ports
            .send_bytes(&old, b"type=aeroplant::Input::v1;layout=1;size=120")
            .is_err()
        {
            return 5;
        }
    }
    let ours = aeroplant::bridge::Tag::input().text();
    if ports.send_bytes(&old, ours.as_bytes()).is_err() {
        return 5;
    }
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(20) {
        if let Some(st) = ports.bridge_status() {
            if st.refused_inputs > sends {
                println!("refused_inputs={}", st.refused_inputs);
                println!("forwarded_inputs={}", st.forwarded_inputs);
                println!("last_refusal={}", st.last_refusal.unwrap_or_default());
                return 0;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    eprintln!("the bridge's status never counted the refusals");
    7
}

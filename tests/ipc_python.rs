//! The Python controller (clients/python): its ctypes mirrors against `aeroplant describe
//! --json`, and a live lockstep run against a server child serving the TEST-ONLY bending plant.
//! Both skip with a message when python3 (or, for the live run, its `iceoryx2` package) is
//! missing.

mod ipc_support;

use ipc_support::procs::{wait, Scope};
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

#[test]
#[ignore = "entry point of the child processes the other tests start"]
fn child_entry() {
    ipc_support::roles::run();
}

fn python_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("clients/python")
}

fn python_has(module: &str) -> bool {
    Command::new("python3")
        .args(["-c", &format!("import {module}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

/// Every variable of the three messages (name, byte offset, element type, count), their type
/// names, sizes and alignments agree between the Rust layout (`describe --json`, built from
/// `offset_of!`) and the Python ctypes mirrors.
#[test]
fn python_mirrors_match_describe() {
    if !python_has("ctypes") {
        eprintln!("skipped: python3 not found");
        return;
    }
    let out = Command::new(env!("CARGO_BIN_EXE_aeroplant"))
        .args(["describe", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut py = Command::new("python3")
        .arg("check_layout.py")
        .current_dir(python_dir())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    py.stdin.take().unwrap().write_all(&out.stdout).unwrap();
    let r = py.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(
        r.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(text.contains("layout ok: 109 variables"), "{text}");
}

/// A lockstep run of 100 steps waits for the Python controller's answer to every step: the
/// server finishes all 100 and counts at least 100 accepted inputs from controller 200.
#[test]
fn python_controller_is_served_in_lockstep() {
    if !python_has("iceoryx2") {
        eprintln!(
            "skipped: the Python iceoryx2 package is missing (pip install 'iceoryx2==0.10.*')"
        );
        return;
    }
    let sc = Scope::new("python");
    let server = sc.spawn("server", &[("AEROPLANT_TEST_SERVER_TOML", "mode = \"lockstep\"\nduration_s = 1.0\n[server.controllers]\nlockstep_timeout_s = 20.0".into())]);
    let py = Command::new("python3")
        .args([
            "controller.py",
            "--instance",
            &sc.instance,
            "--ipc-prefix",
            &sc.prefix,
            "--controller-id",
            "200",
            "--gust-m-s",
            "1.0",
            "--seconds",
            "60",
        ])
        .current_dir(python_dir())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let p = wait(py, 90.0, "python controller");
    let s = wait(server, 90.0, "server");
    assert_eq!(p.code, Some(0), "{}{}", p.stdout, p.stderr);
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sc.dir.join("server.json")).unwrap())
            .unwrap();
    assert_eq!(r["steps"], 100);
    assert_eq!(r["controllers"][0]["id"], 200);
    assert!(
        r["controllers"][0]["accepted"].as_u64().unwrap() >= 100,
        "{r}"
    );
    assert_eq!(r["counters"]["inputs_rejected"], 0);
}

/// `aeroplant describe --json` for `instance`, written into the scope's directory.
fn describe_file(sc: &Scope) -> PathBuf {
    let out = Command::new(env!("CARGO_BIN_EXE_aeroplant"))
        .args(["describe", "--json", "--instance", &sc.instance])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let p = sc.dir.join("describe.json");
    std::fs::write(&p, &out.stdout).unwrap();
    p
}

/// Starts clients/python/describe_controller.py against `sc` with `args`.
fn describe_controller(sc: &Scope, desc: &std::path::Path, args: &[&str]) -> std::process::Child {
    Command::new("python3")
        .arg("describe_controller.py")
        .arg(desc)
        .args(["--ipc-prefix", &sc.prefix])
        .args(args)
        .current_dir(python_dir())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn server_report(sc: &Scope) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(sc.dir.join("server.json")).unwrap()).unwrap()
}

fn wait_for(path: &std::path::Path, secs: f64) {
    let t0 = std::time::Instant::now();
    while !path.exists() {
        assert!(
            t0.elapsed().as_secs_f64() < secs,
            "{} did not appear",
            path.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// A controller written from `aeroplant describe --json` alone (clients/python/
/// describe_controller.py builds its ctypes structures from the description's offsets and types,
/// not from the project's mirrors): served in lockstep (its deflection applied, all 100 steps),
/// restarted in lockstep after a SIGKILL (the restarted one picks up the run), served in
/// realtime, and it sees a SIGKILLed server gone within a second from the heartbeat.
#[test]
fn describe_only_controller_lockstep_restart_realtime_and_server_death() {
    if !python_has("iceoryx2") {
        eprintln!(
            "skipped: the Python iceoryx2 package is missing (pip install 'iceoryx2==0.10.*')"
        );
        return;
    }
    let lockstep =
        "mode = \"lockstep\"\nduration_s = 1.0\n[server.controllers]\nlockstep_timeout_s = 30.0";

    // Lockstep: every step answered, the deflection applied.
    let sc = Scope::new("py-desc-ls");
    let desc = describe_file(&sc);
    let server = sc.spawn("server", &[("AEROPLANT_TEST_SERVER_TOML", lockstep.into())]);
    let py = describe_controller(&sc, &desc, &["--gust-m-s", "1.0"]);
    let p = wait(py, 90.0, "describe controller");
    let s = wait(server, 90.0, "server");
    assert_eq!(p.code, Some(0), "{}{}", p.stdout, p.stderr);
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    assert!(p.stdout.contains("applied_ok=1"), "{}", p.stdout);
    assert!(p.stdout.contains("end=shutdown"), "{}", p.stdout);
    let r = server_report(&sc);
    assert_eq!(r["steps"], 100);
    assert_eq!(r["controllers"][0]["id"], 300);
    assert_eq!(r["counters"]["inputs_rejected"], 0, "{r}");

    // Lockstep: SIGKILLed after 30 answers while the server waits for it, restarted.
    let sc = Scope::new("py-desc-rs");
    let desc = describe_file(&sc);
    let server = sc.spawn("server", &[("AEROPLANT_TEST_SERVER_TOML", lockstep.into())]);
    let marker = sc.dir.join("hung");
    let marker_arg = marker.to_string_lossy().into_owned();
    let first = describe_controller(&sc, &desc, &["--hang-at", "30", "--marker", &marker_arg]);
    wait_for(&marker, 60.0);
    ipc_support::procs::kill9(first);
    let second = describe_controller(&sc, &desc, &[]);
    let p = wait(second, 90.0, "restarted describe controller");
    let s = wait(server, 90.0, "server");
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    assert_eq!(p.code, Some(0), "{}{}", p.stdout, p.stderr);
    assert!(p.stdout.contains("end=shutdown"), "{}", p.stdout);
    let r = server_report(&sc);
    assert_eq!(r["steps"], 100);
    assert!(r["counters"]["rejoins"].as_u64().unwrap() >= 1, "{r}");

    // Realtime: served until the server is SIGKILLed, which it sees within a second.
    let sc = Scope::new("py-desc-rt");
    let desc = describe_file(&sc);
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            "duration_s = 60.0\ntimer_floor_s = 0.1".into(),
        )],
    );
    let marker = sc.dir.join("watching");
    let marker_arg = marker.to_string_lossy().into_owned();
    let py = describe_controller(&sc, &desc, &["--marker", &marker_arg]);
    wait_for(&marker, 60.0);
    std::thread::sleep(std::time::Duration::from_millis(500));
    ipc_support::procs::kill9(server);
    let p = wait(py, 30.0, "describe controller after the server's death");
    assert_eq!(p.code, Some(0), "{}{}", p.stdout, p.stderr);
    assert!(p.stdout.contains("end=server_gone"), "{}", p.stdout);
    assert!(p.stdout.contains("applied_ok=1"), "{}", p.stdout);
    let gone: f64 = ipc_support::procs::value(&p.stdout, "gone_silent_s")
        .unwrap()
        .parse()
        .unwrap();
    assert!(gone < 1.0, "noticed after {gone} s");
}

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
    assert!(text.contains("layout ok: 77 variables"), "{text}");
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

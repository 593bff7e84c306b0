//! Issue 17: the start-up calibration of `serve` (`server.calibrate`, `serve --calibrate`).
//! Nothing here asserts a time: a run either finds a wake that fits (the report says which
//! and what it gave up) or refuses to start, and the tests check what each outcome says.

use serde_json::Value;
use std::process::{Command, Output};

/// Patil's wing on a small lattice: a step well under a millisecond.
const SMALL: &[&str] = &[
    "--set",
    "aero.surfaces.0.chordwise_panels=2",
    "--set",
    "aero.surfaces.0.spanwise_panels=6",
    "--set",
    "aero.wake_rows=10",
    "--set",
    "server.calibrate_steps=20",
    "--set",
    "server.timer_floor_s=0",
];

fn serve(name: &str, extra: &[&str]) -> (Output, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("aeroplant-cal-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let report = dir.join("server.json");
    let prefix = format!("apcal{}{name}_", std::process::id());
    let mut args: Vec<String> = [
        "serve",
        "config/hale-wing.toml",
        "--duration-s",
        "0.25",
        "--instance",
        name,
        "--ipc-prefix",
        &prefix,
        "--report-json",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.push(report.display().to_string());
    args.extend(SMALL.iter().chain(extra).map(|s| s.to_string()));
    let out = Command::new(env!("CARGO_BIN_EXE_aeroplant"))
        .args(&args)
        .output()
        .expect("aeroplant runs");
    (out, report)
}

fn report(path: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("report written")).unwrap()
}

/// A realtime serve with `--calibrate` and the whole of dt allowed runs the calibration, serves
/// the chosen wake and writes the choice, the candidates and the fidelity given up into the
/// report.
#[test]
fn realtime_serve_calibrates_and_reports_the_choice() {
    let (out, path) = serve(
        "fits",
        &[
            "--quiet",
            "--calibrate",
            "--mode",
            "realtime",
            "--set",
            "server.calibrate_fraction=1.0",
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("calibration: "), "{err}");
    let v = report(&path);
    let cal = &v["calibration"];
    assert_eq!(cal["configured_wake_rows"], 10, "{cal}");
    assert_eq!(cal["steps"], 20, "{cal}");
    let candidates = cal["candidates"].as_array().expect("candidates");
    assert_eq!(candidates[0]["wake_rows"], 10, "{cal}");
    // The first candidate is the configured wake: the reference of the fidelity columns.
    assert_eq!(candidates[0]["lift_difference"], 0.0, "{cal}");
    let chosen = &cal["chosen"];
    let rows = chosen["wake_rows"].as_u64().expect("a wake was chosen");
    assert!((1..=10).contains(&rows), "{cal}");
    assert_eq!(chosen["fits"], true, "{cal}");
    assert!(chosen["p99_9_ms"].as_f64().unwrap() <= cal["dt_s"].as_f64().unwrap() * 1e3);
    assert_eq!(
        chosen["overrides"][0],
        format!("aero.wake_rows={rows}"),
        "{cal}"
    );
    let fraction = chosen["wake_length_fraction"].as_f64().unwrap();
    assert!(fraction > 0.0 && fraction <= 1.0, "{cal}");
    for key in ["lift_difference", "tip_deflection_difference"] {
        let d = chosen[key].as_f64().unwrap();
        assert!(d.is_finite() && d >= 0.0, "{key}: {cal}");
    }
    assert!(cal["comparison_time_s"].as_f64().unwrap() > 0.0, "{cal}");
}

/// When no wake fits (a share of dt no step can meet), a realtime serve refuses to start and
/// says why, rather than overrun.
#[test]
fn realtime_serve_refuses_when_no_wake_fits() {
    let (out, _) = serve(
        "refuse",
        &[
            "--mode",
            "realtime",
            "--set",
            "server.calibrate=true",
            "--set",
            "server.calibrate_fraction=1e-9",
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("no wake extent fits"), "{err}");
    assert!(err.contains("refusing to start in realtime"), "{err}");
}

/// Fast and lockstep runs keep the configured wake (no deadline; reproducible across
/// machines) and say so.
#[test]
fn fast_serve_skips_the_calibration() {
    let (out, path) = serve("skip", &["--mode", "fast", "--calibrate"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("calibration skipped in fast mode"), "{err}");
    assert!(report(&path).get("calibration").is_none());
}

/// A bad calibration key is named with its value and limit, beside every other violation.
#[test]
fn bad_calibration_keys_are_all_named() {
    let out = Command::new(env!("CARGO_BIN_EXE_aeroplant"))
        .args([
            "serve",
            "config/hale-wing.toml",
            "--instance",
            "badcal",
            "--set",
            "server.calibrate_fraction=1.5",
            "--set",
            "server.calibrate_steps=2",
            "--set",
            "server.calibrate_max_treecode_tolerance=-1.0",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    for (key, value) in [
        ("server.calibrate_fraction", "1.5"),
        ("server.calibrate_steps", "2"),
        ("server.calibrate_max_treecode_tolerance", "-1"),
    ] {
        assert!(err.contains(key) && err.contains(value), "{key}: {err}");
    }
}

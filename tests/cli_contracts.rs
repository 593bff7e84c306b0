//! The command-line contracts that checks outside the project rely on: command names and the
//! JSON keys the issues spell out, run through the real binary on the shipped configurations
//! (coarsened with `--set` where the full case would be slow).

use serde_json::Value;
use std::process::Command;

fn aeroplant(args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_aeroplant"))
        .args(args)
        .output()
        .expect("aeroplant runs");
    assert!(
        out.status.success(),
        "aeroplant {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "aeroplant {args:?} printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn modes_json_is_ascending_frequencies() {
    let v = aeroplant(&["modes", "config/hale-wing.toml", "--json"]);
    let modes = v["modes"].as_array().unwrap();
    assert!(modes.len() >= 4);
    let hz: Vec<f64> = modes.iter().map(|m| num(&m["frequency_hz"])).collect();
    assert!(hz.windows(2).all(|w| w[0] <= w[1]));
    // Patil's first flap mode, 2.243 rad/s (docs/verification.md, "Patil's HALE wing"), within 1%.
    assert!((num(&modes[0]["frequency_rad_s"]) - 2.243).abs() / 2.243 < 0.01);
}

#[test]
fn static_json_has_members_and_surfaces() {
    let coarse = [
        "--set",
        "aero.surfaces.0.chordwise_panels=4",
        "--set",
        "aero.surfaces.0.spanwise_panels=16",
    ];
    let mut args = vec!["static", "config/hale-wing.toml", "--json"];
    args.extend(coarse);
    let v = aeroplant(&args);
    assert_eq!(v["converged"], Value::Bool(true));
    assert!(v["iterations"].as_u64().is_some());
    let m = &v["members"][0];
    assert!(m["name"].is_string());
    assert_eq!(m["end_position_m"].as_array().unwrap().len(), 3);
    assert_eq!(m["end_displacement_m"].as_array().unwrap().len(), 3);
    let s = &v["surfaces"][0];
    for k in ["cl", "lift_n"] {
        assert!(s[k].is_number(), "{k}");
    }
    assert!(num(&s["tip_displacement_m"][2]) > 0.1, "the wing bends up");
}

#[test]
fn aero_json_and_alpha_override() {
    let v = aeroplant(&[
        "aero",
        "config/swept-wing-bertin.toml",
        "--json",
        "--alpha-deg",
        "1",
    ]);
    let s = &v["surfaces"][0];
    for k in ["name", "cl", "cd_induced", "cm"] {
        assert!(!s[k].is_null(), "{k}");
    }
    // Bertin & Smith: CL_alpha 0.0601 per degree.
    assert!((num(&v["cl"]) - 0.0601).abs() < 0.001);
}

#[test]
fn trim_json_balances_weight() {
    let v = aeroplant(&[
        "trim",
        "config/hale-aircraft.toml",
        "--json",
        "--set",
        "flight.airspeed_m_s=40",
        "--set",
        "flight.alpha_deg=2.5",
    ]);
    let alpha = num(&v["alpha_deg"]);
    assert!((alpha - 2.5).abs() / 2.5 < 0.15, "alpha {alpha}");
    assert_eq!(v["surfaces"].as_array().unwrap().len(), 2);
}

#[test]
fn flutter_json_sweep() {
    let v = aeroplant(&[
        "flutter",
        "config/goland.toml",
        "--speeds",
        "155:180:25",
        "--json",
        "--set",
        "coupling.flutter.duration_s=1.0",
    ]);
    let sweep = v["sweep"].as_array().unwrap();
    assert_eq!(sweep.len(), 2);
    assert!(num(&sweep[0]["growth_rate_1_s"]) < 0.0);
    assert!(num(&sweep[1]["growth_rate_1_s"]) > 0.0);
    let speed = num(&v["flutter_speed_m_s"]);
    assert!((155.0..180.0).contains(&speed));
    assert!(v["flutter_frequency_rad_s"].is_number());
}

#[test]
fn simulate_json_and_csv() {
    let dir = std::env::temp_dir().join(format!("aeroplant-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("run.csv");
    let vtk = dir.join("vtk");
    let v = aeroplant(&[
        "simulate",
        "config/hale-aircraft.toml",
        "--steps",
        "12",
        "--json",
        "--csv",
        csv.to_str().unwrap(),
        "--vtk",
        vtk.to_str().unwrap(),
        "--vtk-every",
        "6",
        "--set",
        "aero.wake_rows=24",
    ]);
    assert_eq!(v["steps"].as_u64(), Some(12));
    assert!(v["wall_time_s"].is_number());
    assert_eq!(v["surfaces"].as_array().unwrap().len(), 2);
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 13, "header and a row per step");
    assert!(lines[0].starts_with("step,time_s"));
    assert!(lines[0].contains("wing_cl") && lines[0].contains("tail_tip_z_m"));
    assert!(vtk.join("wing_wake_000012.vtk").exists());
    assert!(vtk.join("beam_000006.vtk").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_bad_override_names_the_key_and_fails() {
    let out = Command::new(env!("CARGO_BIN_EXE_aeroplant"))
        .args([
            "static",
            "config/goland.toml",
            "--set",
            "flight.airspeed_m_s=-3",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("flight.airspeed_m_s") && err.contains("-3"),
        "{err}"
    );
}

/// A 1−cos gust from the config lifts the wing above its steady lift and back (the gust is
/// 20 m long: at 25 m/s it has passed the wing after 3 s).
#[test]
fn simulate_flies_through_a_configured_gust() {
    let v = aeroplant(&[
        "simulate",
        "config/hale-wing.toml",
        "--steps",
        "300",
        "--json",
        "--set",
        "coupling.motion.kind=none",
        "--set",
        "coupling.simulate.gust.kind=one-minus-cosine",
        "--set",
        "coupling.simulate.gust.amplitude_m_s=1.0",
        "--set",
        "coupling.simulate.gust.length_m=20",
        "--set",
        "aero.surfaces.0.chordwise_panels=4",
        "--set",
        "aero.surfaces.0.spanwise_panels=16",
        "--set",
        "aero.wake_rows=40",
    ]);
    let s = &v["surfaces"][0];
    let (lo, hi) = (num(&s["cl_min"]), num(&s["cl_max"]));
    // Quasi-steady bound of the gust's incidence: 1 m/s over 25 m/s is 2.3 deg.
    assert!(hi - lo > 0.05, "the gust changes the lift ({lo}..{hi})");
    assert!(hi - lo < 2.0 * std::f64::consts::PI * (1.0f64 / 25.0).atan() * 1.5);
}

/// `calibrate` measures a shrinking sequence of wake extents and stops at the first whose p99.9
/// fits; with the whole of dt allowed, Patil's wing on a small lattice (a step of well under a
/// millisecond against dt = 12.5 ms) fits at once. A bad fraction names the option and its
/// limit.
#[test]
fn calibrate_json_picks_a_wake_that_fits() {
    let v = aeroplant(&[
        "calibrate",
        "config/hale-wing.toml",
        "--set",
        "aero.surfaces.0.chordwise_panels=2",
        "--set",
        "aero.surfaces.0.spanwise_panels=6",
        "--set",
        "aero.wake_rows=10",
        "--steps",
        "20",
        "--fraction",
        "1.0",
        "--json",
    ]);
    let candidates = v["candidates"].as_array().expect("candidates");
    assert!(!candidates.is_empty());
    assert_eq!(candidates[0]["wake_rows"], 10, "{v}");
    let rows: Vec<u64> = candidates
        .iter()
        .map(|c| c["wake_rows"].as_u64().unwrap())
        .collect();
    assert!(rows.windows(2).all(|w| w[1] < w[0]), "{rows:?}");
    let chosen = &v["chosen"];
    assert!(chosen.is_object(), "{v}");
    assert!(num(&chosen["p99_9_ms"]) <= num(&v["dt_s"]) * 1e3, "{v}");
    assert_eq!(
        chosen["overrides"][0],
        format!("aero.wake_rows={}", chosen["wake_rows"]),
        "{v}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_aeroplant"))
        .args(["calibrate", "config/hale-wing.toml", "--fraction", "1.5"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--fraction") && err.contains("1.5"), "{err}");
}

/// `timer-floor --busy`: the busy-loop probe's JSON, with every classified pause counted among
/// the pauses and the longest of each class no longer than the longest pause.
#[test]
fn timer_floor_busy_probe_json() {
    let v = aeroplant(&[
        "timer-floor",
        "--busy",
        "--seconds",
        "0.3",
        "--threshold-us",
        "50",
        "--json",
    ]);
    let p = &v["busy_probe"];
    let gaps = num(&p["gaps"]);
    assert!(num(&p["descheduled"]) + num(&p["charged"]) <= gaps, "{p}");
    assert!(
        num(&p["descheduled_max_us"]) <= num(&p["max_gap_us"]),
        "{p}"
    );
    assert!(num(&p["charged_max_us"]) <= num(&p["max_gap_us"]), "{p}");
    assert!(num(&p["reads_per_s"]) > 1e4, "{p}");
    assert_eq!(num(&p["threshold_us"]), 50.0);
    assert!(v["environment"].is_object());
}

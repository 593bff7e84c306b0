//! Issue 18: every bad input of the server and the solvers is named, with its key, value and
//! limit, before anything runs or allocates. Each test is named after the bug it pins.

use std::io::Write;
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aeroplant"))
        .args(args)
        .output()
        .expect("aeroplant runs")
}

/// The command fails cleanly (exit 1, not a signal or abort) and its stderr, returned, says why.
fn fails(args: &[&str]) -> String {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "aeroplant {args:?}: {err}");
    err
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = run(args);
    assert!(
        out.status.success(),
        "aeroplant {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

/// Bug 2: `--instance` goes through `server.instance`'s validation: a slash, the empty name and
/// 65 characters are refused before any service is opened.
#[test]
fn bug2_instance_flag_is_validated_like_the_key() {
    let long = "a".repeat(65);
    for bad in ["bad/name", "", long.as_str()] {
        let err = fails(&["serve", "--instance", bad, "--ipc-prefix", "i18v_b2_"]);
        assert!(err.contains("server.instance"), "{bad:?}: {err}");
        assert!(err.contains("1 to 64 characters"), "{bad:?}: {err}");
    }
    // --duration-s goes through server.duration_s's validation too.
    let err = fails(&["serve", "--duration-s=-1", "--instance", "x"]);
    assert!(err.contains("server.duration_s"), "{err}");
}

/// Bug 3: a lattice whose dense matrices cannot fit is refused by validation, naming the panel
/// keys, the estimate and the limit, instead of aborting in the allocator (exit 134).
#[test]
fn bug3_huge_lattice_is_a_config_error_not_an_abort() {
    let err = fails(&[
        "aero",
        "config/rect-wing-ar8.toml",
        "--set",
        "aero.surfaces.0.spanwise_panels=4096",
        "--set",
        "aero.surfaces.0.chordwise_panels=64",
    ]);
    for want in [
        "aero.surfaces.0.spanwise_panels = 4096",
        "aero.surfaces.0.chordwise_panels = 64",
        "TiB",
        "the limit is",
        "aero.max_memory_mib",
    ] {
        assert!(err.contains(want), "{want}: {err}");
    }
}

/// Bug 3: `aero.max_memory_mib` is the limit when given, and the violation is listed with the
/// others.
#[test]
fn bug3_max_memory_mib_caps_the_estimate() {
    let text = std::fs::read_to_string("config/rect-wing-ar8.toml").unwrap();
    let ok = aeroplant::config::from_str(&text, "t").expect("the shipped config fits");
    let e = ok.aero.as_ref().unwrap().memory_estimate();
    // 8 x 32 rings: 7 k² f64 of dense matrices.
    assert_eq!(e.rings, 256);
    assert_eq!(e.dense_bytes, 7.0 * 256.0 * 256.0 * 8.0);
    let capped = aeroplant::config::from_str_with_overrides(
        &text,
        "t",
        &[
            "aero.max_memory_mib=1".to_string(),
            "flight.airspeed_m_s=-1".to_string(),
        ],
    )
    .expect_err("1 MiB is too little")
    .to_string();
    assert!(capped.contains("2 violation(s)"), "{capped}");
    assert!(capped.contains("aero.max_memory_mib"), "{capped}");
    assert!(capped.contains("flight.airspeed_m_s"), "{capped}");
}

/// Bug 7: a time step the server cannot pace is a config error that gives the real limit.
#[test]
fn bug7_huge_dt_names_the_period_limit() {
    let err = fails(&[
        "serve",
        "config/rect-wing-ar8.toml",
        "--set",
        "coupling.dt_s=1e6",
        "--mode",
        "fast",
        "--instance",
        "i18v-b7",
        "--ipc-prefix",
        "i18v_b7_",
    ]);
    assert!(err.contains("coupling.dt_s"), "{err}");
    assert!(err.contains("below 1000 s"), "{err}");
    assert!(!err.contains("whole number of nanoseconds"), "{err}");
}

/// A rigid tapered wing: root chord 1 m, tip 0.4 m, 4 x 8 panels per half, 20 frozen wake rows.
fn tapered_wing(extra: &str) -> tempfile_path::TempPath {
    let text = format!(
        r#"
[flight]
airspeed_m_s = 10.0
air_density_kg_m3 = 1.225
alpha_deg = 4.0
sideslip_deg = 0.0
gravity_m_s2 = 0.0

[aero]
wake_rows = 20
wake_convection = "frozen"

[[aero.surfaces]]
name = "wing"
stations = [
  {{ leading_edge_m = [0.0, 0.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }},
  {{ leading_edge_m = [0.3, 3.0, 0.0], chord_m = 0.4, twist_deg = 0.0 }},
]
chordwise_panels = 4
spanwise_panels = 8
mirror = true
{extra}
"#
    );
    tempfile_path::write(&text)
}

/// Bug 8: `aero` sizes its steady wake rows as `static` does (one root panel chord), so both give
/// the same lift on a tapered wing, and `reference_chord_m` (the moment's reference) leaves the
/// lift alone.
#[test]
fn bug8_aero_and_static_agree_and_reference_chord_sets_no_lift() {
    let plain = tapered_wing("");
    let p = plain.path();
    let aero = json(&["aero", p, "--json"]);
    let stat = json(&["static", p, "--json"]);
    let cl_aero = aero["surfaces"][0]["cl"].as_f64().unwrap();
    let cl_static = stat["surfaces"][0]["cl"].as_f64().unwrap();
    assert!(
        (cl_aero - cl_static).abs() <= 1e-9 * cl_static.abs(),
        "aero {cl_aero} static {cl_static}"
    );
    let chord = tapered_wing("reference_chord_m = 3.0");
    let aero_c = json(&["aero", chord.path(), "--json"]);
    let cl_c = aero_c["surfaces"][0]["cl"].as_f64().unwrap();
    assert!(
        (cl_c - cl_aero).abs() <= 1e-12 * cl_aero.abs(),
        "reference_chord_m changed the lift: {cl_aero} -> {cl_c}"
    );
}

/// A bad `--set` on the built-in default names that key only, not the default's own overrides.
#[test]
fn bad_set_on_the_default_names_only_itself() {
    let err = fails(&["serve", "--set", "server.mode=bogus", "--instance", "x"]);
    assert!(err.contains("server.mode=bogus"), "{err}");
    assert!(!err.contains("flight.airspeed_m_s=25.0"), "{err}");
    assert!(!err.contains("server.lock_memory"), "{err}");
}

/// `--duration-s` shorter than one time step is refused (it used to run one step).
#[test]
fn duration_shorter_than_one_step_is_refused() {
    let err = fails(&[
        "serve",
        "--duration-s",
        "1e-9",
        "--mode",
        "fast",
        "--instance",
        "i18v-dur",
        "--ipc-prefix",
        "i18v_dur_",
    ]);
    assert!(err.contains("server.duration_s"), "{err}");
    assert!(err.contains("shorter than one time step"), "{err}");
}

/// Serving a configuration without `[coupling]` says in the start-up line and the report how dt
/// was chosen.
#[test]
fn serving_without_coupling_says_how_dt_was_chosen() {
    let dir = std::env::temp_dir().join(format!("i18v-dt-{}", std::process::id()));
    let report = dir.join("report.json");
    std::fs::create_dir_all(&dir).unwrap();
    let out = run(&[
        "serve",
        "config/rect-wing-ar8.toml",
        "--set",
        "aero.wake_rows=4",
        "--set",
        "aero.surfaces.0.spanwise_panels=4",
        "--set",
        "aero.surfaces.0.chordwise_panels=2",
        "--mode",
        "fast",
        "--duration-s",
        "0.2",
        "--instance",
        "i18v-dt",
        "--ipc-prefix",
        "i18v_dt_",
        "--report-json",
        report.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("default: one root panel chord"), "{err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let src = v["dt_source"].as_str().expect("dt_source");
    assert!(src.contains("neither coupling.dt_s"), "{src}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A temporary config file, removed on drop.
mod tempfile_path {
    use super::Write;
    use std::path::PathBuf;
    use std::sync::atomic::{AtomicUsize, Ordering};

    pub struct TempPath(PathBuf);
    impl TempPath {
        pub fn path(&self) -> &str {
            self.0.to_str().unwrap()
        }
    }
    impl Drop for TempPath {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }
    pub fn write(text: &str) -> TempPath {
        static N: AtomicUsize = AtomicUsize::new(0);
        let p = std::env::temp_dir().join(format!(
            "i18v-{}-{}.toml",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::File::create(&p)
            .and_then(|mut f| f.write_all(text.as_bytes()))
            .unwrap();
        TempPath(p)
    }
}

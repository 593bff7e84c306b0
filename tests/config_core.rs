//! Configuration core: overrides by dotted path, every violation reported at once with its path
//! and value, unknown keys rejected with the parser's line and column.

use aeroplant::config::{self, ConfigError};

const FLIGHT: &str = r#"
title = "flight only"
[flight]
airspeed_m_s = 25.0
air_density_kg_m3 = 0.0889
alpha_deg = 4.0
sideslip_deg = 0.0
gravity_m_s2 = 9.81
"#;

#[test]
fn a_valid_flight_section_loads() {
    let cfg = config::from_str(FLIGHT, "test").expect("valid");
    let f = cfg.flight.expect("flight");
    assert_eq!(f.airspeed_m_s, 25.0);
    assert!((f.alpha_rad - 4f64.to_radians()).abs() < 1e-15);
}

#[test]
fn an_override_replaces_a_key_and_is_validated_like_the_file() {
    let cfg = config::from_str_with_overrides(FLIGHT, "test", &["flight.airspeed_m_s=40".into()])
        .expect("valid override");
    assert_eq!(cfg.flight.unwrap().airspeed_m_s, 40.0);

    let err = config::from_str_with_overrides(FLIGHT, "test", &["flight.airspeed_m_s=-5".into()])
        .unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("flight.airspeed_m_s must be a positive number of metres per second (got -5)"),
        "{msg}"
    );
}

#[test]
fn an_override_of_an_unknown_key_is_rejected() {
    let err = config::from_str_with_overrides(FLIGHT, "test", &["flight.airspede_m_s=40".into()])
        .unwrap_err();
    assert!(matches!(err, ConfigError::Override { .. }), "{err}");
    assert!(err.to_string().contains("airspede_m_s"), "{err}");
}

#[test]
fn a_malformed_override_names_itself() {
    let err = config::from_str_with_overrides(FLIGHT, "test", &["flight.airspeed_m_s".into()])
        .unwrap_err();
    assert!(err.to_string().contains("expected KEY=VALUE"), "{err}");
}

#[test]
fn every_violation_is_listed_at_once() {
    let text = FLIGHT
        .replace("airspeed_m_s = 25.0", "airspeed_m_s = nan")
        .replace("air_density_kg_m3 = 0.0889", "air_density_kg_m3 = -1.0")
        .replace("alpha_deg = 4.0", "alpha_deg = 120.0");
    let err = config::from_str(&text, "test").unwrap_err();
    match &err {
        ConfigError::Invalid { violations, .. } => {
            let paths: Vec<_> = violations.items().iter().map(|v| v.path.as_str()).collect();
            assert_eq!(
                paths,
                [
                    "flight.airspeed_m_s",
                    "flight.air_density_kg_m3",
                    "flight.alpha_deg"
                ]
            );
        }
        other => panic!("expected Invalid, got {other}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("(got NaN)"), "{msg}");
    assert!(msg.contains("(got 120)"), "{msg}");
}

#[test]
fn an_unknown_key_in_the_file_gives_line_and_column() {
    let text = FLIGHT.replace("sideslip_deg", "sidesilp_deg");
    let err = config::from_str(&text, "case.toml").unwrap_err();
    match &err {
        ConfigError::Parse { line, message, .. } => {
            assert_eq!(*line, 7, "{err}"); // line 1 of FLIGHT is empty
            assert!(message.contains("sidesilp_deg"), "{message}");
        }
        other => panic!("expected Parse, got {other}"),
    }
}

#[test]
fn prescribed_motion_defaults_its_pitch_amplitude_from_the_plunge() {
    // Eq. (23) of the paper: A_alpha = atan(A_h omega / V); docs/verification.md, "Prescribed motions": 8.5 deg at 25 m/s for
    // A_h = 0.7487 m, omega = 5 rad/s.
    let text = format!(
        "{FLIGHT}\n[coupling.motion]\nkind = \"constant-incidence\"\nfrequency_rad_s = 5.0\nplunge_amplitude_m = 0.7487\n"
    );
    let cfg = config::from_str(&text, "test").expect("valid");
    match cfg.coupling.motion {
        config::coupling::Motion::ConstantIncidence {
            pitch_amplitude_rad,
            ..
        } => assert!((pitch_amplitude_rad.to_degrees() - 8.5).abs() < 0.05),
        other => panic!("{other:?}"),
    }
}

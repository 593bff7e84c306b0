//! Bad input gives clear errors, never a NaN that travels (issue 3, "Bad input"), and a wake
//! passing through a surface is not an error.

mod common_uvlm;
use aeroplant::aero::{AeroError, AeroStepError, FlowState, Uvlm};
use aeroplant::config::aero::{AeroConfig, CoreModel};
use aeroplant::parallel::Par;
use common_uvlm::*;
use nalgebra::Vector3;

fn base() -> (AeroConfig, aeroplant::config::flight::Flight) {
    let cfg = config(&rect_wing_toml(6.0, 2, 3, "uniform", "wake_rows = 10"));
    (cfg.aero.unwrap(), cfg.flight.unwrap())
}

/// A station of zero chord makes panels of zero area: `ZeroAreaPanel` names the surface and
/// panel (the validated config refuses chord 0; a config built in code reaches the lattice).
#[test]
fn zero_area_panel_is_an_error() {
    let (mut a, f) = base();
    a.surfaces[0].stations[1].chord_m = 0.0;
    a.surfaces[0].stations[0].chord_m = 0.0;
    match Uvlm::new(&a, &f) {
        Err(AeroError::ZeroAreaPanel { surface, .. }) => assert_eq!(surface, "wing"),
        other => panic!("expected ZeroAreaPanel, got {other:?}"),
    }
}

/// No panels, no surfaces and no wake rows are refused with their own errors.
#[test]
fn no_panels_no_surfaces_no_wake_rows() {
    let (mut a, f) = base();
    a.surfaces[0].chordwise_panels = 0;
    assert!(matches!(Uvlm::new(&a, &f), Err(AeroError::NoPanels { .. })));
    let (mut a, f) = base();
    a.surfaces.clear();
    assert!(matches!(Uvlm::new(&a, &f), Err(AeroError::NoSurfaces)));
    let (mut a, f) = base();
    a.wake_rows = 0;
    assert!(matches!(Uvlm::new(&a, &f), Err(AeroError::ZeroWakeRows)));
}

/// Negative or non-finite core radii (and cut-off) are refused, by the config validation with
/// the key's path and by the lattice itself.
#[test]
fn bad_core_radius_is_an_error() {
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        let (mut a, f) = base();
        a.wake_core_radius_m = bad;
        assert!(
            matches!(Uvlm::new(&a, &f), Err(AeroError::BadLength { .. })),
            "{bad}"
        );
        let (mut a, f) = base();
        a.surface_core_radius_m = bad;
        a.core_model = CoreModel::Vatistas;
        assert!(
            matches!(Uvlm::new(&a, &f), Err(AeroError::BadLength { .. })),
            "{bad}"
        );
    }
    let text = rect_wing_toml(
        6.0,
        2,
        3,
        "uniform",
        "wake_core_radius_m = -1.0\nsurface_core_radius_m = -2.0",
    );
    let err = aeroplant::config::from_str(&text, "t")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("aero.wake_core_radius_m") && err.contains("aero.surface_core_radius_m"),
        "{err}"
    );
}

/// Degenerate geometry putting a collocation point on a bound segment: a second surface whose
/// quarter-chord line passes through the first surface's three-quarter-chord collocation
/// points.
#[test]
fn collocation_on_bound_segment_is_an_error() {
    let text = r#"
[flight]
airspeed_m_s = 10.0
air_density_kg_m3 = 1.0
alpha_deg = 2.0
sideslip_deg = 0.0
gravity_m_s2 = 0.0
[aero]
[[aero.surfaces]]
name = "front"
stations = [{ leading_edge_m = [0.0, 0.0, 0.0], chord_m = 1.0, twist_deg = 0.0 },
            { leading_edge_m = [0.0, 1.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }]
chordwise_panels = 1
spanwise_panels = 1
[[aero.surfaces]]
name = "overlap"
stations = [{ leading_edge_m = [0.5, 0.0, 0.0], chord_m = 1.0, twist_deg = 0.0 },
            { leading_edge_m = [0.5, 1.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }]
chordwise_panels = 1
spanwise_panels = 1
"#;
    let cfg = config(text);
    match Uvlm::new(cfg.aero.as_ref().unwrap(), cfg.flight.as_ref().unwrap()) {
        Err(AeroError::CollocationOnSegment { surface, panel }) => {
            assert_eq!((surface.as_str(), panel), ("front", 0));
        }
        other => panic!("expected CollocationOnSegment, got {other:?}"),
    }
}

/// NaN in a grid handed over by the structure, or in the flow, is caught at the stage
/// boundary with a small Copy error; the model is left usable.
#[test]
fn nan_inputs_are_caught_at_the_boundary() {
    let (a, f) = base();
    let mut u = Uvlm::new(&a, &f).unwrap();
    let mut grid = u.reference_grid_a(0).to_vec();
    let vel = vec![Vector3::zeros(); grid.len()];
    grid[3].z = f64::NAN;
    assert!(matches!(
        u.set_grid(0, &grid, &vel),
        Err(AeroStepError::NonFinite { .. })
    ));
    assert!(matches!(
        u.set_grid(0, &grid[1..], &vel),
        Err(AeroStepError::GridShape { .. })
    ));
    let mut flow = FlowState::steady(&f);
    flow.freestream_a.x = f64::NAN;
    assert!(matches!(
        u.step(&flow, 0.01, Par::seq()),
        Err(AeroStepError::NonFinite { .. })
    ));
    assert!(matches!(
        u.step(&FlowState::steady(&f), 0.0, Par::seq()),
        Err(AeroStepError::BadTimeStep { .. })
    ));
    u.step(&FlowState::steady(&f), 0.01, Par::seq()).unwrap();
    assert!(u.surface_loads(0).cl.is_finite());
}

/// The paper's wake–tail crossing: a tail in the plane of the wing's wake at α = 0 with a
/// pitch-down body motion sweeping the wake through it. Not an error: every step succeeds and
/// the loads stay finite, with the wake core (free wake) and without one (frozen wake).
#[test]
fn wake_crossing_a_surface_is_not_an_error() {
    for extra in [
        "wake_convection = \"free\"\nwake_core_radius_m = 0.05",
        "wake_convection = \"frozen\"",
    ] {
        let text = format!(
            r#"
[flight]
airspeed_m_s = 10.0
air_density_kg_m3 = 1.0
alpha_deg = 3.0
sideslip_deg = 0.0
gravity_m_s2 = 0.0
[aero]
wake_rows = 60
{extra}
[[aero.surfaces]]
name = "wing"
stations = [{{ leading_edge_m = [0.0, 0.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }},
            {{ leading_edge_m = [0.0, 3.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }}]
chordwise_panels = 3
spanwise_panels = 4
mirror = true
[[aero.surfaces]]
name = "tail"
stations = [{{ leading_edge_m = [3.0, 0.0, 0.05], chord_m = 0.5, twist_deg = 0.0 }},
            {{ leading_edge_m = [3.0, 1.0, 0.05], chord_m = 0.5, twist_deg = 0.0 }}]
chordwise_panels = 2
spanwise_panels = 3
mirror = true
"#
        );
        let cfg = config(&text);
        let f = cfg.flight.unwrap();
        let mut u = uvlm(&cfg);
        for n in 0..60 {
            let mut flow = FlowState::steady(&f);
            flow.body_rate_a = Vector3::new(0.0, -0.5 * (n as f64 * 0.3).sin(), 0.0);
            flow.body_velocity_a = Vector3::new(0.0, 0.0, 0.6 * (n as f64 * 0.3).cos());
            u.step(&flow, 0.03, Par::seq()).unwrap();
            for s in 0..2 {
                assert!(u.surface_loads(s).cl.is_finite());
            }
        }
    }
}

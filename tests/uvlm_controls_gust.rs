//! Control surfaces and gusts drive the lattice the way their definitions say.

mod common_uvlm;
use aeroplant::aero::FlowState;
use aeroplant::parallel::Par;
use aeroplant::plant_io::{GustCommand, GustKind};
use common_uvlm::*;

fn wing_with_controls(alpha_deg: f64) -> String {
    format!(
        r#"
[flight]
airspeed_m_s = 20.0
air_density_kg_m3 = 1.2
alpha_deg = {alpha_deg}
sideslip_deg = 0.0
gravity_m_s2 = 0.0
[aero]
wake_rows = 1
wake_horseshoe = true
[[aero.surfaces]]
name = "wing"
stations = [{{ leading_edge_m = [0.0, 0.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }},
            {{ leading_edge_m = [0.0, 4.0, 0.0], chord_m = 1.0, twist_deg = 0.0 }}]
chordwise_panels = 8
spanwise_panels = 8
mirror = true
[[aero.surfaces.controls]]
name = "flap"
hinge_chord_fraction = 0.75
span_fraction = [0.0, 0.5]
[[aero.surfaces.controls]]
name = "aileron"
hinge_chord_fraction = 0.75
span_fraction = [0.5, 1.0]
antisymmetric = true
"#
    )
}

/// Thin-airfoil theory (Glauert; Abbott & von Doenhoff, *Theory of Wing Sections*, §4.3): a
/// plain flap of chord fraction E hinged at `x_h = c (1 − E)`, `cos θ_h = 2E − 1`, has the
/// effectiveness `τ = dα_0/dδ = 1 − (θ_h − sin θ_h)/π` = 0.609 for E = 0.25. On a full-span
/// flap of a finite wing the ratio CL(δ)/CL(α = δ) is the same to first order (camber and
/// incidence see the same induced downwash). Checked within 10 % (the lattice resolves the
/// flap with 2 of 8 chordwise panels and the rotated panels keep their chord).
/// The influence matrix is re-factorised only when a deflection changes.
#[test]
fn flap_effectiveness_and_refactor_on_change() {
    let text = wing_with_controls(0.0).replace("span_fraction = [0.0, 0.5]", "span_fraction = [0.0, 1.0]").replace(
        "[[aero.surfaces.controls]]\nname = \"aileron\"\nhinge_chord_fraction = 0.75\nspan_fraction = [0.5, 1.0]\nantisymmetric = true\n",
        "",
    );
    let cfg = config(&text);
    let flight = cfg.flight.unwrap();
    let delta = 2f64.to_radians();
    let mut u = uvlm(&cfg);
    assert_eq!(u.control_names().collect::<Vec<_>>(), ["flap"]);
    u.set_control_deflections(&[delta]);
    u.solve_steady(&FlowState::at_alpha(&flight, 0.0), 0.00625)
        .unwrap();
    let cl_flap = u.surface_loads(0).cl;
    let mut v = uvlm(&cfg);
    v.solve_steady(&FlowState::at_alpha(&flight, delta), 0.00625)
        .unwrap();
    let cl_alpha = v.surface_loads(0).cl;
    let theta_h = (2.0f64 * 0.25 - 1.0).acos();
    let tau = 1.0 - (theta_h - theta_h.sin()) / std::f64::consts::PI;
    let ratio = cl_flap / cl_alpha;
    println!("flap effectiveness {ratio:.4} (thin-airfoil {tau:.4})");
    assert!((ratio / tau - 1.0).abs() < 0.10, "{ratio} vs {tau}");
    // Re-factorisation only on geometry change.
    let flow = FlowState::at_alpha(&flight, 0.0);
    assert!(!u.step(&flow, 0.00625, Par::seq()).unwrap().refactored);
    u.set_control_deflections(&[delta]);
    assert!(!u.step(&flow, 0.00625, Par::seq()).unwrap().refactored);
    u.set_control_deflections(&[-delta]);
    assert!(u.step(&flow, 0.00625, Par::seq()).unwrap().refactored);
}

/// An antisymmetric aileron, trailing edge down on the starboard side: the starboard half lifts
/// more, so the moment about +x of a (x aft, z up), Σ y F_z, is positive (the starboard wing
/// rises), and at zero incidence the two halves cancel in lift to round-off (mirror symmetry).
#[test]
fn aileron_rolls_and_is_antisymmetric() {
    let cfg = config(&wing_with_controls(0.0));
    let flight = cfg.flight.unwrap();
    let mut u = uvlm(&cfg);
    u.set_control_deflections(&[0.0, 3f64.to_radians()]);
    u.solve_steady(&FlowState::steady(&flight), 0.00625)
        .unwrap();
    let l = u.surface_loads(0);
    println!(
        "aileron: CL {:.3e}, roll moment {:.4} N m",
        l.cl, l.moment_a.x
    );
    assert!(l.moment_a.x > 0.0);
    assert!(l.lift_n.abs() < 1e-9 * l.moment_a.x.abs());
}

/// A constant vertical gust w is, to the lattice, the free stream V (1, 0, w/V): the same as
/// flying at α = atan(w/V) with speed V/cos α (identical air velocity vector). The bound
/// circulation must agree to the difference of the steady wake direction (frozen wake: along
/// the free stream without the gust; 1 row and horseshoe), here below 0.3 %.
#[test]
fn constant_gust_equals_incidence() {
    let cfg = config(&wing_with_controls(0.0));
    let flight = cfg.flight.unwrap();
    let w = 0.5;
    let mut a = uvlm(&cfg);
    let mut flow = FlowState::steady(&flight);
    flow.gust = GustCommand {
        kind: GustKind::Constant,
        amplitude_m_s: w,
        length_m: 0.0,
        front_x_m: 0.0,
    };
    a.solve_steady(&flow, 0.00625).unwrap();
    let mut b = uvlm(&cfg);
    let mut f2 = flight;
    let alpha = (w / flight.airspeed_m_s).atan();
    f2.airspeed_m_s = flight.airspeed_m_s / alpha.cos();
    b.solve_steady(&FlowState::at_alpha(&f2, alpha), 0.00625)
        .unwrap();
    let (ga, gb) = (a.circulation(0), b.circulation(0));
    let scale = gb.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let worst = ga
        .iter()
        .zip(gb)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    println!(
        "constant gust vs incidence: worst circulation difference {:.3e} of {:.3e}",
        worst, scale
    );
    assert!(worst < 3e-3 * scale);
}

/// A 1 − cos gust (amplitude 1 m/s, length 10 chords) passing a wing at α = 2°, 20 m/s: the
/// lift peak lies below the quasi-steady bound `L0 (1 + atan(w/V)/α)` (the Küssner function of
/// a gust entry is below 1, Bisplinghoff, Ashley & Halfman §5-7) and well above the steady
/// lift, and the lift returns to the steady value once the gust is gone (it is zero outside
/// 0 ≤ ξ ≤ L).
#[test]
fn one_minus_cosine_gust_passes() {
    let cfg = config(&wing_with_controls(2.0).replace("wake_rows = 1", "wake_rows = 200"));
    let flight = cfg.flight.unwrap();
    let mut u = uvlm(&cfg);
    let dt = 0.00625;
    let base = FlowState::steady(&flight);
    u.solve_steady(&base, dt).unwrap();
    let l0 = u.surface_loads(0).lift_n;
    let mut peak = l0;
    let mut last = l0;
    for n in 1..=300 {
        let mut flow = base;
        flow.time_s = n as f64 * dt;
        flow.gust = GustCommand {
            kind: GustKind::OneMinusCosine,
            amplitude_m_s: 1.0,
            length_m: 10.0,
            front_x_m: -1.0,
        };
        u.step(&flow, dt, Par::seq()).unwrap();
        last = u.surface_loads(0).lift_n;
        peak = peak.max(last);
    }
    println!("1-cos gust: steady {l0:.2} N, peak {peak:.2} N, after {last:.2} N");
    let quasi_steady = l0 * (1.0 + (1.0f64 / 20.0).atan() / 2f64.to_radians());
    assert!(
        peak > 1.5 * l0 && peak < quasi_steady,
        "{peak} vs {quasi_steady}"
    );
    assert!((last / l0 - 1.0).abs() < 0.1);
}

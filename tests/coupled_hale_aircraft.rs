//! The stiffened HALE aircraft of the paper's Section VI.C (`config/hale-aircraft.toml`):
//! trim, the tail's lift-curve slope in the "full aircraft" approximation (Table 5), and the
//! wake–tail encounters under the plunge of Eq. (22) (Figures 9–12). Reference values from
//! `docs/verification.md`, "Stiffened HALE aircraft" and "Prescribed motions" (the paper's
//! Tables 4 and 5 and Section VI.C.1).

use aeroplant::config::{self, Config};
use aeroplant::coupling::analysis;
use aeroplant::coupling::plant::CoupledPlant;
use aeroplant::plant_io::{Plant, PlantInputs, PlantOutputs, StepContext};
use std::path::Path;

fn hale(overrides: &[String]) -> Config {
    config::load_with_overrides(Path::new("config/hale-aircraft.toml"), overrides)
        .expect("config/hale-aircraft.toml is valid")
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// The paper's trim (Table 4): 2.5 deg with a 1.73 m tip deflection at 40 m/s, 7.2 deg with
/// 1.65 m at 25 m/s; the issue asks for 15%.
///
/// What differs: with the wing's own weight (0.75 kg/m) acting on the beam, as the model does by
/// default, the tip rises 1.15 m (40 m/s) and 1.06 m (25 m/s), a third less than the paper. With
/// the wing's weight counted in the balance but not applied along the span (a point mass at the
/// root instead), the tips come to 1.75 m and 1.65 m: the paper's figures, which indicates that its
/// trim did not load the beam with its own weight. The angles hardly depend on it (2.57 / 2.62 deg
/// and 7.28 / 7.38 deg). Both are asserted: the angles in both settings, the deflections in the
/// paper's setting, and ours against linear beam theory (q L^4 / 8 EI = 1.18 m for the net
/// running load at 40 m/s) within 15%.
#[test]
fn trim_matches_the_papers_angles_and_deflections() {
    for (speed, alpha_ref, tip_ref) in [(40.0, 2.5, 1.73), (25.0, 7.2, 1.65)] {
        // Paper's setting: the wing's 24 kg as a point mass at the root.
        let cfg = hale(&[
            format!("flight.airspeed_m_s={speed}"),
            format!("flight.alpha_deg={alpha_ref}"),
            "structure.sections.0.mass_per_length_kg_m=1e-6".into(),
            "coupling.trim.extra_mass_kg=24.4".into(),
        ]);
        let mut plant = CoupledPlant::new(&cfg).unwrap();
        let r = analysis::trim(&mut plant).unwrap();
        let tip = plant
            .beam()
            .unwrap()
            .1
            .displacement_a(plant.tip_node(0).unwrap())
            .z;
        eprintln!(
            "{speed} m/s (weight at root): alpha {:.3} deg, tip {:.3} m",
            r.alpha_rad.to_degrees(),
            tip
        );
        assert!(rel(r.alpha_rad.to_degrees(), alpha_ref) < 0.15);
        assert!(rel(tip, tip_ref) < 0.15);
        assert!(r.lift_residual_n.abs() < 1e-3 * r.weight_n);

        // The full model: the wing's weight along the span.
        let cfg = hale(&[
            format!("flight.airspeed_m_s={speed}"),
            format!("flight.alpha_deg={alpha_ref}"),
        ]);
        let mut plant = CoupledPlant::new(&cfg).unwrap();
        let r = analysis::trim(&mut plant).unwrap();
        let tip = plant
            .beam()
            .unwrap()
            .1
            .displacement_a(plant.tip_node(0).unwrap())
            .z;
        eprintln!(
            "{speed} m/s (distributed weight): alpha {:.3} deg, tip {:.3} m",
            r.alpha_rad.to_degrees(),
            tip
        );
        assert!(rel(r.alpha_rad.to_degrees(), alpha_ref) < 0.15);
        if speed == 40.0 {
            // Linear theory for the net running load (lift per span minus weight per span).
            let q = 695.0 / 32.0 - 0.75 * 9.81;
            let w_lin = q * 16f64.powi(4) / (8.0 * 1.0e5);
            assert!(rel(tip, w_lin) < 0.15, "tip {tip} vs linear {w_lin}");
        }
    }
}

/// Table 5, "full aircraft" approximation: the tail's lift-curve slope about trim, with the
/// deformed wing and its wake, is 4.58 /rad at 40 m/s and 4.43 /rad at 25 m/s (within 10% here;
/// the paper's own lattice and wake differ in detail).
#[test]
fn tail_lift_slope_in_the_full_aircraft_setting() {
    for (speed, alpha, slope_ref) in [(40.0f64, 2.57f64, 4.58f64), (25.0, 7.28, 4.43)] {
        let cfg = hale(&[
            format!("flight.airspeed_m_s={speed}"),
            format!("flight.alpha_deg={alpha}"),
        ]);
        let mut plant = CoupledPlant::new(&cfg).unwrap();
        plant.solve_static().unwrap();
        let da = 0.1f64.to_radians();
        let mut cl = [0.0; 2];
        for (k, sign) in [-1.0, 1.0].into_iter().enumerate() {
            plant.set_alpha0(alpha.to_radians() + sign * da);
            plant.solve_steady_aero().unwrap();
            cl[k] = plant.uvlm().surface_loads(1).cl;
        }
        let slope = (cl[1] - cl[0]) / (2.0 * da);
        eprintln!("{speed} m/s: tail CL_alpha {slope:.3} /rad (paper {slope_ref})");
        assert!(rel(slope, slope_ref) < 0.10, "{slope} vs {slope_ref}");
    }
}

/// Mean signed vertical distance of the wing's wake sheet from the tail plane (z = 2 m), at the
/// tail's mid-chord x = 10 m, over the wake points within the tail's span |y| ≤ 2.5 m; m,
/// positive when the wake is above the tail.
fn wake_tail_distance_m(plant: &CoupledPlant) -> f64 {
    let u = plant.uvlm();
    let (_, n) = u.grid_shape(0);
    let rows = u.wake_rows(0);
    let w = u.wake_grid_a(0);
    let (x_tail, z_tail) = (10.0, 2.0);
    let (mut sum, mut count) = (0.0, 0);
    for j in 0..=n {
        for r in 0..rows {
            let a = w[r * (n + 1) + j];
            let b = w[(r + 1) * (n + 1) + j];
            if a.y.abs() <= 2.5 && (a.x - x_tail) * (b.x - x_tail) <= 0.0 && b.x != a.x {
                let t = (x_tail - a.x) / (b.x - a.x);
                sum += a.z + t * (b.z - a.z) - z_tail;
                count += 1;
                break;
            }
        }
    }
    sum / count as f64
}

/// Two periods of the plunge; returns (time, tail CL, wake–tail distance) of the second period.
fn plunge_history(speed: f64, alpha_deg: f64, amplitude_m: f64) -> Vec<(f64, f64, f64)> {
    let cfg = hale(&[
        format!("flight.airspeed_m_s={speed}"),
        format!("flight.alpha_deg={alpha_deg}"),
        "coupling.motion.kind=plunge".into(),
        format!("coupling.motion.plunge_amplitude_m={amplitude_m}"),
    ]);
    let mut plant = CoupledPlant::new(&cfg).unwrap();
    plant.initialise().unwrap();
    let period = 2.0 * std::f64::consts::PI / 5.0;
    let steps = (2.0 * period / plant.dt_s()).round() as usize;
    let mut out = PlantOutputs::default();
    let mut h = Vec::with_capacity(steps);
    for _ in 0..steps {
        plant
            .step(&PlantInputs::default(), &mut out, StepContext::default())
            .unwrap();
        h.push((out.time_s, out.surfaces[1].cl, wake_tail_distance_m(&plant)));
    }
    h.split_off(steps / 2)
}

/// Largest |second difference| of the tail lift coefficient, its time, and the median.
fn lift_kinks(h: &[(f64, f64, f64)]) -> (f64, f64, f64) {
    let mut d2: Vec<(f64, f64)> = h
        .windows(3)
        .map(|w| (w[1].0, (w[2].1 - 2.0 * w[1].1 + w[0].1).abs()))
        .collect();
    let (t_max, max) = d2.iter().fold(
        (0.0, 0.0),
        |acc, &(t, v)| if v > acc.1 { (t, v) } else { acc },
    );
    d2.sort_by(|a, b| a.1.total_cmp(&b.1));
    (max, t_max, d2[d2.len() / 2].1)
}

/// Section VI.C.1 and Figures 9–12 of the paper: under the plunge at 25 m/s (alpha0 7.2 deg,
/// 0.7487 m, 5 rad/s) the tail crosses the wing's wake twice a cycle and its lift jumps there; at
/// 40 m/s (2.5 deg, 0.7894 m) the wake passes below the tail, 0.62 m at its closest, and the lift
/// is smooth. Asserted from the geometry (sign changes of the wake–tail distance) and from the
/// lift history (the sharpest kink of the tail's lift sits at a crossing).
#[test]
fn tail_crosses_the_wing_wake_at_25_m_s_and_not_at_40() {
    let slow = plunge_history(25.0, 7.28, 0.7487);
    let crossings: Vec<f64> = slow
        .windows(2)
        .filter(|w| w[0].2 * w[1].2 <= 0.0)
        .map(|w| w[1].0)
        .collect();
    let (kink, t_kink, median) = lift_kinks(&slow);
    eprintln!("25 m/s: crossings at {crossings:?}; sharpest lift kink {kink:.4} at {t_kink:.3} s (median {median:.5})");
    assert_eq!(crossings.len(), 2, "two crossings a cycle at 25 m/s");
    assert!(crossings.iter().any(|t| (t - t_kink).abs() < 0.05));
    assert!(kink > 5.0 * median);

    let fast = plunge_history(40.0, 2.57, 0.7894);
    let closest = fast.iter().map(|p| p.2.abs()).fold(f64::INFINITY, f64::min);
    let (kink40, _, median40) = lift_kinks(&fast);
    eprintln!("40 m/s: closest approach {closest:.3} m; sharpest lift kink {kink40:.5} (median {median40:.5})");
    assert!(
        fast.iter().all(|p| p.2 < 0.0),
        "the wake stays below the tail at 40 m/s"
    );
    assert!(
        (closest - 0.62).abs() < 0.2,
        "closest approach {closest} m vs the paper's 0.62 m"
    );
    assert!(kink40 < 3.0 * median40);
    assert!(kink40 < 0.2 * kink);
}

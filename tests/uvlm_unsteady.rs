//! Unsteady verification of the UVLM against classical 2-D theory and Kelvin's theorem.
//! Reference values: `docs/verification.md` ("Wagner's function", "Theodorsen's function").
//!
//! All cases use a flat rectangular wing of chord 1 m (semichord b = 0.5 m) and aspect ratio
//! 400, so that it is two-dimensional to within its own steady lift (the finite-span loss
//! 2/(AR + 2) = 0.5 %), normalised by its own steady lift as docs/verification.md ("Wagner's function") advises, a frozen
//! wake and dt = panel chord / speed.

mod common_uvlm;
use aeroplant::aero::FlowState;
use aeroplant::parallel::Par;
use common_uvlm::*;
use nalgebra::Vector3;
use std::f64::consts::PI;

const AR: f64 = 400.0;
const SPEED_M_S: f64 = 10.0;
const SEMICHORD_M: f64 = 0.5;

/// Sudden start at α = 1° (Wagner's function φ(s), s = U t / b: 0.758 at s = 4, 0.875 at 10,
/// 0.937 at 20). The lift at step n (t = (n − 1) dt, the first step being the impulsive
/// start) over the steady lift of the same lattice with a horseshoe-ended wake. 16 chordwise
/// panels; tolerance 3 % (the issue's); the lattice is within 1.5 % at s = 4 and 0.8 % after.
#[test]
fn sudden_start_follows_wagner() {
    let m = 16;
    let cfg = config(&rect_wing_toml(AR, m, 4, "uniform", "wake_rows = 200"));
    let steady_cfg = config(&rect_wing_toml(
        AR,
        m,
        4,
        "uniform",
        "wake_rows = 1\nwake_horseshoe = true",
    ));
    let flight = cfg.flight.unwrap();
    let flow = FlowState::steady(&flight);
    let dt = 1.0 / m as f64 / SPEED_M_S;
    let mut steady = uvlm(&steady_cfg);
    steady.solve_steady(&flow, dt).unwrap();
    let lift_steady = steady.surface_loads(0).lift_n;
    let mut u = uvlm(&cfg);
    let step_at = |s: f64| (s * SEMICHORD_M / SPEED_M_S / dt).round() as usize + 1;
    let checks = [(4.0, 0.758), (10.0, 0.875), (20.0, 0.937)];
    let last = step_at(20.0);
    let mut lift = vec![0.0; last + 1];
    #[allow(clippy::needless_range_loop)]
    for n in 1..=last {
        u.step(&flow, dt, Par::seq()).unwrap();
        lift[n] = u.surface_loads(0).lift_n / lift_steady;
    }
    for (s, phi) in checks {
        let l = lift[step_at(s)];
        println!(
            "s = {s}: L/L_steady = {l:.4}, Wagner {phi}, error {:.2} %",
            (l / phi - 1.0) * 100.0
        );
        assert!((l / phi - 1.0).abs() < 0.03, "s = {s}: {l} vs {phi}");
    }
}

#[derive(Clone, Copy)]
struct Complex(f64, f64);
impl Complex {
    fn mul(self, o: Complex) -> Complex {
        Complex(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn abs(self) -> f64 {
        self.0.hypot(self.1)
    }
    fn arg(self) -> f64 {
        self.1.atan2(self.0)
    }
}

/// Harmonic plunge `h = h0 sin ωt` (z up, ḣ0/U = 0.01) at reduced frequency k = ωb/U:
/// Theodorsen's lift per unit span, with h up positive,
/// `L = −π ρ b² ḧ − 2π ρ U b C(k) ḣ` (apparent mass and circulatory parts; Theodorsen 1935,
/// Bisplinghoff, Ashley & Halfman Eq. 5-311 with h down positive), the circulatory part scaled
/// by the lattice's own steady lift slope over 2π. The UVLM lift over the last of four cycles is
/// fitted with `A sin ωt + B cos ωt + C` and compared in amplitude and phase.
/// C(0.1) = 0.8319 − 0.1723 i, C(0.5) = 0.5979 − 0.1507 i (docs/verification.md, "Theodorsen's function").
/// Tolerances 5 % and 3° (the issue's). Measured: k = 0.1 with 8 chordwise panels and a
/// 25-chord wake, +1.3 % / +1.0°; k = 0.5 with 16 chordwise panels and a 25-chord wake,
/// +3.3 % / −0.3°. The amplitude error at k = 0.5 is first order in the panel chord (about +11 %
/// at 4 panels, +6 % at 8) and grows when the wake is cut shorter (+5 % with 12.5 chords).
fn plunge_vs_theodorsen(k: f64, c_k: Complex, m: usize, rows: usize) -> (f64, f64) {
    let cfg = config(&rect_wing_toml(
        AR,
        m,
        4,
        "uniform",
        &format!("wake_rows = {rows}\nwake_horseshoe = true"),
    ));
    let steady_cfg = config(&rect_wing_toml(
        AR,
        m,
        4,
        "uniform",
        "wake_rows = 1\nwake_horseshoe = true",
    ));
    let flight = cfg.flight.unwrap();
    let cla = steady_cl_alpha(&steady_cfg, 0.5);
    let omega = k * SPEED_M_S / SEMICHORD_M;
    let h0 = 0.01 * SPEED_M_S / omega;
    let dt = 1.0 / m as f64 / SPEED_M_S;
    let mut u = uvlm(&cfg);
    let rho = flight.air_density_kg_m3;
    let area = u.reference_area_m2(0);
    let period_steps = (2.0 * PI / omega / dt).round() as usize;
    let total = 4 * period_steps;
    let (mut ss, mut sc, mut cc, mut s1, mut c1, mut n1) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut ls, mut lc, mut l1) = (0.0, 0.0, 0.0);
    for n in 0..total {
        let t = n as f64 * dt;
        let mut flow = FlowState::at_alpha(&flight, 0.0);
        flow.body_velocity_a = Vector3::new(0.0, 0.0, h0 * omega * (omega * t).cos());
        flow.time_s = t;
        u.step(&flow, dt, Par::seq()).unwrap();
        if n >= total - period_steps {
            let l = u.surface_loads(0).lift_n;
            let (s, c) = (omega * t).sin_cos();
            ss += s * s;
            sc += s * c;
            cc += c * c;
            s1 += s;
            c1 += c;
            n1 += 1.0;
            ls += l * s;
            lc += l * c;
            l1 += l;
        }
    }
    // Least squares for (A, B, C): normal equations, 3 x 3.
    let a = nalgebra::Matrix3::new(ss, sc, s1, sc, cc, c1, s1, c1, n1);
    let x = a.lu().solve(&nalgebra::Vector3::new(ls, lc, l1)).unwrap();
    // L = A sin + B cos = Im((A + iB) e^{iωt}); h = Im(h0 e^{iωt}).
    let uvlm_lift = Complex(x[0], x[1]);
    let f = cla / (2.0 * PI);
    let apparent = Complex(PI * SEMICHORD_M / 2.0 * omega * omega, 0.0);
    let circulatory = c_k.mul(Complex(0.0, -PI * SPEED_M_S * f * omega));
    let theory = Complex(
        rho * area * h0 * (apparent.0 + circulatory.0),
        rho * area * h0 * (apparent.1 + circulatory.1),
    );
    let ratio = uvlm_lift.abs() / theory.abs();
    let dphase = (uvlm_lift.arg() - theory.arg()).to_degrees();
    println!("k = {k}: amplitude ratio {ratio:.4}, phase difference {dphase:.2} deg");
    (ratio, dphase)
}

/// See [`plunge_vs_theodorsen`]: k = 0.5 (400 rows of 1/16 chord and the horseshoe ending).
#[test]
fn harmonic_plunge_k05_matches_theodorsen() {
    let (ratio, dphase) = plunge_vs_theodorsen(0.5, Complex(0.5979, -0.1507), 16, 400);
    assert!((ratio - 1.0).abs() < 0.05, "amplitude ratio {ratio}");
    assert!(dphase.abs() < 3.0, "phase {dphase} deg");
}

/// See [`plunge_vs_theodorsen`]: k = 0.1 (the wake wavelength is 31 chords; 200 rows of 1/8
/// chord and the horseshoe ending).
#[test]
fn harmonic_plunge_k01_matches_theodorsen() {
    let (ratio, dphase) = plunge_vs_theodorsen(0.1, Complex(0.8319, -0.1723), 8, 200);
    assert!((ratio - 1.0).abs() < 0.05, "amplitude ratio {ratio}");
    assert!(dphase.abs() < 3.0, "phase {dphase} deg");
}

/// Kelvin's theorem after an impulsive start: with the starting vortex kept (more wake rows
/// than steps) the bound circulation plus that of every wake vortex sums to zero, and the
/// oldest (starting) vortex still carries minus the trailing-edge circulation of the first
/// step — the shedding carried it, unchanged, through every shift. Also after the oldest rows
/// are dropped, what is kept still sums to zero (every ring stays closed). Round-off tolerance.
#[test]
fn kelvin_total_circulation_stays_zero() {
    for (rows, steps) in [(50usize, 30usize), (10, 30)] {
        let cfg = config(&rect_wing_toml(
            8.0,
            4,
            8,
            "uniform",
            &format!("wake_rows = {rows}\nwake_convection = \"free\"\nwake_core_radius_m = 0.02"),
        ));
        let flight = cfg.flight.unwrap();
        let mut u = uvlm(&cfg);
        let flow = FlowState::steady(&flight);
        u.step(&flow, 0.025, Par::seq()).unwrap();
        let first = u.circulation_totals(0);
        for _ in 1..steps {
            u.step(&flow, 0.025, Par::seq()).unwrap();
        }
        let t = u.circulation_totals(0);
        let scale = t.bound_m2_s.abs();
        println!(
            "rows {rows}: bound {:.6e}, wake {:.6e}, starting vortex {:.6e} (first bound {:.6e})",
            t.bound_m2_s, t.wake_m2_s, t.starting_vortex_m2_s, first.bound_m2_s
        );
        assert!((t.bound_m2_s + t.wake_m2_s).abs() < 1e-12 * scale);
        assert_eq!(u.wake_rows(0), (steps - 1).min(rows));
        if rows > steps {
            assert!((t.starting_vortex_m2_s + first.bound_m2_s).abs() < 1e-12 * scale);
        }
    }
}

/// Trim-then-simulate: stepping on from the steady solution at the same condition changes
/// neither the lift nor the circulation (no starting-vortex transient), frozen wake. The
/// reference is the steady solution itself; tolerance 1e-9 relative (round-off of the two
/// factorisations).
#[test]
fn stepping_from_steady_state_has_no_transient() {
    let cfg = config(&rect_wing_toml(
        8.0,
        4,
        8,
        "uniform",
        "wake_rows = 40\nwake_horseshoe = true",
    ));
    let flight = cfg.flight.unwrap();
    let mut u = uvlm(&cfg);
    let flow = FlowState::steady(&flight);
    let dt = 0.025;
    u.solve_steady(&flow, dt).unwrap();
    let l0 = u.surface_loads(0).lift_n;
    for _ in 0..10 {
        u.step(&flow, dt, Par::seq()).unwrap();
        let l = u.surface_loads(0).lift_n;
        assert!((l / l0 - 1.0).abs() < 1e-9, "{l} vs {l0}");
    }
}

/// Slow: the amplitude error at k = 0.5 falls with chordwise refinement (first order in the
/// panel chord, see [`plunge_vs_theodorsen`]): 32 chordwise panels halve the 16-panel error
/// within a factor 1.5 and stay within 2.5 % / 1° of Theodorsen.
/// Run: `cargo test --release --test uvlm_unsteady -- --ignored`.
#[test]
#[ignore]
fn harmonic_plunge_k05_converges_with_chordwise_panels() {
    let (r16, _) = plunge_vs_theodorsen(0.5, Complex(0.5979, -0.1507), 16, 400);
    let (r32, p32) = plunge_vs_theodorsen(0.5, Complex(0.5979, -0.1507), 32, 800);
    let (e16, e32) = (r16 - 1.0, r32 - 1.0);
    println!("k = 0.5 amplitude error: 16 panels {e16:.4}, 32 panels {e32:.4}");
    assert!(e32.abs() < e16.abs() / 1.5 && e32.abs() < 0.025 && p32.abs() < 1.0);
}

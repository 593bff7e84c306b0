//! The coarse far wake (issue 6: "the far wake coarsened (rows merged with area-weighted
//! circulation, which keeps the dipole moment) and ended in a horseshoe, behind a free near
//! wake"): `[aero] far_wake_rows` coarse rows of `far_wake_merge` near-wake rows each behind
//! `wake_rows` full-resolution rows (`src/aero/wake.rs`, "Coarse far wake").
//!
//! References: `docs/verification.md` ("Wake truncation", "Wagner's function", "Theodorsen's
//! function"), the full-resolution wake of the same length (what the coarse
//! wake approximates), the dipole moment `Σ Γ A` of a strip of vortex rings (Katz & Plotkin,
//! *Low-Speed Aerodynamics*, 2nd ed., §10.4: a vortex ring is a doublet panel of strength Γ,
//! whose far field is a point doublet of moment Γ·A) and Kelvin's theorem.

mod common_uvlm;
use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::config::Config;
use aeroplant::parallel::Par;
use common_uvlm::*;
use nalgebra::Vector3;
use std::f64::consts::PI;

/// Steady lift of a rectangular wing of aspect ratio `ar`, `m` chordwise panels and 16 per
/// half-span, dt = panel chord / speed, with the given `[aero]` lines.
fn steady_lift(ar: f64, m: usize, extra: &str) -> f64 {
    let cfg = config(&rect_wing_toml(ar, m, 16, "uniform", extra));
    let flight = cfg.flight.unwrap();
    let mut u = uvlm(&cfg);
    let dt = 1.0 / m as f64 / flight.airspeed_m_s;
    u.solve_steady(&FlowState::steady(&flight), dt).unwrap();
    u.surface_loads(0).lift_n
}

/// Steady wake of 20 chords behind the AR 8 wing (4 chordwise panels, 80 rows of a quarter
/// chord at full resolution). docs/verification.md ("Wake truncation"): cutting the wake at 20 chords
/// leaves a lift error of −0.18 % against the horseshoe-ended wake. The same 20 chords as
/// 5 chords of full rows plus 20 coarse rows of 3 give the same lift as the full-resolution
/// wake to 1e-9 relative — in a steady planar wake every row carries the trailing-edge
/// circulation and the coarse rings' sides are the full rings' sides end to end, so only
/// round-off differs — and therefore the same −0.18 % (±0.1 percentage point, the tolerance of
/// `tests/uvlm_steady.rs` for this lattice). With the horseshoe ending both agree with the
/// 1-row horseshoe wake to 0.02 % (as in `tests/uvlm_steady.rs`).
#[test]
fn steady_coarse_far_wake_gives_the_full_wake_lift() {
    let m = 4;
    let reference = steady_lift(8.0, m, "wake_rows = 1\nwake_horseshoe = true");
    let full = steady_lift(8.0, m, "wake_rows = 80");
    let coarse = steady_lift(
        8.0,
        m,
        "wake_rows = 20\nfar_wake_rows = 20\nfar_wake_merge = 3",
    );
    let e_full = (full / reference - 1.0) * 100.0;
    let e_coarse = (coarse / reference - 1.0) * 100.0;
    println!(
        "20-chord wake: full {e_full:.4} %, coarse {e_coarse:.4} % (docs/verification.md −0.18 %); coarse/full − 1 = {:.2e}",
        coarse / full - 1.0
    );
    assert!((coarse / full - 1.0).abs() < 1e-9, "{coarse} vs {full}");
    assert!((e_coarse + 0.18).abs() < 0.1, "{e_coarse} %");
    let hs = steady_lift(
        8.0,
        m,
        "wake_rows = 8\nfar_wake_rows = 8\nfar_wake_merge = 4\nwake_horseshoe = true",
    );
    let e_hs = (hs / reference - 1.0) * 100.0;
    println!("10-chord coarse wake + horseshoe: {e_hs:.5} %");
    assert!(e_hs.abs() < 0.02, "{e_hs} %");
}

/// Impulsive start of the AR 8 wing (4 x 16 panels per half-span, frozen wake, horseshoe
/// ending) stepped for 60 chords of travel with 2 chords of full rows and 8 coarse rows of 4
/// behind them (10 chords): the rows merge, the starting vortex is dropped into the horseshoe,
/// and the lift settles on the steady lift of the horseshoe-ended wake (docs/verification.md,
/// "Wake truncation": the horseshoe removes the truncation error) to 0.02 %, as the full-resolution wake of the same
/// length does. Reference: the steady solution with a 1-row horseshoe wake.
#[test]
fn impulsive_start_settles_on_the_steady_lift() {
    let m = 4;
    let reference = steady_lift(8.0, m, "wake_rows = 1\nwake_horseshoe = true");
    let mut lifts = Vec::new();
    for extra in [
        "wake_rows = 40\nwake_horseshoe = true",
        "wake_rows = 8\nfar_wake_rows = 8\nfar_wake_merge = 4\nwake_horseshoe = true",
    ] {
        let cfg = config(&rect_wing_toml(8.0, m, 16, "uniform", extra));
        let flight = cfg.flight.unwrap();
        let flow = FlowState::steady(&flight);
        let dt = 1.0 / m as f64 / flight.airspeed_m_s;
        let mut u = uvlm(&cfg);
        for _ in 0..60 * m {
            u.step(&flow, dt, Par::seq()).unwrap();
        }
        lifts.push(u.surface_loads(0).lift_n);
    }
    let (e_full, e_coarse) = (
        (lifts[0] / reference - 1.0) * 100.0,
        (lifts[1] / reference - 1.0) * 100.0,
    );
    println!("after 60 chords: full {e_full:.2e} %, coarse {e_coarse:.2e} % from steady");
    assert!(e_full.abs() < 0.02 && e_coarse.abs() < 0.02);
}

/// Trim-then-simulate with a coarse far wake: the steady layout leaves every coarse row closed,
/// so the first step opens a new coarse row and drops the oldest — with the horseshoe ending
/// that changes nothing (the legs continue the planar wake along the free stream), and stepping
/// on from the steady solution keeps its lift to 1e-9 relative, as `tests/uvlm_unsteady.rs`
/// checks for the full-resolution wake. Reference: the steady solution itself. Without the
/// horseshoe the cut end moves by up to `far_wake_merge − 1` rows and the lift ripples by the
/// change of the truncation error (docs/verification.md, "Wake truncation": −0.18 % at 20 chords, falling like
/// (span / length)²; unsteadily the dropped row also acts like a shed vortex): measured
/// 0.017 %, asserted under 0.03 %.
#[test]
fn stepping_from_the_steady_state_has_no_transient() {
    for (horseshoe, tol) in [(true, 1e-9), (false, 3e-4)] {
        let (cfg, mut u) = ar8(&format!(
            "wake_rows = 20\nfar_wake_rows = 20\nfar_wake_merge = 3\nwake_horseshoe = {horseshoe}"
        ));
        let flow = FlowState::steady(&cfg.flight.unwrap());
        let dt = 0.025;
        u.solve_steady(&flow, dt).unwrap();
        let l0 = u.surface_loads(0).lift_n;
        let mut worst = 0.0f64;
        for _ in 0..10 {
            u.step(&flow, dt, Par::seq()).unwrap();
            worst = worst.max((u.surface_loads(0).lift_n / l0 - 1.0).abs());
        }
        println!("horseshoe {horseshoe}: largest lift change over 10 steps {worst:.2e}");
        assert!(worst < tol, "horseshoe {horseshoe}: {worst}");
    }
}

/// Lift history of the AR 400 wing of `tests/uvlm_unsteady.rs` (chord 1 m, `m` chordwise
/// panels, frozen wake, dt = panel chord / speed) under `h = h0 sin ωt` with ḣ0/U = 0.01 at
/// reduced frequency `k` (or, with `k = None`, a sudden start at α = 1°), over `steps` steps.
fn lift_history(m: usize, extra: &str, k: Option<f64>, steps: usize) -> Vec<f64> {
    let cfg = config(&rect_wing_toml(400.0, m, 4, "uniform", extra));
    let flight = cfg.flight.unwrap();
    let speed = flight.airspeed_m_s;
    let dt = 1.0 / m as f64 / speed;
    let mut u = uvlm(&cfg);
    let mut out = Vec::with_capacity(steps);
    for n in 0..steps {
        let t = n as f64 * dt;
        let flow = match k {
            Some(k) => {
                let omega = k * speed / 0.5;
                let h0 = 0.01 * speed / omega;
                let mut f = FlowState::at_alpha(&flight, 0.0);
                f.body_velocity_a = Vector3::new(0.0, 0.0, h0 * omega * (omega * t).cos());
                f.time_s = t;
                f
            }
            None => FlowState::steady(&flight),
        };
        u.step(&flow, dt, Par::seq()).unwrap();
        out.push(u.surface_loads(0).lift_n);
    }
    out
}

/// Amplitude and phase (rad) of the first harmonic of `l` at `omega_dt` per step, least squares
/// with a constant over the samples `first..` (sample n at t = n dt).
fn harmonic(l: &[f64], first: usize, omega_dt: f64) -> (f64, f64) {
    let mut a = nalgebra::Matrix3::zeros();
    let mut b = nalgebra::Vector3::zeros();
    for (n, &y) in l.iter().enumerate().skip(first) {
        let (s, c) = (omega_dt * n as f64).sin_cos();
        let row = nalgebra::Vector3::new(s, c, 1.0);
        a += row * row.transpose();
        b += row * y;
    }
    let x = a.lu().solve(&b).unwrap();
    (x[0].hypot(x[1]), x[1].atan2(x[0]))
}

/// Harmonic plunge at k = 0.1 (wake wavelength 31 chords), 8 chordwise panels, horseshoe
/// ending, the case of `tests/uvlm_unsteady.rs` (there: 25 chords of full rows, +1.3 % / +1.0°
/// against Theodorsen). Three wakes of the plunge: (full) 200 full rows = 25 chords; (coarse)
/// 5 chords of full rows + 40 coarse rows of 4 = the same 25 chords; (truncated) the 5 chords of
/// full rows alone. Over the last of four periods the lift's first harmonic of the coarse wake
/// is within 0.5 % in amplitude and 0.5° in phase of the full wake's (measured: see the
/// output), at least 5 times closer than the truncated wake in amplitude, and within the
/// issue's 5 % / 3° of Theodorsen's lift (docs/verification.md, "Theodorsen's function": C(0.1) = 0.8319 − 0.1723 i; the full
/// wake's lift is checked against it in `tests/uvlm_unsteady.rs`).
#[test]
fn plunge_coarse_far_wake_matches_the_full_wake() {
    let (m, k) = (8usize, 0.1);
    let speed = 10.0;
    let omega = k * speed / 0.5;
    let dt = 1.0 / m as f64 / speed;
    let period = (2.0 * PI / omega / dt).round() as usize;
    let steps = 4 * period;
    let run = |extra: &str| {
        harmonic(
            &lift_history(m, extra, Some(k), steps),
            steps - period,
            omega * dt,
        )
    };
    let full = run("wake_rows = 200\nwake_horseshoe = true");
    let coarse =
        run("wake_rows = 40\nfar_wake_rows = 40\nfar_wake_merge = 4\nwake_horseshoe = true");
    let cut = run("wake_rows = 40\nwake_horseshoe = true");
    let de = |x: (f64, f64)| (x.0 / full.0 - 1.0, (x.1 - full.1).to_degrees());
    let (ea_c, ep_c) = de(coarse);
    let (ea_t, ep_t) = de(cut);
    // Theodorsen: L = −π ρ b² ḧ − 2π ρ U b C(k) ḣ per unit span, the circulatory part scaled by
    // the lattice's steady lift slope over 2π (as in tests/uvlm_unsteady.rs). Per unit area
    // (÷ 2b) with h = Im(h0 e^{iωt}): L = Im(ρ h0 [π b ω² / 2 − i π U f ω C(k)] e^{iωt}).
    let cfg = config(&rect_wing_toml(
        400.0,
        m,
        4,
        "uniform",
        "wake_rows = 1\nwake_horseshoe = true",
    ));
    let f = steady_cl_alpha(&cfg, 0.5) / (2.0 * PI);
    let (b, rho, area) = (0.5, 1.0, 400.0);
    let h0 = 0.01 * speed / omega;
    let (cf, cg) = (0.8319, -0.1723);
    let x = PI * speed * f * omega;
    let (re, im) = (
        rho * area * h0 * (PI * b * omega * omega / 2.0 + cg * x),
        -rho * area * h0 * cf * x,
    );
    let theory = (re.hypot(im), im.atan2(re));
    let dt_theory = |l: (f64, f64)| (l.0 / theory.0 - 1.0, (l.1 - theory.1).to_degrees());
    let (ta_f, tp_f) = dt_theory(full);
    let (ta_c, tp_c) = dt_theory(coarse);
    println!(
        "vs Theodorsen: full {:+.2} % / {:+.2} deg, coarse {:+.2} % / {:+.2} deg",
        ta_f * 100.0,
        tp_f,
        ta_c * 100.0,
        tp_c
    );
    assert!(ta_c.abs() < 0.05 && tp_c.abs() < 3.0);
    println!(
        "k = 0.1 plunge, first harmonic vs the full 25-chord wake: coarse {:+.3} % / {:+.3} deg, truncated at 5 chords {:+.3} % / {:+.3} deg",
        ea_c * 100.0,
        ep_c,
        ea_t * 100.0,
        ep_t
    );
    assert!(ea_c.abs() < 0.005 && ep_c.abs() < 0.5);
    assert!(ea_t.abs() > 5.0 * ea_c.abs());
}

/// Sudden start at α = 1° (docs/verification.md, "Wagner's function": φ = 0.758, 0.875, 0.937 at
/// s = U t / b = 4, 10, 20), the case of `tests/uvlm_unsteady.rs` (16 chordwise panels, frozen
/// wake, no horseshoe, lift over the steady lift of the horseshoe-ended lattice). The starting
/// vortex itself passes through the merges here. Wakes: (full) 200 full rows = 12.5 chords;
/// (coarse) 2 chords of full rows + 42 coarse rows of 4 = the same length; (truncated) the
/// 2 chords alone. Checked at s = 4, 10, 20: the coarse wake is within 0.1 % of the full wake
/// (measured: 0.000, −0.006, −0.002 %) and within the 3 % of Wagner, and the truncated
/// wake is off the full one by at least 5 times more at s = 10 and 20 (measured −7.3 % and
/// −12.7 %; at s = 4 it has just reached its 2 chords and drops nothing yet).
#[test]
fn sudden_start_coarse_far_wake_matches_the_full_wake() {
    let m = 16;
    let steady_cfg = config(&rect_wing_toml(
        400.0,
        m,
        4,
        "uniform",
        "wake_rows = 1\nwake_horseshoe = true",
    ));
    let flight = steady_cfg.flight.unwrap();
    let dt = 1.0 / m as f64 / flight.airspeed_m_s;
    let mut steady = uvlm(&steady_cfg);
    steady
        .solve_steady(&FlowState::steady(&flight), dt)
        .unwrap();
    let lift_steady = steady.surface_loads(0).lift_n;
    // Step n (1-based) is at t = (n − 1) dt, as in tests/uvlm_unsteady.rs.
    let step_at = |s: f64| (s * 0.5 / flight.airspeed_m_s / dt).round() as usize + 1;
    let last = step_at(20.0);
    let full = lift_history(m, "wake_rows = 200", None, last);
    let coarse = lift_history(
        m,
        "wake_rows = 32\nfar_wake_rows = 42\nfar_wake_merge = 4",
        None,
        last,
    );
    let cut = lift_history(m, "wake_rows = 32", None, last);
    for (s, phi) in [(4.0, 0.758), (10.0, 0.875), (20.0, 0.937)] {
        let i = step_at(s) - 1;
        let (lf, lc, lt) = (
            full[i] / lift_steady,
            coarse[i] / lift_steady,
            cut[i] / lift_steady,
        );
        let (ec, et) = (lc / lf - 1.0, lt / lf - 1.0);
        println!(
            "s = {s}: full {lf:.4}, coarse {lc:.4} ({:+.3} %), truncated {lt:.4} ({:+.3} %), Wagner {phi}",
            ec * 100.0,
            et * 100.0
        );
        assert!(ec.abs() < 0.001, "s = {s}: coarse {lc} vs full {lf}");
        assert!(
            (lc / phi - 1.0).abs() < 0.03,
            "s = {s}: coarse {lc} vs Wagner {phi}"
        );
        if s > 4.0 {
            assert!(et.abs() > 5.0 * ec.abs(), "s = {s}: truncated {lt}");
        }
    }
}

/// The AR 8 wing of `tests/uvlm_steady.rs` (4 x 8 panels per half-span) with `extra`.
fn ar8(extra: &str) -> (Config, Uvlm) {
    let cfg = config(&rect_wing_toml(8.0, 4, 8, "uniform", extra));
    let u = uvlm(&cfg);
    (cfg, u)
}

/// Dipole moment `Σ_r Γ_{r,j} A_{r,j}` of every wake strip j of surface 0, m⁴/s, from the
/// wake grid and circulations.
fn strip_dipoles(u: &Uvlm) -> Vec<f64> {
    let (_, n) = u.grid_shape(0);
    let (rows, w) = (u.wake_rows(0), n + 1);
    let p = u.wake_grid_a(0);
    let g = u.wake_circulation(0);
    (0..n)
        .map(|j| {
            (0..rows)
                .map(|r| {
                    let a = aeroplant::aero::wake::quad_area_m2(
                        p[r * w + j],
                        p[r * w + j + 1],
                        p[(r + 1) * w + j + 1],
                        p[(r + 1) * w + j],
                    );
                    g[r * n + j] * a
                })
                .sum()
        })
        .collect()
}

/// The merge keeps the dipole moment Σ Γ A of every strip (Katz & Plotkin §10.4: a ring is a
/// doublet panel of strength Γ, far field μ A). A frozen wake in a uniform stream only
/// translates, so across one step the strips' dipoles change only by the new row 0 (and, once
/// the far wake is full, minus the coarse row dropped): with the area-weighted circulation this
/// holds to round-off (1e-12 of the dipole) through every merge, since the coarse ring of a
/// planar wake with straight sides has exactly the area of the rings it replaced. The wing
/// starts impulsively, so the merged rows carry different circulations and the weights matter
/// (with a plain mean of the circulations in the merge instead, this test fails at the first
/// merge by 1.3 % of the strip's dipole: checked by hand).
#[test]
fn merging_keeps_every_strips_dipole_moment() {
    let (cfg, mut u) = ar8("wake_rows = 6\nfar_wake_rows = 5\nfar_wake_merge = 3");
    let flight = cfg.flight.unwrap();
    let flow = FlowState::steady(&flight);
    let dt = 0.025;
    let (_, n) = u.grid_shape(0);
    let w = n + 1;
    u.step(&flow, dt, Par::seq()).unwrap();
    let (mut merges, mut drops) = (0, 0);
    for step in 1..40 {
        let before = strip_dipoles(&u);
        let far_before = u.far_wake_rows(0);
        // The oldest coarse row's dipole, in case this step drops it.
        let oldest: Vec<f64> = {
            let (rows, p, g) = (u.wake_rows(0), u.wake_grid_a(0), u.wake_circulation(0));
            (0..n * usize::from(rows > 0))
                .map(|j| {
                    let r = rows - 1;
                    g.get(r * n + j).copied().unwrap_or(0.0)
                        * aeroplant::aero::wake::quad_area_m2(
                            p[r * w + j],
                            p[r * w + j + 1],
                            p[(r + 1) * w + j + 1],
                            p[(r + 1) * w + j],
                        )
                })
                .collect()
        };
        let merged_before = u.newest_far_row_merged(0);
        u.step(&flow, dt, Par::seq()).unwrap();
        let after = strip_dipoles(&u);
        let far_after = u.far_wake_rows(0);
        let dropped = far_before == 5 && far_after == 5 && u.newest_far_row_merged(0) == 1;
        if far_after == far_before && merged_before > 0 && u.newest_far_row_merged(0) > 1 {
            merges += 1;
        }
        if dropped {
            drops += 1;
        }
        let (p, g) = (u.wake_grid_a(0), u.wake_circulation(0));
        for j in 0..n {
            let new_row =
                g[j] * aeroplant::aero::wake::quad_area_m2(p[j], p[j + 1], p[w + j + 1], p[w + j]);
            let expect = before[j] + new_row - if dropped { oldest[j] } else { 0.0 };
            let scale = after[j].abs().max(1e-300);
            assert!(
                (after[j] - expect).abs() < 1e-12 * scale,
                "step {step}, strip {j}: dipole {} vs {expect}",
                after[j]
            );
        }
    }
    println!("dipole kept to 1e-12 through {merges} merging steps and {drops} drops");
    assert!(merges >= 15 && drops >= 3, "{merges} merges, {drops} drops");
}

/// Kelvin's theorem with a coarse far wake (free wake with a wake core, with and without the
/// horseshoe ending): every ring stays closed through the merges and drops, so the bound
/// circulation plus that of every kept spanwise wake vortex (the segment at infinity of the
/// horseshoe included) sums to zero to round-off (1e-12 of the bound circulation), as
/// `tests/uvlm_unsteady.rs` checks for the full-resolution wake. Also the row bookkeeping: after
/// k sheds (the first step sheds nothing) with N near rows, M rows per coarse row and F coarse
/// rows at most, L = k − N rows have left the near wake, ⌈L / M⌉ coarse rows were opened (F
/// kept at most) and the newest holds ((L − 1) mod M) + 1.
#[test]
fn kelvin_holds_through_merges_and_drops() {
    let (near, far, merge) = (6usize, 4usize, 3usize);
    for horseshoe in [false, true] {
        let (cfg, mut u) = ar8(&format!(
            "wake_rows = {near}\nfar_wake_rows = {far}\nfar_wake_merge = {merge}\nwake_convection = \"free\"\nwake_core_radius_m = 0.02\nwake_horseshoe = {horseshoe}"
        ));
        let flow = FlowState::steady(&cfg.flight.unwrap());
        for step in 1..=40usize {
            u.step(&flow, 0.025, Par::seq()).unwrap();
            let t = u.circulation_totals(0);
            assert!(
                (t.bound_m2_s + t.wake_m2_s).abs() < 1e-12 * t.bound_m2_s.abs(),
                "horseshoe {horseshoe}, step {step}: bound {} wake {}",
                t.bound_m2_s,
                t.wake_m2_s
            );
            let k = step - 1;
            let left = k.saturating_sub(near);
            let opened = left.div_ceil(merge);
            assert_eq!(u.wake_rows(0), k.min(near) + opened.min(far), "step {step}");
            assert_eq!(u.far_wake_rows(0), opened.min(far), "step {step}");
            let newest = if left > 0 { (left - 1) % merge + 1 } else { 0 };
            assert_eq!(u.newest_far_row_merged(0), newest, "step {step}");
        }
        let t = u.circulation_totals(0);
        println!(
            "horseshoe {horseshoe}: bound {:.6e}, wake {:.6e}, sum {:.1e} m2/s",
            t.bound_m2_s,
            t.wake_m2_s,
            t.bound_m2_s + t.wake_m2_s
        );
    }
}

/// The coarse far wake is convected like the near wake (free here), so it stays rolled up over
/// its whole length. The AR 8 wing's flat steady wake (6 near rows + 8 coarse rows of 3 against
/// 30 full rows, the same 30 steps of wake, horseshoe ending; the steady layout gives both the
/// same edges) is stepped 30 times with a free wake (0.02 m wake core). Then every coarse row is closed and
/// its edges are material lines of the full-resolution wake too: coarse point row 6 + i is full
/// point row 6 + 3i. Reference: the full-resolution free wake. Checked: their distance is
/// within 1 % of the roll-up displacement there (measured 0.2 %; the roll-up displacement is
/// the free wake's distance from the frozen one, the same lattice with
/// `wake_convection = "frozen"`, floored at 1 mm), whose largest value is itself over 1 cm —
/// the coarse wake follows the roll-up, it is not a frozen sheet. (Without the horseshoe the
/// wake's cut end dominates: in the coarse wake it moves in jumps of three rows, and the last
/// coarse row then differs by 10–25 % of the roll-up; from an impulsive start the oldest
/// coarse rows differ likewise, since the merge spreads the starting vortex over three rows.)
#[test]
fn coarse_far_wake_rolls_up_with_the_full_wake() {
    let common = "wake_core_radius_m = 0.02\nwake_horseshoe = true\nwake_convection";
    let run = |extra: &str| {
        let (cfg, mut u) = ar8(&format!("{common} = {extra}"));
        let flow = FlowState::steady(&cfg.flight.unwrap());
        u.solve_steady(&flow, 0.025).unwrap();
        for _ in 0..30 {
            u.step(&flow, 0.025, Par::seq()).unwrap();
        }
        u
    };
    let full = run("\"free\"\nwake_rows = 30");
    let frozen = run("\"frozen\"\nwake_rows = 30");
    let coarse = run("\"free\"\nwake_rows = 6\nfar_wake_rows = 8\nfar_wake_merge = 3");
    assert_eq!(coarse.far_wake_rows(0), 8);
    assert_eq!(coarse.newest_far_row_merged(0), 3);
    let (_, n) = full.grid_shape(0);
    let w = n + 1;
    let (pf, pz, pc) = (
        full.wake_grid_a(0),
        frozen.wake_grid_a(0),
        coarse.wake_grid_a(0),
    );
    let (mut worst, mut roll_max) = (0.0f64, 0.0f64);
    for i in 1..=8 {
        let (rc, rf) = (6 + i, 6 + 3 * i);
        for j in 0..w {
            let roll = (pf[rf * w + j] - pz[rf * w + j]).norm();
            let diff = (pc[rc * w + j] - pf[rf * w + j]).norm();
            roll_max = roll_max.max(roll);
            if j == 2 {
                println!(
                    "coarse row {i}, column {j}: roll-up {roll:.3e} m, coarse - full {diff:.3e} m"
                );
            }
            worst = worst.max(diff / roll.max(1e-3));
        }
    }
    println!(
        "largest roll-up displacement {roll_max:.4e} m; coarse vs full at most {worst:.3} of it"
    );
    assert!(roll_max > 1e-2, "{roll_max}");
    assert!(worst < 0.01, "{worst}");
}

/// Lift coefficients (wing, tail) of `config/hale-aircraft-free-wake.toml` with `overrides`
/// over the second of two plunge periods (5 rad/s), one sample per step.
fn hale_free_wake_cl(overrides: &[&str]) -> Vec<(f64, f64)> {
    use aeroplant::plant_io::{Plant, PlantInputs, PlantOutputs, StepContext};
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/hale-aircraft-free-wake.toml"
    );
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let cfg = aeroplant::config::load_with_overrides(std::path::Path::new(path), &o)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut plant = aeroplant::coupling::plant::CoupledPlant::new(&cfg).unwrap();
    plant.initialise().unwrap();
    let period_steps = (2.0 * PI / 5.0 / plant.dt_s()).round() as usize;
    let mut out = PlantOutputs::default();
    let mut h = Vec::with_capacity(2 * period_steps);
    for _ in 0..2 * period_steps {
        plant
            .step(&PlantInputs::default(), &mut out, StepContext::default())
            .unwrap();
        h.push((out.surfaces[0].cl, out.surfaces[1].cl));
    }
    h.split_off(period_steps)
}

/// Slow (five coupled free-wake runs of two plunge periods): the loads of the shipped free-wake
/// HALE aircraft (`config/hale-aircraft-free-wake.toml`: 100 full rows, 16.7 m) against the same
/// wake length as (a) 40 full rows + 20 coarse rows of 3, (b) 64 full rows + 12 coarse rows of 3,
/// (b') 60 full rows + 10 coarse rows of 4, and (c) the 40 full rows alone. Reference: the 100-row full-resolution run. Over the second
/// plunge period, the largest CL difference of the wing and of the tail as a fraction of that
/// surface's CL swing (max − min) in the reference run. The tail (x ≈ 10 m, 9.5 m = 57 rows
/// behind the wing's trailing edge) crosses the wing's wake twice a cycle: in (a) it meets
/// coarse rows 0.5 m long, as long as its chord, and its lift follows them less closely than
/// in (b), where the near wake reaches 0.8 m past it; in (b') it ends at the tail's trailing
/// edge, which is not enough. Asserted: the wing within 0.5 % in (a), (b), (b'), the tail within
/// 5 % in (a) and (b') and 1 % in (b), and (a) and (b) better than (c).
/// Measured: wing 0.10 % (a), 0.10 % (b), 0.15 % (b'), 3.7 % (c); tail 2.65 % (a), 0.28 % (b),
/// 2.30 % (b'), 19.7 % (c); mean CL of the tail over the period −0.08 % (a), −0.16 % (b),
/// −0.47 % (b'), +22 % (c).
/// Run: `cargo test --release --test uvlm_far_wake -- --ignored --nocapture`.
#[test]
#[ignore]
fn hale_free_wake_loads_with_a_coarse_far_wake() {
    let full = hale_free_wake_cl(&["aero.wake_rows=100", "aero.far_wake_rows=0"]);
    let cases: [(&str, &[&str], [f64; 2]); 4] = [
        (
            "40 + 20 x 3",
            &[
                "aero.wake_rows=40",
                "aero.far_wake_rows=20",
                "aero.far_wake_merge=3",
            ],
            [0.005, 0.05],
        ),
        (
            "64 + 12 x 3",
            &[
                "aero.wake_rows=64",
                "aero.far_wake_rows=12",
                "aero.far_wake_merge=3",
            ],
            [0.005, 0.01],
        ),
        (
            "60 + 10 x 4",
            &[
                "aero.wake_rows=60",
                "aero.far_wake_rows=10",
                "aero.far_wake_merge=4",
            ],
            [0.005, 0.05],
        ),
        ("40 truncated", &["aero.wake_rows=40"], [f64::MAX, f64::MAX]),
    ];
    let cl = |x: &(f64, f64), k: usize| if k == 0 { x.0 } else { x.1 };
    let swing = |k: usize| {
        let (lo, hi) = full.iter().fold((f64::MAX, f64::MIN), |(a, b), x| {
            (a.min(cl(x, k)), b.max(cl(x, k)))
        });
        hi - lo
    };
    let mean =
        |h: &[(f64, f64)], k: usize| h.iter().map(|x| cl(x, k)).sum::<f64>() / h.len() as f64;
    let mut errors = Vec::new();
    for (name, overrides, tol) in cases {
        let h = hale_free_wake_cl(overrides);
        let mut e = [0.0; 2];
        for (k, surface) in [(0, "wing"), (1, "tail")] {
            e[k] = full
                .iter()
                .zip(&h)
                .map(|(a, b)| (cl(a, k) - cl(b, k)).abs())
                .fold(0.0, f64::max)
                / swing(k);
            println!(
                "{name}: {surface} largest |dCL| = {:.3} % of the swing {:.4}; mean CL {:.5} (100 full rows {:.5})",
                e[k] * 100.0,
                swing(k),
                mean(&h, k),
                mean(&full, k)
            );
        }
        errors.push(e);
        assert!(e[0] < tol[0] && e[1] < tol[1], "{name}: {e:?}");
    }
    let (a, b, c) = (errors[0], errors[1], errors[3]);
    assert!(a[0] < c[0] && b[0] < c[0] && a[1] < c[1] && b[1] < c[1]);
}

/// Slow (three coupled free-wake runs of two plunge periods, one by the direct sum): the
/// treecode's loads on the shipped free-wake HALE aircraft against the direct Biot–Savart sum
/// (`aero.treecode=false`), issue 6's "loads by at most 0.1%". The tail crosses the wing's
/// rolled-up wake twice a cycle, the hardest case for the expansion. Over the second plunge
/// period, the largest CL difference of each surface as a fraction of its largest |CL|, for the
/// default treecode (error-controlled acceptance on, `aero.treecode_tolerance` = 0.0005) and
/// the plain Barnes–Hut walk (`aero.treecode_tolerance=0`); asserted within 0.1 %.
/// Run: `cargo test --release --test uvlm_far_wake -- --ignored --nocapture`.
#[test]
#[ignore]
fn hale_free_wake_treecode_loads_match_direct_sum() {
    let direct = hale_free_wake_cl(&["aero.treecode=false"]);
    let cl = |x: &(f64, f64), k: usize| if k == 0 { x.0 } else { x.1 };
    for (name, overrides) in [
        ("default treecode", &[][..]),
        ("plain Barnes-Hut", &["aero.treecode_tolerance=0"][..]),
    ] {
        let tree = hale_free_wake_cl(overrides);
        for (k, surface) in [(0, "wing"), (1, "tail")] {
            let scale = direct.iter().map(|x| cl(x, k).abs()).fold(0.0, f64::max);
            let worst = direct
                .iter()
                .zip(&tree)
                .map(|(a, b)| (cl(a, k) - cl(b, k)).abs())
                .fold(0.0, f64::max);
            println!(
                "{name}: {surface} largest |dCL| = {:.2e} of the largest |CL| {scale:.4}",
                worst / scale
            );
            assert!(
                worst <= 1e-3 * scale,
                "{name}: {surface} {worst} vs {scale}"
            );
        }
    }
}

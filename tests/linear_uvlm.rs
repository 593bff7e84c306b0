//! Verification of the linearised UVLM (`aeroplant::aero::linear`): the analytic state-space
//! matrices against central differences of the nonlinear step, the linear response against
//! the nonlinear unsteady run, the steady gain against the steady solver, and the balanced
//! truncation against the full linear model. Sources and tolerances: `docs/verification.md`,
//! "Linear UVLM".

mod common_uvlm;
use aeroplant::aero::linear::{frequency_response, LinearUvlm, StateSpace};
use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::parallel::Par;
use aeroplant::plant_io::{GustCommand, GustKind};
use common_uvlm::*;
use nalgebra::{Complex, DMatrix, DVector, Vector3};

const SPEED_M_S: f64 = 10.0;

/// A flat rectangular wing of chord 1 m, `m` chordwise panels, `n_half` spanwise per half,
/// aspect ratio `ar`, a frozen wake of `rows` rows ended by the horseshoe, with a wake core
/// (so that the core terms are exercised), and the exact solver paths (no factor or wake
/// reuse) so that finite differences of the step see the same arithmetic at every
/// perturbation.
fn wing(ar: f64, m: usize, n_half: usize, rows: usize, horseshoe: bool) -> (Uvlm, FlowState, f64) {
    let cfg = config(&rect_wing_toml(
        ar,
        m,
        n_half,
        "uniform",
        &format!(
            "wake_rows = {rows}\nwake_horseshoe = {horseshoe}\nwake_core_radius_m = 0.01\n\
             reuse_factors = false\nwake_reuse = false"
        ),
    ));
    let mut u = uvlm(&cfg);
    let flight = cfg.flight.unwrap();
    let flow = FlowState::steady(&flight);
    let dt = 1.0 / m as f64 / SPEED_M_S;
    u.solve_steady(&flow, dt).expect("steady");
    (u, flow, dt)
}

/// One nonlinear step from `base` with the state perturbed by `dx`, the grid by `dz` and the
/// grid velocity by `dzdot` (vertex-major, 3 per vertex, all surfaces), and the flow `flow`:
/// the new state and output as perturbations.
fn step_from(
    base: &Uvlm,
    lin: &LinearUvlm,
    flow: &FlowState,
    dt: f64,
    dx: &DVector<f64>,
    dz: &[f64],
    dzdot: &[f64],
) -> (DVector<f64>, DVector<f64>) {
    let mut u = base.clone();
    lin.set_state(&mut u, dx);
    for s in 0..u.surface_count() {
        let off = lin.layout.surfaces[s].vertex_offset;
        let reference = u.reference_grid_a(s).to_vec();
        let grid: Vec<Vector3<f64>> = reference
            .iter()
            .enumerate()
            .map(|(v, p)| p + Vector3::from_column_slice(&dz[3 * (off + v)..3 * (off + v) + 3]))
            .collect();
        let vel: Vec<Vector3<f64>> = (0..reference.len())
            .map(|v| Vector3::from_column_slice(&dzdot[3 * (off + v)..3 * (off + v) + 3]))
            .collect();
        u.set_grid(s, &grid, &vel).unwrap();
    }
    u.step(flow, dt, Par::seq()).unwrap();
    (lin.state_of(&u), lin.output_of(&u))
}

/// `|X − Y|_F / |Y|_F`.
fn rel(x: &DMatrix<f64>, y: &DMatrix<f64>) -> f64 {
    (x - y).norm() / y.norm().max(1e-300)
}

/// Test 1. The analytic A, B, C, D against central differences of one nonlinear
/// `Uvlm::step` about the steady solution of a 4 × 8 wing with 12 frozen wake rows and the
/// horseshoe ending: `A` and `B` against the new state, `C A` and `C B + D` against the new
/// panel forces (the output of a step is that of the state it makes). The state columns are
/// exact differences (the step is linear in the circulations); the geometric columns use a
/// 1e-6 m displacement. Tolerance 1e-5 (the issue's) on each block's relative Frobenius error.
#[test]
fn matrices_match_finite_differences_of_the_step() {
    let (u0, flow, dt) = wing(8.0, 4, 4, 12, true);
    fd_check(&u0, &flow, dt);
}

/// Test 1 on a wing with dihedral and a twisted, offset tail (two surfaces, so that each sees
/// the other's bound rings and wake; no horseshoe, the wake ends in its closing segments),
/// an antisymmetric aileron at zero and the elevator trimmed at −4°: the displacement inputs
/// of the undeflected grid through `deflection_jacobian` and the control inputs through
/// `control_map`, against central differences of `Uvlm::set_grid` and
/// `Uvlm::set_control_deflections` (1e-6 m, 1e-6 rad).
#[test]
fn matrices_match_finite_differences_wing_and_tail() {
    let cfg = config(WING_AND_TAIL);
    let mut u0 = uvlm(&cfg);
    let flow = FlowState::steady(&cfg.flight.unwrap());
    let dt = 0.25 / SPEED_M_S;
    let trim = [0.0, (-4.0f64).to_radians()];
    u0.set_control_deflections(&trim);
    u0.solve_steady(&flow, dt).expect("steady");
    fd_check(&u0, &flow, dt);
    let lin = LinearUvlm::about(&u0, &flow, dt).unwrap();
    let l = &lin.layout;
    let (ns, nv3) = (l.state_count(), 3 * l.vertices);
    let zero3 = vec![0.0; nv3];
    let cbd = &lin.c * &lin.b + &lin.d;
    let b_z = lin.b.columns(0, nv3).into_owned();
    let cbd_z = cbd.columns(0, nv3).into_owned();
    for c in 0..l.controls {
        let h = 1e-6;
        let deflected = |sign: f64| {
            let mut u = u0.clone();
            let mut d = trim;
            d[c] += sign * h;
            u.set_control_deflections(&d);
            step_from(&u, &lin, &flow, dt, &DVector::zeros(ns), &zero3, &zero3)
        };
        let ((xp, yp), (xm, ym)) = (deflected(1.0), deflected(-1.0));
        let bc = &b_z * lin.control_map.column(c);
        let dc = &cbd_z * lin.control_map.column(c);
        let ex = (&bc - (xp - xm) / (2.0 * h)).norm() / bc.norm();
        let ey = (&dc - (yp - ym) / (2.0 * h)).norm() / dc.norm();
        println!("control {c}: B error {ex:.2e}, C B + D error {ey:.2e}");
        assert!(ex < 1e-5 && ey < 1e-5);
    }
}

const WING_AND_TAIL: &str = r#"
[flight]
airspeed_m_s = 10.0
air_density_kg_m3 = 1.0
alpha_deg = 3.0
sideslip_deg = 0.0
gravity_m_s2 = 0.0

[aero]
wake_rows = 10
wake_horseshoe = false
wake_core_radius_m = 0.02
reuse_factors = false
wake_reuse = false

[[aero.surfaces]]
name = "wing"
stations = [
  { leading_edge_m = [0.0, 0.0, 0.0], chord_m = 1.0, twist_deg = 0.0 },
  { leading_edge_m = [0.2, 3.0, 0.3], chord_m = 0.6, twist_deg = -2.0 },
]
chordwise_panels = 3
spanwise_panels = 3
mirror = true
controls = [
  { name = "aileron", hinge_chord_fraction = 0.7, span_fraction = [0.5, 1.0], antisymmetric = true },
]

[[aero.surfaces]]
name = "tail"
stations = [
  { leading_edge_m = [2.0, 0.0, 0.3], chord_m = 0.5, twist_deg = 2.0 },
  { leading_edge_m = [2.1, 1.0, 0.3], chord_m = 0.4, twist_deg = 2.0 },
]
chordwise_panels = 2
spanwise_panels = 2
mirror = true
controls = [
  { name = "elevator", hinge_chord_fraction = 0.5, span_fraction = [0.0, 1.0] },
]
"#;

/// Test 1's comparison on a steady solution `u0`.
fn fd_check(u0: &Uvlm, flow: &FlowState, dt: f64) {
    let (u0, flow) = (u0.clone(), *flow);
    let lin = LinearUvlm::about(&u0, &flow, dt).unwrap();
    let l = &lin.layout;
    let (ns, ni, no) = (l.state_count(), l.input_count(), l.output_count());
    let nv3 = 3 * l.vertices;
    println!("states {ns}, inputs {ni}, outputs {no}");
    let zero3 = vec![0.0; nv3];
    let mut a_fd = DMatrix::zeros(ns, ns);
    let mut ca_fd = DMatrix::zeros(no, ns);
    let h = 1e-2;
    for j in 0..ns {
        let mut dx = DVector::zeros(ns);
        dx[j] = h;
        let (xp, yp) = step_from(&u0, &lin, &flow, dt, &dx, &zero3, &zero3);
        let (xm, ym) = step_from(&u0, &lin, &flow, dt, &(-dx), &zero3, &zero3);
        a_fd.set_column(j, &((xp - xm) / (2.0 * h)));
        ca_fd.set_column(j, &((yp - ym) / (2.0 * h)));
    }
    let mut b_fd = DMatrix::zeros(ns, ni);
    let mut cbd_fd = DMatrix::zeros(no, ni);
    let x0 = DVector::zeros(ns);
    for col in 0..2 * nv3 {
        let (h, block) = if col < nv3 { (1e-6, 0) } else { (1e-3, 1) };
        let e = col - block * nv3;
        let mut dp = vec![0.0; nv3];
        dp[e] = h;
        let dm: Vec<f64> = dp.iter().map(|x| -x).collect();
        let ((xp, yp), (xm, ym)) = if block == 0 {
            (
                step_from(&u0, &lin, &flow, dt, &x0, &dp, &zero3),
                step_from(&u0, &lin, &flow, dt, &x0, &dm, &zero3),
            )
        } else {
            (
                step_from(&u0, &lin, &flow, dt, &x0, &zero3, &dp),
                step_from(&u0, &lin, &flow, dt, &x0, &zero3, &dm),
            )
        };
        b_fd.set_column(col, &((xp - xm) / (2.0 * h)));
        cbd_fd.set_column(col, &((yp - ym) / (2.0 * h)));
    }
    // The external velocity enters the air velocity as the grid velocity does with the
    // opposite sign; checked separately below through the nonlinear model's uniform gust.
    for col in 0..nv3 {
        b_fd.set_column(2 * nv3 + col, &(-b_fd.column(nv3 + col)));
        cbd_fd.set_column(2 * nv3 + col, &(-cbd_fd.column(nv3 + col)));
    }
    let ca = &lin.c * &lin.a;
    let mut cbd = &lin.c * &lin.b + &lin.d;
    // The differences move the undeflected grid: its displacement reaches δζ through J.
    let mut lin_b = lin.b.clone();
    let jz = &lin.deflection_jacobian;
    lin_b
        .columns_mut(0, nv3)
        .copy_from(&(lin.b.columns(0, nv3) * jz));
    let cz = cbd.columns(0, nv3) * jz;
    cbd.columns_mut(0, nv3).copy_from(&cz);
    let (np, nw) = (l.panels, l.wake_panels);
    let blocks_x = [("Γ_b", 0, np), ("Γ_w", np, nw), ("Γ_prev", np + nw, np)];
    let blocks_u = [("δζ", 0, nv3), ("δζ̇", nv3, nv3)];
    let mut worst: f64 = 0.0;
    for (name, full, fd) in [("A", &lin.a, &a_fd), ("C A", &ca, &ca_fd)] {
        for (bn, off, len) in blocks_x {
            let an = full.columns(off, len).into_owned();
            let f = fd.columns(off, len).into_owned();
            if f.norm() == 0.0 {
                println!("{name} [{bn}]: zero (analytic {:.1e})", an.norm());
                assert!(an.norm() < 1e-12, "{name} [{bn}] should vanish");
                continue;
            }
            let e = rel(&an, &f);
            println!("{name} [{bn}]: relative error {e:.2e}");
            worst = worst.max(e);
        }
    }
    for (name, full, fd) in [("B", &lin_b, &b_fd), ("C B + D", &cbd, &cbd_fd)] {
        for (bn, off, len) in blocks_u {
            let e = rel(
                &full.columns(off, len).into_owned(),
                &fd.columns(off, len).into_owned(),
            );
            println!("{name} [{bn}]: relative error {e:.2e}");
            worst = worst.max(e);
        }
    }
    assert!(worst < 1e-5, "largest block error {worst:e}");

    // A uniform vertical gust of the nonlinear model against the sum of the z columns of the
    // external-velocity input.
    let hg = 1e-3;
    let gusty = |amp: f64| {
        let mut f = flow;
        f.gust = GustCommand {
            kind: GustKind::Constant,
            amplitude_m_s: amp,
            ..GustCommand::default()
        };
        step_from(&u0, &lin, &f, dt, &x0, &zero3, &zero3)
    };
    let ((xp, yp), (xm, ym)) = (gusty(hg), gusty(-hg));
    let mut uz = DVector::zeros(ni);
    for v in 0..l.vertices {
        uz[l.external_velocity_input_offset() + 3 * v + 2] = 1.0;
    }
    let bx = &lin.b * &uz;
    let by = &cbd * &uz;
    let ex = (&bx - (xp - xm) / (2.0 * hg)).norm() / bx.norm();
    let ey = (&by - (yp - ym) / (2.0 * hg)).norm() / by.norm();
    println!("uniform gust: state error {ex:.2e}, output error {ey:.2e}");
    assert!(ex < 1e-5 && ey < 1e-5);
}

/// Lift (along `e_L = unit(e_D × ŷ)` of the reference free stream) of an output vector.
fn lift(y: &DVector<f64>, flow: &FlowState) -> f64 {
    let e_d = flow.freestream_a.normalize();
    let e_l = e_d.cross(&Vector3::y()).normalize();
    (0..y.len() / 3)
        .map(|p| e_l.dot(&Vector3::new(y[3 * p], y[3 * p + 1], y[3 * p + 2])))
        .sum()
}

/// The input of a uniform air velocity `w` (in a) at every vertex.
fn uniform_external(lin: &LinearUvlm, w: Vector3<f64>) -> DVector<f64> {
    let l = &lin.layout;
    let mut u = DVector::zeros(l.input_count());
    for v in 0..l.vertices {
        for c in 0..3 {
            u[l.external_velocity_input_offset() + 3 * v + c] = w[c];
        }
    }
    u
}

/// A constant vertical gust of `amp` m/s in the flow.
fn with_gust(flow: &FlowState, amp: f64) -> FlowState {
    let mut f = *flow;
    f.gust = GustCommand {
        kind: GustKind::Constant,
        amplitude_m_s: amp,
        ..GustCommand::default()
    };
    f
}

/// Test 2. A sudden change of the angle of attack by 0.1° (a uniform vertical gust of
/// `V sin 0.1°` switched on at once, which leaves the frozen wake's convection as it is) on the
/// AR 8 wing at 1°, 4 × 8 panels and a 60-row wake: the linear model's lift history against the
/// nonlinear `Uvlm::step` over 120 steps (12 chords), from the impulsive (apparent-mass) jump
/// through the Wagner-like build-up. Tolerance 1 % of the final lift change at every step
/// (the nonlinear remainder is of the order of the gust over the speed, 0.2 %).
#[test]
fn sudden_angle_change_follows_the_nonlinear_run() {
    let (u0, flow, dt) = wing(8.0, 4, 4, 60, true);
    let lin = LinearUvlm::about(&u0, &flow, dt).unwrap();
    let w = SPEED_M_S * 0.1f64.to_radians().sin();
    let gust = with_gust(&flow, w);
    let u_in = uniform_external(&lin, Vector3::new(0.0, 0.0, w));
    let bu = &lin.b * &u_in;
    let du = &lin.d * &u_in;
    let mut x = DVector::zeros(lin.layout.state_count());
    let mut nl = u0.clone();
    let steps = 120;
    let (mut lin_l, mut nl_l) = (Vec::new(), Vec::new());
    for _ in 0..steps {
        x = &lin.a * &x + &bu;
        lin_l.push(lift(&(&lin.c * &x + &du), &flow));
        nl.step(&gust, dt, Par::seq()).unwrap();
        nl_l.push(lift(&lin.output_of(&nl), &flow));
    }
    let scale = nl_l[steps - 1].abs();
    let worst = lin_l
        .iter()
        .zip(&nl_l)
        .map(|(a, b)| (a - b).abs() / scale)
        .fold(0.0, f64::max);
    for n in [0, 1, 4, 10, 40, steps - 1] {
        println!(
            "step {:3}: ΔL linear {:.5e} N, nonlinear {:.5e} N",
            n + 1,
            lin_l[n],
            nl_l[n]
        );
    }
    println!("largest difference {:.3} % of the final ΔL", 100.0 * worst);
    // The build-up: the lift grows after the first steps' drop (circulatory lift).
    assert!(nl_l[steps - 1] > nl_l[4]);
    assert!(worst < 0.01, "{worst}");
}

/// `G(1) u = C (I − A)⁻¹ B u + D u`: the linear model's steady response to a constant input.
fn dc_response(lin: &LinearUvlm, u: &DVector<f64>) -> DVector<f64> {
    let n = lin.a.nrows();
    let m = DMatrix::identity(n, n) - &lin.a;
    let x = m.lu().solve(&(&lin.b * u)).expect("I − A is regular");
    &lin.c * x + &lin.d * u
}

/// Test 3. The steady gain: the lift slope from the linear model's DC response to a rotation
/// of the free stream by dα (the air velocity `V dα (−sin α, 0, cos α)` at every vertex) on
/// `config/rect-wing-ar8.toml`'s lattice (AR 8, 8 × 32 panels, 8 wake rows and the horseshoe)
/// against the nonlinear steady solver: with a uniform gust on the same frozen wake (the same
/// model, to 1e-6), and at α ± dα with the wake laid along each free stream (within 0.5 %:
/// the frozen wake's direction is the difference). Both near the converged lattice value
/// 4.59 per rad of `docs/verification.md` ("Rectangular wings"; 8 × 32 is within 2 %) and below
/// lifting-line theory's 2π·AR/(AR + 2) = 5.03.
#[test]
fn steady_gain_gives_the_steady_lift_slope() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/rect-wing-ar8.toml"
    ))
    .unwrap()
    .replace("wake_rows = 80", "wake_rows = 8");
    let cfg = config(&text);
    let flight = cfg.flight.unwrap();
    let alpha = flight.alpha_rad;
    let flow = FlowState::steady(&flight);
    let mut u0 = uvlm(&cfg);
    let (m, _) = u0.grid_shape(0);
    let dt = 1.0 / m as f64 / flight.airspeed_m_s;
    u0.solve_steady(&flow, dt).unwrap();
    let lin = LinearUvlm::about(&u0, &flow, dt).unwrap();
    let v = flight.airspeed_m_s;
    let qs = 0.5 * flight.air_density_kg_m3 * v * v * u0.reference_area_m2(0);
    // Linear: dCL/dα.
    let u = uniform_external(&lin, Vector3::new(-alpha.sin(), 0.0, alpha.cos()) * v);
    let slope_lin = lift(&dc_response(&lin, &u), &flow) / qs;
    // Nonlinear, uniform gust w = V dα cos α on the same frozen wake; lift along the reference
    // e_L over the same rotation.
    let da = 1e-4;
    let steady_gust = |amp: f64| {
        let mut s = u0.clone();
        let f = with_gust(&flow, amp);
        s.solve_steady(&f, dt).unwrap();
        lift(&lin.output_of(&s), &flow)
    };
    let w = v * da * alpha.cos();
    let slope_gust = (steady_gust(w) - steady_gust(-w)) / (2.0 * w / v / alpha.cos()) / qs;
    // The gust has no x part: add the x part's share from the linear model.
    let ux = uniform_external(&lin, Vector3::new(-alpha.sin(), 0.0, 0.0) * v);
    let slope_gust = slope_gust + lift(&dc_response(&lin, &ux), &flow) / qs;
    // Nonlinear steady solver at α ± dα.
    let steady_alpha = |a: f64| {
        let mut s = u0.clone();
        let f = FlowState::at_alpha(&flight, a);
        s.solve_steady(&f, dt).unwrap();
        s.surface_loads(0).cl
    };
    let slope_nl = (steady_alpha(alpha + da) - steady_alpha(alpha - da)) / (2.0 * da);
    let lifting_line = 2.0 * std::f64::consts::PI * 8.0 / 10.0;
    println!(
        "lift slope per rad: linear DC {slope_lin:.5}, nonlinear with gust {slope_gust:.5}, \
         nonlinear at α ± dα {slope_nl:.5}, converged lattice 4.59, lifting line {lifting_line:.3}"
    );
    assert!((slope_lin / slope_gust - 1.0).abs() < 1e-6);
    assert!((slope_lin / slope_nl - 1.0).abs() < 5e-3);
    assert!((slope_lin / 4.59 - 1.0).abs() < 0.02 && slope_lin < lifting_line);
}

/// The 2-input, 2-output heave system of a wing: inputs heave displacement h (every vertex
/// along z) and heave velocity ḣ, outputs the total force along x and z.
fn heave_system(lin: &LinearUvlm) -> StateSpace {
    let l = &lin.layout;
    let mut tin = DMatrix::zeros(l.input_count(), 2);
    for v in 0..l.vertices {
        tin[(l.displacement_input_offset() + 3 * v + 2, 0)] = 1.0;
        tin[(l.velocity_input_offset() + 3 * v + 2, 1)] = 1.0;
    }
    let mut tout = DMatrix::zeros(2, l.output_count());
    for p in 0..l.panels {
        tout[(0, 3 * p)] = 1.0;
        tout[(1, 3 * p + 2)] = 1.0;
    }
    let sys = lin.standard_form_projected(&tin, &tout);
    // The same as projecting the full standard form.
    let reference = lin.standard_form().project(&tin, &tout);
    assert!(rel(&sys.b, &reference.b) < 1e-13 && rel(&sys.d, &reference.d) < 1e-13);
    sys
}

/// Test 4. Balanced truncation of the heave system of the AR 8 wing (4 × 8 panels, 40 wake
/// rows, 384 states) to orders 10 to 40, compared over 0 ≤ k ≤ 1 (k = ωb/V, b = 0.5 m) on the
/// heave transfer functions `H(ω) = G_h(ω) + iω G_ḣ(ω)` of Fx and Fz (the response to
/// `h = h0 e^{iωt}` with its velocity), each error relative to that function's largest
/// magnitude in the band. Tolerance 1 % at order 40 (the issue's: order ≤ 60; the Hankel
/// singular values beyond about 50 are numerically zero here, so a larger order is refused).
/// The columns of `G` are reported too: the displacement column alone is four orders of
/// magnitude below the velocity column (a rigid translation changes the flow only through
/// the frozen wake's first row) and is not resolved by a small model on its own.
#[test]
fn balanced_truncation_reproduces_the_heave_response() {
    let (u0, flow, dt) = wing(8.0, 4, 4, 40, true);
    let lin = LinearUvlm::about(&u0, &flow, dt).unwrap();
    let full = heave_system(&lin);
    let k_max = 1.0;
    let omegas: Vec<f64> = (0..=50)
        .map(|i| i as f64 / 50.0 * k_max * SPEED_M_S / 0.5)
        .collect();
    let heave = |g: &DMatrix<Complex<f64>>, w: f64, row: usize| {
        g[(row, 0)] + g[(row, 1)] * Complex::new(0.0, w)
    };
    let g_full: Vec<_> = omegas
        .iter()
        .map(|&w| frequency_response(&full, w))
        .collect();
    let peak_h: Vec<f64> = (0..2)
        .map(|r| {
            omegas
                .iter()
                .zip(&g_full)
                .map(|(&w, g)| heave(g, w, r).norm())
                .fold(0.0, f64::max)
        })
        .collect();
    let peak = DMatrix::from_fn(2, 2, |i, j| {
        g_full.iter().map(|g| g[(i, j)].norm()).fold(0.0, f64::max)
    });
    println!(
        "peak |H| over the band: Fx {:.3e}, Fz {:.3e} N/m",
        peak_h[0], peak_h[1]
    );
    println!("peak |G| (rows Fx, Fz; columns h, ḣ): {peak:.3e}");
    let mut at_40 = f64::INFINITY;
    for order in [10, 20, 30, 40] {
        let (rom, hsv) = full.balanced_truncation(order).unwrap();
        let mut err_h = [0.0f64; 2];
        let mut err_g = DMatrix::<f64>::zeros(2, 2);
        for (&w, g) in omegas.iter().zip(&g_full) {
            let gr = frequency_response(&rom, w);
            for r in 0..2 {
                err_h[r] = err_h[r].max((heave(&gr, w, r) - heave(g, w, r)).norm() / peak_h[r]);
                for c in 0..2 {
                    err_g[(r, c)] =
                        err_g[(r, c)].max((gr[(r, c)] - g[(r, c)]).norm() / peak[(r, c)]);
                }
            }
        }
        let tail: f64 = hsv.iter().skip(order).sum();
        println!(
            "order {order:2} of {}: heave error Fx {:.2e}, Fz {:.2e}; per entry of G (h→Fx, ḣ→Fx, \
             h→Fz, ḣ→Fz) {:.1e} {:.1e} {:.1e} {:.1e}; 2 Σ tail HSV / σ1 = {:.2e}",
            full.a.nrows(),
            err_h[0],
            err_h[1],
            err_g[(0, 0)],
            err_g[(0, 1)],
            err_g[(1, 0)],
            err_g[(1, 1)],
            2.0 * tail / hsv[0],
        );
        if order == 40 {
            at_40 = err_h[0].max(err_h[1]);
        }
    }
    assert!(at_40 < 0.01, "{at_40}");
}

/// The shipped configurations linearise (rigid lattice at the configured flight condition and
/// the plant's time step): sizes, the time `LinearUvlm::about` takes, and the spectral radius
/// of A estimated by power iteration (below 1: the frozen-wake system is stable). Slow in
/// the test profile; run with `cargo test --release --test linear_uvlm -- --ignored`.
#[test]
#[ignore]
fn shipped_configurations_linearise() {
    for name in ["goland", "hale-wing", "hale-aircraft"] {
        let path = format!("{}/config/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        let cfg = config(&std::fs::read_to_string(&path).unwrap());
        let mut u = uvlm(&cfg);
        let flow = FlowState::steady(&cfg.flight.unwrap());
        // One root panel chord of the first surface per step (the configurations'
        // `dt_panel_chords = 1`).
        let (m, n) = u.grid_shape(0);
        let grid = u.reference_grid_a(0);
        let root = (0..=n)
            .min_by(|&a, &b| grid[a].y.abs().total_cmp(&grid[b].y.abs()))
            .unwrap();
        let chord = (grid[m * (n + 1) + root] - grid[root]).norm();
        let dt = chord / m as f64 / cfg.flight.unwrap().airspeed_m_s;
        u.solve_steady(&flow, dt).unwrap();
        let t0 = std::time::Instant::now();
        let lin = LinearUvlm::about(&u, &flow, dt).unwrap();
        let secs = t0.elapsed().as_secs_f64();
        assert!(lin.a.iter().chain(lin.b.iter()).all(|x| x.is_finite()));
        assert!(lin.c.iter().chain(lin.d.iter()).all(|x| x.is_finite()));
        let mut v = DVector::from_element(lin.a.nrows(), 1.0);
        let mut rho = 0.0;
        for _ in 0..400 {
            let w = &lin.a * &v;
            rho = w.norm() / v.norm();
            v = w / rho.max(1e-300);
        }
        println!(
            "{name}: {} states, {} inputs, {} outputs; about() {secs:.2} s; |A^n v| ratio {rho:.4}",
            lin.layout.state_count(),
            lin.layout.input_count(),
            lin.layout.output_count()
        );
        assert!(rho < 1.0);
    }
}

/// Balanced truncation at the size of a shipped case: the heave system of the Goland wing's
/// lattice (`config/goland.toml`, 6 × 24 panels, 60 wake rows, 1728 states), orders 20, 40
/// and 60, the heave transfer functions' error over 0 ≤ k ≤ 1 as in
/// `balanced_truncation_reproduces_the_heave_response`, with the time of the reduction.
#[test]
#[ignore]
fn goland_heave_rom() {
    let path = format!("{}/config/goland.toml", env!("CARGO_MANIFEST_DIR"));
    let cfg = config(&std::fs::read_to_string(&path).unwrap());
    let flight = cfg.flight.unwrap();
    let mut u = uvlm(&cfg);
    let flow = FlowState::steady(&flight);
    let (m, _) = u.grid_shape(0);
    let chord = 1.8288;
    let dt = chord / m as f64 / flight.airspeed_m_s;
    u.solve_steady(&flow, dt).unwrap();
    let lin = LinearUvlm::about(&u, &flow, dt).unwrap();
    let full = heave_system(&lin);
    let omegas: Vec<f64> = (0..=40)
        .map(|i| i as f64 / 40.0 * flight.airspeed_m_s / (0.5 * chord))
        .collect();
    let heave = |g: &DMatrix<Complex<f64>>, w: f64, row: usize| {
        g[(row, 0)] + g[(row, 1)] * Complex::new(0.0, w)
    };
    let g_full: Vec<_> = omegas
        .iter()
        .map(|&w| frequency_response(&full, w))
        .collect();
    let peak: Vec<f64> = (0..2)
        .map(|r| {
            omegas
                .iter()
                .zip(&g_full)
                .map(|(&w, g)| heave(g, w, r).norm())
                .fold(0.0, f64::max)
        })
        .collect();
    for order in [20, 40, 60] {
        let t0 = std::time::Instant::now();
        let (rom, hsv) = full.balanced_truncation(order).unwrap();
        let secs = t0.elapsed().as_secs_f64();
        let mut err = [0.0f64; 2];
        for (&w, g) in omegas.iter().zip(&g_full) {
            let gr = frequency_response(&rom, w);
            for r in 0..2 {
                err[r] = err[r].max((heave(&gr, w, r) - heave(g, w, r)).norm() / peak[r]);
            }
        }
        println!(
            "goland heave, order {order} of {}: error Fx {:.2e}, Fz {:.2e} over k ≤ 1; \
             {} Hankel values; reduction {secs:.1} s",
            full.a.nrows(),
            err[0],
            err[1],
            hsv.len()
        );
    }
}

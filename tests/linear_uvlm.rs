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
use nalgebra::{DMatrix, DVector, Vector3};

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
    let cbd = &lin.c * &lin.b + &lin.d;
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
    for (name, full, fd) in [("B", &lin.b, &b_fd), ("C B + D", &cbd, &cbd_fd)] {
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

/// Total lift (force z in a) of an output vector.
fn lift_z(y: &DVector<f64>) -> f64 {
    y.iter().skip(2).step_by(3).sum()
}

/// The input of a uniform vertical velocity `w` of the air at every vertex.
fn uniform_external_z(lin: &LinearUvlm, w: f64) -> DVector<f64> {
    let l = &lin.layout;
    let mut u = DVector::zeros(l.input_count());
    for v in 0..l.vertices {
        u[l.external_velocity_input_offset() + 3 * v + 2] = w;
    }
    u
}

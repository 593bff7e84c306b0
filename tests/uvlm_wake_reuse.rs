//! The frozen wake's cached influence (`aero.wake_reuse`, `src/aero/wake_influence.rs`) against
//! the direct sum it replaces, the same configuration stepped side by side:
//! - a rigid wing in a steady stream, an impulsive start and a travelling gust (circulations
//!   change every step, the geometry does not): every ring row is computed once and the far
//!   rows come from the part computed a block of steps ahead; circulations and loads agree with
//!   the direct sum to 1e-12;
//! - a pitching, plunging body (the frozen wake is not carried rigidly, so blocks are renewed):
//!   still 1e-12;
//! - a bending, flapping wing (prescribed grid motion): with the default tolerance 0 the cache
//!   steps aside (the direct sum is taken while the collocation points move) and the result is
//!   the direct sum's; with `wake_reuse_tolerance` the far rows are reused and the loads' error
//!   against the direct sum stays within the tolerance's bound (the table is printed;
//!   `docs/verification.md`, Frozen-wake influence reuse).

mod common_uvlm;
use aeroplant::aero::{FlowState, Uvlm};
use aeroplant::parallel::Par;
use aeroplant::plant_io::{GustCommand, GustKind};
use common_uvlm::{config, rect_wing_toml, uvlm};
use nalgebra::Vector3;

fn pair(extra: &str, tolerance: f64) -> (Uvlm, Uvlm, aeroplant::config::Config) {
    let reuse = config(&rect_wing_toml(
        6.0,
        4,
        8,
        "uniform",
        &format!("{extra}\nwake_reuse = true\nwake_reuse_tolerance = {tolerance}"),
    ));
    let direct = config(&rect_wing_toml(
        6.0,
        4,
        8,
        "uniform",
        &format!("{extra}\nwake_reuse = false"),
    ));
    (uvlm(&reuse), uvlm(&direct), reuse)
}

/// Largest difference of circulations and of lift and induced drag, each relative to the
/// largest magnitude of the direct sum's.
#[derive(Debug, Default, Clone, Copy)]
struct Errors {
    gamma: f64,
    lift: f64,
    drag: f64,
}

impl Errors {
    fn update(&mut self, a: &Uvlm, b: &Uvlm) {
        let ga = a.circulation(0);
        let gb = b.circulation(0);
        let gmax = gb.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let dg = ga
            .iter()
            .zip(gb)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        self.gamma = self.gamma.max(dg / gmax);
        let (la, lb) = (a.surface_loads(0), b.surface_loads(0));
        self.lift = self
            .lift
            .max((la.lift_n - lb.lift_n).abs() / lb.lift_n.abs());
        self.drag = self.drag.max(
            (la.drag_induced_n - lb.drag_induced_n).abs() / lb.drag_induced_n.abs().max(1e-30),
        );
    }
}

#[test]
fn rigid_wing_reuses_one_matrix_and_agrees_with_the_direct_sum() {
    for horseshoe in [false, true] {
        let extra = format!(
            "wake_rows = 40\nwake_convection = \"frozen\"\nwake_horseshoe = {horseshoe}\nwake_core_radius_m = 0.01"
        );
        let (mut a, mut b, cfg) = pair(&extra, 0.0);
        let flight = cfg.flight.unwrap();
        let mut flow = FlowState::steady(&flight);
        flow.gust = GustCommand {
            kind: GustKind::OneMinusCosine,
            amplitude_m_s: 0.5,
            length_m: 4.0,
            front_x_m: 0.0,
        };
        let dt = 0.25 / flight.airspeed_m_s;
        let mut e = Errors::default();
        for n in 0..90 {
            flow.time_s = n as f64 * dt;
            a.step(&flow, dt, Par::seq()).unwrap();
            b.step(&flow, dt, Par::seq()).unwrap();
            e.update(&a, &b);
        }
        let stats = a.wake_reuse_stats().expect("reuse on");
        assert!(b.wake_reuse_stats().is_none());
        println!("rigid, horseshoe {horseshoe}: {e:?}, {stats:?}");
        assert!(e.gamma <= 1e-12, "{e:?}");
        assert!(e.lift <= 1e-12, "{e:?}");
        assert!(e.drag <= 1e-10, "{e:?}");
        // Each of the 40 ring rows was computed once, when it first appeared.
        assert_eq!(stats.renewed_blocks, 40, "{stats:?}");
        // Once the wake is full (40 steps) and a block ahead was computed from it, the far rows
        // come from the block computed ahead.
        assert!(stats.far_ahead >= 30, "{stats:?}");
    }
}

#[test]
fn a_steady_start_keeps_the_matrix_of_the_steady_wake() {
    let extra = "wake_rows = 40\nwake_convection = \"frozen\"\nwake_horseshoe = true";
    let (mut a, mut b, cfg) = pair(extra, 0.0);
    let flight = cfg.flight.unwrap();
    let flow = FlowState::steady(&flight);
    let dt = 0.25 / flight.airspeed_m_s;
    a.solve_steady(&flow, dt).unwrap();
    b.solve_steady(&flow, dt).unwrap();
    let mut e = Errors::default();
    for _ in 0..40 {
        a.step(&flow, dt, Par::seq()).unwrap();
        b.step(&flow, dt, Par::seq()).unwrap();
        e.update(&a, &b);
    }
    let stats = a.wake_reuse_stats().unwrap();
    println!("steady start: {e:?}, {stats:?}");
    assert!(e.gamma <= 1e-12 && e.lift <= 1e-12, "{e:?}");
    assert_eq!(stats.renewed_blocks, 40, "{stats:?}");
    assert!(stats.far_ahead >= 20, "{stats:?}");
}

#[test]
fn a_manoeuvring_body_renews_the_blocks_and_stays_exact() {
    let extra = "wake_rows = 30\nwake_convection = \"frozen\"\nwake_horseshoe = true";
    let (mut a, mut b, cfg) = pair(extra, 0.0);
    let flight = cfg.flight.unwrap();
    let mut flow = FlowState::steady(&flight);
    let dt = 0.25 / flight.airspeed_m_s;
    let mut e = Errors::default();
    for n in 0..60 {
        let t = n as f64 * dt;
        flow.time_s = t;
        flow.body_rate_a = Vector3::new(0.0, 0.2 * (3.0 * t).sin(), 0.0);
        flow.body_velocity_a = Vector3::new(0.0, 0.0, 0.5 * (2.0 * t).cos());
        a.step(&flow, dt, Par::seq()).unwrap();
        b.step(&flow, dt, Par::seq()).unwrap();
        e.update(&a, &b);
    }
    println!("manoeuvre: {e:?}, {:?}", a.wake_reuse_stats());
    assert!(
        e.gamma <= 1e-12 && e.lift <= 1e-12 && e.drag <= 1e-10,
        "{e:?}"
    );
}

/// Steps a bending, flapping wing (tip amplitude `amp_m`, first-bending shape, period 40 steps)
/// with the cache at `tolerance` and with the direct sum; returns the errors and the blocks
/// renewed per step.
fn flapping(tolerance: f64, amp_m: f64) -> (Errors, f64) {
    let extra = "wake_rows = 60\nwake_convection = \"frozen\"\nwake_horseshoe = true";
    let (mut a, mut b, cfg) = pair(extra, tolerance);
    let flight = cfg.flight.unwrap();
    let flow = FlowState::steady(&flight);
    let dt = 0.25 / flight.airspeed_m_s;
    a.solve_steady(&flow, dt).unwrap();
    b.solve_steady(&flow, dt).unwrap();
    let prepared = a.wake_reuse_stats().unwrap().renewed_blocks;
    let reference = a.reference_grid_a(0).to_vec();
    let half = 3.0;
    let mut grid = reference.clone();
    let mut vel = vec![Vector3::zeros(); grid.len()];
    let omega = 2.0 * std::f64::consts::PI / (40.0 * dt);
    let mut e = Errors::default();
    let steps = 120;
    for n in 0..steps {
        let t = (n + 1) as f64 * dt;
        for ((p, v), p0) in grid.iter_mut().zip(vel.iter_mut()).zip(&reference) {
            let eta = (p0.y / half).powi(2);
            p.z = p0.z + amp_m * eta * (omega * t).sin();
            v.z = amp_m * eta * omega * (omega * t).cos();
        }
        a.set_grid(0, &grid, &vel).unwrap();
        b.set_grid(0, &grid, &vel).unwrap();
        a.step(&flow, dt, Par::seq()).unwrap();
        b.step(&flow, dt, Par::seq()).unwrap();
        e.update(&a, &b);
    }
    let stats = a.wake_reuse_stats().unwrap();
    (e, (stats.renewed_blocks - prepared) as f64 / steps as f64)
}

#[test]
fn a_deforming_wing_is_exact_by_default_and_bounded_with_a_tolerance() {
    let (exact, renewed) = flapping(0.0, 0.1);
    println!("flapping, tolerance 0: {exact:?}, {renewed:.1} blocks renewed per step");
    assert!(exact.gamma <= 1e-12 && exact.lift <= 1e-12, "{exact:?}");
    println!("tolerance   blocks/step   circulation   lift        induced drag   (60 rows, tip amplitude 0.1 m = 1/30 of the half-span)");
    for tol in [1e-4, 1e-3, 1e-2, 3e-2] {
        let (e, renewed) = flapping(tol, 0.1);
        println!(
            "{tol:9.0e}   {renewed:11.1}   {:11.2e}   {:9.2e}   {:11.2e}",
            e.gamma, e.lift, e.drag
        );
        // The bound of the module docs: each block's relative error is at most ε, so the wake's
        // velocity is, and the loads (linear in it, and the wake's share of the normal-wash is
        // below one) are within ε relative to the largest circulation and lift.
        assert!(e.gamma <= tol && e.lift <= tol, "tolerance {tol}: {e:?}");
        if tol >= 1e-2 {
            assert!(renewed < 45.0, "tolerance {tol}: {renewed} blocks per step");
        }
    }
}

//! Nonlinear statics of a cantilever: linear tip deflection, the follower-moment circle and the
//! behaviour of a Newton solve that cannot converge.

use aeroplant::config;
use aeroplant::structure::{
    Beam, BeamError, BeamState, BodyMotion, NodalLoads, StaticOptions, StaticSolver,
};
use nalgebra::Vector3;
use std::f64::consts::PI;

#[path = "common/configs.rs"]
mod configs;
use configs::{Section, Straight};

const LENGTH_M: f64 = 10.0;
const EI_N_M2: f64 = 1.0e6;

/// The cantilever's section: EI flap `EI_N_M2`, stiff in everything else.
fn section() -> Section {
    Section {
        ea_n: 1.0e10,
        ga_edge_n: 1.0e10,
        ga_flap_n: 1.0e10,
        gj_n_m2: 1.0e6,
        ei_flap_n_m2: EI_N_M2,
        ei_edge_n_m2: 4.0e6,
        mass_per_length_kg_m: 1.0,
        inertia_torsion_kg_m: 0.1,
        inertia_flap_kg_m: 0.01,
        inertia_edge_kg_m: 0.09,
        ..Section::patil()
    }
}

/// A straight cantilever along +x of a, clamped at "root", with `extra` appended to `[structure]`.
fn cantilever(elements: usize, extra: &str) -> String {
    let member = Straight::cantilever(elements, [LENGTH_M, 0.0, 0.0], [0.0, 1.0, 0.0]);
    format!(
        "{}{}{}{extra}",
        configs::structure(&["root"]),
        section().toml(),
        member.toml()
    )
}

fn solve(text: &str) -> Result<(Beam, BeamState, usize), BeamError> {
    let cfg = config::from_str(text, "test").expect("valid config");
    let beam = Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam");
    let mut state = BeamState::undeformed(&beam);
    let mut solver = StaticSolver::new(&beam, beam.static_solver_config().into());
    let report = solver.solve(
        &beam,
        &mut state,
        &NodalLoads::zeros(beam.node_count()),
        &BodyMotion::default(),
    )?;
    Ok((beam, state, report.iterations))
}

/// Small tip load P on a cantilever: tip deflection P L³ / (3 EI) (docs/verification.md, "Structures references";
/// Euler–Bernoulli theory). Within 0.5%: the 2-noded one-point element adds a relative error of
/// about 1/(4 N²) (0.06% at N = 20) and the shear flexibility is 1e-5 of the bending one.
#[test]
fn small_tip_load_matches_linear_theory() {
    let p_n = 10.0;
    let load = configs::load("tip", [0.0, 0.0, p_n], [0.0; 3], false);
    let (beam, state, _) = solve(&cantilever(20, &load)).expect("converges");
    let tip = beam.node_index("tip").expect("tip");
    let expected = p_n * LENGTH_M.powi(3) / (3.0 * EI_N_M2);
    let got = state.displacement_a(tip).z;
    let rel = (got - expected).abs() / expected;
    println!(
        "tip deflection {got:.6e} m, linear theory {expected:.6e} m, error {:.3}%",
        rel * 100.0
    );
    assert!(rel < 0.005, "tip deflection {got} vs {expected}");
}

/// Tip follower moment M = 2π EI / L rolls the cantilever into a full circle and its tip returns
/// to the root (docs/verification.md, "Structures references"). Within 1% of L: the uniform-curvature element
/// represents a constant curvature exactly, so only the load stepping's convergence matters.
#[test]
fn tip_follower_moment_rolls_a_full_circle() {
    let moment = 2.0 * PI * EI_N_M2 / LENGTH_M;
    // Bending about local y (flap): moment along y of the section, follower.
    let load = format!(
        "{}\n[structure.static_solver]\nload_steps = 20\n",
        configs::load("tip", [0.0; 3], [0.0, moment, 0.0], true)
    );
    let (beam, state, iterations) = solve(&cantilever(40, &load)).expect("converges");
    let tip = beam.node_index("tip").expect("tip");
    let gap = state.position_a(tip).norm();
    // Halfway along, the beam is at the top of the circle: diameter L/π.
    let mid = beam.member_nodes(0)[20];
    let height = state.position_a(mid).norm();
    println!(
        "tip {:?} m from the root ({:.3}% of L), mid-node {height:.4} m from the root (L/π = {:.4}), {iterations} iterations",
        state.position_a(tip).as_slice(),
        gap / LENGTH_M * 100.0,
        LENGTH_M / PI
    );
    assert!(gap < 0.01 * LENGTH_M, "tip {gap} m from the root");
    assert!((height - LENGTH_M / PI).abs() < 0.01 * LENGTH_M / PI);
    // The tip section has turned through a full turn: back to its initial orientation.
    let c = state.c_a_from_b(tip);
    assert!((c - beam.reference_rotation(tip)).abs().max() < 0.02);
}

/// A Newton solve that cannot converge (one load step, two iterations, a large load) returns
/// `NotConverged` with its iteration count and residual norm, and leaves the state untouched.
#[test]
fn non_convergence_is_an_error_not_a_panic_or_hang() {
    let load = format!(
        "{}\n[structure.static_solver]\nload_steps = 1\nmax_iterations = 2\n",
        configs::load("tip", [0.0, 0.0, 1.0e6], [0.0; 3], true)
    );
    let cfg = config::from_str(&cantilever(10, &load), "test").expect("valid config");
    let beam = Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam");
    let mut state = BeamState::undeformed(&beam);
    let options: StaticOptions = beam.static_solver_config().into();
    let mut solver = StaticSolver::new(&beam, options);
    let err = solver
        .solve(
            &beam,
            &mut state,
            &NodalLoads::zeros(beam.node_count()),
            &BodyMotion::default(),
        )
        .expect_err("must not converge");
    match err {
        BeamError::NotConverged {
            iterations,
            residual_norm,
            ..
        } => {
            assert_eq!(iterations, 2);
            assert!(residual_norm > 0.0 && residual_norm.is_finite());
            println!("{err}");
        }
        other => panic!("unexpected error {other}"),
    }
    assert_eq!(state, BeamState::undeformed(&beam));
}

/// Issue 18, bug 9: a solve that fails in a later load increment reports that increment's own
/// Newton iterations (at most `max_iterations`, which the docs define per increment), and the
/// total over the increments apart.
#[test]
fn bug9_non_convergence_reports_the_increments_own_iterations() {
    // Converges in the first increment and fails in the second.
    let p = 1.3e5;
    let load = format!(
        "{}\n[structure.static_solver]\nload_steps = 3\nmax_iterations = 6\n",
        configs::load("tip", [0.0, 0.0, p], [0.0; 3], true)
    );
    let err = solve(&cantilever(10, &load)).expect_err("must not converge");
    println!("{err}");
    let BeamError::NotConverged {
        iterations,
        total_iterations,
        max_iterations,
        load_fraction,
        ..
    } = err
    else {
        panic!("unexpected error {err}");
    };
    assert_eq!(max_iterations, 6);
    assert!(iterations <= max_iterations, "{err}");
    assert!(
        load_fraction > 0.1,
        "fails after the first increment: {err}"
    );
    assert!(total_iterations > iterations, "{err}");
    assert!(err.to_string().contains("in this increment"), "{err}");
}

/// A quarter-circle cantilever (radius R, in the xy plane, given as an `arc`) under a small tip
/// load P normal to its plane: tip deflection P R³ [π/(4 EI) + (3π/4 − 2)/GJ] (Castigliano with
/// bending moment P R sin θ and torque P R (1 − cos θ); Roark's Formulas, curved beams loaded
/// normal to their plane). Within 1%: the arc is a polygon of 32 straight elements. The section
/// y axis stays in the plane (`[1, 1, 0]` is never tangent to this quarter), so the load bends the
/// arc in flap (z out of the plane).
#[test]
fn quarter_circle_arc_under_out_of_plane_tip_load() {
    let (radius_m, ei, gj, p_n): (f64, f64, f64, f64) = (5.0, 2.0e6, 1.0e6, 10.0);
    let arc_section = Section {
        gj_n_m2: gj,
        ei_flap_n_m2: ei,
        ei_edge_n_m2: 1.0e8,
        ..section()
    };
    let arc = format!(
        r#"[[structure.members]]
name = "arc"
section = "s"
start_node = "root"
end_node = "tip"
elements = 32
section_y_axis = [1.0, 1.0, 0.0]
arc = {{ start_m = [{radius_m}, 0.0, 0.0], centre_m = [0.0, 0.0, 0.0], axis = [0.0, 0.0, 1.0], angle_deg = 90.0 }}
"#
    );
    let text = format!(
        "{}{}{arc}{}",
        configs::structure(&["root"]),
        arc_section.toml(),
        configs::load("tip", [0.0, 0.0, p_n], [0.0; 3], false)
    );
    let (beam, state, _) = solve(&text).expect("converges");
    let tip = beam.node_index("tip").expect("tip");
    assert!((beam.reference_position_a(tip) - Vector3::new(0.0, radius_m, 0.0)).norm() < 1e-12);
    let expected = p_n * radius_m.powi(3) * (PI / (4.0 * ei) + (3.0 * PI / 4.0 - 2.0) / gj);
    let got = state.displacement_a(tip).z;
    println!("arc tip deflection {got:.6e} m, Castigliano {expected:.6e} m");
    assert!(
        (got - expected).abs() < 0.01 * expected,
        "{got} vs {expected}"
    );
}

//! Linear models (issue 15): the linearised beam and the coupled discrete system against the
//! nonlinear steps they linearise, and their eigenvalues against the reference flutter results
//! of `docs/verification.md` ("Linear models").

use aeroplant::config;
use aeroplant::structure::linear::{deviation, perturbed, LinearBeam};
use aeroplant::structure::{
    modes, Beam, BeamState, BodyMotion, Newmark, NewmarkOptions, NodalLoads, StaticOptions,
    StaticSolver,
};
use nalgebra::{DMatrix, Vector3};
use std::path::Path;

fn config_path(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config").join(name)
}

fn goland_beam() -> Beam {
    let cfg = config::load(&config_path("goland.toml")).expect("valid config");
    Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam")
}

/// Largest entry of `a − b` over the largest entry of `b`.
fn relative_error(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).amax() / b.amax()
}

/// The Goland beam bent by a dead tip force (0.8 m of tip deflection: geometric stiffness
/// matters) and twisted by a tip moment, under gravity (the weight with its mass-axis offset
/// adds load stiffness): the static equilibrium, its loads and body motion.
fn bent_goland() -> (Beam, BeamState, NodalLoads, BodyMotion) {
    let beam = goland_beam();
    let tip = beam.node_index("tip").expect("tip");
    let mut loads = NodalLoads::zeros(beam.node_count());
    loads.force_a[tip] = Vector3::new(0.0, 0.0, 1.0e5);
    loads.moment_a[tip] = Vector3::new(0.0, 2.0e4, 0.0);
    let body = BodyMotion::at_rest(Vector3::new(0.0, 0.0, -9.81));
    let mut state = BeamState::undeformed(&beam);
    let options = StaticOptions {
        load_steps: 4,
        max_iterations: 50,
        residual_tolerance: 1e-13,
        increment_tolerance: 1e-14,
    };
    StaticSolver::new(&beam, options)
        .solve(&beam, &mut state, &loads, &body)
        .expect("static solution");
    (beam, state, loads, body)
}

/// The linearised beam's Newmark step is the Jacobian of the nonlinear Newmark step
/// (`structure::Newmark::step`) about a deformed equilibrium: central differences of the
/// nonlinear step (±1e-5 in every position, rate and acceleration, ±1 N or N·m in every load,
/// Newton converged to corrections below 1e-14) against `A` and `B`. The difference's own
/// error is of the order of the step squared times the third derivative (below 1e-8 here), and
/// the nodal terms' central differences in the linear model are of the same order, so 1e-5 of
/// the largest entry is a real check of the matrices, the geometric and load stiffness
/// included.
#[test]
fn beam_step_matrices_match_finite_differences_of_the_nonlinear_step() {
    let (beam, eq, loads, body) = bent_goland();
    let dt = 0.01;
    let damping = 0.005;
    let lin = LinearBeam::about(&beam, &eq, &body).expect("linear beam");
    let disc = lin.discrete(dt, damping).expect("discrete beam");
    let n = beam.equation_count();
    let mut options = NewmarkOptions::new(dt, damping);
    options.residual_tolerance = 0.0;
    options.increment_tolerance = 1e-14;
    options.max_iterations = 60;
    options.tangent_refresh_ratio = 0.0;
    options.reuse_tangent_between_steps = false;
    let step = |state: &BeamState, extra: &NodalLoads| -> Vec<f64> {
        let mut s = state.clone();
        let mut nm = Newmark::new(&beam, options);
        nm.step(&beam, &mut s, extra, &body).expect("nonlinear step");
        let (q, v, a) = deviation(&beam, &eq, &s);
        q.iter().chain(v.iter()).chain(a.iter()).copied().collect()
    };
    let h = 1e-5;
    let mut a_fd = DMatrix::<f64>::zeros(3 * n, 3 * n);
    for j in 0..3 * n {
        let col = |sign: f64| {
            let mut x = vec![0.0; 3 * n];
            x[j] = sign * h;
            let s = perturbed(&beam, &eq, &x[..n], &x[n..2 * n], &x[2 * n..]);
            step(&s, &loads)
        };
        let (p, m) = (col(1.0), col(-1.0));
        for i in 0..3 * n {
            a_fd[(i, j)] = (p[i] - m[i]) / (2.0 * h);
        }
    }
    let err_a = relative_error(&disc.a, &a_fd);
    let hf = 1.0;
    let mut b_fd = DMatrix::<f64>::zeros(3 * n, n);
    for node in 0..beam.node_count() {
        let Some(e) = beam.equation_of_node(node) else {
            continue;
        };
        for k in 0..6 {
            let col = |sign: f64| {
                let mut l = loads.clone();
                if k < 3 {
                    l.force_a[node][k] += sign * hf;
                } else {
                    l.moment_a[node][k - 3] += sign * hf;
                }
                step(&eq, &l)
            };
            let (p, m) = (col(1.0), col(-1.0));
            for i in 0..3 * n {
                b_fd[(i, e + k)] = (p[i] - m[i]) / (2.0 * hf);
            }
        }
    }
    let err_b = relative_error(&disc.b, &b_fd);
    println!("beam step Jacobian: relative error A {err_a:.2e}, B {err_b:.2e}");
    assert!(err_a < 1e-5, "A: relative error {err_a:e}");
    assert!(err_b < 1e-5, "B: relative error {err_b:e}");
}

/// About the undeformed, unloaded Goland beam (symmetric stiffness, no load stiffness) the
/// linear model's natural frequencies are those of `aeroplant modes` (`structure::modes`),
/// and the discrete Newmark step's eigenvalues carry them as the trapezoidal rule does:
/// `|z| = 1` and `arg z = 2 atan(ω Δt / 2)` (its period elongation) for zero numerical damping.
/// The modal projection on the first four modes keeps their frequencies. Tolerance 1e-6
/// relative: the two computations differ only in the round-off of the eigensolvers (the
/// Newmark step's acceleration states add a defective zero eigenvalue, which costs the
/// non-symmetric solver some digits) and the symmetrisation of the stiffness in `modes`.
#[test]
fn beam_linear_modes_are_the_vibration_modes() {
    let beam = goland_beam();
    let state = BeamState::undeformed(&beam);
    let reference = modes::compute(&beam, &state, 6).expect("modes");
    let lin = LinearBeam::about(&beam, &state, &BodyMotion::default()).expect("linear beam");
    let w = lin.natural_frequencies_rad_s().expect("frequencies");
    for (m, wl) in reference.iter().zip(&w) {
        let e = (wl - m.frequency_rad_s).abs() / m.frequency_rad_s;
        assert!(
            e < 1e-6,
            "{wl} rad/s against {} rad/s",
            m.frequency_rad_s
        );
    }
    let dt = 0.002;
    let projected = lin.project(&beam, &reference[..4]);
    let disc = projected.discrete(dt, 0.0).expect("discrete");
    let mut args: Vec<f64> = disc
        .a
        .complex_eigenvalues()
        .iter()
        .filter(|z| z.im > 1e-9)
        .map(|z| {
            assert!((z.norm() - 1.0).abs() < 1e-6, "|z| = {}", z.norm());
            z.arg()
        })
        .collect();
    args.sort_by(f64::total_cmp);
    assert_eq!(args.len(), 4);
    for (m, arg) in reference.iter().zip(&args) {
        let expected = 2.0 * (m.frequency_rad_s * dt / 2.0).atan();
        assert!(
            ((arg - expected) / expected).abs() < 1e-6,
            "{arg} against {expected}"
        );
    }
}

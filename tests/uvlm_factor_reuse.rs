//! Reusing the influence matrix's LU factors across steps (`aero.reuse_factors`, see
//! `aeroplant::aero::non_penetration::Solver`): the coupled HALE wing flying through a gust
//! with a plunge and an aileron input, so that the geometry changes every step, gives the same
//! response as refactorising at every step, to the refinement tolerance.
//!
//! Reference: the same run with `aero.reuse_factors=false` (a fresh LU of the current matrix at
//! every step, as before the reuse existed). The refinement stops at a relative residual of
//! 1e-11, so the circulations, loads and deflections may differ only at that level amplified by
//! the conditioning of the system and 60 steps of dynamics; 1e-7 relative is the bound asserted.

use aeroplant::config;
use aeroplant::coupling::plant::CoupledPlant;
use aeroplant::plant_io::{GustCommand, GustKind, Plant, PlantInputs, PlantOutputs, StepContext};
use std::path::Path;

fn plant(reuse: bool) -> CoupledPlant {
    let o: Vec<String> = [
        "aero.surfaces.0.chordwise_panels=4",
        "aero.surfaces.0.spanwise_panels=12",
        "aero.wake_rows=30",
        "structure.members.0.elements=8",
        "structure.members.1.elements=8",
        "coupling.motion.kind=\"plunge\"",
        "coupling.motion.frequency_rad_s=5.0",
        "coupling.motion.plunge_amplitude_m=0.3",
        &format!("aero.reuse_factors={reuse}"),
    ]
    .map(String::from)
    .to_vec();
    let cfg = config::load_with_overrides(
        Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/hale-wing.toml"
        )),
        &o,
    )
    .expect("config");
    aeroplant::coupling::build(&cfg).expect("plant")
}

fn run(p: &mut CoupledPlant, steps: u64) -> Vec<PlantOutputs> {
    let mut out = PlantOutputs::default();
    (1..=steps)
        .map(|n| {
            let mut i = PlantInputs::default();
            i.control_deflection_rad[0] = 0.05 * (n as f64 * 0.2).sin();
            i.gust = GustCommand {
                kind: GustKind::OneMinusCosine,
                amplitude_m_s: 2.0,
                length_m: 10.0,
                front_x_m: -2.0,
            };
            p.step(&i, &mut out, StepContext::default()).expect("step");
            out
        })
        .collect()
}

#[test]
fn refining_on_old_factors_matches_refactorising_every_step() {
    let steps = 60;
    let mut fresh = plant(false);
    let mut reused = plant(true);
    let a = run(&mut fresh, steps);
    let b = run(&mut reused, steps);
    let fs = fresh.uvlm().solver_stats();
    let rs = reused.uvlm().solver_stats();
    // The reference refactorises at every step; the reuse run must actually have reused.
    assert!(fs.factorisations >= steps, "reference: {fs:?}");
    assert_eq!(fs.refined_solves, 0, "reference: {fs:?}");
    assert!(
        rs.refined_solves >= steps / 2 && rs.factorisations < steps / 2,
        "reuse run: {rs:?}"
    );
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(&b) {
        let s = &x.surfaces[0];
        let t = &y.surfaces[0];
        let pairs = [
            (s.cl, t.cl),
            (s.cm, t.cm),
            (s.tip_displacement_m[2], t.tip_displacement_m[2]),
        ];
        for (u, v) in pairs {
            worst = worst.max((u - v).abs() / u.abs().max(1e-3));
        }
    }
    assert!(worst < 1e-7, "largest relative difference {worst:e}");
    let ga = fresh.uvlm().circulation(0);
    let gb = reused.uvlm().circulation(0);
    let scale = ga.iter().fold(0.0f64, |m, g| m.max(g.abs()));
    let dg = ga
        .iter()
        .zip(gb)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    assert!(
        dg <= 1e-8 * scale,
        "circulation differs by {dg:e} of {scale:e}"
    );
    println!(
        "fresh {fs:?}\nreused {rs:?}\nworst relative output difference {worst:e}, circulation {:e}",
        dg / scale
    );
}

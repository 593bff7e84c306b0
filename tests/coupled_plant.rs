//! The coupled plant as a library API (issue 4): deterministic, snapshot and restore, no
//! allocation in `step`, strong coupling consistent with loose coupling, and mirror symmetry of
//! two wing halves (a regression: the lattice once hung on the wrong section frame at the root
//! node shared by the halves).

use aeroplant::config::{self, Config};
use aeroplant::coupling::plant::CoupledPlant;
use aeroplant::plant_io::{GustCommand, GustKind, Plant, PlantInputs, PlantOutputs, StepContext};
use std::path::Path;

/// Patil's wing on a small lattice, with a plunge, so every part of the step works.
fn small_wing(extra: &[&str]) -> Config {
    let mut o: Vec<String> = [
        "aero.surfaces.0.chordwise_panels=4",
        "aero.surfaces.0.spanwise_panels=8",
        "aero.wake_rows=20",
        "structure.members.0.elements=8",
        "structure.members.1.elements=8",
        "coupling.motion.kind=\"plunge\"",
        "coupling.motion.frequency_rad_s=5.0",
        "coupling.motion.plunge_amplitude_m=0.3",
    ]
    .map(String::from)
    .to_vec();
    o.extend(extra.iter().map(|s| s.to_string()));
    config::load_with_overrides(Path::new("config/hale-wing.toml"), &o).unwrap()
}

fn inputs(step: u64) -> PlantInputs {
    let mut i = PlantInputs::default();
    i.control_deflection_rad[0] = 0.02 * (step as f64 * 0.3).sin();
    i.gust = GustCommand {
        kind: GustKind::OneMinusCosine,
        amplitude_m_s: 1.0,
        length_m: 10.0,
        front_x_m: -5.0,
    };
    i
}

fn run(plant: &mut CoupledPlant, steps: u64) -> Vec<PlantOutputs> {
    let mut out = PlantOutputs::default();
    (0..steps)
        .map(|_| {
            let n = plant.step_index() + 1;
            plant
                .step(&inputs(n), &mut out, StepContext::default())
                .unwrap();
            out
        })
        .collect()
}

fn bits(o: &PlantOutputs) -> Vec<u64> {
    let mut v = vec![o.step, o.time_s.to_bits()];
    for s in &o.surfaces[..o.surface_count] {
        v.extend([s.cl, s.cd_induced, s.cm, s.lift_n].map(f64::to_bits));
        v.extend(s.tip_displacement_m.map(f64::to_bits));
    }
    for k in 0..o.node_count {
        v.extend(o.node_displacement_m[k].map(f64::to_bits));
        v.extend(o.node_rotation_rad[k].map(f64::to_bits));
    }
    v
}

#[test]
fn same_config_and_inputs_give_bit_identical_runs() {
    let cfg = small_wing(&[]);
    let mut a = aeroplant::coupling::build(&cfg).unwrap();
    let mut b = aeroplant::coupling::build(&cfg).unwrap();
    let ra = run(&mut a, 25);
    let rb = run(&mut b, 25);
    assert!(ra.iter().zip(&rb).all(|(x, y)| bits(x) == bits(y)));
    // The run did something: the gust and the plunge moved the tip.
    let tips: Vec<f64> = ra
        .iter()
        .map(|o| o.surfaces[0].tip_displacement_m[2])
        .collect();
    assert!(tips.iter().any(|t| (t - tips[0]).abs() > 1e-3));
}

#[test]
fn a_restored_snapshot_continues_identically() {
    let cfg = small_wing(&[]);
    let mut plant = aeroplant::coupling::build(&cfg).unwrap();
    run(&mut plant, 10);
    let snap = plant.snapshot();
    let first = run(&mut plant, 15);
    plant.restore(&snap);
    assert_eq!(plant.step_index(), 10);
    let again = run(&mut plant, 15);
    assert!(first.iter().zip(&again).all(|(x, y)| bits(x) == bits(y)));
}

/// Strong coupling (sub-iterations with relaxation and a tolerance) converges: the tip history
/// with 8 sub-iterations is much closer to the one with 4 than the loosely coupled history is
/// (the staggered scheme lags the loads by one step, a first-order error in dt).
#[test]
fn strong_coupling_sub_iterations_converge() {
    let tip = |extra: &[&str]| -> Vec<f64> {
        let mut p = aeroplant::coupling::build(&small_wing(extra)).unwrap();
        run(&mut p, 40)
            .iter()
            .map(|o| o.surfaces[0].tip_displacement_m[2])
            .collect()
    };
    let loose = tip(&[]);
    let s4 = tip(&[
        "coupling.sub_iterations=4",
        "coupling.relaxation=1.0",
        "coupling.tolerance=1e-12",
    ]);
    let s8 = tip(&[
        "coupling.sub_iterations=8",
        "coupling.relaxation=1.0",
        "coupling.tolerance=1e-12",
    ]);
    let diff = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let (d_loose, d_strong) = (diff(&loose, &s4), diff(&s4, &s8));
    eprintln!("loose vs 4 sub-iterations {d_loose:.3e} m; 4 vs 8: {d_strong:.3e} m");
    assert!(d_loose > 0.0);
    assert!(d_strong < 0.1 * d_loose);
}

/// Two wing halves under a symmetric lattice that does not line up with the beam nodes (32
/// panels on 16 elements per half) stay mirror images.
#[test]
fn wing_halves_stay_mirror_images() {
    let cfg = config::load_with_overrides(
        Path::new("config/hale-wing.toml"),
        &[
            "flight.gravity_m_s2=0".into(),
            "aero.surfaces.0.chordwise_panels=4".into(),
        ],
    )
    .unwrap();
    let mut plant = CoupledPlant::new(&cfg).unwrap();
    plant.solve_static().unwrap();
    let (beam, st) = plant.beam().unwrap();
    let right = st.displacement_a(*beam.member_nodes(0).last().unwrap());
    let left = st.displacement_a(*beam.member_nodes(1).last().unwrap());
    eprintln!("right {right:?} left {left:?}");
    assert!(
        right.z > 1.0,
        "the soft wing bends up by metres at 2 deg and 25 m/s"
    );
    assert!(
        (right.x - left.x).abs() < 1e-9
            && (right.y + left.y).abs() < 1e-9
            && (right.z - left.z).abs() < 1e-9
    );
}

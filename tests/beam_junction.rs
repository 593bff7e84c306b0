//! Members joined at nodes: a wing, a fuselage and a tail, loads passing through the junctions.

use aeroplant::config;
use aeroplant::structure::{modes, Beam, BeamState, BodyMotion, NodalLoads, StaticSolver};
use nalgebra::Vector3;

#[path = "common/configs.rs"]
mod configs;
use configs::{Section, Straight};

/// The wing (Patil's section, flap and chordwise rotary inertia 1e-4 and 0.1 kg·m), a light
/// fuselage and a light tail, stiff in bending and torsion.
fn sections() -> String {
    let wing = Section {
        name: "wing",
        inertia_flap_kg_m: 1.0e-4,
        inertia_edge_kg_m: 0.1,
        ..Section::patil()
    };
    let fuselage = Section {
        name: "fuselage",
        gj_n_m2: 1.0e6,
        ei_flap_n_m2: 1.0e6,
        ei_edge_n_m2: 1.0e6,
        mass_per_length_kg_m: 0.1,
        inertia_torsion_kg_m: 0.01,
        inertia_flap_kg_m: 0.005,
        inertia_edge_kg_m: 0.005,
        ..Section::patil()
    };
    let tail = Section {
        name: "tail",
        mass_per_length_kg_m: 0.08,
        inertia_flap_kg_m: 1.0e-4,
        inertia_edge_kg_m: 0.01,
        ..fuselage.clone()
    };
    [wing, fuselage, tail].iter().map(Section::toml).collect()
}

/// Two 16 m wing halves from "root", a 10 m fuselage aft to "tail" and two 2.5 m tail halves
/// from there. Each half's section y axis points along ∓x so that its flap axis points up.
fn members() -> String {
    let wing = |name, tip, y_axis_x: f64, span_m: f64| Straight {
        name,
        section: "wing",
        end_node: tip,
        ..Straight::cantilever(16, [0.0, span_m, 0.0], [y_axis_x, 0.0, 0.0])
    };
    let tail = |name, tip, y_axis_x: f64, span_m: f64| Straight {
        name,
        section: "tail",
        start_node: "tail",
        end_node: tip,
        from_m: [10.0, 0.0, 0.0],
        ..Straight::cantilever(8, [10.0, span_m, 0.0], [y_axis_x, 0.0, 0.0])
    };
    let fuselage = Straight {
        name: "fuselage",
        section: "fuselage",
        end_node: "tail",
        ..Straight::cantilever(20, [10.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    };
    [
        wing("right_wing", "right_tip", -1.0, 16.0),
        wing("left_wing", "left_tip", 1.0, -16.0),
        fuselage,
        tail("right_tail", "right_tail_tip", -1.0, 2.5),
        tail("left_tail", "left_tail_tip", 1.0, -2.5),
    ]
    .iter()
    .map(Straight::toml)
    .collect()
}

fn aircraft() -> Beam {
    let text = format!(
        "{}{}{}",
        configs::structure(&["root"]),
        sections(),
        members()
    );
    let cfg = config::from_str(&text, "test").expect("config");
    Beam::from_config(cfg.structure.as_ref().expect("structure")).expect("beam")
}

/// Under gravity, with the aircraft held at the wing root, the fuselage is a cantilever carrying
/// its own weight w and the tail's weight P at its end, passed through the tail junction:
/// deflection P L³/(3 EI) + w L⁴/(8 EI) (Euler–Bernoulli, small deflection). Within 0.5%. The two
/// wing tips and the two tail tips sag alike (mirror symmetry through the junctions).
#[test]
fn weight_of_the_tail_passes_through_the_junction() {
    let beam = aircraft();
    assert_eq!(beam.member_count(), 5);
    assert_eq!(beam.node_count(), 1 + 16 + 16 + 20 + 8 + 8);
    let g = 9.81;
    let mut state = BeamState::undeformed(&beam);
    StaticSolver::new(&beam, Default::default())
        .solve(
            &beam,
            &mut state,
            &NodalLoads::zeros(beam.node_count()),
            &BodyMotion::at_rest(Vector3::new(0.0, 0.0, -g)),
        )
        .expect("static");
    let node = |name: &str| beam.node_index(name).expect("node");
    let (l, ei) = (10.0f64, 1.0e6);
    let p = 0.08 * 5.0 * g;
    let w = 0.1 * g;
    let expected = -(p * l.powi(3) / (3.0 * ei) + w * l.powi(4) / (8.0 * ei));
    let got = state.displacement_a(node("tail")).z;
    println!("tail node sag {got:.6e} m vs {expected:.6e} m");
    assert!((got - expected).abs() < 0.005 * expected.abs());
    let (r, lt) = (
        state.displacement_a(node("right_tip")),
        state.displacement_a(node("left_tip")),
    );
    assert!((r.z - lt.z).abs() < 1e-9 && (r.y + lt.y).abs() < 1e-9 && r.z < -1.0);
    let (rt, ltt) = (
        state.displacement_a(node("right_tail_tip")),
        state.displacement_a(node("left_tail_tip")),
    );
    assert!((rt.z - ltt.z).abs() < 1e-9);
    // Member nodes run from each member's start to its end, through the shared junctions.
    let fus = beam.member_index("fuselage").expect("fuselage");
    assert_eq!(beam.member_nodes(fus)[0], node("root"));
    assert_eq!(*beam.member_nodes(fus).last().expect("nodes"), node("tail"));
    let tail = beam.member_index("right_tail").expect("tail");
    assert_eq!(beam.member_nodes(tail)[0], node("tail"));
}

/// The joined structure's modes come as mirror pairs of the wings; the HALE wing's first flap
/// (docs/verification.md, "Patil's HALE wing": 2.243 rad/s) stays within 1% with the light fuselage and tail attached at the
/// clamped root (they do not load the wings).
#[test]
fn joined_structure_has_the_wing_flap_mode() {
    let beam = aircraft();
    let m = modes::compute(&beam, &BeamState::undeformed(&beam), 2).expect("modes");
    println!("{:.4} {:.4}", m[0].frequency_rad_s, m[1].frequency_rad_s);
    assert!((m[0].frequency_rad_s - 2.243).abs() < 0.01 * 2.243);
    assert!((m[1].frequency_rad_s - m[0].frequency_rad_s).abs() < 1e-3 * m[0].frequency_rad_s);
}

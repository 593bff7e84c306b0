//! Members joined at nodes: a wing, a fuselage and a tail, loads passing through the junctions.

use aeroplant::config;
use aeroplant::structure::{modes, Beam, BeamState, BodyMotion, NodalLoads, StaticSolver};
use nalgebra::Vector3;

const SECTIONS: &str = r#"
[[structure.sections]]
name = "wing"
ea_n = 1.0e9
ga_edge_n = 1.0e9
ga_flap_n = 1.0e9
gj_n_m2 = 1.0e4
ei_flap_n_m2 = 2.0e4
ei_edge_n_m2 = 4.0e6
mass_per_length_kg_m = 0.75
inertia_torsion_kg_m = 0.1
inertia_flap_kg_m = 1.0e-4
inertia_edge_kg_m = 0.1
mass_axis_offset_m = [0.0, 0.0]

[[structure.sections]]
name = "fuselage"
ea_n = 1.0e9
ga_edge_n = 1.0e9
ga_flap_n = 1.0e9
gj_n_m2 = 1.0e6
ei_flap_n_m2 = 1.0e6
ei_edge_n_m2 = 1.0e6
mass_per_length_kg_m = 0.1
inertia_torsion_kg_m = 0.01
inertia_flap_kg_m = 0.005
inertia_edge_kg_m = 0.005
mass_axis_offset_m = [0.0, 0.0]

[[structure.sections]]
name = "tail"
ea_n = 1.0e9
ga_edge_n = 1.0e9
ga_flap_n = 1.0e9
gj_n_m2 = 1.0e6
ei_flap_n_m2 = 1.0e6
ei_edge_n_m2 = 1.0e6
mass_per_length_kg_m = 0.08
inertia_torsion_kg_m = 0.01
inertia_flap_kg_m = 1.0e-4
inertia_edge_kg_m = 0.01
mass_axis_offset_m = [0.0, 0.0]
"#;

const MEMBERS: &str = r#"
[[structure.members]]
name = "right_wing"
section = "wing"
start_node = "root"
end_node = "right_tip"
elements = 16
section_y_axis = [-1.0, 0.0, 0.0]
straight_m = [[0.0, 0.0, 0.0], [0.0, 16.0, 0.0]]

[[structure.members]]
name = "left_wing"
section = "wing"
start_node = "root"
end_node = "left_tip"
elements = 16
section_y_axis = [1.0, 0.0, 0.0]
straight_m = [[0.0, 0.0, 0.0], [0.0, -16.0, 0.0]]

[[structure.members]]
name = "fuselage"
section = "fuselage"
start_node = "root"
end_node = "tail"
elements = 20
section_y_axis = [0.0, 1.0, 0.0]
straight_m = [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]

[[structure.members]]
name = "right_tail"
section = "tail"
start_node = "tail"
end_node = "right_tail_tip"
elements = 8
section_y_axis = [-1.0, 0.0, 0.0]
straight_m = [[10.0, 0.0, 0.0], [10.0, 2.5, 0.0]]

[[structure.members]]
name = "left_tail"
section = "tail"
start_node = "tail"
end_node = "left_tail_tip"
elements = 8
section_y_axis = [1.0, 0.0, 0.0]
straight_m = [[10.0, 0.0, 0.0], [10.0, -2.5, 0.0]]
"#;

fn aircraft() -> Beam {
    let text = format!("[structure]\nclamped_nodes = [\"root\"]\n{SECTIONS}{MEMBERS}");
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
/// (REFERENCE.md, 2.243 rad/s) stays within 1% with the light fuselage and tail attached at the
/// clamped root (they do not load the wings).
#[test]
fn joined_structure_has_the_wing_flap_mode() {
    let beam = aircraft();
    let m = modes::compute(&beam, &BeamState::undeformed(&beam), 2).expect("modes");
    println!("{:.4} {:.4}", m[0].frequency_rad_s, m[1].frequency_rad_s);
    assert!((m[0].frequency_rad_s - 2.243).abs() < 0.01 * 2.243);
    assert!((m[1].frequency_rad_s - m[0].frequency_rad_s).abs() < 1e-3 * m[0].frequency_rad_s);
}

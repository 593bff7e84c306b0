//! `[structure]`: beam sections, members, junctions, clamps, lumped masses, applied loads and the
//! static solver's numerical knobs. Every key is documented in `config/README.md` (`[structure]`).
//!
//! Validation discretises the members (so that a zero-length element or a member attached to
//! nothing is a config error naming its key) and numbers the nodes globally: member by member in
//! the order written, each member's nodes from its start to its end, a named end already numbered
//! by an earlier member reused (that is how members are joined).

use super::geometry;
pub use super::geometry::{RawArc, RawMember};
use super::Violations;
use nalgebra::{Matrix3, Matrix6, Vector3};
use serde::Deserialize;

/// `[structure]` as written.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawStructure {
    /// Names of the nodes clamped (fixed in the body frame `a`); may be empty (free structure).
    pub clamped_nodes: Vec<String>,
    /// Named cross-sections.
    pub sections: Vec<RawSection>,
    /// Beam members.
    pub members: Vec<RawMember>,
    /// Lumped masses at nodes.
    #[serde(default)]
    pub lumped_masses: Vec<RawLumpedMass>,
    /// Applied loads at nodes.
    #[serde(default)]
    pub loads: Vec<RawLoad>,
    /// Static solver knobs (defaults documented on [`StaticSolverConfig`]).
    pub static_solver: Option<RawStaticSolver>,
}

/// `[[structure.sections]]`: either the full 6x6 matrices or the convenience keys (per matrix).
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawSection {
    pub name: String,
    /// Full 6x6 stiffness matrix relating (γx, γy, γz, κx, κy, κz) to (Nx, Ny, Nz, Mx, My, Mz):
    /// N, N·m and N·m² blocks.
    pub stiffness_matrix_si: Option<Vec<Vec<f64>>>,
    /// Axial stiffness EA, N.
    pub ea_n: Option<f64>,
    /// Shear stiffness along the section's local y (chordwise), N.
    pub ga_edge_n: Option<f64>,
    /// Shear stiffness along the section's local z (flap direction), N.
    pub ga_flap_n: Option<f64>,
    /// Torsional rigidity GJ (about local x), N·m².
    pub gj_n_m2: Option<f64>,
    /// Flap bending rigidity (curvature about local y, deflection along z), N·m².
    pub ei_flap_n_m2: Option<f64>,
    /// Edgewise bending rigidity (curvature about local z, deflection along y), N·m².
    pub ei_edge_n_m2: Option<f64>,
    /// Full 6x6 mass matrix per unit length about the reference line: kg/m, kg and kg·m blocks.
    pub mass_matrix_si: Option<Vec<Vec<f64>>>,
    /// Mass per unit length, kg/m.
    pub mass_per_length_kg_m: Option<f64>,
    /// Mass moment of inertia per unit length about local x through the reference line, kg·m.
    pub inertia_torsion_kg_m: Option<f64>,
    /// ... about local y through the reference line (rotary inertia of flap bending), kg·m.
    pub inertia_flap_kg_m: Option<f64>,
    /// ... about local z through the reference line (rotary inertia of edgewise bending), kg·m.
    pub inertia_edge_kg_m: Option<f64>,
    /// Offset (y, z) of the mass axis from the reference line in section axes, m.
    pub mass_axis_offset_m: Option<[f64; 2]>,
}

/// `[[structure.lumped_masses]]`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawLumpedMass {
    /// Named node (a member end) …
    pub node: Option<String>,
    /// … or global node index (exactly one of the two).
    pub node_index: Option<usize>,
    pub mass_kg: f64,
    /// Offset of the mass's centre from the node, a components (undeformed), m.
    pub offset_m: [f64; 3],
    /// Inertia tensor about the mass's own centre, a components (undeformed), kg·m².
    pub inertia_kg_m2: [[f64; 3]; 3],
}

/// `[[structure.loads]]`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawLoad {
    pub node: Option<String>,
    pub node_index: Option<usize>,
    /// Force, N: a components when dead, section (B) components when follower.
    pub force_n: [f64; 3],
    /// Moment about the node, N·m, same components as the force.
    pub moment_n_m: [f64; 3],
    /// `true`: the load turns with the section (follower); `false`: fixed in a (dead).
    pub follower: bool,
}

/// `[structure.static_solver]`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawStaticSolver {
    pub load_steps: Option<usize>,
    pub max_iterations: Option<usize>,
    pub residual_tolerance: Option<f64>,
    pub increment_tolerance: Option<f64>,
}

/// A validated cross-section: 6x6 stiffness and mass matrices per unit length in section axes
/// (x along the reference line, y chordwise, z flap direction), symmetric positive definite.
#[derive(Debug, Clone, PartialEq)]
pub struct SectionConfig {
    pub name: String,
    /// Relates (γ, κ) to (N, M), Eq. (2) of the paper.
    pub stiffness: Matrix6<f64>,
    /// Relates (V, Ω) to (linear, angular momentum) per unit length, Eq. (2) of the paper.
    pub mass: Matrix6<f64>,
}

/// A validated, discretised member.
#[derive(Debug, Clone, PartialEq)]
pub struct MemberConfig {
    pub name: String,
    /// Index into [`StructureConfig::sections`].
    pub section: usize,
    pub start_node: String,
    pub end_node: String,
    /// Undeformed node positions from start to end, a components, m.
    pub node_positions_a_m: Vec<Vector3<f64>>,
    /// Global node indices from start to end.
    pub nodes: Vec<usize>,
    /// Unit vector giving the sections' local y after projection normal to each element.
    pub section_y_axis: Vector3<f64>,
}

/// A validated lumped mass.
#[derive(Debug, Clone, PartialEq)]
pub struct LumpedMassConfig {
    pub node: usize,
    pub mass_kg: f64,
    pub offset_a_m: Vector3<f64>,
    pub inertia_a_kg_m2: Matrix3<f64>,
}

/// A validated applied load.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadConfig {
    pub node: usize,
    pub force_n: Vector3<f64>,
    pub moment_n_m: Vector3<f64>,
    pub follower: bool,
}

/// Static solver knobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticSolverConfig {
    /// Equal load increments (default 10).
    pub load_steps: usize,
    /// Newton iterations allowed per load step (default 50).
    pub max_iterations: usize,
    /// Residual norm relative to the load norm (default 1e-9).
    pub residual_tolerance: f64,
    /// Largest correction component, m or rad (default 1e-10).
    pub increment_tolerance: f64,
}

impl Default for StaticSolverConfig {
    fn default() -> Self {
        Self {
            load_steps: 10,
            max_iterations: 50,
            residual_tolerance: 1e-9,
            increment_tolerance: 1e-10,
        }
    }
}

/// Validated `[structure]`.
#[derive(Debug, Clone, PartialEq)]
pub struct StructureConfig {
    pub sections: Vec<SectionConfig>,
    pub members: Vec<MemberConfig>,
    /// Total number of nodes.
    pub node_count: usize,
    /// Named nodes (member ends) and their global indices, in numbering order.
    pub named_nodes: Vec<(String, usize)>,
    /// Global indices of the clamped nodes.
    pub clamped_nodes: Vec<usize>,
    pub lumped_masses: Vec<LumpedMassConfig>,
    pub loads: Vec<LoadConfig>,
    pub static_solver: StaticSolverConfig,
}

impl StructureConfig {
    /// Global index of a named node.
    pub fn node_index(&self, name: &str) -> Option<usize> {
        self.named_nodes
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, i)| *i)
    }
}

fn vec3(a: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// Reads a 6x6 matrix written as rows, checking its shape and finiteness.
fn matrix6(rows: &[Vec<f64>], path: &str, v: &mut Violations) -> Option<Matrix6<f64>> {
    if rows.len() != 6 || rows.iter().any(|r| r.len() != 6) {
        let shape: Vec<usize> = rows.iter().map(|r| r.len()).collect();
        v.push(
            path,
            format!("must be 6 rows of 6 numbers (got rows of lengths {shape:?})"),
        );
        return None;
    }
    let m = Matrix6::from_fn(|i, j| rows[i][j]);
    if m.iter().any(|x| !x.is_finite()) {
        v.push(path, format!("must hold finite numbers (got {rows:?})"));
        return None;
    }
    Some(m)
}

/// Checks symmetry and positive definiteness (the smallest eigenvalue of the symmetric part
/// positive), pushing a violation that names the matrix and its smallest eigenvalue.
fn check_spd(m: &Matrix6<f64>, path: &str, what: &str, v: &mut Violations) -> bool {
    let scale = m.abs().max().max(f64::MIN_POSITIVE);
    let asym = (m - m.transpose()).abs().max();
    if asym > 1e-9 * scale {
        v.push(
            path,
            format!("{what}must be symmetric (largest asymmetry {asym:e}, matrix {m:?})"),
        );
        return false;
    }
    let sym = (m + m.transpose()) * 0.5;
    let min_eig = sym.symmetric_eigenvalues().min();
    // NaN fails too.
    if min_eig.is_nan() || min_eig <= 1e-12 * scale {
        let rows: Vec<Vec<f64>> = (0..6)
            .map(|i| (0..6).map(|j| m[(i, j)]).collect())
            .collect();
        v.push(
            path,
            format!(
                "{what}must be positive definite (smallest eigenvalue {min_eig:e}; matrix {rows:?})"
            ),
        );
        return false;
    }
    true
}

fn validate_section(raw: &RawSection, path: &str, v: &mut Violations) -> Option<SectionConfig> {
    let n0 = v.len();
    if raw.name.trim().is_empty() {
        v.push(format!("{path}.name"), "must not be empty (got \"\")");
    }
    // Stiffness.
    let conv_k = [
        ("ea_n", raw.ea_n, "newtons"),
        ("ga_edge_n", raw.ga_edge_n, "newtons"),
        ("ga_flap_n", raw.ga_flap_n, "newtons"),
        ("gj_n_m2", raw.gj_n_m2, "newton square metres"),
        ("ei_flap_n_m2", raw.ei_flap_n_m2, "newton square metres"),
        ("ei_edge_n_m2", raw.ei_edge_n_m2, "newton square metres"),
    ];
    let d = convenience_keys(
        path,
        &conv_k,
        "stiffness_matrix_si",
        raw.stiffness_matrix_si.is_some(),
        v,
    );
    let stiffness = match &raw.stiffness_matrix_si {
        Some(rows) => matrix6(rows, &format!("{path}.stiffness_matrix_si"), v),
        None => Some(Matrix6::from_diagonal(&nalgebra::Vector6::from_row_slice(
            &d,
        ))),
    };
    if let Some(k) = &stiffness {
        if v.len() == n0 {
            check_spd(k, &format!("{path}.stiffness_matrix_si"), "", v);
        }
    }
    // Mass.
    let n1 = v.len();
    let conv_m = [
        (
            "mass_per_length_kg_m",
            raw.mass_per_length_kg_m,
            "kilograms per metre",
        ),
        (
            "inertia_torsion_kg_m",
            raw.inertia_torsion_kg_m,
            "kilogram metres",
        ),
        (
            "inertia_flap_kg_m",
            raw.inertia_flap_kg_m,
            "kilogram metres",
        ),
        (
            "inertia_edge_kg_m",
            raw.inertia_edge_kg_m,
            "kilogram metres",
        ),
    ];
    let d = convenience_keys(
        path,
        &conv_m,
        "mass_matrix_si",
        raw.mass_matrix_si.is_some(),
        v,
    );
    let mass = match &raw.mass_matrix_si {
        Some(rows) => {
            if raw.mass_axis_offset_m.is_some() {
                v.push(
                    format!("{path}.mass_axis_offset_m"),
                    "must not be given together with mass_matrix_si (put the offset in the matrix)",
                );
            }
            matrix6(rows, &format!("{path}.mass_matrix_si"), v)
        }
        None => {
            let off = match raw.mass_axis_offset_m {
                Some(o) => {
                    v.finite_vec(&format!("{path}.mass_axis_offset_m"), &o, "metres");
                    o
                }
                None => {
                    v.push(
                        format!("{path}.mass_axis_offset_m"),
                        "is required unless mass_matrix_si is given (missing; write [0.0, 0.0] for none)",
                    );
                    [0.0, 0.0]
                }
            };
            Some(geometry::section_mass_matrix(
                d[0],
                &Matrix3::from_diagonal(&Vector3::new(d[1], d[2], d[3])),
                &Vector3::new(0.0, off[0], off[1]),
            ))
        }
    };
    if let Some(m) = &mass {
        if v.len() == n1 {
            if raw.mass_matrix_si.is_some() {
                check_spd(m, &format!("{path}.mass_matrix_si"), "", v);
            } else {
                let what = format!(
                    "= {:?} with mass_per_length_kg_m = {}, inertia_torsion_kg_m = {}, inertia_flap_kg_m = {} and inertia_edge_kg_m = {} gives a mass matrix that (the inertia about the mass axis, the given one minus the mass times the offset squared, must stay positive) ",
                    raw.mass_axis_offset_m.unwrap_or_default(),
                    m[(0, 0)],
                    m[(3, 3)],
                    m[(4, 4)],
                    m[(5, 5)]
                );
                check_spd(m, &format!("{path}.mass_axis_offset_m"), &what, v);
            }
        }
    }
    (v.len() == n0).then(|| SectionConfig {
        name: raw.name.clone(),
        stiffness: stiffness.unwrap_or_else(Matrix6::identity),
        mass: mass.unwrap_or_else(Matrix6::identity),
    })
}

/// Node reference: exactly one of a name or a global index, checked against the numbering.
fn node_ref(
    name: &Option<String>,
    index: &Option<usize>,
    path: &str,
    named: &[(String, usize)],
    node_count: usize,
    v: &mut Violations,
) -> Option<usize> {
    match (name, index) {
        (Some(n), None) => match named.iter().find(|(m, _)| m == n) {
            Some((_, i)) => Some(*i),
            None => {
                let names: Vec<&str> = named.iter().map(|(m, _)| m.as_str()).collect();
                v.push(
                    format!("{path}.node"),
                    format!("must name a member end (got \"{n}\"; named nodes are {names:?})"),
                );
                None
            }
        },
        (None, Some(i)) => {
            if *i < node_count {
                Some(*i)
            } else {
                v.push(
                    format!("{path}.node_index"),
                    format!(
                        "must be a node that exists, 0 to {} (got {i})",
                        node_count.saturating_sub(1)
                    ),
                );
                None
            }
        }
        _ => {
            v.push(
                path,
                format!("needs exactly one of node or node_index (got node {name:?}, node_index {index:?})"),
            );
            None
        }
    }
}

pub fn validate(raw: &RawStructure, path: &str, v: &mut Violations) -> Option<StructureConfig> {
    let n0 = v.len();
    let sections = validate_sections(&raw.sections, path, v);
    if raw.members.is_empty() {
        v.push(
            format!("{path}.members"),
            "must hold at least one member (got none)",
        );
    }
    let mut numbering = Numbering::default();
    let members: Vec<MemberConfig> = raw
        .members
        .iter()
        .enumerate()
        .filter_map(|(i, m)| validate_member(raw, i, m, path, &mut numbering, v))
        .collect();
    if members.len() == raw.members.len() && members.len() > 1 {
        check_connected(&members, path, v);
    }
    // Node references are only checked once every member is numbered (otherwise a broken member
    // would make every reference to its ends look wrong too).
    if members.len() != raw.members.len() {
        return None;
    }
    let Numbering {
        named, node_count, ..
    } = numbering;
    let clamped = validate_clamped_nodes(&raw.clamped_nodes, &named, path, v);
    let lumped: Vec<LumpedMassConfig> = raw
        .lumped_masses
        .iter()
        .enumerate()
        .filter_map(|(i, l)| {
            let lp = format!("{path}.lumped_masses.{i}");
            validate_lumped_mass(l, &lp, &named, node_count, v)
        })
        .collect();
    let loads: Vec<LoadConfig> = raw
        .loads
        .iter()
        .enumerate()
        .filter_map(|(i, l)| {
            let lp = format!("{path}.loads.{i}");
            validate_load(l, &lp, &named, node_count, v)
        })
        .collect();
    let solver = validate_static_solver(raw.static_solver.as_ref(), path, v);
    if v.len() != n0 {
        return None;
    }
    Some(StructureConfig {
        sections: sections.into_iter().flatten().collect(),
        members,
        node_count,
        named_nodes: named,
        clamped_nodes: clamped,
        lumped_masses: lumped,
        loads,
        static_solver: solver,
    })
}

/// `[[structure.sections]]`: each section, then the uniqueness of their names. `None` for a
/// section with violations.
fn validate_sections(
    raw: &[RawSection],
    path: &str,
    v: &mut Violations,
) -> Vec<Option<SectionConfig>> {
    let sections = raw
        .iter()
        .enumerate()
        .map(|(i, s)| validate_section(s, &format!("{path}.sections.{i}"), v))
        .collect();
    for (i, s) in raw.iter().enumerate() {
        if raw[..i].iter().any(|t| t.name == s.name) {
            v.push(
                format!("{path}.sections.{i}.name"),
                format!("must be unique (got \"{}\" twice)", s.name),
            );
        }
    }
    sections
}

/// The global node numbering as members are added: named nodes (member ends) with their index
/// and position, and the number of nodes so far.
#[derive(Default)]
struct Numbering {
    named: Vec<(String, usize)>,
    named_pos: Vec<Vector3<f64>>,
    node_count: usize,
}

impl Numbering {
    /// Numbers the nodes of member `m` (at `points`, path `mp`): a named end already numbered is
    /// reused, and must sit where the earlier member put it; every other node is new.
    fn number(
        &mut self,
        m: &RawMember,
        points: &[Vector3<f64>],
        mp: &str,
        v: &mut Violations,
    ) -> Vec<usize> {
        let mut nodes = Vec::with_capacity(points.len());
        let last = points.len() - 1;
        for (k, p) in points.iter().enumerate() {
            let name = if k == 0 {
                Some(&m.start_node)
            } else if k == last {
                Some(&m.end_node)
            } else {
                None
            };
            let idx = match name {
                Some(n) => match self.named.iter().position(|(s, _)| s == n) {
                    Some(j) => {
                        let gap = (self.named_pos[j] - p).norm();
                        if gap > 1e-6 * (1.0 + p.norm()) {
                            let key = if k == 0 { "start_node" } else { "end_node" };
                            v.push(
                                format!("{mp}.{key}"),
                                format!(
                                    "joins node \"{n}\" at {:?} but the reference line puts it at {:?} ({gap:e} m apart)",
                                    self.named_pos[j].as_slice(),
                                    p.as_slice()
                                ),
                            );
                        }
                        self.named[j].1
                    }
                    None => {
                        self.named.push((n.clone(), self.node_count));
                        self.named_pos.push(*p);
                        self.node_count += 1;
                        self.node_count - 1
                    }
                },
                None => {
                    self.node_count += 1;
                    self.node_count - 1
                }
            };
            nodes.push(idx);
        }
        nodes
    }
}

/// `[[structure.members]]` entry `i`: its keys, its reference line and its elements; a member
/// without violations in its geometry is numbered (even if other keys are wrong) so that later
/// members join it. `None` when it could not be numbered.
fn validate_member(
    raw: &RawStructure,
    i: usize,
    m: &RawMember,
    path: &str,
    numbering: &mut Numbering,
    v: &mut Violations,
) -> Option<MemberConfig> {
    let mp = format!("{path}.members.{i}");
    if raw.members[..i].iter().any(|t| t.name == m.name) {
        v.push(
            format!("{mp}.name"),
            format!("must be unique (got \"{}\" twice)", m.name),
        );
    }
    if m.start_node == m.end_node {
        v.push(
            format!("{mp}.end_node"),
            format!(
                "must differ from start_node (got \"{}\" for both)",
                m.end_node
            ),
        );
    }
    let section = raw.sections.iter().position(|s| s.name == m.section);
    if section.is_none() {
        let names: Vec<&str> = raw.sections.iter().map(|s| s.name.as_str()).collect();
        v.push(
            format!("{mp}.section"),
            format!(
                "must name a section (got \"{}\"; sections are {names:?})",
                m.section
            ),
        );
    }
    let y = vec3(&m.section_y_axis);
    if !(y.iter().all(|x| x.is_finite()) && y.norm() > 0.0) {
        v.push(
            format!("{mp}.section_y_axis"),
            format!(
                "must be a finite non-zero vector (got {:?})",
                m.section_y_axis
            ),
        );
    }
    let points = geometry::discretise_member(m, &mp, v)?;
    if !check_elements(m, &points, &y, &mp, v) {
        return None;
    }
    let nodes = numbering.number(m, &points, &mp, v);
    Some(MemberConfig {
        name: m.name.clone(),
        section: section.unwrap_or(0),
        start_node: m.start_node.clone(),
        end_node: m.end_node.clone(),
        node_positions_a_m: points,
        nodes,
        section_y_axis: if y.norm() > 0.0 { y.normalize() } else { y },
    })
}

/// The elements of a discretised member: none of zero length, and none along the orientation
/// vector `y` (its `section_y_axis`). Reports the first offending element only.
fn check_elements(
    m: &RawMember,
    points: &[Vector3<f64>],
    y: &Vector3<f64>,
    mp: &str,
    v: &mut Violations,
) -> bool {
    for e in 0..points.len() - 1 {
        let d = points[e + 1] - points[e];
        let len = d.norm();
        if len.is_nan() || len <= 1e-9 {
            let key = if m.points_m.is_some() {
                "points_m"
            } else if m.arc.is_some() {
                "arc"
            } else {
                "elements"
            };
            v.push(
                format!("{mp}.{key}"),
                format!(
                    "gives a zero-length element {e} (length {len:e} m between {:?} and {:?})",
                    points[e].as_slice(),
                    points[e + 1].as_slice()
                ),
            );
            return false;
        }
        if y.norm() > 0.0 && d.cross(y).norm() < 1e-6 * len * y.norm() {
            v.push(
                format!("{mp}.section_y_axis"),
                format!(
                    "must not be parallel to the reference line (got {:?}, element {e} runs along {:?})",
                    m.section_y_axis,
                    d.as_slice()
                ),
            );
            return false;
        }
    }
    true
}

/// Connectivity: every member must share a node with the rest (one connected structure).
fn check_connected(members: &[MemberConfig], path: &str, v: &mut Violations) {
    let mut reached = vec![false; members.len()];
    reached[0] = true;
    let mut changed = true;
    while changed {
        changed = false;
        for a in 0..members.len() {
            if reached[a] {
                continue;
            }
            let touches = (0..members.len()).any(|b| {
                reached[b]
                    && [members[a].nodes[0], *members[a].nodes.last().unwrap_or(&0)]
                        .iter()
                        .any(|n| members[b].nodes.contains(n))
            });
            if touches {
                reached[a] = true;
                changed = true;
            }
        }
    }
    for (a, r) in reached.iter().enumerate() {
        if !r {
            v.push(
                format!("{path}.members.{a}"),
                format!(
                    "is attached to nothing: its ends \"{}\" and \"{}\" join no other member",
                    members[a].start_node, members[a].end_node
                ),
            );
        }
    }
}

/// `structure.clamped_nodes`: each must name a member end.
fn validate_clamped_nodes(
    raw: &[String],
    named: &[(String, usize)],
    path: &str,
    v: &mut Violations,
) -> Vec<usize> {
    let mut clamped = Vec::new();
    for (i, c) in raw.iter().enumerate() {
        match named.iter().find(|(n, _)| n == c) {
            Some((_, idx)) => clamped.push(*idx),
            None => {
                let names: Vec<&str> = named.iter().map(|(m, _)| m.as_str()).collect();
                v.push(
                    format!("{path}.clamped_nodes.{i}"),
                    format!("must name a member end (got \"{c}\"; named nodes are {names:?})"),
                );
            }
        }
    }
    clamped
}

/// One `[[structure.lumped_masses]]` entry at path `lp`.
fn validate_lumped_mass(
    l: &RawLumpedMass,
    lp: &str,
    named: &[(String, usize)],
    node_count: usize,
    v: &mut Violations,
) -> Option<LumpedMassConfig> {
    let node = node_ref(&l.node, &l.node_index, lp, named, node_count, v);
    let ok_m = v.positive(&format!("{lp}.mass_kg"), l.mass_kg, "kilograms");
    let ok_o = v.finite_vec(&format!("{lp}.offset_m"), &l.offset_m, "metres");
    let j = Matrix3::from_fn(|r, c| l.inertia_kg_m2[r][c]);
    let ok_j = if !j.iter().all(|x| x.is_finite())
        || (j - j.transpose()).abs().max() > 1e-9 * j.abs().max()
        || j.symmetric_eigenvalues().min() < -1e-12 * j.abs().max()
    {
        v.push(
            format!("{lp}.inertia_kg_m2"),
            format!(
                "must be a symmetric positive semi-definite tensor (got {:?})",
                l.inertia_kg_m2
            ),
        );
        false
    } else {
        true
    };
    match (node, ok_m, ok_o, ok_j) {
        (Some(node), true, true, true) => Some(LumpedMassConfig {
            node,
            mass_kg: l.mass_kg,
            offset_a_m: vec3(&l.offset_m),
            inertia_a_kg_m2: j,
        }),
        _ => None,
    }
}

/// One `[[structure.loads]]` entry at path `lp`.
fn validate_load(
    l: &RawLoad,
    lp: &str,
    named: &[(String, usize)],
    node_count: usize,
    v: &mut Violations,
) -> Option<LoadConfig> {
    let node = node_ref(&l.node, &l.node_index, lp, named, node_count, v);
    let ok_f = v.finite_vec(&format!("{lp}.force_n"), &l.force_n, "newtons");
    let ok_m = v.finite_vec(&format!("{lp}.moment_n_m"), &l.moment_n_m, "newton metres");
    match (node, ok_f, ok_m) {
        (Some(node), true, true) => Some(LoadConfig {
            node,
            force_n: vec3(&l.force_n),
            moment_n_m: vec3(&l.moment_n_m),
            follower: l.follower,
        }),
        _ => None,
    }
}

/// `[structure.static_solver]`: each key given replaces its default.
fn validate_static_solver(
    raw: Option<&RawStaticSolver>,
    path: &str,
    v: &mut Violations,
) -> StaticSolverConfig {
    let mut solver = StaticSolverConfig::default();
    let Some(s) = raw else {
        return solver;
    };
    let sp = format!("{path}.static_solver");
    if let Some(x) = s.load_steps {
        v.count_in(&format!("{sp}.load_steps"), x, 1, 100_000);
        solver.load_steps = x;
    }
    if let Some(x) = s.max_iterations {
        v.count_in(&format!("{sp}.max_iterations"), x, 1, 100_000);
        solver.max_iterations = x;
    }
    if let Some(x) = s.residual_tolerance {
        v.positive(
            &format!("{sp}.residual_tolerance"),
            x,
            "(relative, dimensionless)",
        );
        solver.residual_tolerance = x;
    }
    if let Some(x) = s.increment_tolerance {
        v.positive(&format!("{sp}.increment_tolerance"), x, "metres or radians");
        solver.increment_tolerance = x;
    }
    solver
}

/// The convenience keys of a section property that can instead be given as a full 6x6 matrix
/// (`matrix_key`): with the matrix, each key given is a violation; without it, each must be a
/// positive number. Returns their values (0 where missing or when the matrix is used).
fn convenience_keys<const N: usize>(
    path: &str,
    keys: &[(&str, Option<f64>, &str); N],
    matrix_key: &str,
    matrix_given: bool,
    v: &mut Violations,
) -> [f64; N] {
    let mut values = [0.0; N];
    for (i, (k, val, unit)) in keys.iter().enumerate() {
        match (val, matrix_given) {
            (Some(_), true) => v.push(
                format!("{path}.{k}"),
                format!("must not be given together with {matrix_key}"),
            ),
            (Some(x), false) => {
                v.positive(&format!("{path}.{k}"), *x, unit);
                values[i] = *x;
            }
            (None, false) => v.push(
                format!("{path}.{k}"),
                format!("is required unless {matrix_key} is given (missing)"),
            ),
            (None, true) => {}
        }
    }
    values
}

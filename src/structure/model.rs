//! The beam model built once from a validated configuration: node triads, elements with their
//! section stiffness, nodal rigid bodies (lumped section mass plus lumped masses), the applied
//! loads and the equation numbering.

use super::geometry::{half_element_mass_in_triad, lumped_mass_in_triad, section_frame};
use super::BeamError;
use crate::config::structure::{LoadConfig, StaticSolverConfig, StructureConfig};
use nalgebra::{Matrix3, Matrix6, Vector3};

/// One 2-noded element.
#[derive(Debug, Clone)]
pub struct Element {
    /// Global node indices of its two ends.
    pub nodes: [usize; 2],
    /// Undeformed length, m.
    pub length_m: f64,
    /// Constant rotation from each end node's triad to the element's section frame:
    /// the section frame at end `k` is `c_a_from_b(node) * node_to_section[k]`.
    pub node_to_section: [Matrix3<f64>; 2],
    /// Section stiffness, Eq. (2).
    pub stiffness: Matrix6<f64>,
    /// Initial force strain `C_mᵀ ΔR / L` of the undeformed element (e1 for a straight element).
    pub initial_force_strain: Vector3<f64>,
    /// Initial curvature `Φ₀ / L` (zero: each element is straight with a constant frame).
    pub initial_curvature: Vector3<f64>,
}

/// Configuration loads summed per node.
#[derive(Debug, Clone, Copy, Default)]
pub struct NodeLoad {
    pub dead_force_a: Vector3<f64>,
    pub dead_moment_a: Vector3<f64>,
    pub follower_force_b: Vector3<f64>,
    pub follower_moment_b: Vector3<f64>,
}

/// One member: name, its nodes and elements.
#[derive(Debug, Clone)]
pub struct Member {
    pub name: String,
    pub nodes: Vec<usize>,
    /// Indices into the beam's elements, from start to end.
    pub elements: Vec<usize>,
    /// For each of its nodes, the rotation from the node triad to this member's section frame.
    pub node_to_section: Vec<Matrix3<f64>>,
}

/// The beam model. Built once; solvers and states refer to it.
#[derive(Debug, Clone)]
pub struct Beam {
    pub(crate) members: Vec<Member>,
    pub(crate) elements: Vec<Element>,
    pub(crate) reference_position_a: Vec<Vector3<f64>>,
    /// Undeformed `c_a_from_b` of each node triad.
    pub(crate) reference_rotation: Vec<Matrix3<f64>>,
    /// Nodal rigid bodies: 6x6 mass about the node in the node's section frame.
    pub(crate) node_mass: Vec<Matrix6<f64>>,
    pub(crate) clamped: Vec<bool>,
    /// First equation of each free node (6 per node), `None` for clamped nodes.
    pub(crate) equation_of_node: Vec<Option<usize>>,
    pub(crate) equation_count: usize,
    /// Half-bandwidth of the tangent in equations.
    pub(crate) half_bandwidth: usize,
    pub(crate) loads: Vec<LoadConfig>,
    /// Per node: the sum of the configuration's dead force and moment (a components) and of its
    /// follower force and moment (B components).
    pub(crate) node_loads: Vec<NodeLoad>,
    /// Largest element length, m (scale of the difference steps).
    pub(crate) length_scale_m: f64,
    pub(crate) named_nodes: Vec<(String, usize)>,
    pub(crate) static_solver: StaticSolverConfig,
}

/// A member after the first pass: its elements exist, their ends' triads are not yet known.
struct LaidOutMember {
    name: String,
    nodes: Vec<usize>,
    elements: Vec<usize>,
    /// Section frame of each element (columns, a components).
    frames: Vec<Matrix3<f64>>,
    /// Section mass per unit length of the member.
    mass: Matrix6<f64>,
}

/// The first pass over the members: node positions, elements with their section frames and
/// stiffness, and each node's triad, the section frame of the first element that reaches it.
struct Layout {
    positions: Vec<Vector3<f64>>,
    triads: Vec<Option<Matrix3<f64>>>,
    elements: Vec<Element>,
    members: Vec<LaidOutMember>,
}

fn lay_out(cfg: &StructureConfig) -> Result<Layout, BeamError> {
    let n = cfg.node_count;
    let mut out = Layout {
        positions: vec![Vector3::zeros(); n],
        triads: vec![None; n],
        elements: Vec::new(),
        members: Vec::new(),
    };
    for m in &cfg.members {
        let section = cfg
            .sections
            .get(m.section)
            .ok_or_else(|| BeamError::Model(format!("member {} has no section", m.name)))?;
        for (k, &node) in m.nodes.iter().enumerate() {
            out.positions[node] = m.node_positions_a_m[k];
        }
        let mut elem_ids = Vec::new();
        let mut frames = Vec::new();
        for e in 0..m.nodes.len() - 1 {
            let (a, b) = (m.nodes[e], m.nodes[e + 1]);
            let d = m.node_positions_a_m[e + 1] - m.node_positions_a_m[e];
            let frame = section_frame(&d, &m.section_y_axis);
            for node in [a, b] {
                if out.triads[node].is_none() {
                    out.triads[node] = Some(frame);
                }
            }
            frames.push(frame);
            out.elements.push(Element {
                nodes: [a, b],
                length_m: d.norm(),
                node_to_section: [Matrix3::identity(); 2],
                stiffness: section.stiffness,
                initial_force_strain: Vector3::x(),
                initial_curvature: Vector3::zeros(),
            });
            elem_ids.push(out.elements.len() - 1);
        }
        out.members.push(LaidOutMember {
            name: m.name.clone(),
            nodes: m.nodes.clone(),
            elements: elem_ids,
            frames,
            mass: section.mass,
        });
    }
    Ok(out)
}

/// The second pass, once the triads are fixed: each element's and member's rotation from the
/// node triads to its section frame, and half of each element's section mass lumped at each end.
fn attach_members(
    laid_out: Vec<LaidOutMember>,
    elements: &mut [Element],
    reference_rotation: &[Matrix3<f64>],
    node_mass: &mut [Matrix6<f64>],
) -> Vec<Member> {
    let mut members = Vec::with_capacity(laid_out.len());
    for m in laid_out {
        for (k, &eid) in m.elements.iter().enumerate() {
            let frame = m.frames[k];
            let e = &mut elements[eid];
            for end in 0..2 {
                e.node_to_section[end] = reference_rotation[e.nodes[end]].transpose() * frame;
            }
            for end in 0..2 {
                node_mass[e.nodes[end]] +=
                    half_element_mass_in_triad(&e.node_to_section[end], &m.mass, e.length_m);
            }
        }
        let node_to_section = m
            .nodes
            .iter()
            .enumerate()
            .map(|(k, &node)| {
                let frame = m.frames[k.min(m.frames.len() - 1)];
                reference_rotation[node].transpose() * frame
            })
            .collect();
        members.push(Member {
            name: m.name,
            nodes: m.nodes,
            elements: m.elements,
            node_to_section,
        });
    }
    members
}

/// Nodes in breadth-first order from `start`, then from each node not yet reached (in index
/// order), so that every node appears once.
fn breadth_first_order(adjacency: &[Vec<usize>], start: usize) -> Vec<usize> {
    let n = adjacency.len();
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    for root in std::iter::once(start).chain(0..n) {
        if seen[root] {
            continue;
        }
        seen[root] = true;
        let mut head = order.len();
        order.push(root);
        while head < order.len() {
            let v = order[head];
            head += 1;
            for &w in &adjacency[v] {
                if !seen[w] {
                    seen[w] = true;
                    order.push(w);
                }
            }
        }
    }
    order
}

/// Equation numbering, six per free node, in breadth-first order from a node far from node 0
/// (the last one a search from node 0 reaches), which keeps the band narrow for chains and trees.
/// Returns each node's first equation and the number of equations.
fn number_equations(
    n: usize,
    elements: &[Element],
    clamped: &[bool],
) -> (Vec<Option<usize>>, usize) {
    let mut adjacency = vec![Vec::new(); n];
    for e in elements {
        adjacency[e.nodes[0]].push(e.nodes[1]);
        adjacency[e.nodes[1]].push(e.nodes[0]);
    }
    let far = *breadth_first_order(&adjacency, 0).last().unwrap_or(&0);
    let mut equation_of_node: Vec<Option<usize>> = vec![None; n];
    let mut next = 0;
    for node in breadth_first_order(&adjacency, far) {
        if !clamped[node] {
            equation_of_node[node] = Some(next);
            next += 6;
        }
    }
    (equation_of_node, next)
}

/// Half-bandwidth of the tangent in equations: the widest element coupling between free nodes,
/// plus the five other equations of a node.
fn half_bandwidth(elements: &[Element], equation_of_node: &[Option<usize>]) -> usize {
    let mut half_bandwidth: usize = 5;
    for e in elements {
        if let (Some(a), Some(b)) = (equation_of_node[e.nodes[0]], equation_of_node[e.nodes[1]]) {
            half_bandwidth = half_bandwidth.max(a.abs_diff(b) + 5);
        }
    }
    half_bandwidth
}

/// The configuration's loads summed per node, dead and follower apart.
fn sum_node_loads(n: usize, loads: &[LoadConfig]) -> Vec<NodeLoad> {
    let mut node_loads = vec![NodeLoad::default(); n];
    for l in loads {
        let nl = &mut node_loads[l.node];
        if l.follower {
            nl.follower_force_b += l.force_n;
            nl.follower_moment_b += l.moment_n_m;
        } else {
            nl.dead_force_a += l.force_n;
            nl.dead_moment_a += l.moment_n_m;
        }
    }
    node_loads
}

impl Beam {
    /// Builds the model: element frames from the chords and each member's `section_y_axis`; each
    /// node's triad is the section frame of the first element that reaches it; the section mass is
    /// lumped half an element to each end; equations are numbered by breadth-first search from a
    /// node far from node 0, which keeps the band narrow for chains and trees.
    pub fn from_config(cfg: &StructureConfig) -> Result<Beam, BeamError> {
        let n = cfg.node_count;
        let Layout {
            positions,
            triads,
            mut elements,
            members,
        } = lay_out(cfg)?;
        let reference_rotation: Vec<Matrix3<f64>> = triads
            .iter()
            .map(|t| t.unwrap_or_else(Matrix3::identity))
            .collect();
        let mut node_mass = vec![Matrix6::zeros(); n];
        let members = attach_members(members, &mut elements, &reference_rotation, &mut node_mass);
        // Lumped masses: offset and inertia given in a at the undeformed state.
        for l in &cfg.lumped_masses {
            node_mass[l.node] += lumped_mass_in_triad(l, &reference_rotation[l.node]);
        }
        let mut clamped = vec![false; n];
        for &c in &cfg.clamped_nodes {
            clamped[c] = true;
        }
        let (equation_of_node, equation_count) = number_equations(n, &elements, &clamped);
        let half_bandwidth = half_bandwidth(&elements, &equation_of_node);
        if positions.iter().any(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(BeamError::Model("non-finite node position".into()));
        }
        let length_scale_m = elements.iter().map(|e| e.length_m).fold(0.0, f64::max);
        Ok(Beam {
            node_loads: sum_node_loads(n, &cfg.loads),
            length_scale_m,
            members,
            elements,
            reference_position_a: positions,
            reference_rotation,
            node_mass,
            clamped,
            equation_of_node,
            equation_count,
            half_bandwidth,
            loads: cfg.loads.clone(),
            named_nodes: cfg.named_nodes.clone(),
            static_solver: cfg.static_solver,
        })
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.reference_position_a.len()
    }
    /// Number of elements.
    pub fn element_count(&self) -> usize {
        self.elements.len()
    }
    /// Number of members.
    pub fn member_count(&self) -> usize {
        self.members.len()
    }
    /// Name of member `m` (panics if `m >= member_count()`).
    pub fn member_name(&self, m: usize) -> &str {
        &self.members[m].name
    }
    /// Index of the member called `name`.
    pub fn member_index(&self, name: &str) -> Option<usize> {
        self.members.iter().position(|m| m.name == name)
    }
    /// Global node indices of member `m`, first to last.
    pub fn member_nodes(&self, m: usize) -> &[usize] {
        &self.members[m].nodes
    }
    /// Rotation from the triad of the `k`-th node of member `m` to that member's section frame
    /// there: the member's section frame at that node is `state.c_a_from_b(node) * this`.
    /// Identity except where a node is shared with a member of another orientation.
    pub fn member_node_to_section(&self, m: usize, k: usize) -> Matrix3<f64> {
        self.members[m].node_to_section[k]
    }
    /// Global index of a named node (a member end).
    pub fn node_index(&self, name: &str) -> Option<usize> {
        self.named_nodes
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, i)| *i)
    }
    /// Undeformed position of `node`, a components, m.
    pub fn reference_position_a(&self, node: usize) -> Vector3<f64> {
        self.reference_position_a[node]
    }
    /// Undeformed `c_a_from_b` of `node`'s triad.
    pub fn reference_rotation(&self, node: usize) -> Matrix3<f64> {
        self.reference_rotation[node]
    }
    /// Whether `node` is clamped (fixed in a).
    pub fn is_clamped(&self, node: usize) -> bool {
        self.clamped[node]
    }
    /// Number of unknowns (6 per free node).
    pub fn equation_count(&self) -> usize {
        self.equation_count
    }
    /// First equation of a free node's six (three translations then three rotations, a
    /// components), `None` when clamped.
    pub fn equation_of_node(&self, node: usize) -> Option<usize> {
        self.equation_of_node[node]
    }
    /// The nodal rigid body of `node`: 6x6 mass about the node in its triad's axes.
    pub fn node_mass_matrix(&self, node: usize) -> Matrix6<f64> {
        self.node_mass[node]
    }
    /// Total mass (distributed and lumped), kg.
    pub fn total_mass_kg(&self) -> f64 {
        self.node_mass.iter().map(|m| m[(0, 0)]).sum()
    }
    /// First mass moment `m ξ` of a nodal body about its node, in its triad's axes, kg·m.
    pub(crate) fn first_moment_b(&self, node: usize) -> Vector3<f64> {
        let s = self.node_mass[node].fixed_view::<3, 3>(3, 0);
        Vector3::new(s[(2, 1)], s[(0, 2)], s[(1, 0)])
    }
    /// Centre of mass of the undeformed structure, a components, m.
    pub fn centre_of_mass_a(&self) -> Vector3<f64> {
        let mut sum = Vector3::zeros();
        for i in 0..self.node_count() {
            let m = self.node_mass[i][(0, 0)];
            sum += self.reference_position_a[i] * m
                + self.reference_rotation[i] * self.first_moment_b(i);
        }
        sum / self.total_mass_kg()
    }
    /// The applied loads of the configuration.
    pub fn applied_loads(&self) -> &[LoadConfig] {
        &self.loads
    }
    /// The static solver settings of the configuration.
    pub fn static_solver_config(&self) -> StaticSolverConfig {
        self.static_solver
    }
}

//! The beam model built once from a validated configuration: node triads, elements with their
//! section stiffness, nodal rigid bodies (lumped section mass plus lumped masses), the applied
//! loads and the equation numbering.

use super::geometry::section_mass_matrix;
use super::rotation::{from_columns, skew};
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

fn section_frame(dx: &Vector3<f64>, y_hint: &Vector3<f64>) -> Matrix3<f64> {
    let x = dx.normalize();
    let y = (y_hint - x * y_hint.dot(&x)).normalize();
    let z = x.cross(&y);
    from_columns(&x, &y, &z)
}

impl Beam {
    /// Builds the model: element frames from the chords and each member's `section_y_axis`; each
    /// node's triad is the section frame of the first element that reaches it; the section mass is
    /// lumped half an element to each end; equations are numbered by breadth-first search from a
    /// node far from node 0, which keeps the band narrow for chains and trees.
    pub fn from_config(cfg: &StructureConfig) -> Result<Beam, BeamError> {
        let n = cfg.node_count;
        let mut pos = vec![Vector3::zeros(); n];
        let mut triad: Vec<Option<Matrix3<f64>>> = vec![None; n];
        let mut elements = Vec::new();
        let mut members = Vec::new();
        let mut node_mass = vec![Matrix6::zeros(); n];
        for m in &cfg.members {
            let section = cfg
                .sections
                .get(m.section)
                .ok_or_else(|| BeamError::Model(format!("member {} has no section", m.name)))?;
            for (k, &node) in m.nodes.iter().enumerate() {
                pos[node] = m.node_positions_a_m[k];
            }
            let mut elem_ids = Vec::new();
            let mut frames = Vec::new();
            for e in 0..m.nodes.len() - 1 {
                let (a, b) = (m.nodes[e], m.nodes[e + 1]);
                let d = m.node_positions_a_m[e + 1] - m.node_positions_a_m[e];
                let frame = section_frame(&d, &m.section_y_axis);
                for node in [a, b] {
                    if triad[node].is_none() {
                        triad[node] = Some(frame);
                    }
                }
                frames.push(frame);
                let length_m = d.norm();
                elements.push(Element {
                    nodes: [a, b],
                    length_m,
                    node_to_section: [Matrix3::identity(); 2],
                    stiffness: section.stiffness,
                    initial_force_strain: Vector3::x(),
                    initial_curvature: Vector3::zeros(),
                });
                elem_ids.push(elements.len() - 1);
            }
            members.push((
                m.name.clone(),
                m.nodes.clone(),
                elem_ids,
                frames,
                section.mass,
            ));
        }
        let reference_rotation: Vec<Matrix3<f64>> = triad
            .iter()
            .map(|t| t.unwrap_or_else(Matrix3::identity))
            .collect();
        let mut out_members = Vec::new();
        for (name, nodes, elem_ids, frames, mass) in members {
            for (k, &eid) in elem_ids.iter().enumerate() {
                let frame = frames[k];
                let e = &mut elements[eid];
                for end in 0..2 {
                    e.node_to_section[end] = reference_rotation[e.nodes[end]].transpose() * frame;
                }
                // Lump half the element's section mass at each end, turned into the node triad.
                for end in 0..2 {
                    let r = e.node_to_section[end];
                    let mut t = Matrix6::zeros();
                    t.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
                    t.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
                    node_mass[e.nodes[end]] += t * mass * t.transpose() * (0.5 * e.length_m);
                }
            }
            let node_to_section = nodes
                .iter()
                .enumerate()
                .map(|(k, &node)| {
                    let frame = frames[k.min(frames.len() - 1)];
                    reference_rotation[node].transpose() * frame
                })
                .collect();
            out_members.push(Member {
                name,
                nodes,
                elements: elem_ids,
                node_to_section,
            });
        }
        // Lumped masses: offset and inertia given in a at the undeformed state.
        for l in &cfg.lumped_masses {
            let c0 = reference_rotation[l.node];
            let offset_b = c0.transpose() * l.offset_a_m;
            let j_cg_b = c0.transpose() * l.inertia_a_kg_m2 * c0;
            let s = skew(&offset_b);
            let j_ref = j_cg_b + s.transpose() * s * l.mass_kg;
            node_mass[l.node] += section_mass_matrix(l.mass_kg, &j_ref, &offset_b);
        }
        let mut clamped = vec![false; n];
        for &c in &cfg.clamped_nodes {
            clamped[c] = true;
        }
        // Equation numbering by breadth-first search from a node far from node 0.
        let mut adjacency = vec![Vec::new(); n];
        for e in &elements {
            adjacency[e.nodes[0]].push(e.nodes[1]);
            adjacency[e.nodes[1]].push(e.nodes[0]);
        }
        let bfs = |start: usize| -> Vec<usize> {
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
        };
        let far = *bfs(0).last().unwrap_or(&0);
        let order = bfs(far);
        let mut equation_of_node: Vec<Option<usize>> = vec![None; n];
        let mut next = 0;
        for &node in &order {
            if !clamped[node] {
                equation_of_node[node] = Some(next);
                next += 6;
            }
        }
        let mut half_bandwidth: usize = 5;
        for e in &elements {
            if let (Some(a), Some(b)) = (equation_of_node[e.nodes[0]], equation_of_node[e.nodes[1]])
            {
                half_bandwidth = half_bandwidth.max(a.abs_diff(b) + 5);
            }
        }
        if pos.iter().any(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(BeamError::Model("non-finite node position".into()));
        }
        let mut node_loads = vec![NodeLoad::default(); n];
        for l in &cfg.loads {
            let nl = &mut node_loads[l.node];
            if l.follower {
                nl.follower_force_b += l.force_n;
                nl.follower_moment_b += l.moment_n_m;
            } else {
                nl.dead_force_a += l.force_n;
                nl.dead_moment_a += l.moment_n_m;
            }
        }
        let length_scale_m = elements.iter().map(|e| e.length_m).fold(0.0, f64::max);
        Ok(Beam {
            node_loads,
            length_scale_m,
            members: out_members,
            elements,
            reference_position_a: pos,
            reference_rotation,
            node_mass,
            clamped,
            equation_of_node,
            equation_count: next,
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

//! The mapping of Section IV of the paper between the beam and the vortex lattice.
//!
//! - Beam → lattice: airfoil sections stay rigid. Every lattice point is anchored once, on the
//!   undeformed geometry, to the nearest point of the reference lines of the beam members that
//!   carry its surface: an element (nodes `n1`, `n2`), a position `t ∈ [0, 1]` along it, and its
//!   offset `o_b` in the local section frame there. During the run the point follows
//!   `x_a = P(t) + C_aB(t) o_b`, where `P` interpolates the nodal positions linearly and `C_aB`
//!   interpolates the nodal rotations along the geodesic between them,
//!   `C(t) = C1 exp(t log(C1ᵀ C2))`. Its velocity relative to a is
//!   `v = lerp(V1, V2) + lerp(ω1, ω2) × (C o_b)`.
//! - Lattice → beam: each panel force (applied, as the paper says, at the middle of the ring's
//!   leading segment) is split between the two nodes of its anchor element with the weights
//!   `1 − t` and `t`, each node also taking the moment of its share about itself, so the nodal
//!   loads are statically equivalent to the panel forces (same resultant, same moment about any
//!   point). This is the consistent load vector of linear interpolation for a point load.
//! - Half models (`mirror`): points with y < 0 follow the mirror image of the members about
//!   y = 0, and their loads are left out (symmetry supplies them).

use nalgebra::{Matrix3, Rotation3, Vector3};

/// An element of the reference line as the mapping sees it: its two nodes and, for each, the
/// rotation from the node's triad to the member's section frame there (identity except where a
/// node is shared by members of different orientation, e.g. the root of two wing halves).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MappedElement {
    pub node_1: usize,
    pub node_2: usize,
    pub node_to_section_1: Matrix3<f64>,
    pub node_to_section_2: Matrix3<f64>,
}

/// Where one point hangs on the beam.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    pub node_1: usize,
    pub node_2: usize,
    /// Node triad to section frame at each end (see [`MappedElement`]).
    pub node_to_section_1: Matrix3<f64>,
    pub node_to_section_2: Matrix3<f64>,
    /// Position along the element, 0 at `node_1`, 1 at `node_2`.
    pub t: f64,
    /// Offset of the point from the reference line, in the local section frame.
    pub offset_b: Vector3<f64>,
    /// The point is on the mirrored (y < 0) half of a half model.
    pub mirrored: bool,
}

/// The beam's nodal kinematics, in the body frame a, as slices indexed by node.
pub struct NodalKinematics<'a> {
    pub position_a: &'a [Vector3<f64>],
    pub c_a_from_b: &'a [Matrix3<f64>],
    pub velocity_a: &'a [Vector3<f64>],
    pub angular_velocity_a: &'a [Vector3<f64>],
}

/// Reflection about the y = 0 plane.
#[inline]
fn reflect(v: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.x, -v.y, v.z)
}

/// Geodesic interpolation of two rotations, `C1 exp(t log(C1ᵀ C2))`.
#[inline]
pub fn interpolate_rotation(c1: &Matrix3<f64>, c2: &Matrix3<f64>, t: f64) -> Matrix3<f64> {
    if t == 0.0 {
        return *c1;
    }
    if t == 1.0 {
        return *c2;
    }
    let relative = Rotation3::from_matrix_unchecked(c1.transpose() * c2);
    let phi = relative.scaled_axis();
    c1 * Rotation3::new(phi * t).matrix()
}

/// Nearest point of a polyline made of `elements` to `x`. Returns `(element, t, distance)`.
fn nearest_on_elements(
    x: &Vector3<f64>,
    elements: &[MappedElement],
    position_a: &[Vector3<f64>],
) -> Option<(MappedElement, f64, f64)> {
    let mut best: Option<(MappedElement, f64, f64)> = None;
    for e in elements {
        let p1 = position_a[e.node_1];
        let p2 = position_a[e.node_2];
        let d = p2 - p1;
        let len2 = d.norm_squared();
        let t = if len2 > 0.0 {
            ((x - p1).dot(&d) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let dist = (x - (p1 + d * t)).norm();
        // Strictly smaller, so that a point on a shared node picks the first element found.
        if best.is_none_or(|b| dist < b.2 - 1e-12) {
            best = Some((*e, t, dist));
        }
    }
    best
}

/// Anchors of a set of points (lattice grid points or force points) to a set of elements.
#[derive(Debug, Clone, Default)]
pub struct AnchorSet {
    pub anchors: Vec<Anchor>,
}

impl AnchorSet {
    /// Anchors each of `points_a` (undeformed) to the nearest point of `elements` in the
    /// undeformed beam (`kin` at rest). With `mirror`, points with y < 0 are anchored by their
    /// reflection.
    pub fn build(
        points_a: &[Vector3<f64>],
        elements: &[MappedElement],
        kin: &NodalKinematics<'_>,
        mirror: bool,
    ) -> Option<Self> {
        let mut anchors = Vec::with_capacity(points_a.len());
        for x in points_a {
            let mirrored = mirror && x.y < 0.0;
            let xs = if mirrored { reflect(*x) } else { *x };
            let (e, t, _) = nearest_on_elements(&xs, elements, kin.position_a)?;
            let (n1, n2) = (e.node_1, e.node_2);
            let p = kin.position_a[n1].lerp(&kin.position_a[n2], t);
            let c = interpolate_rotation(
                &(kin.c_a_from_b[n1] * e.node_to_section_1),
                &(kin.c_a_from_b[n2] * e.node_to_section_2),
                t,
            );
            anchors.push(Anchor {
                node_1: n1,
                node_2: n2,
                node_to_section_1: e.node_to_section_1,
                node_to_section_2: e.node_to_section_2,
                t,
                offset_b: c.transpose() * (xs - p),
                mirrored,
            });
        }
        Some(Self { anchors })
    }

    /// Moves the points with the beam: writes positions and velocities (relative to a).
    pub fn place(
        &self,
        kin: &NodalKinematics<'_>,
        position_a: &mut [Vector3<f64>],
        velocity_a: &mut [Vector3<f64>],
    ) {
        for ((a, x), v) in self
            .anchors
            .iter()
            .zip(position_a.iter_mut())
            .zip(velocity_a.iter_mut())
        {
            let (n1, n2, t) = (a.node_1, a.node_2, a.t);
            let c = interpolate_rotation(
                &(kin.c_a_from_b[n1] * a.node_to_section_1),
                &(kin.c_a_from_b[n2] * a.node_to_section_2),
                t,
            );
            let arm = c * a.offset_b;
            let p = kin.position_a[n1].lerp(&kin.position_a[n2], t) + arm;
            let omega = kin.angular_velocity_a[n1].lerp(&kin.angular_velocity_a[n2], t);
            let vel = kin.velocity_a[n1].lerp(&kin.velocity_a[n2], t) + omega.cross(&arm);
            if a.mirrored {
                *x = reflect(p);
                *v = reflect(vel);
            } else {
                *x = p;
                *v = vel;
            }
        }
    }

    /// Adds the nodal forces and moments (about the nodes) statically equivalent to the point
    /// forces `force_a` applied at `point_a`. Mirrored points are skipped.
    pub fn add_loads(
        &self,
        node_position_a: &[Vector3<f64>],
        point_a: &[Vector3<f64>],
        force_a: &[Vector3<f64>],
        nodal_force_a: &mut [Vector3<f64>],
        nodal_moment_a: &mut [Vector3<f64>],
    ) {
        for ((a, p), f) in self.anchors.iter().zip(point_a).zip(force_a) {
            if a.mirrored {
                continue;
            }
            let w1 = 1.0 - a.t;
            let w2 = a.t;
            let f1 = f * w1;
            let f2 = f * w2;
            nodal_force_a[a.node_1] += f1;
            nodal_force_a[a.node_2] += f2;
            nodal_moment_a[a.node_1] += (p - node_position_a[a.node_1]).cross(&f1);
            nodal_moment_a[a.node_2] += (p - node_position_a[a.node_2]).cross(&f2);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight_beam() -> (Vec<Vector3<f64>>, Vec<Matrix3<f64>>, Vec<MappedElement>) {
        let pos: Vec<_> = (0..5).map(|i| Vector3::new(0.0, i as f64, 0.0)).collect();
        // Local x along +y of a, local y along -x (towards the leading edge), local z up.
        let c = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let rot = vec![c; 5];
        let el = (0..4)
            .map(|i| MappedElement {
                node_1: i,
                node_2: i + 1,
                node_to_section_1: Matrix3::identity(),
                node_to_section_2: Matrix3::identity(),
            })
            .collect();
        (pos, rot, el)
    }

    #[test]
    fn loads_are_statically_equivalent() {
        let (pos, rot, el) = straight_beam();
        let zeros = vec![Vector3::zeros(); 5];
        let kin = NodalKinematics {
            position_a: &pos,
            c_a_from_b: &rot,
            velocity_a: &zeros,
            angular_velocity_a: &zeros,
        };
        let pts = vec![Vector3::new(0.3, 1.7, 0.1), Vector3::new(-0.2, 3.2, 0.0)];
        let forces = vec![Vector3::new(1.0, 2.0, 30.0), Vector3::new(-4.0, 0.5, 12.0)];
        let set = AnchorSet::build(&pts, &el, &kin, false).unwrap();
        let mut nf = vec![Vector3::zeros(); 5];
        let mut nm = vec![Vector3::zeros(); 5];
        set.add_loads(&pos, &pts, &forces, &mut nf, &mut nm);
        let f_total: Vector3<f64> = nf.iter().sum();
        let m_total: Vector3<f64> = (0..5).map(|i| pos[i].cross(&nf[i]) + nm[i]).sum();
        let f_ref: Vector3<f64> = forces.iter().sum();
        let m_ref: Vector3<f64> = pts.iter().zip(&forces).map(|(p, f)| p.cross(f)).sum();
        assert!((f_total - f_ref).norm() < 1e-12);
        assert!((m_total - m_ref).norm() < 1e-12);
    }

    #[test]
    fn rigid_rotation_of_the_beam_carries_the_section_rigidly() {
        let (pos, rot, el) = straight_beam();
        let zeros = vec![Vector3::zeros(); 5];
        let rest = NodalKinematics {
            position_a: &pos,
            c_a_from_b: &rot,
            velocity_a: &zeros,
            angular_velocity_a: &zeros,
        };
        let pts = vec![Vector3::new(0.5, 2.5, 0.0), Vector3::new(-0.25, 0.4, 0.05)];
        let set = AnchorSet::build(&pts, &el, &rest, false).unwrap();
        // Twist every section by 0.1 rad about the beam axis (+y of a) and spin at 2 rad/s.
        let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.1);
        let rot2: Vec<_> = rot.iter().map(|c| r.matrix() * c).collect();
        let pos2: Vec<_> = pos.iter().map(|p| r * p).collect();
        let omega = vec![Vector3::new(0.0, 2.0, 0.0); 5];
        let vel: Vec<_> = pos2.iter().map(|p| omega[0].cross(p)).collect();
        let kin = NodalKinematics {
            position_a: &pos2,
            c_a_from_b: &rot2,
            velocity_a: &vel,
            angular_velocity_a: &omega,
        };
        let mut x = vec![Vector3::zeros(); 2];
        let mut v = vec![Vector3::zeros(); 2];
        set.place(&kin, &mut x, &mut v);
        for k in 0..2 {
            assert!((x[k] - r * pts[k]).norm() < 1e-12);
            assert!((v[k] - omega[0].cross(&x[k])).norm() < 1e-12);
        }
    }

    #[test]
    fn mirrored_points_follow_the_reflection_and_carry_no_load() {
        let (pos, rot, el) = straight_beam();
        let zeros = vec![Vector3::zeros(); 5];
        let kin = NodalKinematics {
            position_a: &pos,
            c_a_from_b: &rot,
            velocity_a: &zeros,
            angular_velocity_a: &zeros,
        };
        let pts = vec![Vector3::new(0.5, -2.5, 0.0)];
        let set = AnchorSet::build(&pts, &el, &kin, true).unwrap();
        assert!(set.anchors[0].mirrored);
        let lifted: Vec<_> = pos
            .iter()
            .map(|p| p + Vector3::new(0.0, 0.0, 0.1 * p.y))
            .collect();
        let kin2 = NodalKinematics {
            position_a: &lifted,
            ..kin
        };
        let mut x = vec![Vector3::zeros(); 1];
        let mut v = vec![Vector3::zeros(); 1];
        set.place(&kin2, &mut x, &mut v);
        assert!((x[0] - Vector3::new(0.5, -2.5, 0.25)).norm() < 1e-12);
        let mut nf = vec![Vector3::zeros(); 5];
        let mut nm = vec![Vector3::zeros(); 5];
        set.add_loads(&pos, &x, &[Vector3::new(0.0, 0.0, 1.0)], &mut nf, &mut nm);
        assert!(nf.iter().all(|f| f.norm() == 0.0));
    }
}

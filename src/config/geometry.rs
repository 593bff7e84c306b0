//! Reference-line geometry of members (straight segments, circular arc, list of points): their
//! TOML form and their discretisation; and the section mass matrix built from convenience
//! properties.
//!
//! Both are part of validation: the node positions of a member are what the zero-length, join and
//! connectivity checks look at, and the section mass matrix is what the positive-definiteness
//! check looks at. The beam model (`crate::structure`) is built from their results and uses
//! [`section_mass_matrix`] for its nodal rigid bodies, so the formula is written once, here.

use super::Violations;
use crate::rotation::{exp_crv, skew};
use nalgebra::{Matrix3, Matrix6, Vector3};
use serde::Deserialize;

/// `[[structure.members]]`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawMember {
    pub name: String,
    /// Name of the member's section.
    pub section: String,
    /// Name of the node at the member's start (shared names join members).
    pub start_node: String,
    /// Name of the node at the member's end.
    pub end_node: String,
    /// Number of elements (required with `straight_m` and `arc`; with `points_m` it is implied).
    pub elements: Option<usize>,
    /// Vector (a components) whose part normal to the reference line is the section's local y.
    pub section_y_axis: [f64; 3],
    /// Reference line as straight segments through these vertices (a components), m.
    pub straight_m: Option<Vec<[f64; 3]>>,
    /// Reference line as a circular arc.
    pub arc: Option<RawArc>,
    /// Reference line given node by node (a components), m.
    pub points_m: Option<Vec<[f64; 3]>>,
}

/// A circular arc: `start_m` swept by `angle_deg` about `axis` through `centre_m` (right-hand rule).
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawArc {
    pub start_m: [f64; 3],
    pub centre_m: [f64; 3],
    pub axis: [f64; 3],
    pub angle_deg: f64,
}

/// Section mass matrix per unit length about the reference line, Eq. (2) of the paper:
/// `[[m I, −m ξ̃], [m ξ̃, J_ref]]`, with `ξ` the mass-axis offset and `J_ref` the inertia about the
/// reference line (it already includes the `m (ξᵀξ I − ξ ξᵀ)` of the offset). The kinetic energy
/// density `½ m |V + Ω × ξ|² + ½ Ωᵀ J_cg Ω` expands to exactly this form.
pub fn section_mass_matrix(
    mass_per_length_kg_m: f64,
    inertia_ref_kg_m: &Matrix3<f64>,
    offset_m: &Vector3<f64>,
) -> Matrix6<f64> {
    let m = mass_per_length_kg_m;
    let s = skew(offset_m) * m;
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(Matrix3::identity() * m));
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-s));
    out.fixed_view_mut::<3, 3>(3, 0).copy_from(&s);
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(inertia_ref_kg_m);
    out
}

fn v3(a: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// Splits `elements` among segments in proportion to their lengths (largest remainder), at least
/// one each.
fn split_elements(lengths: &[f64], elements: usize) -> Vec<usize> {
    let total: f64 = lengths.iter().sum();
    let mut counts: Vec<usize> = lengths
        .iter()
        .map(|l| ((l / total) * elements as f64).floor().max(1.0) as usize)
        .collect();
    while counts.iter().sum::<usize>() < elements {
        // Give one more to the segment with the longest elements.
        let mut best = 0;
        for i in 1..counts.len() {
            if lengths[i] / counts[i] as f64 > lengths[best] / counts[best] as f64 {
                best = i;
            }
        }
        counts[best] += 1;
    }
    counts
}

/// Node positions of a member from start to end, or `None` with the violations recorded.
pub(super) fn discretise_member(
    m: &RawMember,
    path: &str,
    v: &mut Violations,
) -> Option<Vec<Vector3<f64>>> {
    let given = [
        m.straight_m.is_some(),
        m.arc.is_some(),
        m.points_m.is_some(),
    ];
    if given.iter().filter(|g| **g).count() != 1 {
        v.push(
            path,
            format!(
                "needs exactly one reference line: straight_m, arc or points_m (got straight_m {}, arc {}, points_m {})",
                given[0], given[1], given[2]
            ),
        );
        return None;
    }
    if let Some(points) = &m.points_m {
        return points_line(points, m.elements, path, v);
    }
    let Some(elements) = m.elements else {
        v.push(
            format!("{path}.elements"),
            "is required with straight_m or arc (missing)",
        );
        return None;
    };
    if !v.count_in(&format!("{path}.elements"), elements, 1, 10_000) {
        return None;
    }
    if let Some(vertices) = &m.straight_m {
        return straight_line(vertices, elements, path, v);
    }
    arc_line(m.arc.as_ref()?, elements, path, v)
}

/// `points_m`: the nodes themselves; `elements`, if given, must agree with their number.
fn points_line(
    points: &[[f64; 3]],
    elements: Option<usize>,
    path: &str,
    v: &mut Violations,
) -> Option<Vec<Vector3<f64>>> {
    if points.len() < 2 {
        v.push(
            format!("{path}.points_m"),
            format!("must hold at least 2 points (got {})", points.len()),
        );
        return None;
    }
    if let Some(e) = elements {
        if e != points.len() - 1 {
            v.push(
                format!("{path}.elements"),
                format!(
                    "must equal the number of points_m minus one, {} (got {e})",
                    points.len() - 1
                ),
            );
            return None;
        }
    }
    let flat: Vec<f64> = points.iter().flatten().copied().collect();
    if !v.finite_vec(&format!("{path}.points_m"), &flat, "metres") {
        return None;
    }
    Some(points.iter().map(v3).collect())
}

/// `straight_m`: `elements` equal elements shared among the segments by length.
fn straight_line(
    vertices: &[[f64; 3]],
    elements: usize,
    path: &str,
    v: &mut Violations,
) -> Option<Vec<Vector3<f64>>> {
    let flat: Vec<f64> = vertices.iter().flatten().copied().collect();
    if !v.finite_vec(&format!("{path}.straight_m"), &flat, "metres") {
        return None;
    }
    if vertices.len() < 2 || vertices.len() - 1 > elements {
        v.push(
            format!("{path}.straight_m"),
            format!(
                "must hold at least 2 vertices and no more segments than elements ({elements}) (got {} vertices)",
                vertices.len()
            ),
        );
        return None;
    }
    let pts: Vec<Vector3<f64>> = vertices.iter().map(v3).collect();
    let lengths: Vec<f64> = pts.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
    if let Some(s) = lengths.iter().position(|l| l.is_nan() || *l <= 1e-9) {
        v.push(
            format!("{path}.straight_m"),
            format!(
                "segment {s} has zero length (vertices {:?} and {:?})",
                vertices[s],
                vertices[s + 1]
            ),
        );
        return None;
    }
    let counts = split_elements(&lengths, elements);
    let mut out = vec![pts[0]];
    for (s, n) in counts.iter().enumerate() {
        for k in 1..=*n {
            let t = k as f64 / *n as f64;
            out.push(pts[s] + (pts[s + 1] - pts[s]) * t);
        }
    }
    Some(out)
}

/// `arc`: `elements` equal steps of the angle.
fn arc_line(
    arc: &RawArc,
    elements: usize,
    path: &str,
    v: &mut Violations,
) -> Option<Vec<Vector3<f64>>> {
    let axis = v3(&arc.axis);
    let start = v3(&arc.start_m);
    let centre = v3(&arc.centre_m);
    let flat: Vec<f64> = arc
        .start_m
        .iter()
        .chain(arc.centre_m.iter())
        .chain(arc.axis.iter())
        .copied()
        .collect();
    if !v.finite_vec(&format!("{path}.arc"), &flat, "metres") {
        return None;
    }
    let radius_vec = start - centre;
    if axis.norm() == 0.0 || radius_vec.cross(&axis.normalize()).norm() < 1e-9 {
        v.push(
            format!("{path}.arc"),
            format!(
                "needs a non-zero axis and a start point off the axis (got axis {:?}, start {:?}, centre {:?})",
                arc.axis, arc.start_m, arc.centre_m
            ),
        );
        return None;
    }
    if !(arc.angle_deg.is_finite() && arc.angle_deg.abs() > 0.0 && arc.angle_deg.abs() <= 360.0) {
        v.push(
            format!("{path}.arc.angle_deg"),
            format!(
                "must be non-zero and within ±360 degrees (got {})",
                arc.angle_deg
            ),
        );
        return None;
    }
    let n = axis.normalize();
    let angle = arc.angle_deg.to_radians();
    Some(
        (0..=elements)
            .map(|k| centre + exp_crv(&(n * (angle * k as f64 / elements as f64))) * radius_vec)
            .collect(),
    )
}

//! Geometry of the beam model built from a validated configuration: the section frame of an
//! element and the nodal rigid bodies (section mass lumped at the element ends, lumped masses),
//! written in the node triads.
//!
//! The members' node positions and the section mass matrices come validated from
//! [`crate::config::structure`]; [`section_mass_matrix`] is the configuration's formula, re-exported
//! here because the nodal bodies of lumped masses have the same layout.

use crate::config::structure::LumpedMassConfig;
use nalgebra::{Matrix3, Matrix6, Vector3};

use super::rotation::{from_columns, skew};

pub use crate::config::geometry::section_mass_matrix;

/// Section frame of an element: x along its chord `dx`, y the part of `y_hint` normal to it,
/// z = x × y (columns, a components).
pub(crate) fn section_frame(dx: &Vector3<f64>, y_hint: &Vector3<f64>) -> Matrix3<f64> {
    let x = dx.normalize();
    let y = (y_hint - x * y_hint.dot(&x)).normalize();
    let z = x.cross(&y);
    from_columns(&x, &y, &z)
}

/// Half an element's section mass (per unit length `mass`, element length `length_m`), turned
/// from the section frame into a node triad by `node_to_section` (triad axes to section axes).
pub(crate) fn half_element_mass_in_triad(
    node_to_section: &Matrix3<f64>,
    mass: &Matrix6<f64>,
    length_m: f64,
) -> Matrix6<f64> {
    let mut t = Matrix6::zeros();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(node_to_section);
    t.fixed_view_mut::<3, 3>(3, 3).copy_from(node_to_section);
    t * mass * t.transpose() * (0.5 * length_m)
}

/// Rigid body of a lumped mass about its node in the node's triad axes, `c0` the triad's
/// undeformed `c_a_from_b`: the offset and the inertia about the mass's centre (given in a) are
/// turned into the triad and the inertia moved to the node (parallel axes).
pub(crate) fn lumped_mass_in_triad(l: &LumpedMassConfig, c0: &Matrix3<f64>) -> Matrix6<f64> {
    let offset_b = c0.transpose() * l.offset_a_m;
    let j_cg_b = c0.transpose() * l.inertia_a_kg_m2 * c0;
    let s = skew(&offset_b);
    let j_ref = j_cg_b + s.transpose() * s * l.mass_kg;
    section_mass_matrix(l.mass_kg, &j_ref, &offset_b)
}

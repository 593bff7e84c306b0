//! Inertia of the nodal rigid bodies in the moving body frame `a`: the inertial and gyroscopic
//! terms of Eq. (19) of the paper, from the kinetic energy density of Eq. (2) with the inertial
//! velocities of Eq. (3).
//!
//! For a node at `R` (a components) with triad `C = C_aB`, velocity `Ṙ` and acceleration `R̈`
//! relative to `a`, and section angular velocity `w` relative to `a` (B components, `Ċ = C skew(w)`):
//! - `V_B = Cᵀ (v_a + ω_a × R + Ṙ)` and `Ω_B = w + Cᵀ ω_a` (Eq. (3));
//! - momenta `(P, H) = M (V_B, Ω_B)` with the nodal 6x6 mass `M` about the node (Eq. (2));
//! - Newton–Euler about the moving node: `f = Ṗ + Ω × P`, `m = Ḣ + Ω × H + V × P` (B components),
//!   with `V̇_B = −w × V_B + Cᵀ (a_0 − ω_a × v_a + α_a × R + ω_a × Ṙ + R̈)` and
//!   `Ω̇_B = ẇ − w × Cᵀω_a + Cᵀ α_a`, where `a_0` is the inertial acceleration of the origin of `a`.
//!
//! The nodal inertial load returned is `(C f, C m)` in a components; it moves to the left-hand side
//! of the equations of motion.

use super::BodyMotion;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// Relative kinematics of one node.
#[derive(Debug, Clone, Copy)]
pub struct NodeMotion {
    pub position_a: Vector3<f64>,
    pub rotation: Matrix3<f64>,
    pub velocity_a: Vector3<f64>,
    pub acceleration_a: Vector3<f64>,
    pub angular_velocity_b: Vector3<f64>,
    pub angular_acceleration_b: Vector3<f64>,
}

fn split(m: &Matrix6<f64>) -> (Matrix3<f64>, Matrix3<f64>, Matrix3<f64>, Matrix3<f64>) {
    (
        m.fixed_view::<3, 3>(0, 0).into_owned(),
        m.fixed_view::<3, 3>(0, 3).into_owned(),
        m.fixed_view::<3, 3>(3, 0).into_owned(),
        m.fixed_view::<3, 3>(3, 3).into_owned(),
    )
}

/// Inertial velocities `(V_B, Ω_B)` of a node (Eq. (3) of the paper).
#[inline]
pub fn inertial_velocity_b(n: &NodeMotion, body: &BodyMotion) -> (Vector3<f64>, Vector3<f64>) {
    let ct = n.rotation.transpose();
    let v_a = body.velocity_a + body.angular_velocity_a.cross(&n.position_a) + n.velocity_a;
    (
        ct * v_a,
        n.angular_velocity_b + ct * body.angular_velocity_a,
    )
}

/// Inertial force and moment about the node (a components) of a nodal body of mass `m`.
#[inline]
pub fn inertial_load_a(m: &Matrix6<f64>, n: &NodeMotion, body: &BodyMotion) -> Vector6<f64> {
    let (mvv, mvw, mwv, mww) = split(m);
    let ct = n.rotation.transpose();
    let (v_b, w_b) = inertial_velocity_b(n, body);
    let w = n.angular_velocity_b;
    let omega_a = body.angular_velocity_a;
    let vdot_a = body.acceleration_a - omega_a.cross(&body.velocity_a)
        + body.angular_acceleration_a.cross(&n.position_a)
        + omega_a.cross(&n.velocity_a)
        + n.acceleration_a;
    let vdot_b = -w.cross(&v_b) + ct * vdot_a;
    let wdot_b =
        n.angular_acceleration_b - w.cross(&(ct * omega_a)) + ct * body.angular_acceleration_a;
    let p = mvv * v_b + mvw * w_b;
    let h = mwv * v_b + mww * w_b;
    let pdot = mvv * vdot_b + mvw * wdot_b;
    let hdot = mwv * vdot_b + mww * wdot_b;
    let f = pdot + w_b.cross(&p);
    let mo = hdot + w_b.cross(&h) + v_b.cross(&p);
    let mut out = Vector6::zeros();
    out.fixed_rows_mut::<3>(0).copy_from(&(n.rotation * f));
    out.fixed_rows_mut::<3>(3).copy_from(&(n.rotation * mo));
    out
}

/// Kinetic energy `½ (V, Ω)ᵀ M (V, Ω)` of a nodal body with inertial velocities, J (Eq. (2)).
pub fn kinetic_energy(m: &Matrix6<f64>, n: &NodeMotion, body: &BodyMotion) -> f64 {
    let (v, w) = inertial_velocity_b(n, body);
    let mut x = Vector6::zeros();
    x.fixed_rows_mut::<3>(0).copy_from(&v);
    x.fixed_rows_mut::<3>(3).copy_from(&w);
    0.5 * x.dot(&(m * x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::geometry::section_mass_matrix;
    use crate::structure::rotation::exp_crv;

    /// A point mass at rest in a frame spinning steadily about z feels the centrifugal load
    /// `m ω² r` outwards (inertial load = −m ω² r, pointing inwards, on the left-hand side).
    #[test]
    fn centrifugal_load_of_a_spinning_frame() {
        let m = section_mass_matrix(2.0, &Matrix3::identity(), &Vector3::zeros());
        let n = NodeMotion {
            position_a: Vector3::new(3.0, 0.0, 0.0),
            rotation: exp_crv(&Vector3::new(0.3, 0.2, 0.1)),
            velocity_a: Vector3::zeros(),
            acceleration_a: Vector3::zeros(),
            angular_velocity_b: Vector3::zeros(),
            angular_acceleration_b: Vector3::zeros(),
        };
        let body = BodyMotion {
            angular_velocity_a: Vector3::new(0.0, 0.0, 2.0),
            ..BodyMotion::default()
        };
        let f = inertial_load_a(&m, &n, &body);
        // m ω² r = 2 * 4 * 3 = 24, towards the axis.
        assert!((f[0] + 24.0).abs() < 1e-12 && f[1].abs() < 1e-12 && f[2].abs() < 1e-12);
    }
}

//! The beam's state: nodal positions and rotations with their first and second time derivatives,
//! relative to the body frame `a`.

use super::rotation::log_crv;
use super::Beam;
use nalgebra::{Matrix3, Vector3};

/// Positions, rotations, velocities and accelerations of every node, relative to `a`.
///
/// Rotational rates are held in the section's own (material, B) axes, as the Newmark scheme on
/// rotations uses them ([`super::newmark`]); the accessors return them in `a` components.
/// `clone_from` reuses the buffers (no reallocation once sized).
#[derive(Debug, PartialEq)]
pub struct BeamState {
    pub(crate) position_a: Vec<Vector3<f64>>,
    /// `c_a_from_b` of each node triad, including its initial orientation.
    pub(crate) rotation: Vec<Matrix3<f64>>,
    pub(crate) velocity_a: Vec<Vector3<f64>>,
    pub(crate) acceleration_a: Vec<Vector3<f64>>,
    /// Angular velocity of the section relative to `a`, B components.
    pub(crate) angular_velocity_b: Vec<Vector3<f64>>,
    /// Its time derivative (of the B components), B components.
    pub(crate) angular_acceleration_b: Vec<Vector3<f64>>,
    pub(crate) reference_position_a: Vec<Vector3<f64>>,
}

impl Clone for BeamState {
    fn clone(&self) -> Self {
        Self {
            position_a: self.position_a.clone(),
            rotation: self.rotation.clone(),
            velocity_a: self.velocity_a.clone(),
            acceleration_a: self.acceleration_a.clone(),
            angular_velocity_b: self.angular_velocity_b.clone(),
            angular_acceleration_b: self.angular_acceleration_b.clone(),
            reference_position_a: self.reference_position_a.clone(),
        }
    }
    /// Field by field, so that buffers of the same size are reused (no allocation): the derived
    /// `clone_from` would build a new state and drop the old one.
    fn clone_from(&mut self, source: &Self) {
        self.position_a.clone_from(&source.position_a);
        self.rotation.clone_from(&source.rotation);
        self.velocity_a.clone_from(&source.velocity_a);
        self.acceleration_a.clone_from(&source.acceleration_a);
        self.angular_velocity_b
            .clone_from(&source.angular_velocity_b);
        self.angular_acceleration_b
            .clone_from(&source.angular_acceleration_b);
        self.reference_position_a
            .clone_from(&source.reference_position_a);
    }
}

impl BeamState {
    /// The undeformed structure at rest.
    pub fn undeformed(beam: &Beam) -> Self {
        let n = beam.node_count();
        Self {
            position_a: beam.reference_position_a.clone(),
            rotation: beam.reference_rotation.clone(),
            velocity_a: vec![Vector3::zeros(); n],
            acceleration_a: vec![Vector3::zeros(); n],
            angular_velocity_b: vec![Vector3::zeros(); n],
            angular_acceleration_b: vec![Vector3::zeros(); n],
            reference_position_a: beam.reference_position_a.clone(),
        }
    }
    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.position_a.len()
    }
    /// Position of `node`, a components, m.
    pub fn position_a(&self, node: usize) -> Vector3<f64> {
        self.position_a[node]
    }
    /// Displacement of `node` from the undeformed position, a components, m.
    pub fn displacement_a(&self, node: usize) -> Vector3<f64> {
        self.position_a[node] - self.reference_position_a[node]
    }
    /// Rotation of the deformed section frame B of `node` into `a`, including the initial
    /// orientation: a point at section offset `o_b` sits at `position_a + c_a_from_b * o_b`.
    pub fn c_a_from_b(&self, node: usize) -> Matrix3<f64> {
        self.rotation[node]
    }
    /// Total CRV of `c_a_from_b` (angle within [0, π]), the paper's Ψ of Eq. (4).
    pub fn crv(&self, node: usize) -> Vector3<f64> {
        log_crv(&self.rotation[node])
    }
    /// Velocity of `node` relative to `a`, a components, m/s.
    pub fn velocity_a(&self, node: usize) -> Vector3<f64> {
        self.velocity_a[node]
    }
    /// Acceleration of `node` relative to `a` (second derivative of its a components), m/s².
    pub fn acceleration_a(&self, node: usize) -> Vector3<f64> {
        self.acceleration_a[node]
    }
    /// Angular velocity of the section of `node` relative to `a`, a components, rad/s.
    pub fn angular_velocity_a(&self, node: usize) -> Vector3<f64> {
        self.rotation[node] * self.angular_velocity_b[node]
    }
    /// Angular velocity of the section relative to `a`, in its own B components, rad/s.
    pub fn angular_velocity_b(&self, node: usize) -> Vector3<f64> {
        self.angular_velocity_b[node]
    }
    /// Sets the velocity of `node` relative to a (a components) and its angular velocity
    /// relative to a (a components); for initial conditions.
    pub fn set_velocity(
        &mut self,
        node: usize,
        velocity_a: Vector3<f64>,
        angular_velocity_a: Vector3<f64>,
    ) {
        self.velocity_a[node] = velocity_a;
        self.angular_velocity_b[node] = self.rotation[node].transpose() * angular_velocity_a;
    }
    /// Sets every rate and acceleration to zero (keeps the configuration).
    pub fn set_at_rest(&mut self) {
        for v in self
            .velocity_a
            .iter_mut()
            .chain(self.acceleration_a.iter_mut())
            .chain(self.angular_velocity_b.iter_mut())
            .chain(self.angular_acceleration_b.iter_mut())
        {
            *v = Vector3::zeros();
        }
    }
    /// Largest nodal displacement magnitude from the undeformed shape, m.
    pub fn max_displacement_m(&self) -> f64 {
        (0..self.node_count())
            .map(|i| self.displacement_a(i).norm())
            .fold(0.0, f64::max)
    }
}

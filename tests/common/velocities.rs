//! Owned structure-of-arrays velocity buffers for the kernel and treecode tests.

#![allow(dead_code)] // each test binary uses the part it needs

use aeroplant::aero::simd::VelocitySlicesMut;

/// Velocities at a set of points, one array per component.
pub struct Vel {
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub w: Vec<f64>,
}

impl Vel {
    pub fn zeros(n: usize) -> Self {
        Self {
            u: vec![0.0; n],
            v: vec![0.0; n],
            w: vec![0.0; n],
        }
    }
    /// The mutable view the kernels write into.
    pub fn view(&mut self) -> VelocitySlicesMut<'_> {
        VelocitySlicesMut {
            u: &mut self.u,
            v: &mut self.v,
            w: &mut self.w,
        }
    }
    /// |v| at point `i`.
    pub fn norm(&self, i: usize) -> f64 {
        (self.u[i].powi(2) + self.v[i].powi(2) + self.w[i].powi(2)).sqrt()
    }
    /// |self − o| at point `i`.
    pub fn diff(&self, o: &Vel, i: usize) -> f64 {
        ((self.u[i] - o.u[i]).powi(2) + (self.v[i] - o.v[i]).powi(2) + (self.w[i] - o.w[i]).powi(2))
            .sqrt()
    }
    /// Largest |self − reference| over the points divided by the largest |reference|.
    pub fn error_vs(&self, reference: &Vel) -> f64 {
        let (mut max_d, mut max_v) = (0.0f64, 0.0f64);
        for i in 0..self.u.len() {
            max_d = max_d.max(self.diff(reference, i));
            max_v = max_v.max(reference.norm(i));
        }
        max_d / max_v
    }
}

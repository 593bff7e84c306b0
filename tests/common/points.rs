//! Comparisons of point sets (wake grids) for the UVLM tests.

#![allow(dead_code)] // each test binary uses the part it needs

use nalgebra::Vector3;

/// Largest distance between corresponding points of two equally long sets, m.
pub fn max_dist(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max)
}

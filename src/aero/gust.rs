//! Gust fields ([`GustCommand`]): vertical (along +z of G) velocity of the air, travelling
//! with the air.
//!
//! A "1 − cos" gust (e.g. CS-25.341 shape): `w = A/2 (1 − cos(2π ξ / L))` for `0 ≤ ξ ≤ L`,
//! zero elsewhere, with `ξ = x_front(t) − x_G` the distance the gust front has travelled past the
//! inertial point `x_G`, and `x_front(t) = front_x_m + u_x t` where `u` is the free stream
//! expressed in G (the air carries the gust). A constant gust is `w = A` everywhere.

// Comparisons are written `!(x > limit)` on purpose: NaN must fail them.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::plant_io::{GustCommand, GustKind};
use nalgebra::{Matrix3, Vector3};

/// Gust velocity, in a components, at the body-frame point `x_a`.
///
/// `position_g` is the origin of a in G, `c_g_from_a` rotates a components into G, and
/// `freestream_a` is the free stream in a (the velocity the air carries the gust with).
#[inline]
pub fn gust_velocity_a(
    gust: &GustCommand,
    x_a: Vector3<f64>,
    position_g: &Vector3<f64>,
    c_g_from_a: &Matrix3<f64>,
    freestream_a: &Vector3<f64>,
    time_s: f64,
) -> Vector3<f64> {
    let w_m_s = match gust.kind {
        GustKind::None => return Vector3::zeros(),
        GustKind::Constant => gust.amplitude_m_s,
        GustKind::OneMinusCosine => {
            if !(gust.length_m > 0.0) {
                return Vector3::zeros();
            }
            let x_g = position_g + c_g_from_a * x_a;
            let u_g = c_g_from_a * freestream_a;
            let front = gust.front_x_m + u_g.x * time_s;
            let xi = front - x_g.x;
            if (0.0..=gust.length_m).contains(&xi) {
                0.5 * gust.amplitude_m_s
                    * (1.0 - (2.0 * std::f64::consts::PI * xi / gust.length_m).cos())
            } else {
                0.0
            }
        }
    };
    // (0, 0, w) in G, expressed in a.
    c_g_from_a.transpose() * Vector3::new(0.0, 0.0, w_m_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Peak of the 1 − cos gust at ξ = L/2 is the amplitude; zero before the front arrives.
    #[test]
    fn one_minus_cosine_shape() {
        let g = GustCommand {
            kind: GustKind::OneMinusCosine,
            amplitude_m_s: 2.0,
            length_m: 10.0,
            front_x_m: 0.0,
        };
        let id = Matrix3::identity();
        let u = Vector3::new(5.0, 0.0, 0.0);
        let at = |x: f64, t: f64| {
            gust_velocity_a(&g, Vector3::new(x, 0.0, 0.0), &Vector3::zeros(), &id, &u, t).z
        };
        assert!((at(0.0, 1.0) - 2.0).abs() < 1e-12); // front at x = 5, ξ = 5 = L/2
        assert_eq!(at(6.0, 1.0), 0.0); // not reached yet
        assert!(at(-6.0, 1.0).abs() < 1e-12); // passed: ξ = 11 > L
    }
}

//! Rotation maths: the Cartesian rotation vector (CRV) of Géradin & Cardona, its exponential and
//! logarithm maps, and the tangent operators that relate a change of the CRV to an incremental
//! rotation. Shared by the beam ([`crate::structure`]) and the configuration, whose arc members'
//! nodes are laid out by the same Rodrigues formula.
//!
//! Conventions: a CRV `psi` with angle `|psi|` about the unit axis `psi/|psi|` maps to the rotation
//! matrix `exp(skew(psi))` (Rodrigues' formula). `exp(skew(psi))` rotates vectors actively; used as
//! `c_a_from_b` it takes components in the rotated frame into the fixed one.
//!
//! Left Jacobian (Barfoot, "State Estimation for Robotics", Eq. 7.86):
//! `exp(skew(psi + d)) = exp(skew(J_L(psi) d)) exp(skew(psi))` to first order in `d`, with
//! `J_L = I + (1 − cos θ)/θ² Ψ + (θ − sin θ)/θ³ Ψ²`, `Ψ = skew(psi)`, `θ = |psi|`. The paper's tangent
//! operator `T(Ψ)` of Eq. (3) is its transpose `J_L(−psi) = J_L(psi)ᵀ`, the right Jacobian.

use nalgebra::{Matrix3, Vector3};

/// Angle below which the series expansions replace the closed forms.
const SMALL_ANGLE_RAD: f64 = 1e-4;

/// Skew-symmetric matrix of `v`: `skew(v) * w = v × w`.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rodrigues' formula: the rotation matrix of the CRV `psi`.
#[inline]
pub fn exp_crv(psi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = psi.norm_squared();
    let theta = theta2.sqrt();
    let (a, b) = if theta < SMALL_ANGLE_RAD {
        (1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0)
    } else {
        (theta.sin() / theta, (1.0 - theta.cos()) / theta2)
    };
    let k = skew(psi);
    Matrix3::identity() + k * a + k * k * b
}

/// Logarithm map: the CRV (angle in `[0, π]`) of the rotation matrix `c`.
///
/// Near π the axis is taken from the symmetric part of `c` (the antisymmetric part vanishes).
pub fn log_crv(c: &Matrix3<f64>) -> Vector3<f64> {
    let trace = c[(0, 0)] + c[(1, 1)] + c[(2, 2)];
    let cos_theta = ((trace - 1.0) * 0.5).clamp(-1.0, 1.0);
    let w = Vector3::new(
        c[(2, 1)] - c[(1, 2)],
        c[(0, 2)] - c[(2, 0)],
        c[(1, 0)] - c[(0, 1)],
    ) * 0.5;
    let sin_theta = w.norm();
    let theta = sin_theta.atan2(cos_theta);
    if theta < SMALL_ANGLE_RAD {
        // sin θ / θ ≈ 1 − θ²/6.
        return w * (1.0 + theta * theta / 6.0);
    }
    if theta < std::f64::consts::PI - 1e-3 {
        return w * (theta / sin_theta);
    }
    // Close to π: c ≈ 2 n nᵀ − I + sin θ skew(n). Take the axis from the largest diagonal term of
    // the symmetric part, sign from the antisymmetric part.
    let s = (c + c.transpose()) * 0.5;
    let b = (s - Matrix3::identity() * cos_theta) / (1.0 - cos_theta);
    let mut k = 0;
    for i in 1..3 {
        if b[(i, i)] > b[(k, k)] {
            k = i;
        }
    }
    let mut n = Vector3::new(b[(0, k)], b[(1, k)], b[(2, k)]);
    n /= n.norm();
    if n.dot(&w) < 0.0 {
        n = -n;
    }
    n * theta
}

/// Left Jacobian `J_L(psi)` of the exponential map (see the module documentation).
#[inline]
pub fn left_jacobian(psi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = psi.norm_squared();
    let theta = theta2.sqrt();
    let (a, b) = if theta < SMALL_ANGLE_RAD {
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        (
            (1.0 - theta.cos()) / theta2,
            (theta - theta.sin()) / (theta2 * theta),
        )
    };
    let k = skew(psi);
    Matrix3::identity() + k * a + k * k * b
}

/// Inverse of the left Jacobian:
/// `J_L⁻¹ = I − Ψ/2 + (1/θ² − (1 + cos θ)/(2 θ sin θ)) Ψ²` (singular at θ = 2π).
#[inline]
pub fn left_jacobian_inverse(psi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = psi.norm_squared();
    let theta = theta2.sqrt();
    let b = if theta < SMALL_ANGLE_RAD {
        1.0 / 12.0 + theta2 / 720.0
    } else {
        1.0 / theta2 - (1.0 + theta.cos()) / (2.0 * theta * theta.sin())
    };
    let k = skew(psi);
    Matrix3::identity() - k * 0.5 + k * k * b
}

/// The three operators the element needs from its relative rotation `Φ`, sharing one `sin_cos`
/// of the half angle: `(J_L(Φ)⁻¹, exp(Φ/2), J_L(Φ/2))`. With `s = sin(θ/2)`, `c = cos(θ/2)`:
/// on `Ψ = skew(Φ)` and `Ψ²`, `J_L(Φ)⁻¹` has `−½` and `1/θ² − c/(2θ s)`; `exp(Φ/2)` has `s/θ` and
/// `(1 − c)/θ²`; `J_L(Φ/2)` has `2(1 − c)/θ²` and `2(θ/2 − s)/θ³`.
#[inline]
pub fn half_angle_operators(phi: &Vector3<f64>) -> (Matrix3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let theta2 = phi.norm_squared();
    let theta = theta2.sqrt();
    let (b_inv, a_exp, b_exp, a_jl, b_jl) = if theta < SMALL_ANGLE_RAD {
        let q2 = theta2 * 0.25; // (θ/2)²
        (
            1.0 / 12.0 + theta2 / 720.0,
            (1.0 - q2 / 6.0) * 0.5,
            (0.5 - q2 / 24.0) * 0.25,
            (0.5 - q2 / 24.0) * 0.5,
            (1.0 / 6.0 - q2 / 120.0) * 0.25,
        )
    } else {
        let (s, c) = (0.5 * theta).sin_cos();
        let one_minus_c = 2.0 * (0.25 * theta).sin().powi(2);
        (
            1.0 / theta2 - c / (2.0 * theta * s),
            s / theta,
            one_minus_c / theta2,
            2.0 * one_minus_c / theta2,
            2.0 * (0.5 * theta - s) / (theta2 * theta),
        )
    };
    // Coefficients above multiply Ψ and Ψ² of the full Φ (the half-angle factors are folded in).
    let k = skew(phi);
    let k2 = k * k;
    let id = Matrix3::identity();
    (
        id - k * 0.5 + k2 * b_inv,
        id + k * a_exp + k2 * b_exp,
        id + k * a_jl + k2 * b_jl,
    )
}

/// Rotation matrix whose columns are the unit vectors `x`, `y`, `z` (assumed orthonormal).
#[inline]
pub fn from_columns(x: &Vector3<f64>, y: &Vector3<f64>, z: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::from_columns(&[*x, *y, *z])
}

/// Re-orthonormalises a nearly orthogonal matrix (one Newton step of the polar decomposition),
/// used after many incremental updates to stop round-off drift.
#[inline]
pub fn reorthonormalise(c: &Matrix3<f64>) -> Matrix3<f64> {
    match c.try_inverse() {
        Some(inv) => (c + inv.transpose()) * 0.5,
        None => *c,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Matrix3<f64>, b: &Matrix3<f64>, tol: f64) -> bool {
        (a - b).abs().max() < tol
    }

    #[test]
    fn exp_log_round_trip_over_angles() {
        for &angle in &[
            0.0,
            1e-6,
            1e-3,
            0.5,
            2.0,
            3.0,
            3.1414,
            std::f64::consts::PI - 1e-6,
        ] {
            let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
            let psi = axis * angle;
            let back = log_crv(&exp_crv(&psi));
            assert!(
                (back - psi).norm() < 1e-7,
                "angle {angle}: {back:?} vs {psi:?}"
            );
        }
    }

    #[test]
    fn half_angle_operators_match_the_separate_maps() {
        for &angle in &[0.0, 1e-5, 1e-3, 0.3, 1.5, 3.0] {
            let phi = Vector3::new(-0.2, 0.9, 0.4).normalize() * angle;
            let (jli, e, jl) = half_angle_operators(&phi);
            assert!(
                close(&jli, &left_jacobian_inverse(&phi), 1e-12),
                "J_L^-1 at {angle}"
            );
            assert!(close(&e, &exp_crv(&(phi * 0.5)), 1e-12), "exp at {angle}");
            assert!(
                close(&jl, &left_jacobian(&(phi * 0.5)), 1e-12),
                "J_L at {angle}"
            );
        }
    }

    #[test]
    fn left_jacobian_matches_finite_difference_and_inverse() {
        let psi = Vector3::new(0.4, -1.1, 0.7);
        let jl = left_jacobian(&psi);
        let h = 1e-6;
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = h;
            // exp(psi + d) exp(psi)^T ≈ exp(skew(J_L d))
            let rel = exp_crv(&(psi + d)) * exp_crv(&psi).transpose();
            let v = log_crv(&rel) / h;
            let col = jl.column(k);
            assert!((v - col).norm() < 1e-5, "column {k}");
        }
        assert!(close(
            &(jl * left_jacobian_inverse(&psi)),
            &Matrix3::identity(),
            1e-12
        ));
    }
}

//! Gradients of the offset-core Biot–Savart kernels ([`crate::aero::biot_savart`]) with
//! respect to the evaluation point and the segment's end points, for the linearised UVLM.
//!
//! Finite segment `a → b`, `r1 = p − a`, `r2 = p − b`, `κ = r_c²` (the stored core parameter
//! is `κ |b − a|²`), per unit circulation and without the 1/(4π) factor:
//!
//! `v = (r1 × r2) f`, `f = (|r1| + |r2|) / d`,
//! `d = |r1||r2| (|r1||r2| + r1·r2) + κ |r1 − r2|²`,
//!
//! so, with `c = r1 × r2`,
//! `∂v/∂r1 = c ⊗ ∂f/∂r1 − f [r2]×`, `∂v/∂r2 = c ⊗ ∂f/∂r2 + f [r1]×`,
//! `∂f/∂r1 = r1 / (|r1| d) − (f / d) ∂d/∂r1`,
//! `∂d/∂r1 = 2|r2|² r1 + (|r2| r1·r2 / |r1|) r1 + |r1||r2| r2 + 2κ (r1 − r2)` (and the mirror
//! image for `r2`). The kernel depends on `p`, `a`, `b` through `r1`, `r2` only, so
//! `∂v/∂p = ∂v/∂r1 + ∂v/∂r2`, `∂v/∂a = −∂v/∂r1`, `∂v/∂b = −∂v/∂r2`.
//!
//! Semi-infinite leg from `a` along the unit `e`: `v = c g q`, `c = e × r1`, `g = 1 + e·r1/|r1|`,
//! `q = 1 / (|c|² + r_c²)`; only `∂v/∂p` is needed (the legs start on the frozen wake).

#![allow(clippy::many_single_char_names)]

use super::super::biot_savart::INV_FOUR_PI;
use nalgebra::{Matrix3, Vector3};

/// Below this the kernel's denominator counts as zero, as in the evaluation kernels.
const TINY: f64 = 1e-300;

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Velocity per unit circulation induced at `p` by the segment `a → b` with the offset core of
/// radius² `kappa`, and its Jacobians `(∂v/∂p, ∂v/∂a, ∂v/∂b)` (all including 1/(4π)).
pub fn segment_with_gradient(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    kappa: f64,
) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let r1 = p - a;
    let r2 = p - b;
    let c = r1.cross(&r2);
    let n1 = r1.norm();
    let n2 = r2.norm();
    let dot = r1.dot(&r2);
    let r0 = r1 - r2;
    let d = n1 * n2 * (n1 * n2 + dot) + kappa * r0.norm_squared();
    if !(d > TINY) || !(n1 > TINY) || !(n2 > TINY) {
        let z = Matrix3::zeros();
        return (Vector3::zeros(), z, z, z);
    }
    let f = (n1 + n2) / d;
    let dd1 = r1 * (2.0 * n2 * n2 + n2 * dot / n1) + r2 * (n1 * n2) + r0 * (2.0 * kappa);
    let dd2 = r2 * (2.0 * n1 * n1 + n1 * dot / n2) + r1 * (n1 * n2) - r0 * (2.0 * kappa);
    let df1 = r1 / (n1 * d) - dd1 * (f / d);
    let df2 = r2 / (n2 * d) - dd2 * (f / d);
    let j1 = (c * df1.transpose() - skew(&r2) * f) * INV_FOUR_PI;
    let j2 = (c * df2.transpose() + skew(&r1) * f) * INV_FOUR_PI;
    (c * (f * INV_FOUR_PI), j1 + j2, -j1, -j2)
}

/// Velocity per unit circulation induced at `p` by the semi-infinite offset-core leg from `a`
/// along the unit vector `e` with core radius² `rc2`, and `∂v/∂p` (both including 1/(4π)).
pub fn leg_with_gradient(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    e: &Vector3<f64>,
    rc2: f64,
) -> (Vector3<f64>, Matrix3<f64>) {
    let r1 = p - a;
    let n1 = r1.norm();
    if !(n1 > TINY) {
        return (Vector3::zeros(), Matrix3::zeros());
    }
    let c = e.cross(&r1);
    let h2 = c.norm_squared();
    let den = (h2 + rc2).max(TINY);
    let q = 1.0 / den;
    let ed = e.dot(&r1);
    let g = 1.0 + ed / n1;
    let dg = e / n1 - r1 * (ed / (n1 * n1 * n1));
    // ∂|c|²/∂r1 = 2 c × e.
    let dq = c.cross(e) * (-2.0 * q * q);
    let j = (skew(e) * (g * q) + c * (dg * q + dq * g).transpose()) * INV_FOUR_PI;
    (c * (g * q * INV_FOUR_PI), j)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aero::biot_savart::{segment_velocity, semi_infinite_velocity, Core};
    use crate::config::aero::CoreModel;

    fn arr(v: &Vector3<f64>) -> [f64; 3] {
        [v.x, v.y, v.z]
    }

    /// The analytic Jacobians against central differences of the evaluation kernels.
    #[test]
    fn gradients_match_central_differences() {
        let p = Vector3::new(0.3, -0.2, 0.15);
        let a = Vector3::new(-0.1, 0.4, 0.02);
        let b = Vector3::new(0.5, 0.9, -0.05);
        for rc in [0.0, 0.05] {
            let kappa = rc * rc;
            let core = Core {
                model: CoreModel::Offset,
            }
            .parameter(rc, (b - a).norm());
            let (v, jp, ja, jb) = segment_with_gradient(&p, &a, &b, kappa);
            let v_ref = segment_velocity(CoreModel::Offset, arr(&p), arr(&a), arr(&b), core);
            for c in 0..3 {
                assert!((v[c] - v_ref[c]).abs() < 1e-14);
            }
            let h = 1e-6;
            for (which, jac) in [(0, jp), (1, ja), (2, jb)] {
                for col in 0..3 {
                    let mut pts = [[p, a, b], [p, a, b]];
                    pts[0][which][col] += h;
                    pts[1][which][col] -= h;
                    let eval = |q: [Vector3<f64>; 3]| {
                        let core = Core {
                            model: CoreModel::Offset,
                        }
                        .parameter(rc, (q[2] - q[1]).norm());
                        segment_velocity(
                            CoreModel::Offset,
                            arr(&q[0]),
                            arr(&q[1]),
                            arr(&q[2]),
                            core,
                        )
                    };
                    let (vp, vm) = (eval(pts[0]), eval(pts[1]));
                    for row in 0..3 {
                        let fd = (vp[row] - vm[row]) / (2.0 * h);
                        assert!(
                            (fd - jac[(row, col)]).abs() < 1e-6 * jac.abs().max().max(1e-3),
                            "rc {rc} end {which} ({row},{col}): {fd} vs {}",
                            jac[(row, col)]
                        );
                    }
                }
            }
        }
        let e = Vector3::new(0.9, 0.1, 0.1).normalize();
        let (v, j) = leg_with_gradient(&p, &a, &e, 0.01);
        let v_ref = semi_infinite_velocity(CoreModel::Offset, arr(&p), arr(&a), arr(&e), 0.1);
        for c in 0..3 {
            assert!((v[c] - v_ref[c]).abs() < 1e-14);
        }
        for col in 0..3 {
            let h = 1e-6;
            let (mut pp, mut pm) = (p, p);
            pp[col] += h;
            pm[col] -= h;
            let vp = semi_infinite_velocity(CoreModel::Offset, arr(&pp), arr(&a), arr(&e), 0.1);
            let vm = semi_infinite_velocity(CoreModel::Offset, arr(&pm), arr(&a), arr(&e), 0.1);
            for row in 0..3 {
                let fd = (vp[row] - vm[row]) / (2.0 * h);
                assert!((fd - j[(row, col)]).abs() < 1e-6 * j.abs().max());
            }
        }
    }
}

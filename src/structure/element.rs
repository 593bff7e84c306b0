//! The 2-noded geometrically-exact element with one Gauss point (Section II of the paper).
//!
//! For end triads `C_1`, `C_2` (already turned into the element's section frame) and end positions
//! `R_1`, `R_2` (a components), with undeformed length `L`:
//! - relative rotation `Φ = log(C_1ᵀ C_2)` and midpoint frame `C_m = C_1 exp(Φ/2)`;
//! - force strain `γ = C_mᵀ (R_2 − R_1)/L − γ₀` and curvature `κ = Φ/L − κ₀` (Eq. (3): `C_Ba R_a′ − e1`
//!   and `K_B − k_b`, with the curvature of the uniform-curvature interpolation);
//! - strain energy `U = ½ L εᵀ S ε`, `ε = (γ, κ)`, Eq. (2) at the Gauss point.
//!
//! Variations use spatial rotation increments `δφ` (a components, `δC = skew(δφ) C`). With
//! `J_L` the left Jacobian ([`super::rotation`]):
//! `δΦ = J_L(Φ)⁻¹ C_1ᵀ (δφ_2 − δφ_1)` and `δφ_m = (I − Q) δφ_1 + Q δφ_2`,
//! `Q = ½ C_1 J_L(Φ/2) J_L(Φ)⁻¹ C_1ᵀ`, so that `δε = B δq` with
//! `B = (1/L) [[−C_mᵀ, C_mᵀ skew(ΔR)(I − Q), C_mᵀ, C_mᵀ skew(ΔR) Q], [0, −J_L⁻¹C_1ᵀ, 0, J_L⁻¹C_1ᵀ]]`
//! and the internal force vector is `L Bᵀ S ε`, conjugate to `δq = (δR_1, δφ_1, δR_2, δφ_2)`.
#![allow(non_snake_case)]

use super::model::Element;
use super::rotation::{exp_crv, half_angle_operators, log_crv, skew};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3, Vector6};

/// 6x12 strain–displacement matrix.
pub type BMatrix = SMatrix<f64, 6, 12>;
/// 12-vector of element forces (force, moment at end 1; force, moment at end 2; a components).
pub type ElementVector = SVector<f64, 12>;
/// 12x12 element tangent.
pub type ElementMatrix = SMatrix<f64, 12, 12>;

/// Strains and the strain–displacement matrix at the Gauss point.
#[derive(Debug, Clone, Copy)]
pub struct Kinematics {
    /// (γ, κ) in the midpoint section frame.
    pub strain: Vector6<f64>,
    pub b: BMatrix,
    /// Midpoint section frame `C_m` (a from section).
    pub cm: Matrix3<f64>,
    /// The split `Q` of the midpoint rotation increment.
    pub q: Matrix3<f64>,
}

/// Strains and `B` of element `e` at end positions `r` and end triads `c` (node triads; the
/// element's constant offsets are applied here).
pub fn kinematics(
    e: &Element,
    r1: &Vector3<f64>,
    r2: &Vector3<f64>,
    c1: &Matrix3<f64>,
    c2: &Matrix3<f64>,
) -> Kinematics {
    let ce1 = c1 * e.node_to_section[0];
    let ce2 = c2 * e.node_to_section[1];
    let phi = log_crv(&(ce1.transpose() * ce2));
    let (jli, exp_half, jl_half) = half_angle_operators(&phi);
    let cm = ce1 * exp_half;
    let q = ce1 * jl_half * jli * ce1.transpose() * 0.5;
    let dr = r2 - r1;
    let inv_l = 1.0 / e.length_m;
    let gamma = cm.transpose() * dr * inv_l - e.initial_force_strain;
    let kappa = phi * inv_l - e.initial_curvature;
    let cmt = cm.transpose() * inv_l;
    let cmt_dr = cmt * skew(&dr);
    let rot = jli * ce1.transpose() * inv_l;
    let mut b = BMatrix::zeros();
    b.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-cmt));
    b.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(cmt_dr * (Matrix3::identity() - q)));
    b.fixed_view_mut::<3, 3>(0, 6).copy_from(&cmt);
    b.fixed_view_mut::<3, 3>(0, 9).copy_from(&(cmt_dr * q));
    b.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-rot));
    b.fixed_view_mut::<3, 3>(3, 9).copy_from(&rot);
    let mut strain = Vector6::zeros();
    strain.fixed_rows_mut::<3>(0).copy_from(&gamma);
    strain.fixed_rows_mut::<3>(3).copy_from(&kappa);
    Kinematics { strain, b, cm, q }
}

/// Internal force vector `L Bᵀ S ε`.
pub fn internal_forces(
    e: &Element,
    r1: &Vector3<f64>,
    r2: &Vector3<f64>,
    c1: &Matrix3<f64>,
    c2: &Matrix3<f64>,
) -> ElementVector {
    let k = kinematics(e, r1, r2, c1, c2);
    k.b.transpose() * (e.stiffness * k.strain) * e.length_m
}

/// Strain energy `½ L εᵀ S ε`, J.
pub fn strain_energy(
    e: &Element,
    r1: &Vector3<f64>,
    r2: &Vector3<f64>,
    c1: &Matrix3<f64>,
    c2: &Matrix3<f64>,
) -> f64 {
    let k = kinematics(e, r1, r2, c1, c2);
    0.5 * e.length_m * k.strain.dot(&(e.stiffness * k.strain))
}

/// Step of the forward differences of the geometric stiffness (rad, and m per metre of element).
const GEOMETRIC_STEP: f64 = 1e-7;

/// Internal forces and the tangent: `L Bᵀ S B` (analytic) plus the geometric part at frozen
/// stress resultants `σ = S ε`. Its translational columns are analytic: `ΔR` enters `L Bᵀ σ` only
/// through `(I − Q)ᵀ (n × ΔR)` and `Qᵀ (n × ΔR)` (`n = C_m N`, the axial and shear force in a), whose
/// derivative is `(I − Q)ᵀ skew(n)` and `Qᵀ skew(n)`. Its rotational columns are forward
/// differences of `L B(q)ᵀ σ` over the six rotation increments.
pub fn forces_and_tangent(
    e: &Element,
    r1: &Vector3<f64>,
    r2: &Vector3<f64>,
    c1: &Matrix3<f64>,
    c2: &Matrix3<f64>,
    forces: &mut ElementVector,
    tangent: &mut ElementMatrix,
) {
    let k = kinematics(e, r1, r2, c1, c2);
    let l = e.length_m;
    let sigma = e.stiffness * k.strain;
    *forces = k.b.transpose() * sigma * l;
    let sb = e.stiffness * k.b;
    *tangent = k.b.transpose() * sb * l;
    // Translational geometric columns.
    let n_a = k.cm * sigma.fixed_rows::<3>(0);
    let q = k.q;
    let sn = skew(&n_a);
    let g1 = (Matrix3::identity() - q).transpose() * sn;
    let g2 = q.transpose() * sn;
    // d/dR2 = +, d/dR1 = −.
    for (rows, g) in [(3usize, g1), (9usize, g2)] {
        for (cols, sign) in [(0usize, -1.0), (6usize, 1.0)] {
            let mut blk = tangent.fixed_view_mut::<3, 3>(rows, cols);
            blk += g * sign;
        }
    }
    for j in [3usize, 4, 5, 9, 10, 11] {
        let axis = j % 3;
        let mut d = Vector3::zeros();
        d[axis] = GEOMETRIC_STEP;
        let (q1, q2) = if j < 6 {
            (exp_crv(&d) * c1, *c2)
        } else {
            (*c1, exp_crv(&d) * c2)
        };
        let kp = kinematics(e, r1, r2, &q1, &q2);
        let col = (kp.b - k.b).transpose() * sigma * (l / GEOMETRIC_STEP);
        let mut t = tangent.column_mut(j);
        t += col;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix6;

    fn element() -> Element {
        Element {
            nodes: [0, 1],
            length_m: 0.7,
            node_to_section: [Matrix3::identity(); 2],
            stiffness: Matrix6::from_diagonal(&Vector6::new(5.0, 3.0, 4.0, 2.0, 1.5, 2.5))
                + Matrix6::from_fn(|i, j| if i + j == 7 { 0.3 } else { 0.0 }),
            initial_force_strain: Vector3::x(),
            initial_curvature: Vector3::zeros(),
        }
    }

    /// The internal forces are the gradient of the strain energy (central differences of `U`
    /// over spatial increments), and the tangent is the derivative of the forces.
    #[test]
    fn forces_are_energy_gradient_and_tangent_is_their_derivative() {
        let e = element();
        let r1 = Vector3::new(0.01, -0.02, 0.03);
        let r2 = Vector3::new(0.69, 0.05, -0.04);
        let c1 = exp_crv(&Vector3::new(0.1, 0.2, -0.3));
        let c2 = exp_crv(&Vector3::new(0.2, 0.1, -0.1));
        let perturb = |j: usize, h: f64| {
            let (mut p1, mut p2, mut q1, mut q2) = (r1, r2, c1, c2);
            let mut d = Vector3::zeros();
            d[j % 3] = h;
            match j / 3 {
                0 => p1 += d,
                1 => q1 = exp_crv(&d) * c1,
                2 => p2 += d,
                _ => q2 = exp_crv(&d) * c2,
            }
            (p1, p2, q1, q2)
        };
        let f = internal_forces(&e, &r1, &r2, &c1, &c2);
        let (mut f2, mut k) = (ElementVector::zeros(), ElementMatrix::zeros());
        forces_and_tangent(&e, &r1, &r2, &c1, &c2, &mut f2, &mut k);
        let h = 1e-6;
        for j in 0..12 {
            let (a1, a2, b1, b2) = perturb(j, h);
            let (m1, m2, n1, n2) = perturb(j, -h);
            let du = (strain_energy(&e, &a1, &a2, &b1, &b2)
                - strain_energy(&e, &m1, &m2, &n1, &n2))
                / (2.0 * h);
            assert!(
                (du - f[j]).abs() < 1e-6 * (1.0 + f.norm()),
                "gradient {j}: {du} vs {}",
                f[j]
            );
            let df = (internal_forces(&e, &a1, &a2, &b1, &b2)
                - internal_forces(&e, &m1, &m2, &n1, &n2))
                / (2.0 * h);
            assert!(
                (df - k.column(j)).norm() < 1e-5 * (1.0 + k.norm()),
                "tangent column {j}"
            );
        }
    }
}

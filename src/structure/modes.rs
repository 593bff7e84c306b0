//! Linear vibration modes about a state (undeformed or deformed): the generalised eigenproblem
//! `K φ = ω² M φ` with the tangent stiffness `K` at the state (its geometric stiffness included)
//! and the lumped mass `M` in a components, solved with faer.
//!
//! The mass is block-diagonal and positive definite (one 6x6 per free node), so the problem is
//! reduced to the standard symmetric one `L⁻¹ K L⁻ᵀ y = ω² y` with `M = L Lᵀ` blockwise, and
//! `φ = L⁻ᵀ y` (mass-normalised). `K` is symmetrised first: about the undeformed state, or an
//! equilibrium under conservative loads, it is symmetric, and what is dropped is the difference
//! noise of the geometric part. A structure with no clamped node (a free body's structure) has
//! its six rigid-body motions projected out of the stiffness, so they come first at zero
//! frequency. Loads' own stiffness (follower loads, weight with offsets) and the
//! gyroscopic terms of a moving body frame are not included.

use super::assembly::assemble;
use super::banded::BandedMatrix;
use super::{Beam, BeamError, BeamState};
use faer::{Mat, Side};
use nalgebra::{Matrix6, Vector6};

/// One vibration mode.
#[derive(Debug, Clone, PartialEq)]
pub struct Mode {
    /// Angular frequency, rad/s (negative for an unstable mode: `−√(−ω²)`).
    pub frequency_rad_s: f64,
    /// Frequency, Hz.
    pub frequency_hz: f64,
    /// Per node: (translation, rotation) in a components, mass-normalised; zero at clamps.
    pub shape: Vec<Vector6<f64>>,
}

/// An orthonormal basis `Q` (n x n) of the mass-scaled coordinates `y = Lᵀ φ` (`M = L Lᵀ`)
/// whose first six columns span the six rigid-body motions of a free structure (translations
/// along and rotations about the axes of a through its origin), by Householder reflections of
/// those motions. In exact arithmetic `L⁻¹ K L⁻ᵀ` vanishes on them; in floating point the large
/// axial and shear stiffnesses leave round-off of the order of `ε ‖L⁻¹ K L⁻ᵀ‖` there, which
/// would show as spurious frequencies of up to a rad/s where the rigid-body modes belong. Solving
/// the elastic modes in the complement (columns 6..) and giving the rigid-body ones zero
/// frequency removes that without touching the elastic modes.
fn rigid_body_basis(
    beam: &Beam,
    state: &BeamState,
    linv: &Mat<f64>,
) -> Result<Mat<f64>, BeamError> {
    let n = beam.equation_count();
    let mut y = Mat::<f64>::zeros(n, 6);
    for node in 0..beam.node_count() {
        let Some(eq) = beam.equation_of_node(node) else {
            continue;
        };
        // Rigid motions at the node: translation e_k; rotation e_k about the origin of a
        // (δR = e_k × R, δφ = e_k).
        let r = state.position_a[node];
        let mut u = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        for k in 0..3 {
            let mut e = nalgebra::Vector3::zeros();
            e[k] = 1.0;
            u[(k, k)] = 1.0;
            let d = e.cross(&r);
            for c in 0..3 {
                u[(c, 3 + k)] = d[c];
            }
            u[(3 + k, 3 + k)] = 1.0;
        }
        // y = Lᵀ u, L the inverse of the node's block of L⁻¹.
        let block = Matrix6::from_fn(|r, c| linv[(eq + r, eq + c)]);
        let l = block
            .try_inverse()
            .ok_or_else(|| BeamError::Eigen(format!("singular mass at node {node}")))?;
        let yu = l.transpose() * u;
        for r in 0..6 {
            for k in 0..6 {
                y[(eq + r, k)] = yu[(r, k)];
            }
        }
    }
    // Householder reflections H_k = I − 2 v vᵀ that triangularise y; Q = H_0 H_1 … H_5.
    let mut q = Mat::<f64>::identity(n, n);
    let mut reflectors = Vec::with_capacity(6);
    for k in 0..6 {
        let norm: f64 = (k..n).map(|i| y[(i, k)] * y[(i, k)]).sum::<f64>().sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            return Err(BeamError::Eigen(
                "the rigid-body motions of the free structure are degenerate".into(),
            ));
        }
        let alpha = if y[(k, k)] > 0.0 { -norm } else { norm };
        let mut v = vec![0.0; n];
        for i in k..n {
            v[i] = y[(i, k)];
        }
        v[k] -= alpha;
        let vn: f64 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        for x in v.iter_mut() {
            *x /= vn;
        }
        for j in k..6 {
            let dot: f64 = (k..n).map(|i| v[i] * y[(i, j)]).sum();
            for i in k..n {
                y[(i, j)] -= 2.0 * dot * v[i];
            }
        }
        reflectors.push(v);
    }
    // Q = H_0 … H_5 applied to I from the right, in order.
    for v in &reflectors {
        for i in 0..n {
            let dot: f64 = (0..n).map(|j| q[(i, j)] * v[j]).sum();
            for j in 0..n {
                q[(i, j)] -= 2.0 * dot * v[j];
            }
        }
    }
    Ok(q)
}

/// The `count` lowest modes about `state`, ascending in frequency.
pub fn compute(beam: &Beam, state: &BeamState, count: usize) -> Result<Vec<Mode>, BeamError> {
    let n = beam.equation_count();
    if n == 0 {
        return Ok(Vec::new());
    }
    let k = beam.half_bandwidth;
    let mut band = BandedMatrix::new(n, k, k);
    let mut residual = vec![0.0; n];
    assemble(
        beam,
        &state.position_a,
        &state.rotation,
        Some(&mut band),
        &mut residual,
        |_, _, _| Vector6::zeros(),
    );
    // Block Cholesky factors of the mass, inverted.
    let mut linv = Mat::<f64>::zeros(n, n);
    for node in 0..beam.node_count() {
        let Some(eq) = beam.equation_of_node(node) else {
            continue;
        };
        let c = state.rotation[node];
        let mut t = Matrix6::zeros();
        t.fixed_view_mut::<3, 3>(0, 0).copy_from(&c);
        t.fixed_view_mut::<3, 3>(3, 3).copy_from(&c);
        let m_a = t * beam.node_mass[node] * t.transpose();
        let chol = nalgebra::Cholesky::new((m_a + m_a.transpose()) * 0.5).ok_or_else(|| {
            BeamError::Eigen(format!("the mass of node {node} is not positive definite"))
        })?;
        let l_inv = chol
            .l()
            .try_inverse()
            .ok_or_else(|| BeamError::Eigen(format!("singular mass at node {node}")))?;
        for r in 0..6 {
            for s in 0..6 {
                linv[(eq + r, eq + s)] = l_inv[(r, s)];
            }
        }
    }
    let mut kd = Mat::<f64>::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            if band.in_band(i, j) {
                kd[(i, j)] = 0.5 * (band.get(i, j) + band.get(j, i));
            }
        }
    }
    let a = &linv * &kd * linv.transpose();
    let a = Mat::from_fn(n, n, |i, j| 0.5 * (a[(i, j)] + a[(j, i)]));
    if a.col_iter().any(|c| c.iter().any(|x| !x.is_finite())) {
        return Err(BeamError::NonFinite {
            stage: "modal matrices",
        });
    }
    let free = beam.equation_count() == 6 * beam.node_count();
    let (s, u): (Vec<f64>, Mat<f64>) = if free {
        // Six rigid-body modes at zero, then the elastic ones in their complement.
        let q = rigid_body_basis(beam, state, &linv)?;
        let b = q.transpose() * &a * &q;
        let m = n - 6;
        let c = Mat::from_fn(m, m, |i, j| 0.5 * (b[(6 + i, 6 + j)] + b[(6 + j, 6 + i)]));
        let evd = c
            .self_adjoint_eigen(Side::Lower)
            .map_err(|e| BeamError::Eigen(format!("{e:?}")))?;
        let mut s = vec![0.0; 6];
        s.extend((0..m).map(|i| evd.S()[i]));
        let mut padded = Mat::<f64>::zeros(n, n);
        for i in 0..6 {
            padded[(i, i)] = 1.0;
        }
        for i in 0..m {
            for j in 0..m {
                padded[(6 + i, 6 + j)] = evd.U()[(i, j)];
            }
        }
        (s, &q * &padded)
    } else {
        let evd = a
            .self_adjoint_eigen(Side::Lower)
            .map_err(|e| BeamError::Eigen(format!("{e:?}")))?;
        ((0..n).map(|i| evd.S()[i]).collect(), evd.U().to_owned())
    };
    let shapes_full = linv.transpose() * &u;
    let mut modes = Vec::with_capacity(count.min(n));
    for m in 0..count.min(n) {
        let lambda = s[m];
        let omega = if lambda >= 0.0 {
            lambda.sqrt()
        } else {
            -(-lambda).sqrt()
        };
        let mut shape = vec![Vector6::zeros(); beam.node_count()];
        for (node, sh) in shape.iter_mut().enumerate() {
            if let Some(eq) = beam.equation_of_node(node) {
                *sh = Vector6::from_iterator((0..6).map(|r| shapes_full[(eq + r, m)]));
            }
        }
        modes.push(Mode {
            frequency_rad_s: omega,
            frequency_hz: omega / (2.0 * std::f64::consts::PI),
            shape,
        });
    }
    Ok(modes)
}

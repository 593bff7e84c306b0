//! Linear vibration modes about a state (undeformed or deformed): the generalised eigenproblem
//! `K φ = ω² M φ` with the tangent stiffness `K` at the state (its geometric stiffness included)
//! and the lumped mass `M` in a components, solved with faer.
//!
//! The mass is block-diagonal and positive definite (one 6x6 per free node), so the problem is
//! reduced to the standard symmetric one `L⁻¹ K L⁻ᵀ y = ω² y` with `M = L Lᵀ` blockwise, and
//! `φ = L⁻ᵀ y` (mass-normalised). `K` is symmetrised first: about the undeformed state, or an
//! equilibrium under conservative loads, it is symmetric, and what is dropped is the difference
//! noise of the geometric part. Loads' own stiffness (follower loads, weight with offsets) and the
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
    let evd = a
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| BeamError::Eigen(format!("{e:?}")))?;
    let s = evd.S();
    let u = evd.U();
    let shapes_full = linv.transpose() * u;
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

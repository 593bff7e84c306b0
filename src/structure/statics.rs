//! Nonlinear statics by Newton–Raphson with load stepping.
//!
//! The configuration's loads, the weight and the extra nodal loads are applied in `load_steps`
//! equal increments (the extra loads with the same factor); inside each increment Newton–Raphson
//! solves `r(q) = 0` on the assembled tangent ([`super::assembly`]). A steady prescribed motion of
//! the body frame (velocity, angular rate and their rates) adds its d'Alembert loads through the
//! nodal inertia at zero relative velocity.
//!
//! **Convergence test** (per increment): converged when `‖r‖₂ ≤ residual_tolerance · max(‖f_ext‖₂,
//! ‖r₀‖₂)` (the external load vector of the increment, or the increment's first residual when the
//! loads vanish) or when the largest component of the Newton correction is below
//! `increment_tolerance` (m or rad). At most `max_iterations` corrections per increment; if
//! they do not converge, the solve returns [`BeamError::NotConverged`] with the failed
//! increment's own iteration count (and the total over the increments so far) and the last
//! residual norm and leaves the state as it was on entry.

use super::assembly::{apply_correction, assemble, external_load_a, max_abs, norm, LoadCase};
use super::banded::BandedMatrix;
use super::inertia::{inertial_load_a, NodeMotion};
use super::{Beam, BeamError, BeamState, BodyMotion, NodalLoads};
use crate::config::structure::StaticSolverConfig;
use nalgebra::Vector3;

/// Static solver options (see the module documentation for their meaning).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticOptions {
    pub load_steps: usize,
    pub max_iterations: usize,
    pub residual_tolerance: f64,
    pub increment_tolerance: f64,
}

impl Default for StaticOptions {
    fn default() -> Self {
        StaticSolverConfig::default().into()
    }
}

impl From<StaticSolverConfig> for StaticOptions {
    fn from(c: StaticSolverConfig) -> Self {
        Self {
            load_steps: c.load_steps,
            max_iterations: c.max_iterations,
            residual_tolerance: c.residual_tolerance,
            increment_tolerance: c.increment_tolerance,
        }
    }
}

/// Outcome of a converged static solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticReport {
    /// Newton iterations over all load increments.
    pub iterations: usize,
    /// Residual norm at the end, N and N·m.
    pub residual_norm: f64,
}

/// Workspace of the static solver, sized for one beam.
#[derive(Debug, Clone)]
pub struct StaticSolver {
    options: StaticOptions,
    tangent: BandedMatrix,
    residual: Vec<f64>,
    external: Vec<f64>,
    saved: Option<BeamState>,
}

impl StaticSolver {
    /// Allocates the workspace for `beam`.
    pub fn new(beam: &Beam, options: StaticOptions) -> Self {
        let n = beam.equation_count();
        let k = beam.half_bandwidth;
        Self {
            options,
            tangent: BandedMatrix::new(n, k, k),
            residual: vec![0.0; n],
            external: vec![0.0; n],
            saved: None,
        }
    }

    /// Solves for static equilibrium under the configuration's loads, the weight `body.gravity_a`,
    /// the steady body motion `body` and `extra` (dead, a components), starting from `state`.
    /// On success `state` holds the equilibrium with zero relative rates; on failure it is left as
    /// on entry. Load stepping scales every load from zero, whatever the starting state; for
    /// repeated solves from a nearby state (static aeroelastic iterations) use `load_steps = 1`.
    pub fn solve(
        &mut self,
        beam: &Beam,
        state: &mut BeamState,
        extra: &NodalLoads,
        body: &BodyMotion,
    ) -> Result<StaticReport, BeamError> {
        match &mut self.saved {
            Some(s) => s.clone_from(state),
            None => self.saved = Some(state.clone()),
        }
        state.set_at_rest();
        let result = self.solve_inner(beam, state, extra, body);
        if result.is_err() {
            if let Some(s) = &self.saved {
                state.clone_from(s);
            }
        }
        result
    }

    fn solve_inner(
        &mut self,
        beam: &Beam,
        state: &mut BeamState,
        extra: &NodalLoads,
        body: &BodyMotion,
    ) -> Result<StaticReport, BeamError> {
        let opts = self.options;
        let steps = opts.load_steps.max(1);
        let mut total_iterations = 0;
        let mut residual_norm = 0.0;
        if beam.equation_count() == 0 {
            return Ok(StaticReport {
                iterations: 0,
                residual_norm: 0.0,
            });
        }
        for step in 1..=steps {
            let factor = step as f64 / steps as f64;
            let mut reference = None;
            let mut converged = false;
            let mut increment_iterations = 0;
            for iteration in 0..=opts.max_iterations {
                let scaled_extra_factor = factor;
                let case = LoadCase {
                    factor,
                    extra: None,
                    gravity_a: body.gravity_a,
                };
                // External loads alone (for the reference norm).
                self.external.iter_mut().for_each(|x| *x = 0.0);
                for node in 0..beam.node_count() {
                    if let Some(eq) = beam.equation_of_node(node) {
                        let f = external_load_a(beam, node, &state.rotation[node], &case);
                        for k in 0..3 {
                            self.external[eq + k] = f[k] + extra.force_a[node][k] * factor;
                            self.external[eq + 3 + k] = f[3 + k] + extra.moment_a[node][k] * factor;
                        }
                    }
                }
                let need_tangent = iteration < opts.max_iterations;
                assemble(
                    beam,
                    &state.position_a,
                    &state.rotation,
                    need_tangent.then_some(&mut self.tangent),
                    &mut self.residual,
                    |node, r, c| {
                        let motion = NodeMotion {
                            position_a: *r,
                            rotation: *c,
                            velocity_a: Vector3::zeros(),
                            acceleration_a: Vector3::zeros(),
                            angular_velocity_b: Vector3::zeros(),
                            angular_acceleration_b: Vector3::zeros(),
                        };
                        let inertial = inertial_load_a(&beam.node_mass[node], &motion, body);
                        let mut ext = external_load_a(beam, node, c, &case);
                        for k in 0..3 {
                            ext[k] += extra.force_a[node][k] * scaled_extra_factor;
                            ext[3 + k] += extra.moment_a[node][k] * scaled_extra_factor;
                        }
                        inertial - ext
                    },
                );
                residual_norm = norm(&self.residual);
                if !residual_norm.is_finite() {
                    return Err(BeamError::NonFinite {
                        stage: "static residual",
                    });
                }
                let reference_norm =
                    *reference.get_or_insert(norm(&self.external).max(residual_norm));
                if residual_norm <= opts.residual_tolerance * reference_norm {
                    converged = true;
                    break;
                }
                if !need_tangent {
                    break;
                }
                self.tangent
                    .factor()
                    .map_err(|equation| BeamError::Singular { equation })?;
                for x in self.residual.iter_mut() {
                    *x = -*x;
                }
                self.tangent.solve(&mut self.residual);
                let largest = max_abs(&self.residual);
                if !largest.is_finite() {
                    return Err(BeamError::NonFinite {
                        stage: "static correction",
                    });
                }
                apply_correction(
                    beam,
                    &self.residual,
                    &mut state.position_a,
                    &mut state.rotation,
                );
                total_iterations += 1;
                increment_iterations += 1;
                if largest <= opts.increment_tolerance {
                    converged = true;
                    break;
                }
            }
            if !converged {
                return Err(BeamError::NotConverged {
                    iterations: increment_iterations,
                    total_iterations,
                    max_iterations: opts.max_iterations,
                    residual_norm,
                    load_fraction: factor,
                });
            }
        }
        Ok(StaticReport {
            iterations: total_iterations,
            residual_norm,
        })
    }
}

//! Re-solving a step at the same time level, for strongly coupled aeroelastic steps.

use super::{AeroStepError, FlowState, Uvlm};
use crate::parallel::Par;

impl Uvlm {
    /// Re-solves the step just taken with the grid handed over since (a structural
    /// sub-iteration moved it): the rings and influence matrix follow the new grid, the newest
    /// wake row is re-attached to the moved trailing edge, and non-penetration and loads are
    /// solved again with the wake as shed, the previous-step circulation unchanged (so
    /// `∂Γ/∂t` still spans one step). Allocation-free.
    pub fn resolve(
        &mut self,
        flow: &FlowState,
        dt_s: f64,
        mut par: Par<'_>,
    ) -> Result<(), AeroStepError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(AeroStepError::BadTimeStep { dt_s });
        }
        if self.geometry_dirty {
            self.update_geometry(par.reborrow())?;
        }
        for s in &mut self.surfaces {
            s.wake.attach(&s.rings.corner, s.m, s.n);
        }
        self.evaluate_air_at_collocation(flow);
        self.build_wake_segments(false);
        self.evaluate_wake_at_collocation(par.reborrow());
        self.solve_unsteady()?;
        self.compute_loads(flow, Some(dt_s), par)?;
        Ok(())
    }
}

//! The wake (Eq. (13) of the paper): shedding from the trailing edges, convection (frozen or
//! free, forward Euler), truncation, the optional coarse far wake, the optional semi-infinite
//! horseshoe ending and the far-field cut-off.
//!
//! Wake grid of a surface: `(rows + 1) × (n + 1)` points, row 0 on the trailing-edge segment
//! of the last bound rings (a quarter panel chord behind the trailing edge), index
//! `r * (n + 1) + j`. Wake ring `(r, j)` has corners `W(r, j), W(r, j+1), W(r+1, j+1),
//! W(r+1, j)` and the same orientation as the bound rings.
//!
//! Shedding (Katz & Plotkin §13.8; the paper's `Γ_w^{n+1} = B Γ_b^n + B* Γ_w^n`): each step the
//! wake points move with the local velocity for `dt`, the rows shift one place aft, a new
//! row 0 is attached to the current trailing edge and carries the trailing-edge circulation of
//! the previous step; beyond the configured number of rows the oldest row is dropped. Every
//! ring stays closed, so Kelvin's theorem holds for what is kept: the dropped row's vorticity
//! leaves together with its closing segment. With the horseshoe ending the last row's closing
//! segment is replaced by two semi-infinite legs along the free stream carrying its circulation,
//! which restores the far wake that truncation removed.
//!
//! # Coarse far wake
//!
//! With `far_wake_rows > 0` the grid holds two parts: the near wake, ring rows
//! `0..min(rows, wake_rows)`, one time step of wake each, and behind it up to `far_wake_rows`
//! coarse rows, each made of up to `far_wake_merge` near-wake rows. The grid stays one
//! structured sheet (a coarse ring is an ordinary ring whose chordwise sides are longer), so
//! every reader of the wake — the wake and field segment sets, the roll-up targets, the steady
//! strips folded into the influence matrix, the horseshoe legs, the VTK output, Kelvin's
//! bookkeeping — sees the coarse rows without knowing of them. When a row leaves the near
//! wake it is merged into the newest coarse row: the merged ring spans from the front edge of
//! the row that left to the back edge of the coarse ring (the point row between them is
//! removed), and carries, column by column, the area-weighted circulation
//! `Γ = (Γ₁ A₁ + Γ₂ A₂) / (A₁ + A₂)` of the two rings it replaces, both areas taken as the rings
//! are at that step. Applied once per absorbed row this is `Σ Γᵢ Aᵢ / Σ Aᵢ` over the merged
//! rows (exactly so while the rings keep their areas, as in a prescribed wake in a uniform
//! stream; in a stretching free wake the coarse ring enters each merge with its current area,
//! so what is kept is the current dipole). Once a coarse row holds `far_wake_merge`
//! rows it is closed and the next row to leave the near wake opens a new one; beyond
//! `far_wake_rows` coarse rows the oldest is dropped (or, with `wake_horseshoe`, the wake ends
//! in the legs behind the oldest kept one).
//!
//! Why the area weighting: a vortex ring of circulation Γ is a constant-strength doublet panel
//! of strength μ = Γ (Katz & Plotkin, *Low-Speed Aerodynamics*, 2nd ed., §10.4, the equivalence
//! of the quadrilateral doublet panel and the vortex ring), and far from it the panel acts as a
//! point doublet of moment `μ A n` (ibid., the far-field form of the doublet panel). The merge
//! gives `Γ (A₁ + A₂) = Γ₁ A₁ + Γ₂ A₂`: the strip's dipole moment `Σ Γ A` is kept exactly (and
//! the far field to leading order), and a strip of uniform circulation (a steady wake) is left
//! unchanged. The paper only truncates its wake (Section III, "the wake can be truncated as
//! the panels are convected far downstream"); no published merging scheme is copied here, the
//! rule follows from the ring–doublet equivalence above. Kelvin: the merged ring is closed; the
//! spanwise vortex removed with the middle point row carried the jump `Γ₂ − Γ₁`, and the
//! vortices at the merged ring's front and back edges change by `Γ − Γ₁` and `Γ₂ − Γ`, which
//! sum to it: the total circulation of the kept spanwise vortices stays minus the bound
//! circulation.
//! Geometrically the merge is exact when the chordwise sides of the two rings are collinear
//! (a prescribed planar wake); in a rolled-up wake it straightens each side over the merged
//! length, which is the far wake's only approximation besides the averaged circulation.
//!
//! The segment of row 0 that lies on the bound trailing-edge segment is kept in the wake set
//! (with the wake circulation and core), the bound one in the bound set: the pair is evaluated
//! twice, which costs `n` segments out of the wake's thousands.

use super::biot_savart;
use super::lattice::{norm, scale, P3};
use super::simd::{PointSlices, SegmentSlices, VelocitySlicesMut};
use super::treecode::{Treecode, TreecodeStats};
use super::{air_velocity, AeroStage, AeroStepError, FlowState, Uvlm};
use crate::config::aero::{CoreModel, WakeConvection};
use crate::parallel::{piece, Claims, End, Par, PIECES};
use nalgebra::Vector3;

/// The wake of one surface: a near wake of full-resolution rows and, behind it, an optional
/// coarse far wake (module docs, "Coarse far wake").
#[derive(Debug, Clone)]
pub struct Wake {
    /// Ring rows currently kept, near and far together.
    pub rows: usize,
    /// Most ring rows kept: `near_max + far_max`.
    pub max_rows: usize,
    pub n: usize,
    /// `(max_rows + 2) × (n + 1)` points (one spare row for shifting).
    pub points: Vec<Vector3<f64>>,
    /// `(max_rows + 1) × n` ring circulations, row 0 the newest.
    pub gamma: Vec<f64>,
    /// Most full-resolution near-wake rows (`wake_rows`). The near wake is ring rows
    /// `0..min(rows, near_max)`: it fills first and never shrinks afterwards.
    pub near_max: usize,
    /// Most coarse far-wake rows (`far_wake_rows`; 0: none).
    pub far_max: usize,
    /// Near-wake rows merged into one coarse row (`far_wake_merge`, ≥ 2).
    pub merge: usize,
    /// Near-wake rows absorbed so far by the newest coarse row (ring row `near_max`); only
    /// meaningful while a coarse row exists.
    pub newest_merged: usize,
}

/// A semi-infinite vortex leg of the horseshoe ending.
#[derive(Debug, Clone, Copy)]
pub struct Leg {
    pub start: P3,
    /// Unit direction to infinity.
    pub dir: P3,
    pub gamma: f64,
}

/// Area of the quadrilateral `a, b, c, d` (in order), m²: half the norm of the cross product
/// of its diagonals (its vector area for a non-planar quadrilateral).
#[inline]
pub fn quad_area_m2(a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>, d: Vector3<f64>) -> f64 {
    0.5 * (c - a).cross(&(d - b)).norm()
}

impl Wake {
    /// A wake of at most `max_rows` full-resolution rows and no far wake.
    pub fn new(max_rows: usize, n: usize) -> Self {
        Self::with_far_wake(max_rows, 0, 2, n)
    }
    /// A near wake of at most `near_rows` rows behind which up to `far_rows` coarse rows of
    /// `merge` near rows each are kept (`far_rows` 0: none). Every buffer is sized here.
    pub fn with_far_wake(near_rows: usize, far_rows: usize, merge: usize, n: usize) -> Self {
        let max_rows = near_rows + far_rows;
        Self {
            rows: 0,
            max_rows,
            n,
            points: vec![Vector3::zeros(); (max_rows + 2) * (n + 1)],
            gamma: vec![0.0; (max_rows + 1) * n],
            near_max: near_rows,
            far_max: far_rows,
            merge: merge.max(2),
            newest_merged: 0,
        }
    }
    /// Puts row 0 on the trailing edge of the rings (`corner` row m).
    pub fn attach(&mut self, corner: &[P3], m: usize, n: usize) {
        let w = n + 1;
        for j in 0..w {
            let c = corner[m * w + j];
            self.points[j] = Vector3::new(c[0], c[1], c[2]);
        }
    }
    /// Full-resolution rows kept.
    pub fn near_rows(&self) -> usize {
        self.rows.min(self.near_max)
    }
    /// Coarse far-wake rows kept.
    pub fn far_rows(&self) -> usize {
        self.rows - self.near_rows()
    }
    /// Area of ring `(r, j)`, m².
    pub fn ring_area_m2(&self, r: usize, j: usize) -> f64 {
        let w = self.n + 1;
        let p = |rr: usize, c: usize| self.points[rr * w + c];
        quad_area_m2(p(r, j), p(r, j + 1), p(r + 1, j + 1), p(r + 1, j))
    }

    /// Shifts every kept row one place aft, attaches a new row 0 to the trailing edge
    /// (`corner` row `m`) carrying `gamma_te`, and passes the row that leaves the near wake
    /// on to the far wake (merged into the newest coarse row, or opening a new one) or, without
    /// a far wake, drops it. Beyond `far_max` coarse rows the oldest is dropped. Allocation-free.
    pub fn shed(&mut self, corner: &[P3], m: usize, gamma_te: &[f64]) {
        let (n, w) = (self.n, self.n + 1);
        // The buffers hold one spare row: rows ≤ max_rows before, so rows + 1 fit after.
        self.points.copy_within(0..(self.rows + 1) * w, w);
        self.gamma.copy_within(0..self.rows * n, n);
        self.rows += 1;
        self.attach(corner, m, n);
        self.gamma[..n].copy_from_slice(gamma_te);
        let leaving = self.near_max;
        if self.rows <= leaving {
            return; // the near wake is still filling
        }
        if self.far_max == 0 {
            self.rows = self.near_max;
        } else if self.rows > leaving + 1 && self.newest_merged < self.merge {
            self.merge_with_next(leaving);
            self.newest_merged += 1;
        } else {
            // The row that left opens a new coarse row.
            self.newest_merged = 1;
            if self.rows - self.near_max > self.far_max {
                self.rows -= 1;
            }
        }
    }

    /// Merges ring row `r` with ring row `r + 1` (module docs, "Coarse far wake"): ring `r`
    /// then spans point rows `r` to `r + 2` with the area-weighted circulation
    /// `(Γ_r A_r + Γ_{r+1} A_{r+1}) / (A_r + A_{r+1})` per column, and point row `r + 1` and
    /// ring row `r + 1` are removed (the rows behind move one place forward). Allocation-free.
    pub fn merge_with_next(&mut self, r: usize) {
        let (n, w) = (self.n, self.n + 1);
        debug_assert!(r + 1 < self.rows);
        for j in 0..n {
            let (a1, a2) = (self.ring_area_m2(r, j), self.ring_area_m2(r + 1, j));
            let (g1, g2) = (self.gamma[r * n + j], self.gamma[(r + 1) * n + j]);
            let a = a1 + a2;
            // Degenerate (zero-area) rings carry no dipole; keep the plain mean then.
            self.gamma[r * n + j] = if a > 0.0 {
                (g1 * a1 + g2 * a2) / a
            } else {
                0.5 * (g1 + g2)
            };
        }
        self.points
            .copy_within((r + 2) * w..(self.rows + 1) * w, (r + 1) * w);
        self.gamma
            .copy_within((r + 2) * n..self.rows * n, (r + 1) * n);
        self.rows -= 1;
    }
}

impl Uvlm {
    /// Convects every wake point for `dt_s` with the frozen or free velocity, then sheds a new
    /// row carrying the current (previous-step) trailing-edge circulation and truncates.
    pub(crate) fn convect_and_shed(
        &mut self,
        flow: &FlowState,
        dt_s: f64,
        mut par: Par<'_>,
    ) -> Result<(), AeroStepError> {
        // Gather the points to move.
        let mut np = 0;
        for s in &self.surfaces {
            let count = (s.wake.rows + 1) * (s.n + 1);
            for p in &s.wake.points[..count] {
                self.points[np] = [p.x, p.y, p.z];
                np += 1;
            }
        }
        let free = self.convection == WakeConvection::Free;
        for k in 0..np {
            self.point_velocity[k] = air_velocity(flow, self.points[k], [0.0; 3], free);
        }
        if free {
            self.build_wake_segments(true);
            self.build_field_segments(true);
            self.add_field_velocities(np, par.reborrow())?;
            self.add_leg_velocities(np, par);
        }
        let mut np = 0;
        for (si, s) in self.surfaces.iter_mut().enumerate() {
            let w = s.n + 1;
            let count = (s.wake.rows + 1) * w;
            for p in &mut s.wake.points[..count] {
                let v = self.point_velocity[np];
                np += 1;
                p.x += v[0] * dt_s;
                p.y += v[1] * dt_s;
                p.z += v[2] * dt_s;
            }
            // Shift one row aft and shed; the row leaving the near wake goes to the far wake or
            // is dropped.
            let te = s.ring_offset + (s.m - 1) * s.n;
            s.wake.shed(&s.rings.corner, s.m, &self.gamma[te..te + s.n]);
            let count = (s.wake.rows + 1) * w;
            if !s.wake.points[..count]
                .iter()
                .all(|p| p.iter().all(|x| x.is_finite()))
            {
                return Err(AeroStepError::NonFinite {
                    stage: AeroStage::Wake,
                    surface: si as u16,
                });
            }
        }
        Ok(())
    }

    /// Lays out the steady wake: row 0 on the trailing edge, each next row where the frozen
    /// velocity carries the previous one in `dt_s` (in the far wake in `merge · dt_s`: each
    /// coarse row as long as the near rows it stands for), `max_rows` rows. Every coarse row is
    /// laid out closed (holding `merge` rows), as the stepping leaves it just before it opens
    /// the next one.
    pub(crate) fn lay_out_steady_wake(
        &mut self,
        flow: &FlowState,
        dt_s: f64,
    ) -> Result<(), AeroStepError> {
        for (si, s) in self.surfaces.iter_mut().enumerate() {
            s.wake.attach(&s.rings.corner, s.m, s.n);
            let w = s.n + 1;
            for r in 0..s.wake.max_rows {
                let dt_row_s = if r < s.wake.near_max {
                    dt_s
                } else {
                    dt_s * s.wake.merge as f64
                };
                for j in 0..w {
                    let p = s.wake.points[r * w + j];
                    let v = air_velocity(flow, [p.x, p.y, p.z], [0.0; 3], false);
                    s.wake.points[(r + 1) * w + j] = p + Vector3::new(v[0], v[1], v[2]) * dt_row_s;
                }
            }
            s.wake.rows = s.wake.max_rows;
            s.wake.newest_merged = s.wake.merge;
            if !s.wake.points[..(s.wake.rows + 1) * w]
                .iter()
                .all(|p| p.iter().all(|x| x.is_finite()))
            {
                return Err(AeroStepError::NonFinite {
                    stage: AeroStage::Wake,
                    surface: si as u16,
                });
            }
        }
        self.horseshoe_dir = horseshoe_direction(flow);
        Ok(())
    }

    /// Fills the wake segment set from every wake with its net circulations, and the horseshoe
    /// legs. `_for_field` is only a reading aid at call sites.
    pub(crate) fn build_wake_segments(&mut self, _for_field: bool) {
        let segs = &mut self.wake_segs;
        segs.clear();
        self.legs.clear();
        let core = self.core;
        let rc = self.wake_core_m;
        let surface_rc = self.surface_core_m;
        for s in &self.surfaces {
            let (n, rows) = (s.n, s.wake.rows);
            if rows == 0 {
                continue;
            }
            let w = n + 1;
            let g = &s.wake.gamma;
            let pt = |r: usize, j: usize| -> P3 {
                let p = s.wake.points[r * w + j];
                [p.x, p.y, p.z]
            };
            // Spanwise segments W(r, j) → W(r, j+1): Γ(r, j) − Γ(r−1, j).
            let last_row = if self.horseshoe { rows - 1 } else { rows };
            for r in 0..=last_row {
                for j in 0..n {
                    let here = if r < rows { g[r * n + j] } else { 0.0 };
                    let before = if r > 0 { g[(r - 1) * n + j] } else { 0.0 };
                    let gam = here - before;
                    let (a, b) = (pt(r, j), pt(r, j + 1));
                    let len = norm(super::lattice::sub(b, a));
                    // Row 0's leading segment lies on the trailing segment of the last bound
                    // ring; the two cancel in steady flow only if they are regularised alike,
                    // so it takes the surface core, not the wake core (with a 5 cm wake core
                    // on a 1/6 m panel the mismatch alone halved the HALE wing's lift).
                    let seg_rc = if r == 0 { surface_rc } else { rc };
                    segs.push(a, b, gam, core.parameter(seg_rc, len));
                }
            }
            // Chordwise segments W(r, g) → W(r+1, g): Γ(r, g−1) − Γ(r, g).
            for r in 0..rows {
                for c in 0..=n {
                    let left = if c > 0 { g[r * n + c - 1] } else { 0.0 };
                    let right = if c < n { g[r * n + c] } else { 0.0 };
                    let (a, b) = (pt(r, c), pt(r + 1, c));
                    let len = norm(super::lattice::sub(b, a));
                    segs.push(a, b, left - right, core.parameter(rc, len));
                }
            }
            if self.horseshoe {
                for c in 0..=n {
                    let left = if c > 0 {
                        g[(rows - 1) * n + c - 1]
                    } else {
                        0.0
                    };
                    let right = if c < n { g[(rows - 1) * n + c] } else { 0.0 };
                    self.legs.push(Leg {
                        start: pt(rows, c),
                        dir: self.horseshoe_dir,
                        gamma: left - right,
                    });
                }
            }
        }
        segs.seal();
    }

    /// Fills the field set: bound segments with their net circulations plus the wake set.
    /// Call after [`Uvlm::build_wake_segments`].
    ///
    /// `for_wake_points`: the set convects the wake, so the bound segments act through the
    /// larger of the surface and the wake core radius. A wake point that the roll-up carries
    /// through a surface (the paper's wake–tail crossing) then sees a regularised bound vortex,
    /// as it sees every wake filament; without it a point passing within millimetres of a
    /// core-free bound segment of the tail is flung away and the roll-up diverges. The
    /// collocation points (influence matrix) keep the small surface core, which the lift
    /// slope needs (`docs/verification.md`, Vortex core on the lattice).
    pub(crate) fn build_field_segments(&mut self, for_wake_points: bool) {
        let f = &mut self.field_segs;
        f.clear();
        let b = &self.bound_segs;
        let (core, rc) = (self.core, self.wake_core_m.max(self.surface_core_m));
        for (i, info) in self.bound_info.iter().enumerate() {
            let gp = if info.plus != usize::MAX {
                self.gamma[info.plus]
            } else {
                0.0
            };
            let gm = if info.minus != usize::MAX {
                self.gamma[info.minus]
            } else {
                0.0
            };
            let (pa, pb) = ([b.xa[i], b.ya[i], b.za[i]], [b.xb[i], b.yb[i], b.zb[i]]);
            let c = if for_wake_points {
                core.parameter(rc, norm(super::lattice::sub(pb, pa)))
            } else {
                b.core[i]
            };
            f.push(pa, pb, gp - gm, c);
        }
        let w = &self.wake_segs;
        for i in 0..w.len() {
            f.push(
                [w.xa[i], w.ya[i], w.za[i]],
                [w.xb[i], w.yb[i], w.zb[i]],
                w.gamma[i],
                w.core[i],
            );
        }
        f.seal();
    }

    /// Adds the horseshoe legs' velocity at `self.points[..np]` to `self.point_velocity`
    /// (on the threads of `par`; each point's sum is unchanged by the split).
    fn add_leg_velocities(&mut self, np: usize, par: Par<'_>) {
        let (model, cutoff, rc) = (self.model, self.cutoff_m, self.wake_core_m);
        let legs = &self.legs[..];
        if legs.is_empty() {
            return;
        }
        share_points(
            par,
            &self.points[..np],
            &mut self.point_velocity[..np],
            &|p, o| add_leg_velocities_to(model, legs, rc, cutoff, p, o),
        );
    }

    /// Whether the free-wake roll-up goes through the treecode: configured, and the kernel is
    /// one the treecode's near field reproduces (the offset core, no far-field cut-off; with
    /// another core model or a cut-off the direct sum is used). Below `treecode_min_segments`
    /// field segments a step still uses the direct sum.
    pub(crate) fn uses_treecode(&self) -> bool {
        self.accel.tree.is_some() && self.model == CoreModel::Offset && self.cutoff_m.is_none()
    }

    /// Adds the velocity of the field set (bound + wake segments, no horseshoe legs) at
    /// `self.points[..np]` to `self.point_velocity`: through the treecode (module docs of
    /// [`super::treecode`]: Barnes–Hut, quadrupole moments, near field summed directly with the
    /// same offset core) when [`Uvlm::uses_treecode`], else by the direct sum (Eq. (10)).
    fn add_field_velocities(&mut self, np: usize, par: Par<'_>) -> Result<(), AeroStepError> {
        let use_tree = self.uses_treecode();
        let ns = self.field_segs.len();
        let tw = match self.accel.tree.as_mut() {
            Some(tw) if use_tree && ns >= tw.min_segments => tw,
            _ => {
                add_velocities_split(
                    par,
                    self.model,
                    &self.field_segs,
                    &self.points[..np],
                    self.cutoff_m,
                    &mut self.point_velocity[..np],
                );
                return Ok(());
            }
        };
        add_tree_velocities(
            tw,
            par,
            &self.field_segs,
            &self.points[..np],
            self.wake_core_m,
            &mut self.point_velocity[..np],
        )
    }

    /// Velocity induced by all wakes (and horseshoe legs) at every collocation point. With
    /// `allow_tree` and the treecode in use ([`Uvlm::uses_treecode`], at least
    /// `treecode_min_segments` wake segments) the wake segments act through the treecode,
    /// otherwise by the direct sum (Eq. (10)); the legs always directly.
    pub(crate) fn evaluate_wake_at_collocation(&mut self, par: Par<'_>) {
        self.evaluate_wake_at_collocation_with(true, par);
    }

    /// [`Uvlm::evaluate_wake_at_collocation`], the treecode allowed or not. A treecode error
    /// (only a non-finite wake, since every capacity is sized at construction) falls back to
    /// the direct sum, whose non-finite result the solve stage reports.
    pub(crate) fn evaluate_wake_at_collocation_with(&mut self, allow_tree: bool, mut par: Par<'_>) {
        let mut np = 0;
        for s in &self.surfaces {
            for c in &s.rings.colloc {
                self.points[np] = *c;
                np += 1;
            }
        }
        self.point_velocity[..np].fill([0.0; 3]);
        if allow_tree && self.uses_wake_reuse() && self.add_wake_velocities_reused() {
            self.add_leg_velocities(np, par);
            self.wake_colloc.copy_from_slice(&self.point_velocity[..np]);
            return;
        }
        let use_tree = allow_tree && self.uses_treecode();
        let ns = self.wake_segs.len();
        let tree = match self.accel.tree_colloc.as_mut() {
            Some(tw) if use_tree && ns >= tw.min_segments => Some(tw),
            _ => None,
        };
        let tree_done = match tree {
            Some(tw) => add_tree_velocities(
                tw,
                par.reborrow(),
                &self.wake_segs,
                &self.points[..np],
                self.wake_core_m,
                &mut self.point_velocity[..np],
            )
            .is_ok(),
            None => false,
        };
        if !tree_done && !self.wake_segs.is_empty() {
            self.point_velocity[..np].fill([0.0; 3]);
            add_velocities_split(
                par.reborrow(),
                self.model,
                &self.wake_segs,
                &self.points[..np],
                self.cutoff_m,
                &mut self.point_velocity[..np],
            );
        }
        self.add_leg_velocities(np, par);
        // Surfaces are stored in global ring order, so the points are too.
        self.wake_colloc.copy_from_slice(&self.point_velocity[..np]);
    }

    /// Segments of wake strip `j` of surface `s` with unit circulation in every row (inner
    /// spanwise segments cancel): the trailing-edge segment, the two side lines and, without a
    /// horseshoe, the closing segment. Used to fold the steady wake into the influence matrix.
    pub(crate) fn build_unit_strip(&mut self, s: usize, j: usize) {
        let su = &self.surfaces[s];
        let (n, rows) = (su.n, su.wake.rows);
        let w = n + 1;
        let pt = |r: usize, c: usize| -> P3 {
            let p = su.wake.points[r * w + c];
            [p.x, p.y, p.z]
        };
        let segs = &mut self.strip_segs;
        segs.clear();
        let core = self.core;
        let rc = self.wake_core_m;
        // The strip's leading segment lies on the bound trailing segment: surface core, as in
        // `build_wake_segments`.
        segs.push(
            pt(0, j),
            pt(0, j + 1),
            1.0,
            core.parameter(
                self.surface_core_m,
                norm(super::lattice::sub(pt(0, j + 1), pt(0, j))),
            ),
        );
        let mut push = |a: P3, b: P3, g: f64| {
            let len = norm(super::lattice::sub(b, a));
            segs.push(a, b, g, core.parameter(rc, len));
        };
        for r in 0..rows {
            push(pt(r, j + 1), pt(r + 1, j + 1), 1.0);
            push(pt(r, j), pt(r + 1, j), -1.0);
        }
        if !self.horseshoe {
            push(pt(rows, j), pt(rows, j + 1), -1.0);
        }
        segs.seal();
    }
}

/// Direction of the horseshoe legs: the uniform part of the air velocity relative to a.
pub(crate) fn horseshoe_direction(flow: &FlowState) -> P3 {
    let v = flow.freestream_a - flow.body_velocity_a;
    let d = [v.x, v.y, v.z];
    scale(d, 1.0 / norm(d).max(1e-300))
}

/// Workspaces of the accelerated wake evaluation: the treecode over the field segments for the
/// free-wake roll-up and its structure-of-arrays target and output buffers. Sized once in
/// [`Uvlm::new`]; nothing here allocates during a step.
#[derive(Clone)]
pub(crate) struct WakeAccel {
    /// Treecode of the free-wake roll-up (`None`: direct sum).
    tree: Option<TreeWork>,
    /// Treecode of the wake's velocity at the collocation points: a second instance, so that
    /// each keeps the topology of its own segment and target sets
    /// ([`Treecode::set_topology_steps`]).
    tree_colloc: Option<TreeWork>,
}

/// The treecode and its buffers.
#[derive(Clone)]
struct TreeWork {
    tc: Treecode,
    theta: f64,
    leaf_size: usize,
    min_segments: usize,
    tx: Vec<f64>,
    ty: Vec<f64>,
    tz: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    w: Vec<f64>,
    /// Work counts summed over every evaluation since construction (diagnostics).
    stats: TreecodeStats,
}

impl TreeWork {
    fn new(
        max_segments: usize,
        max_targets: usize,
        leaf_size: usize,
        theta: f64,
        min_segments: usize,
    ) -> Self {
        let z = || vec![0.0; max_targets];
        Self {
            tc: Treecode::with_capacities(max_segments, max_targets, leaf_size),
            theta,
            leaf_size,
            min_segments,
            tx: z(),
            ty: z(),
            tz: z(),
            u: z(),
            v: z(),
            w: z(),
            stats: TreecodeStats::default(),
        }
    }
}

impl WakeAccel {
    /// `use_tree`: build the treecode for `max_segments` field segments and `max_targets`
    /// wake points (used once the field holds `min_segments`).
    pub(crate) fn new(
        use_tree: bool,
        max_segments: usize,
        max_targets: usize,
        (leaf_size, theta, min_segments): (usize, f64, usize),
    ) -> Self {
        Self {
            tree: use_tree
                .then(|| TreeWork::new(max_segments, max_targets, leaf_size, theta, min_segments)),
            tree_colloc: use_tree
                .then(|| TreeWork::new(max_segments, max_targets, leaf_size, theta, min_segments)),
        }
    }
    /// Builds that share one treecode topology ([`Treecode::set_topology_steps`]), with the
    /// four partitions (roll-up sources and targets, collocation sources and targets) renewed
    /// at different steps ([`Treecode::set_topology_phase`]), so that no one step pays for
    /// renewing all four.
    pub(crate) fn set_topology_steps(&mut self, steps: u32) {
        let q = steps / 4;
        if let Some(tw) = self.tree.as_mut() {
            tw.tc.set_topology_steps(steps);
            tw.tc.set_topology_phase(0, 2 * q);
        }
        if let Some(tw) = self.tree_colloc.as_mut() {
            tw.tc.set_topology_steps(steps);
            tw.tc.set_topology_phase(q, 3 * q);
        }
    }
    /// The error-controlled acceptance ([`Treecode::set_error_tolerance`]) of the roll-up tree.
    /// The collocation tree keeps `b < θ d` alone: the loads are far more sensitive to the
    /// wake's velocity at the collocation points than the roll-up is to its own: with the
    /// tolerance on both trees the loads' error against the direct sum grows by orders of
    /// magnitude for few pairs saved.
    pub(crate) fn set_error_tolerance(&mut self, tolerance: f64, theta_max: f64) {
        if let Some(tw) = self.tree.as_mut() {
            tw.tc.set_error_tolerance(tolerance, theta_max);
        }
        if let Some(tw) = self.tree_colloc.as_mut() {
            tw.tc.set_error_tolerance(0.0, theta_max);
        }
    }
    /// Forgets the velocity scales of the strength test (a run started over).
    pub(crate) fn forget_speeds(&mut self) {
        for tw in [self.tree.as_mut(), self.tree_colloc.as_mut()]
            .into_iter()
            .flatten()
        {
            tw.tc.forget_speeds();
        }
    }
    /// Work counts summed over every evaluation: (roll-up, collocation).
    pub(crate) fn treecode_stats(&self) -> (TreecodeStats, TreecodeStats) {
        let get = |t: &Option<TreeWork>| t.as_ref().map(|t| t.stats).unwrap_or_default();
        (get(&self.tree), get(&self.tree_colloc))
    }
}

impl std::fmt::Debug for WakeAccel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WakeAccel")
            .field(
                "treecode",
                &self.tree.as_ref().map(|t| (t.theta, t.leaf_size)),
            )
            .finish()
    }
}

/// `out[k] += v(points[k])` from `segs` (direct sum), on one or two threads. Each point's sum
/// is the same arithmetic whichever thread runs it, so the result is bit-identical.
fn add_velocities_split(
    par: Par<'_>,
    model: crate::config::aero::CoreModel,
    segs: &biot_savart::Segments,
    points: &[P3],
    cutoff_m: Option<f64>,
    out: &mut [P3],
) {
    share_points(par, points, out, &|p, o| {
        biot_savart::add_velocities(model, segs, p, cutoff_m, o)
    });
}

/// `f(points, out)` over [`PIECES`] runs of the points, shared by the threads of `par`
/// ([`Par::share`]) when there are at least 16 points. Each run starts on an 8-point lane boundary, so that a point meets
/// the same vector arithmetic whichever run holds it (and the runs do not depend on the thread
/// count).
fn share_points(
    par: Par<'_>,
    points: &[P3],
    out: &mut [P3],
    f: &(dyn Fn(&[P3], &mut [P3]) + Sync),
) {
    let n = points.len().min(out.len());
    let mut rest = &mut out[..n];
    let pieces = Claims::new(std::array::from_fn::<_, PIECES, _>(|c| {
        let (first, len) = piece(n, c, 8);
        let (o, r) = std::mem::take(&mut rest).split_at_mut(len);
        rest = r;
        (len > 0).then(|| (&points[first..first + len], o))
    }));
    par.when(n >= 16).share(&|end| {
        while let Some((p, o)) = pieces.claim(end) {
            f(p, o);
        }
    });
}

/// `out[k] += v(points[k])` from `segs` through the treecode (Barnes–Hut, quadrupole
/// moments, near field with each segment's offset core), on one or two threads; the two-thread
/// result is bit-identical ([`super::treecode`] module docs, "Determinism and threads").
fn add_tree_velocities(
    tw: &mut TreeWork,
    mut par: Par<'_>,
    f: &biot_savart::Segments,
    points: &[P3],
    rc: f64,
    point_velocity: &mut [P3],
) -> Result<(), AeroStepError> {
    let np = points.len();
    let ns = f.len();
    let segs = SegmentSlices {
        x1: &f.xa[..ns],
        y1: &f.ya[..ns],
        z1: &f.za[..ns],
        x2: &f.xb[..ns],
        y2: &f.yb[..ns],
        z2: &f.zb[..ns],
        gamma: &f.gamma[..ns],
    };
    {
        // The per-leaf half of the build on both threads (bit-identical either way).
        let mut fork = |w: &mut (dyn FnMut() + Send), m: &mut dyn FnMut()| {
            par.reborrow().when(ns >= 512).fork_join(w, m)
        };
        tw.tc
            .build_with_core_params_forked(&segs, &f.core[..ns], &mut fork)
            .map_err(AeroStepError::Treecode)?;
    }
    for (k, p) in points.iter().enumerate() {
        tw.tx[k] = p[0];
        tw.ty[k] = p[1];
        tw.tz[k] = p[2];
    }
    let targets = PointSlices {
        x: &tw.tx[..np],
        y: &tw.ty[..np],
        z: &tw.tz[..np],
    };
    let theta = tw.theta;
    let mut out = VelocitySlicesMut {
        u: &mut tw.u[..np],
        v: &mut tw.v[..np],
        w: &mut tw.w[..np],
    };
    // The strength test's scale: the largest velocity this tree gave last time (the same
    // targets one step earlier; the first evaluation has none and uses `b < θ d` alone).
    let scale = tw.tc.last_max_speed();
    tw.tc.set_velocity_scale(scale);
    match par.threads() {
        1 => {
            tw.stats += tw
                .tc
                .velocities(&targets, theta, rc, &mut out)
                .map_err(AeroStepError::Treecode)?;
        }
        _ => {
            {
                // A new target partition's two halves on both threads (the same tree).
                let mut fork = |w: &mut (dyn FnMut() + Send), m: &mut dyn FnMut()| {
                    par.reborrow().when(np >= 512).fork_join(w, m)
                };
                tw.tc
                    .prepare_targets_forked(&targets, np, &mut fork)
                    .map_err(AeroStepError::Treecode)?;
            }
            // Chunks of targets claimed by both threads as they go (see
            // `Treecode::evaluate_shared`): the slower thread, whichever it is, does less.
            let mut share = |job: &(dyn Fn(End) + Sync)| par.share(job);
            tw.stats += tw
                .tc
                .evaluate_shared(theta, rc, &mut share)
                .map_err(AeroStepError::Treecode)?;
            tw.tc.finish(&mut out);
        }
    }
    for (k, v) in point_velocity.iter_mut().enumerate() {
        v[0] += out.u[k];
        v[1] += out.v[k];
        v[2] += out.w[k];
    }
    Ok(())
}

/// `v[k] += Σ legs` at `points[k]` (semi-infinite horseshoe legs, Katz & Plotkin Eq. 10.117
/// form of [`biot_savart::semi_infinite_velocity`]).
fn add_leg_velocities_to(
    model: crate::config::aero::CoreModel,
    legs: &[Leg],
    rc: f64,
    cutoff_m: Option<f64>,
    points: &[P3],
    out: &mut [P3],
) {
    let cut2 = cutoff_m.map(|c| c * c);
    for (p, v) in points.iter().zip(out.iter_mut()) {
        for leg in legs {
            if let Some(c2) = cut2 {
                let d = super::lattice::sub(*p, leg.start);
                if super::lattice::dot(d, d) > c2 {
                    continue;
                }
            }
            let u = biot_savart::semi_infinite_velocity(model, *p, leg.start, leg.dir, rc);
            for q in 0..3 {
                v[q] += leg.gamma * u[q];
            }
        }
    }
}

//! The wake (Eq. (13) of the paper): shedding from the trailing edges, convection (frozen or
//! free, forward Euler), truncation to the newest rows, the optional semi-infinite horseshoe
//! ending and the far-field cut-off.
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
//! The segment of row 0 that lies on the bound trailing-edge segment is kept in the wake set
//! (with the wake circulation and core), the bound one in the bound set: the pair is evaluated
//! twice, which costs `n` segments out of the wake's thousands.

use super::biot_savart;
use super::lattice::{norm, scale, P3};
use super::{air_velocity, AeroStage, AeroStepError, FlowState, Uvlm};
use crate::config::aero::WakeConvection;
use nalgebra::Vector3;

/// The wake of one surface.
#[derive(Debug, Clone)]
pub struct Wake {
    /// Rows currently kept.
    pub rows: usize,
    pub max_rows: usize,
    pub n: usize,
    /// `(max_rows + 2) × (n + 1)` points (one spare row for shifting).
    pub points: Vec<Vector3<f64>>,
    /// `(max_rows + 1) × n` ring circulations, row 0 the newest.
    pub gamma: Vec<f64>,
}

/// A semi-infinite vortex leg of the horseshoe ending.
#[derive(Debug, Clone, Copy)]
pub struct Leg {
    pub start: P3,
    /// Unit direction to infinity.
    pub dir: P3,
    pub gamma: f64,
}

impl Wake {
    pub fn new(max_rows: usize, n: usize) -> Self {
        Self {
            rows: 0,
            max_rows,
            n,
            points: vec![Vector3::zeros(); (max_rows + 2) * (n + 1)],
            gamma: vec![0.0; (max_rows + 1) * n],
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
}

impl Uvlm {
    /// Convects every wake point for `dt_s` with the frozen or free velocity, then sheds a new
    /// row carrying the current (previous-step) trailing-edge circulation and truncates.
    pub(crate) fn convect_and_shed(
        &mut self,
        flow: &FlowState,
        dt_s: f64,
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
            self.build_field_segments();
            let (model, cutoff, rc) = (self.model, self.cutoff_m, self.wake_core_m);
            biot_savart::add_velocities(
                model,
                &self.field_segs,
                &self.points[..np],
                cutoff,
                &mut self.point_velocity[..np],
            );
            self.add_leg_velocities(np);
            let _ = rc;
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
            // Shift one row aft, dropping the oldest beyond the maximum.
            let keep_point_rows = (s.wake.rows + 1).min(s.wake.max_rows);
            s.wake.points.copy_within(0..keep_point_rows * w, w);
            let keep_rows = s.wake.rows.min(s.wake.max_rows - 1);
            let n = s.n;
            s.wake.gamma.copy_within(0..keep_rows * n, n);
            s.wake.rows = (s.wake.rows + 1).min(s.wake.max_rows);
            s.wake.attach(&s.rings.corner, s.m, s.n);
            let te = s.ring_offset + (s.m - 1) * n;
            s.wake.gamma[..n].copy_from_slice(&self.gamma[te..te + n]);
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
    /// velocity carries the previous one in `dt_s`, `max_rows` rows.
    pub(crate) fn lay_out_steady_wake(
        &mut self,
        flow: &FlowState,
        dt_s: f64,
    ) -> Result<(), AeroStepError> {
        for (si, s) in self.surfaces.iter_mut().enumerate() {
            s.wake.attach(&s.rings.corner, s.m, s.n);
            let w = s.n + 1;
            for r in 0..s.wake.max_rows {
                for j in 0..w {
                    let p = s.wake.points[r * w + j];
                    let v = air_velocity(flow, [p.x, p.y, p.z], [0.0; 3], false);
                    s.wake.points[(r + 1) * w + j] = p + Vector3::new(v[0], v[1], v[2]) * dt_s;
                }
            }
            s.wake.rows = s.wake.max_rows;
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
    pub(crate) fn build_field_segments(&mut self) {
        let f = &mut self.field_segs;
        f.clear();
        let b = &self.bound_segs;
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
            f.push(
                [b.xa[i], b.ya[i], b.za[i]],
                [b.xb[i], b.yb[i], b.zb[i]],
                gp - gm,
                b.core[i],
            );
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

    /// Adds the horseshoe legs' velocity at `self.points[..np]` to `self.point_velocity`.
    fn add_leg_velocities(&mut self, np: usize) {
        let (model, cutoff, rc) = (self.model, self.cutoff_m, self.wake_core_m);
        let cut2 = cutoff.map(|c| c * c);
        for (p, v) in self.points[..np].iter().zip(&mut self.point_velocity[..np]) {
            for leg in &self.legs {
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

    /// Velocity induced by all wakes (and horseshoe legs) at every collocation point.
    pub(crate) fn evaluate_wake_at_collocation(&mut self) {
        let mut np = 0;
        for s in &self.surfaces {
            for c in &s.rings.colloc {
                self.points[np] = *c;
                np += 1;
            }
        }
        self.point_velocity[..np].fill([0.0; 3]);
        if !self.wake_segs.is_empty() {
            biot_savart::add_velocities(
                self.model,
                &self.wake_segs,
                &self.points[..np],
                self.cutoff_m,
                &mut self.point_velocity[..np],
            );
        }
        self.add_leg_velocities(np);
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

//! Non-penetration (Eq. (9) of the paper, in matrix form Eq. (12)):
//! `Σ_l a_kl Γ_l + Σ_l a*_kl Γ*_l + w_k = 0` at every collocation point `k`, with
//! `a_kl = v_l(x_k)·n_k` the normal velocity ring `l` induces at unit circulation (Biot–Savart,
//! Eq. (10)) and `w_k = (v_air + v_wake)(x_k)·n_k` the normal-wash of the free stream, gust,
//! body and structural motion and of the wakes (whose circulations are known in the explicit
//! shedding scheme).
//!
//! The influence matrix of all bound rings of all surfaces (full mutual interference) is
//! assembled segment by segment: every shared segment is evaluated once and added to the two
//! rings it bounds with opposite signs. It is factorised with faer's partial-pivoting LU in
//! place, with its work memory allocated once at construction, and only when the geometry
//! changed. The same pass stores, per collocation point, the velocity vectors the bound rings
//! induce that the loads need: all rings of the other surfaces, and the chordwise (trailing)
//! and trailing-edge segments of the own surface (Katz & Plotkin's `w_ind`, for induced drag).
//!
//! Steady solution: the wake of each strip carries its trailing-edge circulation, so its unit
//! influence is added to the column of that trailing-edge ring (a second matrix, factorised
//! when a steady solution is asked for).

// Comparisons are written `!(x > limit)` on purpose: NaN must fail them.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::biot_savart;
use super::lattice::{dot, norm, sub, P3};
use super::{AeroError, AeroStage, AeroStepError, BoundSegment, FlowState, Uvlm};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::lu::partial_pivoting::{factor, solve};
use faer::{MatMut, MatRef, Par};

/// Relative distance below which a collocation point counts as lying on a segment.
const ON_SEGMENT_TOL: f64 = 1e-9;

/// Matrices, factorisations and scratch of the non-penetration solve.
pub struct Solver {
    k: usize,
    /// Influence matrix, row-major `k × k` (row = collocation point).
    aic: Vec<f64>,
    /// LU factors of the unsteady matrix, column-major.
    lu: Vec<f64>,
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
    /// LU factors of the steady (wake-folded) matrix, column-major.
    lu_steady: Vec<f64>,
    /// Row-major scratch of the wake-folded steady matrix.
    folded: Vec<f64>,
    perm_steady: Vec<usize>,
    perm_inv_steady: Vec<usize>,
    stack: MemBuffer,
    rhs: Vec<f64>,
    /// Bound-ring velocity vectors for the loads: `(k_target * 3 + c) * k + l`.
    pub bound_velocity: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    vz: Vec<f64>,
}

impl std::fmt::Debug for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Solver")
            .field("k", &self.k)
            .finish_non_exhaustive()
    }
}

impl Solver {
    pub fn new(k: usize) -> Self {
        let req = StackReq::any_of(&[
            factor::lu_in_place_scratch::<usize, f64>(k, k, Par::Seq, Default::default()),
            solve::solve_in_place_scratch::<usize, f64>(k, 1, Par::Seq),
        ]);
        Self {
            k,
            aic: vec![0.0; k * k],
            lu: vec![0.0; k * k],
            perm: vec![0; k],
            perm_inv: vec![0; k],
            lu_steady: vec![0.0; k * k],
            folded: vec![0.0; k * k],
            perm_steady: vec![0; k],
            perm_inv_steady: vec![0; k],
            stack: MemBuffer::new(req),
            rhs: vec![0.0; k],
            bound_velocity: vec![0.0; 3 * k * k],
            vx: Vec::new(),
            vy: Vec::new(),
            vz: Vec::new(),
        }
    }

    /// Factorises `aic + fold` (row-major sources) into `lu`, column-major. Checks the pivots.
    fn factor_into(
        k: usize,
        src: &[f64],
        lu: &mut [f64],
        perm: &mut [usize],
        perm_inv: &mut [usize],
        stack: &mut MemBuffer,
    ) -> Result<(), AeroStepError> {
        let a = MatRef::from_row_major_slice(src, k, k);
        let mut m = MatMut::from_column_major_slice_mut(lu, k, k);
        m.copy_from(a);
        let _ = factor::lu_in_place(
            m.rb_mut(),
            perm,
            perm_inv,
            Par::Seq,
            MemStack::new(stack),
            Default::default(),
        );
        let scale = src.iter().fold(0.0f64, |acc, x| acc.max(x.abs()));
        for i in 0..k {
            let d = lu[i * k + i];
            if !(d.abs() > 1e-13 * scale) {
                return Err(AeroStepError::Singular {
                    pivot: i as u32,
                    value: d,
                });
            }
        }
        Ok(())
    }

    fn solve_with(
        k: usize,
        lu: &[f64],
        perm: &[usize],
        perm_inv: &[usize],
        rhs: &mut [f64],
        stack: &mut MemBuffer,
    ) {
        let lu = MatRef::from_column_major_slice(lu, k, k);
        let p = faer::perm::PermRef::new_checked(perm, perm_inv, k);
        let r = MatMut::from_column_major_slice_mut(rhs, k, 1);
        solve::solve_in_place(lu, lu, p, r, Par::Seq, MemStack::new(stack));
    }
}

use faer::reborrow::ReborrowMut;

/// Lists the bound segments of one surface in the order [`Uvlm::fill_bound_segments`] fills them:
/// spanwise segments `R(i, j) → R(i, j+1)` (`i = 0..=m`), then chordwise segments
/// `R(i, g) → R(i+1, g)` (`g = 0..=n`).
pub(crate) fn enumerate_bound_segments(
    surface: usize,
    m: usize,
    n: usize,
    offset: usize,
    out: &mut Vec<BoundSegment>,
) {
    let ring = |i: usize, j: usize| offset + i * n + j;
    for i in 0..=m {
        for j in 0..n {
            out.push(BoundSegment {
                plus: if i < m { ring(i, j) } else { usize::MAX },
                minus: if i > 0 { ring(i - 1, j) } else { usize::MAX },
                surface,
                chordwise: false,
            });
        }
    }
    for i in 0..m {
        for g in 0..=n {
            out.push(BoundSegment {
                plus: if g > 0 { ring(i, g - 1) } else { usize::MAX },
                minus: if g < n { ring(i, g) } else { usize::MAX },
                surface,
                chordwise: true,
            });
        }
    }
}

impl Uvlm {
    /// Fills the bound segment set from the ring corners (unit circulation; the core parameter
    /// uses the surface core radius).
    fn fill_bound_segments(&mut self) {
        let segs = &mut self.bound_segs;
        segs.clear();
        let core = self.core;
        let rc = self.surface_core_m;
        for s in &self.surfaces {
            let (m, n) = (s.m, s.n);
            let w = n + 1;
            let c = &s.rings.corner;
            let mut push = |a: P3, b: P3| {
                let len = norm(sub(b, a));
                segs.push(a, b, 1.0, core.parameter(rc, len));
            };
            for i in 0..=m {
                for j in 0..n {
                    push(c[i * w + j], c[i * w + j + 1]);
                }
            }
            for i in 0..m {
                for g in 0..=n {
                    push(c[i * w + g], c[(i + 1) * w + g]);
                }
            }
        }
        segs.seal();
    }

    /// Assembles the influence matrix and the loads' bound-velocity vectors, checks for
    /// collocation points on bound segments, and factorises.
    pub(crate) fn assemble_and_factor(&mut self) -> Result<(), AeroStepError> {
        self.fill_bound_segments();
        let k = self.k_total;
        let ns = self.bound_info.len();
        let cap = self.bound_segs.capacity();
        let sv = &mut self.solver;
        if sv.vx.len() < cap {
            sv.vx.resize(cap, 0.0);
            sv.vy.resize(cap, 0.0);
            sv.vz.resize(cap, 0.0);
        }
        sv.aic.fill(0.0);
        sv.bound_velocity.fill(0.0);
        let segs = &self.bound_segs;
        for (ts, s) in self.surfaces.iter().enumerate() {
            for (kl, (p, nrm)) in s.rings.colloc.iter().zip(&s.rings.normal).enumerate() {
                let kg = s.ring_offset + kl;
                // Degenerate geometry: the point on a bound segment.
                for i in 0..ns {
                    let a = [segs.xa[i], segs.ya[i], segs.za[i]];
                    let b = [segs.xb[i], segs.yb[i], segs.zb[i]];
                    let l0 = norm(sub(b, a));
                    let excess = norm(sub(*p, a)) + norm(sub(*p, b)) - l0;
                    if excess <= ON_SEGMENT_TOL * l0 {
                        return Err(AeroStepError::CollocationOnSegment {
                            surface: ts as u16,
                            panel: kl as u32,
                        });
                    }
                }
                biot_savart::unit_velocities(
                    self.model, segs, *p, &mut sv.vx, &mut sv.vy, &mut sv.vz,
                );
                let row = &mut sv.aic[kg * k..(kg + 1) * k];
                for (i, info) in self.bound_info.iter().enumerate() {
                    let v = [sv.vx[i], sv.vy[i], sv.vz[i]];
                    let a = dot(v, *nrm);
                    if info.plus != usize::MAX {
                        row[info.plus] += a;
                    }
                    if info.minus != usize::MAX {
                        row[info.minus] -= a;
                    }
                }
                for (i, info) in self.bound_info.iter().enumerate() {
                    // Own spanwise bound vortices are left out of the loads' velocity, except
                    // the trailing-edge segments: with the wake's first segment they form the
                    // force-free shed vortex (zero in a steady state).
                    if info.surface == ts && !info.chordwise && info.plus != usize::MAX {
                        continue;
                    }
                    for c in 0..3 {
                        let v = [sv.vx[i], sv.vy[i], sv.vz[i]][c];
                        let base = (kg * 3 + c) * k;
                        if info.plus != usize::MAX {
                            sv.bound_velocity[base + info.plus] += v;
                        }
                        if info.minus != usize::MAX {
                            sv.bound_velocity[base + info.minus] -= v;
                        }
                    }
                }
            }
        }
        if !sv.aic.iter().all(|x| x.is_finite()) {
            return Err(AeroStepError::NonFinite {
                stage: AeroStage::Solve,
                surface: u16::MAX,
            });
        }
        Solver::factor_into(
            k,
            &sv.aic,
            &mut sv.lu,
            &mut sv.perm,
            &mut sv.perm_inv,
            &mut sv.stack,
        )
    }

    /// Solves `A Γ = −(v_air + v_wake)·n` for the bound circulations.
    pub(crate) fn solve_unsteady(&mut self) -> Result<(), AeroStepError> {
        let k = self.k_total;
        for s in &self.surfaces {
            for (kl, nrm) in s.rings.normal.iter().enumerate() {
                let kg = s.ring_offset + kl;
                let a = self.air_colloc[kg];
                let w = self.wake_colloc[kg];
                self.solver.rhs[kg] = -(dot(a, *nrm) + dot(w, *nrm));
            }
        }
        let sv = &mut self.solver;
        Solver::solve_with(
            k,
            &sv.lu,
            &sv.perm,
            &sv.perm_inv,
            &mut sv.rhs,
            &mut sv.stack,
        );
        if !sv.rhs.iter().all(|x| x.is_finite()) {
            return Err(AeroStepError::NonFinite {
                stage: AeroStage::Solve,
                surface: u16::MAX,
            });
        }
        self.gamma.copy_from_slice(&sv.rhs);
        Ok(())
    }

    /// Steady system: folds each wake strip (unit circulation in every row, plus the
    /// horseshoe legs) into the column of its trailing-edge ring, factorises and solves with
    /// the normal-wash of the air velocity alone.
    pub(crate) fn solve_steady_system(&mut self, flow: &FlowState) -> Result<(), AeroError> {
        let k = self.k_total;
        {
            let sv = &mut self.solver;
            sv.folded.copy_from_slice(&sv.aic);
        }
        self.horseshoe_dir = super::wake::horseshoe_direction(flow);
        let dir = self.horseshoe_dir;
        for s in 0..self.surfaces.len() {
            let (m, n, off) = (
                self.surfaces[s].m,
                self.surfaces[s].n,
                self.surfaces[s].ring_offset,
            );
            let rows = self.surfaces[s].wake.rows;
            let w = n + 1;
            for j in 0..n {
                self.build_unit_strip(s, j);
                let col = off + (m - 1) * n + j;
                let leg_a = self.surfaces[s].wake.points[rows * w + j];
                let leg_b = self.surfaces[s].wake.points[rows * w + j + 1];
                for t in &self.surfaces {
                    for (kl, (p, nrm)) in t.rings.colloc.iter().zip(&t.rings.normal).enumerate() {
                        let mut v = biot_savart::velocity_at(
                            self.model,
                            &self.strip_segs,
                            *p,
                            self.cutoff_m,
                        );
                        if self.horseshoe {
                            // Legs: +1 at column j+1, −1 at column j (ring orientation).
                            let ua = biot_savart::semi_infinite_velocity(
                                self.model,
                                *p,
                                [leg_a.x, leg_a.y, leg_a.z],
                                dir,
                                self.wake_core_m,
                            );
                            let ub = biot_savart::semi_infinite_velocity(
                                self.model,
                                *p,
                                [leg_b.x, leg_b.y, leg_b.z],
                                dir,
                                self.wake_core_m,
                            );
                            for c in 0..3 {
                                v[c] += ub[c] - ua[c];
                            }
                        }
                        self.solver.folded[(t.ring_offset + kl) * k + col] += dot(v, *nrm);
                    }
                }
            }
        }
        let sv = &mut self.solver;
        let result = Solver::factor_into(
            k,
            &sv.folded,
            &mut sv.lu_steady,
            &mut sv.perm_steady,
            &mut sv.perm_inv_steady,
            &mut sv.stack,
        );
        result?;
        for s in &self.surfaces {
            for (kl, nrm) in s.rings.normal.iter().enumerate() {
                let kg = s.ring_offset + kl;
                self.solver.rhs[kg] = -dot(self.air_colloc[kg], *nrm);
            }
        }
        let sv = &mut self.solver;
        Solver::solve_with(
            k,
            &sv.lu_steady,
            &sv.perm_steady,
            &sv.perm_inv_steady,
            &mut sv.rhs,
            &mut sv.stack,
        );
        if !sv.rhs.iter().all(|x| x.is_finite()) {
            return Err(AeroStepError::NonFinite {
                stage: AeroStage::Solve,
                surface: u16::MAX,
            }
            .into());
        }
        self.gamma.copy_from_slice(&sv.rhs);
        Ok(())
    }
}

/// A copy for plant snapshots: the factorisations and scratch are copied, the faer work
/// buffer is sized afresh (it holds no state between calls).
impl Clone for Solver {
    fn clone(&self) -> Self {
        let mut s = Solver::new(self.k);
        s.aic.clone_from(&self.aic);
        s.lu.clone_from(&self.lu);
        s.perm.clone_from(&self.perm);
        s.perm_inv.clone_from(&self.perm_inv);
        s.lu_steady.clone_from(&self.lu_steady);
        s.folded.clone_from(&self.folded);
        s.perm_steady.clone_from(&self.perm_steady);
        s.perm_inv_steady.clone_from(&self.perm_inv_steady);
        s.rhs.clone_from(&self.rhs);
        s.bound_velocity.clone_from(&self.bound_velocity);
        s.vx.clone_from(&self.vx);
        s.vy.clone_from(&self.vy);
        s.vz.clone_from(&self.vz);
        s
    }
}

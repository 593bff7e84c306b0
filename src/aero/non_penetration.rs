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
use crate::parallel::{self, piece, Claims, PIECES};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::lu::partial_pivoting::{factor, solve};
use faer::{MatMut, MatRef, Par};

/// Lanes of the vectorised clearance pre-test.
const LANES: usize = 8;

/// Relative distance below which a collocation point counts as lying on a segment.
const ON_SEGMENT_TOL: f64 = 1e-9;

/// Relative residual `|b − A Γ|∞ / |b|∞` at which iterative refinement stops.
const REFINE_TOLERANCE: f64 = 1e-11;
/// Refinement iterations before giving up and refactorising.
const REFINE_MAX_ITERATIONS: usize = 8;
/// Residual reduction per iteration above which refinement gives up at once.
const REFINE_GIVE_UP_CONTRACTION: f64 = 0.25;
/// Contraction `|b − A M⁻¹ b|∞ / |b|∞` of the old factors `M` above which the next geometry
/// update refactorises (each iteration then gains at least two digits).
const REFACTOR_CONTRACTION: f64 = 1e-2;

/// Where one surface's rings and bound segments sit in the global lists.
#[derive(Debug, Clone, Copy)]
struct SurfaceLayout {
    ring_offset: usize,
    m: usize,
    n: usize,
    /// First of the surface's segments in the bound segment list (spanwise segments
    /// `(m + 1) × n`, then chordwise `m × (n + 1)`, as [`enumerate_bound_segments`]).
    seg_offset: usize,
}

/// Midpoints and squared half-lengths of the bound segments: a collocation point can lie on a
/// segment only inside the sphere on it, so the exact test runs only there.
#[derive(Debug, Clone, Default)]
struct Clearance {
    mx: Vec<f64>,
    my: Vec<f64>,
    mz: Vec<f64>,
    h2: Vec<f64>,
}

/// Per-thread scratch of one influence-matrix row: unit velocities of every bound segment and
/// their normal components.
#[derive(Debug, Clone, Default)]
struct RowScratch {
    vx: Vec<f64>,
    vy: Vec<f64>,
    vz: Vec<f64>,
    d: Vec<f64>,
}

/// Matrices, factorisations and scratch of the non-penetration solve.
///
/// # Reusing factors across steps
/// A flexible wing changes its geometry every step, so the influence matrix `A` changes every
/// step, but by little: refactorising `A` (`⅔k³` flops, the largest single cost of a frozen-wake
/// step at `k` = 512) every step is wasted work. The factors `M` of an earlier matrix are kept
/// as the preconditioner of a stationary iterative refinement, `Γ₀ = M⁻¹b`,
/// `Γ_{i+1} = Γ_i + M⁻¹(b − AΓ_i)` (Golub & Van Loan, *Matrix Computations*, §3.5.3, with the
/// old factors in place of the current ones; each iteration costs one matrix–vector product and
/// two triangular solves, `3k²` flops), which converges with the contraction
/// `‖I − AM⁻¹‖` set by the geometry change since `M` was formed. It stops at a relative
/// residual of [`REFINE_TOLERANCE`]; when the contraction measured on the first residual passes
/// [`REFACTOR_CONTRACTION`] the next geometry update refactorises, and a refinement that stalls
/// refactorises at once. Every decision depends on the data only, so stepping stays
/// deterministic, and the circulations agree with a fresh factorisation to the tolerance
/// (`tests/uvlm_factor_reuse.rs`).
///
/// `A` is assembled row-major (one row per collocation point); its bytes read column-major are
/// `Aᵀ`, so `Aᵀ` is factorised (no transposing copy) and `A Γ = b` is solved with the transposed
/// solve of those factors.
pub struct Solver {
    k: usize,
    layout: Vec<SurfaceLayout>,
    /// Influence matrix, row-major `k × k` (row = collocation point).
    aic: Vec<f64>,
    /// LU factors of `Aᵀ` of the geometry when last factorised, column-major.
    lu: Vec<f64>,
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
    /// `lu` factors the current `aic`.
    factors_current: bool,
    /// The next geometry update refactorises.
    refactor_due: bool,
    /// Keep factors across geometry changes (`aero.reuse_factors`).
    reuse: bool,
    /// LU factors of the steady (wake-folded) matrix, column-major.
    lu_steady: Vec<f64>,
    /// Row-major scratch of the wake-folded steady matrix.
    folded: Vec<f64>,
    perm_steady: Vec<usize>,
    perm_inv_steady: Vec<usize>,
    stack: MemBuffer,
    /// Right-hand side of the unsteady system, its solution (in place) and refinement scratch.
    b: Vec<f64>,
    rhs: Vec<f64>,
    x: Vec<f64>,
    r: Vec<f64>,
    /// Bound-ring velocity vectors for the loads: `(k_target * 3 + c) * k + l`.
    pub bound_velocity: Vec<f64>,
    colloc: Vec<P3>,
    normal: Vec<P3>,
    clearance: Clearance,
    /// The full clearance test has passed once (at construction); later assemblies test each
    /// point against its own and the neighbouring rings' segments only.
    clearance_checked: bool,
    /// Row scratch of the calling thread and of the worker.
    scratch: [RowScratch; 2],
    stats: SolverStats,
}

/// Counters of the unsteady solve since construction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolverStats {
    /// LU factorisations of the unsteady matrix.
    pub factorisations: u64,
    /// Solves done by refinement on earlier factors.
    pub refined_solves: u64,
    /// Refinement iterations over all those solves.
    pub refine_iterations: u64,
}

impl std::fmt::Debug for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Solver")
            .field("k", &self.k)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl Solver {
    /// Workspace for surfaces of `(m, n)` rings each, in global ring order.
    pub fn new(shapes: &[(usize, usize)]) -> Self {
        let mut layout = Vec::with_capacity(shapes.len());
        let (mut ring_offset, mut seg_offset) = (0, 0);
        for &(m, n) in shapes {
            layout.push(SurfaceLayout {
                ring_offset,
                m,
                n,
                seg_offset,
            });
            ring_offset += m * n;
            seg_offset += (m + 1) * n + m * (n + 1);
        }
        let k = ring_offset;
        let ns = seg_offset;
        // The SIMD kernels write whole lanes past the last segment.
        let lanes = ns.div_ceil(biot_savart::LANES) * biot_savart::LANES + biot_savart::LANES;
        let row = || RowScratch {
            vx: vec![0.0; lanes],
            vy: vec![0.0; lanes],
            vz: vec![0.0; lanes],
            d: vec![0.0; lanes],
        };
        Self {
            k,
            layout,
            aic: vec![0.0; k * k],
            lu: vec![0.0; k * k],
            perm: vec![0; k],
            perm_inv: vec![0; k],
            factors_current: false,
            refactor_due: true,
            reuse: true,
            lu_steady: vec![0.0; k * k],
            folded: vec![0.0; k * k],
            perm_steady: vec![0; k],
            perm_inv_steady: vec![0; k],
            stack: MemBuffer::new(stack_req(k)),
            b: vec![0.0; k],
            rhs: vec![0.0; k],
            x: vec![0.0; k],
            r: vec![0.0; k],
            bound_velocity: vec![0.0; 3 * k * k],
            colloc: vec![[0.0; 3]; k],
            normal: vec![[0.0; 3]; k],
            clearance: Clearance {
                mx: vec![0.0; ns],
                my: vec![0.0; ns],
                mz: vec![0.0; ns],
                h2: vec![0.0; ns],
            },
            clearance_checked: false,
            scratch: [row(), row()],
            stats: SolverStats::default(),
        }
    }

    /// `false`: refactorise at every geometry change instead of refining on earlier factors.
    pub fn set_reuse(&mut self, reuse: bool) {
        self.reuse = reuse;
        self.refactor_due |= !reuse;
    }

    pub fn stats(&self) -> SolverStats {
        self.stats
    }

    /// Midpoints and inflated squared half-lengths of the bound segments. A point with
    /// `|p − a| + |p − b| − l ≤ τ l` lies in the ellipsoid of semi-major axis `l (1 + τ) / 2`
    /// about the midpoint, so `|p − mid|² ≤ (l/2)² (1 + τ)² < (l/2)² (1 + 10⁻⁸)` for
    /// `τ = 10⁻⁹`: outside that sphere the exact test cannot succeed.
    fn prepare_clearance(&mut self, segs: &biot_savart::Segments) {
        let c = &mut self.clearance;
        for i in 0..segs.len() {
            let (a, b) = (
                [segs.xa[i], segs.ya[i], segs.za[i]],
                [segs.xb[i], segs.yb[i], segs.zb[i]],
            );
            c.mx[i] = 0.5 * (a[0] + b[0]);
            c.my[i] = 0.5 * (a[1] + b[1]);
            c.mz[i] = 0.5 * (a[2] + b[2]);
            let half = 0.5 * norm(sub(b, a));
            c.h2[i] = half * half * (1.0 + 1e-8);
        }
    }

    /// Factorises the current matrix (as `Aᵀ`, see the type docs) and checks the pivots.
    fn refactor(&mut self) -> Result<(), AeroStepError> {
        let k = self.k;
        self.lu.copy_from_slice(&self.aic);
        let m = MatMut::from_column_major_slice_mut(&mut self.lu, k, k);
        let _ = factor::lu_in_place(
            m,
            &mut self.perm,
            &mut self.perm_inv,
            Par::Seq,
            MemStack::new(&mut self.stack),
            Default::default(),
        );
        self.stats.factorisations += 1;
        if let Err(e) = check_pivots(k, &self.aic, &self.lu) {
            self.factors_current = false;
            self.refactor_due = true;
            return Err(e);
        }
        self.factors_current = true;
        self.refactor_due = !self.reuse;
        Ok(())
    }

    /// `rhs ← A_f⁻¹ rhs`, `A_f` the matrix last factorised.
    fn solve_factored_rhs(&mut self) {
        let k = self.k;
        let lu = MatRef::from_column_major_slice(&self.lu, k, k);
        let p = faer::perm::PermRef::new_checked(&self.perm, &self.perm_inv, k);
        let r = MatMut::from_column_major_slice_mut(&mut self.rhs, k, 1);
        solve::solve_transpose_in_place(lu, lu, p, r, Par::Seq, MemStack::new(&mut self.stack));
    }

    /// Iterative refinement of `A Γ = b` on the factors of an earlier matrix; the solution is
    /// left in `rhs`. Returns `false` when it stalls or does not reach the tolerance.
    fn refine(&mut self) -> bool {
        let k = self.k;
        let inf_norm = |v: &[f64]| v.iter().fold(0.0f64, |acc, x| acc.max(x.abs()));
        let b_norm = inf_norm(&self.b);
        if !b_norm.is_finite() {
            return false;
        }
        self.stats.refined_solves += 1;
        self.rhs.copy_from_slice(&self.b);
        if b_norm == 0.0 {
            return true;
        }
        self.solve_factored_rhs();
        self.x.copy_from_slice(&self.rhs);
        let mut previous = b_norm;
        for it in 0..REFINE_MAX_ITERATIONS {
            self.r.copy_from_slice(&self.b);
            faer::linalg::matmul::matmul(
                MatMut::from_column_major_slice_mut(&mut self.r, k, 1),
                faer::Accum::Add,
                MatRef::from_row_major_slice(&self.aic, k, k),
                MatRef::from_column_major_slice(&self.x, k, 1),
                -1.0,
                Par::Seq,
            );
            let r_norm = inf_norm(&self.r);
            if !r_norm.is_finite() {
                return false;
            }
            let contraction = r_norm / previous;
            if it == 0 && contraction > REFACTOR_CONTRACTION {
                self.refactor_due = true;
            }
            if r_norm <= REFINE_TOLERANCE * b_norm {
                self.rhs.copy_from_slice(&self.x);
                return true;
            }
            if contraction > REFINE_GIVE_UP_CONTRACTION {
                return false;
            }
            previous = r_norm;
            self.stats.refine_iterations += 1;
            self.rhs.copy_from_slice(&self.r);
            self.solve_factored_rhs();
            for (x, d) in self.x.iter_mut().zip(&self.rhs) {
                *x += d;
            }
        }
        false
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
        check_pivots(k, src, lu)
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

/// Every pivot of the `k × k` factors `lu` (diagonal of U) must exceed 1e-13 of the largest
/// entry of the matrix `a` factorised: a smaller one means a singular lattice.
fn check_pivots(k: usize, a: &[f64], lu: &[f64]) -> Result<(), AeroStepError> {
    let scale = a.iter().fold(0.0f64, |acc, x| acc.max(x.abs()));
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

/// faer work memory of every factorisation and solve of a `k × k` system.
fn stack_req(k: usize) -> StackReq {
    StackReq::any_of(&[
        factor::lu_in_place_scratch::<usize, f64>(k, k, Par::Seq, Default::default()),
        solve::solve_in_place_scratch::<usize, f64>(k, 1, Par::Seq),
        solve::solve_transpose_in_place_scratch::<usize, f64>(k, 1, Par::Seq),
    ])
}

/// What [`assemble_rows`] reads.
struct RowInput<'a> {
    model: crate::config::aero::CoreModel,
    segs: &'a biot_savart::Segments,
    layout: &'a [SurfaceLayout],
    colloc: &'a [P3],
    normal: &'a [P3],
    clearance: &'a Clearance,
    /// Test every collocation point against every bound segment (else only the segments of
    /// its own ring and the eight around it).
    full_clearance: bool,
    k: usize,
}

/// Rows `rows` of the influence matrix (into `aic`, `rows.len() × k`) and of the loads'
/// bound-velocity vectors (into `bv`, `rows.len() × 3k`). Every segment's unit velocity is
/// evaluated once per collocation point and each ring gathers its four segments (a spanwise
/// segment `(i, j)` has ring `(i, j)` on its positive side and ring `(i−1, j)` on its negative;
/// a chordwise segment `(i, g)` ring `(i, g−1)` and ring `(i, g)`). Returns the global index of
/// the first collocation point that lies on a bound segment.
fn assemble_rows(
    inp: &RowInput<'_>,
    rows: core::ops::Range<usize>,
    aic: &mut [f64],
    bv: &mut [f64],
    sc: &mut RowScratch,
) -> Result<(), usize> {
    let k = inp.k;
    let ns = inp.segs.len();
    let c = inp.clearance;
    for (r, kg) in rows.enumerate() {
        let p = inp.colloc[kg];
        let nrm = inp.normal[kg];
        let l = inp
            .layout
            .iter()
            .find(|l| (l.ring_offset..l.ring_offset + l.m * l.n).contains(&kg))
            .copied()
            .unwrap_or(inp.layout[0]);
        let on_segment = if inp.full_clearance {
            on_any_segment(inp.segs, c, p, ns)
        } else {
            on_neighbour_segment(inp.segs, &l, kg - l.ring_offset, p)
        };
        if on_segment {
            return Err(kg);
        }
        biot_savart::unit_velocities(inp.model, inp.segs, p, &mut sc.vx, &mut sc.vy, &mut sc.vz);
        for (((d, x), y), z) in sc.d[..ns]
            .iter_mut()
            .zip(&sc.vx[..ns])
            .zip(&sc.vy[..ns])
            .zip(&sc.vz[..ns])
        {
            *d = x * nrm[0] + y * nrm[1] + z * nrm[2];
        }
        let row = &mut aic[r * k..(r + 1) * k];
        let bvr = &mut bv[r * 3 * k..(r + 1) * 3 * k];
        for l in inp.layout {
            let own = (l.ring_offset..l.ring_offset + l.m * l.n).contains(&kg);
            let o = l.ring_offset;
            let len = l.m * l.n;
            gather_rings(l, &sc.d, &mut row[o..o + len], false);
            for (ci, v) in [&sc.vx, &sc.vy, &sc.vz].into_iter().enumerate() {
                // Own spanwise bound vortices are left out of the loads' velocity, except the
                // trailing-edge segments: with the wake's first segment they form the
                // force-free shed vortex (zero in a steady state).
                gather_rings(l, v, &mut bvr[ci * k + o..ci * k + o + len], own);
            }
        }
    }
    Ok(())
}

/// `|p − a| + |p − b| − l ≤ τ l` for segment `i`.
#[inline]
fn on_segment(s: &biot_savart::Segments, i: usize, p: P3) -> bool {
    let a = [s.xa[i], s.ya[i], s.za[i]];
    let b = [s.xb[i], s.yb[i], s.zb[i]];
    let l0 = norm(sub(b, a));
    norm(sub(p, a)) + norm(sub(p, b)) - l0 <= ON_SEGMENT_TOL * l0
}

/// Whether `p` lies on any bound segment. The pre-test keeps the smallest `d² − h²` per lane
/// (`d` the distance to a segment's midpoint, `h²` its inflated squared half-length), branch-free
/// so that it vectorises; the exact test runs only for the segments whose sphere holds `p`.
fn on_any_segment(s: &biot_savart::Segments, c: &Clearance, p: P3, ns: usize) -> bool {
    let mut closest = [f64::INFINITY; LANES];
    let (mx, my, mz, h2) = (&c.mx[..ns], &c.my[..ns], &c.mz[..ns], &c.h2[..ns]);
    for (((xs, ys), zs), hs) in mx
        .chunks(LANES)
        .zip(my.chunks(LANES))
        .zip(mz.chunks(LANES))
        .zip(h2.chunks(LANES))
    {
        for l in 0..xs.len() {
            let (dx, dy, dz) = (p[0] - xs[l], p[1] - ys[l], p[2] - zs[l]);
            closest[l] = closest[l].min(dx * dx + dy * dy + dz * dz - hs[l]);
        }
    }
    if closest.iter().all(|&x| x > 0.0) {
        return false;
    }
    (0..ns).any(|i| {
        let (dx, dy, dz) = (p[0] - c.mx[i], p[1] - c.my[i], p[2] - c.mz[i]);
        !(dx * dx + dy * dy + dz * dz > c.h2[i]) && on_segment(s, i, p)
    })
}

/// Whether `p`, the collocation point of ring `kl` of surface `l`, lies on a segment of its own
/// ring or of the (up to) eight rings around it: where a distorted, folded or deflected lattice
/// puts a point on a segment. A point reaching a distant segment needs a lattice folded through
/// itself, which the full test at construction and the solve's finiteness and pivot checks
/// report.
fn on_neighbour_segment(s: &biot_savart::Segments, l: &SurfaceLayout, kl: usize, p: P3) -> bool {
    let (m, n, o) = (l.m, l.n, l.seg_offset);
    let (i, j) = (kl / n, kl % n);
    let span = |i: usize, j: usize| o + i * n + j;
    let chord = |i: usize, g: usize| o + (m + 1) * n + i * (n + 1) + g;
    for ii in i.saturating_sub(1)..(i + 2).min(m) {
        for jj in j.saturating_sub(1)..(j + 2).min(n) {
            let ring = [
                span(ii, jj),
                span(ii + 1, jj),
                chord(ii, jj),
                chord(ii, jj + 1),
            ];
            if ring.into_iter().any(|seg| on_segment(s, seg, p)) {
                return true;
            }
        }
    }
    false
}

/// Ring values of one surface from its segment values `v`: ring `(i, j)` takes
/// `+span(i, j) − span(i+1, j) + chord(i, j+1) − chord(i, j)`; with `own_loads` the spanwise
/// segments other than the trailing edge's are left out (see [`assemble_rows`]).
fn gather_rings(l: &SurfaceLayout, v: &[f64], out: &mut [f64], own_loads: bool) {
    let (m, n) = (l.m, l.n);
    let span = &v[l.seg_offset..l.seg_offset + (m + 1) * n];
    let chord = &v[l.seg_offset + (m + 1) * n..l.seg_offset + (m + 1) * n + m * (n + 1)];
    for i in 0..m {
        let ch = &chord[i * (n + 1)..(i + 1) * (n + 1)];
        let front = &span[i * n..(i + 1) * n];
        let back = &span[(i + 1) * n..(i + 2) * n];
        let o = &mut out[i * n..(i + 1) * n];
        if !own_loads {
            for j in 0..n {
                o[j] = front[j] - back[j] + (ch[j + 1] - ch[j]);
            }
        } else if i + 1 == m {
            for j in 0..n {
                o[j] = (ch[j + 1] - ch[j]) - back[j];
            }
        } else {
            for j in 0..n {
                o[j] = ch[j + 1] - ch[j];
            }
        }
    }
}

use faer::reborrow::ReborrowMut;

/// Lists the bound segments of one surface in the order [`Uvlm::fill_bound_segments`] fills them:
/// spanwise segments `R(i, j) → R(i, j+1)` (`i = 0..=m`), then chordwise segments
/// `R(i, g) → R(i+1, g)` (`g = 0..=n`).
pub(crate) fn enumerate_bound_segments(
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
            });
        }
    }
    for i in 0..m {
        for g in 0..=n {
            out.push(BoundSegment {
                plus: if g > 0 { ring(i, g - 1) } else { usize::MAX },
                minus: if g < n { ring(i, g) } else { usize::MAX },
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

    /// Assembles the influence matrix and the loads' bound-velocity vectors (rows split over
    /// the threads of `par`; every row is the same arithmetic on either thread,
    /// so the result is bit-identical), checks for collocation points on bound segments, and
    /// factorises when a refactorisation is due (see [`Solver`]); otherwise the factors of an
    /// earlier geometry stay and [`Uvlm::solve_unsteady`] refines on them.
    pub(crate) fn assemble_and_factor(
        &mut self,
        par: parallel::Par<'_>,
    ) -> Result<(), AeroStepError> {
        self.fill_bound_segments();
        let k = self.k_total;
        {
            let sv = &mut self.solver;
            for s in &self.surfaces {
                let o = s.ring_offset;
                sv.colloc[o..o + s.m * s.n].copy_from_slice(&s.rings.colloc);
                sv.normal[o..o + s.m * s.n].copy_from_slice(&s.rings.normal);
            }
            if !sv.clearance_checked {
                sv.prepare_clearance(&self.bound_segs);
            }
        }
        let sv = &mut self.solver;
        let input = RowInput {
            model: self.model,
            segs: &self.bound_segs,
            layout: &sv.layout,
            colloc: &sv.colloc,
            normal: &sv.normal,
            clearance: &sv.clearance,
            full_clearance: !sv.clearance_checked,
            k,
        };
        // Row blocks claimed by the threads of `par` as they go, each thread with its
        // own row scratch.
        let [scratch_main, scratch_worker] = &mut sv.scratch;
        let scratch = Claims::new([Some(scratch_main), Some(scratch_worker)]);
        let (mut aic, mut bv) = (&mut sv.aic[..k * k], &mut sv.bound_velocity[..3 * k * k]);
        let blocks = Claims::new(std::array::from_fn::<_, PIECES, _>(|c| {
            let (first, len) = piece(k, c, 1);
            let (a, ra) = std::mem::take(&mut aic).split_at_mut(len * k);
            let (b, rb) = std::mem::take(&mut bv).split_at_mut(len * 3 * k);
            (aic, bv) = (ra, rb);
            (len > 0).then(|| (first..first + len, a, b))
        }));
        // The lowest ring index on a bound segment, if any (the same whichever thread met it).
        let bad_ring = std::sync::atomic::AtomicUsize::new(usize::MAX);
        par.when(k >= 32).share(&|end| {
            // At most two threads run this, and there are two scratches.
            let Some(sc) = scratch.claim(end) else { return };
            while let Some((rows, a, b)) = blocks.claim(end) {
                if let Err(kg) = assemble_rows(&input, rows, a, b, sc) {
                    bad_ring.fetch_min(kg, std::sync::atomic::Ordering::Relaxed);
                }
            }
        });
        let kg = bad_ring.into_inner();
        if kg != usize::MAX {
            let (surface, panel) = self.locate_ring(kg);
            return Err(AeroStepError::CollocationOnSegment { surface, panel });
        }
        let sv = &mut self.solver;
        sv.clearance_checked = true;
        if !sv.aic.iter().all(|x| x.is_finite()) {
            return Err(AeroStepError::NonFinite {
                stage: AeroStage::Solve,
                surface: u16::MAX,
            });
        }
        sv.factors_current = false;
        if sv.refactor_due {
            sv.refactor()?;
        }
        Ok(())
    }

    /// Surface and panel of global ring `kg`.
    fn locate_ring(&self, kg: usize) -> (u16, u32) {
        for (si, s) in self.surfaces.iter().enumerate() {
            if kg >= s.ring_offset && kg < s.ring_offset + s.m * s.n {
                return (si as u16, (kg - s.ring_offset) as u32);
            }
        }
        (u16::MAX, kg as u32)
    }

    /// Solves `A Γ = −(v_air + v_wake)·n` for the bound circulations: directly when the
    /// factors are those of the current matrix, otherwise by iterative refinement on the
    /// factors of an earlier geometry (see [`Solver`]), refactorising at once when that does
    /// not converge fast enough.
    pub(crate) fn solve_unsteady(&mut self) -> Result<(), AeroStepError> {
        for s in &self.surfaces {
            for (kl, nrm) in s.rings.normal.iter().enumerate() {
                let kg = s.ring_offset + kl;
                let a = self.air_colloc[kg];
                let w = self.wake_colloc[kg];
                self.solver.b[kg] = -(dot(a, *nrm) + dot(w, *nrm));
            }
        }
        let sv = &mut self.solver;
        if !sv.factors_current && !sv.refine() {
            sv.refactor()?;
        }
        if sv.factors_current {
            sv.rhs.copy_from_slice(&sv.b);
            sv.solve_factored_rhs();
        }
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

/// A copy for plant snapshots: matrices, factorisations, their state and the counters are
/// copied, the faer work buffer is sized afresh (it holds no state between calls).
impl Clone for Solver {
    fn clone(&self) -> Self {
        Self {
            k: self.k,
            layout: self.layout.clone(),
            aic: self.aic.clone(),
            lu: self.lu.clone(),
            perm: self.perm.clone(),
            perm_inv: self.perm_inv.clone(),
            factors_current: self.factors_current,
            refactor_due: self.refactor_due,
            reuse: self.reuse,
            lu_steady: self.lu_steady.clone(),
            folded: self.folded.clone(),
            perm_steady: self.perm_steady.clone(),
            perm_inv_steady: self.perm_inv_steady.clone(),
            stack: MemBuffer::new(stack_req(self.k)),
            b: self.b.clone(),
            rhs: self.rhs.clone(),
            x: self.x.clone(),
            r: self.r.clone(),
            bound_velocity: self.bound_velocity.clone(),
            colloc: self.colloc.clone(),
            normal: self.normal.clone(),
            clearance: self.clearance.clone(),
            clearance_checked: self.clearance_checked,
            scratch: self.scratch.clone(),
            stats: self.stats,
        }
    }
}

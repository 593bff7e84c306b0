//! Lattice geometry: the panel grid of a lifting surface built from its planform stations, and
//! the vortex-ring geometry derived from a (possibly deformed and deflected) grid.
//!
//! Grid: `(m + 1) × (n + 1)` points, index `i * (n + 1) + j`, `i` from the leading edge (0) to
//! the trailing edge (m), `j` across the span (for a mirrored surface from the port tip to the
//! starboard tip; otherwise from the first station to the last).
//!
//! Vortex rings (Katz & Plotkin §13.1): each ring is the panel shifted a quarter panel chord aft,
//! so its leading segment lies on the panel's quarter-chord line and the last row's trailing
//! segment a quarter panel chord behind the trailing edge; the collocation point is the
//! mid-span point of the panel's three-quarter-chord line. Ring corners `A = R(i, j)`,
//! `B = R(i, j+1)`, `C = R(i+1, j+1)`, `D = R(i+1, j)`; positive circulation runs
//! `A → B → C → D`, and the normal `n = (C − A) × (B − D)` normalised (upwards, +z, for a wing
//! whose `j` runs to starboard); positive circulation on such a wing gives positive lift.

// Comparisons are written `!(x > limit)` on purpose: NaN must fail them.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::config::aero::{Spacing, SurfaceConfig};

pub type P3 = [f64; 3];

#[inline]
pub fn sub(a: P3, b: P3) -> P3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn add(a: P3, b: P3) -> P3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn scale(a: P3, s: f64) -> P3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn dot(a: P3, b: P3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross(a: P3, b: P3) -> P3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
pub fn norm(a: P3) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub fn lerp(a: P3, b: P3, t: f64) -> P3 {
    [
        a[0] + t * (b[0] - a[0]),
        a[1] + t * (b[1] - a[1]),
        a[2] + t * (b[2] - a[2]),
    ]
}

/// Chordwise grid-line fractions `0 = ξ_0 < … < ξ_m = 1`.
pub fn chordwise_fractions(m: usize, spacing: Spacing) -> Vec<f64> {
    (0..=m)
        .map(|i| {
            let t = i as f64 / m as f64;
            match spacing {
                Spacing::Uniform => t,
                Spacing::Cosine => 0.5 * (1.0 - (std::f64::consts::PI * t).cos()),
            }
        })
        .collect()
}

/// Spanwise fractions of one side, root (0) to tip (1).
fn half_span_fractions(n: usize, spacing: Spacing) -> Vec<f64> {
    (0..=n)
        .map(|j| {
            let t = j as f64 / n as f64;
            match spacing {
                Spacing::Uniform => t,
                Spacing::Cosine => (0.5 * std::f64::consts::PI * t).sin(),
            }
        })
        .collect()
}

/// The undeformed grid of a surface and what the rest of the lattice needs to know about it.
#[derive(Debug, Clone)]
pub struct Planform {
    pub m: usize,
    pub n: usize,
    pub grid: Vec<P3>,
    /// Chordwise fraction of each grid row.
    pub xi: Vec<f64>,
    /// Signed spanwise fraction of each grid column (negative on the mirrored port side).
    pub eta: Vec<f64>,
    /// Span along the leading edge projected on the y–z plane, tip to tip, m.
    pub span_m: f64,
    /// Quarter-chord point of the root station.
    pub root_quarter_chord: P3,
}

/// Builds the reference grid from the stations: leading edge, chord and twist are interpolated
/// linearly in the arc length of the leading edge across the span (its y–z projection); the
/// chord direction at a station is `cos θ x̂ − sin θ (x̂ × ŝ)` with `ŝ` the local span direction
/// (y–z projection) and θ the twist (nose up positive; see `up_direction` for surfaces
/// running to port).
pub fn build_planform(cfg: &SurfaceConfig) -> Planform {
    let st = &cfg.stations;
    let ns = st.len();
    let mut t = vec![0.0; ns];
    for k in 1..ns {
        let a = st[k - 1].leading_edge_m;
        let b = st[k].leading_edge_m;
        t[k] = t[k - 1] + ((b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
    }
    let total = t[ns - 1];
    // Span direction at each station: mean of the adjacent segments' y–z directions.
    let seg_dir: Vec<P3> = (1..ns)
        .map(|k| {
            let d = sub(st[k].leading_edge_m, st[k - 1].leading_edge_m);
            let d = [0.0, d[1], d[2]];
            scale(d, 1.0 / norm(d).max(1e-300))
        })
        .collect();
    let station_dir: Vec<P3> = (0..ns)
        .map(|k| {
            let d = match (k.checked_sub(1).map(|p| seg_dir[p]), seg_dir.get(k)) {
                (Some(a), Some(b)) => add(a, *b),
                (Some(a), None) => a,
                (None, Some(b)) => *b,
                (None, None) => [0.0, 1.0, 0.0],
            };
            scale(d, 1.0 / norm(d).max(1e-300))
        })
        .collect();
    let at = |s: f64| -> (P3, f64, f64, P3) {
        let s = s.clamp(0.0, total);
        let mut k = 0;
        while k + 2 < ns && s > t[k + 1] {
            k += 1;
        }
        let w = if t[k + 1] > t[k] {
            (s - t[k]) / (t[k + 1] - t[k])
        } else {
            0.0
        };
        let le = lerp(st[k].leading_edge_m, st[k + 1].leading_edge_m, w);
        let chord = st[k].chord_m + w * (st[k + 1].chord_m - st[k].chord_m);
        let twist = st[k].twist_rad + w * (st[k + 1].twist_rad - st[k].twist_rad);
        let d = lerp(station_dir[k], station_dir[k + 1], w);
        let d = scale(d, 1.0 / norm(d).max(1e-300));
        (le, chord, twist, d)
    };
    let m = cfg.chordwise_panels;
    let xi = chordwise_fractions(m, cfg.chordwise_spacing);
    let half = half_span_fractions(cfg.spanwise_panels, cfg.spanwise_spacing);
    let eta: Vec<f64> = if cfg.mirror {
        let nh = cfg.spanwise_panels;
        (0..=2 * nh)
            .map(|j| if j < nh { -half[nh - j] } else { half[j - nh] })
            .collect()
    } else {
        half
    };
    let n = eta.len() - 1;
    let mut grid = vec![[0.0; 3]; (m + 1) * (n + 1)];
    let x_hat = [1.0, 0.0, 0.0];
    for (j, &e) in eta.iter().enumerate() {
        let (le, chord, twist, s) = at(e.abs() * total);
        let up = up_direction(s);
        let cdir = sub(scale(x_hat, twist.cos()), scale(up, twist.sin()));
        for (i, &x) in xi.iter().enumerate() {
            let mut p = add(le, scale(cdir, x * chord));
            if e < 0.0 {
                p[1] = -p[1];
            }
            grid[i * (n + 1) + j] = p;
        }
    }
    let (le0, c0, tw0, s0) = at(0.0);
    let up0 = up_direction(s0);
    let cdir0 = sub(scale(x_hat, tw0.cos()), scale(up0, tw0.sin()));
    Planform {
        m,
        n,
        grid,
        xi,
        eta,
        span_m: if cfg.mirror { 2.0 * total } else { total },
        root_quarter_chord: add(le0, scale(cdir0, 0.25 * c0)),
    }
}

/// The "up" side of a section whose span direction (y–z projection, unit) is `s`: `x̂ × ŝ`
/// for a section running to starboard (or straight up), `ŝ × x̂` for one running to port, so that
/// a surface defined to port is the mirror image of the same stations defined to starboard and
/// positive twist is nose up on both.
fn up_direction(s: P3) -> P3 {
    let up = cross([1.0, 0.0, 0.0], s);
    if s[1] < 0.0 {
        scale(up, -1.0)
    } else {
        up
    }
}

/// Vortex-ring geometry of one surface, recomputed whenever its grid changes.
#[derive(Debug, Clone)]
pub struct Rings {
    /// Ring corners, `(m + 1) × (n + 1)`, same index order as the grid.
    pub corner: Vec<P3>,
    /// Collocation points, `m × n`, index `i * n + j`.
    pub colloc: Vec<P3>,
    /// Structural velocity of each collocation point relative to a, m/s.
    pub colloc_velocity: Vec<P3>,
    /// Unit normals of the panels.
    pub normal: Vec<P3>,
    /// Ring areas, m².
    pub area: Vec<f64>,
    /// Panel areas, m².
    pub panel_area: Vec<f64>,
    /// Midpoint of each ring's leading segment (force application point, Section IV of the paper).
    pub force_point: Vec<P3>,
}

impl Rings {
    pub fn new(m: usize, n: usize) -> Self {
        Self {
            corner: vec![[0.0; 3]; (m + 1) * (n + 1)],
            colloc: vec![[0.0; 3]; m * n],
            colloc_velocity: vec![[0.0; 3]; m * n],
            normal: vec![[0.0; 3]; m * n],
            area: vec![0.0; m * n],
            panel_area: vec![0.0; m * n],
            force_point: vec![[0.0; 3]; m * n],
        }
    }
}

/// A degenerate panel found while building ring geometry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ZeroArea {
    pub i: usize,
    pub j: usize,
}

/// Recomputes ring corners, collocation points, normals, areas and force points from a grid
/// and its velocities. Returns the first panel of (numerically) zero area.
pub fn update_rings(
    m: usize,
    n: usize,
    grid: &[P3],
    grid_velocity: &[P3],
    r: &mut Rings,
) -> Result<(), ZeroArea> {
    let w = n + 1;
    let g = |i: usize, j: usize| grid[i * w + j];
    for i in 0..=m {
        for j in 0..=n {
            r.corner[i * w + j] = if i < m {
                lerp(g(i, j), g(i + 1, j), 0.25)
            } else {
                add(g(m, j), scale(sub(g(m, j), g(m - 1, j)), 0.25))
            };
        }
    }
    for i in 0..m {
        for j in 0..n {
            let k = i * n + j;
            let (a, b, c, d) = (g(i, j), g(i, j + 1), g(i + 1, j + 1), g(i + 1, j));
            let nrm = cross(sub(c, a), sub(b, d));
            let panel_area = 0.5 * norm(nrm);
            let side2 = [sub(b, a), sub(c, b), sub(d, c), sub(a, d)]
                .iter()
                .map(|s| dot(*s, *s))
                .fold(0.0, f64::max);
            if !(panel_area > 1e-10 * side2) || !panel_area.is_finite() {
                return Err(ZeroArea { i, j });
            }
            r.normal[k] = scale(nrm, 0.5 / panel_area);
            r.panel_area[k] = panel_area;
            r.colloc[k] = lerp(lerp(a, d, 0.75), lerp(b, c, 0.75), 0.5);
            let gv = |ii: usize, jj: usize| grid_velocity[ii * w + jj];
            r.colloc_velocity[k] = lerp(
                lerp(gv(i, j), gv(i + 1, j), 0.75),
                lerp(gv(i, j + 1), gv(i + 1, j + 1), 0.75),
                0.5,
            );
            let (ra, rb, rc, rd) = (
                r.corner[i * w + j],
                r.corner[i * w + j + 1],
                r.corner[(i + 1) * w + j + 1],
                r.corner[(i + 1) * w + j],
            );
            r.area[k] = 0.5 * norm(cross(sub(rc, ra), sub(rb, rd)));
            r.force_point[k] = lerp(ra, rb, 0.5);
        }
    }
    Ok(())
}

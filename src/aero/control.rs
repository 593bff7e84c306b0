//! Control surfaces: a named spanwise range of trailing-edge panel rows rotated about a hinge
//! line by a deflection.
//!
//! The hinge is the chordwise grid line nearest to the configured chord fraction; the grid points
//! aft of it in the control's columns are rotated about the local hinge line (the tangent of the
//! hinge grid line, oriented with increasing `j`) by the deflection. A positive deflection moves
//! the trailing edge towards `−n`, the side opposite the surface normal (trailing edge down on a
//! wing whose normal points up). A grid column on the edge of a control takes the deflection of
//! the deflected panel next to it (the undeflected neighbour panel is sheared), and the mean of
//! two where two controls meet. The rotation rate is not fed into the normal-wash (the
//! deflection acts quasi-statically plus through `∂Γ/∂t` in the loads).

use super::lattice::{add, cross, dot, norm, scale, sub, Planform, P3};
use super::AeroError;
use crate::config::aero::SurfaceConfig;

/// A control surface on a lattice.
#[derive(Debug, Clone)]
pub struct ControlGeom {
    pub name: String,
    pub surface: usize,
    /// Grid row of the hinge line (1 ..= m − 1).
    pub hinge_row: usize,
    /// Panel columns and the sign of their deflection (−1 on the port side of an antisymmetric
    /// control).
    pub columns: Vec<(usize, f64)>,
    pub max_deflection_rad: f64,
}

/// Finds the hinge row and columns of every control of a surface.
#[allow(clippy::needless_range_loop)]
pub fn build_controls(
    surface: usize,
    cfg: &SurfaceConfig,
    pf: &Planform,
) -> Result<Vec<ControlGeom>, AeroError> {
    let mut out = Vec::with_capacity(cfg.controls.len());
    let mut taken = vec![false; pf.n];
    for c in &cfg.controls {
        let hinge_row = (0..=pf.m)
            .min_by(|&a, &b| {
                let da = (pf.xi[a] - c.hinge_chord_fraction).abs();
                let db = (pf.xi[b] - c.hinge_chord_fraction).abs();
                da.total_cmp(&db)
            })
            .unwrap_or(0);
        if hinge_row == 0 || hinge_row >= pf.m {
            return Err(AeroError::HingeOffGrid {
                control: c.name.clone(),
                hinge_chord_fraction: c.hinge_chord_fraction,
                chordwise_panels: pf.m,
            });
        }
        let mut columns = Vec::new();
        for j in 0..pf.n {
            let mid = 0.5 * (pf.eta[j] + pf.eta[j + 1]);
            let f = mid.abs();
            if f >= c.span_fraction[0] && f <= c.span_fraction[1] {
                if taken[j] {
                    return Err(AeroError::ControlOverlap {
                        control: c.name.clone(),
                        column: j,
                    });
                }
                taken[j] = true;
                let sign = if c.antisymmetric && mid < 0.0 {
                    -1.0
                } else {
                    1.0
                };
                columns.push((j, sign));
            }
        }
        if columns.is_empty() {
            return Err(AeroError::ControlWithoutPanels {
                control: c.name.clone(),
            });
        }
        out.push(ControlGeom {
            name: c.name.clone(),
            surface,
            hinge_row,
            columns,
            max_deflection_rad: c.max_deflection_rad,
        });
    }
    Ok(out)
}

/// Rodrigues rotation of `p` about the axis through `o` along unit `k` by `angle`.
#[inline]
fn rotate_about(p: P3, o: P3, k: P3, angle: f64) -> P3 {
    let v = sub(p, o);
    let (s, c) = angle.sin_cos();
    let kv = cross(k, v);
    let r = add(
        add(scale(v, c), scale(kv, s)),
        scale(k, dot(k, v) * (1.0 - c)),
    );
    add(o, r)
}

/// Writes into `out` the grid `grid` with the controls of this surface deflected by
/// `deflection_rad` (indexed like `controls`, global order). `panel_angle`/`panel_hinge` are
/// scratch of length n.
#[allow(clippy::too_many_arguments)]
pub fn apply_controls(
    surface: usize,
    m: usize,
    n: usize,
    grid: &[P3],
    controls: &[ControlGeom],
    deflection_rad: &[f64],
    panel_angle: &mut [f64],
    panel_hinge: &mut [usize],
    out: &mut [P3],
) {
    out.copy_from_slice(grid);
    panel_angle.fill(0.0);
    panel_hinge.fill(usize::MAX);
    let mut any = false;
    for (c, ctl) in controls.iter().enumerate() {
        if ctl.surface != surface {
            continue;
        }
        let d = deflection_rad.get(c).copied().unwrap_or(0.0);
        for &(j, sign) in &ctl.columns {
            panel_angle[j] = sign * d;
            panel_hinge[j] = ctl.hinge_row;
            any = any || d != 0.0;
        }
    }
    if !any {
        return;
    }
    let w = n + 1;
    for g in 0..=n {
        let left = g.checked_sub(1).filter(|&j| panel_hinge[j] != usize::MAX);
        let right = (g < n && panel_hinge[g] != usize::MAX).then_some(g);
        let (angle, hinge) = match (left, right) {
            (Some(l), Some(r)) => (0.5 * (panel_angle[l] + panel_angle[r]), panel_hinge[l]),
            (Some(l), None) => (panel_angle[l], panel_hinge[l]),
            (None, Some(r)) => (panel_angle[r], panel_hinge[r]),
            (None, None) => continue,
        };
        if angle == 0.0 {
            continue;
        }
        let o = grid[hinge * w + g];
        let a = grid[hinge * w + g.saturating_sub(1)];
        let b = grid[hinge * w + (g + 1).min(n)];
        let t = sub(b, a);
        let k = scale(t, 1.0 / norm(t).max(1e-300));
        for i in hinge + 1..=m {
            out[i * w + g] = rotate_about(grid[i * w + g], o, k, angle);
        }
    }
}

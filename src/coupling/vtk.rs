//! Legacy-format VTK output (ASCII polydata) of the lattice, the wake and the beam, for ParaView:
//! one file per surface and per wake as quadrilateral cells with the circulation as cell data,
//! and the beam as poly-lines. Written by `aeroplant simulate --vtk DIR` between steps, never on
//! the step path of the server.

use nalgebra::Vector3;
use std::fmt::Write as _;
use std::io;
use std::path::Path;

/// Writes a structured (rows × cols points, row-major) quadrilateral grid with one scalar per
/// cell (`(rows-1) × (cols-1)`, row-major).
pub fn write_grid(
    path: &Path,
    title: &str,
    points: &[Vector3<f64>],
    rows: usize,
    cols: usize,
    cell_scalar_name: &str,
    cell_scalars: &[f64],
) -> io::Result<()> {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# vtk DataFile Version 3.0\n{title}\nASCII\nDATASET POLYDATA"
    );
    let _ = writeln!(s, "POINTS {} double", points.len());
    for p in points {
        let _ = writeln!(s, "{} {} {}", p.x, p.y, p.z);
    }
    let cells = rows.saturating_sub(1) * cols.saturating_sub(1);
    let _ = writeln!(s, "POLYGONS {} {}", cells, cells * 5);
    for i in 0..rows.saturating_sub(1) {
        for j in 0..cols.saturating_sub(1) {
            let a = i * cols + j;
            let _ = writeln!(s, "4 {} {} {} {}", a, a + 1, a + cols + 1, a + cols);
        }
    }
    if cells > 0 && cell_scalars.len() == cells {
        let _ = writeln!(
            s,
            "CELL_DATA {cells}\nSCALARS {cell_scalar_name} double 1\nLOOKUP_TABLE default"
        );
        for g in cell_scalars {
            let _ = writeln!(s, "{g}");
        }
    }
    std::fs::write(path, s)
}

/// Writes poly-lines through the given point chains (one per beam member).
pub fn write_polylines(path: &Path, title: &str, chains: &[Vec<Vector3<f64>>]) -> io::Result<()> {
    let mut s = String::new();
    let total: usize = chains.iter().map(Vec::len).sum();
    let _ = writeln!(
        s,
        "# vtk DataFile Version 3.0\n{title}\nASCII\nDATASET POLYDATA"
    );
    let _ = writeln!(s, "POINTS {total} double");
    for p in chains.iter().flatten() {
        let _ = writeln!(s, "{} {} {}", p.x, p.y, p.z);
    }
    let _ = writeln!(s, "LINES {} {}", chains.len(), total + chains.len());
    let mut base = 0;
    for c in chains {
        let _ = write!(s, "{}", c.len());
        for k in 0..c.len() {
            let _ = write!(s, " {}", base + k);
        }
        let _ = writeln!(s);
        base += c.len();
    }
    std::fs::write(path, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_file_has_the_right_counts() {
        let dir = std::env::temp_dir().join(format!("aeroplant-vtk-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pts: Vec<_> = (0..6)
            .map(|k| Vector3::new((k / 3) as f64, (k % 3) as f64, 0.0))
            .collect();
        let p = dir.join("g.vtk");
        write_grid(&p, "t", &pts, 2, 3, "gamma", &[1.0, 2.0]).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.contains("POINTS 6 double"));
        assert!(text.contains("POLYGONS 2 10"));
        assert!(text.contains("4 0 1 4 3"));
        assert!(text.contains("CELL_DATA 2"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

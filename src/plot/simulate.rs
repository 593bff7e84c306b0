//! `aeroplant plot simulate CSV`: time histories of columns of `aeroplant simulate --csv` (a
//! header row of names, then one row of numbers per step), one panel each on a shared time axis.

use super::{caption_height, draw_caption, draw_err, stacked_panels, Figure, PlotError, PALETTE};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// The time column.
pub const TIME_COLUMN: &str = "time_s";
/// Free-flight columns shown by default when the CSV has them.
pub const FREE_FLIGHT_COLUMNS: [&str; 3] = ["altitude_m", "airspeed_m_s", "pitch_deg"];

/// A CSV of numbers with a header row.
#[derive(Debug, Clone)]
pub struct Table {
    pub path: PathBuf,
    pub names: Vec<String>,
    /// `rows[i][j]`: row i, column j.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Reads and checks the CSV: every row as long as the header, every cell a number.
    pub fn read(path: &Path) -> Result<Self, PlotError> {
        let text = super::read_text(path)?;
        let bad = |what: String| PlotError::Malformed {
            path: path.to_path_buf(),
            what,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines
            .next()
            .ok_or_else(|| bad("empty file: expected a header row of column names".into()))?;
        let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
        if names
            .iter()
            .any(|n| n.is_empty() || n.parse::<f64>().is_ok())
        {
            return Err(bad(format!(
                "line 1 is not a header of column names: {header:?}"
            )));
        }
        let mut rows = Vec::new();
        for (i, line) in lines {
            let cells: Vec<&str> = line.split(',').collect();
            if cells.len() != names.len() {
                return Err(bad(format!(
                    "line {}: {} cells, the header has {}",
                    i + 1,
                    cells.len(),
                    names.len()
                )));
            }
            let mut row = Vec::with_capacity(cells.len());
            for (j, c) in cells.iter().enumerate() {
                let v = c.trim().parse::<f64>().map_err(|_| {
                    bad(format!(
                        "line {}, column {:?}: {:?} is not a number",
                        i + 1,
                        names[j],
                        c.trim()
                    ))
                })?;
                row.push(v);
            }
            rows.push(row);
        }
        if rows.is_empty() {
            return Err(bad("no data rows after the header".into()));
        }
        Ok(Self {
            path: path.to_path_buf(),
            names,
            rows,
        })
    }

    /// Index of column `name`, or an error listing the columns there are.
    pub fn column(&self, name: &str) -> Result<usize, PlotError> {
        self.names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| PlotError::NoColumn {
                path: self.path.clone(),
                name: name.to_string(),
                available: self.names.join(", "),
            })
    }

    /// The default columns: every surface's CL and tip deflection (`*_cl`, `*_tip_z_m`), then
    /// the free-flight columns the CSV has.
    pub fn default_columns(&self) -> Vec<String> {
        let mut cols: Vec<String> = self
            .names
            .iter()
            .filter(|n| n.ends_with("_cl") || n.ends_with("_tip_z_m"))
            .cloned()
            .collect();
        // CL panels first, then tip deflections, each in surface order.
        cols.sort_by_key(|n| !n.ends_with("_cl"));
        for f in FREE_FLIGHT_COLUMNS {
            if self.names.iter().any(|n| n == f) {
                cols.push(f.to_string());
            }
        }
        cols
    }
}

/// Time histories of `columns` from one CSV.
#[derive(Debug, Clone)]
pub struct SimulateFigure {
    pub table: Table,
    time: usize,
    columns: Vec<(String, usize)>,
}

impl SimulateFigure {
    /// Reads the CSV and resolves the columns (None: [`Table::default_columns`]).
    pub fn read(path: &Path, columns: Option<&[String]>) -> Result<Self, PlotError> {
        let table = Table::read(path)?;
        let time = table.column(TIME_COLUMN)?;
        let names = match columns {
            Some(c) if !c.is_empty() => c.to_vec(),
            _ => table.default_columns(),
        };
        if names.is_empty() {
            return Err(PlotError::Malformed {
                path: path.to_path_buf(),
                what: format!(
                    "no *_cl or *_tip_z_m columns to plot by default; choose with --columns from: {}",
                    table.names.join(", ")
                ),
            });
        }
        let columns = names
            .into_iter()
            .map(|n| table.column(&n).map(|j| (n, j)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            table,
            time,
            columns,
        })
    }

    fn caption(&self) -> Vec<String> {
        let t = |r: &Vec<f64>| r[self.time];
        let (first, last) = (
            self.table.rows.first().map(t).unwrap_or(0.0),
            self.table.rows.last().map(t).unwrap_or(0.0),
        );
        vec![
            format!(
                "aeroplant simulate: {}",
                self.table
                    .path
                    .file_name()
                    .map(|n| n.to_string_lossy().to_string())
                    .unwrap_or_default()
            ),
            format!(
                "{} steps, t = {first:.4} … {last:.4} s",
                self.table.rows.len()
            ),
        ]
    }
}

const PANEL_H: u32 = 200;

impl Figure for SimulateFigure {
    fn size(&self) -> (u32, u32) {
        (
            1100,
            caption_height(2) + PANEL_H * self.columns.len() as u32 + 40,
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (top, body) = root.split_vertically(caption_height(2));
        draw_caption(&top, &self.caption())?;
        let ts: Vec<f64> = self.table.rows.iter().map(|r| r[self.time]).collect();
        let t0 = ts.iter().copied().fold(f64::INFINITY, f64::min);
        let mut t1 = ts.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if t1 <= t0 {
            t1 = t0 + 1.0;
        }
        let n = self.columns.len();
        // The last panel is taller by the time axis' labels.
        let panels = stacked_panels(body, n, PANEL_H);
        for (k, ((name, j), area)) in self.columns.iter().zip(panels).enumerate() {
            let last = k + 1 == n;
            let ys: Vec<f64> = self.table.rows.iter().map(|r| r[*j]).collect();
            let lo = ys.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            // A constant column gets a range around its value, not a zero-height one.
            let pad = if hi - lo > 1e-12 * hi.abs().max(1.0) {
                (hi - lo) * 0.08
            } else {
                (hi.abs() * 0.1).max(1.0)
            };
            let mut chart = ChartBuilder::on(&area)
                .margin_left(8)
                .margin_right(16)
                .margin_top(6)
                .x_label_area_size(if last { 36 } else { 0 })
                .y_label_area_size(80)
                .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))
                .map_err(draw_err)?;
            let mut mesh = chart.configure_mesh();
            mesh.y_desc(name.as_str())
                .label_style(("sans-serif", 12))
                .light_line_style(RGBColor(235, 235, 235))
                .y_labels(5);
            if last {
                mesh.x_desc("time (s)");
            }
            mesh.draw().map_err(draw_err)?;
            let color = PALETTE[k % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(
                    ts.iter().copied().zip(ys.iter().copied()),
                    color.stroke_width(2),
                ))
                .map_err(draw_err)?;
        }
        Ok(())
    }
}

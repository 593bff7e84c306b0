//! Pictures of what the project measures, drawn by the `plotters` crate into SVG or PNG files
//! (the format follows the output file's extension) with no system library: text is laid out and
//! rasterised through `ab_glyph` with the DejaVu Sans font shipped in `assets/fonts/`.
//!
//! - [`nines`]: latency percentile distributions, latency against 1/(1 − percentile) on a log
//!   axis (the HdrHistogram plot), from `.hgrm` files or from a histogram in memory.
//! - [`report`]: every histogram of one `aeroplant serve --report-dir` run on one page, with
//!   the deadline and the timer floor, optionally overlaid with a second run.
//! - [`simulate`]: time histories of the columns of `aeroplant simulate --csv`.
//! - [`sweep`]: quantities against airspeed; [`sweep::flutter_figure`] draws the growth rate and
//!   frequency of `aeroplant flutter --json` with the interpolated flutter point.
//!
//! This is a runtime room: it reads report files, CSV and JSON, and nothing in the physics
//! imports it.

pub mod nines;
pub mod report;
pub mod simulate;
pub mod sweep;

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// The font every picture's text is drawn with (registered as "sans-serif").
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Errors of the plots: each names the file and what was wrong with it.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// An input file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// An input file was read but its contents are not what the plot expects.
    #[error("{path}: {what}")]
    Malformed { path: PathBuf, what: String },
    /// The output file's extension names no format this module writes.
    #[error("output {path}: unknown picture format {ext:?} (use .svg or .png)")]
    Format { path: PathBuf, ext: String },
    /// A column asked for is not in the CSV.
    #[error("{path}: no column {name:?} (columns: {available})")]
    NoColumn {
        path: PathBuf,
        name: String,
        available: String,
    },
    /// Drawing or writing the picture failed.
    #[error("drawing {path}: {what}")]
    Draw { path: PathBuf, what: String },
}

/// Picture formats, chosen by the output file's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Svg,
    Png,
}

impl Format {
    /// The format of `path` from its extension (`.svg` or `.png`, any case).
    pub fn of(path: &Path) -> Result<Self, PlotError> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "svg" => Ok(Format::Svg),
            "png" => Ok(Format::Png),
            _ => Err(PlotError::Format {
                path: path.to_path_buf(),
                ext,
            }),
        }
    }
}

/// A picture: its size in pixels and how it draws itself on any plotters backend.
pub trait Figure {
    /// Width and height, px.
    fn size(&self) -> (u32, u32);
    /// Draws the whole picture on `root` (already filled white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Registers the shipped font once per process (ab_glyph looks fonts up by name only).
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is compiled in, so this only fails if the file in assets/ is not a font.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Turns a plotters drawing error into text (its error types are generic over the backend).
/// `n` panels stacked down `body`, each `panel_h` pixels tall but the last, which takes the
/// rest (the room for the shared horizontal axis's labels).
pub(crate) fn stacked_panels<DB: DrawingBackend>(
    body: DrawingArea<DB, Shift>,
    n: usize,
    panel_h: u32,
) -> Vec<DrawingArea<DB, Shift>> {
    let mut panels = Vec::with_capacity(n);
    let mut rest = body;
    for k in 0..n {
        if k + 1 == n {
            panels.push(rest.clone());
        } else {
            let (area, below) = rest.split_vertically(panel_h);
            panels.push(area);
            rest = below;
        }
    }
    panels
}

pub(crate) fn draw_err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Draws `fig` into `path`, as SVG or PNG by its extension.
pub fn save(fig: &impl Figure, path: &Path) -> Result<(), PlotError> {
    let format = Format::of(path)?;
    register_font();
    let size = fig.size();
    let fail = |what: String| PlotError::Draw {
        path: path.to_path_buf(),
        what,
    };
    match format {
        Format::Svg => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| fail(draw_err(e)))?;
            fig.draw(&root).map_err(fail)?;
            root.present().map_err(|e| fail(draw_err(e)))?;
        }
        Format::Png => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| fail(draw_err(e)))?;
            fig.draw(&root).map_err(fail)?;
            root.present().map_err(|e| fail(draw_err(e)))?;
        }
    }
    // SVGBackend reports a failed write only on drop, so check that the file is there.
    match std::fs::metadata(path) {
        Ok(m) if m.len() > 0 => Ok(()),
        _ => Err(fail("no picture was written".into())),
    }
}

/// Reads a whole text file, naming it on failure.
pub(crate) fn read_text(path: &Path) -> Result<String, PlotError> {
    std::fs::read_to_string(path).map_err(|source| PlotError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// The series colours, in order (distinct on white and in grey print).
pub(crate) const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Draws caption lines at the top of `area`, one under the other, the first larger.
pub(crate) fn draw_caption<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    lines: &[String],
) -> Result<(), String> {
    let mut y = 8;
    for (i, line) in lines.iter().enumerate() {
        let size = if i == 0 { 22 } else { 15 };
        let style = ("sans-serif", size).into_font().color(&BLACK);
        area.draw_text(line, &style, (12, y)).map_err(draw_err)?;
        y += size + 6;
    }
    Ok(())
}

/// Height of [`draw_caption`]'s lines, px.
pub(crate) fn caption_height(lines: usize) -> u32 {
    if lines == 0 {
        0
    } else {
        8 + 28 + 21 * (lines as u32 - 1) + 8
    }
}

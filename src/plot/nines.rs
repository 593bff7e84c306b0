//! Latency percentile distributions: latency against 1/(1 − percentile) on a log axis, so that
//! 90 %, 99 %, 99.9 % … ("the nines") are equally spaced, the way HdrHistogram plots them.

use super::{caption_height, draw_caption, draw_err, Figure, PlotError, PALETTE};
use hdrhistogram::Histogram;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One distribution: `(1/(1 − q), latency µs)` points in rising percentile order.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Drawn dashed (a compared run).
    pub dashed: bool,
}

impl Curve {
    /// The x of the last point (q = 1, the maximum), where 1/(1 − q) is infinite: the count,
    /// the resolution the samples give.
    fn max_x(count: u64, last_x: f64) -> f64 {
        (count as f64).max(last_x * 2.0).max(2.0)
    }

    /// Reads the percentile distribution of an `.hgrm` file (`Value Percentile TotalCount
    /// 1/(1-Percentile)` rows, values in µs, as `aeroplant serve --report-dir` writes them).
    /// An empty histogram gives a curve with no points.
    pub fn from_hgrm(label: &str, path: &Path) -> Result<Self, PlotError> {
        let text = super::read_text(path)?;
        Self::parse_hgrm(label, &text).map_err(|what| PlotError::Malformed {
            path: path.to_path_buf(),
            what,
        })
    }

    /// [`Self::from_hgrm`] on text already read.
    pub fn parse_hgrm(label: &str, text: &str) -> Result<Self, String> {
        let mut points = Vec::new();
        let mut header = false;
        for (i, line) in text.lines().enumerate() {
            let t = line.trim();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            if t.starts_with("Value") {
                header = true;
                continue;
            }
            let cols: Vec<&str> = t.split_whitespace().collect();
            let num = |k: usize, what: &str| -> Result<f64, String> {
                cols.get(k)
                    .and_then(|c| c.parse::<f64>().ok())
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        format!(
                            "line {}: {what} is not a number ({:?}); expected \"Value Percentile TotalCount 1/(1-Percentile)\" rows",
                            i + 1,
                            cols.get(k).copied().unwrap_or("")
                        )
                    })
            };
            let value = num(0, "the value")?;
            let q = num(1, "the percentile")?;
            let count = num(2, "the total count")?;
            if !(0.0..=1.0).contains(&q) {
                return Err(format!("line {}: percentile {q} is outside 0..=1", i + 1));
            }
            let x = if q < 1.0 {
                1.0 / (1.0 - q)
            } else {
                Self::max_x(
                    count as u64,
                    points.last().map_or(1.0, |p: &(f64, f64)| p.0),
                )
            };
            points.push((x, value));
        }
        if !header {
            return Err(
                "no \"Value Percentile TotalCount 1/(1-Percentile)\" header: not an .hgrm file"
                    .into(),
            );
        }
        Ok(Self {
            label: label.to_string(),
            points,
            dashed: false,
        })
    }

    /// The distribution of a histogram of nanoseconds, in µs (5 steps per halving, as the
    /// `.hgrm` files).
    pub fn from_histogram_ns(label: &str, h: &Histogram<u64>) -> Self {
        let mut points = Vec::new();
        if !h.is_empty() {
            for v in h.iter_quantiles(5) {
                let q = v.quantile_iterated_to();
                let us = h.highest_equivalent(v.value_iterated_to()) as f64 / 1000.0;
                let x = if q < 1.0 {
                    1.0 / (1.0 - q)
                } else {
                    Self::max_x(h.len(), points.last().map_or(1.0, |p: &(f64, f64)| p.0))
                };
                points.push((x, us));
            }
        }
        Self {
            label: label.to_string(),
            points,
            dashed: false,
        }
    }
}

/// A horizontal reference line (a deadline, a floor), µs.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    pub label: String,
    pub value_us: f64,
    pub color: RGBColor,
}

/// The x-axis label of 1/(1 − q): the percentile, "99.9%".
pub fn percentile_label(x: f64) -> String {
    let p = 100.0 * (1.0 - 1.0 / x.max(1.0));
    if p <= 0.0 {
        "0%".into()
    } else {
        // Enough decimals to tell the nines apart (90, 99, 99.9, 99.99 …).
        let decimals = ((x.log10().round() as i32) - 2).clamp(0, 8) as usize;
        format!("{p:.decimals$}%")
    }
}

/// [`percentile_label`] at the decades of 1/(1 − q) (0 %, 90 %, 99 % …), nothing between.
fn decade_label(x: f64) -> String {
    let l = x.log10();
    if (l - l.round()).abs() < 1e-6 {
        percentile_label(x)
    } else {
        String::new()
    }
}

/// One nines chart in `area`: every curve (colour by `color_of(i)`), each level as a line.
/// Curves without points are named in the legend as "(empty)".
pub fn draw_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    curves: &[(Curve, RGBColor)],
    levels: &[Level],
) -> Result<(), String> {
    let xs = curves
        .iter()
        .flat_map(|(c, _)| c.points.iter().map(|p| p.0));
    let x_max = xs.fold(10.0f64, f64::max);
    // At least to 99.9 %, so that an empty or short histogram's chart still reads as nines.
    let x_max = 10f64.powf(x_max.log10().ceil()).max(1000.0);
    let ys = curves
        .iter()
        .flat_map(|(c, _)| c.points.iter().map(|p| p.1))
        .chain(levels.iter().map(|l| l.value_us));
    let (y_lo, y_hi) = ys.fold((f64::INFINITY, 0.0f64), |(lo, hi), y| {
        (if y > 0.0 { lo.min(y) } else { lo }, hi.max(y))
    });
    // Log latency axis: the body and the tail (and a deadline far above both) on one scale.
    // Down to 0.1 µs at most: below that a latency is the clock's resolution, not a latency
    // (a tick lateness of 0 is drawn on the axis).
    let y_lo = if y_lo.is_finite() {
        (y_lo / 1.5).max(0.1)
    } else {
        1.0
    };
    let y_hi = if y_hi > y_lo {
        y_hi * 1.5
    } else {
        y_lo * 100.0
    };
    let floor = y_lo;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 17))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(58)
        .build_cartesian_2d((1f64..x_max).log_scale(), (y_lo..y_hi).log_scale())
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc("latency (µs)")
        .x_label_formatter(&|x| decade_label(*x))
        .y_labels(12)
        .y_label_formatter(&|y| format!("{y}"))
        .label_style(("sans-serif", 12))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(draw_err)?;
    for (c, color) in curves {
        let pts: Vec<(f64, f64)> = c.points.iter().map(|&(x, y)| (x, y.max(floor))).collect();
        if pts.is_empty() {
            // Keep the legend entry so an empty histogram is seen to be empty.
            chart
                .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                .map_err(draw_err)?
                .label(format!("{} (empty)", c.label))
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], RGBColor(180, 180, 180))
                });
            continue;
        }
        let style = color.stroke_width(2);
        let legend_color = *color;
        let anno = if c.dashed {
            chart
                .draw_series(DashedLineSeries::new(pts, 6, 4, style))
                .map_err(draw_err)?
        } else {
            chart
                .draw_series(LineSeries::new(pts, style))
                .map_err(draw_err)?
        };
        anno.label(c.label.clone()).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 18, y)], legend_color.stroke_width(2))
        });
    }
    for l in levels {
        let color = l.color;
        chart
            .draw_series(DashedLineSeries::new(
                [(1.0, l.value_us), (x_max, l.value_us)],
                3,
                3,
                color.stroke_width(1),
            ))
            .map_err(draw_err)?
            .label(format!("{} {:.1} µs", l.label, l.value_us))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
    }
    // The legend where the curves are not: they rise to the right, so lower right when they
    // end high in the chart, upper left when they stay low.
    let mid = (y_lo * y_hi).sqrt();
    let ends_high = curves
        .iter()
        .filter_map(|(c, _)| c.points.last())
        .any(|p| p.1 > mid);
    chart
        .configure_series_labels()
        .position(if ends_high {
            SeriesLabelPosition::LowerRight
        } else {
            SeriesLabelPosition::UpperLeft
        })
        .label_font(("sans-serif", 12))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(190, 190, 190))
        .draw()
        .map_err(draw_err)?;
    Ok(())
}

/// A single nines chart with a caption (the IPC bench's transports side by side).
#[derive(Debug, Clone)]
pub struct NinesFigure {
    pub caption: Vec<String>,
    pub title: String,
    pub curves: Vec<Curve>,
    pub levels: Vec<Level>,
}

impl Figure for NinesFigure {
    fn size(&self) -> (u32, u32) {
        (1100, 640 + caption_height(self.caption.len()))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (top, body) = root.split_vertically(caption_height(self.caption.len()));
        draw_caption(&top, &self.caption)?;
        let curves: Vec<(Curve, RGBColor)> = self
            .curves
            .iter()
            .enumerate()
            .map(|(i, c)| (c.clone(), PALETTE[i % PALETTE.len()]))
            .collect();
        draw_chart(&body, &self.title, &curves, &self.levels)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hgrm_rows_become_nines_points() {
        let text = "       Value     Percentile TotalCount 1/(1-Percentile)\n\n\
                    10.000 0.000000000000 1 1.00\n\
                    20.000 0.900000000000 9 10.00\n\
                    30.000 1.000000000000 10\n\
                    #[Mean    = 12.000, StdDeviation   = 1.000]\n";
        let c = Curve::parse_hgrm("step", text).unwrap();
        assert_eq!(c.points.len(), 3);
        assert!((c.points[1].0 - 10.0).abs() < 1e-9);
        assert_eq!(c.points[2].1, 30.0);
        assert!(c.points[2].0 > c.points[1].0);
    }

    #[test]
    fn malformed_hgrm_names_the_line() {
        let err = Curve::parse_hgrm("x", "Value Percentile\n12 abc 3\n").unwrap_err();
        assert!(err.contains("line 2"), "{err}");
        let err = Curve::parse_hgrm("x", "hello\n").unwrap_err();
        assert!(err.contains("line 1") || err.contains("header"), "{err}");
    }

    #[test]
    fn percentile_labels_show_the_nines() {
        assert_eq!(percentile_label(1.0), "0%");
        assert_eq!(percentile_label(10.0), "90%");
        assert_eq!(percentile_label(100.0), "99%");
        assert_eq!(percentile_label(1000.0), "99.9%");
        assert_eq!(percentile_label(10000.0), "99.99%");
    }
}

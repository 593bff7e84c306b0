//! `aeroplant plot report DIR`: every histogram of a serve run's report directory (the `.hgrm`
//! files and `report.json` that `aeroplant serve --report-dir DIR` writes) as nines charts on one
//! page, with the deadline on the step and stage charts and the timer floor on the lateness
//! charts, the run's settings and machine in the caption, and optionally a second run overlaid.

use super::nines::{draw_chart, Curve, Level};
use super::{caption_height, draw_caption, Figure, PlotError, PALETTE};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The histograms in page order (`src/timing/histograms.rs` keys, then the two floors); other
/// `.hgrm` files found in the directory follow in name order.
pub const HISTOGRAM_ORDER: [&str; 11] = [
    "step_us",
    "aero_solve_us",
    "wake_us",
    "structure_us",
    "publish_us",
    "lateness_us",
    "lateness_corrected_us",
    "spin_gap_us",
    "round_trip_us",
    "floor_lateness_us",
    "floor_concurrent_lateness_us",
];

/// Charts that get the deadline line: the step and its stages.
const DEADLINE_CHARTS: [&str; 5] = [
    "step_us",
    "aero_solve_us",
    "wake_us",
    "structure_us",
    "publish_us",
];
/// Charts that get the timer floor lines: the tick lateness and the floors themselves.
const FLOOR_CHARTS: [&str; 4] = [
    "lateness_us",
    "lateness_corrected_us",
    "floor_lateness_us",
    "floor_concurrent_lateness_us",
];

/// One run's report directory, read.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub dir: PathBuf,
    /// `report.json`.
    pub json: Value,
    /// `(histogram key, distribution)` in page order.
    pub histograms: Vec<(String, Curve)>,
}

impl RunReport {
    /// Reads `DIR/report.json` and every `DIR/*.hgrm`.
    pub fn read(dir: &Path) -> Result<Self, PlotError> {
        let json_path = dir.join("report.json");
        if !dir.is_dir() {
            return Err(PlotError::Read {
                path: dir.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "not a directory (expected the --report-dir of an `aeroplant serve` run)",
                ),
            });
        }
        let text = super::read_text(&json_path)?;
        let json: Value = serde_json::from_str(&text).map_err(|e| PlotError::Malformed {
            path: json_path.clone(),
            what: format!("not JSON: {e}"),
        })?;
        if json.get("dt_s").and_then(Value::as_f64).is_none() {
            return Err(PlotError::Malformed {
                path: json_path,
                what: "no number \"dt_s\": not the report.json of `aeroplant serve`".into(),
            });
        }
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .map_err(|source| PlotError::Read {
                path: dir.to_path_buf(),
                source,
            })?
            .flatten()
            .filter_map(|e| {
                let n = e.file_name().to_string_lossy().to_string();
                n.strip_suffix(".hgrm").map(str::to_string)
            })
            .collect();
        if names.is_empty() {
            return Err(PlotError::Malformed {
                path: dir.to_path_buf(),
                what: "no .hgrm files in the report directory".into(),
            });
        }
        let rank = |n: &str| {
            HISTOGRAM_ORDER
                .iter()
                .position(|k| *k == n)
                .unwrap_or(HISTOGRAM_ORDER.len())
        };
        names.sort_by(|a, b| rank(a).cmp(&rank(b)).then(a.cmp(b)));
        let mut histograms = Vec::with_capacity(names.len());
        for n in names {
            let curve = Curve::from_hgrm(&n, &dir.join(format!("{n}.hgrm")))?;
            histograms.push((n, curve));
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            json,
            histograms,
        })
    }

    fn num(&self, key: &str) -> Option<f64> {
        self.json.get(key).and_then(Value::as_f64)
    }

    /// The deadline a step must meet, µs: the serving period (dt over the real-time factor),
    /// or dt where the report has no period.
    pub fn deadline_us(&self) -> f64 {
        match self.num("period_us") {
            Some(p) if p > 0.0 => p,
            _ => self.num("dt_s").unwrap_or(0.0) * 1e6,
        }
    }

    /// p99 of a floor histogram from report.json, µs, when it has samples.
    pub fn floor_p99_us(&self, key: &str) -> Option<f64> {
        let h = self.json.get("histograms")?.get(key)?;
        let count = h.get("count").and_then(Value::as_u64).unwrap_or(0);
        let p99 = h.get("p99").and_then(Value::as_f64)?;
        (count > 0 && p99 > 0.0).then_some(p99)
    }

    /// A short name for legends: the directory's last component.
    pub fn name(&self) -> String {
        self.dir
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| self.dir.display().to_string())
    }

    /// The run's settings on one line: mode, dt, period, steps, real-time factor, overruns.
    pub fn settings_line(&self) -> String {
        let s = |k: &str| {
            self.json
                .get(k)
                .map(|v| v.as_str().map_or_else(|| v.to_string(), str::to_string))
                .unwrap_or_else(|| "?".into())
        };
        format!(
            "mode {}, dt {:.3} ms, period {:.1} µs, {} steps in {:.2} s (real-time factor {:.2}), overruns {} (compute {}), stop: {}",
            s("mode"),
            self.num("dt_s").unwrap_or(0.0) * 1e3,
            self.deadline_us(),
            s("steps"),
            self.num("wall_s").unwrap_or(0.0),
            self.num("achieved_rtf").unwrap_or(0.0),
            s("overruns"),
            s("compute_overruns"),
            s("stop_reason"),
        )
    }

    /// The machine on one line, from report.json's `environment`.
    pub fn machine_line(&self) -> String {
        let env = self.json.get("environment").cloned().unwrap_or(Value::Null);
        let s = |k: &str| {
            env.get(k)
                .map(|v| v.as_str().map_or_else(|| v.to_string(), str::to_string))
                .unwrap_or_else(|| "?".into())
        };
        let mut line = String::new();
        // A CPU model, where a report carries one.
        for k in ["cpu_model", "cpu"] {
            if let Some(m) = env.get(k).and_then(Value::as_str) {
                line.push_str(&format!("{m}, "));
            }
        }
        line.push_str(&format!(
            "{} CPUs online, step thread on CPUs {}, helpers on {}; kernel {}{}; policy {} (priority {}); memory locked {}",
            s("cpus_online"),
            s("step_thread_cpu_affinity"),
            s("helper_cpu_affinity"),
            s("kernel_release"),
            if env.get("realtime_patch").and_then(Value::as_bool) == Some(true) {
                " PREEMPT_RT"
            } else {
                ""
            },
            s("scheduling_policy"),
            s("scheduling_priority"),
            s("memory_locked"),
        ));
        line
    }
}

/// The page: one run, or two overlaid.
#[derive(Debug, Clone)]
pub struct ReportFigure {
    pub run: RunReport,
    pub compare: Option<RunReport>,
}

impl ReportFigure {
    /// Reads `dir` (and `compare`).
    pub fn read(dir: &Path, compare: Option<&Path>) -> Result<Self, PlotError> {
        Ok(Self {
            run: RunReport::read(dir)?,
            compare: compare.map(RunReport::read).transpose()?,
        })
    }

    /// The histogram keys shown: those of the first run, then any only the second has.
    fn keys(&self) -> Vec<String> {
        let mut keys: Vec<String> = self.run.histograms.iter().map(|h| h.0.clone()).collect();
        if let Some(b) = &self.compare {
            for (k, _) in &b.histograms {
                if !keys.contains(k) {
                    keys.push(k.clone());
                }
            }
        }
        keys
    }

    fn caption(&self) -> Vec<String> {
        let mut lines = vec![format!(
            "aeroplant serve: latency percentile distributions, {}",
            match &self.compare {
                Some(b) => format!("{} (solid) against {} (dashed)", self.run.name(), b.name()),
                None => self.run.name(),
            }
        )];
        for (tag, r) in
            std::iter::once(("", &self.run)).chain(self.compare.iter().map(|b| ("compared: ", b)))
        {
            lines.push(format!("{tag}{}: {}", r.name(), r.settings_line()));
            lines.push(format!("{tag}{}: {}", r.name(), r.machine_line()));
        }
        lines
    }

    const COLS: usize = 3;
}

fn levels_for(key: &str, run: &RunReport, tag: &str) -> Vec<Level> {
    let mut levels = Vec::new();
    if DEADLINE_CHARTS.contains(&key) && run.deadline_us() > 0.0 {
        levels.push(Level {
            label: format!("{tag}deadline"),
            value_us: run.deadline_us(),
            color: RGBColor(200, 0, 0),
        });
    }
    if FLOOR_CHARTS.contains(&key) {
        for (fk, name, color) in [
            ("floor_lateness_us", "timer floor p99", RGBColor(90, 90, 90)),
            (
                "floor_concurrent_lateness_us",
                "concurrent floor p99",
                RGBColor(150, 110, 0),
            ),
        ] {
            if let Some(v) = run.floor_p99_us(fk) {
                levels.push(Level {
                    label: format!("{tag}{name}"),
                    value_us: v,
                    color,
                });
            }
        }
    }
    levels
}

impl Figure for ReportFigure {
    fn size(&self) -> (u32, u32) {
        let rows = self.keys().len().div_ceil(Self::COLS).max(1) as u32;
        (1500, caption_height(self.caption().len()) + rows * 380)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let caption = self.caption();
        let (top, body) = root.split_vertically(caption_height(caption.len()));
        draw_caption(&top, &caption)?;
        let keys = self.keys();
        let rows = keys.len().div_ceil(Self::COLS).max(1);
        let panels = body.split_evenly((rows, Self::COLS));
        let find =
            |r: &RunReport, k: &str| r.histograms.iter().find(|h| h.0 == k).map(|h| h.1.clone());
        for (key, area) in keys.iter().zip(panels.iter()) {
            let mut curves = Vec::new();
            let mut levels = levels_for(key, &self.run, "");
            let a_label = if self.compare.is_some() {
                self.run.name()
            } else {
                key.clone()
            };
            if let Some(mut c) = find(&self.run, key) {
                c.label = a_label;
                curves.push((c, PALETTE[0]));
            }
            if let Some(b) = &self.compare {
                if let Some(mut c) = find(b, key) {
                    c.label = b.name();
                    c.dashed = true;
                    curves.push((c, PALETTE[1]));
                }
                for l in levels_for(key, b, "compared ") {
                    if !levels
                        .iter()
                        .any(|m| (m.value_us - l.value_us).abs() < 1e-9)
                    {
                        levels.push(l);
                    }
                }
            }
            draw_chart(area, key, &curves, &levels)?;
        }
        Ok(())
    }
}

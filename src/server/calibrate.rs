//! Start-up calibration: the wake extent (and, where the configuration allows it, the treecode's
//! error tolerance) whose step fits in real time on the machine at hand.
//!
//! Each candidate builds the coupled plant, steps it untimed [`WARM_UP_STEPS`] times and then
//! times [`CalibrationOptions::steps`] steps in `fast` fashion (no pacing, no IPC). A step's
//! time is its *compute* time, as the executive classes overruns: the wall time, or the step
//! thread's CPU time when that is shorter (the machine took the CPU away meanwhile), so that
//! a preemption by another process during the calibration does not shorten the wake; the
//! wall-time p99.9 is reported beside it. Candidates
//! are tried from the configured wake down, near and coarse (far) rows shrinking by the same
//! factor [`SHRINK`] so that the near wake keeps its share of the length; at each extent the
//! configured treecode tolerance is tried first, then, when `server.calibrate_max_treecode_tolerance`
//! allows a looser one and the treecode is in use, that one. The first candidate whose p99.9
//! step time is at most `fraction × dt` is chosen. It measures the machine as loaded at the
//! time: a shared machine calibrates shorter, which is the point.
//!
//! **Fidelity given up**: every candidate runs the same steps from the same start with the same
//! inputs, so its total lift and largest tip deflection at the end of its timed steps are
//! compared with the configured wake's at the same time (the first candidate). The report gives
//! both relative differences and the wake length against the configured one.
//!
//! The opening parameter θ is never changed: it sets the treecode's tested accuracy
//! (`docs/verification.md`, free wake); the tolerance of the error-controlled acceptance is only
//! loosened up to a limit the user wrote down.

use crate::config::aero::AeroConfig;
use crate::config::Config;
use crate::parallel::{self, Par};
use crate::plant_io::{Plant, PlantInputs, PlantOutputs, StepContext};
use crate::timing::{Clock, MonotonicClock, Percentiles};
use serde::Serialize;
use std::time::Instant;

/// Shrink factor of the wake between candidates.
pub const SHRINK: f64 = 0.8;
/// Untimed steps before each candidate's timed ones.
pub const WARM_UP_STEPS: usize = 20;

/// What a calibration aims at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationOptions {
    /// Share of dt, in (0, 1], that the p99.9 step time must stay under.
    pub fraction: f64,
    /// Timed steps per candidate.
    pub steps: usize,
    /// Loosest treecode error tolerance the calibration may choose (`None`: keep the
    /// configured one).
    pub max_treecode_tolerance: Option<f64>,
}

impl CalibrationOptions {
    /// The options `[server]` gives.
    pub fn from_server(sc: &crate::config::server::ServerConfig) -> Self {
        Self {
            fraction: sc.calibrate_fraction,
            steps: sc.calibrate_steps,
            max_treecode_tolerance: sc.calibrate_max_treecode_tolerance,
        }
    }
}

/// Why a calibration could not run.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("calibration needs an [aero] section: the wake is what it sizes")]
    NoAero,
    #[error("building the plant with {wake_rows} + {far_wake_rows} wake rows: {source}")]
    Build {
        wake_rows: usize,
        far_wake_rows: usize,
        #[source]
        source: crate::coupling::plant::PlantError,
    },
    #[error("step {step} with {wake_rows} + {far_wake_rows} wake rows failed: {message}")]
    Step {
        step: usize,
        wake_rows: usize,
        far_wake_rows: usize,
        message: String,
    },
}

/// One measured candidate.
#[derive(Debug, Clone, Serialize)]
pub struct Candidate {
    pub wake_rows: usize,
    pub far_wake_rows: usize,
    /// The treecode's error tolerance (`None`: the treecode is not in use).
    pub treecode_tolerance: Option<f64>,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub p99_9_ms: f64,
    pub max_ms: f64,
    /// p99.9 of the wall time of the same steps, ms.
    pub wall_p99_9_ms: f64,
    pub fits: bool,
    /// Total lift of every surface at the end of the timed steps, N.
    pub lift_n: f64,
    /// Largest tip displacement of any surface at the end of the timed steps, m.
    pub tip_deflection_m: f64,
    /// `|lift − lift of the configured wake| / |lift of the configured wake|`.
    pub lift_difference: f64,
    /// The same for the tip deflection.
    pub tip_deflection_difference: f64,
}

/// The outcome: every candidate tried and the one chosen.
#[derive(Debug, Clone, Serialize)]
pub struct Calibration {
    pub dt_s: f64,
    pub fraction: f64,
    pub steps: usize,
    /// Simulated time of each candidate's run (warm-up and timed steps), s.
    pub comparison_time_s: f64,
    pub configured_wake_rows: usize,
    pub configured_far_wake_rows: usize,
    pub configured_treecode_tolerance: Option<f64>,
    pub candidates: Vec<Candidate>,
    /// Index in `candidates` of the chosen one (`None`: none fits).
    pub chosen: Option<usize>,
    /// Wake length in near-row lengths (a coarse row spans `far_wake_merge` of them), configured.
    pub configured_wake_length_rows: usize,
    /// The same for the chosen wake.
    pub chosen_wake_length_rows: Option<usize>,
}

impl Calibration {
    /// The chosen candidate.
    pub fn chosen(&self) -> Option<&Candidate> {
        self.chosen.map(|i| &self.candidates[i])
    }

    /// The `--set` overrides that select the chosen candidate.
    pub fn overrides(&self) -> Vec<String> {
        let Some(c) = self.chosen() else {
            return Vec::new();
        };
        let mut o = vec![
            format!("aero.wake_rows={}", c.wake_rows),
            format!("aero.far_wake_rows={}", c.far_wake_rows),
        ];
        if let (Some(t), Some(t0)) = (c.treecode_tolerance, self.configured_treecode_tolerance) {
            if t != t0 {
                o.push(format!("aero.treecode_tolerance={t:?}"));
            }
        }
        o
    }

    /// Applies the chosen candidate to `config` (nothing when none fits).
    pub fn apply(&self, config: &mut Config) {
        if let (Some(c), Some(aero)) = (self.chosen(), config.aero.as_mut()) {
            set_candidate(aero, c.wake_rows, c.far_wake_rows, c.treecode_tolerance);
        }
    }

    /// The report's `calibration` object: this struct, with the chosen candidate spelt out.
    pub fn json(&self) -> serde_json::Value {
        let mut j = serde_json::to_value(self).unwrap_or(serde_json::Value::Null);
        j["chosen"] = match self.chosen() {
            Some(c) => {
                let mut v = serde_json::to_value(c).unwrap_or(serde_json::Value::Null);
                v["overrides"] = self.overrides().into();
                v["wake_length_fraction"] = self
                    .chosen_wake_length_rows
                    .map(|l| l as f64 / self.configured_wake_length_rows.max(1) as f64)
                    .into();
                v
            }
            None => serde_json::Value::Null,
        };
        j
    }

    /// One line for a person: what was chosen and what it gives up.
    pub fn summary_line(&self) -> String {
        let limit_ms = self.fraction * self.dt_s * 1e3;
        match self.chosen() {
            Some(c) => format!(
                "calibration: {} full + {} coarse wake rows{} (configured {} + {}): step p99.9 {:.3} ms <= {:.2} x dt = {:.3} ms; \
                 wake length {:.0} % of the configured; after {:.2} s lift differs by {:.2e} and tip deflection by {:.2e} (relative) from the configured wake",
                c.wake_rows,
                c.far_wake_rows,
                c.treecode_tolerance
                    .filter(|t| Some(*t) != self.configured_treecode_tolerance)
                    .map(|t| format!(", treecode tolerance {t:e}"))
                    .unwrap_or_default(),
                self.configured_wake_rows,
                self.configured_far_wake_rows,
                c.p99_9_ms,
                self.fraction,
                limit_ms,
                100.0 * self.chosen_wake_length_rows.unwrap_or(0) as f64
                    / self.configured_wake_length_rows.max(1) as f64,
                self.comparison_time_s,
                c.lift_difference,
                c.tip_deflection_difference,
            ),
            None => format!(
                "calibration: no wake extent fits: even {} wake row(s) take p99.9 {:.3} ms, above {:.2} x dt = {:.3} ms on this machine",
                self.candidates.last().map_or(1, |c| c.wake_rows),
                self.candidates.last().map_or(f64::NAN, |c| c.p99_9_ms),
                self.fraction,
                limit_ms
            ),
        }
    }
}

fn set_candidate(aero: &mut AeroConfig, near: usize, far: usize, tolerance: Option<f64>) {
    aero.wake_rows = near;
    aero.far_wake_rows = far;
    if let Some(t) = tolerance {
        aero.treecode_tolerance = t;
    }
}

/// Whether the wake's roll-up goes through the treecode (the only place its tolerance acts).
fn uses_treecode(aero: &AeroConfig) -> bool {
    aero.treecode && aero.wake_convection == crate::config::aero::WakeConvection::Free
}

/// Runs the calibration of `config`, calling `progress` after each candidate.
pub fn calibrate(
    config: &Config,
    opts: &CalibrationOptions,
    mut progress: impl FnMut(&Candidate, f64),
) -> Result<Calibration, CalibrationError> {
    let aero = config.aero.as_ref().ok_or(CalibrationError::NoAero)?;
    let (near0, far0) = (aero.wake_rows, aero.far_wake_rows);
    let merge = aero.far_wake_merge;
    let tol0 = uses_treecode(aero).then_some(aero.treecode_tolerance);
    let mut tolerances = vec![tol0];
    if let (Some(t0), Some(tmax)) = (tol0, opts.max_treecode_tolerance) {
        if tmax > t0 {
            tolerances.push(Some(tmax));
        }
    }
    let mut out = Calibration {
        dt_s: 0.0,
        fraction: opts.fraction,
        steps: opts.steps,
        comparison_time_s: 0.0,
        configured_wake_rows: near0,
        configured_far_wake_rows: far0,
        configured_treecode_tolerance: tol0,
        candidates: Vec::new(),
        chosen: None,
        configured_wake_length_rows: near0 + far0 * merge,
        chosen_wake_length_rows: None,
    };
    let mut factor = 1.0f64;
    let mut tried: Vec<(usize, usize)> = Vec::new();
    'extents: loop {
        let near = ((near0 as f64 * factor).round() as usize).max(1);
        let far = (far0 as f64 * factor).round() as usize;
        if !tried.contains(&(near, far)) {
            tried.push((near, far));
            for &tol in &tolerances {
                let mut cfg = config.clone();
                if let Some(a) = cfg.aero.as_mut() {
                    set_candidate(a, near, far, tol);
                }
                let mut c = measure(&cfg, opts, &mut out.dt_s)?;
                c.treecode_tolerance = tol;
                let reference = out
                    .candidates
                    .first()
                    .map_or((c.lift_n, c.tip_deflection_m), |r| {
                        (r.lift_n, r.tip_deflection_m)
                    });
                c.lift_difference = relative_difference(c.lift_n, reference.0);
                c.tip_deflection_difference = relative_difference(c.tip_deflection_m, reference.1);
                c.fits = c.p99_9_ms <= opts.fraction * out.dt_s * 1e3;
                progress(&c, out.dt_s);
                let fits = c.fits;
                out.candidates.push(c);
                if fits {
                    out.chosen = Some(out.candidates.len() - 1);
                    out.chosen_wake_length_rows = Some(near + far * merge);
                    break 'extents;
                }
            }
        }
        if near == 1 && far == 0 {
            break;
        }
        factor *= SHRINK;
    }
    out.comparison_time_s = (WARM_UP_STEPS + opts.steps) as f64 * out.dt_s;
    Ok(out)
}

fn relative_difference(value: f64, reference: f64) -> f64 {
    if reference == 0.0 {
        value.abs()
    } else {
        ((value - reference) / reference).abs()
    }
}

/// Builds the plant of `cfg` and times `opts.steps` steps after the warm-up.
fn measure(
    cfg: &Config,
    opts: &CalibrationOptions,
    dt_s: &mut f64,
) -> Result<Candidate, CalibrationError> {
    let (near, far) = cfg
        .aero
        .as_ref()
        .map_or((0, 0), |a| (a.wake_rows, a.far_wake_rows));
    let mut plant = crate::coupling::build(cfg).map_err(|source| CalibrationError::Build {
        wake_rows: near,
        far_wake_rows: far,
        source,
    })?;
    *dt_s = plant.dt_s();
    let inputs = PlantInputs::default();
    let mut out = PlantOutputs::default();
    let mut team = parallel::team_for(plant.threads());
    let mut t_ms = Vec::with_capacity(opts.steps);
    let mut wall_ms = Vec::with_capacity(opts.steps);
    for k in 0..WARM_UP_STEPS + opts.steps {
        let cpu0 = MonotonicClock.thread_cpu_ns();
        let t0 = Instant::now();
        plant
            .step(
                &inputs,
                &mut out,
                StepContext::new(Par::optional(team.as_mut()), &MonotonicClock),
            )
            .map_err(|e| CalibrationError::Step {
                step: k + 1,
                wake_rows: near,
                far_wake_rows: far,
                message: format!("{e:?}"),
            })?;
        if k >= WARM_UP_STEPS {
            let wall = t0.elapsed().as_secs_f64() * 1e3;
            let cpu = match (cpu0, MonotonicClock.thread_cpu_ns()) {
                (Some(a), Some(b)) => b.saturating_sub(a) as f64 * 1e-6,
                _ => wall,
            };
            t_ms.push(wall.min(cpu));
            wall_ms.push(wall);
        }
    }
    let p = Percentiles::of_samples(&mut t_ms);
    let wall = Percentiles::of_samples(&mut wall_ms);
    let surfaces = &out.surfaces[..out.surface_count];
    Ok(Candidate {
        wake_rows: near,
        far_wake_rows: far,
        treecode_tolerance: None,
        p50_ms: p.p50,
        p99_ms: p.p99,
        p99_9_ms: p.p99_9,
        max_ms: p.max,
        wall_p99_9_ms: wall.p99_9,
        fits: false,
        lift_n: surfaces.iter().map(|s| s.lift_n).sum(),
        tip_deflection_m: surfaces
            .iter()
            .map(|s| {
                let d = s.tip_displacement_m;
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
            })
            .fold(0.0, f64::max),
        lift_difference: 0.0,
        tip_deflection_difference: 0.0,
    })
}

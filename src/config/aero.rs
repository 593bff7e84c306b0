//! `[aero]`: lifting surfaces, wake, vortex core and far-field cut-off of the unsteady
//! vortex-lattice method ([`crate::aero`]). Every key is documented in `config/README.md`.
//!
//! Geometry is given in the body frame `a` (x aft along the free stream, y to starboard, z up).

// Comparisons are written `!(x > limit)` on purpose: NaN must fail them.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::Violations;
use serde::Deserialize;

/// How the wake moves after it is shed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WakeConvection {
    /// Convected with the free stream and the body motion only (prescribed wake).
    #[default]
    Frozen,
    /// Also moved by the velocity all surfaces and wakes induce (roll-up), forward Euler.
    Free,
}

/// Regularisation of the Biot–Savart kernel (see [`crate::aero::biot_savart`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CoreModel {
    /// van Garrel's offset form: `(r_c |r0|)^2` added to the kernel's denominator.
    #[default]
    Offset,
    /// Vatistas n = 2: factor `h^2 / sqrt(r_c^4 + h^4)`.
    Vatistas,
    /// Lamb–Oseen: factor `1 - exp(-1.25643 h^2 / r_c^2)`.
    LambOseen,
    /// Rankine: solid-body rotation inside the core, factor `min(1, h^2 / r_c^2)`.
    Rankine,
}

/// Distribution of grid lines over the chord or the span.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Spacing {
    /// Equal steps.
    #[default]
    Uniform,
    /// Chordwise: full cosine, clustered at both edges. Spanwise: half cosine, clustered at the tip
    /// (at both tips for a mirrored surface).
    Cosine,
}

/// One planform station as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawStation {
    /// Leading-edge point in the body frame a, m.
    pub leading_edge_m: [f64; 3],
    /// Chord, m (> 0).
    pub chord_m: f64,
    /// Twist, degrees, nose up positive (rotation of the chord about the local span direction).
    pub twist_deg: f64,
}

/// A control surface as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawControl {
    pub name: String,
    /// Hinge line position as a fraction of the local chord from the leading edge (0 < h < 1);
    /// snapped to the nearest chordwise grid line.
    pub hinge_chord_fraction: f64,
    /// Start and end of the spanwise range, as fractions of the (half-)span, 0 at the root.
    pub span_fraction: [f64; 2],
    /// Mirrored surfaces only: the port side deflects opposite to the starboard side (aileron).
    #[serde(default)]
    pub antisymmetric: bool,
    /// Largest accepted |deflection|, degrees (default 30).
    pub max_deflection_deg: Option<f64>,
}

/// A lifting surface as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSurface {
    pub name: String,
    /// Planform stations from the root outwards (at least two).
    pub stations: Vec<RawStation>,
    /// Chordwise panels M (>= 1).
    pub chordwise_panels: usize,
    /// Spanwise panels N over the stations (per half-span when mirrored; >= 1).
    pub spanwise_panels: usize,
    /// Reflect the stations in the x–z plane so that one surface spans both halves
    /// (the root station must then lie at y = 0). Default false.
    #[serde(default)]
    pub mirror: bool,
    #[serde(default)]
    pub chordwise_spacing: Spacing,
    #[serde(default)]
    pub spanwise_spacing: Spacing,
    /// Pitching-moment reference point in a, m (default: quarter chord of the root station).
    pub moment_reference_m: Option<[f64; 3]>,
    /// Reference area, m² (default: the lattice's panel area).
    pub reference_area_m2: Option<f64>,
    /// Reference chord, m (default: reference area / span).
    pub reference_chord_m: Option<f64>,
    #[serde(default)]
    pub controls: Vec<RawControl>,
}

/// `[aero]` as written.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawAero {
    #[serde(default)]
    pub surfaces: Vec<RawSurface>,
    /// Largest number of wake rows kept per surface (oldest dropped); >= 1. With a coarse far
    /// wake: the full-resolution near-wake rows (one time step each).
    pub wake_rows: Option<usize>,
    /// Coarse far-wake rows kept behind the near wake, each `far_wake_merge` near-wake rows
    /// merged with area-weighted circulation ([`crate::aero::wake`]); 0 (the default) turns the
    /// far wake off: rows leaving the near wake are dropped.
    pub far_wake_rows: Option<usize>,
    /// Near-wake rows merged into one coarse far-wake row, >= 2 (default
    /// [`DEFAULT_FAR_WAKE_MERGE`]).
    pub far_wake_merge: Option<usize>,
    pub wake_convection: Option<WakeConvection>,
    /// End the wake in semi-infinite legs carrying the last row's circulation. Default false.
    pub wake_horseshoe: Option<bool>,
    /// Far-field cut-off, m: a vortex segment farther than this from a point does not act on it.
    /// Default: none.
    pub cutoff_distance_m: Option<f64>,
    pub core_model: Option<CoreModel>,
    /// Core radius of the bound (surface) segments, m (default 0: plain Biot–Savart).
    pub surface_core_radius_m: Option<f64>,
    /// Core radius of the wake segments, m (default 0).
    pub wake_core_radius_m: Option<f64>,
    /// Evaluate the wake's velocity at the collocation points and (free wakes) the roll-up
    /// velocity at the wake points with the Barnes–Hut treecode ([`crate::aero::treecode`])
    /// instead of the direct sum. Default: true for free wakes, false for frozen ones.
    pub treecode: Option<bool>,
    /// Opening parameter θ of the treecode, in (0, 1] (default
    /// [`DEFAULT_TREECODE_THETA`] = 0.25, the accuracy-tested value).
    pub treecode_theta: Option<f64>,
    /// Per-cell error tolerance of the treecode's error-controlled acceptance, relative to the
    /// largest velocity of the previous evaluation, >= 0 (0 = off: `b < θ d` alone; default
    /// [`DEFAULT_TREECODE_TOLERANCE`]).
    pub treecode_tolerance: Option<f64>,
    /// Widest opening the error-controlled acceptance may use, in [θ, 0.9] (default
    /// [`DEFAULT_TREECODE_THETA_MAX`]).
    pub treecode_theta_max: Option<f64>,
    /// Segments (and targets) per treecode leaf, >= 1 (default
    /// [`DEFAULT_TREECODE_LEAF_SIZE`] = 32).
    pub treecode_leaf_size: Option<usize>,
    /// Fewest field segments (bound + wake) for which the treecode is used; below it the direct
    /// sum, exact and cheap at that size (default [`DEFAULT_TREECODE_MIN_SEGMENTS`]).
    pub treecode_min_segments: Option<usize>,
    /// Threads of the aerodynamic step, 1 or 2 (default 1). Results are bit-identical.
    pub threads: Option<usize>,
    /// Builds that share one treecode topology (k-d partition) before it is partitioned
    /// afresh, >= 1 (default [`DEFAULT_TREECODE_TOPOLOGY_STEPS`]; 1 = every build). Accuracy is
    /// unaffected: cells are always recomputed from the current geometry.
    pub treecode_topology_steps: Option<u32>,
    /// Keep the influence matrix's LU factors across geometry changes and solve by iterative
    /// refinement on them, refactorising only when they no longer contract fast (default true;
    /// see [`crate::aero::non_penetration::Solver`]). False refactorises at every change.
    pub reuse_factors: Option<bool>,
    /// Keep a frozen wake's unit influence on the collocation points across steps and apply it
    /// to the shifted ring circulations instead of summing every wake segment each step
    /// ([`crate::aero::wake_influence`]). Default true; no effect on a free wake or with a
    /// far-field cut-off.
    pub wake_reuse: Option<bool>,
    /// Relative error a reused block of the frozen wake's influence may reach before it is
    /// recomputed, >= 0 and at most [`MAX_WAKE_REUSE_TOLERANCE`] (default 0: a block is reused
    /// only where it is exact, i.e. its ring row and the collocation points did not move).
    pub wake_reuse_tolerance: Option<f64>,
    /// Most memory the lattice, its wake and their solver may need, MiB (default: the memory
    /// the machine has available when the configuration is loaded). Validation refuses a
    /// configuration whose estimate ([`AeroConfig::memory_estimate`]) is larger.
    pub max_memory_mib: Option<f64>,
}

/// A validated planform station.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Station {
    pub leading_edge_m: [f64; 3],
    pub chord_m: f64,
    pub twist_rad: f64,
}

/// A validated control surface.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlConfig {
    pub name: String,
    pub hinge_chord_fraction: f64,
    pub span_fraction: [f64; 2],
    pub antisymmetric: bool,
    pub max_deflection_rad: f64,
}

/// A validated lifting surface.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceConfig {
    pub name: String,
    pub stations: Vec<Station>,
    pub chordwise_panels: usize,
    pub spanwise_panels: usize,
    pub mirror: bool,
    pub chordwise_spacing: Spacing,
    pub spanwise_spacing: Spacing,
    pub moment_reference_m: Option<[f64; 3]>,
    pub reference_area_m2: Option<f64>,
    pub reference_chord_m: Option<f64>,
    pub controls: Vec<ControlConfig>,
}

/// Validated `[aero]`.
#[derive(Debug, Clone, PartialEq)]
pub struct AeroConfig {
    pub surfaces: Vec<SurfaceConfig>,
    /// Full-resolution (near-wake) rows.
    pub wake_rows: usize,
    /// Coarse far-wake rows behind the near wake (0: none).
    pub far_wake_rows: usize,
    /// Near-wake rows merged into one far-wake row (>= 2).
    pub far_wake_merge: usize,
    pub wake_convection: WakeConvection,
    pub wake_horseshoe: bool,
    pub cutoff_distance_m: Option<f64>,
    pub core_model: CoreModel,
    pub surface_core_radius_m: f64,
    pub wake_core_radius_m: f64,
    /// Use the treecode for the free-wake roll-up velocities.
    pub treecode: bool,
    /// Treecode opening parameter θ.
    pub treecode_theta: f64,
    /// Error tolerance of the treecode's strength test (0: off).
    pub treecode_tolerance: f64,
    /// Widest opening of the strength test.
    pub treecode_theta_max: f64,
    /// Treecode leaf size.
    pub treecode_leaf_size: usize,
    /// Fewest field segments for the treecode.
    pub treecode_min_segments: usize,
    /// Threads of the aerodynamic step (1 or 2).
    pub threads: usize,
    /// Builds sharing one treecode topology.
    pub treecode_topology_steps: u32,
    /// Reuse LU factors across geometry changes (iterative refinement).
    pub reuse_factors: bool,
    /// Reuse the frozen wake's influence on the collocation points across steps.
    pub wake_reuse: bool,
    /// Relative error bound of a reused influence block (0: exact reuse only).
    pub wake_reuse_tolerance: f64,
    /// `max_memory_mib` as written (`None`: the machine's available memory is the limit).
    pub max_memory_mib: Option<f64>,
}

/// What the lattice, its wake and their solver need, estimated from the configuration alone
/// before anything is allocated ([`AeroConfig::memory_estimate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryEstimate {
    /// Bound rings k over every surface (a mirrored surface counts both halves).
    pub rings: usize,
    /// The dense k × k matrices, bytes: the influence matrix, its two LU factors and the
    /// folded steady matrix (4 k² f64) and the bound velocities (3 k² f64).
    pub dense_bytes: f64,
    /// Everything else: what grows linearly (rings, wake points and circulations, vortex
    /// segments, treecode capacities and the velocity workspaces, a generous per-item bound)
    /// and a frozen wake's cached influence (`3 k · rows · n` f64 with `aero.wake_reuse`),
    /// bytes.
    pub linear_bytes: f64,
}

impl MemoryEstimate {
    /// Both parts, bytes.
    pub fn total_bytes(&self) -> f64 {
        self.dense_bytes + self.linear_bytes
    }
}

/// Bytes of one f64.
const F64_BYTES: f64 = 8.0;
/// Linear part of [`MemoryEstimate`]: bytes per ring (lattice geometry, loads, circulations,
/// collocation velocities, the solver's vectors and permutations: some forty f64 and index
/// words), bounded from above.
const BYTES_PER_RING: f64 = 512.0;
/// Bytes per vortex segment (bound and wake): the three segment lists, the clearance table and
/// two treecodes' sorted copies and cells.
const BYTES_PER_SEGMENT: f64 = 1024.0;
/// Bytes per wake point: the wake grid, the velocity workspaces and two treecodes' targets.
const BYTES_PER_POINT: f64 = 512.0;

/// Steps per block of the frozen wake cache's far-row matrix–matrix product
/// (`crate::aero::wake_influence`): here, because the memory estimate counts two such blocks.
pub const WAKE_REUSE_FAR_BLOCK_STEPS: usize = 8;

impl AeroConfig {
    /// Whether the frozen wake's cached influence (`crate::aero::wake_influence`) is used:
    /// `aero.wake_reuse` on a frozen wake, with no far-field cut-off and without the treecode
    /// (which then evaluates the wake on the wing).
    pub fn wake_reuse_active(&self) -> bool {
        let tree = self.treecode && self.core_model == CoreModel::Offset;
        self.wake_reuse
            && self.wake_convection == WakeConvection::Frozen
            && self.cutoff_distance_m.is_none()
            && !tree
    }

    /// The memory [`crate::aero::Uvlm::new`] and its solver allocate for this configuration,
    /// estimated from the panel counts and wake rows: the dense k × k matrices (7 k² f64) and a
    /// generous per-item bound on everything linear in the rings, segments and wake points.
    pub fn memory_estimate(&self) -> MemoryEstimate {
        let rows = self.wake_rows + self.far_wake_rows;
        let mut e = estimate(
            self.surfaces
                .iter()
                .map(|s| (s.chordwise_panels, s.spanwise_panels, s.mirror)),
            rows,
        );
        if self.wake_reuse_active() {
            // The frozen wake's cached influence: three components per collocation point and
            // wake ring, plus the far rows' two blocks of steps ahead.
            let width: f64 = self
                .surfaces
                .iter()
                .map(|s| s.spanwise_panels as f64 * if s.mirror { 2.0 } else { 1.0 })
                .sum();
            let k = e.rings as f64;
            e.linear_bytes += 3.0 * k * rows as f64 * width * F64_BYTES
                + 2.0 * 3.0 * k * WAKE_REUSE_FAR_BLOCK_STEPS as f64 * F64_BYTES;
            if self.wake_reuse_tolerance > 0.0 {
                // Each block's collocation points.
                e.linear_bytes += 3.0 * k * rows as f64 * self.surfaces.len() as f64 * F64_BYTES;
            }
        }
        e
    }
}

/// [`AeroConfig::memory_estimate`] from `(chordwise, spanwise, mirror)` per surface and the
/// wake rows kept (near + far). Computed in f64 so that no count can overflow.
fn estimate(
    surfaces: impl Iterator<Item = (usize, usize, bool)>,
    wake_rows: usize,
) -> MemoryEstimate {
    let (mut rings, mut segments, mut points) = (0.0f64, 0.0f64, 0.0f64);
    let r = wake_rows as f64;
    for (m, n, mirror) in surfaces {
        let m = m as f64;
        let n = if mirror { 2.0 * n as f64 } else { n as f64 };
        rings += m * n;
        // Bound segments of the rings, then the wake's (rows + 1) · n spanwise and rows · (n + 1)
        // streamwise segments.
        segments += (m + 1.0) * n + m * (n + 1.0) + (r + 1.0) * n + r * (n + 1.0);
        points += (r + 2.0) * (n + 1.0);
    }
    MemoryEstimate {
        rings: rings as usize,
        dense_bytes: 7.0 * rings * rings * F64_BYTES,
        linear_bytes: rings * BYTES_PER_RING
            + segments * BYTES_PER_SEGMENT
            + points.max(rings) * BYTES_PER_POINT,
    }
}

/// A byte count in the unit that reads best (B, KiB, MiB, GiB, TiB).
pub fn human_bytes(bytes: f64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut value = bytes;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{value:.0} {}", UNITS[unit])
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

/// Where the memory limit of [`check_memory`] comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MemoryLimit {
    /// `aero.max_memory_mib`, bytes.
    Configured(f64),
    /// The machine's available memory (`MemAvailable`, else `MemTotal`, of `/proc/meminfo`),
    /// bytes.
    Machine(f64),
    /// Neither known: no check.
    Unknown,
}

/// Refuses an `[aero]` section whose [`MemoryEstimate`] exceeds `limit`, naming the panel keys
/// of every surface, the wake keys, the estimate and the limit.
pub fn check_memory(aero: &AeroConfig, limit: MemoryLimit, path: &str, v: &mut Violations) {
    let (limit_bytes, what) = match limit {
        MemoryLimit::Configured(b) => (b, format!("{path}.max_memory_mib")),
        MemoryLimit::Machine(b) => (
            b,
            format!("the memory this machine has available; set {path}.max_memory_mib to choose another limit"),
        ),
        MemoryLimit::Unknown => return,
    };
    let e = aero.memory_estimate();
    if e.total_bytes() <= limit_bytes {
        return;
    }
    let keys: Vec<String> = aero
        .surfaces
        .iter()
        .enumerate()
        .map(|(k, s)| {
            format!(
                "{path}.surfaces.{k}.chordwise_panels = {}, {path}.surfaces.{k}.spanwise_panels = {}{}",
                s.chordwise_panels,
                s.spanwise_panels,
                if s.mirror { " (mirrored: twice)" } else { "" }
            )
        })
        .collect();
    v.push(
        format!("{path}.surfaces"),
        format!(
            "need an estimated {} for {} bound rings and their wake ({}; {path}.wake_rows = {}, {path}.far_wake_rows = {}): {} for the dense {} × {} influence matrix, its factors and the bound velocities (7 k² f64) and {} for the rest; the limit is {} ({what}); use fewer panels",
            human_bytes(e.total_bytes()),
            e.rings,
            keys.join("; "),
            aero.wake_rows,
            aero.far_wake_rows,
            human_bytes(e.dense_bytes),
            e.rings,
            e.rings,
            human_bytes(e.linear_bytes),
            human_bytes(limit_bytes),
        ),
    );
}

/// Default leaf size (segments or targets per leaf): the balance between the walk (more, smaller
/// leaves visit more cells) and the direct sums (larger leaves sum more pairs directly), chosen
/// among 16 to 96 at equal accuracy on the wake sheet at the default θ.
pub const DEFAULT_TREECODE_LEAF_SIZE: usize = 32;

/// Default opening parameter θ: keeps the wake-sheet velocity error below 0.1 % of the largest
/// velocity with a margin (`tests/treecode_accuracy.rs` asserts it and prints the errors against
/// θ; [`crate::aero::treecode`] module docs, "Accuracy and defaults").
pub const DEFAULT_TREECODE_THETA: f64 = 0.25;

/// Default per-cell tolerance of the treecode's error-controlled acceptance
/// ([`crate::aero::treecode::Treecode::set_error_tolerance`]).
pub const DEFAULT_TREECODE_TOLERANCE: f64 = 5e-4;

/// Default widest opening of the treecode's error-controlled acceptance
/// ([`crate::aero::treecode::Treecode::set_error_tolerance`]).
pub const DEFAULT_TREECODE_THETA_MAX: f64 = 0.6;

/// Default of `wake_rows`.
pub const DEFAULT_WAKE_ROWS: usize = 40;
/// Default of `far_wake_rows`: no far wake, so that a configuration without the key keeps
/// every row at full resolution.
pub const DEFAULT_FAR_WAKE_ROWS: usize = 0;
/// Default of `far_wake_merge`.
pub const DEFAULT_FAR_WAKE_MERGE: usize = 3;
/// Largest `far_wake_merge` accepted (a coarse row longer than this many time steps of wake
/// would be far longer than any panel it acts on).
pub const MAX_FAR_WAKE_MERGE: usize = 64;
/// Default of a control's `max_deflection_deg`.
pub const DEFAULT_MAX_DEFLECTION_DEG: f64 = 30.0;
/// Most panels per surface direction accepted (keeps the dense influence matrix sane).
pub const MAX_PANELS_PER_DIRECTION: usize = 4096;
/// Most wake rows accepted.
pub const MAX_WAKE_ROWS: usize = 100_000;
/// Default of `threads`: one, so that the determinism tests keep their meaning.
pub const DEFAULT_THREADS: usize = 1;
/// Default of `treecode_min_segments`: building and walking the tree has a fixed cost that only
/// pays off over the direct sum once there are a few hundred field segments; below that the
/// direct sum is exact and cheap. The `plant_step` bench, with `aero.treecode_min_segments`
/// overridden, compares the two on the free-wake aircraft.
pub const DEFAULT_TREECODE_MIN_SEGMENTS: usize = 256;
/// Default of `treecode_topology_steps`: a wake moves a fraction of a panel per step, so ten
/// steps of one partition cost little efficiency and save nine k-d partitions.
pub const DEFAULT_TREECODE_TOPOLOGY_STEPS: u32 = 10;
/// Largest `treecode_topology_steps` accepted.
pub const MAX_TREECODE_TOPOLOGY_STEPS: u32 = 10_000;
/// Largest `treecode_tolerance` accepted (beyond it the strength test accepts every cell
/// within `treecode_theta_max`, whatever its error).
pub const MAX_TREECODE_TOLERANCE: f64 = 0.1;
/// Largest `wake_reuse_tolerance` accepted: beyond it the error estimate of a reused block
/// (a first-order bound) no longer means much.
pub const MAX_WAKE_REUSE_TOLERANCE: f64 = 0.1;
/// Largest treecode leaf accepted.
pub const MAX_TREECODE_LEAF_SIZE: usize = 4096;

pub fn validate(raw: &RawAero, path: &str, v: &mut Violations) -> Option<AeroConfig> {
    let n0 = v.len();
    if raw.surfaces.is_empty() {
        v.push(
            format!("{path}.surfaces"),
            "must list at least one lifting surface (got none)",
        );
    }
    let mut names = UniqueNames::default();
    let surfaces: Vec<SurfaceConfig> = raw
        .surfaces
        .iter()
        .enumerate()
        .map(|(k, s)| validate_surface(s, &format!("{path}.surfaces.{k}"), &mut names, v))
        .collect();
    let wake = validate_wake(raw, path, v);
    let (surface_core_radius_m, wake_core_radius_m) = validate_kernel(raw, path, v);
    let treecode = validate_treecode(raw, path, v);
    let threads = raw.threads.unwrap_or(DEFAULT_THREADS);
    v.count_in(&format!("{path}.threads"), threads, 1, 2);
    if let Some(mib) = raw.max_memory_mib {
        v.positive(&format!("{path}.max_memory_mib"), mib, "mebibytes");
    }
    let wake_reuse_tolerance = raw.wake_reuse_tolerance.unwrap_or(0.0);
    v.in_range(
        &format!("{path}.wake_reuse_tolerance"),
        wake_reuse_tolerance,
        0.0,
        MAX_WAKE_REUSE_TOLERANCE,
        "relative error (a fraction)",
    );
    (v.len() == n0).then(|| AeroConfig {
        surfaces,
        wake_rows: wake.rows,
        far_wake_rows: wake.far_rows,
        far_wake_merge: wake.far_merge,
        wake_convection: raw.wake_convection.unwrap_or_default(),
        wake_horseshoe: raw.wake_horseshoe.unwrap_or(false),
        cutoff_distance_m: raw.cutoff_distance_m,
        core_model: raw.core_model.unwrap_or_default(),
        surface_core_radius_m,
        wake_core_radius_m,
        treecode: raw
            .treecode
            .unwrap_or(raw.wake_convection == Some(WakeConvection::Free)),
        treecode_theta: treecode.theta,
        treecode_tolerance: treecode.tolerance,
        treecode_theta_max: treecode.theta_max,
        treecode_leaf_size: treecode.leaf_size,
        treecode_min_segments: raw
            .treecode_min_segments
            .unwrap_or(DEFAULT_TREECODE_MIN_SEGMENTS),
        threads,
        treecode_topology_steps: treecode.topology_steps,
        reuse_factors: raw.reuse_factors.unwrap_or(true),
        wake_reuse: raw.wake_reuse.unwrap_or(true),
        wake_reuse_tolerance,
        max_memory_mib: raw.max_memory_mib,
    })
}

/// Names seen so far: surface names and control names must each be unique across `[aero]`.
#[derive(Default)]
struct UniqueNames<'a> {
    surfaces: Vec<&'a str>,
    controls: Vec<&'a str>,
}

/// One `[[aero.surfaces]]` entry at path `p`.
fn validate_surface<'a>(
    s: &'a RawSurface,
    p: &str,
    names: &mut UniqueNames<'a>,
    v: &mut Violations,
) -> SurfaceConfig {
    if s.name.trim().is_empty() {
        v.push(format!("{p}.name"), "must not be empty");
    }
    if names.surfaces.contains(&s.name.as_str()) {
        v.push(
            format!("{p}.name"),
            format!("must be unique (got `{}` twice)", s.name),
        );
    }
    names.surfaces.push(&s.name);
    v.count_in(
        &format!("{p}.chordwise_panels"),
        s.chordwise_panels,
        1,
        MAX_PANELS_PER_DIRECTION,
    );
    v.count_in(
        &format!("{p}.spanwise_panels"),
        s.spanwise_panels,
        1,
        MAX_PANELS_PER_DIRECTION,
    );
    let stations = validate_stations(s, p, v);
    if let Some(r) = s.moment_reference_m {
        v.finite_vec(&format!("{p}.moment_reference_m"), &r, "metres");
    }
    if let Some(a) = s.reference_area_m2 {
        v.positive(&format!("{p}.reference_area_m2"), a, "square metres");
    }
    if let Some(c) = s.reference_chord_m {
        v.positive(&format!("{p}.reference_chord_m"), c, "metres");
    }
    let controls = s
        .controls
        .iter()
        .enumerate()
        .map(|(c, ctl)| {
            validate_control(
                ctl,
                &format!("{p}.controls.{c}"),
                s.mirror,
                &mut names.controls,
                v,
            )
        })
        .collect();
    SurfaceConfig {
        name: s.name.clone(),
        stations,
        chordwise_panels: s.chordwise_panels,
        spanwise_panels: s.spanwise_panels,
        mirror: s.mirror,
        chordwise_spacing: s.chordwise_spacing,
        spanwise_spacing: s.spanwise_spacing,
        moment_reference_m: s.moment_reference_m,
        reference_area_m2: s.reference_area_m2,
        reference_chord_m: s.reference_chord_m,
        controls,
    }
}

/// `stations` of the surface at path `p`: at least two, each finite with a positive chord,
/// each offset across the span from the one before, and the root at y = 0 when mirrored.
fn validate_stations(s: &RawSurface, p: &str, v: &mut Violations) -> Vec<Station> {
    if s.stations.len() < 2 {
        v.push(
            format!("{p}.stations"),
            format!("must hold at least two stations (got {})", s.stations.len()),
        );
    }
    let mut stations = Vec::with_capacity(s.stations.len());
    for (i, st) in s.stations.iter().enumerate() {
        let sp = format!("{p}.stations.{i}");
        v.finite_vec(
            &format!("{sp}.leading_edge_m"),
            &st.leading_edge_m,
            "metres",
        );
        v.positive(&format!("{sp}.chord_m"), st.chord_m, "metres");
        v.in_range(
            &format!("{sp}.twist_deg"),
            st.twist_deg,
            -90.0,
            90.0,
            "degrees",
        );
        stations.push(Station {
            leading_edge_m: st.leading_edge_m,
            chord_m: st.chord_m,
            twist_rad: st.twist_deg.to_radians(),
        });
    }
    for i in 1..s.stations.len() {
        let a = s.stations[i - 1].leading_edge_m;
        let b = s.stations[i].leading_edge_m;
        let dyz = ((b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
        if !(dyz > 0.0) {
            v.push(
                format!("{p}.stations.{i}.leading_edge_m"),
                format!(
                    "must be offset from the previous station across the span (y or z) (got a distance of {dyz} m)"
                ),
            );
        }
    }
    if s.mirror {
        if let Some(root) = s.stations.first() {
            if root.leading_edge_m[1].abs() > 1e-9 {
                v.push(
                    format!("{p}.stations.0.leading_edge_m"),
                    format!(
                        "must lie at y = 0 when mirror = true (got y = {} m)",
                        root.leading_edge_m[1]
                    ),
                );
            }
        }
    }
    stations
}

/// One `controls` entry at path `cp` of a surface (`mirror` its `mirror` key); `control_names`
/// holds the names of every control seen so far.
fn validate_control<'a>(
    ctl: &'a RawControl,
    cp: &str,
    mirror: bool,
    control_names: &mut Vec<&'a str>,
    v: &mut Violations,
) -> ControlConfig {
    if ctl.name.trim().is_empty() {
        v.push(format!("{cp}.name"), "must not be empty");
    }
    if control_names.contains(&ctl.name.as_str()) {
        v.push(
            format!("{cp}.name"),
            format!("must be unique (got `{}` twice)", ctl.name),
        );
    }
    control_names.push(&ctl.name);
    let h = ctl.hinge_chord_fraction;
    if !(h.is_finite() && h > 0.0 && h < 1.0) {
        v.push(
            format!("{cp}.hinge_chord_fraction"),
            format!("must be a fraction of the chord strictly between 0 and 1 (got {h})"),
        );
    }
    let [a, b] = ctl.span_fraction;
    if !(a.is_finite()
        && b.is_finite()
        && (0.0..=1.0).contains(&a)
        && (0.0..=1.0).contains(&b)
        && a < b)
    {
        v.push(
            format!("{cp}.span_fraction"),
            format!("must be [start, end] with 0 <= start < end <= 1 (got [{a}, {b}])"),
        );
    }
    if ctl.antisymmetric && !mirror {
        v.push(
            format!("{cp}.antisymmetric"),
            "needs a mirrored surface (mirror = true) (got antisymmetric = true)",
        );
    }
    let max_deg = ctl.max_deflection_deg.unwrap_or(DEFAULT_MAX_DEFLECTION_DEG);
    v.in_range(
        &format!("{cp}.max_deflection_deg"),
        max_deg,
        0.0,
        89.0,
        "degrees",
    );
    ControlConfig {
        name: ctl.name.clone(),
        hinge_chord_fraction: h,
        span_fraction: ctl.span_fraction,
        antisymmetric: ctl.antisymmetric,
        max_deflection_rad: max_deg.to_radians(),
    }
}

/// The wake's row counts, defaults applied.
struct WakeRows {
    rows: usize,
    far_rows: usize,
    far_merge: usize,
}

/// `wake_rows`, `far_wake_rows` and `far_wake_merge`.
fn validate_wake(raw: &RawAero, path: &str, v: &mut Violations) -> WakeRows {
    let rows = raw.wake_rows.unwrap_or(DEFAULT_WAKE_ROWS);
    v.count_in(&format!("{path}.wake_rows"), rows, 1, MAX_WAKE_ROWS);
    let far_rows = raw.far_wake_rows.unwrap_or(DEFAULT_FAR_WAKE_ROWS);
    // Near and far rows share the wake buffers: their sum is what MAX_WAKE_ROWS bounds.
    v.count_in(
        &format!("{path}.far_wake_rows"),
        far_rows,
        0,
        MAX_WAKE_ROWS.saturating_sub(rows),
    );
    let far_merge = raw.far_wake_merge.unwrap_or(DEFAULT_FAR_WAKE_MERGE);
    v.count_in(
        &format!("{path}.far_wake_merge"),
        far_merge,
        2,
        MAX_FAR_WAKE_MERGE,
    );
    WakeRows {
        rows,
        far_rows,
        far_merge,
    }
}

/// `cutoff_distance_m` and the core radii of the Biot–Savart kernel; returns the surface and
/// wake core radii, defaults applied.
fn validate_kernel(raw: &RawAero, path: &str, v: &mut Violations) -> (f64, f64) {
    if let Some(c) = raw.cutoff_distance_m {
        v.positive(&format!("{path}.cutoff_distance_m"), c, "metres");
    }
    let surface_core_radius_m = raw.surface_core_radius_m.unwrap_or(0.0);
    v.non_negative(
        &format!("{path}.surface_core_radius_m"),
        surface_core_radius_m,
        "metres",
    );
    let wake_core_radius_m = raw.wake_core_radius_m.unwrap_or(0.0);
    v.non_negative(
        &format!("{path}.wake_core_radius_m"),
        wake_core_radius_m,
        "metres",
    );
    (surface_core_radius_m, wake_core_radius_m)
}

/// The treecode's knobs, defaults applied.
struct TreecodeKeys {
    theta: f64,
    tolerance: f64,
    theta_max: f64,
    leaf_size: usize,
    topology_steps: u32,
}

/// `treecode_theta`, `treecode_tolerance`, `treecode_theta_max`, `treecode_leaf_size` and
/// `treecode_topology_steps`.
fn validate_treecode(raw: &RawAero, path: &str, v: &mut Violations) -> TreecodeKeys {
    let treecode_theta = raw.treecode_theta.unwrap_or(DEFAULT_TREECODE_THETA);
    if !(treecode_theta > 0.0 && treecode_theta <= 1.0) {
        v.push(
            format!("{path}.treecode_theta"),
            format!("must be an opening parameter in (0, 1] (got {treecode_theta})"),
        );
    }
    let treecode_tolerance = raw.treecode_tolerance.unwrap_or(DEFAULT_TREECODE_TOLERANCE);
    if !(treecode_tolerance.is_finite()
        && (0.0..=MAX_TREECODE_TOLERANCE).contains(&treecode_tolerance))
    {
        v.push(
            format!("{path}.treecode_tolerance"),
            format!(
                "must be a relative error tolerance in [0, {MAX_TREECODE_TOLERANCE}] (got {treecode_tolerance})"
            ),
        );
    }
    let treecode_theta_max = raw
        .treecode_theta_max
        .unwrap_or(DEFAULT_TREECODE_THETA_MAX.max(treecode_theta));
    if !(treecode_theta_max >= treecode_theta && treecode_theta_max <= 0.9) {
        v.push(
            format!("{path}.treecode_theta_max"),
            format!(
                "must be an opening in [treecode_theta = {treecode_theta}, 0.9] (got {treecode_theta_max})"
            ),
        );
    }
    let treecode_leaf_size = raw.treecode_leaf_size.unwrap_or(DEFAULT_TREECODE_LEAF_SIZE);
    v.count_in(
        &format!("{path}.treecode_leaf_size"),
        treecode_leaf_size,
        1,
        MAX_TREECODE_LEAF_SIZE,
    );
    let treecode_topology_steps = raw
        .treecode_topology_steps
        .unwrap_or(DEFAULT_TREECODE_TOPOLOGY_STEPS);
    v.count_in(
        &format!("{path}.treecode_topology_steps"),
        treecode_topology_steps as usize,
        1,
        MAX_TREECODE_TOPOLOGY_STEPS as usize,
    );
    TreecodeKeys {
        theta: treecode_theta,
        tolerance: treecode_tolerance,
        theta_max: treecode_theta_max,
        leaf_size: treecode_leaf_size,
        topology_steps: treecode_topology_steps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<AeroConfig, Violations> {
        let raw: RawAero = toml::from_str(text).expect("schema");
        let mut v = Violations::new();
        validate(&raw, "aero", &mut v).ok_or(v)
    }

    #[test]
    fn every_violation_is_reported_with_its_path() {
        let err = parse(
            r#"
            wake_rows = 0
            wake_core_radius_m = -1.0
            [[surfaces]]
            name = "wing"
            chordwise_panels = 0
            spanwise_panels = 4
            stations = [{ leading_edge_m = [0, 0, 0], chord_m = 0.0, twist_deg = 0 }]
            "#,
        )
        .unwrap_err();
        let paths: Vec<&str> = err.items().iter().map(|x| x.path.as_str()).collect();
        for p in [
            "aero.wake_rows",
            "aero.wake_core_radius_m",
            "aero.surfaces.0.chordwise_panels",
            "aero.surfaces.0.stations",
            "aero.surfaces.0.stations.0.chord_m",
        ] {
            assert!(paths.contains(&p), "missing {p} in {err}");
        }
    }

    /// A one-panel wing, the smallest valid `[aero]` body for the key tests.
    const ONE_PANEL_WING: &str = r#"
        [[surfaces]]
        name = "wing"
        chordwise_panels = 1
        spanwise_panels = 1
        stations = [{ leading_edge_m = [0, 0, 0], chord_m = 1.0, twist_deg = 0 },
                    { leading_edge_m = [0, 1, 0], chord_m = 1.0, twist_deg = 0 }]
        "#;

    #[test]
    fn nan_core_radius_fails() {
        let err = parse(&format!("surface_core_radius_m = nan\n{ONE_PANEL_WING}")).unwrap_err();
        assert_eq!(err.items()[0].path, "aero.surface_core_radius_m");
    }

    /// The numerical keys of issue 6: defaults as documented in `config/README.md`, and every
    /// out-of-range value reported at once with its path.
    #[test]
    fn treecode_and_thread_keys() {
        let wing = ONE_PANEL_WING;
        let ok = parse(wing).unwrap();
        assert!(!ok.treecode, "frozen wake: direct sum by default");
        let free = parse(&format!("wake_convection = \"free\"\n{wing}")).unwrap();
        assert!(free.treecode, "free wake: treecode by default");
        assert_eq!(ok.treecode_theta, 0.25);
        assert_eq!(ok.treecode_leaf_size, 32);
        assert_eq!(ok.treecode_min_segments, DEFAULT_TREECODE_MIN_SEGMENTS);
        assert_eq!(ok.treecode_tolerance, DEFAULT_TREECODE_TOLERANCE);
        assert_eq!(ok.treecode_theta_max, DEFAULT_TREECODE_THETA_MAX);
        assert_eq!(ok.threads, 1);
        let err = parse(&format!(
            "threads = 3\ntreecode_theta = 0.0\ntreecode_leaf_size = 0\n\
             treecode_tolerance = -1.0\ntreecode_theta_max = 0.95\n{wing}"
        ))
        .unwrap_err();
        let paths: Vec<&str> = err.items().iter().map(|x| x.path.as_str()).collect();
        for p in [
            "aero.threads",
            "aero.treecode_theta",
            "aero.treecode_leaf_size",
            "aero.treecode_tolerance",
            "aero.treecode_theta_max",
        ] {
            assert!(paths.contains(&p), "missing {p} in {err}");
        }
    }

    /// The far-wake keys: off by default (`far_wake_rows = 0`, merge 3, as documented in
    /// `config/README.md`), and a merge below 2, a merge above the limit and a far wake that
    /// makes the total exceed `MAX_WAKE_ROWS` are each reported with their path.
    #[test]
    fn far_wake_keys() {
        let wing = ONE_PANEL_WING;
        let ok = parse(wing).unwrap();
        assert_eq!(ok.far_wake_rows, 0);
        assert_eq!(ok.far_wake_merge, DEFAULT_FAR_WAKE_MERGE);
        let on = parse(&format!("far_wake_rows = 20\nfar_wake_merge = 4\n{wing}")).unwrap();
        assert_eq!((on.far_wake_rows, on.far_wake_merge), (20, 4));
        for (text, path, limit) in [
            (
                "far_wake_merge = 1",
                "aero.far_wake_merge",
                "between 2 and 64",
            ),
            (
                "far_wake_merge = 65",
                "aero.far_wake_merge",
                "between 2 and 64",
            ),
            (
                "wake_rows = 100\nfar_wake_rows = 99901",
                "aero.far_wake_rows",
                "between 0 and 99900",
            ),
        ] {
            let err = parse(&format!("{text}\n{wing}")).unwrap_err();
            let item = err
                .items()
                .iter()
                .find(|x| x.path == path)
                .unwrap_or_else(|| panic!("missing {path} in {err}"));
            assert!(item.message.contains(limit), "{}", item.message);
        }
    }
}

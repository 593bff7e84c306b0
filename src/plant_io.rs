//! The plant's step interface: what the executive hands the coupled plant each step and what
//! it gets back. Fixed-size, `Copy`, allocation-free, so the step path never allocates and the
//! IPC messages ([`crate::ipc`]) can be filled by plain copies.
//!
//! Frames: see the crate documentation (`a` body frame, `G` inertial, z up).

use crate::parallel::Par;
use crate::timing::{Clock, MonotonicClock};

/// Most lifting surfaces a plant can report.
pub const MAX_SURFACES: usize = 4;
/// Most control surfaces (ailerons, flaps, elevators) a plant can take inputs for.
pub const MAX_CONTROLS: usize = 8;
/// Most beam nodes a plant can report.
pub const MAX_BEAM_NODES: usize = 128;

/// Shape of a gust field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum GustKind {
    /// No gust.
    #[default]
    None = 0,
    /// A uniform vertical gust of constant amplitude everywhere.
    Constant = 1,
    /// A "1 − cos" vertical gust travelling with the air: w(x) = A/2 (1 − cos(2π ξ / L)) for
    /// 0 ≤ ξ ≤ L, with ξ the distance the air has travelled past the gust front.
    OneMinusCosine = 2,
}

/// A gust command (vertical, along +z of G).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GustCommand {
    pub kind: GustKind,
    /// Peak vertical gust velocity, m/s.
    pub amplitude_m_s: f64,
    /// Gust length L, m (1 − cos only).
    pub length_m: f64,
    /// Inertial x position of the gust front at t = 0, m (1 − cos only): the front reaches
    /// a point at inertial x when the air has carried it there.
    pub front_x_m: f64,
}

/// Prescribed rigid-body motion of the body frame, as Eqs. (22)–(24) of the paper, given
/// as the instantaneous state so that a controller can drive it step by step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotionCommand {
    /// Plunge displacement h (along +z of G), m.
    pub plunge_m: f64,
    /// Plunge rate ḣ, m/s.
    pub plunge_rate_m_s: f64,
    /// Plunge acceleration ḧ, m/s².
    pub plunge_accel_m_s2: f64,
    /// Pitch angle added to the trim angle of attack, rad (nose up positive).
    pub pitch_rad: f64,
    /// Pitch rate, rad/s.
    pub pitch_rate_rad_s: f64,
    /// Pitch acceleration, rad/s².
    pub pitch_accel_rad_s2: f64,
}

/// Everything the plant takes each step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantInputs {
    /// Control-surface deflections, rad, in the order of [`PlantDescription::controls`]
    /// (trailing edge down positive). Entries past the plant's control count are ignored.
    pub control_deflection_rad: [f64; MAX_CONTROLS],
    /// The gust field.
    pub gust: GustCommand,
    /// Prescribed motion from the inputs; when `None`, the config's prescribed motion (or none).
    pub motion: Option<MotionCommand>,
}

/// Per-surface outputs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SurfaceOutputs {
    /// Lift coefficient (lift normal to the free stream over q∞ S).
    pub cl: f64,
    /// Induced drag coefficient.
    pub cd_induced: f64,
    /// Pitching moment coefficient about the surface's reference point, over q∞ S c.
    pub cm: f64,
    /// Lift, N.
    pub lift_n: f64,
    /// Displacement of the surface's tip (last beam node of its member) from the undeformed
    /// position, m, in the body frame a.
    pub tip_displacement_m: [f64; 3],
}

/// The body frame's motion at the end of the step, in G.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyState {
    pub position_m: [f64; 3],
    pub velocity_m_s: [f64; 3],
    /// Angle of attack of the body frame (trim plus pitch), rad.
    pub alpha_rad: f64,
    pub pitch_rate_rad_s: f64,
}

/// Wall-clock time spent in each stage of one step, ns (for the latency histograms).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StageTimes {
    pub aero_solve_ns: u64,
    pub wake_ns: u64,
    pub structure_ns: u64,
}

/// Everything the plant gives back each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantOutputs {
    /// Index of the step just completed (the first step is 1; 0 is the initial state).
    pub step: u64,
    /// Simulation time at the end of the step, s (`step * dt`).
    pub time_s: f64,
    pub body: BodyState,
    pub surface_count: usize,
    pub surfaces: [SurfaceOutputs; MAX_SURFACES],
    pub node_count: usize,
    /// Beam nodal displacements from the undeformed positions, m, body frame a.
    pub node_displacement_m: [[f64; 3]; MAX_BEAM_NODES],
    /// Beam nodal Cartesian rotation vectors (a → B), rad.
    pub node_rotation_rad: [[f64; 3]; MAX_BEAM_NODES],
    /// Wake rows currently kept, per surface.
    pub wake_rows: [u32; MAX_SURFACES],
    pub stage_times: StageTimes,
}

impl Default for PlantOutputs {
    fn default() -> Self {
        Self {
            step: 0,
            time_s: 0.0,
            body: BodyState::default(),
            surface_count: 0,
            surfaces: [SurfaceOutputs::default(); MAX_SURFACES],
            node_count: 0,
            node_displacement_m: [[0.0; 3]; MAX_BEAM_NODES],
            node_rotation_rad: [[0.0; 3]; MAX_BEAM_NODES],
            wake_rows: [0; MAX_SURFACES],
            stage_times: StageTimes::default(),
        }
    }
}

/// A named control surface and its limits.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlDescription {
    pub name: String,
    pub min_rad: f64,
    pub max_rad: f64,
}

/// What a plant is: its step, its surfaces, its controls and input limits.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantDescription {
    pub dt_s: f64,
    pub surfaces: Vec<String>,
    pub controls: Vec<ControlDescription>,
    pub node_count: usize,
    /// Largest accepted |gust amplitude|, m/s.
    pub max_gust_m_s: f64,
}

/// Where in the step a failure happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Geometry,
    AeroSolve,
    Wake,
    Loads,
    Structure,
}

/// An error raised inside the step: small, `Copy`, with data.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError {
    /// The structural Newton iterations did not converge.
    #[error(
        "structure did not converge in {iterations} Newton iterations (residual {residual:.3e})"
    )]
    StructureDiverged { iterations: u32, residual: f64 },
    /// A non-finite value appeared at a stage boundary.
    #[error("non-finite value after stage {stage:?}")]
    NonFinite { stage: Stage },
    /// The aerodynamic influence matrix could not be factorised.
    #[error("singular aerodynamic influence matrix")]
    AeroSingular,
}

/// What the runtime lends a plant for one step: the threads it may run on and the clock that
/// times its stages ([`StageTimes`]). The plant starts, places and reads no thread or clock of
/// its own.
pub struct StepContext<'a> {
    /// The calling thread alone, or with the runtime's second step thread ([`crate::parallel`]).
    pub par: Par<'a>,
    /// The clock the stage times are read from.
    pub clock: &'a dyn Clock,
}

impl<'a> StepContext<'a> {
    pub fn new(par: Par<'a>, clock: &'a dyn Clock) -> Self {
        Self { par, clock }
    }
}

impl Default for StepContext<'static> {
    /// The calling thread alone, stages timed on the monotonic clock.
    fn default() -> Self {
        Self {
            par: Par::seq(),
            clock: &MonotonicClock,
        }
    }
}

/// A plant the executive can step at a fixed `dt`.
pub trait Plant {
    fn description(&self) -> &PlantDescription;
    /// Writes the outputs of the current state without stepping (state 0 before the first
    /// step). The default leaves `outputs` as it is.
    fn initial_outputs(&self, outputs: &mut PlantOutputs) {
        let _ = outputs;
    }
    /// Threads the plant's configuration asks its step to run on: the runtime lends a team of
    /// that many through [`StepContext::par`] (its results do not depend on it). The default is
    /// one.
    fn threads(&self) -> usize {
        1
    }
    /// Advances one step on what `ctx` lends. Must not allocate, lock or do I/O.
    fn step(
        &mut self,
        inputs: &PlantInputs,
        outputs: &mut PlantOutputs,
        ctx: StepContext<'_>,
    ) -> Result<(), StepError>;
}

//! # aeroplant
//!
//! A real-time plant server for very flexible aircraft: a geometrically-exact composite beam
//! ([`structure`]) coupled to an unsteady vortex-lattice method with a shed, truncated and cut-off
//! wake ([`aero`]), stepped at a fixed rate ([`coupling`], [`executive`]) and served ([`server`]) to
//! controller processes over zero-copy iceoryx2 publish/subscribe ([`ipc`]), with every step timed
//! into latency histograms ([`timing`]).
//!
//! The physics follows Murua, Palacios and Graham, "Modeling of Nonlinear Flexible Aircraft Dynamics
//! Including Free-Wake Effects" (Imperial College London), called "the paper" throughout; equation
//! numbers in doc comments refer to it unless another source is named.
//!
//! ## Frames and sign conventions
//! - `G`: inertial (ground) frame, x forward along the flight path reversed (free stream flows
//!   towards +x), y to starboard, z up.
//! - `a`: body-attached frame of the aircraft, coincident with `G` at rest; moves with velocity
//!   `v_a` and angular rate `omega_a` (both in `a` components). All structural and aerodynamic
//!   geometry is held in `a` components.
//! - `B`: deformed local frame of a beam section; `b`: its undeformed counterpart.
//!   The beam's local x axis runs along the reference line.
//!
//! Units are SI throughout and appear in names (`airspeed_m_s`, `dt_s`).

pub mod aero;
pub mod bridge;
pub mod cli;
pub mod config;
pub mod coupling;
pub mod executive;
pub mod ipc;
pub mod monitor;
pub mod parallel;
pub mod plant_io;
pub mod plot;
pub mod rotation;
pub mod server;
pub mod structure;
pub mod timing;

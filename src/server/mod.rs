//! The plant server: the serve loop around any [`crate::plant_io::Plant`], its reports, its
//! built-in default settings and its iceoryx2 transport.
//!
//! - [`serve`]: [`serve_with_plant`], the whole server around a plant: thread placement and
//!   environment requests, ctrlc (SIGINT/SIGTERM) handling, iceoryx2 ports, the timer floors,
//!   the [`crate::executive`] and the reports. `aeroplant serve` calls it with the coupled plant
//!   from [`crate::coupling::build_plant`]; the IPC tests call it with their own test plant.
//! - [`report`]: the percentile table, the summary JSON, `overruns.csv` and the `.hgrm` files.
//! - [`calibrate`]: the start-up calibration (`server.calibrate`, `serve --calibrate`,
//!   `aeroplant calibrate`): the wake whose step fits in real time on this machine.
//! - [`defaults`]: the built-in default configuration (the HALE aircraft, real-time sized).
//! - [`link`]: [`crate::ipc::ServerPorts`] as the executive's [`crate::executive::Link`].

pub mod calibrate;
pub mod defaults;
pub mod link;
pub mod report;
pub mod serve;

pub use calibrate::{calibrate, Calibration, CalibrationOptions};
pub use defaults::{
    default_config, default_config_with_overrides, DEFAULT_OVERRIDES, HALE_AIRCRAFT_TOML,
};
pub use report::{overrun_csv, percentile_table, report_json, Floors};
pub use serve::{serve_with_plant, ServeOptions, ServeSummary};

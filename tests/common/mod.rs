//! Helpers shared by several test binaries (each includes this module with `mod common;`).

pub mod counting_alloc;

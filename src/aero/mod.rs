//! Aerodynamics: vectorised Biot–Savart kernels ([`simd`]) and the far-field treecode ([`treecode`]).
pub mod simd;
pub mod treecode;

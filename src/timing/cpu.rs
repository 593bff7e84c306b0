//! The CPU a measurement ran on: its model, nominal clock, SIMD width and FP64 peak, printed by
//! every bench beside its figures, so that figures from different machines are never read as
//! one machine's.

use std::fmt;

/// What `/proc/cpuinfo` and pulp's runtime dispatch say of this CPU.
#[derive(Debug, Clone, PartialEq)]
pub struct CpuInfo {
    /// `model name` (empty when the system does not tell).
    pub model: String,
    /// `cpu MHz` of the first CPU: the nominal clock on a virtual machine, MHz (0 if unknown).
    pub nominal_mhz: f64,
    pub avx2: bool,
    pub fma: bool,
    pub avx512f: bool,
    /// f64 lanes of the vector width pulp's runtime dispatch picked for the kernels (the crate
    /// enables pulp's x86-v4 level, so an AVX-512 CPU runs 8).
    pub f64_lanes: usize,
}

/// FMA ports per core assumed for the peak: two, as on Intel server cores since Skylake-SP and
/// on AMD's Zen cores.
pub const FMA_PORTS: f64 = 2.0;

impl CpuInfo {
    /// Reads `/proc/cpuinfo` and asks pulp which width it dispatches to.
    pub fn read() -> Self {
        let text = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let field = |name: &str| {
            text.lines()
                .find(|l| l.starts_with(name))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
                .unwrap_or_default()
        };
        let flags = field("flags");
        let has = |f: &str| flags.split_whitespace().any(|x| x == f);
        struct Lanes;
        impl pulp::WithSimd for Lanes {
            type Output = usize;
            fn with_simd<S: pulp::Simd>(self, _simd: S) -> usize {
                core::mem::size_of::<S::f64s>() / 8
            }
        }
        Self {
            model: field("model name"),
            nominal_mhz: field("cpu MHz").parse().unwrap_or(0.0),
            avx2: has("avx2"),
            fma: has("fma"),
            avx512f: has("avx512f"),
            f64_lanes: pulp::Arch::new().dispatch(Lanes),
        }
    }

    /// FP64 peak of one core at the dispatched width and the nominal clock, GFLOP/s:
    /// [`FMA_PORTS`] × lanes × 2 flops × clock. An upper bound of what a kernel can reach when
    /// the clock runs above nominal only briefly.
    pub fn peak_fp64_gflops(&self) -> f64 {
        self.nominal_mhz * 1e-3 * FMA_PORTS * self.f64_lanes as f64 * 2.0
    }

    /// The vector extension the kernels run on.
    pub fn simd_name(&self) -> &'static str {
        match self.f64_lanes {
            8 => "AVX-512",
            4 => "AVX2",
            2 => "SSE2/NEON",
            _ => "scalar",
        }
    }
}

impl fmt::Display for CpuInfo {
    /// One line: `CPU: <model>, <MHz> MHz nominal, <SIMD> (<lanes> f64 lanes), FP64 peak <G>
    /// GFLOP/s per core`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "CPU: {}, {:.0} MHz nominal, {} ({} f64 lanes; avx2 {}, fma {}, avx512f {}), FP64 peak {:.1} GFLOP/s per core",
            if self.model.is_empty() { "unknown" } else { &self.model },
            self.nominal_mhz,
            self.simd_name(),
            self.f64_lanes,
            self.avx2,
            self.fma,
            self.avx512f,
            self.peak_fp64_gflops()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peak_follows_the_width_and_the_clock() {
        let c = CpuInfo {
            model: "test".into(),
            nominal_mhz: 2450.0,
            avx2: true,
            fma: true,
            avx512f: false,
            f64_lanes: 4,
        };
        assert!((c.peak_fp64_gflops() - 39.2).abs() < 1e-9);
        assert_eq!(c.simd_name(), "AVX2");
        assert!(c.to_string().contains("AVX2 (4 f64 lanes"));
        let here = CpuInfo::read();
        assert!(here.f64_lanes >= 1);
    }
}

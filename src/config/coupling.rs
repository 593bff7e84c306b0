//! `[coupling]` section (placeholder until the coupling issue fills it in). Optional: absent means defaults.

use super::Violations;
use serde::Deserialize;

/// `[coupling]` as written.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawCoupling {}

/// Validated `[coupling]`.
#[derive(Debug, Clone, Default)]
pub struct CouplingConfig {}

pub fn validate(_raw: Option<&RawCoupling>, _path: &str, _v: &mut Violations) -> Option<CouplingConfig> {
    Some(CouplingConfig {})
}

//! `[aero]` section (placeholder until the aero issue fills it in).

use super::Violations;
use serde::Deserialize;

/// `[aero]` as written.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawAero {}

/// Validated `[aero]`.
#[derive(Debug, Clone, Default)]
pub struct AeroConfig {}

pub fn validate(_raw: &RawAero, _path: &str, _v: &mut Violations) -> Option<AeroConfig> {
    Some(AeroConfig {})
}

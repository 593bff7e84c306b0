//! `[structure]` section (placeholder until the structure issue fills it in).

use super::Violations;
use serde::Deserialize;

/// `[structure]` as written.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawStructure {}

/// Validated `[structure]`.
#[derive(Debug, Clone, Default)]
pub struct StructureConfig {}

pub fn validate(_raw: &RawStructure, _path: &str, _v: &mut Violations) -> Option<StructureConfig> {
    Some(StructureConfig {})
}

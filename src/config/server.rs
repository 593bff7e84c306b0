//! `[server]` section (placeholder until the server issue fills it in). Optional: absent means defaults.

use super::Violations;
use serde::Deserialize;

/// `[server]` as written.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawServer {}

/// Validated `[server]`.
#[derive(Debug, Clone, Default)]
pub struct ServerConfig {}

pub fn validate(
    _raw: Option<&RawServer>,
    _path: &str,
    _v: &mut Violations,
) -> Option<ServerConfig> {
    Some(ServerConfig {})
}

//! Configuration: TOML parsed into raw types that reject unknown keys, then validated into types
//! that cannot be built any other way.
//!
//! Every key is documented in `config/README.md` (units in key names). Physical parameters have no
//! silent defaults; numerical knobs do, and each default is documented beside its key.
//!
//! Validation collects every violation at once ([`Violations`]): a config error lists all of them,
//! each with its dotted key path, the bad value and the limit, e.g.
//! `flight.airspeed_m_s must be a positive number of metres per second (got -5)`.
//!
//! `--set KEY=VALUE` overrides ([`load_with_overrides`]) are applied to the parsed TOML table by
//! dotted path (array elements by index, `structure.members.0.name`) before validation, so an
//! override is validated exactly like the file.
//!
//! Sections: [`flight`] (flight condition), [`structure`] (beam members, masses, loads),
//! [`aero`] (lifting surfaces, wake, vortex core), [`coupling`] (time step, prescribed motion,
//! coupling iterations, trim and flutter settings), [`server`] (executive, IPC, overrun policy).

pub mod aero;
pub mod coupling;
pub mod flight;
pub(crate) mod geometry;
pub mod server;
pub mod structure;

use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// One violated rule of the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    /// Dotted path of the offending key, e.g. `structure.members.0.ei_flap_n_m2`.
    pub path: String,
    /// What is wrong, naming the value and the limit.
    pub message: String,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.path, self.message)
    }
}

/// Collector of every violation found while validating; validation never stops at the first.
#[derive(Debug, Default, Clone)]
pub struct Violations {
    items: Vec<Violation>,
}

impl Violations {
    pub fn new() -> Self {
        Self::default()
    }
    /// Records a violation at `path` (message should name the value and the limit).
    pub fn push(&mut self, path: impl Into<String>, message: impl Into<String>) {
        self.items.push(Violation {
            path: path.into(),
            message: message.into(),
        });
    }
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
    pub fn len(&self) -> usize {
        self.items.len()
    }
    pub fn items(&self) -> &[Violation] {
        &self.items
    }
    /// `value` must be finite and > 0. `unit` is spelt out in words ("metres per second").
    /// Returns whether the check passed. NaN fails.
    pub fn positive(&mut self, path: &str, value: f64, unit: &str) -> bool {
        let ok = value.is_finite() && value > 0.0;
        if !ok {
            self.push(
                path,
                format!("must be a positive number of {unit} (got {value})"),
            );
        }
        ok
    }
    /// `value` must be finite and >= 0. NaN fails.
    pub fn non_negative(&mut self, path: &str, value: f64, unit: &str) -> bool {
        let ok = value.is_finite() && value >= 0.0;
        if !ok {
            self.push(
                path,
                format!("must be a non-negative number of {unit} (got {value})"),
            );
        }
        ok
    }
    /// `value` must be finite.
    pub fn finite(&mut self, path: &str, value: f64, unit: &str) -> bool {
        let ok = value.is_finite();
        if !ok {
            self.push(
                path,
                format!("must be a finite number of {unit} (got {value})"),
            );
        }
        ok
    }
    /// `value` must be finite and within `[lo, hi]`.
    pub fn in_range(&mut self, path: &str, value: f64, lo: f64, hi: f64, unit: &str) -> bool {
        let ok = value.is_finite() && value >= lo && value <= hi;
        if !ok {
            self.push(
                path,
                format!("must be a number of {unit} between {lo} and {hi} (got {value})"),
            );
        }
        ok
    }
    /// Every component finite.
    pub fn finite_vec(&mut self, path: &str, value: &[f64], unit: &str) -> bool {
        let ok = value.iter().all(|x| x.is_finite());
        if !ok {
            self.push(
                path,
                format!("must hold finite numbers of {unit} (got {value:?})"),
            );
        }
        ok
    }
    /// An integer count within `[lo, hi]`.
    pub fn count_in(&mut self, path: &str, value: usize, lo: usize, hi: usize) -> bool {
        let ok = value >= lo && value <= hi;
        if !ok {
            self.push(
                path,
                format!("must be a whole number between {lo} and {hi} (got {value})"),
            );
        }
        ok
    }
}

impl fmt::Display for Violations {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.items.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "  - {v}")?;
        }
        Ok(())
    }
}

/// Errors of loading a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The TOML did not parse or did not match the schema (unknown key, wrong type); keeps the
    /// parser's line and column.
    #[error("{origin}:{line}:{column}: {message}")]
    Parse {
        origin: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// A `--set KEY=VALUE` override could not be applied.
    #[error("override `{key}`: {message}")]
    Override { key: String, message: String },
    /// The values broke one or more rules; every violation is listed.
    #[error("invalid configuration {origin} ({} violation(s)):\n{violations}", violations.len())]
    Invalid {
        origin: String,
        violations: Violations,
    },
}

/// The configuration file as written, before validation. Unknown keys are rejected.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    /// Free-form title of the case.
    pub title: Option<String>,
    pub flight: Option<flight::RawFlight>,
    pub structure: Option<structure::RawStructure>,
    pub aero: Option<aero::RawAero>,
    pub coupling: Option<coupling::RawCoupling>,
    pub server: Option<server::RawServer>,
}

/// A validated configuration. Only [`validate`] builds one.
#[derive(Debug, Clone)]
pub struct Config {
    pub title: String,
    pub flight: Option<flight::Flight>,
    pub structure: Option<structure::StructureConfig>,
    pub aero: Option<aero::AeroConfig>,
    pub coupling: coupling::CouplingConfig,
    pub server: server::ServerConfig,
    /// Where the configuration came from (file path or `built-in:NAME`), for messages.
    pub origin: String,
}

/// Validates every section, reporting every violation at once.
pub fn validate(raw: &RawConfig, origin: &str) -> Result<Config, ConfigError> {
    let mut v = Violations::new();
    let flight = raw
        .flight
        .as_ref()
        .and_then(|f| flight::validate(f, "flight", &mut v));
    let structure = raw
        .structure
        .as_ref()
        .and_then(|s| structure::validate(s, "structure", &mut v));
    let aero = raw
        .aero
        .as_ref()
        .and_then(|a| aero::validate(a, "aero", &mut v));
    let coupling = coupling::validate_with_airspeed(
        raw.coupling.as_ref(),
        "coupling",
        &mut v,
        flight.map(|f| f.airspeed_m_s),
    );
    let server = server::validate(raw.server.as_ref(), "server", &mut v);
    if let Some(a) = &aero {
        let limit = match a.max_memory_mib {
            Some(mib) => aero::MemoryLimit::Configured(mib * 1024.0 * 1024.0),
            None => machine_memory_bytes().map_or(aero::MemoryLimit::Unknown, |b| {
                aero::MemoryLimit::Machine(b as f64)
            }),
        };
        aero::check_memory(a, limit, "aero", &mut v);
    }
    if raw.aero.is_some() && raw.flight.is_none() {
        v.push(
            "flight",
            "is required when an [aero] section is present (missing)",
        );
    }
    if !v.is_empty() {
        return Err(ConfigError::Invalid {
            origin: origin.to_string(),
            violations: v,
        });
    }
    Ok(Config {
        title: raw.title.clone().unwrap_or_else(|| origin.to_string()),
        flight,
        structure,
        aero,
        coupling: coupling.expect("coupling validated without violations"),
        server: server.expect("server validated without violations"),
        origin: origin.to_string(),
    })
}

/// The memory this machine has available for a new lattice, bytes: `MemAvailable` of
/// `/proc/meminfo`, else its `MemTotal`; `None` where there is no such file. The default limit
/// of [`aero::check_memory`] (`aero.max_memory_mib` sets another).
pub fn machine_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let field = |name: &str| {
        text.lines().find_map(|l| {
            let rest = l.strip_prefix(name)?.strip_prefix(':')?;
            let kib: u64 = rest.trim().trim_end_matches("kB").trim().parse().ok()?;
            Some(kib.saturating_mul(1024))
        })
    };
    field("MemAvailable").or_else(|| field("MemTotal"))
}

fn parse_error(origin: &str, text: &str, err: &toml::de::Error) -> ConfigError {
    let (line, column) = match err.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map(|i| i + 1).unwrap_or(0) + 1;
            (line, column)
        }
        None => (0, 0),
    };
    ConfigError::Parse {
        origin: origin.to_string(),
        line,
        column,
        message: err.message().to_string(),
    }
}

/// Parses TOML text (no overrides) and validates it.
pub fn from_str(text: &str, origin: &str) -> Result<Config, ConfigError> {
    from_str_with_overrides(text, origin, &[])
}

/// Parses TOML text, applies `KEY=VALUE` overrides and validates.
pub fn from_str_with_overrides(
    text: &str,
    origin: &str,
    overrides: &[String],
) -> Result<Config, ConfigError> {
    // First parse straight into the schema, so that errors keep their line and column.
    let raw: RawConfig = toml::from_str(text).map_err(|e| parse_error(origin, text, &e))?;
    if overrides.is_empty() {
        return validate(&raw, origin);
    }
    let base: toml::Table = toml::from_str(text).map_err(|e| parse_error(origin, text, &e))?;
    let mut table = base.clone();
    for o in overrides {
        apply_override(&mut table, o)?;
    }
    let raw: RawConfig = RawConfig::deserialize(toml::Value::Table(table))
        .map_err(|e| schema_error(&base, overrides, &e))?;
    validate(&raw, origin)
}

/// The error of overrides that together break the schema, naming only the ones that break it:
/// each is applied alone to `base` and kept if that alone fails (the built-in default's own
/// overrides, applied before a user's, never do). When no single one fails, all are named.
fn schema_error(base: &toml::Table, overrides: &[String], all: &toml::de::Error) -> ConfigError {
    let bad: Vec<(String, String)> = overrides
        .iter()
        .filter_map(|o| {
            let mut t = base.clone();
            apply_override(&mut t, o).ok()?;
            RawConfig::deserialize(toml::Value::Table(t))
                .err()
                .map(|e| (o.clone(), e.message().to_string()))
        })
        .collect();
    if bad.is_empty() {
        return ConfigError::Override {
            key: overrides.join(" "),
            message: all.message().to_string(),
        };
    }
    let message = if bad.len() == 1 {
        bad[0].1.clone()
    } else {
        bad.iter()
            .map(|(o, m)| format!("`{o}`: {m}"))
            .collect::<Vec<_>>()
            .join("; ")
    };
    ConfigError::Override {
        key: bad
            .iter()
            .map(|(o, _)| o.as_str())
            .collect::<Vec<_>>()
            .join(" "),
        message,
    }
}

/// Reads, parses, overrides and validates a configuration file.
pub fn load_with_overrides(path: &Path, overrides: &[String]) -> Result<Config, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    from_str_with_overrides(&text, &path.display().to_string(), overrides)
}

/// Reads and validates a configuration file.
pub fn load(path: &Path) -> Result<Config, ConfigError> {
    load_with_overrides(path, &[])
}

/// Applies one `KEY=VALUE` override to a TOML table. `KEY` is a dotted path; numeric segments
/// index arrays. `VALUE` is parsed as a TOML value (`40`, `true`, `[1, 2, 3]`, `"text"`); a bare
/// word that is not TOML is taken as a string. The key must already exist or its parent table
/// must exist (new keys are then checked by the schema like any other).
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), ConfigError> {
    let (key, value_text) = assignment
        .split_once('=')
        .ok_or_else(|| ConfigError::Override {
            key: assignment.to_string(),
            message: "expected KEY=VALUE".to_string(),
        })?;
    let key = key.trim();
    let value = parse_override_value(value_text.trim());
    let segments: Vec<&str> = key.split('.').collect();
    if segments.iter().any(|s| s.is_empty()) {
        return Err(ConfigError::Override {
            key: key.to_string(),
            message: "empty path segment".to_string(),
        });
    }
    let mut root = toml::Value::Table(std::mem::take(table));
    let result = walk_and_set(&mut root, &segments, value, key);
    if let toml::Value::Table(t) = root {
        *table = t;
    }
    result
}

fn walk_and_set(
    root: &mut toml::Value,
    segments: &[&str],
    value: toml::Value,
    key: &str,
) -> Result<(), ConfigError> {
    let err = |message: String| ConfigError::Override {
        key: key.to_string(),
        message,
    };
    let mut current = root;
    for (i, seg) in segments.iter().enumerate() {
        let last = i + 1 == segments.len();
        match current {
            toml::Value::Table(t) => {
                if last {
                    t.insert((*seg).to_string(), value);
                    return Ok(());
                }
                if !t.contains_key(*seg) {
                    t.insert((*seg).to_string(), toml::Value::Table(toml::Table::new()));
                }
                current = t.get_mut(*seg).expect("inserted above");
            }
            toml::Value::Array(a) => {
                let idx: usize = seg.parse().map_err(|_| {
                    err(format!(
                        "`{seg}` indexes an array and must be a whole number"
                    ))
                })?;
                let len = a.len();
                let slot = a.get_mut(idx).ok_or_else(|| {
                    err(format!(
                        "index {idx} is out of range (the array has {len} elements)"
                    ))
                })?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                current = slot;
            }
            _ => {
                return Err(err(format!(
                    "`{}` is a value, not a table or array",
                    segments[..i].join(".")
                )))
            }
        }
    }
    Ok(())
}

fn parse_override_value(text: &str) -> toml::Value {
    let probe = format!("v = {text}");
    match toml::from_str::<toml::Table>(&probe) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or(toml::Value::String(text.to_string())),
        Err(_) => toml::Value::String(text.to_string()),
    }
}

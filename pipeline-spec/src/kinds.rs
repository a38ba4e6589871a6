//! What the pipeline needs to know of a node kind: its ports and how to check its config.

use bus_types::TopicType;
use serde::{de::DeserializeOwned, Serialize};

/// Where a node sits in the graph; shutdown stops sources first and sinks last.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeRole {
    Source,
    Transform,
    Sink,
}

/// A named, typed port.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PortDescriptor {
    pub name: &'static str,
    pub ty: TopicType,
    /// Whether an input must be wired (outputs ignore this).
    pub required: bool,
}

/// A config value the kind's config type refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigIssue {
    /// Path inside the config table (`["backend"]`); empty for the table itself.
    pub path: Vec<String>,
    pub message: String,
}

/// Everything the validator knows of one node kind.
#[derive(Debug, Clone, Copy)]
pub struct NodeKindDescriptor {
    /// The `kind` written in pipeline files (`frame-transformer`).
    pub kind: &'static str,
    /// The executable the launcher spawns (`mpf-frame-transformer`).
    pub binary: &'static str,
    pub role: NodeRole,
    /// One line for `mpf kinds` and error messages.
    pub summary: &'static str,
    pub inputs: &'static [PortDescriptor],
    /// Whether any input name and type is accepted (loggers); `*` is then allowed.
    pub accepts_any_input: bool,
    pub outputs: &'static [PortDescriptor],
    /// Validates a `config` table and returns it as JSON with defaults filled in.
    pub validate_config: fn(&toml::Value) -> Result<serde_json::Value, ConfigIssue>,
}

/// Validates `value` as config type `T` and returns it re-serialised as JSON (defaults filled).
///
/// The issue's path names the offending field, so the caller can point at its line.
pub fn validate_config_as<T: DeserializeOwned + Serialize>(
    value: &toml::Value,
) -> Result<serde_json::Value, ConfigIssue> {
    let parsed: T = serde_path_to_error::deserialize(value.clone()).map_err(|e| {
        let mut path: Vec<String> = e
            .path()
            .iter()
            .filter_map(|seg| match seg {
                serde_path_to_error::Segment::Map { key } => Some(key.clone()),
                serde_path_to_error::Segment::Seq { index } => Some(index.to_string()),
                serde_path_to_error::Segment::Enum { variant } => Some(variant.clone()),
                serde_path_to_error::Segment::Unknown => None,
            })
            .collect();
        let message = e.inner().to_string();
        // serde names an unknown field only in its message; point at that key.
        if let Some(rest) = message.strip_prefix("unknown field `") {
            if let Some(end) = rest.find('`') {
                let key = rest[..end].to_string();
                if path.last() != Some(&key) {
                    path.push(key);
                }
            }
        }
        ConfigIssue { path, message }
    })?;
    serde_json::to_value(&parsed).map_err(|e| ConfigIssue { path: Vec::new(), message: e.to_string() })
}

/// Numbers a config holds, checked against the ranges that make sense: a value that parses but
/// would silently ruin a run (a negative age, a probability of 7, NaN) is an error at `mpf check`.
pub trait CheckRanges {
    fn check_ranges(&self) -> Result<(), ConfigIssue>;
}

/// [`validate_config_as`], then the type's [`CheckRanges`].
pub fn validate_checked_config_as<T: DeserializeOwned + Serialize + CheckRanges>(
    value: &toml::Value,
) -> Result<serde_json::Value, ConfigIssue> {
    let json = validate_config_as::<T>(value)?;
    // The typed value straight from TOML: JSON has no NaN, which is what must be caught here.
    let parsed: T =
        value.clone().try_into().map_err(|e: toml::de::Error| ConfigIssue { path: vec![], message: e.to_string() })?;
    parsed.check_ranges()?;
    Ok(json)
}

/// `value` at `path` (dot-separated keys) must lie in `[min, max]`; NaN lies in no range.
pub fn check_range(path: &str, value: f64, min: f64, max: f64) -> Result<(), ConfigIssue> {
    if value >= min && value <= max {
        return Ok(());
    }
    let bound = |v: f64| if v.is_infinite() { "any".to_string() } else { v.to_string() };
    Err(ConfigIssue {
        path: path.split('.').map(String::from).collect(),
        message: format!("{value} is out of range: expected {} to {}", bound(min), bound(max)),
    })
}

/// A config validator for one variant of a tagged config.
pub type VariantValidator = fn(&toml::Value) -> Result<serde_json::Value, ConfigIssue>;

/// Validates a config whose field `tag` picks a variant (`backend = "replay"`), each variant
/// validated by its own function, so errors keep the path of the offending field (serde's
/// internally tagged enums lose it).
pub fn validate_tagged_config(
    value: &toml::Value,
    tag: &str,
    variants: &[(&str, VariantValidator)],
) -> Result<serde_json::Value, ConfigIssue> {
    let names: Vec<&str> = variants.iter().map(|(n, _)| *n).collect();
    let mut table = value
        .as_table()
        .cloned()
        .ok_or_else(|| ConfigIssue { path: vec![], message: "config must be a table".into() })?;
    let chosen = match table.remove(tag) {
        None => {
            return Err(ConfigIssue {
                path: vec![],
                message: format!("missing field `{tag}`, expected one of: {}", names.join(", ")),
            })
        }
        Some(toml::Value::String(s)) => s,
        Some(other) => {
            return Err(ConfigIssue {
                path: vec![tag.into()],
                message: format!("`{tag}` must be a string, found {}", other.type_str()),
            })
        }
    };
    let Some((_, validate)) = variants.iter().find(|(n, _)| *n == chosen) else {
        return Err(ConfigIssue {
            path: vec![tag.into()],
            message: format!("unknown variant `{chosen}`, expected one of: {}", names.join(", ")),
        });
    };
    let mut json = validate(&toml::Value::Table(table))?;
    if let Some(object) = json.as_object_mut() {
        object.insert(tag.to_string(), serde_json::Value::String(chosen));
    }
    Ok(json)
}

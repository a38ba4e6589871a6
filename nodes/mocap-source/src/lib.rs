//! The mocap-source node: motion-capture frames onto the bus.
//!
//! Backends are chosen by `config.backend`; this crate has `replay` (an MCAP recording). The
//! replay keeps one clock for the whole recording, keyed on capture time: frame `i` is due at
//! `start + (capture_i - capture_first) / speed`, so rate proportions survive any speed.

mod replay;

pub use replay::{load_frames, ReplayConfig, ReplaySchedule};

use bus_types::TopicType;
use pipeline_spec::{validate_config_as, validate_tagged_config, ConfigIssue, NodeKindDescriptor, NodeRole, PortDescriptor, TomlValue};
use serde::{Deserialize, Serialize};

/// `[nodes.<id>.config]` of a mocap-source: `backend = "replay"` and that backend's fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "kebab-case")]
pub enum Config {
    /// Replays the mocap frames of an MCAP recording.
    Replay(ReplayConfig),
}

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "mocap-source",
    binary: "mpf-mocap-source",
    role: NodeRole::Source,
    summary: "motion-capture frames from a recording (backend = \"replay\")",
    inputs: &[],
    accepts_any_input: false,
    outputs: &[PortDescriptor { name: "mocap", ty: TopicType::MocapFrame, required: false }],
    validate_config: validate,
};

fn validate(value: &TomlValue) -> Result<serde_json::Value, ConfigIssue> {
    validate_tagged_config(value, "backend", &[("replay", validate_config_as::<ReplayConfig>)])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn validate(text: &str) -> Result<serde_json::Value, pipeline_spec::ConfigIssue> {
        (DESCRIPTOR.validate_config)(&toml::from_str::<toml::Value>(text).unwrap())
    }

    #[test]
    fn replay_config_defaults_and_errors() {
        let ok = validate("backend = \"replay\"\nfile = \"a.mcap\"").unwrap();
        assert_eq!(ok["speed"], 1.0);
        assert_eq!(ok["loop"], false);
        let unknown = validate("backend = \"replay\"\nfile = \"a.mcap\"\nsped = 2.0").unwrap_err();
        assert_eq!(unknown.path.last().map(String::as_str), Some("sped"), "{unknown:?}");
        let bad_backend = validate("backend = \"tape\"").unwrap_err();
        assert!(bad_backend.message.contains("unknown variant `tape`"), "{bad_backend:?}");
        let missing = validate("backend = \"replay\"").unwrap_err();
        assert!(missing.message.contains("missing field `file`"), "{missing:?}");
    }
}

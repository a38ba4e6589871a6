//! The mocap-source node: motion-capture frames (and trial annotations) onto the bus.
//!
//! Backends are chosen by `config.backend`: `replay` (an MCAP recording) and `synthetic` (the
//! synthetic rig, live) feed one [`Schedule`] keyed on capture time; `natnet` (OptiTrack Motive,
//! or `natnet-sim`) publishes live frames as they arrive.

mod feed;
mod natnet;
mod replay;
mod schedule;
mod synthetic;

pub use feed::{Feed, FeedConfig, OpenFeed, Pace};
pub use natnet::{NatNetConfig, NatNetSource};
pub use replay::{load_recording, LoadedRecording, ReplayConfig};
pub use schedule::{Pacing, Schedule, SourceItem, FAST_BATCH};
pub use synthetic::{trial_items, SyntheticConfig};

use bus_types::{MocapFrame, TrialAnnotation};
use pipeline_spec::{
    validate_config_as, validate_tagged_config, ConfigIssue, NodeKindDescriptor, NodeRole, OptOut, Out, TomlValue,
};
use serde::{Deserialize, Serialize};

/// `[nodes.<id>.config]` of a mocap-source: `backend = "..."` and that backend's fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "kebab-case")]
pub enum Config {
    /// Replays the mocap frames of an MCAP recording.
    Replay(ReplayConfig),
    /// Streams the synthetic rig.
    Synthetic(SyntheticConfig),
    /// Receives OptiTrack Motive's NatNet stream.
    Natnet(NatNetConfig),
}

/// The ports, declared once: the descriptor lists them and `main` opens them.
pub const MOCAP: Out<MocapFrame> = Out::new("mocap");
pub const TRIALS: OptOut<TrialAnnotation> = OptOut::new("trials");

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "mocap-source",
    binary: "mpf-mocap-source",
    role: NodeRole::Source,
    summary: "motion-capture frames and trial annotations (backend = \"replay\" | \"synthetic\" | \"natnet\")",
    inputs: &[],
    accepts_any_input: false,
    outputs: &[MOCAP.descriptor(), TRIALS.descriptor()],
    validate_config: validate,
};

impl pipeline_spec::CheckRanges for ReplayConfig {
    fn check_ranges(&self) -> Result<(), ConfigIssue> {
        // Negative or huge speeds released frames in bursts that overwrote most of them.
        pipeline_spec::check_range("speed", self.speed, 0.0, 1000.0)?;
        pipeline_spec::check_range("start_offset_s", self.start_offset_s, 0.0, 1e9)
    }
}

impl pipeline_spec::CheckRanges for SyntheticConfig {
    fn check_ranges(&self) -> Result<(), ConfigIssue> {
        pipeline_spec::check_range("speed", self.speed, 0.0, 1000.0)?;
        pipeline_spec::check_range("rate_hz", self.rate_hz, 1.0, 2000.0)
    }
}

fn validate_synthetic(value: &TomlValue) -> Result<serde_json::Value, ConfigIssue> {
    let json = pipeline_spec::validate_checked_config_as::<SyntheticConfig>(value)?;
    let config: SyntheticConfig =
        serde_json::from_value(json.clone()).map_err(|e| ConfigIssue { path: vec![], message: e.to_string() })?;
    config.check().map_err(|e| ConfigIssue { path: vec![], message: e.to_string() })?;
    Ok(json)
}

fn validate_natnet(value: &TomlValue) -> Result<serde_json::Value, ConfigIssue> {
    let json = validate_config_as::<NatNetConfig>(value)?;
    let config: NatNetConfig =
        serde_json::from_value(json.clone()).map_err(|e| ConfigIssue { path: vec![], message: e.to_string() })?;
    config.check().map_err(|e| ConfigIssue { path: vec![], message: e.to_string() })?;
    Ok(json)
}

/// Checks a `feed = { backend = ... }` table of a replay or rig feed.
pub fn validate_feed(value: &TomlValue) -> Result<serde_json::Value, ConfigIssue> {
    validate_tagged_config(
        value,
        "backend",
        &[("replay", pipeline_spec::validate_checked_config_as::<ReplayConfig>), ("synthetic", validate_synthetic)],
    )
}

fn validate(value: &TomlValue) -> Result<serde_json::Value, ConfigIssue> {
    validate_tagged_config(
        value,
        "backend",
        &[
            ("replay", pipeline_spec::validate_checked_config_as::<ReplayConfig>),
            ("synthetic", validate_synthetic),
            ("natnet", validate_natnet),
        ],
    )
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
        let parsed: Config = serde_json::from_value(ok).unwrap();
        assert!(matches!(parsed, Config::Replay(_)));
        let unknown = validate("backend = \"replay\"\nfile = \"a.mcap\"\nsped = 2.0").unwrap_err();
        assert_eq!(unknown.path.last().map(String::as_str), Some("sped"), "{unknown:?}");
        let bad_backend = validate("backend = \"tape\"").unwrap_err();
        assert!(bad_backend.message.contains("unknown variant `tape`"), "{bad_backend:?}");
        let missing = validate("backend = \"replay\"").unwrap_err();
        assert!(missing.message.contains("missing field `file`"), "{missing:?}");
        for (text, key) in [
            ("speed = -1.0", "speed"),
            ("speed = nan", "speed"),
            ("speed = 5000.0", "speed"),
            ("start_offset_s = -3.0", "start_offset_s"),
        ] {
            let issue = validate(&format!("backend = \"replay\"\nfile = \"a.mcap\"\n{text}")).unwrap_err();
            assert_eq!(issue.path.last().map(String::as_str), Some(key), "{text}: {issue:?}");
        }
        let issue = validate("backend = \"synthetic\"\nspeed = -2.0").unwrap_err();
        assert_eq!(issue.path.last().map(String::as_str), Some("speed"), "{issue:?}");
    }

    #[test]
    fn natnet_config_defaults_and_errors() {
        let ok = validate("backend = \"natnet\"\nbodies = { hand = \"RightHand\", object = \"Mug\" }").unwrap();
        let Config::Natnet(c) = serde_json::from_value::<Config>(ok).unwrap() else { panic!() };
        assert_eq!((c.command_port, c.transport), (1510, natnet_link::Transport::Multicast));
        assert_eq!(c.up_axis, natnet_link::UpAxis::Y);
        let none = validate("backend = \"natnet\"\nbodies = {}").unwrap_err();
        assert!(none.message.contains("names no rigid body"), "{none:?}");
        let bad_ip =
            validate("backend = \"natnet\"\nserver = \"motive.local\"\nbodies = { hand = \"H\" }").unwrap_err();
        assert_eq!(bad_ip.path.last().map(String::as_str), Some("server"), "{bad_ip:?}");
        let old = validate("backend = \"natnet\"\nbitstream = \"2.10\"\nbodies = { hand = \"H\" }").unwrap_err();
        assert!(old.message.contains("not supported"), "{old:?}");
    }

    #[test]
    fn synthetic_config_is_checked_against_the_catalogue() {
        let ok = validate("backend = \"synthetic\"\nobjects = [\"mug\"]\ntrials = 3").unwrap();
        assert!(matches!(serde_json::from_value::<Config>(ok).unwrap(), Config::Synthetic(_)));
        let bad = validate("backend = \"synthetic\"\nobjects = [\"teapot\"]").unwrap_err();
        assert!(bad.message.contains("unknown object `teapot`"), "{bad:?}");
    }
}

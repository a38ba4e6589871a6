//! The natnet-sim node: a simulated Motive server. It streams a feed (a recording, or the
//! synthetic rig) as NatNet frames, answering connect and model-definition requests like
//! Motive, so the live path (`mocap-source` with `backend = "natnet"`) runs without hardware.
//! Trial annotations of the feed, which Motive does not carry, go on the bus (`trials`), as an
//! experiment-control application would publish them.

use bus_types::MocapFrame;
use mpf_mocap_source::FeedConfig;
use natnet_link::server::{rigid_body_model, SimServerConfig};
use natnet_link::{Transport, UpAxis};
use pipeline_spec::{ConfigIssue, NodeKindDescriptor, NodeRole, TomlValue};
use serde::{Deserialize, Serialize};
use std::net::Ipv4Addr;
use std::time::Duration;

/// `[nodes.<id>.config]` of a natnet-sim.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// What to stream: `{ backend = "replay", file = "..." }` or `{ backend = "synthetic", ... }`.
    pub feed: FeedConfig,
    /// NatNet bitstream version served: 3.0, 3.1, 4.0 or 4.1.
    #[serde(default = "version")]
    pub version: String,
    #[serde(default)]
    pub transport: Transport,
    /// The address the server binds (Motive's "Local Interface").
    #[serde(default = "localhost")]
    pub interface: Ipv4Addr,
    #[serde(default = "command_port")]
    pub command_port: u16,
    #[serde(default = "data_port")]
    pub data_port: u16,
    #[serde(default = "group")]
    pub multicast_group: Ipv4Addr,
    /// Up-axis of the streamed world (Motive's default is `y`).
    #[serde(default)]
    pub up_axis: UpAxis,
    /// Hold the stream until a client has connected, so none of it is lost.
    #[serde(default = "yes")]
    pub wait_for_client: bool,
    /// A unicast client without keep-alives for this long is dropped, as Motive does.
    #[serde(default = "client_timeout")]
    pub client_timeout_s: f64,
}

fn version() -> String {
    "4.1".into()
}
fn localhost() -> Ipv4Addr {
    Ipv4Addr::LOCALHOST
}
fn command_port() -> u16 {
    natnet_link::DEFAULT_COMMAND_PORT
}
fn data_port() -> u16 {
    natnet_link::DEFAULT_DATA_PORT
}
fn group() -> Ipv4Addr {
    natnet_link::DEFAULT_MULTICAST_GROUP
}
fn yes() -> bool {
    true
}
fn client_timeout() -> f64 {
    5.0
}

/// A simulator setting it cannot serve.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SimConfigError {
    #[error(transparent)]
    Version(#[from] natnet_link::wire::VersionError),
    #[error("natnet-sim serves 3.0, 3.1, 4.0 or 4.1, not {0}")]
    NotServed(String),
    #[error("`client_timeout_s` must be a positive number of seconds")]
    ClientTimeout,
}

impl Config {
    /// The server settings.
    pub fn server_config(&self) -> Result<SimServerConfig, SimConfigError> {
        let version = natnet_link::wire::parse_version(&self.version)?;
        if natnet_link::wire::layout_for(version)? != version {
            return Err(SimConfigError::NotServed(self.version.clone()));
        }
        if !(self.client_timeout_s.is_finite() && self.client_timeout_s > 0.0) {
            return Err(SimConfigError::ClientTimeout);
        }
        Ok(SimServerConfig {
            version,
            interface: self.interface,
            command_port: self.command_port,
            transport: self.transport,
            multicast_group: self.multicast_group,
            data_port: self.data_port,
            up_axis: self.up_axis,
            ticks_per_s: 10_000_000,
            client_timeout: Duration::from_secs_f64(self.client_timeout_s),
        })
    }
}

/// Model definitions naming the bodies of a frame by their streaming ids.
pub fn model_for(frame: &MocapFrame) -> natnet_link::natnet::ModelDef {
    let bodies: Vec<(String, i32)> = frame.bodies().iter().map(|b| (b.name.as_string(), b.id as i32)).collect();
    rigid_body_model(&bodies)
}

fn validate(value: &TomlValue) -> Result<serde_json::Value, ConfigIssue> {
    let mut json = pipeline_spec::validate_config_as::<Config>(value)?;
    if let Some(feed) = value.get("feed") {
        let checked = mpf_mocap_source::validate_feed(feed).map_err(|mut issue| {
            issue.path.insert(0, "feed".into());
            issue
        })?;
        json["feed"] = checked;
    }
    let config: Config =
        serde_json::from_value(json.clone()).map_err(|e| ConfigIssue { path: vec![], message: e.to_string() })?;
    config.server_config().map_err(|e| ConfigIssue { path: vec![], message: e.to_string() })?;
    Ok(json)
}

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "natnet-sim",
    binary: "mpf-natnet-sim",
    role: NodeRole::Source,
    summary: "a simulated OptiTrack Motive server: a recording or the synthetic rig as NatNet datagrams",
    inputs: &[],
    accepts_any_input: false,
    // The same `trials` output as the mocap source (its main forwards them the same way).
    outputs: &[mpf_mocap_source::TRIALS.descriptor()],
    validate_config: validate,
};

#[cfg(test)]
mod tests {
    use super::*;

    fn validate(text: &str) -> Result<serde_json::Value, ConfigIssue> {
        (DESCRIPTOR.validate_config)(&toml::from_str::<toml::Value>(text).unwrap())
    }

    #[test]
    fn config_defaults_and_errors() {
        let ok = validate("feed = { backend = \"replay\", file = \"a.mcap\" }").unwrap();
        let config: Config = serde_json::from_value(ok).unwrap();
        assert_eq!(config.server_config().unwrap().version, natnet_link::natnet::Version::V4_1);
        assert!(config.wait_for_client);
        let bad_feed = validate("feed = { backend = \"replay\", file = \"a.mcap\", sped = 2 }").unwrap_err();
        assert_eq!(bad_feed.path, vec!["feed".to_string(), "sped".to_string()], "{bad_feed:?}");
        let bad_version =
            validate("version = \"4.3\"\nfeed = { backend = \"replay\", file = \"a.mcap\" }").unwrap_err();
        assert!(bad_version.message.contains("not 4.3"), "{bad_version:?}");
    }
}

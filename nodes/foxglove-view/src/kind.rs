//! The kind as a pipeline file names it: its config and descriptor, without the SDK's server
//! (so `mpf`'s registry knows it without building tokio and the WebSocket stack).

use pipeline_spec::{validate_config_as, NodeKindDescriptor, NodeRole};
use serde::{Deserialize, Serialize};

/// `[nodes.<id>.config]` of a live view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Address to serve on (`0.0.0.0` to let other machines connect).
    pub host: String,
    /// Port (Foxglove's default 8765). When it is taken (another run), the next free one of
    /// the following 15 is used, and the run says which.
    pub port: u16,
    /// Also serve the Foxglove views (`/tf`, poses, the predicted grasp marker).
    pub views: bool,
    /// Frame name of object-frame poses in the views.
    pub object_frame: String,
}

impl Default for Config {
    fn default() -> Self {
        Self { host: "127.0.0.1".into(), port: 8765, views: true, object_frame: "object".into() }
    }
}

/// Ports tried after the configured one when it is taken.
pub const PORT_SEARCH: u16 = 15;

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "foxglove-view",
    binary: "mpf-foxglove-view",
    role: NodeRole::Sink,
    summary: "serves its inputs (any; `*` for every topic) and their 3D views live to the Foxglove app (WebSocket)",
    inputs: &[],
    accepts_any_input: true,
    outputs: &[],
    validate_config: validate_config_as::<Config>,
};

//! The validated pipeline: plain data with public fields, what the launcher consumes.

use bus_types::TopicType;
use std::path::PathBuf;

/// A validated pipeline graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Pipeline {
    /// `[pipeline] name`, or the file stem.
    pub name: String,
    /// Every file the pipeline was assembled from, the top file first.
    pub files: Vec<PathBuf>,
    pub bus: BusSettings,
    /// Nodes in dependency order: every node after all the nodes it reads from.
    pub nodes: Vec<NodeDecl>,
    /// Every topic (one per node output), sorted by name.
    pub topics: Vec<Topic>,
    /// `[hosts]`: the machines the graph is placed on (empty: one machine).
    pub hosts: Vec<Host>,
}

/// `[hosts.<name>] zenoh = "tcp/10.0.0.1:7447"`: a machine of a graph placed on several, and
/// where its link listens for the others.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Host {
    pub name: String,
    /// Zenoh endpoints this host's link listens on; the other hosts connect to them.
    pub zenoh: Vec<String>,
    /// Topics written here that its link offers on Zenoh even when no other host reads them
    /// (`serve = ["infer.prediction"]`), for subscribers outside the graph (Python, a robot).
    pub serve: Vec<String>,
}

impl Pipeline {
    /// The node with id `id`.
    pub fn node(&self, id: &str) -> Option<&NodeDecl> {
        self.nodes.iter().find(|n| n.id == id)
    }

    /// The topic named `name` (`node.output`).
    pub fn topic(&self, name: &str) -> Option<&Topic> {
        self.topics.iter().find(|t| t.name == name)
    }
}

/// `[bus]`: how services are sized. Every field has a default.
#[derive(Debug, Clone, PartialEq)]
pub struct BusSettings {
    /// Samples a subscriber can queue before the oldest is overwritten (`buffer_size`, 1024).
    pub buffer_size: usize,
    /// Past samples a late subscriber receives on connect (`history`, 1: the latest pose).
    pub history: usize,
    /// Subscriber slots reserved on every topic for loggers and controllers attached later
    /// (`spare_subscribers`, 4).
    pub spare_subscribers: usize,
    /// Node processes attachable beyond the pipeline's own (`spare_nodes`, 8).
    pub spare_nodes: usize,
    /// Lock-step (`lockstep`, false): a replay source releases its next item only when every
    /// node has taken and processed everything sent so far, so a recording gives the same
    /// outputs run after run, as fast as the graph goes.
    pub lockstep: bool,
    /// `transport` ("iceoryx2"): "unix-sockets" swaps the bus for Unix datagram sockets, the
    /// baseline the benchmarks compare it with (no history, no attach).
    pub unix_sockets: bool,
    /// Backpressure (`backpressure`): a publisher whose reader's buffer is full waits for it
    /// (up to 5 s per sample) instead of overwriting its oldest sample, so a replay faster than
    /// real time loses nothing. `None` when the file does not say: `mpf run` then turns it on
    /// for a replay at `speed = 0` that is not lock-stepped.
    pub backpressure: Option<bool>,
}

impl Default for BusSettings {
    fn default() -> Self {
        Self {
            buffer_size: 1024,
            history: 1,
            spare_subscribers: 4,
            spare_nodes: 8,
            lockstep: false,
            unix_sockets: false,
            backpressure: None,
        }
    }
}

/// When a node that exited is started again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RestartWhen {
    Never,
    OnFailure,
    Always,
}

/// `restart = { policy = "on-failure", max_restarts = 5, backoff_ms = 100, window_s = 600 }`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RestartPolicy {
    pub when: RestartWhen,
    /// Restarts allowed within any `window_s` before the node counts as failed for good.
    pub max_restarts: u32,
    /// Wait before the first restart; doubled after each one in the window (capped at 10 s).
    pub backoff_ms: u64,
    /// The window (s) the budget counts restarts in: five crashes hours apart do not end a
    /// session, five in a minute do.
    pub window_s: u64,
}

impl Default for RestartPolicy {
    fn default() -> Self {
        Self { when: RestartWhen::OnFailure, max_restarts: 5, backoff_ms: 100, window_s: 600 }
    }
}

/// Where an input's samples come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum InputSource {
    /// One topic, written `node.output` in the file.
    Topic(String),
    /// `*`: every topic of the pipeline (loggers).
    Wildcard,
}

/// One input of a node after validation.
#[derive(Debug, Clone, PartialEq)]
pub struct InputDecl {
    /// The input's name (the key in `inputs`).
    pub name: String,
    pub source: InputSource,
    /// The topics it resolves to (one, or all of them for a wildcard).
    pub topics: Vec<String>,
}

/// One node after validation.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeDecl {
    pub id: String,
    pub kind: String,
    /// The executable the launcher spawns.
    pub binary: String,
    pub inputs: Vec<InputDecl>,
    /// Output names (topics are `id.output`).
    pub outputs: Vec<String>,
    /// The node's config, validated by its kind and defaults filled in.
    pub config: serde_json::Value,
    pub restart: RestartPolicy,
    /// Whether the pipeline fails when this node fails for good (`required`, true).
    pub required: bool,
    /// How long the node may take to drain and exit after SIGTERM (`shutdown_grace_ms`, 3000).
    pub shutdown_grace_ms: u64,
    /// Real-time treatment (`realtime = { .. }`); the default asks for nothing.
    pub realtime: crate::Realtime,
    /// The host it runs on (`host = "..."`, default the first of `[hosts]`); `None` without hosts.
    pub host: Option<String>,
}

/// One topic: a node output and everyone reading it.
#[derive(Debug, Clone, PartialEq)]
pub struct Topic {
    /// `node.output`.
    pub name: String,
    pub ty: TopicType,
    pub publisher: String,
    /// `(node id, input name)` of every subscriber in the pipeline.
    pub subscribers: Vec<(String, String)>,
}

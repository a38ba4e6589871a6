//! What the launcher hands a node process: written as JSON, passed as `--spec FILE`.

use bus_types::TopicType;
use serde::{Deserialize, Serialize};

/// A topic and the type it carries.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TopicRef {
    /// `node.output`.
    pub name: String,
    /// Written as the short type name (`MocapFrame`).
    #[serde(rename = "type")]
    pub ty: TopicType,
}

/// One named input: the topic(s) it reads and how many samples it may queue.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputSpec {
    pub name: String,
    pub topics: Vec<TopicRef>,
    pub buffer_size: usize,
}

/// One named output and its topic.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutputSpec {
    pub name: String,
    pub topic: TopicRef,
}

/// How samples travel between this run's nodes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// iceoryx2 zero-copy shared memory (the product).
    #[default]
    Iceoryx2,
    /// Unix datagram sockets, one per reader: the baseline the benchmarks compare the bus with.
    /// No history, no attach.
    UnixSockets,
}

/// Everything a node process needs to join its pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeSpec {
    /// The pipeline run this node belongs to.
    pub run_id: String,
    /// The node's id in the pipeline.
    pub node_id: String,
    pub kind: String,
    /// iceoryx2 prefix of the run's domain.
    pub bus_prefix: String,
    /// iceoryx2 root path of the run's domain.
    pub bus_root: String,
    pub inputs: Vec<InputSpec>,
    pub outputs: Vec<OutputSpec>,
    /// The node's config as validated by its kind (defaults filled in).
    pub config: serde_json::Value,
    /// The files this node writes for its launcher, named by the launcher's run layout; absent
    /// for a node started by hand or attached as a reader.
    #[serde(default)]
    pub files: Option<NodeFiles>,
    /// Every node of the launch with its kind and config (`{id: {kind, config}}`), so a logger
    /// can record the seeds and parameters a run used.
    #[serde(default)]
    pub pipeline: serde_json::Value,
    /// Set in lock-step runs (`[bus] lockstep = true`).
    #[serde(default)]
    pub lockstep: Option<crate::lockstep::LockstepSpec>,
    /// Started by `mpf attach` into a running pipeline: it joined mid-stream, so what came
    /// before it is not its loss.
    #[serde(default)]
    pub attached: bool,
    #[serde(default)]
    pub transport: Transport,
    /// With `unix-sockets`: for each output topic, the reader sockets to send to.
    #[serde(default)]
    pub socket_peers: std::collections::BTreeMap<String, Vec<String>>,
    /// The node's `realtime` table; the launcher applied its CPU set and scheduling, the node
    /// applies the memory lock and the wait strategy.
    #[serde(default)]
    pub realtime: pipeline_spec::Realtime,
    /// `[bus] backpressure`: this node's publishers wait for a full reader.
    #[serde(default)]
    pub backpressure: bool,
}

/// Where a node started by a launcher writes what the launcher or a program reads: paths the
/// launcher chose (`launcher::RunLayout`), so no node derives one from another.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct NodeFiles {
    /// Written once every port is open, so the launcher starts upstream nodes only when their
    /// readers are listening (no sample lost at start-up).
    pub ready: String,
    /// The node's summary for `mpf run` to print at exit (`<node>.md`).
    pub summaries_dir: String,
    /// Figures for a program to read after the run (`<node>.json`, `mpf eval --online`).
    pub scores_dir: String,
    /// What the launcher prints once the graph is up (`<node>.txt`: a live view's URL).
    pub announcements_dir: String,
    /// Lines the launcher forwards to its console as they come (appended).
    pub alerts: String,
    /// The node's progress counter, kept across its restarts.
    pub progress: String,
    /// What a recorder lost (`<node>.json`); `mpf run` fails a run whose recorder lost samples.
    pub losses_dir: String,
}

impl NodeSpec {
    /// Reads a spec file, naming the file in every error.
    pub fn read(path: &std::path::Path) -> anyhow::Result<NodeSpec> {
        use anyhow::Context;
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read node spec {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("node spec {} is not valid", path.display()))
    }

    /// The node's config as its own type.
    pub fn config<T: serde::de::DeserializeOwned>(&self) -> anyhow::Result<T> {
        serde_json::from_value(self.config.clone())
            .map_err(|e| anyhow::anyhow!("node `{}` ({}): invalid config: {e}", self.node_id, self.kind))
    }

    /// The input named `name`.
    pub fn input(&self, name: &str) -> anyhow::Result<&InputSpec> {
        self.inputs.iter().find(|i| i.name == name).ok_or_else(|| {
            anyhow::anyhow!(
                "node `{}` has no input `{name}` wired; inputs: {:?}",
                self.node_id,
                self.inputs.iter().map(|i| &i.name).collect::<Vec<_>>()
            )
        })
    }

    /// The output named `name`.
    pub fn output(&self, name: &str) -> anyhow::Result<&OutputSpec> {
        self.outputs.iter().find(|o| o.name == name).ok_or_else(|| {
            anyhow::anyhow!(
                "node `{}` has no output `{name}`; outputs: {:?}",
                self.node_id,
                self.outputs.iter().map(|o| &o.name).collect::<Vec<_>>()
            )
        })
    }
}

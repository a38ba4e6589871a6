//! What each node is handed: its spec (ports, topics, files, lock-step, realtime), written to
//! the run directory, for a fresh run or an attach.

use crate::layout::RunLayout;
use node_kit::{BusDomain, InputSpec, NodeSpec, OutputSpec, TopicRef};
use pipeline_spec::Pipeline;
use std::collections::BTreeMap;

/// `MPF_REALTIME=off` ignores every node's `realtime` table: debug builds, shared CI machines,
/// a laptop on battery. Anything else (or unset) applies them.
pub const REALTIME_ENV: &str = "MPF_REALTIME";

pub(crate) fn realtime_of(node: &pipeline_spec::NodeDecl, bus: &pipeline_spec::BusSettings) -> pipeline_spec::Realtime {
    if std::env::var(REALTIME_ENV).is_ok_and(|v| v == "off") {
        if !node.realtime.is_default() {
            tracing::debug!(node = %node.id, "realtime settings ignored ({REALTIME_ENV}=off)");
        }
        return Default::default();
    }
    let mut realtime = node.realtime.clone();
    // A SCHED_FIFO publisher waiting for a full SCHED_OTHER reader keeps it off the CPU it
    // waits for (iceoryx2's wait then fails: measured). Backpressure is for throughput, not
    // latency: FIFO is left out there.
    if bus.backpressure == Some(true) && realtime.scheduling != pipeline_spec::Scheduling::Other {
        tracing::info!(node = %node.id, "realtime: SCHED_FIFO not applied under backpressure (a real-time publisher would starve the reader it waits for)");
        realtime.scheduling = pipeline_spec::Scheduling::Other;
    }
    realtime
}

pub(crate) fn topic_refs(pipeline: &Pipeline, known: &[TopicRef]) -> BTreeMap<String, TopicRef> {
    let mut refs: BTreeMap<String, TopicRef> = known.iter().map(|t| (t.name.clone(), t.clone())).collect();
    for topic in &pipeline.topics {
        refs.insert(topic.name.clone(), TopicRef { name: topic.name.clone(), ty: topic.ty });
    }
    refs
}

/// What every node's spec shares, and how one node's spec is made from it.
pub(crate) struct SpecWriter<'a> {
    pub(crate) pipeline: &'a Pipeline,
    pub(crate) run_id: &'a str,
    pub(crate) domain: &'a BusDomain,
    pub(crate) layout: &'a RunLayout,
    pub(crate) launch: Launch<'a>,
    pub(crate) refs: BTreeMap<String, TopicRef>,
    /// `{id: {kind, config}}` of every node of the launch.
    pub(crate) summary: serde_json::Map<String, serde_json::Value>,
    pub(crate) lockstep: Option<node_kit::lockstep::LockstepSpec>,
}

impl SpecWriter<'_> {
    pub(crate) fn spec(&self, node: &pipeline_spec::NodeDecl) -> NodeSpec {
        let bus = &self.pipeline.bus;
        let inputs = node
            .inputs
            .iter()
            .map(|input| InputSpec {
                name: input.name.clone(),
                topics: input.topics.iter().filter_map(|t| self.refs.get(t).cloned()).collect(),
                buffer_size: bus.buffer_size,
            })
            .collect();
        let outputs = node
            .outputs
            .iter()
            .filter_map(|o| {
                let name = format!("{}.{o}", node.id);
                self.refs.get(&name).map(|topic| OutputSpec { name: o.clone(), topic: topic.clone() })
            })
            .collect();
        NodeSpec {
            run_id: self.run_id.to_string(),
            node_id: node.id.clone(),
            kind: node.kind.clone(),
            bus_prefix: self.domain.prefix.clone(),
            bus_root: self.domain.root.to_string_lossy().into_owned(),
            inputs,
            outputs,
            config: node.config.clone(),
            files: Some(self.layout.node_files(&node.id)),
            pipeline: serde_json::Value::Object(self.summary.clone()),
            lockstep: self.lockstep.clone(),
            attached: matches!(self.launch, Launch::Attach { .. }),
            transport: if bus.unix_sockets { node_kit::Transport::UnixSockets } else { node_kit::Transport::Iceoryx2 },
            realtime: realtime_of(node, bus),
            backpressure: bus.backpressure.unwrap_or(false),
            socket_peers: if bus.unix_sockets { self.socket_peers(node) } else { Default::default() },
        }
    }

    /// The socket baseline: for each topic the node writes, its readers' sockets.
    pub(crate) fn socket_peers(&self, node: &pipeline_spec::NodeDecl) -> BTreeMap<String, Vec<String>> {
        self.pipeline
            .topics
            .iter()
            .filter(|t| t.publisher == node.id)
            .map(|t| {
                let readers = t
                    .subscribers
                    .iter()
                    .map(|(reader, _)| {
                        node_kit::socket_path(&self.domain.root, &t.name, reader).to_string_lossy().into_owned()
                    })
                    .collect();
                (t.name.clone(), readers)
            })
            .collect()
    }
}

/// A fresh run, or an attach into a running one.
#[derive(Clone, Copy)]
pub(crate) enum Launch<'a> {
    /// The run owns its graph: lock-step applies, every topic is its own.
    Fresh,
    /// `mpf attach`: nodes join the running graph (they are not waited for by its lock-step
    /// gate) and may read the topics it already has.
    Attach { target_topics: &'a [TopicRef] },
}

impl Launch<'_> {
    pub(crate) fn known_topics(&self) -> &[TopicRef] {
        match self {
            Launch::Fresh => &[],
            Launch::Attach { target_topics } => target_topics,
        }
    }
}

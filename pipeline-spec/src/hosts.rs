//! A graph placed on several hosts: the part one host runs, with the link that carries the
//! topics crossing to the others.

use crate::model::{InputDecl, InputSource, NodeDecl, Pipeline, RestartPolicy, RestartWhen, Topic};

/// The node id of a host's link in its part of the graph.
pub const LINK_NODE: &str = "link";

fn refuse_declared_link(_: &toml::Value) -> Result<serde_json::Value, crate::ConfigIssue> {
    Err(crate::ConfigIssue {
        path: vec![],
        message:
            "the link between hosts is added by `mpf run --host NAME` for a pipeline with `[hosts]`; do not declare it"
                .into(),
    })
}

/// The link's node kind (binary `mpf-zenoh-link`): never written in a file, added by
/// [`local_part`].
pub const LINK_DESCRIPTOR: crate::NodeKindDescriptor = crate::NodeKindDescriptor {
    kind: "zenoh-link",
    binary: "mpf-zenoh-link",
    role: crate::NodeRole::Sink,
    summary: "carries the topics that cross between hosts over Zenoh (added by `mpf run --host`)",
    inputs: &[],
    accepts_any_input: false,
    outputs: &[],
    validate_config: refuse_declared_link,
};

/// Which topics cross between this host and the others.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Crossing {
    /// Written here, read on another host.
    pub outgoing: Vec<String>,
    /// Written on another host, read here.
    pub incoming: Vec<String>,
}

/// Why a host's part of a pipeline cannot be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HostPartError {
    #[error("--host {host}: the pipeline has no `[hosts]`; it runs on one machine")]
    NoHosts { host: String },
    #[error("--host {host}: the pipeline's hosts are {known}")]
    UnknownHost { host: String, known: String },
    #[error("node id `link` is reserved for the hosts' link; rename that node")]
    ReservedLinkId,
}

/// The part of `pipeline` that runs on `host`: its nodes, the topics they touch, and a link node
/// ([`LINK_DESCRIPTOR`]) that reads the outgoing topics and writes the incoming
/// ones, with `config` describing the crossing (`run`, `host`, `listen`, `connect`, topics).
pub fn local_part(pipeline: &Pipeline, host: &str) -> Result<Pipeline, HostPartError> {
    let Some(this) = pipeline.hosts.iter().find(|h| h.name == host) else {
        let names: Vec<&str> = pipeline.hosts.iter().map(|h| h.name.as_str()).collect();
        return Err(match names.is_empty() {
            true => HostPartError::NoHosts { host: host.to_string() },
            false => HostPartError::UnknownHost { host: host.to_string(), known: names.join(", ") },
        });
    };
    let here = |node: &str| pipeline.node(node).is_some_and(|n| n.host.as_deref() == Some(host));
    let (topics, crossing) = local_topics(pipeline, this, &here);
    let mut nodes: Vec<NodeDecl> = pipeline
        .nodes
        .iter()
        .filter(|n| here(&n.id))
        .map(|n| {
            let mut n = n.clone();
            // A wildcard reads what this part has.
            for input in &mut n.inputs {
                input.topics.retain(|t| topics.iter().any(|local| &local.name == t));
            }
            n
        })
        .collect();
    if nodes.iter().any(|n| n.id == LINK_NODE) {
        return Err(HostPartError::ReservedLinkId);
    }
    if crossing.outgoing.is_empty() && crossing.incoming.is_empty() {
        return Ok(Pipeline { nodes, topics, ..pipeline.clone() });
    }
    let link = link_node(pipeline, this, &crossing, &topics);
    // Every node after the nodes it reads from: the link after the writers of what it sends,
    // before the readers of what it receives. A node that does both (it answers what arrives
    // with what leaves) puts the link before it: it sends only in answer to what the link
    // brings, so the link (started after it) is up before it has anything to send.
    let after = nodes.iter().rposition(|n| crossing.outgoing.iter().any(|t| topic_writer(&topics, t) == n.id));
    let before =
        nodes.iter().position(|n| n.inputs.iter().any(|i| i.topics.iter().any(|t| crossing.incoming.contains(t))));
    let at = after.map_or(0, |i| i + 1).min(before.unwrap_or(usize::MAX));
    nodes.insert(at, link);
    Ok(Pipeline { nodes, topics, ..pipeline.clone() })
}

/// The topics this host's nodes write or read, each with its local readers (and the link as
/// reader or writer of what crosses), and what crosses.
fn local_topics(pipeline: &Pipeline, this: &crate::model::Host, here: &dyn Fn(&str) -> bool) -> (Vec<Topic>, Crossing) {
    let mut crossing = Crossing { outgoing: Vec::new(), incoming: Vec::new() };
    let mut topics: Vec<Topic> = Vec::new();
    for topic in &pipeline.topics {
        let written_here = here(&topic.publisher);
        let read_here = topic.subscribers.iter().any(|(reader, _)| here(reader));
        let read_elsewhere = topic.subscribers.iter().any(|(reader, _)| !here(reader));
        if !(written_here || read_here) {
            continue;
        }
        let mut local = topic.clone();
        local.subscribers.retain(|(reader, _)| here(reader));
        let served = this.serve.contains(&topic.name);
        if written_here && (read_elsewhere || served) {
            crossing.outgoing.push(topic.name.clone());
            local.subscribers.push((LINK_NODE.to_string(), "outgoing".to_string()));
        }
        if !written_here {
            crossing.incoming.push(topic.name.clone());
            local.publisher = LINK_NODE.to_string();
            // The link also reads what it mirrors in, to tell when a peer goes silent.
            local.subscribers.push((LINK_NODE.to_string(), "incoming".to_string()));
        }
        topics.push(local);
    }
    (topics, crossing)
}

/// The link node of this host's part: what it sends and receives, where it listens and which
/// peers it connects to.
fn link_node(pipeline: &Pipeline, this: &crate::model::Host, crossing: &Crossing, topics: &[Topic]) -> NodeDecl {
    let others: Vec<&crate::model::Host> = pipeline.hosts.iter().filter(|h| h.name != this.name).collect();
    let config = serde_json::json!({
        "run": pipeline.name,
        "host": this.name,
        "listen": this.zenoh.iter().map(|e| listen_endpoint(e)).collect::<Vec<_>>(),
        "connect": others.iter().flat_map(|h| h.zenoh.iter().cloned()).collect::<Vec<_>>(),
        "outgoing": crossing.outgoing,
        "incoming": crossing.incoming,
        "types": topics
            .iter()
            .filter(|t| crossing.outgoing.contains(&t.name) || crossing.incoming.contains(&t.name))
            .map(|t| (t.name.clone(), serde_json::Value::String(t.ty.name().to_string())))
            .collect::<serde_json::Map<_, _>>(),
    });
    NodeDecl {
        id: LINK_NODE.to_string(),
        kind: LINK_DESCRIPTOR.kind.to_string(),
        binary: LINK_DESCRIPTOR.binary.to_string(),
        inputs: vec![
            InputDecl { name: "outgoing".into(), source: InputSource::Wildcard, topics: crossing.outgoing.clone() },
            InputDecl { name: "incoming".into(), source: InputSource::Wildcard, topics: crossing.incoming.clone() },
        ],
        outputs: Vec::new(),
        config,
        restart: RestartPolicy { when: RestartWhen::OnFailure, ..RestartPolicy::default() },
        required: true,
        // Closing a zenoh session waits for its tasks.
        shutdown_grace_ms: 10_000,
        realtime: crate::Realtime::default(),
        host: Some(this.name.clone()),
    }
}

fn topic_writer<'a>(topics: &'a [Topic], name: &str) -> &'a str {
    topics.iter().find(|t| t.name == name).map_or("", |t| t.publisher.as_str())
}

/// Where a host listens for an endpoint the others connect to: the same port on every
/// interface (`tcp/10.0.0.1:7447` -> `tcp/0.0.0.0:7447`), so a host behind NAT or with several
/// addresses is reachable at the address the pipeline names.
fn listen_endpoint(endpoint: &str) -> String {
    match endpoint.split_once('/').and_then(|(proto, addr)| Some((proto, addr.rsplit_once(':')?.1))) {
        Some((proto, port)) => format!("{proto}/0.0.0.0:{port}"),
        None => endpoint.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Host;
    use bus_types::TopicType;

    fn node(id: &str, host: &str, inputs: &[&str], outputs: &[&str]) -> NodeDecl {
        NodeDecl {
            id: id.into(),
            kind: "k".into(),
            binary: "b".into(),
            inputs: inputs
                .iter()
                .map(|t| InputDecl {
                    name: "in".into(),
                    source: InputSource::Topic(t.to_string()),
                    topics: vec![t.to_string()],
                })
                .collect(),
            outputs: outputs.iter().map(|o| o.to_string()).collect(),
            config: serde_json::json!({}),
            restart: RestartPolicy::default(),
            required: true,
            shutdown_grace_ms: 3000,
            realtime: crate::Realtime::default(),
            host: Some(host.into()),
        }
    }

    fn topic(name: &str, publisher: &str, readers: &[&str]) -> Topic {
        Topic {
            name: name.into(),
            ty: TopicType::HandInObject,
            publisher: publisher.into(),
            subscribers: readers.iter().map(|r| (r.to_string(), "in".to_string())).collect(),
        }
    }

    fn two_hosts() -> Pipeline {
        Pipeline {
            name: "split".into(),
            files: vec![],
            bus: Default::default(),
            nodes: vec![
                node("source", "capture", &[], &["mocap"]),
                node("transformer", "capture", &["source.mocap"], &["hand"]),
                node("infer", "inference", &["transformer.hand"], &["prediction"]),
                node("logger", "inference", &["infer.prediction", "source.mocap"], &[]),
            ],
            topics: vec![
                topic("source.mocap", "source", &["transformer", "logger"]),
                topic("transformer.hand", "transformer", &["infer"]),
                topic("infer.prediction", "infer", &["logger"]),
            ],
            hosts: vec![
                Host { name: "capture".into(), zenoh: vec!["tcp/10.0.0.1:7447".into()], serve: vec![] },
                Host { name: "inference".into(), zenoh: vec!["tcp/10.0.0.2:7447".into()], serve: vec![] },
            ],
        }
    }

    #[test]
    fn each_host_runs_its_nodes_and_a_link_for_what_crosses() {
        let pipeline = two_hosts();
        let capture = local_part(&pipeline, "capture").unwrap();
        let ids: Vec<&str> = capture.nodes.iter().map(|n| n.id.as_str()).collect();
        assert_eq!(ids, ["source", "transformer", "link"]);
        let link = capture.node("link").unwrap();
        assert_eq!(link.config["outgoing"], serde_json::json!(["source.mocap", "transformer.hand"]));
        assert_eq!(link.config["incoming"], serde_json::json!([]));
        assert_eq!(link.config["listen"], serde_json::json!(["tcp/0.0.0.0:7447"]));
        assert_eq!(link.config["connect"], serde_json::json!(["tcp/10.0.0.2:7447"]));
        assert!(capture.topic("infer.prediction").is_none(), "a topic no node here touches is not created here");

        let inference = local_part(&pipeline, "inference").unwrap();
        let ids: Vec<&str> = inference.nodes.iter().map(|n| n.id.as_str()).collect();
        assert_eq!(ids, ["link", "infer", "logger"], "the link writes what infer and the logger read");
        let link = inference.node("link").unwrap();
        assert_eq!(link.config["incoming"], serde_json::json!(["source.mocap", "transformer.hand"]));
        assert_eq!(inference.topic("transformer.hand").unwrap().publisher, "link");
        let readers = &inference.topic("source.mocap").unwrap().subscribers;
        assert_eq!(readers, &[("logger".to_string(), "in".to_string()), ("link".to_string(), "incoming".to_string())]);
    }

    #[test]
    fn a_served_topic_leaves_on_the_link_though_no_other_host_reads_it() {
        let mut pipeline = two_hosts();
        pipeline.hosts[1].serve = vec!["infer.prediction".into()];
        let inference = local_part(&pipeline, "inference").unwrap();
        let link = inference.node("link").unwrap();
        assert_eq!(link.config["outgoing"], serde_json::json!(["infer.prediction"]));
    }

    #[test]
    fn an_unknown_host_names_the_known_ones() {
        let e = local_part(&two_hosts(), "robot").unwrap_err().to_string();
        assert!(e.contains("capture, inference"), "{e}");
    }

    #[test]
    fn a_node_answering_what_arrives_with_what_leaves_comes_after_the_link() {
        let mut pipeline = two_hosts();
        pipeline.hosts[1].serve = vec!["infer.prediction".into()];
        let inference = local_part(&pipeline, "inference").unwrap();
        let ids: Vec<&str> = inference.nodes.iter().map(|n| n.id.as_str()).collect();
        assert_eq!(ids, ["link", "infer", "logger"]);
    }
}

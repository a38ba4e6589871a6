//! The wiring pass: each input resolved to the topic it reads, types checked, nodes ordered
//! writers before readers (a cycle named), recorders last.

use super::checker::{Checker, RawNode};
use crate::kinds::NodeKindDescriptor;
use crate::model::{InputDecl, InputSource, NodeDecl, Topic};
use crate::tree::{At, Entry};
use bus_types::TopicType;
use std::collections::{BTreeMap, BTreeSet};

/// Resolves inputs to topics, checks types, orders the nodes.
pub(super) fn wire(
    c: &mut Checker<'_>,
    raw: Vec<RawNode<'_>>,
    external_topics: &[(String, TopicType)],
) -> (Vec<NodeDecl>, Vec<Topic>) {
    let mut wiring = Wiring::new(&raw, external_topics);
    let mut decls = Vec::new();
    for node in &raw {
        if let Some(kind) = node.kind {
            decls.push(wiring.declare(c, node, kind));
        }
    }
    let ordered = recorders_last(order_by_inputs(c, decls, &wiring, &raw), &raw);
    let topics = wiring.topics(&ordered);
    (ordered, topics)
}

/// What wiring the nodes' inputs needs to know, and what it finds out (who depends on whom).
struct Wiring<'r> {
    /// Topic name -> (type, publisher); external topics have no publisher in this file.
    produced: BTreeMap<String, (TopicType, String)>,
    node_ids: BTreeSet<&'r str>,
    /// Nodes whose kind is unknown or missing (reported already): their outputs are unknown.
    kindless: BTreeSet<&'r str>,
    /// Node id -> the nodes it reads from.
    depends: BTreeMap<String, BTreeSet<String>>,
}

impl<'r> Wiring<'r> {
    fn new(raw: &'r [RawNode<'_>], external_topics: &[(String, TopicType)]) -> Self {
        let mut produced: BTreeMap<String, (TopicType, String)> = BTreeMap::new();
        for (name, ty) in external_topics {
            produced.insert(name.clone(), (*ty, String::new()));
        }
        for node in raw {
            let Some(kind) = node.kind else { continue };
            for output in &node.outputs {
                if let Some(port) = kind.outputs.iter().find(|p| p.name == output) {
                    produced.insert(format!("{}.{}", node.id, output), (port.ty, node.id.clone()));
                }
            }
        }
        Self {
            produced,
            node_ids: raw.iter().map(|n| n.id.as_str()).collect(),
            kindless: raw.iter().filter(|n| n.kind.is_none()).map(|n| n.id.as_str()).collect(),
            depends: BTreeMap::new(),
        }
    }

    /// The node as it will run: its wired inputs, after every input and required port is checked.
    fn declare(&mut self, c: &mut Checker<'_>, node: &RawNode<'_>, kind: &NodeKindDescriptor) -> NodeDecl {
        let id = node.id.as_str();
        let mut inputs = Vec::new();
        let mut seen_sources: BTreeMap<String, String> = BTreeMap::new();
        for (entry, source) in &node.inputs {
            let Some(source) = source else { continue };
            if let Some(input) = self.wire_input(c, id, kind, entry, source, &mut seen_sources) {
                inputs.push(input);
            }
        }
        for port in kind.inputs.iter().filter(|p| p.required) {
            if !node.inputs.iter().any(|(e, _)| e.key == port.name) {
                c.report(
                    node.key_at,
                    Some(id),
                    format!("missing input `{}` ({}) required by kind `{}`", port.name, port.ty, kind.kind),
                );
            }
        }
        NodeDecl {
            id: id.to_string(),
            kind: kind.kind.to_string(),
            binary: kind.binary.to_string(),
            inputs,
            outputs: node.outputs.clone(),
            config: node.config.clone(),
            restart: node.restart,
            required: node.required,
            shutdown_grace_ms: node.shutdown_grace_ms,
            realtime: node.realtime.clone(),
            host: node.host.as_ref().map(|(name, _)| name.clone()),
        }
    }

    /// One input: the topic (or, for `*`, every topic) it reads; `None` once the reason is reported.
    fn wire_input(
        &mut self,
        c: &mut Checker<'_>,
        id: &str,
        kind: &NodeKindDescriptor,
        entry: &Entry,
        source: &str,
        seen_sources: &mut BTreeMap<String, String>,
    ) -> Option<InputDecl> {
        let declared = kind.inputs.iter().find(|p| p.name == entry.key);
        if declared.is_none() && !kind.accepts_any_input {
            let known: Vec<&str> = kind.inputs.iter().map(|p| p.name).collect();
            let expected = match known.is_empty() {
                true => "it has no inputs".to_string(),
                false => format!("expected one of: {}", known.join(", ")),
            };
            c.report(entry.key_at, Some(id), format!("kind `{}` has no input `{}`, {expected}", kind.kind, entry.key));
            return None;
        }
        if source == "*" {
            return self.wildcard_input(c, id, kind, entry);
        }
        let (src_node, ty) = self.source_topic(c, id, entry, source)?;
        if let Some(port) = declared.filter(|port| port.ty != ty) {
            let message = format!("type mismatch: input `{}` takes {} but `{source}` carries {ty}", entry.key, port.ty);
            c.report(entry.value.at, Some(id), message);
            return None;
        }
        if let Some(previous) = seen_sources.insert(source.to_string(), entry.key.clone()) {
            c.report(
                entry.value.at,
                Some(id),
                format!("duplicate input: `{source}` is already wired to input `{previous}`"),
            );
            return None;
        }
        if self.node_ids.contains(src_node) {
            self.depends.entry(id.to_string()).or_default().insert(src_node.to_string());
        }
        Some(InputDecl {
            name: entry.key.clone(),
            source: InputSource::Topic(source.to_string()),
            topics: vec![source.to_string()],
        })
    }

    /// `input = "*"`: every topic but the node's own, for kinds that take any input (loggers).
    fn wildcard_input(
        &mut self,
        c: &mut Checker<'_>,
        id: &str,
        kind: &NodeKindDescriptor,
        entry: &Entry,
    ) -> Option<InputDecl> {
        if !kind.accepts_any_input {
            c.report(
                entry.value.at,
                Some(id),
                format!(
                    "input `{}`: `*` (every topic) is only accepted by kinds that take any input, like logger",
                    entry.key
                ),
            );
            return None;
        }
        let topics: Vec<String> =
            self.produced.iter().filter(|(_, (_, publisher))| publisher != id).map(|(t, _)| t.clone()).collect();
        for (_, publisher) in topics.iter().filter_map(|topic| self.produced.get(topic)) {
            if !publisher.is_empty() {
                self.depends.entry(id.to_string()).or_default().insert(publisher.clone());
            }
        }
        Some(InputDecl { name: entry.key.clone(), source: InputSource::Wildcard, topics })
    }

    /// The node and type of the topic `source` (`node.output`) names; `None` once the reason
    /// is reported (or, for a node whose kind is unknown, left unsaid: that was reported there).
    fn source_topic<'s>(
        &self,
        c: &mut Checker<'_>,
        id: &str,
        entry: &Entry,
        source: &'s str,
    ) -> Option<(&'s str, TopicType)> {
        let Some((src_node, src_output)) = source.split_once('.') else {
            c.report(
                entry.value.at,
                Some(id),
                format!("input `{}` = \"{source}\": write the source as `node.output`", entry.key),
            );
            return None;
        };
        if !self.node_ids.contains(src_node) && !self.produced.contains_key(source) {
            c.report(
                entry.value.at,
                Some(id),
                format!("input `{}` reads from `{source}`, but there is no node `{src_node}`", entry.key),
            );
            return None;
        }
        let Some((ty, _)) = self.produced.get(source) else {
            if !self.kindless.contains(src_node) {
                let outputs: Vec<String> =
                    self.produced.keys().filter(|t| t.starts_with(&format!("{src_node}."))).cloned().collect();
                let outputs = if outputs.is_empty() { "none".to_string() } else { outputs.join(", ") };
                c.report(
                    entry.value.at,
                    Some(id),
                    format!(
                        "input `{}` reads from `{source}`, but node `{src_node}` has no output `{src_output}`; it has: {outputs}",
                        entry.key
                    ),
                );
            }
            return None;
        };
        if src_node == id {
            c.report(entry.value.at, Some(id), format!("input `{}` reads the node's own output `{source}`", entry.key));
            return None;
        }
        Some((src_node, *ty))
    }

    /// The topics nodes of this file write, each with its readers in start order.
    fn topics(self, ordered: &[NodeDecl]) -> Vec<Topic> {
        let mut topics: Vec<Topic> = self
            .produced
            .into_iter()
            .filter(|(_, (_, publisher))| !publisher.is_empty())
            .map(|(name, (ty, publisher))| Topic { name, ty, publisher, subscribers: Vec::new() })
            .collect();
        for node in ordered {
            for input in &node.inputs {
                for topic_name in &input.topics {
                    if let Some(topic) = topics.iter_mut().find(|t| &t.name == topic_name) {
                        topic.subscribers.push((node.id.clone(), input.name.clone()));
                    }
                }
            }
        }
        topics
    }
}

/// Writers before their readers (Kahn's algorithm, ties broken by file order, so shutdown order
/// is predictable); a cycle is reported naming only the nodes on it.
fn order_by_inputs(
    c: &mut Checker<'_>,
    decls: Vec<NodeDecl>,
    wiring: &Wiring<'_>,
    raw: &[RawNode<'_>],
) -> Vec<NodeDecl> {
    let mut ordered: Vec<NodeDecl> = Vec::new();
    let mut remaining = decls;
    while !remaining.is_empty() {
        let done: BTreeSet<String> = ordered.iter().map(|n| n.id.clone()).collect();
        let ready = remaining.iter().position(|n| {
            wiring
                .depends
                .get(&n.id)
                .map(|deps| deps.iter().all(|d| done.contains(d) || !wiring.node_ids.contains(d.as_str())))
                .unwrap_or(true)
        });
        let Some(i) = ready else {
            let ids = cycle_members(&remaining, &wiring.depends);
            let at = raw.iter().find(|r| r.id == ids[0]).map(|r| r.key_at).unwrap_or(At { file: 0, offset: 0 });
            c.report(at, Some(ids[0]), format!("the inputs form a cycle among nodes: {}", ids.join(", ")));
            break;
        };
        ordered.push(remaining.remove(i));
    }
    ordered
}

/// The nodes left on a cycle: those nothing left depends on (a logger downstream of it, a sink)
/// are dropped, again and again, until none can be.
fn cycle_members<'n>(remaining: &'n [NodeDecl], depends: &BTreeMap<String, BTreeSet<String>>) -> Vec<&'n str> {
    let mut ids: Vec<&str> = remaining.iter().map(|n| n.id.as_str()).collect();
    loop {
        let before = ids.len();
        let all = ids.clone();
        ids.retain(|id| all.iter().any(|other| depends.get(*other).is_some_and(|deps| deps.iter().any(|d| d == id))));
        if ids.len() == before || ids.is_empty() {
            break;
        }
    }
    if ids.is_empty() {
        ids = remaining.iter().map(|n| n.id.as_str()).collect();
    }
    ids
}

/// Recorders (kinds reading any topic) go last, so they stop last and record what every other
/// node sent, summaries of sinks included.
fn recorders_last(ordered: Vec<NodeDecl>, raw: &[RawNode<'_>]) -> Vec<NodeDecl> {
    let is_recorder =
        |id: &str| raw.iter().find(|r| r.id == id).and_then(|r| r.kind).is_some_and(|k| k.accepts_any_input);
    let (recorders, mut ordered): (Vec<NodeDecl>, Vec<NodeDecl>) =
        ordered.into_iter().partition(|n| is_recorder(&n.id));
    ordered.extend(recorders);
    ordered
}

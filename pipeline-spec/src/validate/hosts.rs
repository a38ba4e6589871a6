//! The `[hosts]` table, each node's place on a host, and the topics a host serves to others.

use super::checker::{is_plain_name, Checker, RawNode};
use crate::model::{Host, NodeDecl, Topic};
use crate::tree::{At, Entry, Sv, SvKind};

const HOST_KEYS: &[&str] = &["zenoh", "serve"];

/// Each node's `host`: a declared host, or the first host where the pipeline has hosts.
pub(super) fn place_on_hosts(c: &mut Checker<'_>, raw_nodes: &mut [RawNode<'_>], hosts: &[Host]) {
    for raw in raw_nodes {
        raw.host = match (raw.host.take(), hosts.first()) {
            (Some((name, at)), _) if !hosts.iter().any(|h| h.name == name) => {
                let known: Vec<&str> = hosts.iter().map(|h| h.name.as_str()).collect();
                let message = match known.is_empty() {
                    true => format!("host `{name}` is not declared: add a `[hosts.{name}]` table"),
                    false => format!("unknown host `{name}`; the pipeline's hosts: {}", known.join(", ")),
                };
                c.report(at, Some(raw.id.as_str()), message);
                None
            }
            (Some(host), _) => Some(host),
            (None, Some(first)) => Some((first.name.clone(), raw.key_at)),
            (None, None) => None,
        };
    }
}

/// A host serves only topics written on it.
pub(super) fn check_served_topics(
    c: &mut Checker<'_>,
    parsed_hosts: &[(Host, Vec<(String, At)>)],
    nodes: &[NodeDecl],
    topics: &[Topic],
) {
    for (host, serve) in parsed_hosts {
        for (topic, at) in serve {
            let writer = topics.iter().find(|t| &t.name == topic).map(|t| t.publisher.clone());
            let writer_host =
                writer.as_ref().and_then(|w| nodes.iter().find(|n| &n.id == w)).and_then(|n| n.host.clone());
            match writer_host {
                None => c.report(*at, None, format!("host `{}` serves `{topic}`, which no node writes", host.name)),
                Some(h) if h != host.name => c.report(
                    *at,
                    None,
                    format!(
                        "host `{}` serves `{topic}`, which is written on host `{h}`: serve it from there",
                        host.name
                    ),
                ),
                Some(_) => {}
            }
        }
    }
}

/// `[hosts.<name>] zenoh = "tcp/10.0.0.1:7447"` (or a list of endpoints), in file order, each
/// with its `serve` topics and where they were written.
pub(super) fn parse_hosts(c: &mut Checker<'_>, entry: &Entry) -> Vec<(Host, Vec<(String, At)>)> {
    let Some(table) = c.table(entry, None) else { return Vec::new() };
    let mut hosts = Vec::new();
    for host in table.entries().unwrap_or_default() {
        let name = host.key.clone();
        if !is_plain_name(&name) {
            c.report(host.key_at, None, "host names may contain only letters, digits, `-` and `_`");
        }
        let Some(fields) = c.table(host, None) else { continue };
        c.known_keys(fields, HOST_KEYS, "a host", None);
        let Some(zenoh) = host_endpoints(c, host, fields, &name) else { continue };
        let serve = fields.get("serve").map(|e| served_topics(c, e)).unwrap_or_default();
        hosts.push((Host { name, zenoh, serve: serve.iter().map(|(s, _)| s.clone()).collect() }, serve));
    }
    hosts
}

/// A host's `zenoh` endpoints (one string or a list), each `<protocol>/<address>:<port>`.
fn host_endpoints(c: &mut Checker<'_>, host: &Entry, fields: &Sv, name: &str) -> Option<Vec<String>> {
    let Some(e) = fields.get("zenoh") else {
        c.report(
            host.key_at,
            None,
            format!("host `{name}` needs `zenoh = \"tcp/<address>:<port>\"`, where its link listens"),
        );
        return None;
    };
    let zenoh: Vec<String> = match &e.value.kind {
        SvKind::String(s) => vec![s.clone()],
        SvKind::Array(items) => items
            .iter()
            .filter_map(|item| match &item.kind {
                SvKind::String(s) => Some(s.clone()),
                _ => {
                    c.report(item.at, None, "a zenoh endpoint is a string (`tcp/10.0.0.1:7447`)");
                    None
                }
            })
            .collect(),
        _ => {
            c.report(
                e.value.at,
                None,
                format!("`zenoh` must be an endpoint string or a list of them, found a {}", e.value.type_name()),
            );
            return None;
        }
    };
    for endpoint in &zenoh {
        if !endpoint.split_once('/').is_some_and(|(proto, addr)| !proto.is_empty() && addr.contains(':')) {
            c.report(e.value.at, None, format!("`{endpoint}` is not a zenoh endpoint: write `<protocol>/<address>:<port>`, e.g. `tcp/10.0.0.1:7447`"));
        }
    }
    Some(zenoh)
}

/// A host's `serve = ["infer.prediction", ...]`, each topic with where it was written.
fn served_topics(c: &mut Checker<'_>, e: &Entry) -> Vec<(String, At)> {
    let SvKind::Array(items) = &e.value.kind else {
        c.report(e.value.at, None, "`serve` must be a list of topics (`[\"infer.prediction\"]`)");
        return Vec::new();
    };
    let mut serve = Vec::new();
    for item in items {
        match &item.kind {
            SvKind::String(s) => serve.push((s.clone(), item.at)),
            _ => c.report(item.at, None, "`serve` lists topics as strings (`infer.prediction`)"),
        }
    }
    serve
}

//! From a merged, spanned tree to a typed [`Pipeline`], collecting every problem.

//!
//! The passes, in order: the top-level keys and `[pipeline]` (here), `[bus]` (here), `[hosts]`
//! (`hosts.rs`), every node (here: kind, inputs, outputs, config, restart; its `realtime` table
//! in `realtime.rs`), its place on a host (`hosts.rs`), then the wiring (`wiring.rs`). Each
//! reports through one [`checker::Checker`].

mod checker;
mod hosts;
mod realtime;
mod wiring;

use crate::diagnostics::{Diagnostics, SourceMap};
use crate::kinds::NodeKindDescriptor;
use crate::model::{BusSettings, Host, Pipeline, RestartPolicy, RestartWhen};
use crate::tree::{At, Entry, Sv, SvKind};
use bus_types::TopicType;
use checker::{is_plain_name, Checker, RawNode};
use hosts::{check_served_topics, parse_hosts, place_on_hosts};
use realtime::parse_realtime;
use std::path::Path;
use wiring::wire;

const TOP_KEYS: &[&str] = &["pipeline", "bus", "nodes", "hosts"];
const PIPELINE_KEYS: &[&str] = &["name", "description"];
const BUS_KEYS: &[&str] =
    &["buffer_size", "history", "spare_subscribers", "spare_nodes", "lockstep", "transport", "backpressure"];
const NODE_KEYS: &[&str] = &[
    "kind",
    "description",
    "inputs",
    "outputs",
    "config",
    "restart",
    "required",
    "shutdown_grace_ms",
    "realtime",
    "enabled",
    "host",
];
const RESTART_KEYS: &[&str] = &["policy", "max_restarts", "backoff_ms", "window_s"];
const POLICIES: &[&str] = &["never", "on-failure", "always"];

pub(crate) fn validate(
    tree: &Sv,
    sources: &SourceMap,
    kinds: &[NodeKindDescriptor],
    top: &Path,
    external_topics: &[(String, TopicType)],
) -> Result<Pipeline, Diagnostics> {
    let mut c = Checker { sources, diagnostics: Vec::new() };
    c.known_keys(tree, TOP_KEYS, "the pipeline file", None);
    let name = pipeline_name(&mut c, tree, top);
    let bus = tree.get("bus").map(|entry| parse_bus(&mut c, entry)).unwrap_or_default();
    let parsed_hosts = tree.get("hosts").map(|entry| parse_hosts(&mut c, entry)).unwrap_or_default();
    let hosts: Vec<Host> = parsed_hosts.iter().map(|(h, _)| h.clone()).collect();
    if bus.lockstep && !hosts.is_empty() {
        let at = tree.get("hosts").map(|e| e.key_at).unwrap_or(tree.at);
        c.report(at, None, "lock-step cannot cross hosts (its gate is shared memory): drop `[hosts]` or `lockstep`");
    }
    let mut raw_nodes = check_nodes(&mut c, tree, kinds);
    place_on_hosts(&mut c, &mut raw_nodes, &hosts);
    let (nodes, topics) = wire(&mut c, raw_nodes, external_topics);
    c.finish()?;
    check_served_topics(&mut c, &parsed_hosts, &nodes, &topics);
    c.finish()?;
    let files = sources.paths().filter(|p| *p != Path::new("<--set>")).map(Path::to_path_buf).collect();
    Ok(Pipeline { name, files, bus, nodes, topics, hosts })
}

/// `[pipeline] name`, or the file's stem.
fn pipeline_name(c: &mut Checker<'_>, tree: &Sv, top: &Path) -> String {
    let from_file = top.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "pipeline".into());
    let Some(table) = tree.get("pipeline").and_then(|entry| c.table(entry, None)) else { return from_file };
    c.known_keys(table, PIPELINE_KEYS, "[pipeline]", None);
    table.get("name").and_then(|e| c.string(e, None)).unwrap_or(from_file)
}

/// `[bus]`: the transport, lock-step, backpressure and the services' sizes.
fn parse_bus(c: &mut Checker<'_>, entry: &Entry) -> BusSettings {
    let mut bus = BusSettings::default();
    let Some(table) = c.table(entry, None) else { return bus };
    c.known_keys(table, BUS_KEYS, "[bus]", None);
    // Every slot is a sample in shared memory for each subscriber: past these sizes the
    // segments outgrow /dev/shm and nodes die of SIGBUS.
    let size = |c: &mut Checker<'_>, e: &Entry, range: (i64, i64), target: &mut usize| {
        if let Some(v) = c.count(e, None, range) {
            *target = v as usize;
        }
    };
    for e in table.entries().unwrap_or_default() {
        match e.key.as_str() {
            "transport" => match c.string(e, None).as_deref() {
                Some("iceoryx2") => bus.unix_sockets = false,
                Some("unix-sockets") => bus.unix_sockets = true,
                Some(other) => c.report(
                    e.value.at,
                    None,
                    format!("unknown transport `{other}`, expected \"iceoryx2\" or \"unix-sockets\""),
                ),
                None => {}
            },
            "lockstep" => bus.lockstep = c.boolean(e, None).unwrap_or(bus.lockstep),
            "backpressure" => bus.backpressure = c.boolean(e, None).or(bus.backpressure),
            "buffer_size" => size(c, e, (1, 65_536), &mut bus.buffer_size),
            "history" => size(c, e, (0, 1024), &mut bus.history),
            "spare_subscribers" => size(c, e, (0, 64), &mut bus.spare_subscribers),
            "spare_nodes" => size(c, e, (0, 64), &mut bus.spare_nodes),
            _ => {}
        }
    }
    bus
}

/// Every `[nodes.<id>]` table that is enabled, checked on its own.
fn check_nodes<'t>(c: &mut Checker<'_>, tree: &'t Sv, kinds: &'t [NodeKindDescriptor]) -> Vec<RawNode<'t>> {
    let Some(entry) = tree.get("nodes") else {
        c.report(tree.at, None, "the pipeline has no `[nodes.<id>]` tables");
        return Vec::new();
    };
    let Some(table) = c.table(entry, None) else { return Vec::new() };
    table.entries().unwrap_or_default().iter().filter_map(|node_entry| check_node(c, node_entry, kinds)).collect()
}

fn check_node<'t>(c: &mut Checker<'_>, entry: &'t Entry, kinds: &'t [NodeKindDescriptor]) -> Option<RawNode<'t>> {
    let id = entry.key.clone();
    let node = Some(id.as_str());
    if !is_plain_name(&id) {
        c.report(entry.key_at, node, "node ids may contain only letters, digits, `-` and `_`");
    }
    let table = c.table(entry, node)?;
    c.known_keys(table, NODE_KEYS, "a node", node);
    // `enabled = false` (or `--set view.enabled=false`) leaves a node out of the run, as if its
    // table were not there: an optional part a user can switch off without editing the file.
    // A value that is not a boolean is reported, and leaves the node out too.
    if let Some(e) = table.get("enabled") {
        if c.boolean(e, node) != Some(true) {
            return None;
        }
    }
    let kind = node_kind(c, entry, table, node, kinds);
    let inputs = node_inputs(c, table, node);
    let outputs = node_outputs(c, table, node, kind);
    let config = kind.map_or(serde_json::Value::Null, |k| node_config(c, entry, table, node, k));
    let restart = table.get("restart").map(|e| parse_restart(c, e, node)).unwrap_or_default();
    let required = table.get("required").and_then(|e| c.boolean(e, node)).unwrap_or(true);
    let shutdown_grace_ms = table.get("shutdown_grace_ms").and_then(|e| c.count(e, node, (0, 600_000))).unwrap_or(3000);
    let realtime = table.get("realtime").map(|e| parse_realtime(c, e, node)).unwrap_or_default();
    let host = table.get("host").and_then(|e| c.string(e, node).map(|name| (name, e.value.at)));
    Some(RawNode {
        id,
        key_at: entry.key_at,
        kind,
        inputs,
        outputs,
        config,
        restart,
        required,
        shutdown_grace_ms,
        realtime,
        host,
    })
}

/// The node's `kind`, among the known kinds (the nearest one suggested when it is not).
fn node_kind<'k>(
    c: &mut Checker<'_>,
    entry: &Entry,
    table: &Sv,
    node: Option<&str>,
    kinds: &'k [NodeKindDescriptor],
) -> Option<&'k NodeKindDescriptor> {
    let Some(kind_entry) = table.get("kind") else {
        c.report(entry.key_at, node, "missing field `kind`");
        return None;
    };
    let k = c.string(kind_entry, node)?;
    let found = kinds.iter().find(|d| d.kind == k);
    if found.is_none() {
        let known: Vec<&str> = kinds.iter().map(|d| d.kind).collect();
        let nearest = known
            .iter()
            .min_by_key(|n| crate::diagnostics::edit_distance(n, &k))
            .filter(|n| crate::diagnostics::edit_distance(n, &k) <= 3);
        let hint = nearest.map(|n| format!("did you mean `{n}`? ")).unwrap_or_default();
        c.report(
            kind_entry.value.at,
            node,
            format!("unknown node kind `{k}`; {hint}expected one of: {}", known.join(", ")),
        );
    }
    found
}

/// `[nodes.<id>.inputs]`: each input's entry and its source, if it is a string.
fn node_inputs<'t>(c: &mut Checker<'_>, table: &'t Sv, node: Option<&str>) -> Vec<(&'t Entry, Option<String>)> {
    let Some(inputs_table) = table.get("inputs").and_then(|e| c.table(e, node)) else { return Vec::new() };
    inputs_table.entries().unwrap_or_default().iter().map(|input| (input, c.string(input, node))).collect()
}

/// `outputs = [...]`: the kind's outputs the node declares (all of them by default).
fn node_outputs(c: &mut Checker<'_>, table: &Sv, node: Option<&str>, kind: Option<&NodeKindDescriptor>) -> Vec<String> {
    let all = kind.map(|k| k.outputs.iter().map(|p| p.name.to_string()).collect()).unwrap_or_default();
    let Some(outputs_entry) = table.get("outputs") else { return all };
    let SvKind::Array(items) = &outputs_entry.value.kind else {
        c.report(outputs_entry.value.at, node, "`outputs` must be a list of output names");
        return all;
    };
    let mut chosen = Vec::new();
    for item in items {
        match (&item.kind, kind) {
            (SvKind::String(s), Some(k)) if k.outputs.iter().any(|p| p.name == s) => chosen.push(s.clone()),
            (SvKind::String(s), Some(k)) => {
                let known: Vec<&str> = k.outputs.iter().map(|p| p.name).collect();
                c.report(
                    item.at,
                    node,
                    format!("kind `{}` has no output `{s}`, expected one of: {}", k.kind, known.join(", ")),
                );
            }
            (SvKind::String(_), None) => {}
            _ => c.report(item.at, node, format!("outputs must be strings, found a {}", item.type_name())),
        }
    }
    chosen
}

/// `[nodes.<id>.config]`, checked by the kind's own config type (reported at the field it names).
fn node_config(
    c: &mut Checker<'_>,
    entry: &Entry,
    table: &Sv,
    node: Option<&str>,
    k: &NodeKindDescriptor,
) -> serde_json::Value {
    let empty = Sv { at: entry.key_at, kind: SvKind::Table(Vec::new()) };
    let (config_sv, config_at) = match table.get("config") {
        Some(e) => (c.table(e, node).unwrap_or(&empty), e.key_at),
        None => (&empty, entry.key_at),
    };
    match (k.validate_config)(&config_sv.to_toml()) {
        Ok(value) => value,
        Err(issue) => {
            let (_, key_at, matched) = config_sv.find_path(&issue.path);
            let at = if matched > 0 { key_at.unwrap_or(config_at) } else { config_at };
            let field = if issue.path.is_empty() { String::new() } else { format!(" `{}`", issue.path.join(".")) };
            c.report(at, node, format!("invalid config{field} for kind `{}`: {}", k.kind, issue.message));
            serde_json::Value::Null
        }
    }
}

/// `restart = "on-failure"`, or a table with the policy and its limits.
fn parse_restart(c: &mut Checker<'_>, restart_entry: &Entry, node: Option<&str>) -> RestartPolicy {
    let mut restart = RestartPolicy::default();
    match &restart_entry.value.kind {
        SvKind::String(policy) => {
            if let Some(when) = parse_policy(c, policy, restart_entry.value.at, node) {
                restart.when = when;
            }
        }
        SvKind::Table(_) => {
            c.known_keys(&restart_entry.value, RESTART_KEYS, "`restart`", node);
            for e in restart_entry.value.entries().unwrap_or_default() {
                match e.key.as_str() {
                    "policy" => {
                        let when = c.string(e, node).and_then(|p| parse_policy(c, &p, e.value.at, node));
                        restart.when = when.unwrap_or(restart.when);
                    }
                    "max_restarts" => {
                        if let Some(v) = c.count(e, node, (0, 1_000_000)) {
                            restart.max_restarts = v.min(u32::MAX as u64) as u32;
                        }
                    }
                    "backoff_ms" => restart.backoff_ms = c.count(e, node, (0, 3_600_000)).unwrap_or(restart.backoff_ms),
                    "window_s" => restart.window_s = c.count(e, node, (1, 31_536_000)).unwrap_or(restart.window_s),
                    _ => {}
                }
            }
        }
        _ => c.report(restart_entry.value.at, node, "`restart` must be a policy name or a table"),
    }
    restart
}

fn parse_policy(c: &mut Checker<'_>, text: &str, at: At, node: Option<&str>) -> Option<RestartWhen> {
    match text {
        "never" => Some(RestartWhen::Never),
        "on-failure" => Some(RestartWhen::OnFailure),
        "always" => Some(RestartWhen::Always),
        other => {
            c.report(at, node, format!("unknown restart policy `{other}`, expected one of: {}", POLICIES.join(", ")));
            None
        }
    }
}

//! From a merged, spanned tree to a typed [`Pipeline`], collecting every problem.

use crate::diagnostics::{Diagnostic, Diagnostics, Location, SourceMap};
use crate::kinds::NodeKindDescriptor;
use crate::model::{BusSettings, Host, InputDecl, InputSource, NodeDecl, Pipeline, RestartPolicy, RestartWhen, Topic};
use crate::realtime::{Realtime, Scheduling, WaitStrategy};
use crate::tree::{At, Entry, Sv, SvKind};
use bus_types::TopicType;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

const TOP_KEYS: &[&str] = &["pipeline", "bus", "nodes", "hosts"];
const HOST_KEYS: &[&str] = &["zenoh", "serve"];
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
const REALTIME_KEYS: &[&str] = &["cpus", "policy", "priority", "nice", "lock_memory", "wait", "spin_us"];
const RESTART_KEYS: &[&str] = &["policy", "max_restarts", "backoff_ms", "window_s"];
const POLICIES: &[&str] = &["never", "on-failure", "always"];

struct Checker<'a> {
    sources: &'a SourceMap,
    diagnostics: Vec<Diagnostic>,
}

impl Checker<'_> {
    fn location(&self, at: At) -> Location {
        self.sources.locate(at.file, at.offset)
    }

    fn report(&mut self, at: At, node: Option<&str>, message: impl Into<String>) {
        let location = Some(self.location(at));
        self.diagnostics.push(Diagnostic { location, node: node.map(str::to_string), message: message.into() });
    }

    fn known_keys(&mut self, table: &Sv, allowed: &[&str], what: &str, node: Option<&str>) {
        for entry in table.entries().unwrap_or_default() {
            if !allowed.contains(&entry.key.as_str()) {
                self.report(
                    entry.key_at,
                    node,
                    format!("unknown field `{}` in {what}, expected one of: {}", entry.key, allowed.join(", ")),
                );
            }
        }
    }

    fn table<'t>(&mut self, entry: &'t Entry, node: Option<&str>) -> Option<&'t Sv> {
        if entry.value.entries().is_some() {
            Some(&entry.value)
        } else {
            self.report(
                entry.value.at,
                node,
                format!("`{}` must be a table, found a {}", entry.key, entry.value.type_name()),
            );
            None
        }
    }

    fn string(&mut self, entry: &Entry, node: Option<&str>) -> Option<String> {
        match &entry.value.kind {
            SvKind::String(s) => Some(s.clone()),
            _ => {
                self.report(
                    entry.value.at,
                    node,
                    format!("`{}` must be a string, found a {}", entry.key, entry.value.type_name()),
                );
                None
            }
        }
    }

    fn boolean(&mut self, entry: &Entry, node: Option<&str>) -> Option<bool> {
        match entry.value.kind {
            SvKind::Boolean(b) => Some(b),
            _ => {
                self.report(
                    entry.value.at,
                    node,
                    format!("`{}` must be true or false, found a {}", entry.key, entry.value.type_name()),
                );
                None
            }
        }
    }

    /// Everything reported so far, as the error, if anything was.
    fn finish(&mut self) -> Result<(), Diagnostics> {
        match self.diagnostics.is_empty() {
            true => Ok(()),
            false => Err(Diagnostics(std::mem::take(&mut self.diagnostics))),
        }
    }

    /// An integer in `min..=max`.
    fn count(&mut self, entry: &Entry, node: Option<&str>, (min, max): (i64, i64)) -> Option<u64> {
        match entry.value.kind {
            SvKind::Integer(v) if (min..=max).contains(&v) => Some(v as u64),
            SvKind::Integer(v) if v < min => {
                self.report(entry.value.at, node, format!("`{}` must be at least {min}, found {v}", entry.key));
                None
            }
            SvKind::Integer(v) => {
                self.report(entry.value.at, node, format!("`{}` must be at most {max}, found {v}", entry.key));
                None
            }
            _ => {
                self.report(
                    entry.value.at,
                    node,
                    format!("`{}` must be an integer, found a {}", entry.key, entry.value.type_name()),
                );
                None
            }
        }
    }
}

struct RawNode<'t> {
    id: String,
    key_at: At,
    kind: Option<&'t NodeKindDescriptor>,
    inputs: Vec<(&'t Entry, Option<String>)>,
    outputs: Vec<String>,
    config: serde_json::Value,
    restart: RestartPolicy,
    required: bool,
    shutdown_grace_ms: u64,
    realtime: Realtime,
    /// `host = "..."` and where it was written.
    host: Option<(String, At)>,
}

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

/// Letters, digits, `-` and `_`: what node ids and host names may hold.
fn is_plain_name(name: &str) -> bool {
    !name.is_empty() && name.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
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

/// Each node's `host`: a declared host, or the first host where the pipeline has hosts.
fn place_on_hosts(c: &mut Checker<'_>, raw_nodes: &mut [RawNode<'_>], hosts: &[Host]) {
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
fn check_served_topics(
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
            .min_by_key(|n| crate::load::edit_distance(n, &k))
            .filter(|n| crate::load::edit_distance(n, &k) <= 3);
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

/// `[hosts.<name>] zenoh = "tcp/10.0.0.1:7447"` (or a list of endpoints), in file order, each
/// with its `serve` topics and where they were written.
fn parse_hosts(c: &mut Checker<'_>, entry: &Entry) -> Vec<(Host, Vec<(String, At)>)> {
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

/// `realtime = { cpus = [1], policy = "fifo", priority = 20, nice = -5, lock_memory = true,
/// wait = "spin", spin_us = 200 }`, or `realtime = false`.
fn parse_realtime(c: &mut Checker<'_>, entry: &Entry, node: Option<&str>) -> Realtime {
    let mut rt = Realtime::default();
    // `realtime = false` (`--set infer.realtime=false`) switches a shipped table off.
    match entry.value.kind {
        SvKind::Boolean(false) => return rt,
        SvKind::Boolean(true) => {
            c.report(entry.value.at, node, "`realtime = true` asks for nothing; write a table (`realtime = { policy = \"fifo\", priority = 20 }`) or `false`");
            return rt;
        }
        _ => {}
    }
    let Some(table) = c.table(entry, node) else { return rt };
    c.known_keys(table, REALTIME_KEYS, "`realtime`", node);
    let (mut policy, mut priority, mut wait, mut spin_us) = (None, None, None, None);
    for e in table.entries().unwrap_or_default() {
        match e.key.as_str() {
            "cpus" => rt.cpus = parse_cpus(c, e, node),
            "policy" => policy = c.string(e, node).map(|p| (p, e.value.at)),
            "priority" => priority = c.count(e, node, (1, 99)).map(|p| (p as u8, e.value.at)),
            "nice" => rt.nice = signed(c, e, node, (-20, 19)).map(|v| v as i32).or(rt.nice),
            "lock_memory" => rt.lock_memory = c.boolean(e, node).unwrap_or(rt.lock_memory),
            "wait" => wait = c.string(e, node).map(|w| (w, e.value.at)),
            "spin_us" => spin_us = c.count(e, node, (1, 1_000_000)).map(|s| (s, e.value.at)),
            _ => {}
        }
    }
    if let Some(scheduling) = scheduling(c, policy, priority, node) {
        rt.scheduling = scheduling;
    }
    if let Some(strategy) = wait_strategy(c, wait, spin_us, node) {
        rt.wait = strategy;
    }
    rt
}

/// `cpus = [1, 3]`: distinct CPU numbers.
fn parse_cpus(c: &mut Checker<'_>, e: &Entry, node: Option<&str>) -> Vec<usize> {
    let SvKind::Array(items) = &e.value.kind else {
        c.report(e.value.at, node, format!("`cpus` must be an array of CPU numbers, found a {}", e.value.type_name()));
        return Vec::new();
    };
    let mut cpus = Vec::new();
    for item in items {
        match item.kind {
            SvKind::Integer(cpu) if (0..=4095).contains(&cpu) => {
                if cpus.contains(&(cpu as usize)) {
                    c.report(item.at, node, format!("cpu {cpu} is listed twice in `cpus`"));
                } else {
                    cpus.push(cpu as usize);
                }
            }
            _ => c.report(item.at, node, "`cpus` lists CPU numbers, 0 to 4095"),
        }
    }
    cpus
}

/// `policy` with its `priority`: FIFO needs one, the default policy takes none.
fn scheduling(
    c: &mut Checker<'_>,
    policy: Option<(String, At)>,
    priority: Option<(u8, At)>,
    node: Option<&str>,
) -> Option<Scheduling> {
    match policy.as_ref().map(|(p, at)| (p.as_str(), *at)) {
        None | Some(("other", _)) => {
            if let Some((_, at)) = priority {
                c.report(at, node, "`priority` applies to `policy = \"fifo\"` only (SCHED_OTHER has nice values)");
            }
            None
        }
        Some(("fifo", at)) => match priority {
            Some((p, _)) => Some(Scheduling::Fifo { priority: p }),
            None => {
                c.report(at, node, "`policy = \"fifo\"` needs a `priority` from 1 (lowest) to 99");
                None
            }
        },
        Some((other, at)) => {
            c.report(at, node, format!("unknown scheduling policy `{other}`, expected one of: other, fifo"));
            None
        }
    }
}

/// `wait` with its `spin_us`: only spinning takes one.
fn wait_strategy(
    c: &mut Checker<'_>,
    wait: Option<(String, At)>,
    spin_us: Option<(u64, At)>,
    node: Option<&str>,
) -> Option<WaitStrategy> {
    match wait.as_ref().map(|(w, at)| (w.as_str(), *at)) {
        None | Some(("park", _)) => {
            if let Some((_, at)) = spin_us {
                c.report(at, node, "`spin_us` applies to `wait = \"spin\"` only");
            }
            None
        }
        Some(("spin", _)) => Some(WaitStrategy::Spin { spin_us: spin_us.map(|(s, _)| s).unwrap_or(100) }),
        Some((other, at)) => {
            c.report(at, node, format!("unknown wait strategy `{other}`, expected one of: park, spin"));
            None
        }
    }
}

/// A signed integer in `min..=max`.
fn signed(c: &mut Checker<'_>, entry: &Entry, node: Option<&str>, (min, max): (i64, i64)) -> Option<i64> {
    match entry.value.kind {
        SvKind::Integer(v) if (min..=max).contains(&v) => Some(v),
        SvKind::Integer(v) => {
            c.report(entry.value.at, node, format!("`{}` must be from {min} to {max}, found {v}", entry.key));
            None
        }
        _ => {
            c.report(
                entry.value.at,
                node,
                format!("`{}` must be an integer, found a {}", entry.key, entry.value.type_name()),
            );
            None
        }
    }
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

/// Resolves inputs to topics, checks types, orders the nodes.
fn wire(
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

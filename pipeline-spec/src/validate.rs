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

    let mut name = top.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "pipeline".into());
    if let Some(entry) = tree.get("pipeline") {
        if let Some(table) = c.table(entry, None) {
            c.known_keys(table, PIPELINE_KEYS, "[pipeline]", None);
            if let Some(n) = table.get("name").and_then(|e| c.string(e, None)) {
                name = n;
            }
        }
    }

    let mut bus = BusSettings::default();
    if let Some(entry) = tree.get("bus") {
        if let Some(table) = c.table(entry, None) {
            c.known_keys(table, BUS_KEYS, "[bus]", None);
            for e in table.entries().unwrap_or_default() {
                if e.key == "transport" {
                    match c.string(e, None).as_deref() {
                        Some("iceoryx2") => bus.unix_sockets = false,
                        Some("unix-sockets") => bus.unix_sockets = true,
                        Some(other) => c.report(
                            e.value.at,
                            None,
                            format!("unknown transport `{other}`, expected \"iceoryx2\" or \"unix-sockets\""),
                        ),
                        None => {}
                    }
                    continue;
                }
                if e.key == "lockstep" || e.key == "backpressure" {
                    match e.value.kind {
                        SvKind::Boolean(v) if e.key == "lockstep" => bus.lockstep = v,
                        SvKind::Boolean(v) => bus.backpressure = Some(v),
                        _ => c.report(
                            e.value.at,
                            None,
                            format!("`{}` must be true or false, found a {}", e.key, e.value.type_name()),
                        ),
                    }
                    continue;
                }
                let target = match e.key.as_str() {
                    "buffer_size" => &mut bus.buffer_size,
                    "history" => &mut bus.history,
                    "spare_subscribers" => &mut bus.spare_subscribers,
                    "spare_nodes" => &mut bus.spare_nodes,
                    _ => continue,
                };
                // Every slot is a sample in shared memory for each subscriber: past these the
                // segments outgrow /dev/shm and nodes die of SIGBUS.
                let range = match e.key.as_str() {
                    "buffer_size" => (1, 65_536),
                    "history" => (0, 1024),
                    _ => (0, 64),
                };
                if let Some(v) = c.count(e, None, range) {
                    *target = v as usize;
                }
            }
        }
    }

    let parsed_hosts = tree.get("hosts").map(|entry| parse_hosts(&mut c, entry)).unwrap_or_default();
    let hosts: Vec<Host> = parsed_hosts.iter().map(|(h, _)| h.clone()).collect();
    if bus.lockstep && !hosts.is_empty() {
        let at = tree.get("hosts").map(|e| e.key_at).unwrap_or(tree.at);
        c.report(at, None, "lock-step cannot cross hosts (its gate is shared memory): drop `[hosts]` or `lockstep`");
    }

    let mut raw_nodes = Vec::new();
    match tree.get("nodes") {
        None => c.report(tree.at, None, "the pipeline has no `[nodes.<id>]` tables"),
        Some(entry) => {
            if let Some(table) = c.table(entry, None) {
                for node_entry in table.entries().unwrap_or_default() {
                    if let Some(raw) = check_node(&mut c, node_entry, kinds) {
                        raw_nodes.push(raw);
                    }
                }
            }
        }
    }

    for raw in &mut raw_nodes {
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
    let nodes = wire(&mut c, raw_nodes, external_topics);
    if !c.diagnostics.is_empty() {
        return Err(Diagnostics(c.diagnostics));
    }
    let (nodes, topics) = nodes;
    for (host, serve) in &parsed_hosts {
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
    if !c.diagnostics.is_empty() {
        return Err(Diagnostics(c.diagnostics));
    }
    let files = sources.paths().filter(|p| *p != Path::new("<--set>")).map(Path::to_path_buf).collect();
    Ok(Pipeline { name, files, bus, nodes, topics, hosts })
}

fn check_node<'t>(c: &mut Checker<'_>, entry: &'t Entry, kinds: &'t [NodeKindDescriptor]) -> Option<RawNode<'t>> {
    let id = entry.key.clone();
    let node = Some(id.as_str());
    if id.is_empty() || !id.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_') {
        c.report(entry.key_at, node, "node ids may contain only letters, digits, `-` and `_`");
    }
    let table = c.table(entry, node)?;
    c.known_keys(table, NODE_KEYS, "a node", node);
    // `enabled = false` (or `--set view.enabled=false`) leaves a node out of the run, as if its
    // table were not there: an optional part a user can switch off without editing the file.
    if let Some(e) = table.get("enabled") {
        match e.value.kind {
            SvKind::Boolean(true) => {}
            SvKind::Boolean(false) => return None,
            _ => {
                c.report(e.value.at, node, format!("`enabled` must be true or false, found a {}", e.value.type_name()));
                return None;
            }
        }
    }

    let kind = match table.get("kind") {
        None => {
            c.report(entry.key_at, node, "missing field `kind`");
            None
        }
        Some(kind_entry) => c.string(kind_entry, node).and_then(|k| {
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
        }),
    };

    let mut inputs = Vec::new();
    if let Some(inputs_entry) = table.get("inputs") {
        if let Some(inputs_table) = c.table(inputs_entry, node) {
            for input in inputs_table.entries().unwrap_or_default() {
                let source = c.string(input, node);
                inputs.push((input, source));
            }
        }
    }

    let mut outputs: Vec<String> =
        kind.map(|k| k.outputs.iter().map(|p| p.name.to_string()).collect()).unwrap_or_default();
    if let Some(outputs_entry) = table.get("outputs") {
        match &outputs_entry.value.kind {
            SvKind::Array(items) => {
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
                outputs = chosen;
            }
            _ => c.report(outputs_entry.value.at, node, "`outputs` must be a list of output names"),
        }
    }

    let mut config = serde_json::Value::Null;
    if let Some(k) = kind {
        let empty = Sv { at: entry.key_at, kind: SvKind::Table(Vec::new()) };
        let (config_sv, config_at) = match table.get("config") {
            Some(e) => (c.table(e, node).unwrap_or(&empty), e.key_at),
            None => (&empty, entry.key_at),
        };
        match (k.validate_config)(&config_sv.to_toml()) {
            Ok(value) => config = value,
            Err(issue) => {
                let (_, key_at, matched) = config_sv.find_path(&issue.path);
                let at = if matched > 0 { key_at.unwrap_or(config_at) } else { config_at };
                let field = if issue.path.is_empty() { String::new() } else { format!(" `{}`", issue.path.join(".")) };
                c.report(at, node, format!("invalid config{field} for kind `{}`: {}", k.kind, issue.message));
            }
        }
    }

    let mut restart = RestartPolicy::default();
    if let Some(restart_entry) = table.get("restart") {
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
                            if let Some(p) = c.string(e, node) {
                                if let Some(when) = parse_policy(c, &p, e.value.at, node) {
                                    restart.when = when;
                                }
                            }
                        }
                        "max_restarts" => {
                            if let Some(v) = c.count(e, node, (0, 1_000_000)) {
                                restart.max_restarts = v.min(u32::MAX as u64) as u32;
                            }
                        }
                        "backoff_ms" => {
                            if let Some(v) = c.count(e, node, (0, 3_600_000)) {
                                restart.backoff_ms = v;
                            }
                        }
                        "window_s" => {
                            if let Some(v) = c.count(e, node, (1, 31_536_000)) {
                                restart.window_s = v;
                            }
                        }
                        _ => {}
                    }
                }
            }
            _ => c.report(restart_entry.value.at, node, "`restart` must be a policy name or a table"),
        }
    }

    let mut required = true;
    if let Some(e) = table.get("required") {
        match e.value.kind {
            SvKind::Boolean(b) => required = b,
            _ => {
                c.report(e.value.at, node, format!("`required` must be true or false, found a {}", e.value.type_name()))
            }
        }
    }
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

/// `[hosts.<name>] zenoh = "tcp/10.0.0.1:7447"` (or a list of endpoints), in file order, each
/// with its `serve` topics and where they were written.
fn parse_hosts(c: &mut Checker<'_>, entry: &Entry) -> Vec<(Host, Vec<(String, At)>)> {
    let Some(table) = c.table(entry, None) else { return Vec::new() };
    let mut hosts = Vec::new();
    for host in table.entries().unwrap_or_default() {
        let name = host.key.clone();
        if name.is_empty() || !name.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_') {
            c.report(host.key_at, None, "host names may contain only letters, digits, `-` and `_`");
        }
        let Some(fields) = c.table(host, None) else { continue };
        c.known_keys(fields, HOST_KEYS, "a host", None);
        let zenoh = match fields.get("zenoh") {
            None => {
                c.report(
                    host.key_at,
                    None,
                    format!("host `{name}` needs `zenoh = \"tcp/<address>:<port>\"`, where its link listens"),
                );
                continue;
            }
            Some(e) => match &e.value.kind {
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
                        format!(
                            "`zenoh` must be an endpoint string or a list of them, found a {}",
                            e.value.type_name()
                        ),
                    );
                    continue;
                }
            },
        };
        for endpoint in &zenoh {
            if !endpoint.split_once('/').is_some_and(|(proto, addr)| !proto.is_empty() && addr.contains(':')) {
                let at = fields.get("zenoh").map(|e| e.value.at).unwrap_or(host.key_at);
                c.report(at, None, format!("`{endpoint}` is not a zenoh endpoint: write `<protocol>/<address>:<port>`, e.g. `tcp/10.0.0.1:7447`"));
            }
        }
        let mut serve = Vec::new();
        if let Some(e) = fields.get("serve") {
            match &e.value.kind {
                SvKind::Array(items) => {
                    for item in items {
                        match &item.kind {
                            SvKind::String(s) => serve.push((s.clone(), item.at)),
                            _ => c.report(item.at, None, "`serve` lists topics as strings (`infer.prediction`)"),
                        }
                    }
                }
                _ => c.report(e.value.at, None, "`serve` must be a list of topics (`[\"infer.prediction\"]`)"),
            }
        }
        hosts.push((Host { name, zenoh, serve: serve.iter().map(|(s, _)| s.clone()).collect() }, serve));
    }
    hosts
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
            "cpus" => match &e.value.kind {
                SvKind::Array(items) => {
                    for item in items {
                        match item.kind {
                            SvKind::Integer(cpu) if (0..=4095).contains(&cpu) => {
                                if rt.cpus.contains(&(cpu as usize)) {
                                    c.report(item.at, node, format!("cpu {cpu} is listed twice in `cpus`"));
                                } else {
                                    rt.cpus.push(cpu as usize);
                                }
                            }
                            _ => c.report(item.at, node, "`cpus` lists CPU numbers, 0 to 4095"),
                        }
                    }
                }
                _ => c.report(
                    e.value.at,
                    node,
                    format!("`cpus` must be an array of CPU numbers, found a {}", e.value.type_name()),
                ),
            },
            "policy" => policy = c.string(e, node).map(|p| (p, e.value.at)),
            "priority" => priority = c.count(e, node, (1, 99)).map(|p| (p as u8, e.value.at)),
            "nice" => {
                if let Some(v) = signed(c, e, node, (-20, 19)) {
                    rt.nice = Some(v as i32);
                }
            }
            "lock_memory" => match e.value.kind {
                SvKind::Boolean(b) => rt.lock_memory = b,
                _ => c.report(
                    e.value.at,
                    node,
                    format!("`lock_memory` must be true or false, found a {}", e.value.type_name()),
                ),
            },
            "wait" => wait = c.string(e, node).map(|w| (w, e.value.at)),
            "spin_us" => spin_us = c.count(e, node, (1, 1_000_000)).map(|s| (s, e.value.at)),
            _ => {}
        }
    }
    match policy.as_ref().map(|(p, at)| (p.as_str(), *at)) {
        None | Some(("other", _)) => {
            if let Some((_, at)) = priority {
                c.report(at, node, "`priority` applies to `policy = \"fifo\"` only (SCHED_OTHER has nice values)");
            }
        }
        Some(("fifo", at)) => match priority {
            Some((p, _)) => rt.scheduling = Scheduling::Fifo { priority: p },
            None => c.report(at, node, "`policy = \"fifo\"` needs a `priority` from 1 (lowest) to 99"),
        },
        Some((other, at)) => {
            c.report(at, node, format!("unknown scheduling policy `{other}`, expected one of: other, fifo"))
        }
    }
    match wait.as_ref().map(|(w, at)| (w.as_str(), *at)) {
        None | Some(("park", _)) => {
            if let Some((_, at)) = spin_us {
                c.report(at, node, "`spin_us` applies to `wait = \"spin\"` only");
            }
        }
        Some(("spin", _)) => rt.wait = WaitStrategy::Spin { spin_us: spin_us.map(|(s, _)| s).unwrap_or(100) },
        Some((other, at)) => {
            c.report(at, node, format!("unknown wait strategy `{other}`, expected one of: park, spin"))
        }
    }
    rt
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
    // Topic name -> (type, publisher); external topics have no publisher in this file.
    let mut produced: BTreeMap<String, (TopicType, String)> = BTreeMap::new();
    for (name, ty) in external_topics {
        produced.insert(name.clone(), (*ty, String::new()));
    }
    for node in &raw {
        let Some(kind) = node.kind else { continue };
        for output in &node.outputs {
            if let Some(port) = kind.outputs.iter().find(|p| p.name == output) {
                produced.insert(format!("{}.{}", node.id, output), (port.ty, node.id.clone()));
            }
        }
    }
    let node_ids: BTreeSet<&str> = raw.iter().map(|n| n.id.as_str()).collect();
    let kindless: BTreeSet<&str> = raw.iter().filter(|n| n.kind.is_none()).map(|n| n.id.as_str()).collect();

    let mut decls = Vec::new();
    let mut depends: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for node in &raw {
        let id = node.id.as_str();
        let Some(kind) = node.kind else { continue };
        let mut inputs = Vec::new();
        let mut seen_sources: BTreeMap<String, String> = BTreeMap::new();
        for (entry, source) in &node.inputs {
            let Some(source) = source else { continue };
            let declared = kind.inputs.iter().find(|p| p.name == entry.key);
            if declared.is_none() && !kind.accepts_any_input {
                let known: Vec<&str> = kind.inputs.iter().map(|p| p.name).collect();
                let expected = if known.is_empty() {
                    "it has no inputs".to_string()
                } else {
                    format!("expected one of: {}", known.join(", "))
                };
                c.report(
                    entry.key_at,
                    Some(id),
                    format!("kind `{}` has no input `{}`, {expected}", kind.kind, entry.key),
                );
                continue;
            }
            if source == "*" {
                if !kind.accepts_any_input {
                    c.report(
                        entry.value.at,
                        Some(id),
                        format!(
                            "input `{}`: `*` (every topic) is only accepted by kinds that take any input, like logger",
                            entry.key
                        ),
                    );
                    continue;
                }
                let topics: Vec<String> =
                    produced.iter().filter(|(_, (_, publisher))| publisher != id).map(|(t, _)| t.clone()).collect();
                for topic in &topics {
                    if let Some((_, publisher)) = produced.get(topic).filter(|(_, p)| !p.is_empty()) {
                        depends.entry(id.to_string()).or_default().insert(publisher.clone());
                    }
                }
                inputs.push(InputDecl { name: entry.key.clone(), source: InputSource::Wildcard, topics });
                continue;
            }
            let Some((src_node, src_output)) = source.split_once('.') else {
                c.report(
                    entry.value.at,
                    Some(id),
                    format!("input `{}` = \"{source}\": write the source as `node.output`", entry.key),
                );
                continue;
            };
            if !node_ids.contains(src_node) && !produced.contains_key(source.as_str()) {
                c.report(
                    entry.value.at,
                    Some(id),
                    format!("input `{}` reads from `{source}`, but there is no node `{src_node}`", entry.key),
                );
                continue;
            }
            let Some((ty, _)) = produced.get(source) else {
                if kindless.contains(src_node) {
                    // Its kind is unknown or missing (reported there): its outputs are unknown too.
                    continue;
                }
                let outputs: Vec<String> =
                    produced.keys().filter(|t| t.starts_with(&format!("{src_node}."))).cloned().collect();
                c.report(
                    entry.value.at,
                    Some(id),
                    format!(
                    "input `{}` reads from `{source}`, but node `{src_node}` has no output `{src_output}`; it has: {}",
                    entry.key, if outputs.is_empty() { "none".to_string() } else { outputs.join(", ") }),
                );
                continue;
            };
            if src_node == id {
                c.report(
                    entry.value.at,
                    Some(id),
                    format!("input `{}` reads the node's own output `{source}`", entry.key),
                );
                continue;
            }
            if let Some(port) = declared {
                if port.ty != *ty {
                    c.report(
                        entry.value.at,
                        Some(id),
                        format!("type mismatch: input `{}` takes {} but `{source}` carries {}", entry.key, port.ty, ty),
                    );
                    continue;
                }
            }
            if let Some(previous) = seen_sources.insert(source.clone(), entry.key.clone()) {
                c.report(
                    entry.value.at,
                    Some(id),
                    format!("duplicate input: `{source}` is already wired to input `{previous}`"),
                );
                continue;
            }
            if node_ids.contains(src_node) {
                depends.entry(id.to_string()).or_default().insert(src_node.to_string());
            }
            inputs.push(InputDecl {
                name: entry.key.clone(),
                source: InputSource::Topic(source.clone()),
                topics: vec![source.clone()],
            });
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
        decls.push(NodeDecl {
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
        });
    }

    // Kahn's algorithm, ties broken by file order, so shutdown order is predictable.
    let mut ordered: Vec<NodeDecl> = Vec::new();
    let mut remaining = decls;
    while !remaining.is_empty() {
        let done: BTreeSet<String> = ordered.iter().map(|n| n.id.clone()).collect();
        let ready = remaining.iter().position(|n| {
            depends
                .get(&n.id)
                .map(|deps| deps.iter().all(|d| done.contains(d) || !node_ids.contains(d.as_str())))
                .unwrap_or(true)
        });
        match ready {
            Some(i) => ordered.push(remaining.remove(i)),
            None => {
                // Name only the nodes on a cycle: drop, again and again, those nothing left
                // depends on (the logger downstream of it, a sink).
                let mut ids: Vec<&str> = remaining.iter().map(|n| n.id.as_str()).collect();
                loop {
                    let before = ids.len();
                    let all = ids.clone();
                    ids.retain(|id| {
                        all.iter().any(|other| depends.get(*other).is_some_and(|deps| deps.iter().any(|d| d == id)))
                    });
                    if ids.len() == before || ids.is_empty() {
                        break;
                    }
                }
                if ids.is_empty() {
                    ids = remaining.iter().map(|n| n.id.as_str()).collect();
                }
                let at = raw.iter().find(|r| r.id == ids[0]).map(|r| r.key_at).unwrap_or(At { file: 0, offset: 0 });
                c.report(at, Some(ids[0]), format!("the inputs form a cycle among nodes: {}", ids.join(", ")));
                break;
            }
        }
    }

    // Recorders (kinds reading any topic) go last, so they stop last and record what every other
    // node sent, summaries of sinks included.
    let is_recorder =
        |id: &str| raw.iter().find(|r| r.id == id).and_then(|r| r.kind).is_some_and(|k| k.accepts_any_input);
    let (recorders, mut ordered): (Vec<NodeDecl>, Vec<NodeDecl>) =
        ordered.into_iter().partition(|n| is_recorder(&n.id));
    ordered.extend(recorders);

    let mut topics: Vec<Topic> = produced
        .into_iter()
        .filter(|(_, (_, publisher))| !publisher.is_empty())
        .map(|(name, (ty, publisher))| Topic { name, ty, publisher, subscribers: Vec::new() })
        .collect();
    for node in &ordered {
        for input in &node.inputs {
            for topic_name in &input.topics {
                if let Some(topic) = topics.iter_mut().find(|t| &t.name == topic_name) {
                    topic.subscribers.push((node.id.clone(), input.name.clone()));
                }
            }
        }
    }
    (ordered, topics)
}

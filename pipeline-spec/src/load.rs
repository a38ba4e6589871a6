//! Reading a pipeline file and what it includes, then applying `--set` overrides.

use crate::diagnostics::{edit_distance, Diagnostic, Diagnostics, SourceMap};
use crate::kinds::NodeKindDescriptor;
use crate::model::Pipeline;
use crate::tree::{from_de_table, At, Entry, Sv, SvKind};
use std::path::{Path, PathBuf};

/// A `--set path=value` override: `transformer.config.max_age_ms=50`.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// `node.key.key`, or `bus.key` / `pipeline.key`.
    pub path: Vec<String>,
    /// The value as written; parsed as TOML, or taken as a string when it is not TOML.
    pub value: String,
}

/// A `--set` that is not `node.key=value`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OverrideError {
    #[error("override `{0}` has no `=`; write it as node.key=value")]
    NoEquals(String),
    #[error("override `{0}`: the path must name a node and a key, like source.config.speed=2.0")]
    NoNodeAndKey(String),
}

/// Parses `path=value` as given on the command line.
pub fn parse_override(text: &str) -> Result<Override, OverrideError> {
    let (path, value) = text.split_once('=').ok_or_else(|| OverrideError::NoEquals(text.to_string()))?;
    let path: Vec<String> = path.trim().split('.').map(|s| s.trim().to_string()).collect();
    if path.len() < 2 || path.iter().any(|s| s.is_empty()) {
        return Err(OverrideError::NoNodeAndKey(text.to_string()));
    }
    Ok(Override { path, value: value.trim().to_string() })
}

/// How to load a pipeline.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    pub overrides: Vec<Override>,
    /// Topics that exist outside the file (a running pipeline's, for `mpf attach`): inputs
    /// may read them and `*` includes them.
    pub external_topics: Vec<(String, bus_types::TopicType)>,
}

/// Loads, merges and validates a pipeline file against the given node kinds.
pub fn load_pipeline(
    path: &Path,
    kinds: &[NodeKindDescriptor],
    options: &LoadOptions,
) -> Result<Pipeline, Diagnostics> {
    let mut sources = SourceMap::default();
    let mut stack = Vec::new();
    let mut tree = load_with_includes(path, &mut sources, &mut stack).map_err(|d| Diagnostics(vec![d]))?;
    let unknown: Vec<Diagnostic> = options.overrides.iter().filter_map(|o| unknown_node(&tree, o)).collect();
    if !unknown.is_empty() {
        return Err(Diagnostics(unknown));
    }
    for over in &options.overrides {
        apply_override(&mut tree, over, &mut sources);
    }
    crate::validate::validate(&tree, &sources, kinds, path, &options.external_topics)
}

/// A `--set` for a node the pipeline does not have (a typo: `sorce.config.speed`) is an error
/// that names the nodes it has, not a new node without a kind. Setting a new node's `kind`
/// (`--set extra.kind=logger`) adds one.
fn unknown_node(tree: &Sv, over: &Override) -> Option<Diagnostic> {
    let path: &[String] = match over.path.first().map(String::as_str) {
        Some("bus" | "pipeline") | None => return None,
        Some("nodes") => &over.path[1..],
        Some(_) => &over.path,
    };
    let (node, rest) = path.split_first()?;
    let nodes: Vec<&str> =
        tree.get("nodes").and_then(|n| n.value.entries()).map(|e| e.iter().map(|e| e.key.as_str()).collect())?;
    if nodes.contains(&node.as_str()) || rest.first().is_some_and(|k| k == "kind") {
        return None;
    }
    let nearest = nodes.iter().min_by_key(|n| edit_distance(n, node)).filter(|n| edit_distance(n, node) <= 2);
    let hint = nearest.map(|n| format!("did you mean `{n}`? ")).unwrap_or_default();
    Some(Diagnostic {
        location: None,
        node: None,
        message: format!(
            "--set {}={}: the pipeline has no node `{node}`; {hint}its nodes: {} (to add a node, set its kind first: --set {node}.kind=...)",
            over.path.join("."),
            over.value,
            nodes.join(", ")
        ),
    })
}

fn apply_override(tree: &mut Sv, over: &Override, sources: &mut SourceMap) {
    let text = format!("{}={}", over.path.join("."), over.value);
    let value_offset = text.len() - over.value.len();
    let file = sources.add(PathBuf::from("<--set>"), text);
    let at = At { file, offset: value_offset };
    // Parsed as the value of a one-key table so every TOML value kind is accepted; anything
    // that is not TOML (`--set source.config.file=a.mcap`) is taken as a plain string.
    let wrapped = format!("v = {}", over.value);
    let kind = toml::de::DeTable::parse(&wrapped)
        .ok()
        .and_then(|table| from_de_table(file, table.get_ref(), 0).get("v").map(|e| e.value.kind.clone()))
        .unwrap_or_else(|| SvKind::String(over.value.clone()));
    let value = Sv { at, kind };
    let mut path = over.path.clone();
    if path[0] != "bus" && path[0] != "pipeline" && path[0] != "nodes" {
        path.insert(0, "nodes".to_string());
    }
    tree.set_path(&path, value);
}

fn load_with_includes(path: &Path, sources: &mut SourceMap, stack: &mut Vec<PathBuf>) -> Result<Sv, Diagnostic> {
    let canonical = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    if stack.contains(&canonical) {
        let chain: Vec<String> = stack.iter().chain([&canonical]).map(|p| p.display().to_string()).collect();
        return Err(Diagnostic {
            location: None,
            node: None,
            message: format!("include cycle: {}", chain.join(" -> ")),
        });
    }
    let text = std::fs::read_to_string(path).map_err(|e| Diagnostic {
        location: None,
        node: None,
        message: format!("cannot read pipeline file {}: {e}", path.display()),
    })?;
    let file = sources.add(path.to_path_buf(), text);
    let text = sources.text(file).to_string();
    let parsed = toml::de::DeTable::parse(&text).map_err(|e| Diagnostic {
        location: e.span().map(|span| sources.locate(file, span.start)),
        node: None,
        message: format!("invalid TOML: {}", e.message().trim()),
    })?;
    let own = from_de_table(file, parsed.get_ref(), 0);

    stack.push(canonical);
    let mut merged: Option<Sv> = None;
    if let Some(include) = own.get("include") {
        let items: Vec<&Sv> = match &include.value.kind {
            SvKind::Array(items) => items.iter().collect(),
            SvKind::String(_) => vec![&include.value],
            _ => {
                return Err(Diagnostic {
                    location: Some(sources.locate(file, include.value.at.offset)),
                    node: None,
                    message: "`include` must be a file name or a list of file names".into(),
                })
            }
        };
        for item in items {
            let SvKind::String(name) = &item.kind else {
                return Err(Diagnostic {
                    location: Some(sources.locate(file, item.at.offset)),
                    node: None,
                    message: format!("`include` entries must be strings, found a {}", item.type_name()),
                });
            };
            let base_dir = path.parent().unwrap_or(Path::new("."));
            let included_path = base_dir.join(name);
            if !included_path.exists() {
                return Err(Diagnostic {
                    location: Some(sources.locate(file, item.at.offset)),
                    node: None,
                    message: format!("included file `{}` does not exist", included_path.display()),
                });
            }
            let included = load_with_includes(&included_path, sources, stack)?;
            match &mut merged {
                Some(m) => m.merge(included),
                None => merged = Some(included),
            }
        }
    }
    stack.pop();

    let mut own = own;
    if let SvKind::Table(entries) = &mut own.kind {
        entries.retain(|e: &Entry| e.key != "include");
    }
    Ok(match merged {
        Some(mut base) => {
            base.merge(own);
            base
        }
        None => own,
    })
}

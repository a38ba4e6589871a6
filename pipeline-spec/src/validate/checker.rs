//! The checker every pass reports through (typed reads of the tree that report what is wrong
//! where, and never stop at the first problem) and the node as the passes hand it on.

use crate::diagnostics::{Diagnostic, Diagnostics, Location, SourceMap};
use crate::kinds::NodeKindDescriptor;
use crate::model::RestartPolicy;
use crate::realtime::Realtime;
use crate::tree::{At, Entry, Sv, SvKind};

pub(super) struct Checker<'a> {
    pub(super) sources: &'a SourceMap,
    pub(super) diagnostics: Vec<Diagnostic>,
}

impl Checker<'_> {
    pub(super) fn location(&self, at: At) -> Location {
        self.sources.locate(at.file, at.offset)
    }

    pub(super) fn report(&mut self, at: At, node: Option<&str>, message: impl Into<String>) {
        let location = Some(self.location(at));
        self.diagnostics.push(Diagnostic { location, node: node.map(str::to_string), message: message.into() });
    }

    pub(super) fn known_keys(&mut self, table: &Sv, allowed: &[&str], what: &str, node: Option<&str>) {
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

    pub(super) fn table<'t>(&mut self, entry: &'t Entry, node: Option<&str>) -> Option<&'t Sv> {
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

    pub(super) fn string(&mut self, entry: &Entry, node: Option<&str>) -> Option<String> {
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

    pub(super) fn boolean(&mut self, entry: &Entry, node: Option<&str>) -> Option<bool> {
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
    pub(super) fn finish(&mut self) -> Result<(), Diagnostics> {
        match self.diagnostics.is_empty() {
            true => Ok(()),
            false => Err(Diagnostics(std::mem::take(&mut self.diagnostics))),
        }
    }

    /// An integer in `min..=max`.
    pub(super) fn count(&mut self, entry: &Entry, node: Option<&str>, (min, max): (i64, i64)) -> Option<u64> {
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

pub(super) struct RawNode<'t> {
    pub(super) id: String,
    pub(super) key_at: At,
    pub(super) kind: Option<&'t NodeKindDescriptor>,
    pub(super) inputs: Vec<(&'t Entry, Option<String>)>,
    pub(super) outputs: Vec<String>,
    pub(super) config: serde_json::Value,
    pub(super) restart: RestartPolicy,
    pub(super) required: bool,
    pub(super) shutdown_grace_ms: u64,
    pub(super) realtime: Realtime,
    /// `host = "..."` and where it was written.
    pub(super) host: Option<(String, At)>,
}

/// Letters, digits, `-` and `_`: what node ids and host names may hold.
pub(super) fn is_plain_name(name: &str) -> bool {
    !name.is_empty() && name.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
}

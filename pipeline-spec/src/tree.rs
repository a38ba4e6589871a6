//! A TOML value tree in which every key and value remembers where it was written.
//!
//! Includes and `--set` overrides are merged at this level, so after merging each value still
//! points at the file that last set it.

use toml::de::{DeTable, DeValue};

/// A file index (into the [`crate::SourceMap`]) and a byte offset into it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct At {
    pub file: usize,
    pub offset: usize,
}

/// One key of a table: its name, where the key was written, and its value.
#[derive(Debug, Clone)]
pub struct Entry {
    pub key: String,
    pub key_at: At,
    pub value: Sv,
}

/// A spanned TOML value.
#[derive(Debug, Clone)]
pub struct Sv {
    pub at: At,
    pub kind: SvKind,
}

#[derive(Debug, Clone)]
pub enum SvKind {
    String(String),
    Integer(i64),
    Float(f64),
    Boolean(bool),
    Datetime(String),
    Array(Vec<Sv>),
    Table(Vec<Entry>),
}

impl Sv {
    /// The entries of a table value, or `None` for any other value.
    pub fn entries(&self) -> Option<&[Entry]> {
        match &self.kind {
            SvKind::Table(entries) => Some(entries),
            _ => None,
        }
    }

    /// The entry `key` of a table value.
    pub fn get(&self, key: &str) -> Option<&Entry> {
        self.entries()?.iter().find(|e| e.key == key)
    }

    /// TOML's own name for the value's type, for messages.
    pub fn type_name(&self) -> &'static str {
        match self.kind {
            SvKind::String(_) => "string",
            SvKind::Integer(_) => "integer",
            SvKind::Float(_) => "float",
            SvKind::Boolean(_) => "boolean",
            SvKind::Datetime(_) => "datetime",
            SvKind::Array(_) => "array",
            SvKind::Table(_) => "table",
        }
    }

    /// The plain TOML value (positions dropped), for deserialising node configs.
    pub fn to_toml(&self) -> toml::Value {
        match &self.kind {
            SvKind::String(s) => toml::Value::String(s.clone()),
            SvKind::Integer(i) => toml::Value::Integer(*i),
            SvKind::Float(f) => toml::Value::Float(*f),
            SvKind::Boolean(b) => toml::Value::Boolean(*b),
            SvKind::Datetime(d) => {
                d.parse().map(toml::Value::Datetime).unwrap_or_else(|_| toml::Value::String(d.clone()))
            }
            SvKind::Array(items) => toml::Value::Array(items.iter().map(Sv::to_toml).collect()),
            SvKind::Table(entries) => {
                let mut table = toml::Table::new();
                for e in entries {
                    table.insert(e.key.clone(), e.value.to_toml());
                }
                toml::Value::Table(table)
            }
        }
    }

    /// Follows a path of table keys; returns the deepest value found and how many keys matched.
    pub fn find_path<'a>(&'a self, path: &[String]) -> (&'a Sv, Option<At>, usize) {
        let mut current = self;
        let mut key_at = None;
        for (depth, key) in path.iter().enumerate() {
            let next = match &current.kind {
                SvKind::Table(_) => current.get(key).map(|e| (Some(e.key_at), &e.value)),
                SvKind::Array(items) => key.parse::<usize>().ok().and_then(|i| items.get(i)).map(|v| (Some(v.at), v)),
                _ => None,
            };
            match next {
                Some((at, value)) => {
                    key_at = at;
                    current = value;
                }
                None => return (current, key_at, depth),
            }
        }
        (current, key_at, path.len())
    }

    /// Merges `overlay` into `self`: tables merge key by key, anything else is replaced.
    pub fn merge(&mut self, overlay: Sv) {
        match (&mut self.kind, overlay.kind) {
            (SvKind::Table(base), SvKind::Table(over)) => {
                for entry in over {
                    match base.iter_mut().find(|e| e.key == entry.key) {
                        Some(existing) => {
                            existing.key_at = entry.key_at;
                            existing.value.merge(entry.value);
                        }
                        None => base.push(entry),
                    }
                }
            }
            (_, kind) => {
                self.kind = kind;
                self.at = overlay.at;
            }
        }
    }

    /// Sets `path` to `value`, creating intermediate tables.
    pub fn set_path(&mut self, path: &[String], value: Sv) {
        let Some((first, rest)) = path.split_first() else {
            *self = value;
            return;
        };
        if !matches!(self.kind, SvKind::Table(_)) {
            self.kind = SvKind::Table(Vec::new());
        }
        let SvKind::Table(entries) = &mut self.kind else { unreachable!() };
        if let Some(entry) = entries.iter_mut().find(|e| &e.key == first) {
            entry.value.set_path(rest, value);
            return;
        }
        let at = value.at;
        let mut child = Sv { at, kind: SvKind::Table(Vec::new()) };
        child.set_path(rest, value);
        entries.push(Entry { key: first.clone(), key_at: at, value: child });
    }
}

/// Converts toml's spanned parse tree into ours, tagging every position with `file`.
pub fn from_de_table(file: usize, table: &DeTable<'_>, at: usize) -> Sv {
    let entries = table
        .iter()
        .map(|(key, value)| Entry {
            key: key.get_ref().to_string(),
            key_at: At { file, offset: key.span().start },
            value: from_de_value(file, value.get_ref(), value.span().start),
        })
        .collect();
    Sv { at: At { file, offset: at }, kind: SvKind::Table(entries) }
}

fn from_de_value(file: usize, value: &DeValue<'_>, offset: usize) -> Sv {
    let at = At { file, offset };
    let kind = match value {
        DeValue::String(s) => SvKind::String(s.to_string()),
        DeValue::Integer(i) => match i64::from_str_radix(&i.as_str().replace('_', ""), i.radix()) {
            Ok(v) => SvKind::Integer(v),
            Err(_) => SvKind::String(i.as_str().to_string()),
        },
        DeValue::Float(f) => {
            let text = f.as_str().replace('_', "");
            let v = match text.as_str() {
                "inf" | "+inf" => f64::INFINITY,
                "-inf" => f64::NEG_INFINITY,
                "nan" | "+nan" | "-nan" => f64::NAN,
                t => t.parse().unwrap_or(f64::NAN),
            };
            SvKind::Float(v)
        }
        DeValue::Boolean(b) => SvKind::Boolean(*b),
        DeValue::Datetime(d) => SvKind::Datetime(d.to_string()),
        DeValue::Array(items) => {
            SvKind::Array(items.iter().map(|v| from_de_value(file, v.get_ref(), v.span().start)).collect())
        }
        DeValue::Table(table) => return from_de_table(file, table, offset),
    };
    Sv { at, kind }
}

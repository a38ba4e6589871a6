//! The protobuf view of every sample type, from the same field lists as the JSON view
//! (`views.rs`): field `n` is the `n`-th entry of the list (from 1), so a field cannot be
//! numbered one way in a file and read another. `mpf.MocapFrame.v1` is the message
//! `mpf.v1.MocapFrame`; its schema is a `FileDescriptorSet` (prost-types' messages), so
//! Foxglove and Python's `mcap-protobuf-support` decode our channels without mpf.
//!
//! Encoding follows proto3: a scalar equal to zero (bit for bit: `-0.0` is written) and an
//! empty name are left out, fixed arrays of numbers are packed, a filled array is its filled
//! prefix as a repeated field, a derived value (`valid` of a body) is written for readers and
//! never read back. Reading accepts what proto3 allows (packed or not, fields in any order,
//! unknown fields skipped) and names the field of what is wrong.

use super::field::{read_repeated, write_repeated, JsonField};
use super::list::{FieldList, JsonRecord};
use super::wire::{get_varint, skip, Described, ProtoError, ProtoKind, Wire};
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};
use serde_json::Value;

/// A record's message name: its Rust type's own name.
pub(crate) fn message_name<S>() -> &'static str {
    let full = std::any::type_name::<S>();
    full.rsplit("::").next().unwrap_or(full)
}

/// Adds `S`'s message (and those it holds) to the file.
pub(crate) fn describe_record<S: JsonRecord>(file: &mut Described) {
    let name = message_name::<S>();
    if !file.named.insert(name) {
        return;
    }
    let mut visit = Describe { file, fields: Vec::new() };
    S::fields(&mut visit);
    let fields = visit.fields;
    file.messages.push(DescriptorProto { name: Some(name.into()), field: fields, ..Default::default() });
}

struct Describe<'f> {
    file: &'f mut Described,
    fields: Vec<FieldDescriptorProto>,
}

impl Describe<'_> {
    fn add(&mut self, key: &'static str, kind: ProtoKind) {
        let number = self.fields.len() as i32 + 1;
        let (label, kind) = match kind {
            ProtoKind::Repeated(of) => (Label::Repeated, *of),
            single => (Label::Optional, single),
        };
        let mut field = FieldDescriptorProto {
            name: Some(key.into()),
            number: Some(number),
            label: Some(label as i32),
            json_name: Some(key.into()),
            ..Default::default()
        };
        match kind {
            ProtoKind::Scalar(ty) => field.r#type = Some(ty as i32),
            ProtoKind::Message(name, describe) => {
                field.r#type = Some(Type::Message as i32);
                field.type_name = Some(format!(".{}.{name}", self.file.package));
                describe(self.file);
            }
            ProtoKind::Repeated(_) => unreachable!("no array of arrays in a sample"),
        }
        self.fields.push(field);
    }
}

impl<S> FieldList<S> for Describe<'_> {
    fn field_as<T: JsonField>(&mut self, key: &'static str, _: fn(&mut S) -> &mut T, _: fn() -> Value) {
        self.add(key, T::proto_kind());
    }
    fn filled<T: JsonField, const N: usize>(
        &mut self,
        key: &'static str,
        _: &'static str,
        _: fn(&mut S) -> (&mut [T; N], &mut u32),
    ) {
        self.add(key, ProtoKind::Repeated(Box::new(T::proto_kind())));
    }
    fn derived<T: JsonField>(&mut self, key: &'static str, _: fn(&S) -> T) {
        self.add(key, T::proto_kind());
    }
}

/// The schema of a top-level sample: one file, package `mpf.v<version>`, serialised as a
/// `FileDescriptorSet` (what MCAP's `protobuf` schema encoding holds).
pub(crate) fn file_descriptor_set<S: JsonRecord>(type_name: &str) -> Vec<u8> {
    let (package, _) = proto_name_parts(type_name);
    let mut file = Described { package: package.clone(), ..Default::default() };
    describe_record::<S>(&mut file);
    let proto = FileDescriptorProto {
        name: Some(format!("{}/{}.proto", package.replace('.', "/"), message_name::<S>())),
        package: Some(package),
        message_type: file.messages,
        syntax: Some("proto3".into()),
        ..Default::default()
    };
    prost::Message::encode_to_vec(&FileDescriptorSet { file: vec![proto] })
}

/// `mpf.MocapFrame.v1` -> (`mpf.v1`, `MocapFrame`).
fn proto_name_parts(type_name: &str) -> (String, String) {
    let mut parts = type_name.rsplitn(2, '.');
    let version = parts.next().unwrap_or_default();
    let rest = parts.next().unwrap_or_default();
    let (prefix, message) = rest.rsplit_once('.').unwrap_or(("", rest));
    (format!("{prefix}.{version}"), message.to_string())
}

/// The protobuf message name of a bus type name: `mpf.MocapFrame.v1` -> `mpf.v1.MocapFrame`.
pub fn proto_message_name(type_name: &str) -> String {
    let (package, message) = proto_name_parts(type_name);
    format!("{package}.{message}")
}

/// Whether `name` is [`proto_message_name`] of `type_name`, without building it: readers ask
/// this of every channel's schema name, and a recording has many.
pub fn is_proto_message_name(type_name: &str, name: &str) -> bool {
    let Some((rest, version)) = type_name.rsplit_once('.') else { return false };
    let (prefix, message) = rest.rsplit_once('.').unwrap_or(("", rest));
    name.strip_prefix(prefix)
        .and_then(|n| n.strip_prefix('.'))
        .and_then(|n| n.strip_prefix(version))
        .and_then(|n| n.strip_prefix('.'))
        .is_some_and(|n| n == message)
}

/// Writes a record's fields (the body of its message).
pub(crate) fn write_record<S: JsonRecord>(sample: &S, out: &mut Vec<u8>) {
    let mut copy = *sample;
    S::fields(&mut Write { number: 0, sample: &mut copy, out });
}

struct Write<'a, S> {
    number: u32,
    sample: &'a mut S,
    out: &'a mut Vec<u8>,
}

impl<S> FieldList<S> for Write<'_, S> {
    fn field_as<T: JsonField>(&mut self, _: &'static str, at: fn(&mut S) -> &mut T, _: fn() -> Value) {
        self.number += 1;
        at(self.sample).write_proto_field(self.number, self.out);
    }
    fn filled<T: JsonField, const N: usize>(
        &mut self,
        _: &'static str,
        _: &'static str,
        at: fn(&mut S) -> (&mut [T; N], &mut u32),
    ) {
        self.number += 1;
        let (items, count) = at(self.sample);
        write_repeated(&items[..(*count as usize).min(N)], self.number, self.out);
    }
    fn derived<T: JsonField>(&mut self, _: &'static str, of: fn(&S) -> T) {
        self.number += 1;
        of(self.sample).write_proto_field(self.number, self.out);
    }
}

/// Reads a record from the body of its message.
pub(crate) fn read_record<S: JsonRecord>(mut buf: &[u8]) -> Result<S, ProtoError> {
    let mut sample = S::default();
    let mut seen = [0usize; 16];
    while !buf.is_empty() {
        let key = get_varint(&mut buf)?;
        let (number, wire) = ((key >> 3) as usize, Wire::of(key & 7)?);
        let mut visit = ReadNth {
            index: number.wrapping_sub(1),
            at: 0,
            wire,
            buf: &mut buf,
            sample: &mut sample,
            seen: &mut seen,
            result: None,
        };
        S::fields(&mut visit);
        match visit.result {
            Some(Err((key, mut e))) => {
                e.path = if e.path.is_empty() { key.to_string() } else { format!("{key}.{}", e.path) };
                return Err(e);
            }
            Some(Ok(())) => {}
            // Not a field of this type (a newer writer's, or a derived one): skipped.
            None => skip(wire, &mut buf)?,
        }
    }
    Ok(sample)
}

/// Reads one occurrence of the field numbered `index + 1`.
struct ReadNth<'a, 'b, S> {
    index: usize,
    at: usize,
    wire: Wire,
    buf: &'a mut &'b [u8],
    sample: &'a mut S,
    /// Entries read so far of each field (fixed arrays fill on from there).
    seen: &'a mut [usize; 16],
    result: Option<Result<(), (&'static str, ProtoError)>>,
}

impl<S> ReadNth<'_, '_, S> {
    /// Whether the field being visited is the one to read (a record has at most 16 fields,
    /// so `index` is then within `seen`).
    fn here(&mut self) -> bool {
        self.at += 1;
        self.at - 1 == self.index
    }
}

impl<S> FieldList<S> for ReadNth<'_, '_, S> {
    fn field_as<T: JsonField>(&mut self, key: &'static str, at: fn(&mut S) -> &mut T, _: fn() -> Value) {
        if self.here() {
            let read = at(self.sample).read_proto_field(self.wire, self.buf, &mut self.seen[self.index]);
            self.result = Some(read.map_err(|e| (key, e)));
        }
    }
    fn filled<T: JsonField, const N: usize>(
        &mut self,
        key: &'static str,
        noun: &'static str,
        at: fn(&mut S) -> (&mut [T; N], &mut u32),
    ) {
        if self.here() {
            let (items, count) = at(self.sample);
            let read = read_repeated(items, count, self.wire, self.buf, noun);
            self.result = Some(read.map_err(|e| (key, e)));
        }
    }
    fn derived<T: JsonField>(&mut self, _: &'static str, _: fn(&S) -> T) {
        // Left unset: the caller skips the value.
        self.here();
    }
}

//! A struct's JSON view from one list of its fields: every way of writing, reading and
//! describing it is a visitor over that list, so a field cannot be written under one name,
//! read under another and left out of the schema.

use super::field::{err, field, write_array, write_serde, JsonField, Path, PrefixVisitor, Seed};
use super::list::{FieldList, JsonRecord};
use super::proto::{describe_record, message_name, read_record, write_record};
use super::wire::{expect_wire, get_len, put_len_delimited, ProtoError, ProtoKind, Wire};
use super::JsonError;
use crate::layout::{FieldKind, FieldLayout, RecordLayout};
use serde::de::{self, DeserializeSeed, Deserializer, IgnoredAny, MapAccess, Visitor};
use serde_json::{json, Map, Value};
use std::marker::PhantomData;

fn filled_prefix<T, const N: usize>(items: &[T; N], count: u32) -> &[T] {
    // A corrupt count from a foreign writer is clamped.
    &items[..(count as usize).min(N)]
}

/// The records' own views: every record is a value of the views that hold it.
impl<S: JsonRecord> JsonField for S {
    fn to_value(&self) -> Value {
        let mut writer = ToValue { sample: *self, map: Map::new() };
        S::fields(&mut writer);
        Value::Object(writer.map)
    }

    fn write_bytes(&self, out: &mut Vec<u8>) {
        let keys = Keys::of::<S>();
        let mut copy = *self;
        out.push(b'{');
        let (order, len) = keys.sorted();
        for (n, &index) in order[..len].iter().enumerate() {
            if n > 0 {
                out.push(b',');
            }
            write_serde(&keys.keys[index], out);
            out.push(b':');
            S::fields(&mut WriteNth { index, at: 0, sample: &mut copy, out });
        }
        out.push(b'}');
    }

    fn from_value(value: &Value, path: &Path) -> Result<Self, JsonError> {
        let mut reader = FromValue { value, path, sample: S::default(), error: None };
        S::fields(&mut reader);
        match reader.error {
            Some(e) => Err(e),
            None => Ok(reader.sample),
        }
    }

    fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_map(RecordVisitor::<S>(PhantomData))
    }

    fn schema() -> Value {
        let mut schema = Schema { properties: Map::new(), required: Vec::new() };
        S::fields(&mut schema);
        json!({"type": "object", "required": schema.required, "properties": schema.properties})
    }

    fn layout() -> FieldKind {
        FieldKind::Record(record_layout::<S>())
    }

    const WIRE: Wire = Wire::Len;
    fn proto_kind() -> ProtoKind {
        ProtoKind::Message(message_name::<S>(), describe_record::<S>)
    }
    fn write_proto_value(&self, out: &mut Vec<u8>) {
        put_len_delimited(out, |out| write_record(self, out));
    }
    fn read_proto_value(wire: Wire, buf: &mut &[u8]) -> Result<Self, ProtoError> {
        expect_wire(wire, Wire::Len)?;
        read_record(get_len(buf)?)
    }
}

/// Where each field of `S` sits in its bytes ([`crate::layout`]).
pub(crate) fn record_layout<S: JsonRecord>() -> RecordLayout {
    let mut visit = LayoutOf { sample: S::default(), fields: Vec::new() };
    S::fields(&mut visit);
    RecordLayout { size: core::mem::size_of::<S>(), fields: visit.fields }
}

/// Finds each field's offset from where its accessor points in a default record.
struct LayoutOf<S> {
    sample: S,
    fields: Vec<FieldLayout>,
}

impl<S> LayoutOf<S> {
    fn base(&self) -> usize {
        &self.sample as *const S as usize
    }
}

impl<S> FieldList<S> for LayoutOf<S> {
    fn field_as<T: JsonField>(&mut self, key: &'static str, at: fn(&mut S) -> &mut T, _: fn() -> Value) {
        let base = self.base();
        let offset = at(&mut self.sample) as *const T as usize - base;
        self.fields.push(FieldLayout { name: key, offset, kind: T::layout() });
    }
    fn filled<T: JsonField, const N: usize>(
        &mut self,
        key: &'static str,
        _: &'static str,
        at: fn(&mut S) -> (&mut [T; N], &mut u32),
    ) {
        let base = self.base();
        let (items, count) = at(&mut self.sample);
        let (items, count) = (items as *const [T; N] as usize - base, count as *const u32 as usize - base);
        let kind = FieldKind::Array { of: Box::new(T::layout()), len: N };
        self.fields.push(FieldLayout { name: key, offset: items, kind });
        let offset = count;
        // The struct's own name for the count: `n_bodies` beside `bodies`.
        let name: &'static str = COUNT_NAMES
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, n)| *n)
            .unwrap_or_else(|| panic!("filled array `{key}` has no count name in COUNT_NAMES"));
        self.fields.push(FieldLayout { name, offset, kind: u32::layout() });
    }
    fn derived<T: JsonField>(&mut self, _: &'static str, _: fn(&S) -> T) {}
}

/// The count field of every filled array, by the array's key (names must be `'static`).
const COUNT_NAMES: [(&str, &str); 2] = [("stamps", "n_stamps"), ("bodies", "n_bodies")];

/// The properties of a record's schema, for the bus types' top-level schemas.
pub(crate) fn schema_properties<S: JsonRecord>() -> Map<String, Value> {
    let mut schema = Schema { properties: Map::new(), required: Vec::new() };
    S::fields(&mut schema);
    schema.properties
}

struct ToValue<S> {
    sample: S,
    map: Map<String, Value>,
}

impl<S> FieldList<S> for ToValue<S> {
    fn field_as<T: JsonField>(&mut self, key: &'static str, at: fn(&mut S) -> &mut T, _: fn() -> Value) {
        self.map.insert(key.into(), at(&mut self.sample).to_value());
    }
    fn filled<T: JsonField, const N: usize>(
        &mut self,
        key: &'static str,
        _: &'static str,
        at: fn(&mut S) -> (&mut [T; N], &mut u32),
    ) {
        let (items, count) = at(&mut self.sample);
        let values = filled_prefix(items, *count).iter().map(T::to_value).collect();
        self.map.insert(key.into(), Value::Array(values));
    }
    fn derived<T: JsonField>(&mut self, key: &'static str, of: fn(&S) -> T) {
        self.map.insert(key.into(), of(&self.sample).to_value());
    }
}

/// A record's keys in list order, for writing them sorted. Records are small; more fields
/// than this is a programming error that every record's tests hit.
struct Keys {
    keys: [&'static str; Keys::MAX],
    len: usize,
}

impl Keys {
    const MAX: usize = 16;

    fn of<S: JsonRecord>() -> Keys {
        let mut keys = Keys { keys: [""; Keys::MAX], len: 0 };
        S::fields(&mut ByKey(&mut keys));
        keys
    }

    fn push(&mut self, key: &'static str) {
        assert!(self.len < Keys::MAX, "a JSON record has more than {} fields", Keys::MAX);
        self.keys[self.len] = key;
        self.len += 1;
    }

    /// Indices in key order: the order serde_json writes a map's keys in.
    fn sorted(&self) -> ([usize; Keys::MAX], usize) {
        let mut order = [0; Keys::MAX];
        for (i, slot) in order.iter_mut().enumerate().take(self.len) {
            *slot = i;
        }
        order[..self.len].sort_unstable_by_key(|&i| self.keys[i]);
        (order, self.len)
    }
}

impl KeyVisit for Keys {
    fn key(&mut self, key: &'static str, _: Reading) {
        self.push(key);
    }
}

/// How a field is read.
#[derive(Clone, Copy, PartialEq)]
enum Reading {
    Required,
    Optional,
    Never,
}

/// A visit that needs only each field's key and how it is read (the keys to sort, the key to
/// find, the required keys to check).
trait KeyVisit {
    fn key(&mut self, key: &'static str, reading: Reading);
}

/// A [`KeyVisit`] as a field list.
struct ByKey<'v, V>(&'v mut V);

impl<S, V: KeyVisit> FieldList<S> for ByKey<'_, V> {
    fn field_as<T: JsonField>(&mut self, key: &'static str, _: fn(&mut S) -> &mut T, _: fn() -> Value) {
        self.0.key(key, Reading::Required);
    }
    fn optional<T: JsonField>(&mut self, key: &'static str, _: fn(&mut S) -> &mut T, _: fn() -> Value) {
        self.0.key(key, Reading::Optional);
    }
    fn filled<T: JsonField, const N: usize>(
        &mut self,
        key: &'static str,
        _: &'static str,
        _: fn(&mut S) -> (&mut [T; N], &mut u32),
    ) {
        self.0.key(key, Reading::Required);
    }
    fn derived<T: JsonField>(&mut self, key: &'static str, _: fn(&S) -> T) {
        self.0.key(key, Reading::Never);
    }
}

/// Writes the value of the field at list position `index`.
struct WriteNth<'a, S> {
    index: usize,
    at: usize,
    sample: &'a mut S,
    out: &'a mut Vec<u8>,
}

impl<S> WriteNth<'_, S> {
    /// Whether the field being visited is the one to write.
    fn here(&mut self) -> bool {
        self.at += 1;
        self.at - 1 == self.index
    }
}

impl<S> FieldList<S> for WriteNth<'_, S> {
    fn field_as<T: JsonField>(&mut self, _: &'static str, at: fn(&mut S) -> &mut T, _: fn() -> Value) {
        if self.here() {
            at(self.sample).write_bytes(self.out);
        }
    }
    fn filled<T: JsonField, const N: usize>(
        &mut self,
        _: &'static str,
        _: &'static str,
        at: fn(&mut S) -> (&mut [T; N], &mut u32),
    ) {
        if self.here() {
            let (items, count) = at(self.sample);
            write_array(filled_prefix(items, *count), self.out);
        }
    }
    fn derived<T: JsonField>(&mut self, _: &'static str, of: fn(&S) -> T) {
        if self.here() {
            of(self.sample).write_bytes(self.out);
        }
    }
}

/// Reads a record from a `Value`, stopping at the first field that is wrong.
struct FromValue<'v, 'p, S> {
    value: &'v Value,
    path: &'p Path<'p>,
    sample: S,
    error: Option<JsonError>,
}

impl<S> FromValue<'_, '_, S> {
    fn read<T>(&mut self, key: &str, read: impl FnOnce(&Value, &Path) -> Result<T, JsonError>) -> Option<T> {
        if self.error.is_some() {
            return None;
        }
        let found = field(self.value, self.path, key).and_then(|v| read(v, &Path::Field(self.path, key)));
        found.map_err(|e| self.error = Some(e)).ok()
    }
}

impl<S> FieldList<S> for FromValue<'_, '_, S> {
    fn field_as<T: JsonField>(&mut self, key: &'static str, at: fn(&mut S) -> &mut T, _: fn() -> Value) {
        if let Some(value) = self.read(key, T::from_value) {
            *at(&mut self.sample) = value;
        }
    }
    fn optional<T: JsonField>(&mut self, key: &'static str, at: fn(&mut S) -> &mut T, schema: fn() -> Value) {
        if self.value.get(key).is_some() {
            self.field_as(key, at, schema);
        }
    }
    fn filled<T: JsonField, const N: usize>(
        &mut self,
        key: &'static str,
        noun: &'static str,
        at: fn(&mut S) -> (&mut [T; N], &mut u32),
    ) {
        let read = |value: &Value, path: &Path| -> Result<([T; N], u32), JsonError> {
            let entries = value.as_array().ok_or_else(|| err(path, "expected an array"))?;
            if entries.len() > N {
                return Err(err(path, format!("at most {N} {noun}, found {}", entries.len())));
            }
            let mut items = [T::default(); N];
            for (i, (slot, entry)) in items.iter_mut().zip(entries).enumerate() {
                *slot = T::from_value(entry, &Path::Index(path, i))?;
            }
            Ok((items, entries.len() as u32))
        };
        if let Some((filled, filled_count)) = self.read(key, read) {
            let (items, count) = at(&mut self.sample);
            *items = filled;
            *count = filled_count;
        }
    }
    fn derived<T: JsonField>(&mut self, _: &'static str, _: fn(&S) -> T) {}
}

struct Schema {
    properties: Map<String, Value>,
    required: Vec<&'static str>,
}

impl<S> FieldList<S> for Schema {
    fn field_as<T: JsonField>(&mut self, key: &'static str, _: fn(&mut S) -> &mut T, schema: fn() -> Value) {
        self.properties.insert(key.into(), schema());
        self.required.push(key);
    }
    fn optional<T: JsonField>(&mut self, key: &'static str, _: fn(&mut S) -> &mut T, schema: fn() -> Value) {
        self.properties.insert(key.into(), schema());
    }
    fn filled<T: JsonField, const N: usize>(
        &mut self,
        key: &'static str,
        _: &'static str,
        _: fn(&mut S) -> (&mut [T; N], &mut u32),
    ) {
        self.properties.insert(key.into(), json!({"type": "array", "maxItems": N, "items": T::schema()}));
        self.required.push(key);
    }
    fn derived<T: JsonField>(&mut self, key: &'static str, _: fn(&S) -> T) {
        self.properties.insert(key.into(), T::schema());
        self.required.push(key);
    }
}

/// Reads a record straight from a map's entries: each key's value into its field, unknown keys
/// skipped, a later duplicate winning (as in a `Value`), every required key present. A record
/// has at most 32 fields (the `seen` bits; `Keys::MAX` is smaller).
struct RecordVisitor<S>(PhantomData<S>);

impl<'de, S: JsonRecord> Visitor<'de> for RecordVisitor<S> {
    type Value = S;
    fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
        f.write_str("an object")
    }
    fn visit_map<M: MapAccess<'de>>(self, mut map: M) -> Result<S, M::Error> {
        let mut sample = S::default();
        let mut seen = 0u32;
        while let Some(found) = map.next_key_seed(KeyPosition::<S>(PhantomData))? {
            match found {
                Some((index, reading)) if reading != Reading::Never => {
                    let mut reader =
                        ReadNth { index, at: 0, sample: &mut sample, map: &mut map, result: Ok(()), de: PhantomData };
                    S::fields(&mut reader);
                    reader.result?;
                    seen |= 1 << index;
                }
                _ => {
                    map.next_value::<IgnoredAny>()?;
                }
            }
        }
        let mut check = RequiredSeen { seen, at: 0, all: true };
        S::fields(&mut ByKey(&mut check));
        if !check.all {
            return Err(de::Error::custom("a required field is missing"));
        }
        Ok(sample)
    }
}

/// A map key as its position in the record's list and how it is read (`None` for a key the
/// record does not have).
struct KeyPosition<S>(PhantomData<S>);

impl<'de, S: JsonRecord> DeserializeSeed<'de> for KeyPosition<S> {
    type Value = Option<(usize, Reading)>;
    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_str(self)
    }
}

impl<S: JsonRecord> Visitor<'_> for KeyPosition<S> {
    type Value = Option<(usize, Reading)>;
    fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
        f.write_str("a field name")
    }
    fn visit_str<E: de::Error>(self, key: &str) -> Result<Self::Value, E> {
        let mut find = FindKey { key, at: 0, found: None };
        S::fields(&mut ByKey(&mut find));
        Ok(find.found)
    }
}

struct FindKey<'k> {
    key: &'k str,
    at: usize,
    found: Option<(usize, Reading)>,
}

impl KeyVisit for FindKey<'_> {
    fn key(&mut self, key: &'static str, reading: Reading) {
        if self.found.is_none() && key == self.key {
            self.found = Some((self.at, reading));
        }
        self.at += 1;
    }
}

/// Whether every required field's position is among `seen` (one bit per position).
struct RequiredSeen {
    seen: u32,
    at: usize,
    all: bool,
}

impl KeyVisit for RequiredSeen {
    fn key(&mut self, _: &'static str, reading: Reading) {
        self.all &= reading != Reading::Required || self.seen & (1 << self.at) != 0;
        self.at += 1;
    }
}

/// Reads the next map value into the field at list position `index`.
struct ReadNth<'a, 'de, S, M: MapAccess<'de>> {
    index: usize,
    at: usize,
    sample: &'a mut S,
    map: &'a mut M,
    result: Result<(), M::Error>,
    de: PhantomData<&'de ()>,
}

impl<'de, S, M: MapAccess<'de>> ReadNth<'_, 'de, S, M> {
    /// Whether the field being visited is the one to read.
    fn here(&mut self) -> bool {
        self.at += 1;
        self.at - 1 == self.index
    }
}

impl<'de, S, M: MapAccess<'de>> FieldList<S> for ReadNth<'_, 'de, S, M> {
    fn field_as<T: JsonField>(&mut self, _: &'static str, at: fn(&mut S) -> &mut T, _: fn() -> Value) {
        if self.here() {
            match self.map.next_value_seed(Seed::<T>(PhantomData)) {
                Ok(value) => *at(self.sample) = value,
                Err(e) => self.result = Err(e),
            }
        }
    }
    fn filled<T: JsonField, const N: usize>(
        &mut self,
        _: &'static str,
        _: &'static str,
        at: fn(&mut S) -> (&mut [T; N], &mut u32),
    ) {
        if self.here() {
            let (items, count) = at(self.sample);
            // A repeated key replaces the whole array, as it does in a `Value`.
            items.fill(T::default());
            match self.map.next_value_seed(PrefixSeed { slots: items }) {
                Ok(filled) => *count = filled as u32,
                Err(e) => self.result = Err(e),
            }
        }
    }
    /// Holds its place only: the record visitor skips the values of derived keys.
    fn derived<T: JsonField>(&mut self, _: &'static str, _: fn(&S) -> T) {
        self.here();
    }
}

struct PrefixSeed<'s, T> {
    slots: &'s mut [T],
}

impl<'de, T: JsonField> DeserializeSeed<'de> for PrefixSeed<'_, T> {
    type Value = usize;
    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<usize, D::Error> {
        deserializer.deserialize_seq(PrefixVisitor { slots: self.slots })
    }
}

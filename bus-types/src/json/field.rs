//! The leaves of the JSON views: numbers, names, fixed arrays, and the path that names where a
//! foreign document went wrong.

use super::wire::{
    expect_wire, fail, get_len, get_varint, put_key, put_len_delimited, put_varint, take, ProtoError, ProtoKind, Wire,
};
use super::JsonError;
use crate::layout::{FieldKind, Scalar};
use crate::FixedName;
use prost_types::field_descriptor_proto::Type;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde_json::{json, Value};
use std::marker::PhantomData;

/// Where a value sits in a document, built on the stack as a reader descends and rendered only
/// when something is wrong (`bodies[2].pose.translation`).
#[derive(Clone, Copy)]
pub(crate) enum Path<'a> {
    Root,
    Field(&'a Path<'a>, &'a str),
    Index(&'a Path<'a>, usize),
}

impl core::fmt::Display for Path<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Path::Root => Ok(()),
            Path::Field(Path::Root, key) => f.write_str(key),
            Path::Field(parent, key) => write!(f, "{parent}.{key}"),
            Path::Index(parent, i) => write!(f, "{parent}[{i}]"),
        }
    }
}

pub(crate) fn err(path: &Path, message: impl Into<String>) -> JsonError {
    JsonError { path: path.to_string(), message: message.into() }
}

/// The value under `key` of the object at `path`.
pub(crate) fn field<'v>(value: &'v Value, path: &Path, key: &str) -> Result<&'v Value, JsonError> {
    let object = value.as_object().ok_or_else(|| err(path, "expected an object"))?;
    object.get(key).ok_or_else(|| err(&Path::Field(path, key), "missing"))
}

/// One value of a JSON view, written, read and described the same way wherever it appears.
pub(crate) trait JsonField: Copy + Default {
    /// How an array of these calls its entries in an error ("expected 3 numbers, found 2").
    const NOUN: &'static str = "entries";
    fn to_value(&self) -> Value;
    /// The bytes of `serde_json::to_writer(&self.to_value())`, written without the tree.
    fn write_bytes(&self, out: &mut Vec<u8>);
    /// Reads the value at `path`, naming it in the error.
    fn from_value(value: &Value, path: &Path) -> Result<Self, JsonError>;
    /// Reads the value straight from the bytes. It accepts exactly what `from_value` accepts
    /// and gives the same value; its errors are not shown (the `Value` path names the field).
    fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error>;
    fn schema() -> Value;
    /// How the value is stored in the sample's bytes (`crate::layout`).
    fn layout() -> FieldKind;

    // The protobuf view (`proto.rs`).
    /// Numbers are packed in a repeated field.
    const PACKED: bool = false;
    /// The wire type of one value.
    const WIRE: Wire;
    /// How the value is declared.
    fn proto_kind() -> ProtoKind;
    /// One value, without its key.
    fn write_proto_value(&self, out: &mut Vec<u8>);
    /// One value of wire type `wire`.
    fn read_proto_value(wire: Wire, buf: &mut &[u8]) -> Result<Self, ProtoError>;
    /// Proto3 leaves this value out (zero, bit for bit; an empty name).
    fn proto_is_default(&self) -> bool {
        false
    }
    /// The field numbered `number`, key and value, unless it is left out.
    fn write_proto_field(&self, number: u32, out: &mut Vec<u8>) {
        if !self.proto_is_default() {
            put_key(number, Self::WIRE, out);
            self.write_proto_value(out);
        }
    }
    /// One occurrence of the field (`seen`: entries of it read so far, for arrays).
    fn read_proto_field(&mut self, wire: Wire, buf: &mut &[u8], _seen: &mut usize) -> Result<(), ProtoError> {
        *self = Self::read_proto_value(wire, buf)?;
        Ok(())
    }
}

/// A [`JsonField`] as a serde seed.
pub(crate) struct Seed<T>(pub PhantomData<T>);

impl<'de, T: JsonField> de::DeserializeSeed<'de> for Seed<T> {
    type Value = T;
    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<T, D::Error> {
        T::deserialize(deserializer)
    }
}

pub(crate) fn write_serde(value: &impl serde::Serialize, out: &mut Vec<u8>) {
    serde_json::to_writer(out, value).expect("a number, a string or a bool always serialises");
}

impl JsonField for u64 {
    fn to_value(&self) -> Value {
        Value::from(*self)
    }
    fn write_bytes(&self, out: &mut Vec<u8>) {
        write_serde(self, out);
    }
    fn from_value(value: &Value, path: &Path) -> Result<Self, JsonError> {
        value.as_u64().ok_or_else(|| err(path, "expected an unsigned integer"))
    }
    fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        <u64 as serde::Deserialize>::deserialize(deserializer)
    }
    fn schema() -> Value {
        json!({"type": "integer", "minimum": 0})
    }
    fn layout() -> FieldKind {
        FieldKind::Scalar(Scalar::U64)
    }
    const PACKED: bool = true;
    const WIRE: Wire = Wire::Fixed64;
    fn proto_kind() -> ProtoKind {
        ProtoKind::Scalar(Type::Fixed64)
    }
    fn write_proto_value(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn read_proto_value(wire: Wire, buf: &mut &[u8]) -> Result<Self, ProtoError> {
        expect_wire(wire, Wire::Fixed64)?;
        Ok(u64::from_le_bytes(take(buf, 8)?.try_into().expect("8 bytes")))
    }
    fn proto_is_default(&self) -> bool {
        *self == 0
    }
}

impl JsonField for u32 {
    fn to_value(&self) -> Value {
        Value::from(*self)
    }
    fn write_bytes(&self, out: &mut Vec<u8>) {
        write_serde(self, out);
    }
    fn from_value(value: &Value, path: &Path) -> Result<Self, JsonError> {
        let wide = u64::from_value(value, path)?;
        u32::try_from(wide).map_err(|_| err(path, format!("{wide} does not fit in u32")))
    }
    fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        <u32 as serde::Deserialize>::deserialize(deserializer)
    }
    fn schema() -> Value {
        json!({"type": "integer", "minimum": 0, "maximum": u32::MAX})
    }
    fn layout() -> FieldKind {
        FieldKind::Scalar(Scalar::U32)
    }
    const PACKED: bool = true;
    const WIRE: Wire = Wire::Varint;
    fn proto_kind() -> ProtoKind {
        ProtoKind::Scalar(Type::Uint32)
    }
    fn write_proto_value(&self, out: &mut Vec<u8>) {
        put_varint(u64::from(*self), out);
    }
    fn read_proto_value(wire: Wire, buf: &mut &[u8]) -> Result<Self, ProtoError> {
        expect_wire(wire, Wire::Varint)?;
        let v = get_varint(buf)?;
        u32::try_from(v).map_err(|_| ProtoError { path: String::new(), message: format!("{v} is past a uint32") })
    }
    fn proto_is_default(&self) -> bool {
        *self == 0
    }
}

/// NaN and infinities are written as null (JSON has no spelling for them); null reads back as
/// NaN, so validation downstream rejects it instead of the reader inventing a value.
impl JsonField for f64 {
    const NOUN: &'static str = "numbers";
    fn to_value(&self) -> Value {
        Value::from(*self)
    }
    fn write_bytes(&self, out: &mut Vec<u8>) {
        write_serde(self, out);
    }
    fn from_value(value: &Value, path: &Path) -> Result<Self, JsonError> {
        match value {
            Value::Null => Ok(f64::NAN),
            v => v.as_f64().ok_or_else(|| err(path, "expected a number")),
        }
    }
    fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        Ok(<Option<f64> as serde::Deserialize>::deserialize(deserializer)?.unwrap_or(f64::NAN))
    }
    fn schema() -> Value {
        json!({"type": "number"})
    }
    fn layout() -> FieldKind {
        FieldKind::Scalar(Scalar::F64)
    }
    const PACKED: bool = true;
    const WIRE: Wire = Wire::Fixed64;
    fn proto_kind() -> ProtoKind {
        ProtoKind::Scalar(Type::Double)
    }
    fn write_proto_value(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn read_proto_value(wire: Wire, buf: &mut &[u8]) -> Result<Self, ProtoError> {
        expect_wire(wire, Wire::Fixed64)?;
        Ok(f64::from_le_bytes(take(buf, 8)?.try_into().expect("8 bytes")))
    }
    fn proto_is_default(&self) -> bool {
        self.to_bits() == 0
    }
}

/// Written widened to f64 (as serde_json writes an f32 inside a `Value`), read as an f64 and
/// narrowed.
impl JsonField for f32 {
    const NOUN: &'static str = "numbers";
    fn to_value(&self) -> Value {
        f64::from(*self).to_value()
    }
    fn write_bytes(&self, out: &mut Vec<u8>) {
        f64::from(*self).write_bytes(out);
    }
    fn from_value(value: &Value, path: &Path) -> Result<Self, JsonError> {
        Ok(f64::from_value(value, path)? as f32)
    }
    fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        Ok(<f64 as JsonField>::deserialize(deserializer)? as f32)
    }
    fn schema() -> Value {
        json!({"type": "number"})
    }
    fn layout() -> FieldKind {
        FieldKind::Scalar(Scalar::F32)
    }
    const PACKED: bool = true;
    const WIRE: Wire = Wire::Fixed32;
    fn proto_kind() -> ProtoKind {
        ProtoKind::Scalar(Type::Float)
    }
    fn write_proto_value(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn read_proto_value(wire: Wire, buf: &mut &[u8]) -> Result<Self, ProtoError> {
        expect_wire(wire, Wire::Fixed32)?;
        Ok(f32::from_le_bytes(take(buf, 4)?.try_into().expect("4 bytes")))
    }
    fn proto_is_default(&self) -> bool {
        self.to_bits() == 0
    }
}

/// Only ever written (a body's `valid`, derived from its flags).
impl JsonField for bool {
    fn to_value(&self) -> Value {
        Value::Bool(*self)
    }
    fn write_bytes(&self, out: &mut Vec<u8>) {
        write_serde(self, out);
    }
    fn from_value(value: &Value, path: &Path) -> Result<Self, JsonError> {
        value.as_bool().ok_or_else(|| err(path, "expected a boolean"))
    }
    fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        <bool as serde::Deserialize>::deserialize(deserializer)
    }
    fn schema() -> Value {
        json!({"type": "boolean"})
    }
    fn layout() -> FieldKind {
        FieldKind::Scalar(Scalar::Bool)
    }
    const PACKED: bool = true;
    const WIRE: Wire = Wire::Varint;
    fn proto_kind() -> ProtoKind {
        ProtoKind::Scalar(Type::Bool)
    }
    fn write_proto_value(&self, out: &mut Vec<u8>) {
        out.push(u8::from(*self));
    }
    fn read_proto_value(wire: Wire, buf: &mut &[u8]) -> Result<Self, ProtoError> {
        expect_wire(wire, Wire::Varint)?;
        Ok(get_varint(buf)? != 0)
    }
    fn proto_is_default(&self) -> bool {
        !*self
    }
}

/// A name is a string; a longer one is truncated on reading, as `FixedName::new` does.
impl JsonField for FixedName {
    fn to_value(&self) -> Value {
        Value::String(self.as_string())
    }
    fn write_bytes(&self, out: &mut Vec<u8>) {
        write_serde(&self.as_string(), out);
    }
    fn from_value(value: &Value, path: &Path) -> Result<Self, JsonError> {
        value.as_str().map(FixedName::new).ok_or_else(|| err(path, "expected a string"))
    }
    fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct NameVisitor;
        impl Visitor<'_> for NameVisitor {
            type Value = FixedName;
            fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
                f.write_str("a string")
            }
            fn visit_str<E: de::Error>(self, text: &str) -> Result<FixedName, E> {
                Ok(FixedName::new(text))
            }
        }
        deserializer.deserialize_str(NameVisitor)
    }
    fn schema() -> Value {
        json!({"type": "string"})
    }
    fn layout() -> FieldKind {
        FieldKind::Name { bytes: core::mem::size_of::<FixedName>() }
    }
    const WIRE: Wire = Wire::Len;
    fn proto_kind() -> ProtoKind {
        ProtoKind::Scalar(Type::String)
    }
    fn write_proto_value(&self, out: &mut Vec<u8>) {
        let name = self.as_string();
        put_varint(name.len() as u64, out);
        out.extend_from_slice(name.as_bytes());
    }
    fn read_proto_value(wire: Wire, buf: &mut &[u8]) -> Result<Self, ProtoError> {
        expect_wire(wire, Wire::Len)?;
        let bytes = get_len(buf)?;
        let text = core::str::from_utf8(bytes)
            .map_err(|e| ProtoError { path: String::new(), message: format!("a name that is not UTF-8: {e}") })?;
        Ok(FixedName::new(text))
    }
    fn proto_is_default(&self) -> bool {
        self.bytes[0] == 0
    }
}

/// A fixed array is written whole and read only at its exact length.
impl<T: JsonField, const N: usize> JsonField for [T; N]
where
    [T; N]: Default,
{
    fn to_value(&self) -> Value {
        Value::Array(self.iter().map(T::to_value).collect())
    }
    fn write_bytes(&self, out: &mut Vec<u8>) {
        write_array(self, out);
    }
    fn from_value(value: &Value, path: &Path) -> Result<Self, JsonError> {
        let items = value.as_array().ok_or_else(|| err(path, "expected an array"))?;
        if items.len() != N {
            return Err(err(path, format!("expected {N} {}, found {}", T::NOUN, items.len())));
        }
        let mut out = <[T; N]>::default();
        for (i, (slot, item)) in out.iter_mut().zip(items).enumerate() {
            *slot = T::from_value(item, &Path::Index(path, i))?;
        }
        Ok(out)
    }
    fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let mut out = <[T; N]>::default();
        let filled = deserializer.deserialize_seq(PrefixVisitor { slots: &mut out })?;
        if filled != N {
            return Err(de::Error::invalid_length(filled, &"the array's exact length"));
        }
        Ok(out)
    }
    fn schema() -> Value {
        json!({"type": "array", "items": T::schema(), "minItems": N, "maxItems": N})
    }
    fn layout() -> FieldKind {
        FieldKind::Array { of: Box::new(T::layout()), len: N }
    }
    const WIRE: Wire = Wire::Len;
    fn proto_kind() -> ProtoKind {
        ProtoKind::Repeated(Box::new(T::proto_kind()))
    }
    fn write_proto_value(&self, _: &mut Vec<u8>) {
        unreachable!("a sample holds no array of arrays: an array is only ever a field")
    }
    fn read_proto_value(_: Wire, _: &mut &[u8]) -> Result<Self, ProtoError> {
        Err(ProtoError { path: String::new(), message: "an array inside an array".into() })
    }
    fn write_proto_field(&self, number: u32, out: &mut Vec<u8>) {
        write_repeated(self, number, out);
    }
    fn read_proto_field(&mut self, wire: Wire, buf: &mut &[u8], seen: &mut usize) -> Result<(), ProtoError> {
        read_fixed(self, wire, buf, seen)
    }
}

/// `[a,b,...]` of the entries' bytes.
pub(crate) fn write_array<T: JsonField>(items: &[T], out: &mut Vec<u8>) {
    out.push(b'[');
    for (i, item) in items.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        item.write_bytes(out);
    }
    out.push(b']');
}

/// Reads a JSON array into the front of `slots` and returns how many it filled; more entries
/// than slots is an error.
pub(crate) struct PrefixVisitor<'s, T> {
    pub slots: &'s mut [T],
}

impl<'de, T: JsonField> Visitor<'de> for PrefixVisitor<'_, T> {
    type Value = usize;
    fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
        write!(f, "an array of at most {} entries", self.slots.len())
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<usize, A::Error> {
        let mut filled = 0;
        while let Some(item) = seq.next_element_seed(Seed::<T>(PhantomData))? {
            let slot =
                self.slots.get_mut(filled).ok_or_else(|| de::Error::custom("more entries than the array holds"))?;
            *slot = item;
            filled += 1;
        }
        Ok(filled)
    }
}

/// A flag word is written as its bits, every bit kept (a newer build's too).
macro_rules! flags_as_bits {
    ($($flags:ty),*) => {$(
        impl JsonField for $flags {
            fn to_value(&self) -> Value {
                self.bits().to_value()
            }
            fn write_bytes(&self, out: &mut Vec<u8>) {
                self.bits().write_bytes(out);
            }
            fn from_value(value: &Value, path: &Path) -> Result<Self, JsonError> {
                u32::from_value(value, path).map(<$flags>::from_bits_retain)
            }
            fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                <u32 as JsonField>::deserialize(deserializer).map(<$flags>::from_bits_retain)
            }
            fn schema() -> Value {
                u32::schema()
            }
            fn layout() -> FieldKind {
                u32::layout()
            }
            const PACKED: bool = true;
            const WIRE: Wire = Wire::Varint;
            fn proto_kind() -> ProtoKind {
                u32::proto_kind()
            }
            fn write_proto_value(&self, out: &mut Vec<u8>) {
                self.bits().write_proto_value(out);
            }
            fn read_proto_value(wire: Wire, buf: &mut &[u8]) -> Result<Self, ProtoError> {
                u32::read_proto_value(wire, buf).map(<$flags>::from_bits_retain)
            }
            fn proto_is_default(&self) -> bool {
                self.bits() == 0
            }
        }
    )*};
}
flags_as_bits!(crate::SampleFlags, crate::ReachFlags);

/// A repeated field: numbers packed, others one entry each.
pub(super) fn write_repeated<T: JsonField>(items: &[T], number: u32, out: &mut Vec<u8>) {
    if items.is_empty() {
        return;
    }
    if T::PACKED {
        put_key(number, Wire::Len, out);
        put_len_delimited(out, |out| items.iter().for_each(|item| item.write_proto_value(out)));
    } else {
        for item in items {
            put_key(number, T::WIRE, out);
            item.write_proto_value(out);
        }
    }
}

/// Appends one occurrence (a packed run, or one entry) to a filled array.
pub(super) fn read_repeated<T: JsonField, const N: usize>(
    items: &mut [T; N],
    count: &mut u32,
    wire: Wire,
    buf: &mut &[u8],
    noun: &str,
) -> Result<(), ProtoError> {
    let mut push = |item: T| {
        let slot = items.get_mut(*count as usize).ok_or_else(|| fail(format!("more than {N} {noun}")))?;
        *slot = item;
        *count += 1;
        Ok(())
    };
    if T::PACKED && wire == Wire::Len {
        let mut run = get_len(buf)?;
        while !run.is_empty() {
            push(T::read_proto_value(T::WIRE, &mut run)?)?;
        }
        return Ok(());
    }
    push(T::read_proto_value(wire, buf)?)
}

/// A fixed array's occurrence: packed values, or one entry, from position `seen` on.
pub(crate) fn read_fixed<T: JsonField, const N: usize>(
    items: &mut [T; N],
    wire: Wire,
    buf: &mut &[u8],
    seen: &mut usize,
) -> Result<(), ProtoError> {
    let mut count = *seen as u32;
    let read = read_repeated(items, &mut count, wire, buf, T::NOUN);
    *seen = count as usize;
    read
}

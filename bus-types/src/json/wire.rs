//! Protobuf's wire format, the primitives every view's encoding is built from (varints, keys,
//! lengths, wire types) and what a schema is being built into: a leaf, used by the leaves
//! (`field.rs`), the records (`record.rs`) and the messages (`proto.rs`) alike.

use prost_types::field_descriptor_proto::Type;
use prost_types::DescriptorProto;
use std::collections::BTreeSet;

/// A protobuf message that is not the sample it should be.
#[derive(Clone, Debug, PartialEq)]
pub struct ProtoError {
    /// Dotted path to the offending field (`bodies.pose.translation`), empty for the message.
    pub path: String,
    pub message: String,
}

impl core::fmt::Display for ProtoError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.path.is_empty() {
            write!(f, "not a protobuf message of this type: {}", self.message)
        } else {
            write!(f, "protobuf field `{}`: {}", self.path, self.message)
        }
    }
}

impl std::error::Error for ProtoError {}

pub(super) fn fail(message: impl Into<String>) -> ProtoError {
    ProtoError { path: String::new(), message: message.into() }
}

/// The wire types of proto3.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Wire {
    Varint = 0,
    Fixed64 = 1,
    Len = 2,
    Fixed32 = 5,
}

impl Wire {
    pub(super) fn of(bits: u64) -> Result<Wire, ProtoError> {
        match bits {
            0 => Ok(Wire::Varint),
            1 => Ok(Wire::Fixed64),
            2 => Ok(Wire::Len),
            5 => Ok(Wire::Fixed32),
            other => Err(fail(format!("wire type {other} (groups) is not proto3"))),
        }
    }
}

pub(crate) fn put_varint(mut value: u64, out: &mut Vec<u8>) {
    while value >= 0x80 {
        out.push((value as u8) | 0x80);
        value >>= 7;
    }
    out.push(value as u8);
}

pub(crate) fn get_varint(buf: &mut &[u8]) -> Result<u64, ProtoError> {
    let mut value = 0u64;
    for shift in (0..64).step_by(7) {
        let (&byte, rest) = buf.split_first().ok_or_else(|| fail("the message ends inside a number"))?;
        *buf = rest;
        value |= u64::from(byte & 0x7f) << shift;
        if byte < 0x80 {
            return Ok(value);
        }
    }
    Err(fail("a varint longer than 10 bytes"))
}

pub(crate) fn put_key(number: u32, wire: Wire, out: &mut Vec<u8>) {
    put_varint((u64::from(number) << 3) | wire as u64, out);
}

pub(crate) fn take<'a>(buf: &mut &'a [u8], n: usize) -> Result<&'a [u8], ProtoError> {
    if buf.len() < n {
        return Err(fail(format!("the message ends {} bytes short", n - buf.len())));
    }
    let (head, rest) = buf.split_at(n);
    *buf = rest;
    Ok(head)
}

pub(crate) fn get_len<'a>(buf: &mut &'a [u8]) -> Result<&'a [u8], ProtoError> {
    let n = get_varint(buf)?;
    take(buf, usize::try_from(n).map_err(|_| fail("a length past memory"))?)
}

/// Writes `body` as a length-delimited value: written in place, then its length put before it.
pub(crate) fn put_len_delimited(out: &mut Vec<u8>, body: impl FnOnce(&mut Vec<u8>)) {
    let start = out.len();
    body(out);
    // The length's varint, built on the stack (no allocation per nested message).
    let (mut prefix, mut n, mut len) = ([0u8; 10], 0, (out.len() - start) as u64);
    while len >= 0x80 {
        prefix[n] = (len as u8) | 0x80;
        len >>= 7;
        n += 1;
    }
    prefix[n] = len as u8;
    out.splice(start..start, prefix[..=n].iter().copied());
}

/// Skips a value of an unknown field.
pub(super) fn skip(wire: Wire, buf: &mut &[u8]) -> Result<(), ProtoError> {
    match wire {
        Wire::Varint => get_varint(buf).map(drop),
        Wire::Fixed64 => take(buf, 8).map(drop),
        Wire::Fixed32 => take(buf, 4).map(drop),
        Wire::Len => get_len(buf).map(drop),
    }
}

/// How a value is declared in the schema.
pub(crate) enum ProtoKind {
    Scalar(Type),
    /// A message: its name and how to describe it (and what it holds).
    Message(&'static str, fn(&mut Described)),
    Repeated(Box<ProtoKind>),
}

/// The messages of one file, each once.
#[derive(Default)]
pub(crate) struct Described {
    pub(crate) messages: Vec<DescriptorProto>,
    pub(super) named: BTreeSet<&'static str>,
    pub(super) package: String,
}

/// Checks a scalar's wire type.
pub(crate) fn expect_wire(wire: Wire, want: Wire) -> Result<(), ProtoError> {
    if wire == want {
        Ok(())
    } else {
        Err(fail(format!("wire type {} where {} was expected", wire as u8, want as u8)))
    }
}

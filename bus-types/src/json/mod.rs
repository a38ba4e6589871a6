//! The JSON view of every sample type: what MCAP channels, `mpf echo` and Python tools see.
//!
//! Readable rather than the raw layout: names as strings, only the filled entries of fixed
//! arrays, NaN as null. Each type's view is one list of its fields (`views.rs`); the value
//! tree, the bytes written straight from a sample, the reading of a `Value` that names the
//! exact field path of what is wrong, the reading of bytes straight into a sample, and the
//! schema are all visits of that list (`record.rs`).

mod field;
mod list;
mod proto;
mod record;
mod views;
mod wire;

pub use proto::{is_proto_message_name, proto_message_name};
pub use wire::ProtoError;

use crate::{
    BusSample, ControllerCommand, GraspPrediction, HandInObject, MocapFrame, ObjectPoseEstimate, TrialAnnotation,
};
use field::{JsonField, Path};
use serde_json::{json, Value};

/// A JSON document that does not match a sample type: names the field path.
#[derive(Clone, Debug, PartialEq)]
pub struct JsonError {
    /// Dotted path to the offending field (`bodies[2].pose.translation`).
    pub path: String,
    pub message: String,
}

impl core::fmt::Display for JsonError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "field `{}`: {}", self.path, self.message)
        }
    }
}

impl std::error::Error for JsonError {}

/// The JSON view of a sample type.
pub trait BusJson: Sized {
    fn to_json(&self) -> Value;
    fn from_json(value: &Value) -> Result<Self, JsonError>;
    /// A JSON schema (draft 2020-12) that every `to_json` output validates against.
    fn json_schema() -> Value;
    /// Appends the bytes of `serde_json::to_vec(&self.to_json())`, written straight from the
    /// sample without the `Value` tree (most of the cost of recording a sample).
    fn write_json(&self, out: &mut Vec<u8>);
    /// The sample of a message's JSON bytes: `from_json` of the parsed document, with the same
    /// errors. The bytes are parsed straight into the sample (a replay reads millions); only a
    /// document that does not fit takes the `Value` path, to name what is wrong.
    fn from_json_bytes(bytes: &[u8]) -> Result<Self, JsonError>;
    /// Where each field of the view sits in the sample's `#[repr(C)]` bytes.
    fn layout() -> crate::layout::RecordLayout;
}

/// The protobuf view of a sample type (`proto.rs`): the same fields as the JSON view.
pub trait BusProto: Sized {
    /// Appends the sample's protobuf message.
    fn write_proto(&self, out: &mut Vec<u8>);
    /// The sample of a protobuf message, naming the field of what is wrong.
    fn from_proto(bytes: &[u8]) -> Result<Self, ProtoError>;
    /// The message's schema: a serialised `FileDescriptorSet`.
    fn proto_schema() -> Vec<u8>;
}

/// A top-level view: the record's object plus the schema's header. Its `required` lists every
/// property (a bus type has no optional top-level field), sorted as its keys are.
fn top_level_schema<S: list::JsonRecord>(title: &str) -> Value {
    let properties = record::schema_properties::<S>();
    let required: Vec<&String> = properties.keys().collect();
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "required": required,
        "properties": properties
    })
}

fn from_json_bytes<S: list::JsonRecord>(bytes: &[u8]) -> Result<S, JsonError> {
    let mut deserializer = serde_json::Deserializer::from_slice(bytes);
    let direct = S::deserialize(&mut deserializer).and_then(|sample| deserializer.end().map(|()| sample));
    match direct {
        Ok(sample) => Ok(sample),
        // Not a document of this type: the `Value` path says which field is wrong.
        Err(_) => {
            let value: Value = serde_json::from_slice(bytes)
                .map_err(|e| JsonError { path: String::new(), message: format!("not JSON: {e}") })?;
            S::from_value(&value, &Path::Root)
        }
    }
}

macro_rules! impl_bus_json {
    ($($ty:ident),*) => {$(
        impl BusJson for $ty {
            fn to_json(&self) -> Value {
                JsonField::to_value(self)
            }
            fn from_json(value: &Value) -> Result<Self, JsonError> {
                <Self as JsonField>::from_value(value, &Path::Root)
            }
            fn json_schema() -> Value {
                top_level_schema::<Self>(<Self as BusSample>::TOPIC_TYPE.type_name())
            }
            fn write_json(&self, out: &mut Vec<u8>) {
                JsonField::write_bytes(self, out);
            }
            fn from_json_bytes(bytes: &[u8]) -> Result<Self, JsonError> {
                from_json_bytes(bytes)
            }
            fn layout() -> crate::layout::RecordLayout {
                record::record_layout::<Self>()
            }
        }
    )*};
}
impl_bus_json!(MocapFrame, ObjectPoseEstimate, HandInObject, GraspPrediction, ControllerCommand, TrialAnnotation);

macro_rules! impl_bus_proto {
    ($($ty:ident),*) => {$(
        impl BusProto for $ty {
            fn write_proto(&self, out: &mut Vec<u8>) {
                proto::write_record(self, out);
            }
            fn from_proto(bytes: &[u8]) -> Result<Self, ProtoError> {
                proto::read_record(bytes)
            }
            fn proto_schema() -> Vec<u8> {
                proto::file_descriptor_set::<Self>(<Self as BusSample>::TOPIC_TYPE.type_name())
            }
        }
    )*};
}
impl_bus_proto!(MocapFrame, ObjectPoseEstimate, HandInObject, GraspPrediction, ControllerCommand, TrialAnnotation);

#[cfg(test)]
mod tests;

//! How our sample channels are encoded, and the one place a recorded message becomes a sample
//! again, whichever encoding wrote it.
//!
//! Protobuf by default: the schema is the type's `FileDescriptorSet` and the schema name its
//! message name (`mpf.v1.MocapFrame`), so Foxglove and Python's `mcap-protobuf-support` decode
//! our channels without mpf; a file is about a third of its JSON size and reads several times
//! faster. JSON (`mpf.MocapFrame.v1`, a JSON schema) stays available per writer, and every
//! reader reads both (`decode_sample`).

use crate::MessageRef;
use bus_types::{BusSample, TopicType, TopicTypeVisitor};
use serde::{Deserialize, Serialize};

/// The encoding of a writer's sample channels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleEncoding {
    #[default]
    Protobuf,
    Json,
}

impl SampleEncoding {
    /// The MCAP message encoding.
    pub fn message_encoding(self) -> &'static str {
        match self {
            SampleEncoding::Protobuf => "protobuf",
            SampleEncoding::Json => "json",
        }
    }

    /// Appends `sample` in this encoding.
    pub fn encode<T: BusSample>(self, sample: &T, out: &mut Vec<u8>) {
        match self {
            SampleEncoding::Protobuf => sample.write_proto(out),
            SampleEncoding::Json => sample.write_json(out),
        }
    }
}

impl std::str::FromStr for SampleEncoding {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        match text {
            "protobuf" => Ok(SampleEncoding::Protobuf),
            "json" => Ok(SampleEncoding::Json),
            other => Err(format!("unknown encoding `{other}`; use protobuf or json")),
        }
    }
}

/// A message that is not the sample its channel says it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("a {encoding} message that is not a {type_name}: {reason}")]
pub struct SampleError {
    pub encoding: String,
    pub type_name: &'static str,
    /// What is wrong, with the field.
    pub reason: String,
}

/// The bus type a recorded channel carries, from its schema name (JSON's or protobuf's).
pub fn topic_type_of(m: &MessageRef<'_>) -> Option<TopicType> {
    m.topic_type
}

/// The message as a `T`, when its channel carries `T`s: `None` for another channel, an error
/// naming the field for a payload that does not decode.
pub fn decode_sample<T: BusSample>(m: &MessageRef<'_>) -> Option<Result<T, SampleError>> {
    if topic_type_of(m) != Some(T::TOPIC_TYPE) {
        return None;
    }
    Some(decode_as::<T>(m.message_encoding, m.data))
}

/// A payload of `encoding` as a `T`.
pub fn decode_as<T: BusSample>(encoding: &str, data: &[u8]) -> Result<T, SampleError> {
    let error =
        |reason: String| SampleError { encoding: encoding.to_string(), type_name: T::TOPIC_TYPE.type_name(), reason };
    match encoding {
        "protobuf" => T::from_proto(data).map_err(|e| error(e.to_string())),
        "json" => T::from_json_bytes(data).map_err(|e| error(e.to_string())),
        other => Err(error(format!("message encoding `{other}` is neither protobuf nor json"))),
    }
}

/// A payload of a bus type's channel as its JSON view, whatever its encoding.
pub fn decode_json_view(ty: TopicType, encoding: &str, data: &[u8]) -> Result<serde_json::Value, SampleError> {
    struct View<'a>(&'a str, &'a [u8]);
    impl TopicTypeVisitor for View<'_> {
        type Output = Result<serde_json::Value, SampleError>;
        fn visit<T: BusSample>(self) -> Self::Output {
            decode_as::<T>(self.0, self.1).map(|s| s.to_json())
        }
    }
    ty.visit(View(encoding, data))
}

/// A sample given as its JSON view, in `encoding`.
pub(crate) fn encode_json_view(
    ty: TopicType,
    view: &serde_json::Value,
    encoding: SampleEncoding,
) -> Result<Vec<u8>, bus_types::JsonError> {
    struct Encode<'a>(&'a serde_json::Value, SampleEncoding);
    impl TopicTypeVisitor for Encode<'_> {
        type Output = Result<Vec<u8>, bus_types::JsonError>;
        fn visit<T: BusSample>(self) -> Self::Output {
            let mut out = Vec::new();
            self.1.encode(&T::from_json(self.0)?, &mut out);
            Ok(out)
        }
    }
    ty.visit(Encode(view, encoding))
}

/// The schema of a bus type's channel in `encoding`: (name, schema encoding, bytes).
pub(crate) fn channel_schema(ty: TopicType, encoding: SampleEncoding) -> (String, &'static str, Vec<u8>) {
    match encoding {
        SampleEncoding::Protobuf => (ty.proto_name(), "protobuf", ty.proto_schema()),
        SampleEncoding::Json => (
            ty.type_name().to_string(),
            "jsonschema",
            serde_json::to_vec(&ty.json_schema()).expect("schemas serialise"),
        ),
    }
}

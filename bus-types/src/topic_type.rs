//! The closed set of topic types, and a visitor to run generic code for a type known only at
//! run time (from a pipeline file or a recording's channel).

use crate::{
    BusJson, ControllerCommand, GraspPrediction, HandInObject, MocapFrame, ObjectPoseEstimate, TraceHeader,
    TrialAnnotation,
};
use iceoryx2::prelude::ZeroCopySend;

/// What every bus sample type provides beyond its layout.
///
/// `bytemuck::Pod` makes "plain data without padding" a compile-time fact: the socket baseline
/// sends a sample's bytes as they are, and a padded or `bool` field fails to derive.
pub trait BusSample:
    ZeroCopySend + bytemuck::Pod + BusJson + crate::BusProto + Copy + Default + core::fmt::Debug + Send + 'static
{
    /// The run-time tag of this type.
    const TOPIC_TYPE: TopicType;
    /// The sample's trace header.
    fn trace(&self) -> &TraceHeader;
    /// The sample's trace header, for stamping.
    fn trace_mut(&mut self) -> &mut TraceHeader;
}

/// Every type a topic can carry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TopicType {
    MocapFrame,
    ObjectPoseEstimate,
    HandInObject,
    GraspPrediction,
    ControllerCommand,
    TrialAnnotation,
}

/// Generic code to run for a [`TopicType`] chosen at run time.
pub trait TopicTypeVisitor {
    type Output;
    fn visit<T: BusSample>(self) -> Self::Output;
}

impl TopicType {
    /// All topic types, in declaration order.
    pub const ALL: [TopicType; 6] = [
        TopicType::MocapFrame,
        TopicType::ObjectPoseEstimate,
        TopicType::HandInObject,
        TopicType::GraspPrediction,
        TopicType::ControllerCommand,
        TopicType::TrialAnnotation,
    ];

    /// The short name used in pipeline files and descriptors (`MocapFrame`).
    pub fn name(self) -> &'static str {
        match self {
            TopicType::MocapFrame => "MocapFrame",
            TopicType::ObjectPoseEstimate => "ObjectPoseEstimate",
            TopicType::HandInObject => "HandInObject",
            TopicType::GraspPrediction => "GraspPrediction",
            TopicType::ControllerCommand => "ControllerCommand",
            TopicType::TrialAnnotation => "TrialAnnotation",
        }
    }

    /// The versioned iceoryx2 type name, also the MCAP schema name (`mpf.MocapFrame.v1`).
    pub fn type_name(self) -> &'static str {
        self.visit(TypeNameOf)
    }

    /// Parses either the short or the versioned name.
    pub fn from_name(name: &str) -> Option<TopicType> {
        TopicType::ALL
            .into_iter()
            .find(|t| t.name() == name || t.type_name() == name || crate::is_proto_message_name(t.type_name(), name))
    }

    /// Runs `visitor` with this type as a generic parameter.
    pub fn visit<V: TopicTypeVisitor>(self, visitor: V) -> V::Output {
        match self {
            TopicType::MocapFrame => visitor.visit::<MocapFrame>(),
            TopicType::ObjectPoseEstimate => visitor.visit::<ObjectPoseEstimate>(),
            TopicType::HandInObject => visitor.visit::<HandInObject>(),
            TopicType::GraspPrediction => visitor.visit::<GraspPrediction>(),
            TopicType::ControllerCommand => visitor.visit::<ControllerCommand>(),
            TopicType::TrialAnnotation => visitor.visit::<TrialAnnotation>(),
        }
    }

    /// The JSON schema (draft 2020-12) of this type's JSON view.
    pub fn json_schema(self) -> serde_json::Value {
        self.visit(SchemaOf)
    }

    /// The protobuf message name of this type (`mpf.v1.MocapFrame`): a protobuf channel's
    /// schema name.
    pub fn proto_name(self) -> String {
        crate::proto_message_name(self.type_name())
    }

    /// The protobuf schema of this type: a serialised `FileDescriptorSet`.
    pub fn proto_schema(self) -> Vec<u8> {
        self.visit(ProtoSchemaOf)
    }

    /// Where each field sits in this type's bytes, named as its JSON view names it.
    pub fn layout(self) -> crate::layout::RecordLayout {
        self.visit(LayoutOf)
    }

    /// Size in bytes of the `#[repr(C)]` layout.
    pub fn size(self) -> usize {
        self.visit(SizeOf)
    }
}

impl core::fmt::Display for TopicType {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Written as its short name; read from the short or the versioned name, an unknown one
/// refused with the names this binary knows (a spec or file written by another build).
impl serde::Serialize for TopicType {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for TopicType {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = <std::borrow::Cow<str> as serde::Deserialize>::deserialize(deserializer)?;
        TopicType::from_name(&name).ok_or_else(|| {
            let known = TopicType::ALL.map(TopicType::name).join(", ");
            serde::de::Error::custom(format!("unknown topic type `{name}`; this binary knows {known}"))
        })
    }
}

struct TypeNameOf;
impl TopicTypeVisitor for TypeNameOf {
    type Output = &'static str;
    fn visit<T: BusSample>(self) -> &'static str {
        // SAFETY: `type_name` only returns the constant from `#[type_name]`.
        unsafe { <T as ZeroCopySend>::type_name() }
    }
}

struct SchemaOf;
impl TopicTypeVisitor for SchemaOf {
    type Output = serde_json::Value;
    fn visit<T: BusSample>(self) -> serde_json::Value {
        T::json_schema()
    }
}

struct ProtoSchemaOf;
impl TopicTypeVisitor for ProtoSchemaOf {
    type Output = Vec<u8>;
    fn visit<T: BusSample>(self) -> Vec<u8> {
        T::proto_schema()
    }
}

struct LayoutOf;
impl TopicTypeVisitor for LayoutOf {
    type Output = crate::layout::RecordLayout;
    fn visit<T: BusSample>(self) -> crate::layout::RecordLayout {
        T::layout()
    }
}

struct SizeOf;
impl TopicTypeVisitor for SizeOf {
    type Output = usize;
    fn visit<T: BusSample>(self) -> usize {
        core::mem::size_of::<T>()
    }
}

macro_rules! impl_bus_sample {
    ($($ty:ident),*) => {$(
        impl BusSample for $ty {
            const TOPIC_TYPE: TopicType = TopicType::$ty;
            fn trace(&self) -> &TraceHeader { &self.trace }
            fn trace_mut(&mut self) -> &mut TraceHeader { &mut self.trace }
        }
    )*};
}
impl_bus_sample!(MocapFrame, ObjectPoseEstimate, HandInObject, GraspPrediction, ControllerCommand, TrialAnnotation);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for t in TopicType::ALL {
            assert_eq!(TopicType::from_name(t.name()), Some(t));
            assert_eq!(TopicType::from_name(t.type_name()), Some(t));
            let version = t.type_name().strip_prefix(&format!("mpf.{}.v", t.name()));
            assert!(version.is_some_and(|v| v.parse::<u32>().is_ok()), "{}", t.type_name());
        }
        assert_eq!(TopicType::from_name("Mocapframe"), None);
    }

    #[test]
    fn protobuf_message_names_are_recognised_as_the_built_name_is() {
        for t in TopicType::ALL {
            let proto = crate::proto_message_name(t.type_name());
            assert!(crate::is_proto_message_name(t.type_name(), &proto), "{proto}");
            assert_eq!(TopicType::from_name(&proto), Some(t));
            for near in [&proto[1..], &format!("{proto}x"), &proto.replace(".v", ".w"), t.type_name()] {
                assert!(!crate::is_proto_message_name(t.type_name(), near), "{near}");
            }
        }
    }

    #[test]
    fn a_type_is_written_by_its_short_name_and_an_unknown_one_is_refused() {
        assert_eq!(serde_json::to_string(&TopicType::HandInObject).unwrap(), "\"HandInObject\"");
        let versioned: TopicType = serde_json::from_str("\"mpf.HandInObject.v3\"").unwrap();
        assert_eq!(versioned, TopicType::HandInObject);
        let e = serde_json::from_str::<TopicType>("\"HandPose\"").unwrap_err().to_string();
        assert!(e.contains("unknown topic type `HandPose`") && e.contains("MocapFrame, "), "{e}");
    }
}

//! The sample types that cross process boundaries on the mpf bus.
//!
//! Every type here is `#[repr(C)]`, holds only primitives and fixed-size arrays, and derives
//! iceoryx2's `ZeroCopySend` with an explicit, versioned `#[type_name]`: iceoryx2 checks
//! compatibility by name, size and alignment only, so a layout change must change the name.
//! A Python `ctypes` mirror (`tests/python/bus_types.py`) depends on the layouts; the layout
//! tests at the bottom of each module pin sizes and offsets.
//!
//! This crate knows nothing of ports or services: it is plain data, JSON views of it (for MCAP
//! channels and `mpf echo`) and conversions to and from nalgebra.

mod flags;
mod json;
pub mod layout;
mod pose;
mod samples;
mod timeline;
mod topic_type;
mod trace;

pub use flags::{ReachFlags, SampleFlags};
pub use json::{is_proto_message_name, proto_message_name, BusJson, BusProto, JsonError, ProtoError};
pub use pose::{Pose, PoseError, UNIT_NORM_TOLERANCE};
pub use samples::{
    ControllerCommand, GraspCandidate, GraspPrediction, HandInObject, MocapFrame, ObjectPoseEstimate, ReachState,
    RigidBody, TrialAnnotation, MAX_RIGID_BODIES, MAX_RUNNER_UPS,
};
pub use timeline::TrialTimeline;
pub use topic_type::{BusSample, TopicType, TopicTypeVisitor};
pub use trace::{FixedName, StageStamp, TraceHeader, MAX_STAGES};

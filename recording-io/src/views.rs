//! Foxglove well-known views of our samples, as the Foxglove SDK's own message types.
//!
//! One source of the Foxglove schemas: the SDK (`foxglove` crate, pinned) gives the message
//! types, their protobuf encoding and their schemas (a `FileDescriptorSet`). The logger writes
//! these views into recordings and the live view serves them over the Foxglove WebSocket
//! protocol, so a recording and a live run show the same panels.

use bus_types::{BusJson, GraspPrediction, HandInObject, MocapFrame, ObjectPoseEstimate, SampleFlags, TopicType};
use foxglove::messages::{
    Color, CubePrimitive, FrameTransform, FrameTransforms, Pose, PoseInFrame, Quaternion, SceneEntity, SceneUpdate,
    TextPrimitive, Timestamp, Vector3,
};
use foxglove::Encode;
use serde_json::Value;

/// One Foxglove message derived from a sample.
#[derive(Debug, Clone, PartialEq)]
pub enum ViewMessage {
    Transforms(FrameTransforms),
    Pose(PoseInFrame),
    Scene(SceneUpdate),
}

impl ViewMessage {
    /// The schema name (`foxglove.PoseInFrame`).
    pub fn schema_name(&self) -> &'static str {
        match self {
            ViewMessage::Transforms(_) => "foxglove.FrameTransforms",
            ViewMessage::Pose(_) => "foxglove.PoseInFrame",
            ViewMessage::Scene(_) => "foxglove.SceneUpdate",
        }
    }

    /// The SDK's schema of this message type (protobuf, a serialized `FileDescriptorSet`).
    pub fn schema(&self) -> foxglove::Schema {
        let schema = match self {
            ViewMessage::Transforms(_) => FrameTransforms::get_schema(),
            ViewMessage::Pose(_) => PoseInFrame::get_schema(),
            ViewMessage::Scene(_) => SceneUpdate::get_schema(),
        };
        schema.expect("the SDK's well-known types carry their schema")
    }

    /// The message encoding (`protobuf`).
    pub fn message_encoding(&self) -> String {
        PoseInFrame::get_message_encoding()
    }

    /// Appends the encoded message to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        // Encoding into a growable Vec cannot run out of space, the only way prost fails.
        let encoded = match self {
            ViewMessage::Transforms(m) => m.encode(out),
            ViewMessage::Pose(m) => m.encode(out),
            ViewMessage::Scene(m) => m.encode(out),
        };
        encoded.expect("encoding into a Vec cannot fail");
    }
}

/// One Foxglove message derived from a sample: its topic and body.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    pub topic: String,
    pub message: ViewMessage,
}

fn time(ns: u64) -> Timestamp {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

/// A finite pose from our JSON view, or `None` (Foxglove is never shown an invented pose).
/// A bus pose as Foxglove's; `None` for a non-finite one (Foxglove is never shown an invented
/// pose).
fn foxglove_pose(pose: &bus_types::Pose) -> Option<Pose> {
    let [x, y, z] = pose.translation;
    let [qx, qy, qz, qw] = pose.rotation_xyzw;
    [x, y, z, qx, qy, qz, qw].iter().all(|v| v.is_finite()).then_some(Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(Quaternion { x: qx, y: qy, z: qz, w: qw }),
    })
}

fn pose_in_frame(topic: String, stamp: Timestamp, frame: &str, pose: Pose) -> View {
    View {
        topic,
        message: ViewMessage::Pose(PoseInFrame { timestamp: Some(stamp), frame_id: frame.into(), pose: Some(pose) }),
    }
}

/// The predicted grasp as a 3D marker: a hand-sized box at the predicted wrist pose and a label
/// with the pre-shape and its probability (orange until the reach commits, green after).
fn grasp_marker(topic: String, stamp: Timestamp, frame: &str, pose: Pose, sample: &GraspPrediction) -> View {
    let preshape = sample.best.preshape;
    let probability = sample.best.probability;
    let committed = sample.reach.flags.contains(bus_types::ReachFlags::COMMITTED);
    let color =
        if committed { Color { r: 0.2, g: 0.8, b: 0.3, a: 0.8 } } else { Color { r: 1.0, g: 0.6, b: 0.1, a: 0.6 } };
    let label = format!("pre-shape {preshape}  p={probability:.2}{}", if committed { "  committed" } else { "" });
    let mut label_pose = pose;
    if let Some(p) = label_pose.position.as_mut() {
        p.z += 0.08;
    }
    let entity = SceneEntity {
        timestamp: Some(stamp),
        frame_id: frame.into(),
        id: "predicted-grasp".into(),
        cubes: vec![CubePrimitive {
            pose: Some(pose),
            size: Some(Vector3 { x: 0.09, y: 0.03, z: 0.18 }),
            color: Some(color),
        }],
        texts: vec![TextPrimitive {
            pose: Some(label_pose),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: Some(Color { r: 1.0, g: 1.0, b: 1.0, a: 1.0 }),
            text: label,
        }],
        ..Default::default()
    };
    View { topic, message: ViewMessage::Scene(SceneUpdate { deletions: vec![], entities: vec![entity] }) }
}

/// The frames the views have put in `/tf` so far, so that every view's frame is there whatever
/// the tracked bodies are called: when no body carries the object frame's name (a lab's
/// `Box` or `Mug`), the object-pose estimates place it (they are the frame the hand's pose in
/// the object was computed in).
#[derive(Debug, Clone, Default)]
pub struct TfFrames {
    bodies: std::collections::BTreeSet<String>,
}

impl TfFrames {
    /// Whether a tracked body of that name has been in `/tf`.
    pub fn has_body(&self, name: &str) -> bool {
        self.bodies.contains(name)
    }
}

/// The Foxglove views of one sample, given as its JSON view. `mcap_topic` is the sample's own
/// channel topic and `object_frame` the frame name that object-frame poses are expressed in;
/// `tf` is what earlier samples put in `/tf`.
///
/// Invalid or non-finite poses produce no view: Foxglove is never shown an invented pose.
pub fn views_of(ty: TopicType, mcap_topic: &str, sample: &Value, object_frame: &str, tf: &mut TfFrames) -> Vec<View> {
    // One implementation of the views, over the typed sample: a JSON view that is not a
    // sample of its type has none.
    let typed = match ty {
        TopicType::MocapFrame => MocapFrame::from_json(sample).ok().map(Viewed::Frame),
        TopicType::ObjectPoseEstimate => ObjectPoseEstimate::from_json(sample).ok().map(Viewed::Estimate),
        TopicType::HandInObject => HandInObject::from_json(sample).ok().map(Viewed::Hand),
        TopicType::GraspPrediction => GraspPrediction::from_json(sample).ok().map(Viewed::Prediction),
        TopicType::ControllerCommand | TopicType::TrialAnnotation => None,
    };
    typed.map(|t| views_of_typed(&t, mcap_topic, object_frame, tf)).unwrap_or_default()
}

/// [`views_of`] a bus sample given as its bytes (its `#[repr(C)]` layout, as a recorder holds
/// it): no JSON tree is built. Bytes of another size than the type's give no views.
pub fn views_of_bytes(
    ty: TopicType,
    mcap_topic: &str,
    bytes: &[u8],
    object_frame: &str,
    tf: &mut TfFrames,
) -> Vec<View> {
    fn read<T: bytemuck::Pod>(bytes: &[u8]) -> Option<T> {
        (bytes.len() == std::mem::size_of::<T>()).then(|| bytemuck::pod_read_unaligned(bytes))
    }
    let typed = match ty {
        TopicType::MocapFrame => read(bytes).map(Viewed::Frame),
        TopicType::ObjectPoseEstimate => read(bytes).map(Viewed::Estimate),
        TopicType::HandInObject => read(bytes).map(Viewed::Hand),
        TopicType::GraspPrediction => read(bytes).map(Viewed::Prediction),
        TopicType::ControllerCommand | TopicType::TrialAnnotation => None,
    };
    typed.map(|t| views_of_typed(&t, mcap_topic, object_frame, tf)).unwrap_or_default()
}

/// A sample of a type that has views. One lives on the stack for one call: its size is the
/// point (a box would be an allocation per sample), so the variants are not boxed.
#[allow(clippy::large_enum_variant)]
enum Viewed {
    Frame(MocapFrame),
    Estimate(ObjectPoseEstimate),
    Hand(HandInObject),
    Prediction(GraspPrediction),
}

fn views_of_typed(sample: &Viewed, mcap_topic: &str, object_frame: &str, tf: &mut TfFrames) -> Vec<View> {
    let mut views = Vec::new();
    match sample {
        Viewed::Frame(frame) => {
            let stamp = time(frame.trace.capture_ns);
            let mut transforms = Vec::new();
            for body in frame.bodies().iter().filter(|b| b.is_valid()) {
                let name = body.name.as_string();
                let Some(pose) = foxglove_pose(&body.pose) else { continue };
                if !tf.bodies.contains(&name) {
                    tf.bodies.insert(name.clone());
                }
                views.push(pose_in_frame(format!("/pose/{name}"), stamp, "world", pose));
                transforms.push(FrameTransform {
                    timestamp: Some(stamp),
                    parent_frame_id: "world".into(),
                    child_frame_id: name,
                    translation: pose.position,
                    rotation: pose.orientation,
                });
            }
            if !transforms.is_empty() {
                let tf = View { topic: "/tf".into(), message: ViewMessage::Transforms(FrameTransforms { transforms }) };
                views.insert(0, tf);
            }
        }
        Viewed::Estimate(ObjectPoseEstimate { trace, flags, pose, .. })
        | Viewed::Hand(HandInObject { trace, flags, pose, .. }) => {
            let estimate = matches!(sample, Viewed::Estimate(_));
            let stamp = time(trace.capture_ns);
            let frame = if estimate { "world" } else { object_frame };
            if let (true, Some(pose)) = (flags.contains(SampleFlags::VALID), foxglove_pose(pose)) {
                if estimate && !tf.has_body(object_frame) {
                    let transforms = vec![FrameTransform {
                        timestamp: Some(stamp),
                        parent_frame_id: "world".into(),
                        child_frame_id: object_frame.into(),
                        translation: pose.position,
                        rotation: pose.orientation,
                    }];
                    views.push(View {
                        topic: "/tf".into(),
                        message: ViewMessage::Transforms(FrameTransforms { transforms }),
                    });
                }
                views.push(pose_in_frame(format!("{mcap_topic}/pose"), stamp, frame, pose));
            }
        }
        Viewed::Prediction(prediction) => {
            let stamp = time(prediction.trace.capture_ns);
            let valid = prediction.flags.contains(SampleFlags::VALID);
            if let (true, Some(pose)) = (valid, foxglove_pose(&prediction.best.wrist_pose)) {
                views.push(pose_in_frame(format!("{mcap_topic}/wrist"), stamp, object_frame, pose));
                views.push(grasp_marker(format!("{mcap_topic}/grasp"), stamp, object_frame, pose, prediction));
            }
        }
    }
    views
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{BusJson, GraspPrediction, MocapFrame, Pose as BusPose, SampleFlags, TraceHeader};
    use foxglove::Decode;

    #[test]
    fn mocap_frame_gives_tf_and_poses_for_valid_bodies_only() {
        let bodies = [(1, "hand", BusPose::IDENTITY), (2, "object", BusPose::IDENTITY)];
        let mut frame = MocapFrame::of_bodies(0, 1_500_000_000, &bodies);
        frame.bodies[1].flags = SampleFlags::empty();
        let views =
            views_of(TopicType::MocapFrame, "/source/mocap", &frame.to_json(), "object", &mut TfFrames::default());
        assert_eq!(views.len(), 2);
        assert_eq!(views[0].topic, "/tf");
        let ViewMessage::Transforms(tf) = &views[0].message else { panic!("not transforms: {:?}", views[0]) };
        assert_eq!(tf.transforms.len(), 1);
        assert_eq!(tf.transforms[0].child_frame_id, "hand");
        assert_eq!(tf.transforms[0].timestamp, Some(Timestamp::new(1, 500_000_000)));
        assert_eq!(views[1].topic, "/pose/hand");
    }

    #[test]
    fn views_from_a_samples_bytes_are_those_from_its_json_view() {
        use bus_types::{HandInObject, ObjectPoseEstimate};
        let at = BusPose { translation: [0.5, 0.1, 0.8], rotation_xyzw: [0.0, 0.6, 0.0, 0.8] };
        let frame = MocapFrame::of_bodies(4, 1_250_000_000, &[(1, "hand", at), (2, "object", at)]);
        let valid = |trace| (TraceHeader::new(4, trace), SampleFlags::VALID);
        let (trace, flags) = valid(1_250_000_000);
        let estimate = ObjectPoseEstimate { trace, flags, pose: at, ..Default::default() };
        let hand = HandInObject { trace, flags, pose: at, ..Default::default() };
        let mut prediction = GraspPrediction { trace, flags, ..Default::default() };
        prediction.best.wrist_pose = at;
        prediction.best.preshape = 3;
        prediction.best.probability = 0.7;
        let samples: [(TopicType, serde_json::Value, Vec<u8>); 4] = [
            (TopicType::MocapFrame, frame.to_json(), bytemuck::bytes_of(&frame).to_vec()),
            (TopicType::ObjectPoseEstimate, estimate.to_json(), bytemuck::bytes_of(&estimate).to_vec()),
            (TopicType::HandInObject, hand.to_json(), bytemuck::bytes_of(&hand).to_vec()),
            (TopicType::GraspPrediction, prediction.to_json(), bytemuck::bytes_of(&prediction).to_vec()),
        ];
        for (ty, json, bytes) in samples {
            let from_json = views_of(ty, "/t", &json, "object", &mut TfFrames::default());
            let from_bytes = views_of_bytes(ty, "/t", &bytes, "object", &mut TfFrames::default());
            assert!(!from_json.is_empty(), "{ty:?} has views");
            assert_eq!(from_json, from_bytes, "{ty:?}");
            assert!(views_of_bytes(ty, "/t", &bytes[1..], "object", &mut TfFrames::default()).is_empty());
        }
    }

    #[test]
    fn non_finite_pose_gives_no_view() {
        let mut frame = MocapFrame::of_bodies(0, 0, &[(1, "hand", BusPose::IDENTITY)]);
        frame.bodies[0].pose.translation[0] = f64::NAN;
        assert!(views_of(TopicType::MocapFrame, "/m", &frame.to_json(), "object", &mut TfFrames::default()).is_empty());
    }

    #[test]
    fn a_valid_prediction_gives_a_wrist_pose_and_a_labelled_marker_that_decode_with_the_sdk() {
        let mut prediction = GraspPrediction { trace: TraceHeader::new(3, 2_000_000_001), ..Default::default() };
        prediction.flags = SampleFlags::VALID;
        prediction.best.preshape = 2;
        prediction.best.probability = 0.86;
        prediction.best.wrist_pose = BusPose { translation: [0.1, 0.0, 0.05], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
        let views = views_of(
            TopicType::GraspPrediction,
            "/infer/prediction",
            &prediction.to_json(),
            "object",
            &mut TfFrames::default(),
        );
        let topics: Vec<&str> = views.iter().map(|v| v.topic.as_str()).collect();
        assert_eq!(topics, ["/infer/prediction/wrist", "/infer/prediction/grasp"]);
        for view in &views {
            let mut bytes = Vec::new();
            view.message.encode(&mut bytes);
            assert_eq!(view.message.schema().encoding, "protobuf");
            assert_eq!(view.message.schema().name, view.message.schema_name());
            match &view.message {
                ViewMessage::Pose(pose) => assert_eq!(&PoseInFrame::decode(bytes.as_slice()).unwrap(), pose),
                ViewMessage::Scene(scene) => {
                    let back = SceneUpdate::decode(bytes.as_slice()).unwrap();
                    assert_eq!(&back, scene);
                    assert_eq!(back.entities[0].texts[0].text, "pre-shape 2  p=0.86");
                    assert_eq!(back.entities[0].frame_id, "object");
                }
                ViewMessage::Transforms(_) => panic!("a prediction gives no transforms"),
            }
        }
        prediction.flags = SampleFlags::empty();
        assert!(views_of(TopicType::GraspPrediction, "/p", &prediction.to_json(), "object", &mut TfFrames::default())
            .is_empty());
    }

    #[test]
    fn the_object_frame_is_in_tf_whatever_the_bodies_are_called() {
        use bus_types::ObjectPoseEstimate;
        let at = BusPose { translation: [0.5, 0.1, 0.8], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
        let frame = MocapFrame::of_bodies(1, 10, &[(1, "Right", at), (2, "Box", at)]);
        let mut tf = TfFrames::default();
        let child_frames = |views: &[View]| -> Vec<String> {
            views
                .iter()
                .filter_map(|v| match &v.message {
                    ViewMessage::Transforms(t) => {
                        Some(t.transforms.iter().map(|t| t.child_frame_id.clone()).collect::<Vec<_>>())
                    }
                    _ => None,
                })
                .flatten()
                .collect()
        };
        assert_eq!(
            child_frames(&views_of(TopicType::MocapFrame, "/rig/mocap", &frame.to_json(), "object", &mut tf)),
            ["Right", "Box"]
        );
        let estimate = ObjectPoseEstimate {
            trace: TraceHeader::new(1, 10),
            flags: SampleFlags::VALID,
            pose: at,
            ..Default::default()
        };
        let views = views_of(TopicType::ObjectPoseEstimate, "/stub/object", &estimate.to_json(), "object", &mut tf);
        assert_eq!(child_frames(&views), ["object"], "the estimate places the object frame");
        // With a body called as the object frame, that body is the frame, as before.
        let mut tf = TfFrames::default();
        let named = MocapFrame::of_bodies(1, 10, &[(1, "hand", at), (2, "object", at)]);
        views_of(TopicType::MocapFrame, "/rig/mocap", &named.to_json(), "object", &mut tf);
        let views = views_of(TopicType::ObjectPoseEstimate, "/stub/object", &estimate.to_json(), "object", &mut tf);
        assert!(child_frames(&views).is_empty());
    }
}

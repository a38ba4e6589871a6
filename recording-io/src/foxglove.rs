//! Foxglove well-known views of our samples, built from their JSON view.

use bus_types::TopicType;
use serde_json::{json, Value};

/// The official JSON schema of a Foxglove message type (`foxglove.PoseInFrame`).
pub fn foxglove_schema(name: &str) -> Option<&'static str> {
    Some(match name {
        "foxglove.FrameTransforms" => include_str!("../schemas/foxglove/FrameTransforms.json"),
        "foxglove.PoseInFrame" => include_str!("../schemas/foxglove/PoseInFrame.json"),
        "foxglove.PosesInFrame" => include_str!("../schemas/foxglove/PosesInFrame.json"),
        "foxglove.SceneUpdate" => include_str!("../schemas/foxglove/SceneUpdate.json"),
        _ => return None,
    })
}

/// One Foxglove message derived from a sample: its MCAP topic, schema name and body.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    pub topic: String,
    pub schema: &'static str,
    pub message: Value,
}

fn time(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn finite_or_zero(v: &Value) -> f64 {
    v.as_f64().filter(|x| x.is_finite()).unwrap_or(0.0)
}

fn foxglove_pose(pose: &Value) -> Option<(Value, Value)> {
    let t = pose.get("translation")?.as_array()?;
    let r = pose.get("rotation_xyzw")?.as_array()?;
    if t.len() != 3 || r.len() != 4 || t.iter().chain(r.iter()).any(|v| !v.as_f64().is_some_and(f64::is_finite)) {
        return None;
    }
    Some((
        json!({ "x": finite_or_zero(&t[0]), "y": finite_or_zero(&t[1]), "z": finite_or_zero(&t[2]) }),
        json!({ "x": finite_or_zero(&r[0]), "y": finite_or_zero(&r[1]), "z": finite_or_zero(&r[2]), "w": finite_or_zero(&r[3]) }),
    ))
}

/// The Foxglove views of one sample. `mcap_topic` is the sample's own channel topic and
/// `object_frame` the frame name that object-frame poses are expressed in.
///
/// Invalid or non-finite poses produce no view: Foxglove is never shown an invented pose.
pub fn views_of(ty: TopicType, mcap_topic: &str, sample: &Value, object_frame: &str) -> Vec<View> {
    let capture_ns = sample.pointer("/trace/capture_ns").and_then(Value::as_u64).unwrap_or(0);
    let stamp = time(capture_ns);
    let mut views = Vec::new();
    match ty {
        TopicType::MocapFrame => {
            let mut transforms = Vec::new();
            for body in sample.get("bodies").and_then(Value::as_array).into_iter().flatten() {
                if body.get("valid") != Some(&Value::Bool(true)) {
                    continue;
                }
                let name = body.get("name").and_then(Value::as_str).unwrap_or("body");
                let Some((position, orientation)) = body.get("pose").and_then(foxglove_pose) else { continue };
                transforms.push(json!({
                    "timestamp": stamp, "parent_frame_id": "world", "child_frame_id": name,
                    "translation": position, "rotation": orientation
                }));
                views.push(View {
                    topic: format!("/pose/{name}"),
                    schema: "foxglove.PoseInFrame",
                    message: json!({ "timestamp": stamp, "frame_id": "world",
                                     "pose": { "position": position, "orientation": orientation } }),
                });
            }
            if !transforms.is_empty() {
                views.insert(
                    0,
                    View {
                        topic: "/tf".into(),
                        schema: "foxglove.FrameTransforms",
                        message: json!({ "transforms": transforms }),
                    },
                );
            }
        }
        TopicType::ObjectPoseEstimate | TopicType::HandInObject => {
            let valid =
                sample.get("flags").and_then(Value::as_u64).unwrap_or(0) & u64::from(bus_types::flags::VALID) != 0;
            let frame = if ty == TopicType::ObjectPoseEstimate { "world" } else { object_frame };
            if let (true, Some((position, orientation))) = (valid, sample.get("pose").and_then(foxglove_pose)) {
                views.push(View {
                    topic: format!("{mcap_topic}/pose"),
                    schema: "foxglove.PoseInFrame",
                    message: json!({ "timestamp": stamp, "frame_id": frame,
                                     "pose": { "position": position, "orientation": orientation } }),
                });
            }
        }
        TopicType::GraspPrediction => {
            let valid =
                sample.get("flags").and_then(Value::as_u64).unwrap_or(0) & u64::from(bus_types::flags::VALID) != 0;
            if let (true, Some((position, orientation))) =
                (valid, sample.pointer("/best/wrist_pose").and_then(foxglove_pose))
            {
                views.push(View {
                    topic: format!("{mcap_topic}/wrist"),
                    schema: "foxglove.PoseInFrame",
                    message: json!({ "timestamp": stamp, "frame_id": object_frame,
                                     "pose": { "position": position, "orientation": orientation } }),
                });
            }
        }
        TopicType::ControllerCommand | TopicType::TrialAnnotation => {}
    }
    views
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{flags, BusJson, FixedName, MocapFrame, Pose, RigidBody, TraceHeader};

    #[test]
    fn mocap_frame_gives_tf_and_poses_for_valid_bodies_only() {
        let mut frame = MocapFrame { trace: TraceHeader::new(0, 1_500_000_000), ..Default::default() };
        frame.bodies[0] = RigidBody {
            id: 1,
            flags: flags::VALID,
            name: FixedName::new("hand"),
            pose: Pose::IDENTITY,
            ..Default::default()
        };
        frame.bodies[1] =
            RigidBody { id: 2, flags: 0, name: FixedName::new("object"), pose: Pose::IDENTITY, ..Default::default() };
        frame.n_bodies = 2;
        let views = views_of(TopicType::MocapFrame, "/source/mocap", &frame.to_json(), "object");
        assert_eq!(views.len(), 2);
        assert_eq!(views[0].topic, "/tf");
        assert_eq!(views[0].message["transforms"].as_array().unwrap().len(), 1);
        assert_eq!(views[0].message["transforms"][0]["timestamp"], json!({"sec": 1, "nsec": 500_000_000}));
        assert_eq!(views[1].topic, "/pose/hand");
    }

    #[test]
    fn non_finite_pose_gives_no_view() {
        let mut frame = MocapFrame::default();
        frame.bodies[0] = RigidBody {
            id: 1,
            flags: flags::VALID,
            name: FixedName::new("hand"),
            pose: Pose::IDENTITY,
            ..Default::default()
        };
        frame.bodies[0].pose.translation[0] = f64::NAN;
        frame.n_bodies = 1;
        assert!(views_of(TopicType::MocapFrame, "/m", &frame.to_json(), "object").is_empty());
    }
}

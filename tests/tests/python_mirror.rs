//! The Python ctypes mirror of the bus types has exactly the Rust layouts.

use bus_types::{
    ControllerCommand, GraspPrediction, HandInObject, MocapFrame, ObjectPoseEstimate, TopicType, TrialAnnotation,
};
use core::mem::offset_of;
use mpf_integration_tests::workspace_root;

#[test]
fn ctypes_mirror_matches_sizes_alignments_and_offsets() {
    let out = std::process::Command::new("python3")
        .arg(workspace_root().join("tests/python/bus_types.py"))
        .output()
        .expect("python3 runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let layouts: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for ty in TopicType::ALL {
        let entry = &layouts[ty.type_name()];
        assert_eq!(entry["size"], ty.size(), "{ty} size");
        assert_eq!(entry["align"], 8, "{ty} alignment");
        assert_eq!(entry["offsets"]["trace"], 0);
    }
    let offsets = [
        ("mpf.MocapFrame.v1", "frame_number", offset_of!(MocapFrame, frame_number)),
        ("mpf.MocapFrame.v1", "bodies", offset_of!(MocapFrame, bodies)),
        ("mpf.ObjectPoseEstimate.v3", "available_ns", offset_of!(ObjectPoseEstimate, available_ns)),
        ("mpf.ObjectPoseEstimate.v3", "pose", offset_of!(ObjectPoseEstimate, pose)),
        ("mpf.ObjectPoseEstimate.v3", "translation_sigma_m", offset_of!(ObjectPoseEstimate, translation_sigma_m)),
        ("mpf.ObjectPoseEstimate.v3", "rotation_sigma_rad", offset_of!(ObjectPoseEstimate, rotation_sigma_rad)),
        ("mpf.HandInObject.v3", "object_pose_age_ns", offset_of!(HandInObject, object_pose_age_ns)),
        ("mpf.HandInObject.v3", "pose", offset_of!(HandInObject, pose)),
        ("mpf.HandInObject.v3", "object_translation_sigma_m", offset_of!(HandInObject, object_translation_sigma_m)),
        ("mpf.HandInObject.v3", "object_rotation_sigma_rad", offset_of!(HandInObject, object_rotation_sigma_rad)),
        ("mpf.HandInObject.v3", "object_in_world", offset_of!(HandInObject, object_in_world)),
        ("mpf.GraspPrediction.v2", "best", offset_of!(GraspPrediction, best)),
        ("mpf.GraspPrediction.v2", "runner_ups", offset_of!(GraspPrediction, runner_ups)),
        ("mpf.GraspPrediction.v2", "reach", offset_of!(GraspPrediction, reach)),
        ("mpf.ControllerCommand.v1", "pronation_rad", offset_of!(ControllerCommand, pronation_rad)),
        ("mpf.ControllerCommand.v1", "wrist_target", offset_of!(ControllerCommand, wrist_target)),
        ("mpf.TrialAnnotation.v1", "rest_start_ns", offset_of!(TrialAnnotation, rest_start_ns)),
        ("mpf.TrialAnnotation.v1", "object_in_world", offset_of!(TrialAnnotation, object_in_world)),
    ];
    for (type_name, field, offset) in offsets {
        assert_eq!(layouts[type_name]["offsets"][field], offset, "{type_name}.{field}");
    }
}

/// Google's protobuf (Python), an implementation independent of ours, decodes the pinned
/// protobuf samples of every type with their pinned schemas to the values of the JSON views.
#[test]
fn googles_protobuf_decodes_our_messages_to_the_json_views_values() {
    let root = mpf_integration_tests::workspace_root();
    let out = std::process::Command::new("python3")
        .arg(root.join("tests/python/check_proto.py"))
        .arg(root.join("bus-types/tests/views"))
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "check_proto.py failed (its packages: `python3 -m pip install -r tests/python/requirements.txt`):\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

//! The real takes of other labs (`../shared/fixtures/real-takes`, sources and licences in its
//! `SOURCES.md`; read there, never copied into the tree): each is inspected, imported (a marker set where it has only markers) and
//! replayed through `pipelines/replay.toml` with its own body names: 0 gaps, nothing invalid
//! marked VALID, every pose view in a frame that `/tf` has.

use mpf_integration_tests::*;
use std::path::Path;
use test_support::{mocap_frames, ok};

/// A marker set per real take: which of its markers form two bodies.
fn fixture_sets() -> Vec<(&'static str, &'static str)> {
    vec![
        ("motive_1.24_rigidbody_gliderstudio.csv", ""),
        ("motive_1.23_rigidbody_markers_parse_optitrack_csv.csv", ""),
        (
            "motive_1.24_markers_only_gliderstudio.csv",
            "[body.glider]\nmarkers = [\"*Marker 001\", \"*Marker 002\", \"*Marker 003\", \"*Marker 004\", \"*Marker 005\"]\n",
        ),
        (
            "qtm_3d_hand_embodiment_300frames.tsv",
            "[body.hand]\nmarkers = [\"hand_top\", \"hand_left\", \"hand_right\"]\n[body.pillow]\nmarkers = [\"pillow_t*\", \"pillow_left\", \"pillow_right\"]\n",
        ),
        (
            "vicon_nexus_pycgm_sample_static.c3d",
            "[body.hand]\nmarkers = [\"RWRA\", \"RWRB\", \"RFIN\"]\n[body.head]\nmarkers = [\"RFHD\", \"LFHD\", \"RBHD\", \"LBHD\"]\n",
        ),
        (
            "qualisys_qtm_cgm2_static_emg.c3d",
            "[body.hand]\nmarkers = [\"RWRA\", \"RWRB\", \"RFIN\"]\n[body.head]\nmarkers = [\"RFHD\", \"LFHD\", \"RBHD\", \"LBHD\"]\n",
        ),
        (
            "motive_optitrack_ktk_tennis_serve.c3d",
            "[body.hand]\nmarkers = [\"*:RWRA\", \"*:RWRB\", \"*:RFIN\"]\n[body.head]\nmarkers = [\"*:RFHD\", \"*:LFHD\", \"*:RBHD\", \"*:LBHD\"]\n",
        ),
        (
            "optotrak_ktk_racing_probing_olecrane_R.c3d",
            "[body.hand]\nmarkers = [\"GloveR*1\", \"GloveR*2\", \"GloveR*3\"]\n[body.head]\nmarkers = [\"Head1\", \"Head2\", \"Head3\"]\n",
        ),
    ]
}

#[test]
fn real_takes_of_other_labs_import_inspect_and_replay_with_nothing_invalid_marked_valid() {
    let Some(fixtures) = test_support::shared_fixture_folder(
        "real-takes",
        "real_takes_of_other_labs_import_inspect_and_replay_with_nothing_invalid_marked_valid",
    ) else {
        return;
    };
    let scratch = Scratch::new("realtakes");
    let dir = scratch.path.clone();
    for (file, set) in fixture_sets() {
        let take = fixtures.join(file);
        let report = ok(mpf(&dir.join("runs")).current_dir(&dir).arg("inspect").arg(&take));
        assert!(
            report.contains("next:\n  mpf ") && report.contains("mpf import") && report.contains("speed over time"),
            "{file}: {report}"
        );
        let out = dir.join(format!("{file}.mcap"));
        let mut import = mpf(&dir.join("runs"));
        import.arg("import").arg(&take).arg("--out").arg(&out);
        if !set.is_empty() {
            let path = dir.join(format!("{file}.markers.toml"));
            std::fs::write(&path, set).unwrap();
            import.arg("--markers").arg(&path);
        }
        ok(&mut import);
        let frames = mocap_frames(&out);
        assert!(frames.len() >= 5, "{file}");
        let mut valid = 0;
        for frame in &frames {
            for body in frame.bodies() {
                if body.is_valid() {
                    valid += 1;
                    assert!(body.pose.to_isometry().is_ok(), "{file}: a VALID body with a bad pose: {:?}", body.pose);
                    assert!(body.pose.translation.iter().all(|v| v.is_finite() && v.abs() < 100.0), "{file}");
                }
            }
        }
        // Real takes have real occlusions (the glider is mostly out of view).
        assert!(valid * 4 > frames.len(), "{file}: {valid} valid bodies in {} frames", frames.len());
        let names: Vec<String> = frames[0].bodies().iter().map(|b| b.name.as_string()).collect();
        replay(&dir, &out, &names[0], names.last().unwrap());
    }
}

/// The imported take through `pipelines/replay.toml` as fast as it goes, with its own body names:
/// 0 errors, nothing invalid marked VALID, every view in a frame that `/tf` has.
fn replay(dir: &Path, take: &Path, hand: &str, object: &str) {
    use foxglove::Decode;
    let out = take.with_extension("replay.mcap");
    let id = run_id(&take.file_name().unwrap().to_string_lossy());
    let sets = [
        format!("source.config.file={}", take.display()),
        "source.config.speed=0".to_string(),
        format!("transformer.config.hand_body={hand}"),
        format!("transformer.config.object_body={object}"),
        format!("stub.config.object_body={object}"),
        format!("logger.config.file={}", out.display()),
    ];
    let mut run = mpf(&dir.join("runs"));
    run.args(["run", "pipelines/replay.toml", "--run-id", &id]);
    for set in &sets {
        run.arg("--set").arg(set);
    }
    ok(&mut run);
    let recording = recording_io::read_recording(&out, |_| true).unwrap();
    let mut tf: std::collections::BTreeSet<String> = ["world".to_string()].into();
    let (mut valid, mut views) = (0, 0);
    // In log-time order, as Foxglove plays it (a logger draining several queues writes out of it).
    let mut messages: Vec<&recording_io::RecordedMessage> = recording.messages.iter().collect();
    messages.sort_by_key(|m| m.log_time);
    for m in messages {
        use bus_types::TopicType as T;
        match m.topic_type() {
            Some(T::HandInObject | T::GraspPrediction | T::ObjectPoseEstimate) => {
                let json = m.json().unwrap();
                if json["flags"].as_u64().unwrap() & 1 != 0 {
                    valid += 1;
                    let pose = json.get("pose").unwrap_or(&json["best"]["wrist_pose"]);
                    let number = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
                    let t: Vec<f64> = pose["translation"].as_array().unwrap().iter().map(number).collect();
                    let r: Vec<f64> = pose["rotation_xyzw"].as_array().unwrap().iter().map(number).collect();
                    let pose =
                        bus_types::Pose { translation: [t[0], t[1], t[2]], rotation_xyzw: [r[0], r[1], r[2], r[3]] };
                    assert!(pose.to_isometry().is_ok(), "{}: VALID with {pose:?}", take.display());
                }
            }
            _ if m.schema_name == "foxglove.FrameTransforms" => {
                let t = foxglove::messages::FrameTransforms::decode(m.data.as_slice()).unwrap();
                tf.extend(t.transforms.into_iter().map(|t| t.child_frame_id));
            }
            _ if m.schema_name == "foxglove.PoseInFrame" => {
                let p = foxglove::messages::PoseInFrame::decode(m.data.as_slice()).unwrap();
                views += 1;
                assert!(
                    tf.contains(&p.frame_id),
                    "{}: {} in frame `{}`, not in /tf {tf:?}",
                    take.display(),
                    m.topic,
                    p.frame_id
                );
            }
            _ => {}
        }
    }
    // A five-frame take ends before the estimator's first estimate is due.
    let frames = recording.messages.iter().filter(|m| m.topic_type() == Some(bus_types::TopicType::MocapFrame)).count();
    assert!(views > 0 && (valid > 0 || frames < 50), "{}: {valid} valid samples, {views} views", take.display());
    assert_eq!(recording.metadata["mpf.logger"]["total.gaps"], "0");
}

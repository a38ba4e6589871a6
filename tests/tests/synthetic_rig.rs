//! The synthetic rig end to end: `mpf synth` files and the live `synthetic` source.

use mpf_integration_tests::*;
use std::time::Duration;

fn synth(out: &std::path::Path, extra: &[&str]) {
    let status = mpf(&std::env::temp_dir()).arg("synth").arg("--out").arg(out).args(extra).output().unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
}

#[test]
fn the_same_seed_gives_byte_identical_files_that_python_reads() {
    let scratch = Scratch::new("synth");
    let (a, b, c) = (scratch.path.join("a.mcap"), scratch.path.join("b.mcap"), scratch.path.join("c.mcap"));
    let args = ["--objects", "mug,banana", "--trials", "6", "--seed", "9"];
    synth(&a, &args);
    synth(&b, &args);
    synth(&c, &["--objects", "mug,banana", "--trials", "6", "--seed", "10"]);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "same seed, same bytes");
    assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&c).unwrap());
    // Official Python reader, with every message validated against its (Foxglove) schema.
    let out = std::process::Command::new("python3")
        .arg(workspace_root().join("tests/python/check_mcap.py"))
        .arg(&a)
        .args(["--expect-topic", "/rig/trials", "--expect-count", "6"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let recording = recording_io::read_recording(&a, |_| true).unwrap();
    assert_eq!(recording.metadata["mpf.synth"]["seed"], "9");
    let trials = messages_on(&recording, "/rig/trials");
    assert!(trials.iter().all(|t| t["object_id"] == 13 || t["object_id"] == 9), "only the mug (13) and the banana (9)");
    // Dropout frames are flagged, never dropped: the frame count is continuous.
    let frames = messages_on(&recording, "/rig/mocap");
    assert!(frames
        .windows(2)
        .all(|w| w[1]["frame_number"].as_u64().unwrap() == w[0]["frame_number"].as_u64().unwrap() + 1));
}

#[test]
fn a_live_synthetic_run_records_the_same_session_as_mpf_synth() {
    let scratch = Scratch::new("live");
    let offline = scratch.path.join("offline.mcap");
    synth(&offline, &["--objects", "tomato_soup_can", "--trials", "3", "--seed", "5"]);
    let live = scratch.path.join("live.mcap");
    let pipeline = write_pipeline(
        &scratch.path,
        "live.toml",
        &format!(
            r#"
[nodes.source]
kind = "mocap-source"
[nodes.source.config]
backend = "synthetic"
seed = 5
objects = ["tomato_soup_can"]
trials = 3
speed = 3.0

[nodes.logger]
kind = "logger"
inputs = {{ all = "*" }}
[nodes.logger.config]
file = "{}"
"#,
            live.display()
        ),
    );
    let mut command = mpf(&scratch.path.join("runs"));
    command.arg("run").arg(&pipeline).args(["--run-id", &run_id("live")]);
    let out = Running::spawn(command).wait(Duration::from_secs(60));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let offline = recording_io::read_recording(&offline, |_| true).unwrap();
    let live = recording_io::read_recording(&live, |_| true).unwrap();
    let (off_frames, live_frames) = (messages_on(&offline, "/rig/mocap"), messages_on(&live, "/source/mocap"));
    assert_eq!(off_frames.len(), live_frames.len());
    for (a, b) in off_frames.iter().zip(&live_frames) {
        // Same measurements; only the clock differs (live capture times are the host's).
        assert_eq!(a["frame_number"], b["frame_number"]);
        assert_eq!(a["bodies"], b["bodies"]);
    }
    let (off_trials, live_trials) = (messages_on(&offline, "/rig/trials"), messages_on(&live, "/source/trials"));
    assert_eq!(off_trials.len(), 3);
    for (a, b) in off_trials.iter().zip(&live_trials) {
        for key in
            ["trial", "subject", "object_id", "preshape", "grasp_id", "placement", "grasp_in_object", "object_in_world"]
        {
            assert_eq!(a[key], b[key], "{key}");
        }
        // The phases keep their recorded durations at any speed (this run: speed 3), as the
        // capture clock keeps the recorded spacing; only the release is faster.
        let span = |t: &serde_json::Value, k: &str| {
            t[k].as_u64().unwrap() as f64 - t["rest_start_ns"].as_u64().unwrap() as f64
        };
        assert!((span(b, "contact_ns") - span(a, "contact_ns")).abs() < 1e6);
    }
    assert_eq!(live.metadata["mpf.logger"]["total.gaps"], "0");
}

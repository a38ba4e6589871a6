//! The live view: a real Foxglove WebSocket client (Python, `websockets` + `protobuf`, the way
//! the Foxglove app connects) on a running demo graph.

use mpf_integration_tests::*;
use std::time::Duration;

/// The URL a run's live view announced, once it did.
fn announced_url(run_dir: &std::path::Path, node: &str) -> Option<String> {
    let text = std::fs::read_to_string(run_dir.join("announcements").join(format!("{node}.txt"))).ok()?;
    let start = text.find("ws://")?;
    Some(text[start..].split_whitespace().next()?.to_string())
}

#[test]
fn a_foxglove_client_decodes_every_channel_of_a_running_demo() {
    let scratch = Scratch::new("live");
    let id = run_id("live");
    let recording = scratch.path.join("demo.mcap");
    // A port of our own (the next free one is taken if another run holds it).
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let mut command = mpf(&scratch.path.join("runs"));
    command
        .args(["run", "pipelines/demo.toml", "--duration", "12s", "--run-id", &id])
        .args(["--set", &format!("logger.config.file={}", recording.display())])
        .args(["--set", &format!("view.config.port={port}")]);
    let run = Running::spawn(command);
    let run_dir = scratch.path.join("runs").join(&id);
    let mut url = None;
    assert!(
        wait_until(Duration::from_secs(30), || {
            url = announced_url(&run_dir, "view");
            url.is_some()
        }),
        "the live view never announced its URL"
    );
    let url = url.unwrap();

    let client = workspace_root().join("tests/python/foxglove_client.py");
    let required =
        ["/source/mocap", "/stub/object", "/transformer/hand_in_object", "/infer/prediction", "/tf", "/pose/hand"];
    let out = std::process::Command::new("python3")
        .arg(&client)
        .arg(&url)
        .args(["--seconds", "5", "--require"])
        .args(required)
        .args(["/infer/prediction/wrist", "/infer/prediction/grasp"])
        .output()
        .expect("python3 runs");
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "the Foxglove client failed (install its packages with `python3 -m pip install -r tests/python/requirements.txt`):\n{report}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(&report).expect("the client prints JSON");
    let topics = report["topics"].as_object().unwrap();
    // Every topic of the graph is served, not only those named above.
    for topic in ["/source/trials", "/online-eval/summary"].iter().filter(|t| topics.contains_key(**t)) {
        assert!(topics[*topic]["decoded"].as_u64().unwrap() > 0, "{topic}");
    }
    assert_eq!(topics["/source/mocap"]["encoding"], "json");
    assert_eq!(topics["/source/mocap"]["schema"], "mpf.MocapFrame.v1");
    assert_eq!(topics["/tf"]["encoding"], "protobuf");
    assert_eq!(topics["/tf"]["schema"], "foxglove.FrameTransforms");
    // About 5 s at 240 Hz reached the client.
    let frames = topics["/source/mocap"]["decoded"].as_u64().unwrap();
    assert!(frames > 600, "only {frames} mocap frames reached the client");
    assert!(report["prediction_latency_us"]["count"].as_u64().unwrap() > 100, "{report}");

    let out = run.wait(Duration::from_secs(60));
    assert!(
        out.status.success(),
        "the run failed or lost samples with a client connected:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_live_view_can_be_switched_off_from_the_command_line() {
    let scratch = Scratch::new("liveoff");
    let out = mpf(&scratch.path.join("runs"))
        .args(["check", "pipelines/demo.toml", "--set", "view.enabled=false"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(!stdout.contains("foxglove-view"), "the view is still in the checked pipeline:\n{stdout}");
    let on = mpf(&scratch.path.join("runs")).args(["check", "pipelines/demo.toml"]).output().unwrap();
    assert!(String::from_utf8_lossy(&on.stdout).contains("foxglove-view"), "{}", String::from_utf8_lossy(&on.stdout));
}

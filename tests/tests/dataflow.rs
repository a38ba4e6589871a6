//! Real processes on a real bus: flow, loss accounting, restarts, shutdown, isolation.

use mpf_integration_tests::*;
use std::time::Duration;

fn flow_pipeline(recording: &std::path::Path, output: &std::path::Path, speed: f64, extra: &str) -> String {
    format!(
        r#"
[pipeline]
name = "flow-test"

[nodes.source]
kind = "mocap-source"
[nodes.source.config]
backend = "replay"
file = "{}"
speed = {speed}

[nodes.transformer]
kind = "frame-transformer"
inputs = {{ mocap = "source.mocap" }}

[nodes.logger]
kind = "logger"
inputs = {{ all = "*" }}
[nodes.logger.config]
file = "{}"
flush_interval_ms = 200
{extra}
"#,
        recording.display(),
        output.display()
    )
}

#[test]
fn samples_flow_source_to_transformer_to_logger_without_loss() {
    let scratch = Scratch::new("flow");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 480, 240.0);
    let output = scratch.path.join("out.mcap");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &flow_pipeline(&recording, &output, 1.0, ""));
    let run = Running::spawn({
        let mut c = mpf(&scratch.path.join("runs"));
        c.args(["run"]).arg(&pipeline).args(["--run-id", &run_id("flow")]);
        c
    });
    let out = run.wait(Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "mpf run failed: {stderr}\n{}", String::from_utf8_lossy(&out.stdout));

    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    assert!(recording.damage.is_none(), "{:?}", recording.damage);
    let mocap = messages_on(&recording, "/source/mocap");
    let hand = messages_on(&recording, "/transformer/hand_in_object");
    assert_eq!(mocap.len(), 480, "every replayed frame recorded");
    assert_eq!(hand.len(), 480, "every frame transformed and recorded");
    let meta = &recording.metadata["mpf.logger"];
    assert_eq!(meta["source.mocap.received"], "480");
    assert_eq!(meta["transformer.hand_in_object.gaps"], "0");
    assert_eq!(meta["total.gaps"], "0");
    // Sequence numbers travel unchanged through the transformer.
    for (i, sample) in hand.iter().enumerate() {
        assert_eq!(sample["trace"]["origin_seq"], i as u64);
        assert_eq!(sample["flags"], 1, "valid hand-in-object pose");
        let stamps = sample["trace"]["stamps"].as_array().unwrap();
        assert_eq!(stamps.len(), 2);
        assert_eq!(stamps[0]["node"], "source");
        assert_eq!(stamps[1]["node"], "transformer");
    }
    // Foxglove views are there.
    assert_eq!(messages_on(&recording, "/tf").len(), 480);
    assert_eq!(messages_on(&recording, "/transformer/hand_in_object/pose").len(), 480);
}

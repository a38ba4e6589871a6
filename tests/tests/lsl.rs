//! Lab Streaming Layer against an independent peer: pylsl (PyPI's wheel, with its own liblsl).
//! A Python outlet's EMG stream is recorded by the lsl-inlet node of a running graph, and a
//! Python inlet receives what the lsl-outlet node publishes. Both need LSL's discovery on this
//! host (multicast or broadcast on loopback).

use mpf_integration_tests::{mpf, run_id, workspace_root, write_pipeline, Running, Scratch};
use std::process::Command;
use std::time::Duration;

fn python(script: &str) -> Command {
    let mut command = Command::new("python3");
    command.current_dir(workspace_root().join("tests/python")).arg(script);
    command
}

fn stdout_lines(out: &std::process::Output, what: &str) -> Vec<serde_json::Value> {
    assert!(
        out.status.success(),
        "{what} failed (its packages: `python3 -m pip install -r tests/python/requirements.txt`):\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[test]
fn a_python_emg_outlet_is_recorded_beside_the_run_with_every_sample_on_time() {
    let scratch = Scratch::new("lslemg");
    let name = format!("test-emg-{}", std::process::id());
    let emg_file = scratch.path.join("emg.mcap");
    // The outlet waits for our inlet before its first sample, then streams 3 s at 1 kHz.
    let outlet = Running::spawn({
        let mut c = python("lsl_emg_outlet.py");
        c.args([&name, "3"]);
        c
    });
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["run", "pipelines/record-with-emg.toml", "--run-id", &run_id("lslemg"), "--duration", "9s"]);
    command.arg("--set").arg(format!("emg.config.file={}", emg_file.display()));
    command.arg("--set").arg(format!("emg.config.query=name='{name}'"));
    command.args(["--set", "emg.config.resolve_every_s=0.2"]);
    command.arg("--set").arg(format!("logger.config.file={}", scratch.path.join("run.mcap").display()));
    let graph = Running::spawn(command);
    let sent = stdout_lines(&outlet.wait(Duration::from_secs(90)), "the pylsl outlet");
    let out = graph.wait(Duration::from_secs(90));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (t0, rate, n) =
        (sent[0]["t0"].as_f64().unwrap(), sent[0]["rate"].as_f64().unwrap(), sent[0]["samples"].as_u64().unwrap());

    let recording = recording_io::read_recording(&emg_file, |_| true).unwrap();
    assert!(recording.damage.is_none(), "{:?}", recording.damage);
    let topic = format!("/lsl/{name}");
    let samples: Vec<serde_json::Value> =
        recording.messages.iter().filter(|m| m.topic == topic).map(|m| m.json().unwrap()).collect();
    assert_eq!(samples.len() as u64, n, "every sample of the outlet is recorded");
    let mut worst_ms: f64 = 0.0;
    for (i, s) in samples.iter().enumerate() {
        let values = s["values"].as_array().unwrap();
        assert_eq!(values.len(), 8);
        assert_eq!(values[0].as_f64(), Some(i as f64), "in order, none missing");
        assert_eq!(values[3].as_f64(), Some(3.0 * i as f64));
        let sent_at = t0 + i as f64 / rate;
        worst_ms = worst_ms.max((s["lsl_time"].as_f64().unwrap() - sent_at).abs() * 1e3);
        // mpf's clock: the same instant, by the stored mapping.
        let time_ns = s["time_ns"].as_u64().unwrap();
        assert!(time_ns > 1_600_000_000_000_000_000, "on the epoch clock: {time_ns}");
    }
    assert!(worst_ms < 1.0, "timestamps within 1 ms of the outlet's: worst {worst_ms:.3} ms");
    let spacing: Vec<u64> =
        samples.windows(2).map(|w| w[1]["time_ns"].as_u64().unwrap() - w[0]["time_ns"].as_u64().unwrap()).collect();
    assert!(spacing.iter().all(|d| d.abs_diff(1_000_000) < 1_000), "1 ms apart on mpf's clock too");
    let described = &recording.metadata[&format!("lsl:{topic}")];
    assert_eq!(described["channel_count"], "8");
    assert_eq!(described["type"], "EMG");
    assert!(described["xml"].contains("<label>emg7</label>"), "the description is kept");
    assert!(recording.messages.iter().any(|m| m.topic == "/lsl/clock"), "the clock mapping is stored");
    assert_eq!(recording.metadata["lsl.summary"][&format!("samples:{topic}")], n.to_string());
}

#[test]
fn a_pylsl_inlet_receives_every_prediction_in_order_as_the_logger_recorded_it() {
    let scratch = Scratch::new("lslout");
    let id = run_id("lslout");
    let logged = scratch.path.join("predictions.mcap");
    let pipeline = write_pipeline(
        &scratch.path,
        "replay-lsl.toml",
        &format!(
            "include = [\"{}\"]\n[nodes.lsl-out]\nkind = \"lsl-outlet\"\ninputs = {{ prediction = \"infer.prediction\" }}\n\
             [nodes.lsl-out.config]\nwait_for_consumers_s = 60.0\n",
            workspace_root().join("pipelines/replay.toml").display()
        ),
    );
    // The receiver first: the outlet holds the graph's start until it has connected.
    let received_file = scratch.path.join("received.jsonl");
    let receiver = Running::spawn({
        let mut c = python("lsl_receive_predictions.py");
        c.args([&id, "4"]).arg(&received_file);
        c
    });
    let mut command = mpf(&scratch.path.join("runs"));
    command.arg("run").arg(&pipeline).args(["--run-id", &id, "--set", "source.config.max_frames=1200"]);
    // The outlet reports ready once the receiver has connected.
    command.args(["--ready-timeout", "70s"]);
    command.arg("--set").arg(format!("logger.config.file={}", logged.display()));
    let out = Running::spawn(command).wait(Duration::from_secs(120));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    stdout_lines(&receiver.wait(Duration::from_secs(60)), "the pylsl inlet");
    let lines: Vec<serde_json::Value> =
        std::fs::read_to_string(&received_file).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let labels: Vec<&str> = lines[0]["labels"].as_array().unwrap().iter().map(|l| l.as_str().unwrap()).collect();
    let expected: Vec<&str> = mpf_lsl::outlet::CHANNELS.iter().map(|(l, _)| *l).collect();
    assert_eq!(labels, expected, "the channel labels travel in the description");

    let recording = recording_io::read_recording(&logged, |t| t == "/infer/prediction").unwrap();
    let predictions: Vec<bus_types::GraspPrediction> = recording
        .messages
        .iter()
        .map(|m| recording_io::decode_as::<bus_types::GraspPrediction>(&m.message_encoding, &m.data).unwrap())
        .collect();
    let received = &lines[1..];
    assert!(predictions.len() > 1000, "{} predictions", predictions.len());
    assert_eq!(received.len(), predictions.len(), "every prediction, none lost");
    let first_capture = predictions[0].trace.capture_ns;
    let first_stamp = received[0]["t"].as_f64().unwrap();
    for (p, got) in predictions.iter().zip(received) {
        let row = mpf_lsl::outlet::prediction_row(p);
        let values: Vec<f64> = got["v"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap_or(f64::NAN)).collect();
        let same = row.iter().zip(&values).all(|(a, b)| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()));
        assert!(same, "sequence {}: {values:?} != {row:?}", p.trace.origin_seq);
        // The LSL timestamp is the capture time: spaced as the capture times are.
        let since = (p.trace.capture_ns - first_capture) as f64 / 1e9;
        let stamped = got["t"].as_f64().unwrap() - first_stamp;
        assert!((stamped - since).abs() < 1e-5, "sequence {}: {stamped} vs {since}", p.trace.origin_seq);
    }
}

#[test]
fn a_stream_that_vanishes_changes_format_or_floods_is_reported_and_the_graph_goes_on() {
    let scratch = Scratch::new("lslbad");
    let name = format!("test-bad-{}", std::process::id());
    let file = scratch.path.join("bad.mcap");
    let run_file = scratch.path.join("run.mcap");
    let streams = Running::spawn({
        let mut c = python("lsl_bad_streams.py");
        c.arg(&name);
        c
    });
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["run", "pipelines/record-with-emg.toml", "--run-id", &run_id("lslbad"), "--duration", "14s"]);
    command.arg("--set").arg(format!("emg.config.file={}", file.display()));
    command.arg("--set").arg(format!("emg.config.query=starts-with(name,'{name}')"));
    command.args(["--set", "emg.config.resolve_every_s=0.2", "--set", "emg.config.max_chunk=256"]);
    command.arg("--set").arg(format!("logger.config.file={}", run_file.display()));
    let graph = Running::spawn(command);
    stdout_lines(&streams.wait(Duration::from_secs(90)), "the pylsl streams");
    let out = graph.wait(Duration::from_secs(90));
    assert!(out.status.success(), "the graph ran on: {}", String::from_utf8_lossy(&out.stderr));

    let recording = recording_io::read_recording(&file, |_| true).unwrap();
    let count = |topic: &str| recording.messages.iter().filter(|m| m.topic == topic).count();
    assert_eq!(count(&format!("/lsl/{name}")), 200, "the first stream, whole");
    assert_eq!(count(&format!("/lsl/{name}~2")), 200, "back in another format: a topic of its own");
    let flood = count(&format!("/lsl/{name}-flood"));
    assert!(flood > 1000, "the flood is recorded as fast as it is read: {flood}");
    let summary = &recording.metadata["lsl.summary"];
    assert!(summary["streams_lost"].parse::<u32>().unwrap() >= 2, "{summary:?}");
    let second = &recording.metadata[&format!("lsl:/lsl/{name}~2")];
    assert_eq!((second["channel_count"].as_str(), second["channel_format"].as_str()), ("3", "Int32"));
    // The prediction graph beside it lost nothing.
    let run = recording_io::read_recording(&run_file, |t| t == "/infer/prediction").unwrap();
    assert!(run.messages.len() > 1000, "{} predictions", run.messages.len());
    let stats = &run.metadata["mpf.logger"];
    assert!(stats.iter().filter(|(k, _)| k.ends_with("gaps")).all(|(_, v)| v == "0"), "{stats:?}");
}

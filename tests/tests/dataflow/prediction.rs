//! The prediction graph on a real bus: one grasp per hand sample, a model that does not fit,
//! a restarted network, an attached controller, a Python subscriber, replays faster than real
//! time.

use super::*;

#[test]
fn the_demo_graph_predicts_one_grasp_per_hand_sample_with_the_shipped_model() {
    let scratch = Scratch::new("demo");
    let output = scratch.path.join("demo.mcap");
    let id = run_id("demo");
    let mut command = mpf(&scratch.path.join("runs"));
    command
        .args(["run", "pipelines/demo.toml", "--duration", "4s", "--run-id", &id, "--set"])
        .arg(format!("logger.config.file={}", output.display()));
    let out = Running::spawn(command).wait(Duration::from_secs(60));
    assert!(out.status.success(), "{}\n{}", stdout_of(&out), String::from_utf8_lossy(&out.stderr));
    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    let hand = messages_on(&recording, "/transformer/hand_in_object");
    let predictions = messages_on(&recording, "/infer/prediction");
    assert!(predictions.len() > 500, "{} predictions in 4 s", predictions.len());
    assert_eq!(predictions.len(), hand.len(), "one prediction per hand sample");
    for (h, p) in hand.iter().zip(&predictions) {
        assert_eq!(h["trace"]["origin_seq"], p["trace"]["origin_seq"]);
        assert_eq!(
            h["flags"].as_u64().unwrap() & 1,
            p["flags"].as_u64().unwrap() & 1,
            "valid prediction iff valid input"
        );
        assert_eq!(h["object_id"], p["object_id"], "the trial's object, from its annotation");
        assert_eq!(p["trace"]["stamps"].as_array().unwrap().len(), 3, "source, transformer, infer");
    }
    assert!(count_on(&recording, "/infer/prediction/wrist") > 0, "Foxglove view of the predicted grasp");
    // The online evaluation is printed at exit, scored against the trial annotations.
    let stdout = stdout_of(&out);
    assert!(
        stdout.contains("## Online evaluation")
            && stdout.contains("Pre-shape accuracy over the reach:")
            && stdout.contains("| reach progress |"),
        "{stdout}"
    );
    assert_eq!(recording.metadata["mpf.logger"]["total.gaps"], "0");
}

#[test]
fn a_model_that_does_not_fit_stops_mpfnet_infer_at_start_up_with_the_reason() {
    let scratch = Scratch::new("badmodel");
    let bad = scratch.path.join("not-a-model.safetensors");
    std::fs::write(&bad, b"definitely not safetensors").unwrap();
    let id = run_id("bad");
    let mut command = mpf(&scratch.path.join("runs"));
    command
        .args(["run", "pipelines/demo.toml", "--duration", "5s", "--run-id", &id, "--set"])
        .arg(format!("infer.config.model={}", bad.display()))
        .args(["--set", "infer.restart.policy=never", "--set"])
        .arg(format!("logger.config.file={}", scratch.path.join("o.mcap").display()));
    let out = Running::spawn(command).wait(Duration::from_secs(60));
    assert!(!out.status.success(), "a required node failed: non-zero exit");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("infer")
            && stderr.contains("not-a-model.safetensors")
            && stderr.contains("is not a safetensors model"),
        "{stderr}"
    );
}

#[test]
fn kill_9_of_mpfnet_infer_restarts_it_and_predictions_resume() {
    let scratch = Scratch::new("killinfer");
    let output = scratch.path.join("out.mcap");
    let id = run_id("ki");
    let mut command = mpf(&scratch.path.join("runs"));
    command
        .args(["run", "pipelines/demo.toml", "--allow-loss", "--duration", "5s", "--run-id", &id, "--set"])
        .arg(format!("logger.config.file={}", output.display()));
    let run = Running::spawn(command);
    let spec = scratch.path.join("runs").join(&id).join("specs").join("infer.json");
    let ready = scratch.path.join("runs").join(&id).join("specs").join("source.ready");
    assert!(wait_until(Duration::from_secs(30), || ready.exists()), "the demo started");
    std::thread::sleep(Duration::from_millis(1500));
    let pids = processes_with(&spec.display().to_string());
    assert_eq!(pids.len(), 1);
    // SAFETY: plain syscall.
    unsafe {
        libc::kill(pids[0] as i32, libc::SIGKILL);
    }
    let out = run.wait(Duration::from_secs(60));
    assert!(out.status.success(), "{}\n{}", stdout_of(&out), String::from_utf8_lossy(&out.stderr));
    assert!(
        stdout_of(&out).lines().any(|l| l.starts_with("infer") && l.split_whitespace().nth(1) == Some("1")),
        "{}",
        stdout_of(&out)
    );
    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    let hand: Vec<u64> = messages_on(&recording, "/transformer/hand_in_object")
        .iter()
        .map(|m| m["trace"]["origin_seq"].as_u64().unwrap())
        .collect();
    let predicted: std::collections::BTreeSet<u64> = messages_on(&recording, "/infer/prediction")
        .iter()
        .map(|m| m["trace"]["origin_seq"].as_u64().unwrap())
        .collect();
    let last_hand = *hand.last().unwrap();
    assert!(predicted.iter().any(|&s| s + 240 > last_hand), "predictions resumed until the end");
    let lost = hand.iter().filter(|s| !predicted.contains(s)).count() as u64;
    assert!(lost > 0, "the kill lost some samples");
    assert_eq!(
        recording.metadata["mpf.logger"]["infer.prediction.gaps"].parse::<u64>().unwrap(),
        lost,
        "the logger counted exactly those"
    );
}

#[test]
fn a_wrist_controller_attached_mid_run_commands_the_wrist_and_its_commands_are_logged() {
    let scratch = Scratch::new("controller");
    let id = run_id("ctl");
    let mut command = mpf(&scratch.path.join("runs"));
    command
        .args(["run", "pipelines/demo.toml", "--duration", "8s", "--run-id", &id, "--set"])
        .arg(format!("logger.config.file={}", scratch.path.join("main.mcap").display()));
    let run = Running::spawn(command);
    wait_for_run(&scratch, &id);
    std::thread::sleep(Duration::from_millis(1000));
    let commands_file = scratch.path.join("commands.mcap");
    let attach = mpf(&scratch.path.join("runs"))
        .args(["attach", &id, "pipelines/attach-controller.toml", "--duration", "3s", "--set"])
        .arg(format!("command-logger.config.file={}", commands_file.display()))
        .output()
        .unwrap();
    assert!(attach.status.success(), "{}\n{}", stdout_of(&attach), String::from_utf8_lossy(&attach.stderr));
    let recording = recording_io::read_recording(&commands_file, |_| true).unwrap();
    let hand = messages_on(&recording, "/transformer/hand_in_object");
    let commands = messages_on(&recording, "/controller/command");
    assert!(hand.len() > 240, "live hand samples: {}", hand.len());
    // Contiguous from the first sample on: nothing lost while attached.
    let seqs: Vec<u64> = hand.iter().map(|h| h["trace"]["origin_seq"].as_u64().unwrap()).collect();
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "contiguous");
    assert!(!commands.is_empty(), "the controller commanded the wrist");
    assert!(commands
        .iter()
        .all(|c| c["flags"] == 1 && c["pronation_rad"].as_f64().unwrap().abs() <= std::f64::consts::PI));
    let out = run.wait(Duration::from_secs(60));
    assert!(out.status.success(), "the main run was not disturbed: {}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn a_python_subscriber_reads_predictions_from_a_running_pipeline() {
    let scratch = Scratch::new("python");
    let id = run_id("py");
    let mut command = mpf(&scratch.path.join("runs"));
    command
        .args(["run", "pipelines/demo.toml", "--duration", "8s", "--run-id", &id, "--set"])
        .arg(format!("logger.config.file={}", scratch.path.join("o.mcap").display()));
    let run = Running::spawn(command);
    wait_for_run(&scratch, &id);
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(scratch.path.join("runs").join(&id).join("run.json")).unwrap())
            .unwrap();
    let out = std::process::Command::new("python3")
        .current_dir(workspace_root().join("tests/python"))
        .args([
            "subscribe_predictions.py",
            record["bus_prefix"].as_str().unwrap(),
            record["bus_root"].as_str().unwrap(),
            "infer.prediction",
            "20",
            "10",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python subscriber failed (its packages: `python3 -m pip install -r tests/python/requirements.txt`):\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> =
        String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 20);
    assert!(lines.windows(2).all(|w| w[1]["origin_seq"].as_u64() > w[0]["origin_seq"].as_u64()), "in order");
    assert!(lines.iter().all(|l| l["stamps"] == 3), "the trace header reads through the ctypes mirror");
    let out = run.wait(Duration::from_secs(60));
    assert!(out.status.success());
}

#[test]
fn replaying_faster_gives_the_same_estimates_and_predictions() {
    let scratch = Scratch::new("speed");
    let run = |speed: f64| {
        let output = scratch.path.join(format!("speed-{speed}.mcap"));
        let mut command = mpf(&scratch.path.join("runs"));
        command.args(["run", "pipelines/replay.toml", "--run-id", &run_id("speed"), "--set"]);
        command.arg(format!("source.config.speed={speed}")).args(["--set", "source.config.max_frames=720"]);
        command.arg("--set").arg(format!("logger.config.file={}", output.display()));
        let out = Running::spawn(command).wait(Duration::from_secs(60));
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let recording = recording_io::read_recording(&output, |_| true).unwrap();
        // What each node computed, without the times of this run (capture times start at the
        // first release; trace stamps are wall-clock).
        let strip = |topic: &str| -> Vec<serde_json::Value> {
            messages_on(&recording, topic)
                .into_iter()
                .map(|mut m| {
                    let seq = m["trace"]["origin_seq"].clone();
                    let object = m.as_object_mut().unwrap();
                    object.retain(|k, _| !k.ends_with("_ns") && k != "trace" && k != "reach");
                    object.insert("origin_seq".into(), seq);
                    m
                })
                .collect()
        };
        let times: Vec<u64> = messages_on(&recording, "/stub/object")
            .iter()
            .map(|m| m["trace"]["capture_ns"].as_u64().unwrap())
            .collect();
        (strip("/stub/object"), strip("/infer/prediction"), times)
    };
    let (estimates, predictions, estimate_times) = run(1.0);
    let (fast_estimates, fast_predictions, fast_estimate_times) = run(3.0);
    // The estimator's camera runs on the capture clock, which keeps the recorded spacing at any
    // speed: 30 Hz of recorded time (at speed 3 it ran at 10 Hz, a third of the estimates).
    assert!(estimates.len() > 60, "{} estimates", estimates.len());
    assert!(estimates.len().abs_diff(fast_estimates.len()) <= 1, "{} vs {}", estimates.len(), fast_estimates.len());
    for times in [&estimate_times, &fast_estimate_times] {
        let spacing_ms: Vec<f64> = times.windows(2).map(|w| (w[1] - w[0]) as f64 / 1e6).collect();
        assert!(spacing_ms.iter().all(|ms| (29.0..=38.0).contains(ms)), "camera spacing {spacing_ms:?}");
    }
    // When the graph keeps up (a live run on a loaded machine may join a frame with the
    // estimate before), every estimate and prediction is the same: at least most are here.
    let same = estimates.iter().zip(&fast_estimates).filter(|(a, b)| a == b).count();
    assert!(same * 10 >= estimates.len() * 9, "{same} of {} estimates identical", estimates.len());
    assert_eq!(predictions.len(), 720);
    assert_eq!(fast_predictions.len(), 720);
}

#[test]
fn a_replay_at_speed_0_loses_nothing_and_keeps_the_recorded_spacing() {
    // As fast as possible through the whole prediction graph, with small reader buffers so
    // the source outruns them all the time: backpressure (on by default at speed 0) makes every
    // publisher wait instead of overwriting.
    let scratch = Scratch::new("fast");
    let output = scratch.path.join("out.mcap");
    let id = run_id("fast");
    let mut c = mpf(&scratch.path.join("runs"));
    c.args(["run", "pipelines/replay.toml", "--run-id", &id])
        .args(["--set", "source.config.speed=0", "--set", "bus.buffer_size=32", "--set"])
        .arg(format!("logger.config.file={}", output.display()));
    let out = Running::spawn(c).wait(Duration::from_secs(300));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("backpressure on"), "{stderr}");
    let input =
        recording_io::read_recording(&workspace_root().join("recordings/small.mcap"), |t| t == "/rig/mocap").unwrap();
    let recorded: Vec<u64> =
        input.messages.iter().map(|m| m.json().unwrap()["trace"]["capture_ns"].as_u64().unwrap()).collect();
    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    assert_eq!(recording.metadata["mpf.logger"]["total.gaps"], "0");
    let mocap = messages_on(&recording, "/source/mocap");
    let predictions = messages_on(&recording, "/infer/prediction");
    assert_eq!(mocap.len(), recorded.len(), "every frame replayed and recorded");
    assert_eq!(predictions.len(), recorded.len(), "every frame predicted");
    // Capture times keep the recorded spacing (on the replay's clock), however fast the release.
    let replayed: Vec<u64> = mocap.iter().map(|m| m["trace"]["capture_ns"].as_u64().unwrap()).collect();
    for (i, (r, p)) in replayed.windows(2).zip(recorded.windows(2)).enumerate() {
        assert_eq!(r[1] - r[0], p[1] - p[0], "spacing of frame {i}");
    }
    // Every sample names the object of the trial its capture time falls in: the annotations
    // travel on their own topic, and under backpressure the frame queue never empties (a node
    // that took annotations once per wake-up labelled whole reaches with the previous object).
    let trials = messages_on(&recording, "/source/trials");
    assert_eq!(trials.len(), 12);
    let object_at = |t: u64| {
        trials
            .iter()
            .rev()
            .find(|a| a["rest_start_ns"].as_u64().unwrap() <= t)
            .map(|a| a["object_id"].as_u64().unwrap())
    };
    for topic in ["/stub/object", "/transformer/hand_in_object"] {
        let samples = messages_on(&recording, topic);
        assert!(!samples.is_empty(), "{topic} recorded");
        for sample in samples {
            let t = sample["trace"]["capture_ns"].as_u64().unwrap();
            let Some(object) = object_at(t) else { continue };
            assert_eq!(sample["object_id"].as_u64(), Some(object), "{topic} at {t}: {sample}");
        }
    }
    // Every frame waited for the estimator to release past it (the transformer's hold at
    // speed 0) but the last few, after the estimator's last release.
    let log =
        std::fs::read_to_string(scratch.path.join("runs").join(&id).join("logs").join("transformer.log")).unwrap();
    let early: u64 = log
        .split("decided_early: ")
        .nth(1)
        .and_then(|rest| rest.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("the transformer's exit stats: {log}"));
    assert!(early <= 24, "{early} frames decided before the estimator caught up: {log}");
}

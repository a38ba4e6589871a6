//! `mpf eval --online`: a whole annotated session replayed through the prediction graph
//! (real processes, the bus backpressured) and scored by its online-eval node agrees with the
//! same model scored offline, and no frame goes without a prediction.

use mpf_integration_tests::*;
use std::time::Duration;

#[test]
fn a_session_through_the_graph_scores_as_the_same_model_offline() {
    let scratch = Scratch::new("online");
    let out = scratch.path.join("results");
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["eval", "--online", "recordings/small.mcap", "--out-dir"]).arg(&out);
    // Mocap-grade object poses, as offline: the estimator stub's noise is not what is compared.
    command.args(["--set", "stub.config.mode=passthrough"]);
    let output = Running::spawn(command).wait(Duration::from_secs(600));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&output.stderr));

    let scores: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("online.json")).expect("online.json")).unwrap();
    // recordings/small.mcap: 12 trials, 6 969 frames, a prediction for each.
    assert_eq!(scores["trials"], 12, "{scores}");
    assert_eq!(scores["predictions"], 6969, "every frame predicted on: {stdout}");
    assert_eq!(scores["frames_missed"], 0, "{stdout}");
    assert_eq!(scores["commit"]["trials"], 12, "every reach scored: {stdout}");
    let md = std::fs::read_to_string(out.join("online.md")).unwrap();
    assert!(md.contains("6969 predictions received, 0 frames without one"), "{md}");
    assert!(md.contains("Online and offline agree"), "{md}");
    let plot = std::fs::read_to_string(out.join("online_vs_offline.svg")).expect("the plot");
    assert!(plot.starts_with("<svg") && plot.contains("sequence-fused online"), "{plot}");
    // The offline side's full table is written beside it.
    assert!(std::fs::read_to_string(out.join("reach.md")).unwrap().contains("| sequence-fused |"));
}

#[test]
fn a_pipeline_without_a_replay_source_is_refused_with_what_to_use() {
    let scratch = Scratch::new("onlin2");
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["eval", "--online", "recordings/small.mcap", "--pipeline", "pipelines/demo.toml"]);
    let output = Running::spawn(command).wait(Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("no replay source") && stderr.contains("pipelines/replay.toml"), "{stderr}");
}

#[test]
fn a_hand_over_is_committed_once_the_receiver_reaches_not_while_the_giver_brings_the_object() {
    // recordings/handover.mcap: 12 hand-overs, the object carried towards a resting hand. Read
    // in the object frame alone, the giver's approach looks like a reach, and the graph
    // committed before the hand had moved (8 of 12 commits at 0 % of the reach).
    let scratch = Scratch::new("handov");
    let out = scratch.path.join("results");
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["eval", "--online", "recordings/handover.mcap", "--pipeline", "pipelines/handover.toml"]);
    command.arg("--out-dir").arg(&out);
    let output = Running::spawn(command).wait(Duration::from_secs(600));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    let scores: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("online.json")).expect("online.json")).unwrap();
    let commit = &scores["commit"];
    assert_eq!(commit["trials"], 12, "{scores}");
    assert_eq!(commit["committed"], 12, "every hand-over committed: {stdout}");
    assert!(commit["final_right"].as_u64().unwrap() >= 11, "{commit}");
    let at: Vec<f64> = commit["commit_at"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(at.iter().all(|a| (0.1..1.0).contains(a)), "every commit during the receiver's reach: {at:?}");
    let md = std::fs::read_to_string(out.join("online.md")).unwrap();
    assert!(md.contains("Online and offline agree"), "{md}");
}

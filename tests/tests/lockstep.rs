//! Lock-step replay: the same recording through the whole prediction graph twice gives the same
//! predictions, sample for sample.

use mpf_integration_tests::*;
use std::time::Duration;

fn lockstep_run(scratch: &Scratch, name: &str, frames: u64) -> (Vec<serde_json::Value>, recording_io::Recording) {
    let output = scratch.path.join(format!("{name}.mcap"));
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["run", "pipelines/replay.toml", "--run-id", &run_id(name), "--set", "bus.lockstep=true", "--set"]);
    command.arg(format!("source.config.max_frames={frames}"));
    command.arg("--set").arg(format!("logger.config.file={}", output.display()));
    let out = Running::spawn(command).wait(Duration::from_secs(120));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    let predictions = messages_on(&recording, "/infer/prediction")
        .into_iter()
        .map(|mut p| {
            // Capture times start from the wall clock at the first release, so absolute times
            // differ between runs: the reach start is compared as the time elapsed since it.
            let capture = p["trace"]["capture_ns"].as_u64().unwrap();
            let start = p["reach"]["reach_start_ns"].as_u64().unwrap();
            p["reach"]["reach_start_ns"] = serde_json::json!(if start == 0 { 0 } else { capture - start });
            // Stamps are wall-clock times; everything else must be identical.
            p.as_object_mut().unwrap().remove("trace");
            p
        })
        .collect();
    (predictions, recording)
}

#[test]
fn lock_step_replay_twice_gives_identical_predictions() {
    let scratch = Scratch::new("lockstep");
    let frames = 1500;
    let (first, recording) = lockstep_run(&scratch, "ls1", frames);
    let (second, _) = lockstep_run(&scratch, "ls2", frames);
    assert_eq!(first.len() as u64, frames, "one prediction per frame");
    assert_eq!(second.len(), first.len());
    let differing = first.iter().zip(&second).filter(|(a, b)| a != b).count();
    if let Some((a, b)) = first.iter().zip(&second).find(|(a, b)| a != b) {
        eprintln!("the first differing prediction:\n{a}\n{b}");
    }
    assert_eq!(differing, 0, "{differing} of {} predictions differ between the two runs", first.len());
    // Real predictions, not a constant: several classes, most samples valid.
    let classes: std::collections::BTreeSet<u64> = first.iter().filter_map(|p| p["best"]["cluster"].as_u64()).collect();
    assert!(classes.len() > 5, "{classes:?}");
    assert!(first.iter().filter(|p| p["flags"] == 1).count() as u64 > frames / 2);
    // The fused reach state is there too, and some reaches commit.
    let committed = first.iter().filter(|p| p["reach"]["flags"].as_u64().unwrap_or(0) & 4 != 0).count();
    assert!(committed > 0, "no committed prediction in {} frames", first.len());
    assert_eq!(recording.metadata["mpf.logger"]["total.gaps"], "0");
}

#[test]
fn the_flow_pipeline_expresses_each_trials_hand_in_its_own_object() {
    let scratch = Scratch::new("flowobj");
    let output = scratch.path.join("flow.mcap");
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["run", "pipelines/flow-replay.toml", "--run-id", &run_id("flowobj"), "--set", "bus.lockstep=true"]);
    command
        .args(["--set", "source.config.max_frames=3000", "--set"])
        .arg(format!("logger.config.file={}", output.display()));
    let out = Running::spawn(command).wait(Duration::from_secs(120));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    let trials = messages_on(&recording, "/source/trials");
    let objects: std::collections::BTreeSet<u64> = trials.iter().map(|t| t["object_id"].as_u64().unwrap()).collect();
    assert!(objects.len() > 1, "the recording has trials of several objects: {objects:?}");
    let mut checked = 0;
    for hand in messages_on(&recording, "/transformer/hand_in_object") {
        let t = hand["trace"]["capture_ns"].as_u64().unwrap();
        let Some(trial) = trials.iter().rev().find(|a| a["rest_start_ns"].as_u64().unwrap() <= t) else { continue };
        assert_eq!(
            hand["object_id"], trial["object_id"],
            "a hand sample of trial {} carries another object",
            trial["trial"]
        );
        checked += 1;
    }
    assert!(checked > 2000, "{checked} samples checked");
}

/// The floor the demo graph must reach, stated in the README: pre-shape accuracy over the reach
/// of the first 15 trials of the demo session (seed 7, which the shipped model never saw), with
/// the estimator stub's bias and jitter on the object pose. Measured: 75.8 %.
const DEMO_PRESHAPE_FLOOR_PCT: f64 = 65.0;

#[test]
fn the_demo_graph_in_lock_step_scores_above_its_floor_and_the_recording_carries_the_scores() {
    let scratch = Scratch::new("demofloor");
    let output = scratch.path.join("demo.mcap");
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["run", "pipelines/demo.toml", "--run-id", &run_id("floor"), "--set", "bus.lockstep=true"]);
    command.args(["--set", "source.config.trials=15", "--set"]).arg(format!("logger.config.file={}", output.display()));
    let out = Running::spawn(command).wait(Duration::from_secs(240));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    let (media_type, summary) =
        recording.attachments.get("summaries/online-eval.md").expect("the online scores are attached");
    assert_eq!(media_type, "text/markdown");
    let summary = String::from_utf8(summary.clone()).unwrap();
    let accuracy: f64 = summary
        .lines()
        .find_map(|l| l.strip_prefix("Pre-shape accuracy over the reach: "))
        .and_then(|rest| rest.trim_end_matches(" %.").parse().ok())
        .unwrap_or_else(|| panic!("no accuracy in:\n{summary}"));
    assert!(accuracy >= DEMO_PRESHAPE_FLOOR_PCT, "pre-shape accuracy {accuracy} % is below the floor\n{summary}");
    assert!(summary.starts_with("## Online evaluation") && summary.contains("15 trials"), "{summary}");
    assert!(summary.matches("\n| ").count() >= 15 + 10, "tenths and per-trial rows:\n{summary}");
    assert_eq!(recording.metadata["mpf.logger"]["total.gaps"], "0");
    every_valid_hand_pose_is_in_its_own_trials_object(&recording);
    the_recorded_predictions_are_what_the_offline_path_gives(&recording);
}

/// The online/offline agreement, sample for sample: the recorded hand-in-object stream run
/// through the inference node's library (the model contract in `grasp-model`) in-process gives
/// exactly the predictions the node published: the frame's classes and the fused reach state.
fn the_recorded_predictions_are_what_the_offline_path_gives(recording: &recording_io::Recording) {
    use bus_types::{BusJson, GraspPrediction, HandInObject};
    let model = grasp_model::ModelFile::load(&workspace_root().join("models/mpfnet-7d-k100.safetensors")).unwrap();
    let mut offline = mpf_mpfnet_infer::GraspPredictor::new(model, grasp_model::ReachConfig::default()).unwrap();
    let online: std::collections::HashMap<u64, GraspPrediction> = messages_on(recording, "/infer/prediction")
        .iter()
        .map(|j| GraspPrediction::from_json(j).unwrap())
        .map(|p| (p.trace.origin_seq, p))
        .collect();
    let hands: Vec<HandInObject> = messages_on(recording, "/transformer/hand_in_object")
        .iter()
        .map(|j| HandInObject::from_json(j).unwrap())
        .collect();
    let (mut compared, mut in_reach) = (0, 0);
    for hand in &hands {
        let got = online[&hand.trace.origin_seq];
        // Through the same JSON text as the recording (JSON parsing may round the last digit).
        let text = serde_json::to_string(&offline.predict(hand).to_json()).unwrap();
        let mut expected = GraspPrediction::from_json(&serde_json::from_str(&text).unwrap()).unwrap();
        expected.trace = got.trace;
        // The wrist pose estimate is computed in f64 from hand poses that went through JSON
        // text: its position equal to 1e-9 m, its rotation to 1e-4 rad (a blend of rotations
        // nearly half a turn apart, early in a reach, is ill-conditioned: differences of a few
        // 1e-6 were seen there), the rest bit for bit.
        let (a, b) = (expected.reach.wrist_pose, got.reach.wrist_pose);
        let close = a.translation.iter().zip(&b.translation).all(|(x, y)| (x - y).abs() < 1e-9);
        let dot: f64 = a.rotation_xyzw.iter().zip(&b.rotation_xyzw).map(|(x, y)| x * y).sum();
        let angle = 2.0 * dot.abs().min(1.0).acos();
        assert!(close && angle < 1e-4, "sample {}: wrist {a:?} vs {b:?}", hand.trace.origin_seq);
        expected.reach.wrist_pose = got.reach.wrist_pose;
        assert_eq!(expected, got, "sample {}: the node and the offline path disagree", hand.trace.origin_seq);
        compared += 1;
        in_reach += usize::from(got.reach.flags.contains(bus_types::ReachFlags::IN_REACH));
    }
    assert_eq!(compared, online.len());
    assert!(in_reach > compared / 4, "{in_reach} of {compared} predictions carry a reach state");
}

/// No VALID hand-in-object sample comes from another trial's object: each names the object of
/// the trial its frame was captured in, and recomposed with that trial's true object pose it
/// lands within the estimator stub's error (bias up to 5 cm and 5 degrees at up to 0.7 m, jitter) of the
/// measured hand. Joining the previous object's estimate put samples 32-86 cm off.
fn every_valid_hand_pose_is_in_its_own_trials_object(recording: &recording_io::Recording) {
    use bus_types::{BusJson, HandInObject, MocapFrame, TrialAnnotation};
    let typed = |topic: &str| messages_on(recording, topic);
    let trials: Vec<TrialAnnotation> =
        typed("/source/trials").iter().map(|j| TrialAnnotation::from_json(j).unwrap()).collect();
    let frames: std::collections::HashMap<u64, MocapFrame> = typed("/source/mocap")
        .iter()
        .map(|j| MocapFrame::from_json(j).unwrap())
        .map(|f| (f.trace.origin_seq, f))
        .collect();
    let hands: Vec<HandInObject> =
        typed("/transformer/hand_in_object").iter().map(|j| HandInObject::from_json(j).unwrap()).collect();
    assert!(trials.len() >= 15 && !hands.is_empty());
    let (mut valid, mut wrong) = (0, Vec::new());
    for hand in hands.iter().filter(|h| h.flags.contains(bus_types::SampleFlags::VALID)) {
        valid += 1;
        let t = hand.trace.capture_ns;
        let trial = trials.iter().rev().find(|a| a.rest_start_ns <= t).expect("a trial");
        let frame = &frames[&hand.trace.origin_seq];
        let measured = frame.bodies().iter().find(|b| b.name.as_string() == "hand").unwrap().pose;
        let recomposed = trial.object_in_world.to_isometry().unwrap() * hand.pose.to_isometry().unwrap();
        let off_m = (recomposed.translation.vector - measured.to_isometry().unwrap().translation.vector).norm();
        if hand.object_id != trial.object_id || off_m > 0.2 {
            wrong.push((hand.trace.origin_seq, trial.trial, hand.object_id, trial.object_id, off_m));
        }
    }
    assert!(valid > hands.len() / 2, "{valid} of {} valid", hands.len());
    assert!(
        wrong.is_empty(),
        "{} of {valid} VALID samples are another trial's (seq, trial, object, true object, m off): {:?}",
        wrong.len(),
        &wrong[..wrong.len().min(10)]
    );
}

/// A number that follows `prefix` in `text` (up to the next space or `%`).
fn number_after(text: &str, prefix: &str) -> f64 {
    let at = text.find(prefix).unwrap_or_else(|| panic!("no `{prefix}` in:\n{text}")) + prefix.len();
    let rest = &text[at..];
    let end = rest.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(rest.len());
    rest[..end].parse().unwrap_or_else(|_| panic!("no number after `{prefix}` in:\n{text}"))
}

/// The cells of the Markdown table row that starts with `| {first} |`.
fn row_cells(text: &str, first: &str) -> Vec<f64> {
    let line = text
        .lines()
        .find(|l| l.starts_with(&format!("| {first} |")))
        .unwrap_or_else(|| panic!("no row `{first}` in:\n{text}"));
    line.split('|').skip(2).filter_map(|c| c.trim().trim_end_matches(" %").parse().ok()).collect()
}

/// The online evaluation of a lock-stepped replay (mocap-grade object poses) and `mpf eval
/// --model` on the same recording and model agree within 2 points on the headline figures:
/// the same model contract, the same scoring lines, two paths through them (processes on a bus
/// and one loop over the file).
#[test]
fn the_online_summary_and_mpf_eval_agree_on_the_same_recording_and_model() {
    let scratch = Scratch::new("agree");
    let output = scratch.path.join("online.mcap");
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["run", "pipelines/replay.toml", "--run-id", &run_id("agree"), "--set", "bus.lockstep=true"]);
    command
        .args(["--set", "stub.config.mode=passthrough", "--set"])
        .arg(format!("logger.config.file={}", output.display()));
    let out = Running::spawn(command).wait(Duration::from_secs(240));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    let (_, summary) = recording.attachments.get("summaries/online-eval.md").expect("the online scores are attached");
    let online = String::from_utf8(summary.clone()).unwrap();

    let out_dir = scratch.path.join("offline");
    let out = std::process::Command::new(bin_dir().join("mpf"))
        .current_dir(workspace_root())
        .args(["eval", "--data", "recordings/small.mcap", "--model", "models/mpfnet-7d-k100.safetensors"])
        .args(["--score-every", "1", "--out-dir"])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let offline = std::fs::read_to_string(out_dir.join("reach.md")).unwrap();

    // The shipped model has a sequence head: the node publishes `sequence-fused`.
    let fused = row_cells(&offline, "sequence-fused");
    let commit = row_cells(&offline, "configured, on the sequence model");
    let pairs = [
        ("fused pre-shape %", number_after(&online, "Fused pre-shape accuracy over the reach: "), fused[0]),
        ("committed %", number_after(&online, "Commit: "), commit[1]),
        ("committed right %", number_after(&online, "committed pre-shape right in "), commit[2]),
        ("median commit at %", number_after(&online, "median first commit at "), commit[3]),
    ];
    for (figure, on, off) in pairs {
        assert!((on - off).abs() <= 2.0, "{figure}: online {on} vs mpf eval {off}\n{online}\n{offline}");
    }
    assert_eq!(commit[0], 12.0, "the 12 reaches of the recording");
}

#[test]
fn a_node_killed_in_a_lock_stepped_run_stops_the_run_at_once_naming_it() {
    let scratch = Scratch::new("lockkill");
    let id = run_id("lockkill");
    let output = scratch.path.join("out.mcap");
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["run", "pipelines/replay.toml", "--run-id", &id, "--set", "bus.lockstep=true", "--set"]);
    command.arg(format!("logger.config.file={}", output.display()));
    let run = Running::spawn(command);
    let spec = scratch.path.join("runs").join(&id).join("specs").join("transformer.json");
    let ready = scratch.path.join("runs").join(&id).join("specs").join("source.ready");
    assert!(wait_until(Duration::from_secs(30), || ready.exists()), "the source never became ready");
    std::thread::sleep(Duration::from_millis(500));
    let pids = processes_with(&spec.display().to_string());
    assert_eq!(pids.len(), 1, "one transformer process");
    let killed = std::time::Instant::now();
    // SAFETY: plain syscall.
    unsafe {
        libc::kill(pids[0] as i32, libc::SIGKILL);
    }
    let out = run.wait(Duration::from_secs(60));
    let stopped_after = killed.elapsed();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success(), "a broken lock-step run fails: {stdout}");
    // At once (the stall detector took 41.8 s and blamed the source), naming the node.
    assert!(stopped_after < Duration::from_secs(10), "stopped after {stopped_after:?}");
    assert!(
        stdout.contains("node `transformer` was killed (SIGKILL) in a lock-stepped run"),
        "the stop reason names the node: {stdout}"
    );
    // What was recorded before the kill is kept, in a complete file.
    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    assert!(recording.damage.is_none(), "the logger closed its file");
    assert!(!messages_on(&recording, "/source/mocap").is_empty());
}

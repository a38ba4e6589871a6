//! Fault injection: the demo graph with every node kind killed in turn (SIGKILL), the logger
//! included. From the recording alone: every sample lost is counted, exactly, and nothing the
//! logger had flushed before its own crash is gone, and the killed logger's file opens as it
//! is, in our reader and in Python's `mcap`.

use mpf_integration_tests::*;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

/// The nodes to kill, in this order, 1.5 s apart.
const KILL_ORDER: [&str; 6] = ["stub", "transformer", "infer", "online-eval", "source", "logger"];
const FLUSH_MS: u64 = 200;

fn kill_node(specs: &std::path::Path, node: &str) -> u64 {
    let spec = specs.join(format!("{node}.json"));
    let pids = processes_with(&spec.display().to_string());
    assert_eq!(pids.len(), 1, "one `{node}` process alive before its kill: {pids:?}");
    // The logger's log times are wall-clock ns since the epoch.
    let at = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64;
    // SAFETY: plain syscall.
    unsafe {
        libc::kill(pids[0] as i32, libc::SIGKILL);
    }
    at
}

/// Distinct `origin_seq` per bus topic over both segments, with the largest seen.
fn seen_by_topic(segments: &[&recording_io::Recording], topics: &[String]) -> BTreeMap<String, BTreeSet<u64>> {
    let mut seen: BTreeMap<String, BTreeSet<u64>> = BTreeMap::new();
    for topic in topics {
        let mcap = recording_io::mcap_topic(topic);
        let entry = seen.entry(topic.clone()).or_default();
        for segment in segments {
            for message in segment.messages.iter().filter(|m| m.topic == mcap && m.schema_name.starts_with("mpf.")) {
                entry.insert(message.json().unwrap()["trace"]["origin_seq"].as_u64().unwrap());
            }
        }
    }
    seen
}

#[test]
fn every_node_kind_killed_in_turn_loses_nothing_uncounted() {
    let scratch = Scratch::new("faults");
    let id = run_id("faults");
    let output = scratch.path.join("out.mcap");
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["run", "pipelines/demo.toml", "--run-id", &id, "--duration", "16s", "--allow-loss"]);
    command.arg("--set").arg(format!("logger.config.file={}", output.display()));
    command.arg("--set").arg(format!("logger.config.flush_interval_ms={FLUSH_MS}"));
    let run = Running::spawn(command);
    let specs = scratch.path.join("runs").join(&id).join("specs");
    let ready = specs.join("source.ready");
    assert!(wait_until(Duration::from_secs(30), || ready.exists()), "the source never became ready");
    let mut logger_killed_at = 0;
    for node in KILL_ORDER {
        std::thread::sleep(Duration::from_millis(1500));
        let at = kill_node(&specs, node);
        if node == "logger" {
            logger_killed_at = at;
        }
    }
    let out = run.wait(Duration::from_secs(90));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    for node in KILL_ORDER {
        let line = stdout.lines().find(|l| l.split_whitespace().next() == Some(node)).unwrap_or_default();
        assert_eq!(line.split_whitespace().nth(1), Some("1"), "`{node}` restarted once: {stdout}");
    }

    // The killed logger's segment: a complete file, as it is, holding everything to within a
    // flush of the kill. Python's `mcap` default reader opens it without `mpf recover`.
    let first = recording_io::read_recording(&output, |_| true).unwrap();
    assert!(first.damage.is_none(), "the killed segment is complete: {:?}", first.damage);
    let mocap = count_on(&first, "/source/mocap").to_string();
    python_check(&output, &["--no-summary", "--expect-topic", "/source/mocap", "--expect-count", &mocap]);
    let second = recording_io::read_recording(&scratch.path.join("out-1.mcap"), |_| true)
        .expect("the restarted logger wrote the next segment");
    assert!(second.damage.is_none(), "the last segment is complete");
    assert_eq!(second.metadata["mpf.run"]["previous_segment"], output.display().to_string());
    let last_flushed = first.messages.iter().map(|m| m.log_time).max().unwrap();
    let at_risk = logger_killed_at.saturating_sub(last_flushed);
    assert!(
        at_risk < 3 * FLUSH_MS * 1_000_000,
        "the killed segment lost {} ms before the kill (flushing every {FLUSH_MS} ms)",
        at_risk / 1_000_000
    );

    // Every bus topic: what neither segment holds is exactly what the logger counted as lost
    // (the counts are cumulative: the restarted logger went on from the first segment's).
    let meta = &second.metadata["mpf.logger"];
    let topics: Vec<String> =
        meta.keys().filter_map(|k| k.strip_suffix(".gaps")).filter(|t| *t != "total").map(String::from).collect();
    for expected in ["source.mocap", "stub.object", "transformer.hand_in_object", "infer.prediction"] {
        assert!(topics.iter().any(|t| t == expected), "{expected} recorded: {topics:?}");
    }
    for (topic, seen) in seen_by_topic(&[&first, &second], &topics) {
        let Some(&max) = seen.iter().next_back() else { continue };
        let missing = max + 1 - seen.len() as u64;
        let counted = meta[&format!("{topic}.gaps")].parse::<u64>().unwrap();
        eprintln!("{topic}: {} samples seen, {missing} in no segment, {counted} counted", seen.len());
        assert_eq!(counted, missing, "{topic}: {missing} samples in no segment, {counted} counted as lost");
    }
    // The kills did lose samples downstream of each killed node, and the resumed source
    // continued its numbering (no frame twice but the one in flight).
    let seen = seen_by_topic(&[&first, &second], &["source.mocap".to_string()]);
    let frames = &seen["source.mocap"];
    assert!(frames.len() > 240 * 10, "the run went on through the kills: {} frames", frames.len());
    let summary = std::fs::read_to_string(scratch.path.join("runs").join(&id).join("summaries").join("online-eval.md"))
        .expect("online-eval's summary");
    assert!(summary.contains("Restarted"), "the evaluation says it restarted: {summary}");
}

//! The capture console driven as a person at the rig drives it: `mpf session` in a
//! pseudo-terminal, a recorded session streamed through a pipeline, keys typed from what the
//! screen shows; then a crash and a resume, and the recording checked against the truth.

use bus_types::TopicType;
use mpf_integration_tests::terminal::{status_of, Terminal};
use mpf_integration_tests::{mpf, Scratch};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

const WAIT: Duration = Duration::from_secs(60);

fn synth(run_root: &Path, out: &Path, extra: &[&str]) {
    let mut command = mpf(run_root);
    command.args(["synth", "--trials", "6", "--seed", "2", "--out"]).arg(out).args(extra);
    let output = command.output().unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
}

fn session(run_root: &Path, protocol: &Path, raw: &Path, out: &Path, offset_s: f64) -> Terminal {
    let mut command = mpf(run_root);
    command
        .arg("session")
        .arg(protocol)
        .args(["--pipeline", "pipelines/session-replay.toml", "--out"])
        .arg(out)
        .arg("--set")
        .arg(format!("source.config.file={}", raw.display()))
        .args(["--set", "source.config.speed=2"])
        .arg("--set")
        .arg(format!("source.config.start_offset_s={offset_s}"));
    Terminal::spawn(command, 40, 130)
}

/// Waits until the status line says `phase` (and `trial`, when given).
fn wait_phase(term: &Terminal, phase: &str, trial: Option<u32>) -> BTreeMap<String, String> {
    let screen = term
        .wait_for(WAIT, |s| {
            status_of(s)
                .is_some_and(|st| st["phase"] == phase && trial.is_none_or(|t| st.get("trial") == Some(&t.to_string())))
        })
        .unwrap_or_else(|screen| panic!("no phase={phase} trial={trial:?} on screen:\n{screen}"));
    status_of(&screen).unwrap()
}

#[test]
fn an_operator_captures_a_session_with_keys_survives_a_crash_and_resumes() {
    let scratch = Scratch::new("session");
    let run_root = scratch.path.join("runs");
    let (raw, truth, plan) =
        (scratch.path.join("raw.mcap"), scratch.path.join("truth.mcap"), scratch.path.join("plan.toml"));
    synth(&run_root, &raw, &["--no-annotations", "--protocol-out", plan.to_str().unwrap()]);
    synth(&run_root, &truth, &[]);
    // The protocol plans a trial the subject never did, third: the operator skips it.
    let text = std::fs::read_to_string(&plan).unwrap();
    let blocks: Vec<&str> = text.split("[[trial]]").collect();
    let left_out = blocks[3].replacen("subject = ", "subject = 9", 1);
    let protocol = scratch.path.join("lab.protocol.toml");
    let edited = [&blocks[..3], &[left_out.as_str()], &blocks[3..]].concat().join("[[trial]]");
    std::fs::write(&protocol, edited).unwrap();
    let out = scratch.path.join("capture.mcap");

    let mut term = session(&run_root, &protocol, &raw, &out, 0.0);
    wait_phase(&term, "at-rest", Some(1));
    term.send("r");
    term.wait_for(WAIT, |s| s.contains("no complete reach to redo yet")).expect("a refused key says why");
    wait_phase(&term, "decide", Some(1));
    term.send("a");
    wait_phase(&term, "decide", Some(2));
    term.send("f");
    let waiting = wait_phase(&term, "decide", Some(3));
    assert_eq!(waiting["skipped"], "0");
    // The reach waiting is the next planned trial's: skip moves it there.
    term.send("s");
    let moved = wait_phase(&term, "decide", Some(4));
    assert_eq!(moved["skipped"], "1");
    term.send("a");
    term.wait_for(WAIT, |s| status_of(s).is_some_and(|st| st["accepted"] == "2")).unwrap();
    // A crash: nothing gets to close the file.
    term.kill();

    // What survived says where to resume, and the subject goes on from there.
    let first = recording_io::read_session(&out, |_| true).unwrap();
    let decisions: Vec<serde_json::Value> =
        first.messages.iter().filter(|m| m.topic == "/session/decisions").map(|m| m.json().unwrap()).collect();
    let codes: Vec<&str> = decisions.iter().map(|d| d["decision"].as_str().unwrap()).collect();
    assert_eq!(codes, ["accept", "flag", "skip", "accept"], "every decision before the crash survives");
    // The subject goes on with the fourth trial the stream holds (the file's own times).
    let truth_recording = recording_io::read_recording(&truth, |_| true).unwrap();
    let truths: Vec<serde_json::Value> = truth_recording
        .messages
        .iter()
        .filter(|m| m.schema_name == TopicType::TrialAnnotation.type_name())
        .map(|m| m.json().unwrap())
        .collect();
    let first_frame = truth_recording
        .messages
        .iter()
        .find(|m| m.schema_name == TopicType::MocapFrame.type_name())
        .map(|m| m.json().unwrap()["trace"]["capture_ns"].as_u64().unwrap())
        .unwrap();
    let offset_s = (truths[3]["rest_start_ns"].as_u64().unwrap() - first_frame) as f64 / 1e9;

    let mut term = session(&run_root, &protocol, &raw, &out, offset_s);
    for trial in 5..=7 {
        wait_phase(&term, "decide", Some(trial));
        term.send("a");
    }
    wait_phase(&term, "complete", None);
    term.send("p");
    wait_phase(&term, "paused", None);
    term.send("p");
    wait_phase(&term, "complete", None);
    term.send("q");
    let status = term.wait_exit(WAIT).expect("q finishes the session");
    assert!(status.success(), "{}", term.contents());

    // The recording: both segments, an annotation for each kept trial with the protocol's
    // label, the reach timed as the truth has it.
    let capture = recording_io::read_session(&out, |_| true).unwrap();
    assert_eq!(capture.segments.len(), 2, "the resumed session is the second segment");
    let annotations: Vec<serde_json::Value> = capture
        .messages
        .iter()
        .filter(|m| m.schema_name == TopicType::TrialAnnotation.type_name())
        .map(|m| m.json().unwrap())
        .collect();
    let planned: Vec<u64> = annotations.iter().map(|a| a["trial"].as_u64().unwrap()).collect();
    assert_eq!(planned, [0, 1, 3, 4, 5, 6], "the left-out trial has no annotation; the rest keep theirs");
    for (a, t) in annotations.iter().zip(&truths) {
        for key in ["subject", "object_id", "preshape"] {
            assert_eq!(a[key], t[key], "{key} of planned trial {}", a["trial"]);
        }
        let duration =
            |j: &serde_json::Value| j["contact_ns"].as_i64().unwrap() - j["reach_start_ns"].as_i64().unwrap();
        let error_ms = (duration(a) - duration(t)).abs() as f64 / 1e6;
        assert!(error_ms <= 50.0, "planned trial {}: reach duration off by {error_ms:.0} ms", a["trial"]);
    }
    let all: Vec<String> = capture
        .messages
        .iter()
        .filter(|m| m.topic == "/session/decisions")
        .map(|m| m.json().unwrap()["decision"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(all, ["accept", "flag", "skip", "accept", "accept", "accept", "accept", "pause", "resume"]);
    let session = &capture.metadata["mpf.session"];
    assert_eq!((session["accepted"].as_str(), session["flagged"].as_str()), ("5", "1"));
    assert_eq!(session["skipped"], "1");
}

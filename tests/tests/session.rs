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
        .filter(|m| m.topic_type() == Some(TopicType::TrialAnnotation))
        .map(|m| m.json().unwrap())
        .collect();
    let first_frame = truth_recording
        .messages
        .iter()
        .find(|m| m.topic_type() == Some(TopicType::MocapFrame))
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
    // Ctrl-C (a key in the console's raw mode) finishes the session as q does.
    term.send("\x03");
    let status = term.wait_exit(WAIT).expect("Ctrl-C finishes the session");
    assert!(status.success(), "{}", term.contents());

    // The recording: both segments, an annotation for each kept trial with the protocol's
    // label, the reach timed as the truth has it.
    let capture = recording_io::read_session(&out, |_| true).unwrap();
    assert_eq!(capture.segments.len(), 2, "the resumed session is the second segment");
    let annotations: Vec<serde_json::Value> = capture
        .messages
        .iter()
        .filter(|m| m.topic_type() == Some(TopicType::TrialAnnotation))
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
    let counts = &capture.metadata["mpf.session"];
    assert_eq!((counts["accepted"].as_str(), counts["flagged"].as_str()), ("5", "1"));
    assert_eq!(counts["skipped"], "1");

    // Resuming a complete session, or one captured with another protocol, is refused and
    // writes nothing.
    for (plan, expected) in [(&protocol, "already decided"), (&plan, "captured with another protocol")] {
        let mut term = session(&run_root, plan, &raw, &out, 0.0);
        let status = term.wait_exit(WAIT).expect("a refused resume exits");
        assert!(!status.success());
        term.wait_for(WAIT, |s| s.contains(expected)).unwrap_or_else(|screen| panic!("{expected}:\n{screen}"));
        assert_eq!(mpf_logger::next_segment(&out).1.len(), 2, "no third segment");
    }
}

/// The scripted operator's key for what the status line shows (the policy of
/// `capture_protocol::scripted_decision`, read off the screen).
fn operator_key(status: &BTreeMap<String, String>) -> &'static str {
    let flags = &status["flags"];
    if flags.contains("long-pause") {
        "s"
    } else if flags.contains("soon-after") || flags.contains("object-unchanged") {
        "r"
    } else if flags != "-" {
        "f"
    } else {
        "a"
    }
}

/// The live figure of issue 12: a synthetic session without annotations streamed through
/// natnet-sim (NatNet over UDP, in real time) into `mpf session`, every reach decided by the
/// scripted operator from the screen; scored against the session's own annotations. About
/// 2.5 minutes for 60 trials: run it by name.
///   MPF_LIVE_TRIALS=60 cargo test --release -p mpf-integration-tests --test session -- --ignored --nocapture
#[test]
#[ignore]
fn live_capture_through_natnet_sim_against_the_truth() {
    let trials: usize = std::env::var("MPF_LIVE_TRIALS").ok().and_then(|t| t.parse().ok()).unwrap_or(60);
    let scratch = Scratch::new("live");
    let run_root = scratch.path.join("runs");
    let (raw, truth, plan) =
        (scratch.path.join("raw.mcap"), scratch.path.join("truth.mcap"), scratch.path.join("plan.toml"));
    let n = trials.to_string();
    for (out, extra) in [(&raw, vec!["--no-annotations", "--protocol-out", plan.to_str().unwrap()]), (&truth, vec![])] {
        let mut command = mpf(&run_root);
        command.args(["synth", "--seed", "6", "--trials", &n, "--out"]).arg(out).args(extra);
        assert!(command.status().unwrap().success());
    }
    let out = scratch.path.join("live.mcap");
    let mut command = mpf(&run_root);
    command
        .arg("session")
        .arg(&plan)
        .args(["--pipeline", "pipelines/session-sim.toml", "--out"])
        .arg(&out)
        .arg("--set")
        .arg(format!("motive.config.feed.file={}", raw.display()));
    let mut term = Terminal::spawn(command, 40, 130);
    let keys = operate(&mut term, trials);

    let annotations_of = |path: &Path| -> Vec<serde_json::Value> {
        recording_io::read_session(path, |_| true)
            .unwrap()
            .messages
            .iter()
            .filter(|m| m.topic_type() == Some(TopicType::TrialAnnotation))
            .map(|m| m.json().unwrap())
            .collect()
    };
    let (found, truths) = (annotations_of(&out), annotations_of(&truth));
    let by_trial: BTreeMap<u64, &serde_json::Value> =
        truths.iter().map(|t| (t["trial"].as_u64().unwrap(), t)).collect();
    let labels_right = found
        .iter()
        .filter(|a| {
            let t = by_trial[&a["trial"].as_u64().unwrap()];
            ["subject", "object_id", "preshape"].iter().all(|k| a[*k] == t[*k])
        })
        .count();
    // The live clock is not the file's: remove the one offset between them (the median).
    let at = |j: &serde_json::Value, key: &str| j[key].as_i64().unwrap();
    let mut offsets: Vec<i64> = found
        .iter()
        .map(|a| at(a, "reach_start_ns") - at(by_trial[&a["trial"].as_u64().unwrap()], "reach_start_ns"))
        .collect();
    offsets.sort();
    let offset = offsets.get(offsets.len() / 2).copied().unwrap_or(0);
    let within = found
        .iter()
        .filter(|a| {
            let t = by_trial[&a["trial"].as_u64().unwrap()];
            let close = |key: &str| (at(a, key) - offset - at(t, key)).abs() <= 50_000_000;
            close("reach_start_ns") && close("contact_ns")
        })
        .count();
    let pct = |k: usize, of: usize| 100.0 * k as f64 / of.max(1) as f64;
    println!(
        "live capture via natnet-sim: {} of {trials} trials annotated ({:.1} %), {within} within 50 ms at reach start and contact ({:.1} %), {labels_right} labels right ({:.1} %); keys {keys:?}",
        found.len(),
        pct(found.len(), trials),
        pct(within, found.len()),
        pct(labels_right, found.len())
    );
    assert!(found.len() * 100 >= trials * 99, "found {} of {trials}", found.len());
    assert!(within * 100 >= found.len() * 95);
    assert_eq!(labels_right, found.len());
}

/// Drives a session to its end with the scripted operator; returns the keys pressed.
fn operate(term: &mut Terminal, trials: usize) -> BTreeMap<&'static str, usize> {
    let started = std::time::Instant::now();
    let mut keys = BTreeMap::<&str, usize>::new();
    loop {
        let screen = term.wait_for(Duration::from_secs(30), |s| status_of(s).is_some()).unwrap();
        let status = status_of(&screen).unwrap();
        match status["phase"].as_str() {
            "decide" => {
                let key = operator_key(&status);
                *keys.entry(key).or_default() += 1;
                term.send(key);
                let before = status.clone();
                term.wait_for(Duration::from_secs(10), |s| status_of(s).is_some_and(|st| st != before)).unwrap();
            }
            "complete" => break,
            _ if screen.contains("the pipeline stopped") => break,
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
        assert!(started.elapsed() < Duration::from_secs(60 + 5 * trials as u64), "the capture takes too long");
    }
    term.send("q");
    assert!(term.wait_exit(WAIT).is_some_and(|s| s.success()), "{}", term.contents());
    keys
}

/// The live fault figure of issue 12: a session with four faults injected into its frames
/// and its protocol, streamed through natnet-sim into `mpf session` and decided by the
/// scripted operator; every fault must show in the decisions, and every label stay right.
///   cargo test --release -p mpf-integration-tests --test session live_faults -- --ignored --nocapture
#[test]
#[ignore]
fn live_faults_through_natnet_sim_are_flagged_and_the_labels_stay_right() {
    use object_catalogue::Catalogue;
    use synthetic_rig::{Session, SessionOptions, TrialRecording};
    let catalogue = Catalogue::ycb();
    let options = SessionOptions { seed: 5, max_trials: Some(30), ..Default::default() };
    let trials: Vec<TrialRecording> = Session::new(&catalogue, options).unwrap().collect();
    let span = |t: &TrialRecording| t.frames.last().unwrap().trace.capture_ns - t.frames[0].trace.capture_ns;
    // A trial never done (its frames gone, the clock going on); a trial done twice in a row;
    // the hand lost for 60 ms at one contact; one label naming a small object for a far reach.
    let (left_out, repeated, dropped) = (10usize, 20usize, 5usize);
    assert_ne!(trials[repeated].annotation.object_id, trials[repeated + 1].annotation.object_id);
    let mut frames = Vec::new();
    let mut shift = 0u64;
    for (i, trial) in trials.iter().enumerate() {
        if i == left_out {
            continue;
        }
        let copies = if i == repeated { 2 } else { 1 };
        for copy in 0..copies {
            for (k, frame) in trial.frames.iter().enumerate() {
                let mut frame = *frame;
                frame.trace.capture_ns += shift;
                if i == dropped && k + 7 > trial.contact_frame && k < trial.contact_frame + 7 {
                    frame.bodies[0].flags &= !bus_types::SampleFlags::VALID;
                }
                frames.push(frame);
            }
            if copy + 1 < copies {
                shift += span(trial) + 4_166_667;
            }
        }
    }
    for (seq, frame) in frames.iter_mut().enumerate() {
        frame.trace.origin_seq = seq as u64;
        frame.frame_number = seq as u64;
    }
    let reach_of = |t: &TrialRecording| {
        let f = &t.frames[t.contact_frame];
        let (h, o) = (f.bodies[0].pose.translation, f.bodies[1].pose.translation);
        ((h[0] - o[0]).powi(2) + (h[1] - o[1]).powi(2) + (h[2] - o[2]).powi(2)).sqrt()
    };
    // The farthest reach whose pre-shape the small object allows.
    let marker = catalogue.object("large_marker").unwrap();
    let far = (0..trials.len())
        .filter(|&i| ![left_out, repeated, repeated + 1, dropped].contains(&i))
        .filter(|&i| marker.preshapes.contains(&trials[i].annotation.preshape))
        .max_by(|a, b| reach_of(&trials[*a]).total_cmp(&reach_of(&trials[*b])))
        .unwrap();

    let scratch = Scratch::new("lfault");
    let run_root = scratch.path.join("runs");
    let raw = scratch.path.join("raw.mcap");
    let options = recording_io::WriterOptions { foxglove_views: false, ..Default::default() };
    let mut writer = recording_io::RecordingWriter::create(&raw, options).unwrap();
    for frame in &frames {
        writer.write_frame("rig.mocap", frame, frame.trace.capture_ns).unwrap();
    }
    writer.finish().unwrap();
    let mut protocol = String::from("[protocol]\nname = \"faults\"\n");
    for (i, trial) in trials.iter().enumerate() {
        let a = &trial.annotation;
        let object =
            if i == far { marker.name.as_str() } else { catalogue.objects[a.object_id as usize].name.as_str() };
        protocol.push_str(&format!(
            "\n[[trial]]\nsubject = {}\nobject = \"{object}\"\npreshape = \"{}\"\n",
            a.subject,
            catalogue.preshape_name(a.preshape)
        ));
    }
    let plan = scratch.path.join("faults.protocol.toml");
    std::fs::write(&plan, protocol).unwrap();

    let out = scratch.path.join("live.mcap");
    let mut command = mpf(&run_root);
    command
        .arg("session")
        .arg(&plan)
        .args(["--pipeline", "pipelines/session-sim.toml", "--out"])
        .arg(&out)
        .arg("--set")
        .arg(format!("motive.config.feed.file={}", raw.display()))
        .args(["--set", "source.config.idle_stop_s=8"]);
    let mut term = Terminal::spawn(command, 40, 130);
    let keys = operate(&mut term, trials.len() + 1);

    let capture = recording_io::read_session(&out, |_| true).unwrap();
    let json_of = |schema: &str| -> Vec<serde_json::Value> {
        capture.messages.iter().filter(|m| m.schema_name == schema).map(|m| m.json().unwrap()).collect()
    };
    let decisions = json_of("mpf.SessionDecision.v1");
    let about = |planned: usize, decision: &str| {
        decisions
            .iter()
            .find(|d| d["planned"]["index"] == planned && d["decision"] == decision)
            .map(|d| d["flags"].as_array().unwrap().iter().map(|f| f["code"].as_str().unwrap().to_string()).collect())
            .unwrap_or_else(|| panic!("no {decision} of planned trial {planned}: {decisions:#?}"))
    };
    let flagged = |codes: Vec<String>, code: &str| codes.iter().any(|c| c == code);
    let found = [
        ("a trial left out", flagged(about(left_out, "skip"), "long-pause")),
        ("a repeat", flagged(about(repeated + 1, "redo"), "object-unchanged")),
        ("a dropout at contact", flagged(about(dropped, "flag"), "dropout-at-contact")),
        ("a wrong object", flagged(about(far, "flag"), "far-from-object")),
    ];
    let annotations = json_of(TopicType::TrialAnnotation.type_name());
    let labels_right = annotations
        .iter()
        .filter(|a| {
            let i = a["trial"].as_u64().unwrap() as usize;
            let t = &trials[i].annotation;
            i == far || (a["subject"] == t.subject && a["object_id"] == t.object_id && a["preshape"] == t.preshape)
        })
        .count();
    println!(
        "live faults via natnet-sim: {found:?}; {} of {} planned trials annotated, {labels_right} labels right; keys {keys:?}",
        annotations.len(),
        trials.len()
    );
    assert!(found.iter().all(|(_, hit)| *hit), "{found:?}");
    assert_eq!(annotations.len(), trials.len() - 1, "every trial but the one left out");
    assert_eq!(labels_right, annotations.len());
}

//! `mpf annotate` end to end: a session written without its annotations (`mpf synth
//! --no-annotations --protocol-out`) is annotated to match the truth, is trainable, and bad
//! input gets a clear error and no half-written output.

use std::path::{Path, PathBuf};
use std::process::Command;
use test_support::ok;

fn mpf() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpf"))
}

fn scratch(name: &str) -> PathBuf {
    test_support::scratch(&format!("annotate-{name}"))
}

fn run(command: &mut Command) -> std::process::Output {
    command.output().unwrap()
}

fn annotations(path: &Path) -> Vec<serde_json::Value> {
    let recording = recording_io::read_recording(path, |_| true).unwrap();
    recording
        .messages
        .iter()
        .filter(|m| m.topic_type() == Some(bus_types::TopicType::TrialAnnotation))
        .map(|m| m.json().unwrap())
        .collect()
}

/// The truth (annotated), the same session without annotations, and its protocol.
fn sessions(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let (truth, raw, protocol) = (dir.join("truth.mcap"), dir.join("raw.mcap"), dir.join("raw.protocol.toml"));
    let common = ["synth", "--objects", "mug,tomato_soup_can", "--grasps-per-pair", "6", "--no-views", "--seed", "5"];
    ok(mpf().args(common).arg("--out").arg(&truth));
    ok(mpf().args(common).arg("--out").arg(&raw).arg("--no-annotations").arg("--protocol-out").arg(&protocol));
    (truth, raw, protocol)
}

#[test]
fn an_unannotated_session_is_annotated_as_the_truth_and_can_be_trained_on() {
    let dir = scratch("truth");
    let (truth, raw, protocol) = sessions(&dir);
    assert!(annotations(&raw).is_empty());
    let out = dir.join("annotated.mcap");
    let stdout = ok(mpf().arg("annotate").arg(&raw).arg("--protocol").arg(&protocol).arg("--out").arg(&out));
    assert!(stdout.contains("30 of 30 planned trials annotated"), "{stdout}");
    let (expected, found) = (annotations(&truth), annotations(&out));
    assert_eq!(found.len(), expected.len());
    for (a, t) in found.iter().zip(&expected) {
        for label in ["trial", "subject", "object_id", "preshape"] {
            assert_eq!(a[label], t[label], "{label}");
        }
        for time in ["reach_start_ns", "contact_ns"] {
            let error_ms = (a[time].as_i64().unwrap() - t[time].as_i64().unwrap()).abs() as f64 / 1e6;
            assert!(error_ms <= 80.0, "trial {}: {time} {error_ms} ms off", t["trial"]);
        }
    }
    // The raw file is untouched, the report is there, and the annotated copy trains.
    assert!(annotations(&raw).is_empty());
    assert!(dir.join("annotated.review.md").exists());
    let model = dir.join("model.safetensors");
    ok(mpf().args(["train", "--epochs", "2", "--hidden", "16,16,16,16", "--data"]).arg(&out).arg("--out").arg(&model));
    // Two files at once (one per day): trials numbered on.
    ok(mpf()
        .args(["train", "--epochs", "1", "--hidden", "16,16,16,16", "--data"])
        .arg(format!("{},{}", out.display(), truth.display()))
        .arg("--out")
        .arg(dir.join("two.safetensors")));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_gets_a_clear_error_and_no_output() {
    let dir = scratch("bad");
    let (truth, raw, protocol) = sessions(&dir);
    let out = dir.join("out.mcap");
    let fail = |command: &mut Command| {
        let output = run(command);
        assert!(!output.status.success());
        assert!(!out.exists(), "no half-written output");
        String::from_utf8_lossy(&output.stderr).into_owned()
    };
    // A protocol naming an unknown object: file:line:column and what to do.
    let unknown = dir.join("unknown.toml");
    std::fs::write(&unknown, "[protocol]\nname = \"x\"\nsubjects = [1]\nobjects = [\"teapot\"]\n").unwrap();
    let error = fail(mpf().arg("annotate").arg(&raw).arg("--protocol").arg(&unknown).arg("--out").arg(&out));
    assert!(error.contains("unknown.toml:4:12: unknown object `teapot`; add it to a lab catalogue"), "{error}");
    // An annotated file whose protocol does not match.
    let other = dir.join("other.toml");
    std::fs::write(&other, "[protocol]\nname = \"x\"\nsubjects = [1]\nobjects = [\"bowl\"]\n").unwrap();
    let error = fail(mpf().arg("annotate").arg(&truth).arg("--protocol").arg(&other).arg("--out").arg(&out));
    assert!(error.contains("do not match the protocol"), "{error}");
    // The input as the output.
    let error = fail(mpf().arg("annotate").arg(&raw).arg("--protocol").arg(&protocol).arg("--out").arg(&raw));
    assert!(error.contains("never modifies its input"), "{error}");
    // Bodies that are not there.
    let error = fail(
        mpf()
            .arg("annotate")
            .arg(&raw)
            .arg("--protocol")
            .arg(&protocol)
            .arg("--out")
            .arg(&out)
            .args(["--hand-body", "glove"]),
    );
    assert!(error.contains("no frame tracks a rigid body named `glove`"), "{error}");
    let _ = std::fs::remove_dir_all(&dir);
}

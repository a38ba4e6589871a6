//! `mpf annotate` end to end: a session written without its annotations (`mpf synth
//! --no-annotations --protocol-out`) is annotated to match the truth, is trainable, and bad
//! input gets a clear error and no half-written output.

use std::path::{Path, PathBuf};
use std::process::Command;

fn mpf() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpf"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mpf-annotate-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(command: &mut Command) -> std::process::Output {
    command.output().unwrap()
}

fn ok(command: &mut Command) -> String {
    let out = run(command);
    assert!(
        out.status.success(),
        "{command:?}:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn annotations(path: &Path) -> Vec<serde_json::Value> {
    let recording = recording_io::read_recording(path, |_| true).unwrap();
    recording.messages.iter().filter(|m| m.schema_name == "mpf.TrialAnnotation.v1").map(|m| m.json().unwrap()).collect()
}

/// Every mocap frame of a recording.
fn mocap_frames(path: &Path) -> Vec<bus_types::MocapFrame> {
    let recording = recording_io::read_recording(path, |_| true).unwrap();
    recording
        .messages
        .iter()
        .filter(|m| m.schema_name == "mpf.MocapFrame.v1")
        .map(|m| bus_types::BusJson::from_json(&m.json().unwrap()).unwrap())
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

#[test]
fn a_motive_csv_take_imports_as_the_same_frames_and_annotates_as_the_truth() {
    let dir = scratch("csv");
    let (truth, raw, protocol) = sessions(&dir);
    // The raw session as Motive would export it: Y-up, millimetres.
    let frames = mocap_frames(&raw);
    let csv = dir.join("take.csv");
    let mut file = std::io::BufWriter::new(std::fs::File::create(&csv).unwrap());
    recording_io::motive_csv::write_motive_csv(&mut file, &frames, 240.0, "Millimeters").unwrap();
    drop(file);
    let imported = dir.join("take.mcap");
    let stdout = ok(mpf().args(["import", "motive-csv"]).arg(&csv).arg("--out").arg(&imported).args(["--rate", "240"]));
    assert!(stdout.contains(&format!("{} frames of hand, object (Millimeters) at 240 Hz", frames.len())), "{stdout}");
    let back = recording_io::read_recording(&imported, |_| true).unwrap();
    assert_eq!(back.metadata["mpf.import"]["axes"], "Y-up -> Z-up: (x, y, z) -> (x, -z, y), orientations r q");
    let out = dir.join("annotated.mcap");
    ok(mpf().arg("annotate").arg(&imported).arg("--protocol").arg(&protocol).arg("--out").arg(&out));
    let (expected, found) = (annotations(&truth), annotations(&out));
    assert_eq!(found.len(), expected.len());
    for (a, t) in found.iter().zip(&expected) {
        assert_eq!((&a["object_id"], &a["preshape"]), (&t["object_id"], &t["preshape"]));
    }
    // Another rate than the session's is refused, with no output.
    let refused = dir.join("refused.mcap");
    let output = run(mpf().args(["import", "motive-csv"]).arg(&csv).arg("--out").arg(&refused).args(["--rate", "120"]));
    assert!(!output.status.success() && !refused.exists());
    assert!(String::from_utf8_lossy(&output.stderr).contains("exported at 240 Hz, but the session should be 120 Hz"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_c3d_marker_take_imports_as_rigid_bodies_solved_from_their_markers() {
    use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
    let dir = scratch("c3d");
    let (_, raw, _) = sessions(&dir);
    let mut frames = mocap_frames(&raw);
    frames.truncate(2000);
    // Four markers on each body, at these places in its frame (m).
    let local = [[0.03, 0.0, 0.0], [0.0, 0.04, 0.0], [0.0, 0.0, 0.05], [-0.02, -0.02, 0.01]];
    let labels: Vec<String> =
        ["hand", "object"].iter().flat_map(|b| (1..=4).map(move |i| format!("{b}_{i}"))).collect();
    let markers: Vec<Vec<Option<[f64; 3]>>> = frames
        .iter()
        .enumerate()
        .map(|(f, frame)| {
            frame.bodies()[..2]
                .iter()
                .enumerate()
                .flat_map(|(b, body)| {
                    let pose = body.pose.to_isometry().unwrap();
                    local.iter().enumerate().map(move |(m, l)| {
                        // Frames 100-109: the hand keeps only two markers; frame 50 loses one.
                        let hidden = b == 0 && ((100..110).contains(&f) && m >= 2 || f == 50 && m == 3);
                        (body.is_valid() && !hidden).then(|| (pose * Point3::from(Vector3::from(*l))).coords.into())
                    })
                })
                .collect()
        })
        .collect();
    let c3d = dir.join("take.c3d");
    recording_io::c3d::write_c3d(&c3d, &labels, &markers, 240.0).unwrap();
    let set = dir.join("markers.toml");
    std::fs::write(
        &set,
        "[body.hand]\nmarkers = [\"hand_1\", \"hand_2\", \"hand_3\", \"hand_4\"]\n[body.object]\nmarkers = [\"object_1\", \"object_2\", \"object_3\", \"object_4\"]\n",
    )
    .unwrap();
    let out = dir.join("take.mcap");
    let stdout = ok(mpf().args(["import", "c3d"]).arg(&c3d).arg("--markers").arg(&set).arg("--out").arg(&out));
    assert!(stdout.contains("2000 frames at 240 Hz") && stdout.contains("hand: 10"), "{stdout}");
    let imported = mocap_frames(&out);
    assert_eq!(imported.len(), frames.len());
    // The solved body frame is the markers' centroid with the world's axes at the first frame:
    // relative motion matches the truth to what the 0.1 mm resolution of the file allows.
    let iso = |f: &bus_types::MocapFrame, b: usize| f.bodies()[b].pose.to_isometry().unwrap();
    let centroid = Vector3::from([0.0025, 0.005, 0.015]);
    let first_truth = iso(&frames[0], 0);
    let first_solved = iso(&imported[0], 0);
    for (f, (truth, solved)) in frames.iter().zip(&imported).enumerate() {
        let body = &solved.bodies()[0];
        if (100..110).contains(&f) {
            assert!(!body.is_valid(), "frame {f}: two markers are not a pose");
            continue;
        }
        assert!(body.is_valid() && body.mean_error_m < 2e-4, "frame {f}: residual {}", body.mean_error_m);
        let moved_truth: UnitQuaternion<f64> = iso(truth, 0).rotation * first_truth.rotation.inverse();
        let moved_solved: UnitQuaternion<f64> = iso(solved, 0).rotation * first_solved.rotation.inverse();
        // 0.1 mm on markers 3-6 cm apart: a few milliradians.
        assert!(moved_truth.angle_to(&moved_solved) < 6e-3, "frame {f}: {} rad", moved_truth.angle_to(&moved_solved));
        let truth_centroid: Isometry3<f64> = iso(truth, 0) * nalgebra::Translation3::from(centroid);
        assert!((truth_centroid.translation.vector - iso(solved, 0).translation.vector).norm() < 3e-4, "frame {f}");
    }
    // A marker set naming a marker the file lacks: the error says which, and nothing is written.
    std::fs::write(&set, "[body.hand]\nmarkers = [\"hand_1\", \"hand_2\", \"glove_3\"]\n").unwrap();
    let refused = dir.join("refused.mcap");
    let output = run(mpf().args(["import", "c3d"]).arg(&c3d).arg("--markers").arg(&set).arg("--out").arg(&refused));
    assert!(!output.status.success() && !refused.exists());
    assert!(String::from_utf8_lossy(&output.stderr).contains("names marker `glove_3`, which the file does not have"));
    let _ = std::fs::remove_dir_all(&dir);
}

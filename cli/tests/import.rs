//! `mpf import` end to end: a session written in every lab format imports to the same poses and
//! the same annotations and model scores; bad input gets a clear error and no output. The real
//! takes of other labs are imported, inspected and replayed in `tests/tests/real_takes.rs`
//! (the replay needs the node binaries, which that crate builds).

use mocap_import::export::{marker_set, write_session, Export};
use std::path::{Path, PathBuf};
use std::process::Command;
use test_support::{mocap_frames, ok, refused};

fn mpf() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpf"))
}

fn scratch(name: &str) -> PathBuf {
    test_support::scratch(&format!("import-{name}"))
}

/// Each annotation's labels and its reach start and contact from the session's first frame.
fn annotations(path: &Path) -> Vec<(String, String, i64, i64)> {
    let recording = recording_io::read_recording(path, |_| true).unwrap();
    let first = mocap_frames(path)[0].trace.capture_ns as i64;
    let mut out = Vec::new();
    for m in recording.messages.iter().filter(|m| m.topic_type() == Some(bus_types::TopicType::TrialAnnotation)) {
        let a: bus_types::TrialAnnotation = bus_types::BusJson::from_json(&m.json().unwrap()).unwrap();
        let ms = |ns: u64| ((ns as i64 - first) as f64 / 1e6).round() as i64;
        out.push((format!("{}", a.object_id), format!("{}", a.preshape), ms(a.reach_start_ns), ms(a.contact_ns)));
    }
    out
}

#[test]
fn a_session_in_every_lab_format_imports_to_the_same_poses_annotations_and_scores() {
    let dir = scratch("formats");
    let raw = dir.join("raw.mcap");
    let protocol = dir.join("raw.protocol.toml");
    let common = ["synth", "--objects", "mug,tomato_soup_can", "--grasps-per-pair", "3", "--no-views", "--seed", "5"];
    ok(mpf().args(common).arg("--out").arg(&raw).arg("--no-annotations").arg("--protocol-out").arg(&protocol));
    let frames = mocap_frames(&raw);
    let names = mocap_import::export::body_names(&frames);
    let set = dir.join("markers.toml");
    std::fs::write(&set, marker_set(&names).to_toml()).unwrap();
    // The original, annotated and scored, is what every import must give again.
    let annotate = |recording: &Path, out: &Path| {
        ok(mpf().arg("annotate").arg(recording).arg("--protocol").arg(&protocol).arg("--out").arg(out));
    };
    let score = |recording: &Path, out: &Path| {
        ok(mpf()
            .args(["eval", "--model", "../models/mpfnet-7d-k100.safetensors"])
            .arg("--data")
            .arg(recording)
            .arg("--out-dir")
            .arg(out));
        std::fs::read_to_string(out.join("reach.csv")).unwrap()
    };
    // The original's own capture times are another epoch's: re-time it as an import would.
    let original = dir.join("original.mcap");
    write_session(&dir.join("original.csv"), &frames, 240.0, Export::MotiveBodies).unwrap();
    ok(mpf().arg("import").arg(dir.join("original.csv")).arg("--out").arg(&original));
    annotate(&original, &dir.join("original.annotated.mcap"));
    let expected_annotations = annotations(&dir.join("original.annotated.mcap"));
    assert!(!expected_annotations.is_empty());
    let expected_scores = score(&dir.join("original.annotated.mcap"), &dir.join("original-scores"));
    for export in Export::ALL {
        let take = dir.join(format!("take-{export:?}.{}", export.extension()));
        write_session(&take, &frames, 240.0, export).unwrap();
        let out = dir.join(format!("take-{export:?}.mcap"));
        let mut import = mpf();
        import.arg("import").arg(&take).arg("--out").arg(&out).args(["--rate", "240"]);
        if export.has_markers() {
            import.arg("--markers").arg(&set);
        }
        let stdout = ok(&mut import);
        assert!(stdout.contains(&format!("{} frames of {}", frames.len(), names.join(", "))), "{export:?}: {stdout}");
        // Poses: 1e-6 m and 1e-5 rad, but for 16-bit C3D at 0.1 mm.
        let (metres, radians) = if export == Export::C3dInteger { (1e-4, 5e-3) } else { (1e-6, 1e-5) };
        let imported = mocap_frames(&out);
        assert_eq!(imported.len(), frames.len(), "{export:?}");
        for (f, (a, b)) in imported.iter().zip(&frames).enumerate() {
            for (x, y) in a.bodies().iter().zip(b.bodies()) {
                assert_eq!((x.name, x.is_valid()), (y.name, y.is_valid()), "{export:?} frame {f}");
                if y.is_valid() {
                    let (p, q) = (x.pose.to_isometry().unwrap(), y.pose.to_isometry().unwrap());
                    assert!((p.translation.vector - q.translation.vector).norm() < metres, "{export:?} frame {f}");
                    assert!(p.rotation.angle_to(&q.rotation) < radians, "{export:?} frame {f}");
                }
            }
        }
        let annotated = dir.join(format!("take-{export:?}.annotated.mcap"));
        annotate(&out, &annotated);
        let found = annotations(&annotated);
        if export == Export::C3dInteger {
            // 0.1 mm steps move the onset and contact thresholds' crossing by a frame or a few.
            assert_eq!(found.len(), expected_annotations.len());
            for (a, e) in found.iter().zip(&expected_annotations) {
                assert_eq!((&a.0, &a.1), (&e.0, &e.1));
                assert!((a.2 - e.2).abs() <= 50 && (a.3 - e.3).abs() <= 50, "{a:?} against {e:?}");
            }
        } else {
            assert_eq!(found, expected_annotations, "{export:?}");

            assert_eq!(score(&annotated, &dir.join(format!("scores-{export:?}"))), expected_scores, "{export:?}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_takes_are_refused_with_where_and_nothing_is_written() {
    let Some(fixtures) =
        test_support::shared_fixture_folder("real-takes", "bad_takes_are_refused_with_where_and_nothing_is_written")
    else {
        return;
    };
    let dir = scratch("bad");
    let out = dir.join("out.mcap");
    let text = dir.join("notes.txt");
    std::fs::write(&text, "hello, this is not a take\n").unwrap();
    let error = refused(mpf().arg("import").arg(&text).arg("--out").arg(&out));
    assert!(error.contains("not a take mpf can read: it starts `hello, this is not a take`"), "{error}");
    // A markers-only take without a marker set says what to give.
    let take = fixtures.join("motive_1.24_markers_only_gliderstudio.csv");
    let error = refused(mpf().arg("import").arg(&take).arg("--out").arg(&out));
    assert!(error.contains("the take has markers only (5 markers); give a marker set with --markers FILE"), "{error}");
    // A glob that fits two markers is refused with both.
    let set = dir.join("set.toml");
    std::fs::write(&set, "[body.hand]\nmarkers = [\"*:RWR*\", \"*:RFIN\", \"*:RELB\"]\n").unwrap();
    let take = fixtures.join("motive_optitrack_ktk_tennis_serve.c3d");
    let error = refused(mpf().arg("import").arg(&take).arg("--markers").arg(&set).arg("--out").arg(&out));
    assert!(error.contains("`*:RWR*` matches 2 markers (Derrick:RWRA, Derrick:RWRB)"), "{error}");
    // A cell that is not a number: file, line and column; the half-written output is gone.
    let csv = std::fs::read_to_string(fixtures.join("motive_1.24_rigidbody_gliderstudio.csv")).unwrap();
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    lines[100] = lines[100].replacen(",", ",x", 2);
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, lines.join("\r\n")).unwrap();
    let error = refused(mpf().arg("import").arg(&bad).arg("--out").arg(&out));
    assert!(error.contains("bad.csv:101:2: `x0.") && error.contains("is not a number"), "{error}");
    assert!(!out.exists() && !dir.join("out.mcap.partial").exists());
    // A C3D cut short imports what it holds and says so.
    let c3d = std::fs::read(fixtures.join("optotrak_ktk_racing_probing_olecrane_R.c3d")).unwrap();
    let cut = dir.join("cut.c3d");
    std::fs::write(&cut, &c3d[..c3d.len() * 2 / 3]).unwrap();
    std::fs::write(&set, "[body.head]\nmarkers = [\"Head1\", \"Head2\", \"Head3\"]\n").unwrap();
    let stdout = ok(mpf().arg("import").arg(&cut).arg("--markers").arg(&set).arg("--out").arg(&out));
    assert!(stdout.contains("note: the header promises 140 frames, but the file holds"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

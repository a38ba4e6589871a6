//! The science commands end to end on small data: synth -> train -> the model classifies its
//! own training points; eval writes its tables and plots; bad inputs give clear errors.

use motion_field::FieldOptions;
use mpfnet::checkpoint::ModelFile;
use std::path::{Path, PathBuf};
use std::process::Command;
use test_support::ok as run;

fn mpf() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpf"))
}

fn scratch(name: &str) -> PathBuf {
    test_support::scratch(&format!("science-{name}"))
}

fn tiny_session(dir: &Path) -> PathBuf {
    let data = dir.join("tiny.mcap");
    run(mpf()
        .args(["synth", "--objects", "mug", "--grasps-per-pair", "4", "--no-views", "--seed", "3", "--out"])
        .arg(&data));
    data
}

#[test]
fn a_model_trained_on_a_tiny_field_classifies_its_own_training_points() {
    let dir = scratch("train");
    let data = tiny_session(&dir);
    let model_path = dir.join("model.safetensors");
    run(mpf()
        .args(["train", "--hidden", "32,32,32,32", "--epochs", "150", "--k", "100", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&model_path));
    let model = ModelFile::load(&model_path).unwrap();
    assert_eq!(model.objects.len(), 1);
    let mug = model.object(13).expect("the mug's network");
    assert_eq!(mug.classes(), 12, "3 pre-shapes x 4 grasps, one class each at K = 100");
    assert!(model.dataset_hash.starts_with("fnv1a64:"));
    // Rebuild the same field and classify every training point.
    let dataset =
        evaluation::dataset::load_field(&data, &FieldOptions::default(), &indicatif::ProgressBar::hidden()).unwrap();
    let points: Vec<&motion_field::FieldPoint> = dataset.points.iter().collect();
    let predicted = grasp_model::predict_classes(mug, &points, model.input);
    let correct_preshape = points.iter().zip(&predicted).filter(|(p, c)| mug.class_preshape[**c] == p.preshape).count();
    assert!(
        correct_preshape as f64 / points.len() as f64 > 0.95,
        "{correct_preshape} of {} pre-shapes right",
        points.len()
    );
    // Each class's pose is its trial's grasp: the predicted pose lands near the true grasp.
    let near = points
        .iter()
        .zip(&predicted)
        .filter(|(p, c)| {
            let t = mug.class_translation[**c];
            let d = ((t[0] as f64 - p.grasp.translation[0]).powi(2)
                + (t[1] as f64 - p.grasp.translation[1]).powi(2)
                + (t[2] as f64 - p.grasp.translation[2]).powi(2))
            .sqrt();
            d < 0.01
        })
        .count();
    assert!(near as f64 / points.len() as f64 > 0.9, "{near} of {} within 1 cm of their grasp", points.len());
    the_online_path_answers_exactly_as_the_offline_one(&model, &points, &predicted);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Parity of the two paths through the model contract: the inference node's logic, fed the
/// field's poses as hand-in-object samples, gives the offline classes and the same probabilities
/// bit for bit.
fn the_online_path_answers_exactly_as_the_offline_one(
    model: &ModelFile,
    points: &[&motion_field::FieldPoint],
    offline_classes: &[usize],
) {
    let mug = model.object(13).unwrap();
    let mut online = mpf_mpfnet_infer::GraspPredictor::new(model.clone(), grasp_model::ReachConfig::default()).unwrap();
    let mut offline = grasp_model::FramePredictor::default();
    for (i, (point, &class)) in points.iter().zip(offline_classes).enumerate() {
        // Half of them with the other quaternion sign: the same rotation, the same answer.
        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
        let hand = bus_types::HandInObject {
            trace: bus_types::TraceHeader::new(i as u64, i as u64 * 4_166_667),
            object_id: 13,
            flags: bus_types::SampleFlags::VALID,
            object_pose_age_ns: 0,
            pose: bus_types::Pose {
                translation: point.pose.translation,
                rotation_xyzw: point.pose.rotation_xyzw.map(|v| sign * v),
            },
            ..Default::default()
        };
        let prediction = online.predict(&hand);
        assert_eq!(prediction.flags & bus_types::SampleFlags::VALID, bus_types::SampleFlags::VALID);
        let probabilities = offline.predict(mug, &grasp_model::encode_field(&point.pose, model.input)).probabilities;
        assert_eq!(prediction.best.cluster as usize, class, "point {i}: online and offline classes differ");
        assert_eq!(prediction.best.probability, probabilities[class], "point {i}: probabilities differ");
    }
}

#[test]
fn eval_writes_tables_and_plots_for_every_protocol() {
    let dir = scratch("eval");
    let data = tiny_session(&dir);
    let out_dir = dir.join("results");
    let stdout = run(mpf()
        .args([
            "eval",
            "--protocol",
            "point,trial,subject",
            "--inputs",
            "7d,3d",
            "--ks",
            "2,100",
            "--hidden",
            "16,16,16,16",
            "--epochs",
            "5",
            "--data",
        ])
        .arg(&data)
        .arg("--out-dir")
        .arg(&out_dir));
    assert!(stdout.contains("| point | 7d | 100 | none | MPFNet |"), "{stdout}");
    assert!(stdout.contains("| subject | 3d | 2 | none | kNN |"), "{stdout}");
    let csv = std::fs::read_to_string(out_dir.join("results.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 3 * 2 * 2 * 2 * 11,
        "header + protocol x input x K x method x (all + 10 tenths)"
    );
    for plot in ["accuracy_vs_progress.svg", "accuracy_vs_k.svg", "error_vs_k.svg"] {
        let svg = std::fs::read_to_string(out_dir.join(plot)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("polyline"), "{plot}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_recording_without_trials_is_a_clear_error() {
    let dir = scratch("notrials");
    let path = dir.join("frames-only.mcap");
    let mut writer = recording_io::RecordingWriter::create(&path, Default::default()).unwrap();
    let frame = bus_types::MocapFrame::default();
    writer
        .write_sample("rig.mocap", bus_types::TopicType::MocapFrame, &bus_types::BusJson::to_json(&frame), 1)
        .unwrap();
    writer.finish().unwrap();
    let out =
        mpf().args(["train", "--data"]).arg(&path).args(["--out"]).arg(dir.join("m.safetensors")).output().unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("has no trial annotations"), "{stderr}");
    let out = mpf().args(["eval", "--data"]).arg(dir.join("missing.mcap")).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.mcap"), "names the file");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_sequence_head_trained_on_a_tiny_session_predicts_its_own_reaches() {
    let dir = scratch("sequence");
    let data = tiny_session(&dir);
    let model_path = dir.join("model.safetensors");
    run(mpf()
        .args(["train", "--hidden", "32,32,32,32", "--epochs", "150", "--k", "100", "--sequence"])
        .args(["--sequence-hidden", "64,64,64,64", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&model_path));
    let model = ModelFile::load(&model_path).unwrap();
    let mug = model.object(13).unwrap();
    let head = mug.sequence.as_ref().expect("the file holds the sequence head");
    let dataset =
        evaluation::dataset::load_field(&data, &FieldOptions::default(), &indicatif::ProgressBar::hidden()).unwrap();
    let (mut right, mut scored, mut late_error_m, mut late) = (0, 0, 0.0, 0);
    let mut ttc_error_s = 0.0;
    let mut scratch = (Vec::new(), Vec::new());
    for track in &dataset.tracks {
        let mut window = Vec::new();
        for (t, pose) in &track.samples {
            let Some(pose) = pose else { continue };
            window.push((*t, *pose));
            let progress = track.progress(*t);
            if !(0.3..=1.0).contains(&progress) {
                continue;
            }
            let Some(features) = grasp_model::sequence::window_features(&window) else { continue };
            let end_pose = grasp_model::end_pose::EndPoseConfig::default();
            let out = grasp_model::sequence::predict_sequence(mug, head, &features, pose, &end_pose, &mut scratch);
            let best = out.frame.ranked()[0];
            scored += 1;
            right += usize::from(mug.class_preshape[best] == track.preshape);
            if progress > 0.9 {
                late += 1;
                late_error_m += out.wrist.expect("a wrist pose").distance_to(&track.grasp).0;
                let truth = track.contact_ns.saturating_sub(*t) as f64 * 1e-9;
                ttc_error_s += (out.time_to_contact_s.expect("a time to contact") - truth).abs();
            }
        }
    }
    assert!(scored > 500, "{scored} samples scored");
    assert!(right as f64 / scored as f64 > 0.9, "{right} of {scored} pre-shapes right from 30 % of the reach on");
    let late_cm = 100.0 * late_error_m / late.max(1) as f64;
    assert!(late_cm < 1.0, "regressed wrist position {late_cm:.2} cm off in the last tenth of its own reaches");
    let ttc_ms = 1e3 * ttc_error_s / late.max(1) as f64;
    assert!(ttc_ms < 100.0, "time to contact {ttc_ms:.0} ms off in the last tenth");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn training_on_a_damaged_recording_says_so_at_exit_and_in_the_model_file() {
    let dir = scratch("damaged");
    let data = tiny_session(&dir);
    let bytes = std::fs::read(&data).unwrap();
    std::fs::write(&data, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let model_path = dir.join("model.safetensors");
    let stdout = run(mpf()
        .args(["train", "--hidden", "8,8", "--epochs", "1", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&model_path));
    assert!(stdout.contains("warning: trained on the intact part of a damaged recording"), "{stdout}");
    let model = ModelFile::load(&model_path).unwrap();
    assert!(model.notes.get("data_damaged").is_some_and(|d| d.contains("intact")), "{:?}", model.notes);
    std::fs::remove_dir_all(&dir).unwrap();
}

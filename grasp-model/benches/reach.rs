//! Per-sample cost of the online prediction: the single frame alone (encode, network,
//! softmax) beside the whole reach path the inference node runs per sample (the same, plus the
//! onset detector, the fusion and the commit rule), at the shipped widths (128) and a typical
//! class count (300: three pre-shapes x K = 100), and the node's whole path for a model with a
//! sequence head (64 x 4): the single frame, the window, the head with its end-pose evidence,
//! the fused reach and the wrist blend. Run: `cargo bench -p grasp-model --bench reach`.

use criterion::{criterion_group, criterion_main, Criterion};
use grasp_model::{encode, FramePredictor, ObjectModel, ReachConfig, ReachPredictor};
use std::hint::black_box;

fn model() -> ObjectModel {
    let classes = 300;
    ObjectModel {
        object_id: 13,
        object_name: "025_mug".into(),
        network: mpfnet::Network::new(&[7, 128, 128, 128, 128, classes], 1),
        input_mean: vec![0.0; 7],
        input_std: vec![1.0; 7],
        class_preshape: (0..classes as u32).map(|c| c / 100).collect(),
        class_cluster: (0..classes as u32).map(|c| c % 100).collect(),
        class_translation: vec![[0.0; 3]; classes],
        class_rotation: vec![[0.0, 0.0, 0.0, 1.0]; classes],
        sequence: None,
    }
}

fn with_sequence_head(mut object: ObjectModel) -> ObjectModel {
    use grasp_model::sequence::{REGRESSED, WINDOW, WINDOW_INPUTS};
    let outputs = object.classes() + REGRESSED;
    object.sequence = Some(mpfnet::SequenceHead {
        network: mpfnet::Network::new(&[WINDOW_INPUTS, 64, 64, 64, 64, outputs], 2),
        window: WINDOW.into(),
        input_mean: vec![0.0; WINDOW_INPUTS],
        input_std: vec![0.1; WINDOW_INPUTS],
        target_mean: vec![0.0; REGRESSED],
        target_std: vec![1.0; REGRESSED],
    });
    object
}

fn bench(c: &mut Criterion) {
    let model = model();
    let mut group = c.benchmark_group("per_sample");
    let mut frame = FramePredictor::default();
    let pose = |i: u64| {
        // A 2 s cycle at 240 Hz: 0.3 s at rest, a 1.5 s minimum-jerk reach from 0.6 m to the
        // object, 0.2 s held; so most samples go through the fusion and the commit rule.
        let t = (i % 480) as f64 / 240.0;
        let s = ((t - 0.3) / 1.5).clamp(0.0, 1.0);
        let x = 0.6 - 0.55 * s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        ([x, 0.05, 0.1], [0.0, 0.0, 0.3826834, 0.9238795])
    };
    group.bench_function("single_frame", |b| {
        let mut i = 0u64;
        b.iter(|| {
            i += 1;
            let (t, q) = pose(i);
            let x = encode(t, q, grasp_model::InputKind::SevenD).unwrap();
            black_box(frame.predict(&model, black_box(&x)))
        })
    });
    let mut reach = ReachPredictor::new(ReachConfig::default(), 3);
    group.bench_function("fused_reach", |b| {
        let mut i = 0u64;
        b.iter(|| {
            i += 1;
            let (t, q) = pose(i);
            let x = encode(t, q, grasp_model::InputKind::SevenD).unwrap();
            let out = frame.predict(&model, black_box(&x));
            black_box(reach.observe(&model, i * 4_166_667, Some(t), Some(&out)))
        })
    });
    // The inference node's path for a model with a sequence head (`mpfnet-infer`): the frame
    // answer (best, runner-ups) and, from a 0.25 s window, the head, the fusion and the blend.
    let seq_model = with_sequence_head(model.clone());
    let head = seq_model.sequence.clone().unwrap();
    let end_pose = grasp_model::end_pose::EndPoseConfig::default();
    let mut seq_reach = ReachPredictor::new(ReachConfig::default(), 3);
    let mut window: Vec<(u64, motion_field::FieldPose)> = Vec::new();
    let mut scratch = (Vec::new(), Vec::new());
    group.bench_function("fused_sequence", |b| {
        let mut i = 0u64;
        b.iter(|| {
            i += 1;
            let (t, q) = pose(i);
            let x = encode(t, q, grasp_model::InputKind::SevenD).unwrap();
            let frame_out = frame.predict(&seq_model, black_box(&x));
            let now = motion_field::FieldPose { translation: t, rotation_xyzw: q };
            let t_ns = i * 4_166_667;
            window.push((t_ns, now));
            let old = window.partition_point(|(w, _)| *w + grasp_model::sequence::WINDOW_KEPT_NS < t_ns);
            window.drain(..old);
            let sequence = grasp_model::sequence::window_features(&window)
                .map(|f| grasp_model::sequence::predict_sequence(&seq_model, &head, &f, &now, &end_pose, &mut scratch));
            let fused = seq_reach.observe(&seq_model, i * 4_166_667, Some(t), sequence.as_ref().map(|s| &s.frame));
            let wrist = sequence.as_ref().and_then(|s| {
                let best = s.frame.best().map(|c| grasp_model::end_pose::centroid(&seq_model, c));
                end_pose.blend(best.as_ref(), s)
            });
            black_box((frame_out, fused, wrist))
        })
    });
    // The same stream, counted: how much of it was fused (checks the bench measures the fusion).
    let mut check = ReachPredictor::new(ReachConfig::default(), 3);
    let fused = (1..=4800u64)
        .filter(|&i| {
            let (t, q) = pose(i);
            let out = frame.predict(&model, &encode(t, q, grasp_model::InputKind::SevenD).unwrap());
            check.observe(&model, i * 4_166_667, Some(t), Some(&out)).is_some()
        })
        .count();
    println!("fused samples: {fused} of 4800");
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

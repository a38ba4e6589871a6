//! Per-sample cost of the online prediction: the single frame alone (encode, network,
//! softmax) beside the whole reach path the inference node runs per sample (the same, plus the
//! onset detector, the fusion and the commit rule), at the shipped widths (128) and a typical
//! class count (300: three pre-shapes x K = 100). Run: `cargo bench -p grasp-model --bench reach`.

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

//! The inference node's whole per-sample path (single frame, candidates, the sequence head's
//! window and end-pose evidence, the fused reach, the wrist blend) on the shipped model, one
//! sample at a time beside a queue of 32 (what the node does under backpressure; the same
//! bytes out). Run: `cargo bench -p mpf-mpfnet-infer --bench queued`.

#[path = "../tests/stream/mod.rs"]
mod stream;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use grasp_model::ReachConfig;
use mpf_mpfnet_infer::GraspPredictor;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let model = stream::shipped_model();
    let hands = stream::reaches(&model, 8);
    let mut group = c.benchmark_group("per_sample");
    group.throughput(Throughput::Elements(hands.len() as u64));
    let mut predictor = GraspPredictor::new(model.clone(), ReachConfig::default()).unwrap();
    group.bench_function("one_by_one", |b| {
        b.iter(|| {
            for h in &hands {
                black_box(predictor.predict(black_box(h)));
            }
        })
    });
    let mut predictor = GraspPredictor::new(model, ReachConfig::default()).unwrap();
    let mut out = Vec::new();
    group.bench_function("queued_32", |b| {
        b.iter(|| {
            for queue in hands.chunks(mpf_mpfnet_infer::MAX_QUEUED) {
                out.clear();
                predictor.predict_queued(black_box(queue), &mut out);
                black_box(&out);
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

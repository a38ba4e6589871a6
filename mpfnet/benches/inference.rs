//! MPFNet inference: single-sample latency (the online path) and batched throughput, for the
//! shipped widths (128) beside the paper's (256), and a queue of 32 through the online kernel. Run: `cargo bench -p mpfnet --bench inference`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use faer::Mat;
use mpfnet::Network;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut single = c.benchmark_group("single_sample");
    for width in [128usize, 256] {
        let net = Network::new(&[7, width, width, width, width, 300], 1);
        let x = [0.1f32, -0.2, 0.3, 0.9, 0.05, -0.1, 0.2];
        let mut scratch = (Vec::new(), Vec::new());
        single.bench_with_input(BenchmarkId::new("forward_one", width), &width, |b, _| {
            b.iter(|| black_box(net.forward_one(black_box(&x), &mut scratch)))
        });
    }
    single.finish();
    // A queue of 32 samples through the online kernel (bit for bit `forward_one` on each).
    let mut queued = c.benchmark_group("queued_32");
    for width in [128usize, 256] {
        let net = Network::new(&[7, width, width, width, width, 300], 1);
        let x: Vec<f32> = (0..7 * 32).map(|i| ((i * 31) % 17) as f32 / 17.0 - 0.5).collect();
        let mut scratch = (Vec::new(), Vec::new());
        queued.throughput(Throughput::Elements(32));
        queued.bench_with_input(BenchmarkId::new("forward_samples", width), &width, |b, _| {
            b.iter(|| black_box(net.forward_samples(black_box(&x), 32, &mut scratch)))
        });
    }
    queued.finish();
    let mut batch = c.benchmark_group("batch_1024");
    for width in [128usize, 256] {
        let net = Network::new(&[7, width, width, width, width, 300], 1);
        let x = Mat::from_fn(7, 1024, |i, j| ((i * 31 + j * 7) % 17) as f32 / 17.0 - 0.5);
        batch.throughput(Throughput::Elements(1024));
        batch.bench_with_input(BenchmarkId::new("forward", width), &width, |b, _| {
            b.iter(|| black_box(net.forward(black_box(x.as_ref()))))
        });
    }
    batch.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

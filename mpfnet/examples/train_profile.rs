//! Where a training step's time goes (batch 256, widths 7-128x4-300): `cargo run --release -p
//! mpfnet --example train_profile`.
use faer::Mat;
use mpfnet::{training_rng, Network};
use std::time::Instant;

fn main() {
    let widths = [7, 128, 128, 128, 128, 300];
    let net = Network::new(&widths, 1);
    let mut rng = training_rng(3);
    let x = Mat::<f32>::from_fn(7, 256, |_, _| rng.normal() as f32);
    let labels: Vec<usize> = (0..256).map(|i| i % 300).collect();
    let n = 200;
    let t = Instant::now();
    for _ in 0..n {
        std::hint::black_box(net.forward_all(x.as_ref()));
    }
    println!("forward_all: {:.3} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
    let t = Instant::now();
    for _ in 0..n {
        std::hint::black_box(net.loss_and_gradients(x.as_ref(), &labels));
    }
    println!("loss_and_gradients: {:.3} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
    let (_, grads) = net.loss_and_gradients(x.as_ref(), &labels);
    let mut adam = mpfnet::Adam::new(&net, 1e-3);
    let mut net2 = net.clone();
    let t = Instant::now();
    for _ in 0..n {
        adam.update(&mut net2, &grads);
    }
    println!("adam update: {:.3} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
}

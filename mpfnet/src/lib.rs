//! MPFNet: a per-object multilayer perceptron from a hand pose (3-D translation, or 7-D
//! quaternion + translation) to the grasp class it ends in.
//!
//! - [`Network`]: five linear layers with ReLU between them (default widths
//!   `in -> 256 -> 256 -> 256 -> 256 -> M`), column-major `faer` matrices; batched forward and
//!   a hand-written backward pass (checked against finite differences in the tests), and a
//!   plain-loop single-sample forward for online inference.
//! - [`train`]: softmax cross-entropy, Adam, shuffled mini-batches, early stopping on a
//!   validation split; the model is separate from the loop, and [`TrainConfig`] (seed included)
//!   is saved beside the weights.
//! - [`checkpoint`]: every object's network, normalisation and classes in one safetensors file.

pub mod checkpoint;
mod network;
mod train;

pub use checkpoint::SequenceHead;
pub use network::softmax;
pub use network::{BatchTargets, Gradients, Linear, Network};
pub use train::{train, train_with, Adam, Regression, TrainConfig, TrainReport};

/// A small seeded generator (SplitMix64) for initialisation and shuffling, so a training run
/// is reproducible from its config.
#[derive(Debug, Clone)]
pub struct SeededRng(u64);

impl SeededRng {
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x2545_F491_4F6C_DD1D)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        let u1 = self.unit().max(1e-300);
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * self.unit()).cos()
    }
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = (self.next_u64() % (i as u64 + 1)) as usize;
            items.swap(i, j);
        }
    }
}

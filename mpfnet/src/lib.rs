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
mod online;
mod train;

pub use checkpoint::SequenceHead;
pub use network::softmax;
pub use network::{BatchTargets, Gradients, Linear, Network};
pub use train::{train, train_with, Adam, Regression, TrainConfig, TrainReport};

/// Training's generator (initialisation, shuffling, noise): the shared SplitMix64 with its own
/// seed scrambling, so a training run is reproducible from its config and a model trained with
/// a seed is the same file as before.
pub fn training_rng(seed: u64) -> seeded::Rng {
    seeded::Rng::from_state(seed ^ 0x2545_F491_4F6C_DD1D)
}

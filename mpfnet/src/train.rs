//! The training loop: softmax cross-entropy, Adam, mini-batches, early stopping.

use crate::network::{column, column_mut, BatchTargets, Gradients, Network};
use crate::training_rng;
use faer::Mat;
use serde::{Deserialize, Serialize};

/// Everything that fixes a training run; saved beside the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Hidden widths (the paper's default: four of 256).
    pub hidden: Vec<usize>,
    pub batch_size: usize,
    pub max_epochs: usize,
    pub learning_rate: f64,
    /// Stop after this many epochs without a better validation loss.
    pub patience: usize,
    /// Share of the training points held out for early stopping.
    pub validation_fraction: f64,
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            hidden: vec![256; 4],
            batch_size: 256,
            max_epochs: 60,
            learning_rate: 1e-3,
            patience: 6,
            validation_fraction: 0.1,
            seed: 1,
        }
    }
}

/// What a run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    pub epochs_run: usize,
    pub best_epoch: usize,
    pub best_validation_loss: f32,
    pub final_training_loss: f32,
    pub training_points: usize,
    pub validation_points: usize,
}

/// Adam with the usual defaults (beta1 0.9, beta2 0.999, eps 1e-8).
#[derive(Debug, Clone)]
pub struct Adam {
    pub learning_rate: f64,
    step: i32,
    m: Gradients,
    v: Gradients,
}

fn zeros_like(net: &Network) -> Gradients {
    Gradients {
        weight: net.layers.iter().map(|l| Mat::zeros(l.outputs(), l.inputs())).collect(),
        bias: net.layers.iter().map(|l| vec![0.0; l.outputs()]).collect(),
    }
}

impl Adam {
    pub fn new(net: &Network, learning_rate: f64) -> Self {
        Self { learning_rate, step: 0, m: zeros_like(net), v: zeros_like(net) }
    }

    /// One update of `net` along `grads`.
    pub fn update(&mut self, net: &mut Network, grads: &Gradients) {
        #[cfg(target_arch = "x86_64")]
        if crate::online::avx512() {
            // SAFETY: the CPU has the feature (checked just above).
            return unsafe { self.update_avx512(net, grads) };
        }
        self.update_portable(net, grads)
    }

    /// [`update_portable`](Self::update_portable) compiled for AVX-512 (the same bits).
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn update_avx512(&mut self, net: &mut Network, grads: &Gradients) {
        self.update_portable(net, grads)
    }

    #[inline(always)]
    fn update_portable(&mut self, net: &mut Network, grads: &Gradients) {
        const B1: f32 = 0.9;
        const B2: f32 = 0.999;
        const EPS: f32 = 1e-8;
        self.step += 1;
        let c1 = 1.0 - B1.powi(self.step);
        let c2 = 1.0 - B2.powi(self.step);
        let lr = self.learning_rate as f32;
        let apply = |p: &mut f32, g: f32, m: &mut f32, v: &mut f32| {
            *m = B1 * *m + (1.0 - B1) * g;
            *v = B2 * *v + (1.0 - B2) * g * g;
            *p -= lr * (*m / c1) / ((*v / c2).sqrt() + EPS);
        };
        for (l, layer) in net.layers.iter_mut().enumerate() {
            for j in 0..layer.weight.ncols() {
                let (m, v) = (column_mut(&mut self.m.weight[l], j), column_mut(&mut self.v.weight[l], j));
                let params = column_mut(&mut layer.weight, j).iter_mut().zip(column(&grads.weight[l], j));
                for ((p, g), (m, v)) in params.zip(m.iter_mut().zip(v.iter_mut())) {
                    apply(p, *g, m, v);
                }
            }
            for i in 0..layer.bias.len() {
                apply(&mut layer.bias[i], grads.bias[l][i], &mut self.m.bias[l][i], &mut self.v.bias[l][i]);
            }
        }
    }
}

fn columns(features: &[Vec<f32>], indices: &[usize]) -> Mat<f32> {
    let inputs = features.first().map(Vec::len).unwrap_or(0);
    Mat::from_fn(inputs, indices.len(), |i, j| features[indices[j]][i])
}

/// Regression targets of a joint network: one vector per sample for the outputs after the
/// classes, and the weight of their mean squared error beside the cross-entropy.
#[derive(Debug, Clone, Copy)]
pub struct Regression<'a> {
    pub targets: &'a [Vec<f32>],
    pub weight: f32,
}

/// The loss and gradients of the samples `chunk`.
fn chunk_loss(
    net: &Network,
    features: &[Vec<f32>],
    labels: &[usize],
    regression: Option<Regression<'_>>,
    chunk: &[usize],
) -> (f32, Gradients) {
    let x = columns(features, chunk);
    let y: Vec<usize> = chunk.iter().map(|&i| labels[i]).collect();
    match regression {
        None => net.loss_and_gradients(x.as_ref(), &y),
        Some(r) => {
            let t = columns(r.targets, chunk);
            net.loss_and_gradients_with(
                x.as_ref(),
                &BatchTargets { labels: &y, regression: Some((t.as_ref(), r.weight)) },
            )
        }
    }
}

fn mean_loss(
    net: &Network,
    features: &[Vec<f32>],
    labels: &[usize],
    regression: Option<Regression<'_>>,
    indices: &[usize],
    batch: usize,
) -> f32 {
    if indices.is_empty() {
        return f32::NAN;
    }
    let mut total = 0.0f64;
    for chunk in indices.chunks(batch.max(1)) {
        total += chunk_loss(net, features, labels, regression, chunk).0 as f64 * chunk.len() as f64;
    }
    (total / indices.len() as f64) as f32
}

/// Trains a network on (already normalised) `features` with class `labels` in `0..classes`.
/// `progress(epoch, training_loss, validation_loss)` is called after every epoch.
pub fn train(
    features: &[Vec<f32>],
    labels: &[usize],
    classes: usize,
    config: &TrainConfig,
    progress: impl FnMut(usize, f32, f32),
) -> (Network, TrainReport) {
    train_with(features, labels, classes, None, config, progress)
}

/// [`train`] with, optionally, regression targets for outputs after the classes (a joint
/// network: `classes + targets[0].len()` outputs).
pub fn train_with(
    features: &[Vec<f32>],
    labels: &[usize],
    classes: usize,
    regression: Option<Regression<'_>>,
    config: &TrainConfig,
    mut progress: impl FnMut(usize, f32, f32),
) -> (Network, TrainReport) {
    let inputs = features.first().map(Vec::len).unwrap_or(0);
    let mut widths = vec![inputs];
    widths.extend(&config.hidden);
    widths.push(classes + regression.and_then(|r| r.targets.first()).map(Vec::len).unwrap_or(0));
    let mut net = Network::new(&widths, config.seed);
    let mut rng = training_rng(config.seed ^ 0x5EED);
    let mut order: Vec<usize> = (0..features.len()).collect();
    rng.shuffle_modulo(&mut order);
    let n_validation = ((features.len() as f64) * config.validation_fraction).round() as usize;
    let (validation, training) = order.split_at(n_validation.min(features.len().saturating_sub(1)));
    let mut training = training.to_vec();
    let validation = validation.to_vec();
    let mut adam = Adam::new(&net, config.learning_rate);
    let mut best = (f32::INFINITY, 0usize, net.clone());
    let mut report = TrainReport {
        epochs_run: 0,
        best_epoch: 0,
        best_validation_loss: f32::NAN,
        final_training_loss: f32::NAN,
        training_points: training.len(),
        validation_points: validation.len(),
    };
    for epoch in 0..config.max_epochs {
        rng.shuffle_modulo(&mut training);
        let mut epoch_loss = 0.0f64;
        for chunk in training.chunks(config.batch_size.max(1)) {
            let (loss, grads) = chunk_loss(&net, features, labels, regression, chunk);
            epoch_loss += loss as f64 * chunk.len() as f64;
            adam.update(&mut net, &grads);
        }
        let training_loss = (epoch_loss / training.len().max(1) as f64) as f32;
        // Without a validation split the training loss decides.
        let validation_loss = if validation.is_empty() {
            training_loss
        } else {
            mean_loss(&net, features, labels, regression, &validation, 1024)
        };
        progress(epoch, training_loss, validation_loss);
        report.epochs_run = epoch + 1;
        report.final_training_loss = training_loss;
        if validation_loss < best.0 {
            best = (validation_loss, epoch, net.clone());
        } else if epoch - best.1 >= config.patience {
            break;
        }
    }
    report.best_epoch = best.1;
    report.best_validation_loss = best.0;
    (best.2, report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learns_to_separate_its_own_training_points() {
        // Four clusters in 3-D, one class each.
        let mut rng = training_rng(2);
        let centres = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let mut features = Vec::new();
        let mut labels = Vec::new();
        for (c, centre) in centres.iter().enumerate() {
            for _ in 0..60 {
                features.push(centre.iter().map(|v| (v + 0.1 * rng.normal()) as f32).collect::<Vec<f32>>());
                labels.push(c);
            }
        }
        let config = TrainConfig {
            hidden: vec![32; 4],
            batch_size: 32,
            max_epochs: 80,
            validation_fraction: 0.0,
            patience: 80,
            ..Default::default()
        };
        let mut losses = Vec::new();
        let (net, report) = train(&features, &labels, 4, &config, |_, t, _| losses.push(t));
        assert!(losses.last().unwrap() < &(losses[0] * 0.2), "loss fell: {losses:?}");
        let mut scratch = (Vec::new(), Vec::new());
        let correct = features
            .iter()
            .zip(&labels)
            .filter(|(x, &y)| {
                let logits = net.forward_one(x, &mut scratch);
                logits.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i) == Some(y)
            })
            .count();
        assert!(correct as f64 / features.len() as f64 > 0.97, "{correct} of {} right", features.len());
        assert_eq!(report.training_points, 240);
    }

    #[test]
    fn same_config_same_weights() {
        let features: Vec<Vec<f32>> = (0..50).map(|i| vec![i as f32 / 50.0, (i % 7) as f32 / 7.0]).collect();
        let labels: Vec<usize> = (0..50).map(|i| i % 3).collect();
        let config = TrainConfig { hidden: vec![8; 2], max_epochs: 3, ..Default::default() };
        let (a, _) = train(&features, &labels, 3, &config, |_, _, _| {});
        let (b, _) = train(&features, &labels, 3, &config, |_, _, _| {});
        assert_eq!(a, b);
    }
}

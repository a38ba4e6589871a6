//! The network: layers, forward, backward.

use crate::training_rng;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// `y = W x + b`, with `W` of shape (out, in).
#[derive(Debug, Clone, PartialEq)]
pub struct Linear {
    pub weight: Mat<f32>,
    pub bias: Vec<f32>,
}

impl Linear {
    /// He-initialised weights (suited to ReLU), zero bias.
    pub fn init(inputs: usize, outputs: usize, rng: &mut seeded::Rng) -> Self {
        let scale = (2.0 / inputs as f64).sqrt();
        Self { weight: Mat::from_fn(outputs, inputs, |_, _| (rng.normal() * scale) as f32), bias: vec![0.0; outputs] }
    }

    pub fn inputs(&self) -> usize {
        self.weight.ncols()
    }
    pub fn outputs(&self) -> usize {
        self.weight.nrows()
    }
}

/// The gradients of every layer's weight and bias.
#[derive(Debug, Clone)]
pub struct Gradients {
    pub weight: Vec<Mat<f32>>,
    pub bias: Vec<Vec<f32>>,
}

/// An MLP with ReLU after every layer but the last.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    pub layers: Vec<Linear>,
}

/// Below this (logit minus the largest), `exp` is under 1e-26: taken as 0. Keeping such tiny
/// probabilities made the output deltas (p / batch, as f32) subnormal, and subnormal arithmetic
/// made a training step several times slower.
const NEGLIGIBLE_EXPONENT: f64 = -60.0;

/// `exp` of a logit difference (<= 0) for softmax, without libm. Calling glibc's `exp` (or
/// `expf`) right after faer's AVX-512 kernels cost about 130 ns a call here (70-80 % of a
/// training step); this inlined form is `2^k * 2^r` with a degree-7 polynomial for `2^r`,
/// relative error about 1e-6, plenty for probabilities whose sum is taken in f64.
/// `2^r` for r in [0, 1): a degree-7 polynomial.
#[inline(always)]
fn exp2_fraction(r: f64) -> f64 {
    // ln(2)^n / n!, n = 1..7 (written out: the first is ln 2 itself, to these digits).
    #[allow(clippy::approx_constant)]
    let two_to_the_r = 1.0
        + r * (0.693_147_180_559_945
            + r * (0.240_226_506_959_101
                + r * (0.055_504_108_664_822
                    + r * (0.009_618_129_107_628
                        + r * (0.001_333_355_814_643 + r * (1.540_353_039_338e-4 + r * 1.525_273_380_405e-5))))));
    two_to_the_r
}

#[inline(always)]
fn exp_or_zero(d: f64) -> f64 {
    let t = d * std::f64::consts::LOG2_E;
    // `floor` without libm (the baseline x86-64 target has no rounding instruction, and the
    // call cost as much as the polynomial), and without a branch, so a loop over many classes
    // vectorises: t is in [-87, 0] wherever the value is kept, and there the cast truncates
    // exactly. Elsewhere the value is garbage and the select below drops it.
    let truncated = t as i32;
    let k = f64::from(truncated) - if f64::from(truncated) > t { 1.0 } else { 0.0 };
    let value = f64::from_bits(((k as i64).wrapping_add(1023) as u64).wrapping_shl(52)) * exp2_fraction(t - k);
    // A NaN is kept, as `d < NEGLIGIBLE_EXPONENT` leaves it.
    if d < NEGLIGIBLE_EXPONENT {
        0.0
    } else {
        value
    }
}

/// Column j of an owned (column-major, contiguous) matrix as a slice: loops over it have no
/// bounds checks and vectorise, where indexing `m[(i, j)]` did neither.
pub(crate) fn column(m: &Mat<f32>, j: usize) -> &[f32] {
    m.col(j).try_as_col_major().expect("an owned matrix is column-major").as_slice()
}

/// Column j of an owned matrix as a mutable slice (see [`column`]).
pub(crate) fn column_mut(m: &mut Mat<f32>, j: usize) -> &mut [f32] {
    m.col_mut(j).try_as_col_major_mut().expect("an owned matrix is column-major").as_slice_mut()
}

fn add_bias_and_activate(z: &mut Mat<f32>, bias: &[f32], relu: bool) {
    for j in 0..z.ncols() {
        for (v, b) in column_mut(z, j).iter_mut().zip(bias) {
            let sum = *v + b;
            *v = if relu && sum < 0.0 { 0.0 } else { sum };
        }
    }
}

/// What a batch is trained against (see [`Network::loss_and_gradients_with`]).
#[derive(Debug, Clone, Copy)]
pub struct BatchTargets<'a> {
    /// The class of each sample, among the outputs before the regressed ones.
    pub labels: &'a [usize],
    /// Regression targets (R, batch) for the last R outputs, and the weight of their loss.
    pub regression: Option<(MatRef<'a, f32>, f32)>,
}

impl Network {
    /// Inputs of the first layer (0 without layers).
    pub fn inputs(&self) -> usize {
        self.layers.first().map(Linear::inputs).unwrap_or(0)
    }
    /// Outputs of the last layer (0 without layers).
    pub fn outputs(&self) -> usize {
        self.layers.last().map(Linear::outputs).unwrap_or(0)
    }
    /// A network with the given widths (`[in, hidden..., out]`).
    pub fn new(widths: &[usize], seed: u64) -> Self {
        let mut rng = training_rng(seed);
        Self { layers: widths.windows(2).map(|w| Linear::init(w[0], w[1], &mut rng)).collect() }
    }

    pub fn widths(&self) -> Vec<usize> {
        let mut w = vec![self.layers[0].inputs()];
        w.extend(self.layers.iter().map(Linear::outputs));
        w
    }

    pub fn parameter_count(&self) -> usize {
        self.layers.iter().map(|l| l.inputs() * l.outputs() + l.outputs()).sum()
    }

    /// Every layer's output for a batch `x` of shape (in, batch): hidden layers after ReLU,
    /// the last one the logits.
    pub fn forward_all(&self, x: MatRef<'_, f32>) -> Vec<Mat<f32>> {
        let mut outputs: Vec<Mat<f32>> = Vec::with_capacity(self.layers.len());
        for (l, layer) in self.layers.iter().enumerate() {
            let input = if l == 0 { x } else { outputs[l - 1].as_ref() };
            let mut z = Mat::<f32>::zeros(layer.outputs(), input.ncols());
            matmul(z.as_mut(), Accum::Replace, layer.weight.as_ref(), input, 1.0f32, Par::Seq);
            add_bias_and_activate(&mut z, &layer.bias, l + 1 < self.layers.len());
            outputs.push(z);
        }
        outputs
    }

    /// Logits (M, batch) of a batch (in, batch).
    pub fn forward(&self, x: MatRef<'_, f32>) -> Mat<f32> {
        self.forward_all(x).pop().expect("at least one layer")
    }

    /// Mean softmax cross-entropy of a batch against `labels`, and its gradients.
    pub fn loss_and_gradients(&self, x: MatRef<'_, f32>, labels: &[usize]) -> (f32, Gradients) {
        self.loss_and_gradients_with(x, &BatchTargets { labels, regression: None })
    }

    /// The loss of a batch and its gradients: softmax cross-entropy of the first outputs against
    /// `labels`, plus, with `regression` targets (R, batch) for the last R outputs, their mean
    /// squared error times its weight.
    pub fn loss_and_gradients_with(&self, x: MatRef<'_, f32>, targets: &BatchTargets<'_>) -> (f32, Gradients) {
        #[cfg(target_arch = "x86_64")]
        if crate::online::avx512() {
            // SAFETY: the CPU has both features (checked just above).
            return unsafe { self.loss_and_gradients_avx512(x, targets) };
        }
        self.loss_and_gradients_portable(x, targets)
    }

    /// [`loss_and_gradients_portable`](Self::loss_and_gradients_portable) compiled for
    /// AVX-512: the same IEEE operations in the same order (the same bits), the loops around
    /// the matrix products 16 lanes wide.
    ///
    /// # Safety
    /// The CPU must have AVX-512F and AVX-512DQ.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn loss_and_gradients_avx512(&self, x: MatRef<'_, f32>, targets: &BatchTargets<'_>) -> (f32, Gradients) {
        self.loss_and_gradients_portable(x, targets)
    }

    #[inline(always)]
    fn loss_and_gradients_portable(&self, x: MatRef<'_, f32>, targets: &BatchTargets<'_>) -> (f32, Gradients) {
        let labels = targets.labels;
        let outputs = self.forward_all(x);
        let batch = x.ncols();
        let logits = outputs.last().expect("layers");
        let regressed = targets.regression.map(|(t, _)| t.nrows()).unwrap_or(0);
        let classes = logits.nrows() - regressed;
        let mut delta = Mat::<f32>::zeros(logits.nrows(), batch);
        let mut loss = 0.0f64;
        let mut exps = vec![0.0f64; classes];
        for j in 0..batch {
            let column_logits = &column(logits, j)[..classes];
            let max = column_logits.iter().copied().fold(f32::MIN, f32::max);
            // The portable form: inlined here, it is compiled for AVX-512 with the rest.
            exps_portable(column_logits, max, &mut exps, |e| e);
            let sum: f64 = exps.iter().sum();
            for (i, (d, e)) in column_mut(&mut delta, j).iter_mut().zip(&exps).enumerate() {
                let p = e / sum;
                *d = ((p - if i == labels[j] { 1.0 } else { 0.0 }) / batch as f64) as f32;
            }
            loss -= ((column_logits[labels[j]] - max) as f64) - sum.ln();
        }
        if let Some((target, weight)) = targets.regression {
            let scale = f64::from(weight) / regressed.max(1) as f64;
            for j in 0..batch {
                for r in 0..regressed {
                    let error = f64::from(logits[(classes + r, j)]) - f64::from(target[(r, j)]);
                    loss += scale * error * error;
                    delta[(classes + r, j)] = (scale * 2.0 * error / batch as f64) as f32;
                }
            }
        }
        let mut weight = vec![Mat::<f32>::zeros(0, 0); self.layers.len()];
        let mut bias = vec![Vec::new(); self.layers.len()];
        for l in (0..self.layers.len()).rev() {
            let input = if l == 0 { x } else { outputs[l - 1].as_ref() };
            let mut dw = Mat::<f32>::zeros(self.layers[l].outputs(), self.layers[l].inputs());
            matmul(dw.as_mut(), Accum::Replace, delta.as_ref(), input.transpose(), 1.0f32, Par::Seq);
            let mut bias_gradient = vec![0.0f32; delta.nrows()];
            for j in 0..batch {
                for (g, d) in bias_gradient.iter_mut().zip(column(&delta, j)) {
                    *g += d;
                }
            }
            bias[l] = bias_gradient;
            weight[l] = dw;
            if l > 0 {
                let mut d_input = Mat::<f32>::zeros(self.layers[l].inputs(), batch);
                matmul(
                    d_input.as_mut(),
                    Accum::Replace,
                    self.layers[l].weight.as_ref().transpose(),
                    delta.as_ref(),
                    1.0f32,
                    Par::Seq,
                );
                // Through the ReLU of layer l-1: zero where its output was clamped.
                let activated = &outputs[l - 1];
                for j in 0..batch {
                    for (d, a) in column_mut(&mut d_input, j).iter_mut().zip(column(activated, j)) {
                        *d = if *a <= 0.0 { 0.0 } else { *d }; // a select, not a branch: it vectorises
                    }
                }
                delta = d_input;
            }
        }
        ((loss / batch as f64) as f32, Gradients { weight, bias })
    }

    /// Logits of one sample (the online path; no allocation beyond the two `scratch` buffers,
    /// reused between calls).
    pub fn forward_one(&self, x: &[f32], scratch: &mut (Vec<f32>, Vec<f32>)) -> Vec<f32> {
        self.forward_samples(x, 1, scratch)
    }

    /// Logits of `samples` inputs stored one after another in `x`, one sample's logits after
    /// another: bit for bit what [`forward_one`](Self::forward_one) gives each (see
    /// `online.rs`), several times faster per sample when a few are queued together.
    pub fn forward_samples(&self, x: &[f32], samples: usize, scratch: &mut (Vec<f32>, Vec<f32>)) -> Vec<f32> {
        let (a, b) = scratch;
        a.clear();
        a.extend_from_slice(x);
        for (l, layer) in self.layers.iter().enumerate() {
            crate::online::layer(layer.weight.as_ref(), &layer.bias, a, samples, l + 1 < self.layers.len(), b);
            std::mem::swap(a, b);
        }
        a.clone()
    }
}

/// Softmax of logits.
pub fn softmax(logits: &[f32]) -> Vec<f32> {
    let max = logits.iter().copied().fold(f32::MIN, f32::max);
    let mut exp = vec![0.0f32; logits.len()];
    exps_into(logits, max, &mut exp, |e| e as f32);
    let sum: f32 = exp.iter().sum();
    for v in &mut exp {
        *v /= sum;
    }
    exp
}

/// `convert(exp_or_zero(l - max))` of every logit `l`, into `out`. The same arithmetic on any
/// CPU (IEEE operations, in the same order); where AVX-512 is there, compiled for it, 8 lanes
/// wide with its 64-bit integer conversions: the softmax of hundreds of classes was a third of
/// a training step and a tenth of a prediction.
fn exps_into<T>(logits: &[f32], max: f32, out: &mut [T], convert: impl Fn(f64) -> T) {
    #[cfg(target_arch = "x86_64")]
    if crate::online::avx512() {
        // SAFETY: the CPU has both features (checked just above).
        unsafe { exps_avx512(logits, max, out, convert) };
        return;
    }
    exps_portable(logits, max, out, convert);
}

#[inline(always)]
fn exps_portable<T>(logits: &[f32], max: f32, out: &mut [T], convert: impl Fn(f64) -> T) {
    for (o, l) in out.iter_mut().zip(logits) {
        *o = convert(exp_or_zero((l - max) as f64));
    }
}

/// [`exps_portable`] compiled for AVX-512.
///
/// # Safety
/// The CPU must have AVX-512F and AVX-512DQ.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq")]
unsafe fn exps_avx512<T>(logits: &[f32], max: f32, out: &mut [T], convert: impl Fn(f64) -> T) {
    exps_portable(logits, max, out, convert);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_branch_free_exp_gives_the_bits_of_the_floor_based_form() {
        // The form before the branch went (libm's floor, an early return; the same polynomial).
        let reference = |d: f64| -> f64 {
            if d < NEGLIGIBLE_EXPONENT {
                return 0.0;
            }
            let t = d * std::f64::consts::LOG2_E;
            let k = t.floor();
            f64::from_bits(((k as i64 + 1023) as u64) << 52) * exp2_fraction(t - k)
        };
        let mut rng = training_rng(1);
        for i in 0..200_000 {
            let d = match i % 4 {
                0 => -(i as f64) * 3e-4,               // a dense sweep of [-60, 0]
                1 => -(i as f64) * 1.443e-3 / 4.0,     // near integer multiples of ln 2
                2 => rng.normal() * 30.0 - 30.0,       // both sides of the cut
                _ => -(rng.uniform(0.0, 1.0) * 1e-12), // just below 0
            };
            assert_eq!(exp_or_zero(d).to_bits(), reference(d).to_bits(), "d = {d}");
        }
        assert!(exp_or_zero(f64::NAN).is_nan());
        // The vector path gives the scalar bits.
        let logits: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.37).sin() * 40.0 - (i % 7) as f32).collect();
        let max = logits.iter().copied().fold(f32::MIN, f32::max);
        let (mut vector, mut scalar) = (vec![0.0f64; 1000], vec![0.0f64; 1000]);
        exps_into(&logits, max, &mut vector, |e| e);
        exps_portable(&logits, max, &mut scalar, |e| e);
        assert_eq!(
            vector.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            scalar.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(exp_or_zero(f64::NEG_INFINITY), 0.0);
    }

    #[test]
    fn the_inlined_exp_matches_libm_where_softmax_uses_it() {
        let mut worst = 0.0f64;
        for i in 0..=60_000 {
            let d = -(i as f64) * 1e-3;
            worst = worst.max((exp_or_zero(d) - d.exp()).abs() / d.exp());
        }
        assert!(worst < 2e-6, "relative error {worst}");
        assert_eq!(exp_or_zero(-61.0), 0.0);
        assert_eq!(exp_or_zero(0.0), 1.0);
    }

    fn batch(rng: &mut seeded::Rng, inputs: usize, n: usize) -> Mat<f32> {
        Mat::from_fn(inputs, n, |_, _| rng.normal() as f32)
    }

    #[test]
    fn backward_matches_finite_differences() {
        // f64-like accuracy from f32 needs a small net and a relative check.
        let net = Network::new(&[7, 6, 5, 5, 4, 3], 11);
        let mut rng = training_rng(5);
        let x = batch(&mut rng, 7, 4);
        let labels = [0, 2, 1, 2];
        let (_, grads) = net.loss_and_gradients(x.as_ref(), &labels);
        let eps = 1e-2f32;
        let mut checked = 0;
        for l in 0..net.layers.len() {
            for (i, j) in [(0, 0), (1, 2), (2, 1)] {
                if i >= net.layers[l].outputs() || j >= net.layers[l].inputs() {
                    continue;
                }
                let mut plus = net.clone();
                plus.layers[l].weight[(i, j)] += eps;
                let mut minus = net.clone();
                minus.layers[l].weight[(i, j)] -= eps;
                let numeric = (plus.loss_and_gradients(x.as_ref(), &labels).0
                    - minus.loss_and_gradients(x.as_ref(), &labels).0)
                    / (2.0 * eps);
                let analytic = grads.weight[l][(i, j)];
                assert!(
                    (numeric - analytic).abs() < 2e-3 + 0.05 * analytic.abs(),
                    "layer {l} w[{i},{j}]: {numeric} vs {analytic}"
                );
                checked += 1;
            }
            let mut plus = net.clone();
            plus.layers[l].bias[0] += eps;
            let mut minus = net.clone();
            minus.layers[l].bias[0] -= eps;
            let numeric = (plus.loss_and_gradients(x.as_ref(), &labels).0
                - minus.loss_and_gradients(x.as_ref(), &labels).0)
                / (2.0 * eps);
            assert!(
                (numeric - grads.bias[l][0]).abs() < 2e-3 + 0.05 * grads.bias[l][0].abs(),
                "layer {l} bias: {numeric} vs {}",
                grads.bias[l][0]
            );
        }
        assert!(checked >= 12);
    }

    #[test]
    fn the_joint_classification_and_regression_backward_matches_finite_differences() {
        // 3 classes and 2 regressed outputs.
        let net = Network::new(&[5, 6, 6, 5], 3);
        let mut rng = training_rng(9);
        let x = batch(&mut rng, 5, 4);
        let labels = [0, 2, 1, 2];
        let target = batch(&mut rng, 2, 4);
        let targets = BatchTargets { labels: &labels, regression: Some((target.as_ref(), 0.7)) };
        let (_, grads) = net.loss_and_gradients_with(x.as_ref(), &targets);
        let eps = 2e-3f32;
        let loss = |n: &Network| n.loss_and_gradients_with(x.as_ref(), &targets).0;
        let mut checked = 0;
        for l in 0..net.layers.len() {
            for i in 0..net.layers[l].outputs() {
                for j in [0, 1] {
                    let mut plus = net.clone();
                    plus.layers[l].weight[(i, j)] += eps;
                    let mut minus = net.clone();
                    minus.layers[l].weight[(i, j)] -= eps;
                    let numeric = (loss(&plus) - loss(&minus)) / (2.0 * eps);
                    let analytic = grads.weight[l][(i, j)];
                    assert!(
                        (numeric - analytic).abs() < 2e-3 + 0.05 * analytic.abs(),
                        "layer {l} w[{i},{j}]: {numeric} vs {analytic}"
                    );
                    checked += 1;
                }
            }
        }
        // The regressed rows of the last layer are checked too (rows 3 and 4).
        assert!(checked >= 2 * (6 + 6 + 5));
        // Without regression targets the loss is the plain cross-entropy, bit for bit.
        let plain = BatchTargets { labels: &labels, regression: None };
        let small = Network::new(&[5, 6, 3], 3);
        assert_eq!(
            small.loss_and_gradients_with(x.as_ref(), &plain).0,
            small.loss_and_gradients(x.as_ref(), &labels).0
        );
    }

    #[test]
    fn single_sample_path_equals_batch_path() {
        let net = Network::new(&[7, 32, 32, 32, 32, 10], 3);
        let mut rng = training_rng(9);
        let x = batch(&mut rng, 7, 3);
        let logits = net.forward(x.as_ref());
        let mut scratch = (Vec::new(), Vec::new());
        for j in 0..3 {
            let sample: Vec<f32> = (0..7).map(|i| x[(i, j)]).collect();
            let one = net.forward_one(&sample, &mut scratch);
            for i in 0..10 {
                assert!((one[i] - logits[(i, j)]).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn known_values_of_a_hand_built_layer() {
        // y = relu-free single layer: W = [[1, 2], [-1, 0.5]], b = [0.5, -1], x = [2, 1]
        let layer =
            Linear { weight: Mat::from_fn(2, 2, |i, j| [[1.0, 2.0], [-1.0, 0.5]][i][j]), bias: vec![0.5, -1.0] };
        let net = Network { layers: vec![layer] };
        let out = net.forward_one(&[2.0, 1.0], &mut (Vec::new(), Vec::new()));
        assert_eq!(out, vec![4.5, -2.5]);
        let p = softmax(&out);
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-6 && p[0] > 0.99);
    }
}

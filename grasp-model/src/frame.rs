//! One frame through an object's network.

use mpfnet::checkpoint::ObjectModel;

/// A network's answer to one input.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameOutput {
    pub probabilities: Vec<f32>,
}

impl FrameOutput {
    /// Classes by decreasing probability (ties keep class order).
    pub fn ranked(&self) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.probabilities.len()).collect();
        order.sort_by(|a, b| self.probabilities[*b].total_cmp(&self.probabilities[*a]));
        order
    }

    /// The most probable class (the first of equal ones, as in [`ranked`](Self::ranked)), without
    /// sorting them all.
    pub fn best(&self) -> Option<usize> {
        let mut best: Option<usize> = None;
        for (c, p) in self.probabilities.iter().enumerate() {
            if best.is_none_or(|b| *p > self.probabilities[b]) {
                best = Some(c);
            }
        }
        best
    }

    /// Whether every probability is finite.
    pub fn is_finite(&self) -> bool {
        self.probabilities.iter().all(|p| p.is_finite())
    }
}

/// The single-frame path: normalise, forward (the plain-loop `forward_one`), softmax. Holds
/// the scratch buffers so a node allocates nothing per sample but the output.
#[derive(Debug, Default)]
pub struct FramePredictor {
    scratch: (Vec<f32>, Vec<f32>),
}

impl FramePredictor {
    /// The logits of an encoded (not yet normalised) input.
    pub fn logits(&mut self, model: &ObjectModel, encoded: &[f32]) -> Vec<f32> {
        model.network.forward_one(&model.normalise(encoded), &mut self.scratch)
    }

    /// Class probabilities of an encoded input.
    pub fn predict(&mut self, model: &ObjectModel, encoded: &[f32]) -> FrameOutput {
        FrameOutput { probabilities: mpfnet::softmax(&self.logits(model, encoded)) }
    }

    /// The most probable class by logit (the same as by probability, without the softmax; the
    /// last of equal ones).
    pub fn best_class(&mut self, model: &ObjectModel, encoded: &[f32]) -> usize {
        let logits = self.logits(model, encoded);
        logits.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i).unwrap_or(0)
    }
}

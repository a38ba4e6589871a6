//! One frame through an object's network, and the answers a frame gets (the classes alone,
//! or the sequence head's with its regressed end pose).

use motion_field::FieldPose;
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

    /// The first `n` of [`ranked`](Self::ranked), without sorting them all (the online path
    /// needs the best and two runner-ups of hundreds of classes).
    pub fn leading(&self, n: usize) -> Vec<usize> {
        let p = &self.probabilities;
        let mut top: Vec<usize> = Vec::with_capacity(n + 1);
        for c in 0..p.len() {
            if top.len() == n && top.last().is_none_or(|&last| p[last].total_cmp(&p[c]).is_ge()) {
                continue; // not above the last kept: most classes stop here
            }
            // After every class at least as probable (ties keep class order, as the stable sort).
            let at = top.partition_point(|&t| p[t].total_cmp(&p[c]).is_ge());
            if at < n {
                top.insert(at, c);
                top.truncate(n);
            }
        }
        top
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

    /// Class probabilities of `samples` normalised inputs stored one after another: bit for bit
    /// [`predict`](Self::predict) on each, with the network run once for them all.
    pub fn predict_normalised(&mut self, model: &ObjectModel, normalised: &[f32], samples: usize) -> Vec<FrameOutput> {
        let logits = model.network.forward_samples(normalised, samples, &mut self.scratch);
        logits
            .chunks_exact(model.network.outputs().max(1))
            .map(|l| FrameOutput { probabilities: mpfnet::softmax(l) })
            .collect()
    }

    /// The most probable class by logit (the same as by probability, without the softmax; the
    /// last of equal ones).
    pub fn best_class(&mut self, model: &ObjectModel, encoded: &[f32]) -> usize {
        let logits = self.logits(model, encoded);
        logits.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i).unwrap_or(0)
    }
}

/// One frame's answer of the sequence head.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceOutput {
    /// The present pose the answer was made at.
    pub now: FieldPose,
    pub frame: FrameOutput,
    pub wrist: Option<FieldPose>,
    /// Estimated time to contact (s, never negative), when finite.
    pub time_to_contact_s: Option<f64>,
    /// What the regressed end pose leaves to go (m, pose metric: 0.1 m per radian).
    pub to_go_m: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_leading_classes_are_the_first_of_the_ranking_ties_and_nans_included() {
        let mut rng = seeded::Rng::from_state(3);
        for round in 0..200 {
            let classes = 1 + round % 40;
            // Few distinct values, so ties are common; now and then a NaN of either sign.
            let probabilities = (0..classes)
                .map(|_| match rng.uniform(0.0, 12.0) as u32 {
                    0 => f32::NAN,
                    1 => -f32::NAN,
                    v => v as f32 / 10.0,
                })
                .collect();
            let frame = FrameOutput { probabilities };
            for n in [0, 1, 3, classes, classes + 2] {
                let ranked = frame.ranked();
                assert_eq!(frame.leading(n), ranked[..n.min(classes)], "{:?}, n = {n}", frame.probabilities);
            }
        }
    }
}

//! The mpfnet-infer node: every hand-in-object sample through its object's network.
//!
//! It publishes the best class (pre-shape, cluster, wrist pose in the object frame,
//! probability) and the two runner-ups. A sample that is not VALID (untracked, stale, rejected)
//! or whose pose is NaN or non-unit, or whose object has no network in the model, gives a
//! prediction without the VALID flag: never a prediction made from bad input.

use bus_types::{flags, GraspCandidate, GraspPrediction, HandInObject, Pose, TopicType, MAX_RUNNER_UPS};
use mpfnet::checkpoint::{InputKind, ModelFile};
use pipeline_spec::{validate_config_as, NodeKindDescriptor, NodeRole, PortDescriptor};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// `[nodes.<id>.config]` of an mpfnet-infer node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The model file (`mpf train` writes one; relative to where `mpf run` was started).
    #[serde(default = "default_model")]
    pub model: PathBuf,
}

fn default_model() -> PathBuf {
    PathBuf::from("models/mpfnet-7d-k100.safetensors")
}

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "mpfnet-infer",
    binary: "mpf-mpfnet-infer",
    role: NodeRole::Transform,
    summary: "grasp predictions from hand-in-object poses with an MPFNet model file",
    inputs: &[PortDescriptor { name: "hand", ty: TopicType::HandInObject, required: true }],
    accepts_any_input: false,
    outputs: &[PortDescriptor { name: "prediction", ty: TopicType::GraspPrediction, required: false }],
    validate_config: validate_config_as::<Config>,
};

/// Counts of samples that got no prediction, and why.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct InferStats {
    pub samples: u64,
    pub predicted: u64,
    pub invalid_input: u64,
    pub unknown_object: u64,
    /// Outputs that were not finite (a network that overflows on this input): never VALID.
    pub bad_output: u64,
}

/// The node's logic: a loaded model and a scratch buffer.
pub struct GraspPredictor {
    model: ModelFile,
    scratch: (Vec<f32>, Vec<f32>),
    pub stats: InferStats,
}

impl GraspPredictor {
    pub fn new(model: ModelFile) -> Self {
        Self { model, scratch: (Vec::new(), Vec::new()), stats: InferStats::default() }
    }

    /// The model in use.
    pub fn model(&self) -> &ModelFile {
        &self.model
    }

    /// The prediction for one sample (its trace copied).
    pub fn predict(&mut self, hand: &HandInObject) -> GraspPrediction {
        self.stats.samples += 1;
        let mut out = GraspPrediction {
            trace: hand.trace,
            object_id: hand.object_id,
            flags: hand.flags & !flags::VALID,
            ..Default::default()
        };
        if hand.flags & flags::VALID == 0
            || hand.flags & (flags::STALE | flags::REJECTED_INPUT) != 0
            || hand.pose.validate().is_err()
        {
            if hand.pose.validate().is_err() {
                out.flags |= flags::REJECTED_INPUT;
            }
            self.stats.invalid_input += 1;
            return out;
        }
        let Some(object) = self.model.object(hand.object_id) else {
            self.stats.unknown_object += 1;
            return out;
        };
        let [qx, qy, qz, qw] = hand.pose.rotation_xyzw;
        let sign = if qw < 0.0 { -1.0 } else { 1.0 };
        let [tx, ty, tz] = hand.pose.translation;
        let raw: Vec<f32> = match self.model.input {
            InputKind::SevenD => vec![
                (sign * qx) as f32,
                (sign * qy) as f32,
                (sign * qz) as f32,
                (sign * qw) as f32,
                tx as f32,
                ty as f32,
                tz as f32,
            ],
            InputKind::ThreeD => vec![tx as f32, ty as f32, tz as f32],
        };
        let logits = object.network.forward_one(&object.normalise(&raw), &mut self.scratch);
        let probabilities = mpfnet::softmax(&logits);
        let mut order: Vec<usize> = (0..probabilities.len()).collect();
        order.sort_by(|a, b| probabilities[*b].total_cmp(&probabilities[*a]));
        let candidate = |class: usize| {
            let t = object.class_translation[class];
            let r = object.class_rotation[class];
            GraspCandidate {
                preshape: object.class_preshape[class],
                cluster: class as u32,
                probability: probabilities[class],
                reserved: 0,
                wrist_pose: Pose { translation: t.map(f64::from), rotation_xyzw: r.map(f64::from) },
            }
        };
        out.best = candidate(order[0]);
        for (slot, class) in out.runner_ups.iter_mut().zip(order.iter().skip(1).take(MAX_RUNNER_UPS)) {
            *slot = candidate(*class);
        }
        // The last check before a controller may act on it: every number sent is finite.
        let candidates = std::iter::once(&out.best).chain(&out.runner_ups);
        if probabilities.iter().any(|p| !p.is_finite())
            || candidates.clone().any(|c| !c.probability.is_finite() || c.wrist_pose.validate().is_err())
        {
            if self.stats.bad_output == 0 {
                tracing::warn!(object = hand.object_id, "the network gave a non-finite output; sent without VALID");
            }
            self.stats.bad_output += 1;
            return out;
        }
        out.flags |= flags::VALID;
        self.stats.predicted += 1;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::TraceHeader;
    use mpfnet::checkpoint::ObjectModel;
    use mpfnet::{Network, TrainConfig};

    fn model() -> ModelFile {
        let object = ObjectModel {
            object_id: 4,
            object_name: "x".into(),
            network: Network::new(&[7, 8, 8, 8, 8, 3], 1),
            input_mean: vec![0.0; 7],
            input_std: vec![1.0; 7],
            class_preshape: vec![0, 1, 1],
            class_cluster: vec![0, 0, 1],
            class_translation: vec![[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]],
            class_rotation: vec![[0.0, 0.0, 0.0, 1.0]; 3],
        };
        ModelFile {
            input: InputKind::SevenD,
            k: 2,
            preshapes: vec!["power".into(), "pinch".into()],
            objects: vec![object],
            train_config: TrainConfig::default(),
            dataset_hash: String::new(),
            notes: Default::default(),
        }
    }

    fn hand(flags: u32) -> HandInObject {
        HandInObject {
            trace: TraceHeader::new(9, 1),
            object_id: 4,
            flags,
            object_pose_age_ns: 0,
            pose: Pose { translation: [0.1, 0.2, 0.3], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] },
        }
    }

    #[test]
    fn predicts_best_and_runner_ups_in_probability_order() {
        let mut predictor = GraspPredictor::new(model());
        let p = predictor.predict(&hand(flags::VALID));
        assert_eq!(p.flags & flags::VALID, flags::VALID);
        assert_eq!(p.trace.origin_seq, 9);
        let probs = [p.best.probability, p.runner_ups[0].probability, p.runner_ups[1].probability];
        assert!(probs[0] >= probs[1] && probs[1] >= probs[2]);
        assert!((probs.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        let classes = [p.best.cluster, p.runner_ups[0].cluster, p.runner_ups[1].cluster];
        let mut sorted = classes;
        sorted.sort();
        assert_eq!(sorted, [0, 1, 2]);
    }

    #[test]
    fn bad_input_never_becomes_a_valid_prediction() {
        let mut predictor = GraspPredictor::new(model());
        assert_eq!(predictor.predict(&hand(0)).flags & flags::VALID, 0, "untracked");
        assert_eq!(predictor.predict(&hand(flags::VALID | flags::STALE)).flags & flags::VALID, 0, "stale");
        let mut nan = hand(flags::VALID);
        nan.pose.translation[1] = f64::NAN;
        let p = predictor.predict(&nan);
        assert_eq!(p.flags & flags::VALID, 0);
        assert_ne!(p.flags & flags::REJECTED_INPUT, 0);
        let mut non_unit = hand(flags::VALID);
        non_unit.pose.rotation_xyzw = [0.0, 0.0, 0.0, 1.5];
        assert_eq!(predictor.predict(&non_unit).flags & flags::VALID, 0);
        let mut other = hand(flags::VALID);
        other.object_id = 7;
        assert_eq!(predictor.predict(&other).flags & flags::VALID, 0, "no network for that object");
        assert_eq!(
            predictor.stats,
            InferStats { samples: 5, predicted: 0, invalid_input: 4, unknown_object: 1, bad_output: 0 }
        );
    }

    #[test]
    fn a_non_finite_output_is_never_valid() {
        // A model held in memory can still overflow (load refuses NaN weights, not huge ones).
        let mut m = model();
        for layer in &mut m.objects[0].network.layers {
            layer.weight.fill(1e30);
        }
        let mut predictor = GraspPredictor::new(m);
        let mut huge = hand(flags::VALID);
        huge.pose.translation = [1e30, 1e30, 1e30];
        let p = predictor.predict(&huge);
        assert_eq!(p.flags & flags::VALID, 0, "{p:?}");
        assert_eq!(predictor.stats.bad_output, 1);
    }
}

//! The sequence head's regressed end pose, used twice: as evidence over the classes (a class
//! whose centroid lies near the regressed pose is likelier) and, blended with the chosen
//! class's centroid and the present hand pose, as the wrist pose answered. Each of the three is
//! an estimate of the end pose with its own expected error: the regression's grows with what is
//! still to go (on held-out reaches about 0.42 of it at every stage: 6.4 cm with 15 cm to go,
//! 0.9 cm with 2 cm); a class centroid is off by the spacing of the training grasps whatever the
//! stage; the present pose is off by exactly what is still to go. Early in a reach the centroid
//! leads and the network's classes decide; nearer the object the regression leads, and the
//! class whose centroid it reaches; at contact the hand itself.

use crate::frame::SequenceOutput;
use motion_field::{FieldPose, PoseMetric};
use mpfnet::checkpoint::ObjectModel;
use nalgebra::{Vector3, Vector4};
use serde::{Deserialize, Serialize};

/// How much the regressed end pose is trusted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EndPoseConfig {
    /// Expected error of the regressed end pose, as a share of the distance still to go (pose
    /// metric: metres, with 0.1 m per radian).
    pub relative_error: f64,
    /// Its floor (m): the regression is never taken as exact.
    pub error_floor_m: f64,
    /// Expected error of a class centroid (m, same metric).
    pub centroid_error_m: f64,
    /// Floor (m) of the present pose's expected error (the distance still to go).
    pub present_floor_m: f64,
}

impl Default for EndPoseConfig {
    fn default() -> Self {
        Self { relative_error: 0.45, error_floor_m: 0.005, centroid_error_m: 0.03, present_floor_m: 0.001 }
    }
}

/// Probabilities below this count as this in the weighing (a class the network rules out
/// keeps a finite log), and its logarithm, taken once.
const PROBABILITY_FLOOR: f64 = 1e-30;
const LOG_PROBABILITY_FLOOR: f64 = -69.077_552_789_821_37;

/// A class centroid of `object` as a pose.
pub fn centroid(object: &ObjectModel, class: usize) -> FieldPose {
    FieldPose {
        translation: object.class_translation[class].map(f64::from),
        rotation_xyzw: object.class_rotation[class].map(f64::from),
    }
}

impl EndPoseConfig {
    /// Expected error (m, pose metric) of an end pose regressed with `to_go_m` still to go.
    pub fn expected_error_m(&self, to_go_m: f64) -> f64 {
        self.error_floor_m + self.relative_error * to_go_m
    }

    /// Reweighs the network's class probabilities by how near each class centroid is to the
    /// regressed end pose (a Gaussian of the expected error), in log space so that no weight
    /// underflows; unchanged without an end pose.
    pub fn weigh_classes(&self, object: &ObjectModel, output: &mut SequenceOutput) {
        let (Some(end), Some(to_go)) = (output.wrist, output.to_go_m) else { return };
        let sigma = self.expected_error_m(to_go);
        let weight = PoseMetric::default().rotation_weight;
        // `PoseMetric::distance` written out (class rotations are unit, checked at load): this
        // runs over every class for every sample.
        let Some(q) = Vector4::from(end.rotation_xyzw).try_normalize(1e-12) else { return };
        let t = Vector3::from(end.translation);
        let mut weights: Vec<f64> = (0..output.frame.probabilities.len())
            .map(|c| {
                let dt2 = (Vector3::from(object.class_translation[c].map(f64::from)) - t).norm_squared();
                let dot = Vector4::from(object.class_rotation[c].map(f64::from)).dot(&q).abs().min(1.0);
                let angle = 2.0 * dot.acos();
                let d2 = dt2 + (weight * angle).powi(2);
                let p = f64::from(output.frame.probabilities[c]);
                let log_p = if p > PROBABILITY_FLOOR { p.ln() } else { LOG_PROBABILITY_FLOOR };
                log_p - d2 / (2.0 * sigma * sigma)
            })
            .collect();
        let top = weights.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !top.is_finite() {
            return;
        }
        for w in &mut weights {
            // The log weight becomes the weight (`exp` is exactly 0 below -745.2: skipped).
            let d = *w - top;
            *w = if d < -746.0 { 0.0 } else { d.exp() };
        }
        let total: f64 = weights.iter().sum();
        for (p, w) in output.frame.probabilities.iter_mut().zip(&weights) {
            *p = (w / total) as f32;
        }
    }

    /// The wrist pose answered: `centroid` (if any), the regressed end pose and the present
    /// pose, each weighted by the inverse of its expected squared error. Rotations are averaged
    /// as sign-aligned, normalised quaternions (they lie within a fraction of a turn).
    pub fn blend(&self, centroid: Option<&FieldPose>, output: &SequenceOutput) -> Option<FieldPose> {
        let (end, to_go) = (output.wrist?, output.to_go_m?);
        let mut estimates = vec![(end, self.expected_error_m(to_go)), (output.now, self.present_floor_m + to_go)];
        if let Some(c) = centroid {
            estimates.push((*c, self.centroid_error_m));
        }
        let weights: Vec<f64> = estimates.iter().map(|(_, sigma)| 1.0 / (sigma * sigma)).collect();
        let total: f64 = weights.iter().sum();
        let (mut translation, mut rotation) = (Vector3::zeros(), Vector4::zeros());
        let reference = Vector4::from(end.rotation_xyzw);
        for ((pose, _), w) in estimates.iter().zip(&weights) {
            translation += Vector3::from(pose.translation) * (w / total);
            let q = Vector4::from(pose.rotation_xyzw);
            rotation += q * (w / total) * if q.dot(&reference) < 0.0 { -1.0 } else { 1.0 };
        }
        let rotation = rotation.try_normalize(1e-9)?;
        Some(FieldPose { translation: translation.into(), rotation_xyzw: rotation.into() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::FrameOutput;
    use mpfnet::Network;

    fn object() -> ObjectModel {
        ObjectModel {
            object_id: 1,
            object_name: "x".into(),
            network: Network::new(&[7, 4, 3], 1),
            input_mean: vec![0.0; 7],
            input_std: vec![1.0; 7],
            class_preshape: vec![0, 1, 1],
            class_cluster: vec![0, 0, 1],
            class_translation: vec![[0.0, 0.0, 0.1], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]],
            class_rotation: vec![[0.0, 0.0, 0.0, 1.0]; 3],
            sequence: None,
        }
    }

    fn output(end: [f64; 3], to_go_m: f64) -> SequenceOutput {
        let now = FieldPose { translation: [end[0] + to_go_m, end[1], end[2]], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
        SequenceOutput {
            now,
            frame: FrameOutput { probabilities: vec![0.6, 0.3, 0.1] },
            wrist: Some(FieldPose { translation: end, rotation_xyzw: [0.0, 0.0, 0.0, 1.0] }),
            time_to_contact_s: Some(0.1),
            to_go_m: Some(to_go_m),
        }
    }

    #[test]
    fn the_floor_s_logarithm_is_the_one_libm_gives() {
        assert_eq!(LOG_PROBABILITY_FLOOR.to_bits(), PROBABILITY_FLOOR.ln().to_bits());
    }

    #[test]
    fn near_the_object_the_regressed_pose_decides_the_class_far_from_it_the_network() {
        let config = EndPoseConfig::default();
        // The regression lands on class 2's centroid with 1 cm to go: class 2 wins.
        let mut near = output([0.0, 0.1, 0.0], 0.01);
        config.weigh_classes(&object(), &mut near);
        assert!(near.frame.probabilities[2] > 0.99, "{:?}", near.frame.probabilities);
        // With 1 m to go the Gaussian is broad: the network's order stands.
        let mut far = output([0.0, 0.1, 0.0], 1.0);
        config.weigh_classes(&object(), &mut far);
        let p = &far.frame.probabilities;
        assert!(p[0] > p[1] && p[1] > p[2] * 0.9, "{p:?}");
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn the_blend_moves_from_the_centroid_to_the_regression_as_the_hand_closes_in() {
        let config = EndPoseConfig::default();
        let c = centroid(&object(), 0); // (0, 0, 0.1)
        let x = |o: &SequenceOutput| config.blend(Some(&c), o).unwrap().translation[0];
        // The regression says (0.1, 0, 0), the hand is `to go` beyond it: far away the centroid
        // leads, near the object the regression and the hand.
        let far = x(&output([0.1, 0.0, 0.0], 0.3));
        let near = x(&output([0.1, 0.0, 0.0], 0.005));
        assert!(far < 0.03 && (0.1..0.105).contains(&near), "far {far}, near {near}");
        // At contact the hand itself.
        let at = x(&output([0.1, 0.0, 0.0], 0.0001));
        assert!((at - 0.1).abs() < 2e-4, "{at}");
        // Without a centroid: the regression and the present pose only.
        let alone = config.blend(None, &output([0.1, 0.0, 0.0], 0.3)).unwrap().translation[0];
        assert!((0.1..0.2).contains(&alone), "nearer the regression than the hand (0.4): {alone}");
    }
}

//! The frame-transformer node: from a mocap frame, the hand's pose in the object's frame,
//! `T_obj_hand = inv(T_world_obj) * T_world_hand`.
//!
//! One output sample per input frame, always, so downstream sequence numbers stay gap-free:
//! a frame in which either body is untracked, or carries a NaN or non-unit quaternion, gives a
//! sample without the VALID flag (and REJECTED_INPUT for bad numbers), never an invented pose.

use bus_types::{flags, HandInObject, MocapFrame, ObjectPoseEstimate, Pose, TopicType, TrialAnnotation};
use pipeline_spec::{validate_config_as, NodeKindDescriptor, NodeRole, PortDescriptor};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// `[nodes.<id>.config]` of a frame-transformer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Name of the hand's rigid body in the mocap frame (default `hand`).
    #[serde(default = "default_hand_body")]
    pub hand_body: String,
    /// Name of the object's rigid body (default `object`).
    #[serde(default = "default_object_body")]
    pub object_body: String,
    /// Catalogue index of the object, written into every output (default 0) until a trial
    /// annotation (optional `trials` input) names the object of the current trial.
    #[serde(default)]
    pub object_id: u32,
    /// With the `object` input wired (an estimator's poses): the oldest object pose (ms) a
    /// hand sample may be joined with; older gives a STALE sample, not a silently wrong one.
    #[serde(default = "default_max_age")]
    pub max_object_age_ms: f64,
}

fn default_max_age() -> f64 {
    100.0
}

fn default_hand_body() -> String {
    "hand".into()
}
fn default_object_body() -> String {
    "object".into()
}

impl Default for Config {
    fn default() -> Self {
        Self {
            hand_body: default_hand_body(),
            object_body: default_object_body(),
            object_id: 0,
            max_object_age_ms: default_max_age(),
        }
    }
}

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "frame-transformer",
    binary: "mpf-frame-transformer",
    role: NodeRole::Transform,
    summary: "hand pose in the object frame from mocap frames",
    inputs: &[
        PortDescriptor { name: "mocap", ty: TopicType::MocapFrame, required: true },
        PortDescriptor { name: "trials", ty: TopicType::TrialAnnotation, required: false },
        PortDescriptor { name: "object", ty: TopicType::ObjectPoseEstimate, required: false },
    ],
    accepts_any_input: false,
    outputs: &[PortDescriptor { name: "hand_in_object", ty: TopicType::HandInObject, required: false }],
    validate_config: validate_config_as::<Config>,
};

/// Counts of what the transformer could not use, for its exit log.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct TransformStats {
    pub frames: u64,
    pub untracked: u64,
    pub rejected: u64,
}

/// The node's logic, free of any bus.
#[derive(Debug)]
pub struct FrameTransformer {
    config: Config,
    /// The object of the current trial, from the latest annotation.
    current_object: Option<u32>,
    /// Estimated object poses (when joined with an estimator), oldest first.
    estimates: Option<VecDeque<ObjectPoseEstimate>>,
    pub stats: TransformStats,
}

impl FrameTransformer {
    pub fn new(config: Config) -> Self {
        Self { config, current_object: None, estimates: None, stats: TransformStats::default() }
    }

    /// Take the object pose from an estimator's stream instead of the mocap frame.
    pub fn use_estimates(&mut self) {
        self.estimates = Some(VecDeque::new());
    }

    /// An estimated object pose arrived (capture-time ordered).
    pub fn on_estimate(&mut self, estimate: &ObjectPoseEstimate) {
        if let Some(buffer) = &mut self.estimates {
            buffer.push_back(*estimate);
            while buffer.len() > 64 {
                buffer.pop_front();
            }
        }
    }

    /// The latest valid estimate captured no later than `capture_ns`.
    fn estimate_at(&self, capture_ns: u64) -> Option<&ObjectPoseEstimate> {
        self.estimates.as_ref()?.iter().rev().find(|e| e.trace.capture_ns <= capture_ns && e.flags & flags::VALID != 0)
    }

    /// A trial started: its object is the one the following frames are expressed in.
    pub fn on_trial(&mut self, trial: &TrialAnnotation) {
        self.current_object = Some(trial.object_id);
    }

    /// The hand-in-object sample for one frame (its trace copied from the frame).
    pub fn on_frame(&mut self, frame: &MocapFrame) -> HandInObject {
        self.stats.frames += 1;
        let object_id = self.current_object.unwrap_or(self.config.object_id);
        let mut out = HandInObject { trace: frame.trace, object_id, ..Default::default() };
        let by_name = |name: &str| frame.bodies().iter().find(|b| b.name.as_string() == name);
        let Some(hand) = by_name(&self.config.hand_body).filter(|h| h.is_valid()) else {
            self.stats.untracked += 1;
            return out;
        };
        let object_pose = if self.estimates.is_some() {
            let Some(estimate) = self.estimate_at(frame.trace.capture_ns) else {
                out.flags = flags::STALE;
                out.object_pose_age_ns = u64::MAX;
                return out;
            };
            out.object_pose_age_ns = frame.trace.capture_ns - estimate.trace.capture_ns;
            estimate.pose
        } else {
            match by_name(&self.config.object_body).filter(|o| o.is_valid()) {
                Some(object) => object.pose,
                None => {
                    self.stats.untracked += 1;
                    return out;
                }
            }
        };
        let stale = out.object_pose_age_ns as f64 > self.config.max_object_age_ms * 1e6;
        match (hand.pose.to_isometry(), object_pose.to_isometry()) {
            (Ok(world_hand), Ok(world_object)) => {
                out.pose = Pose::from_isometry(&(world_object.inverse() * world_hand));
                out.flags = if stale { flags::STALE } else { flags::VALID };
            }
            _ => {
                self.stats.rejected += 1;
                out.flags = flags::REJECTED_INPUT;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{FixedName, RigidBody, TraceHeader};
    use nalgebra::{Isometry3, Vector3};

    fn frame_with(hand: Pose, object: Pose) -> MocapFrame {
        let mut frame =
            MocapFrame { trace: TraceHeader::new(5, 77), frame_number: 5, n_bodies: 2, ..Default::default() };
        frame.bodies[0] =
            RigidBody { id: 1, flags: flags::VALID, name: FixedName::new("hand"), pose: hand, ..Default::default() };
        frame.bodies[1] = RigidBody {
            id: 2,
            flags: flags::VALID,
            name: FixedName::new("object"),
            pose: object,
            ..Default::default()
        };
        frame
    }

    #[test]
    fn hand_in_object_is_inverse_object_times_hand() {
        let world_object = Isometry3::new(Vector3::new(0.5, 0.2, 0.0), Vector3::new(0.0, 0.0, 1.2));
        let world_hand = Isometry3::new(Vector3::new(0.3, 0.1, 0.2), Vector3::new(0.3, -0.2, 0.4));
        let mut transformer = FrameTransformer::new(Config::default());
        let out =
            transformer.on_frame(&frame_with(Pose::from_isometry(&world_hand), Pose::from_isometry(&world_object)));
        assert_eq!(out.flags, flags::VALID);
        assert_eq!(out.trace.origin_seq, 5);
        let object_hand = out.pose.to_isometry().unwrap();
        // Composing back gives the hand in the world.
        let recomposed = world_object * object_hand;
        assert!((recomposed.translation.vector - world_hand.translation.vector).norm() < 1e-12);
        assert!(recomposed.rotation.angle_to(&world_hand.rotation) < 1e-12);
        // The object's own position maps to the origin of the object frame.
        let at_object = FrameTransformer::new(Config::default())
            .on_frame(&frame_with(Pose::from_isometry(&world_object), Pose::from_isometry(&world_object)));
        assert!(at_object.pose.translation.iter().all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn untracked_or_bad_bodies_are_flagged_not_invented() {
        let mut transformer = FrameTransformer::new(Config::default());
        let mut frame = frame_with(Pose::IDENTITY, Pose::IDENTITY);
        frame.bodies[1].flags = 0;
        let out = transformer.on_frame(&frame);
        assert_eq!(out.flags & flags::VALID, 0);

        let mut frame = frame_with(Pose::IDENTITY, Pose::IDENTITY);
        frame.bodies[0].pose.rotation_xyzw = [0.0, 0.0, 0.0, 2.0];
        let out = transformer.on_frame(&frame);
        assert_eq!(out.flags, flags::REJECTED_INPUT);

        let mut frame = frame_with(Pose::IDENTITY, Pose::IDENTITY);
        frame.bodies[0].pose.translation[2] = f64::NAN;
        assert_eq!(transformer.on_frame(&frame).flags, flags::REJECTED_INPUT);
        assert_eq!(transformer.stats, TransformStats { frames: 3, untracked: 1, rejected: 2 });
    }

    #[test]
    fn trial_annotations_name_the_object() {
        let mut transformer = FrameTransformer::new(Config { object_id: 3, ..Config::default() });
        let frame = frame_with(Pose::IDENTITY, Pose::IDENTITY);
        assert_eq!(transformer.on_frame(&frame).object_id, 3);
        transformer.on_trial(&TrialAnnotation { object_id: 13, ..Default::default() });
        assert_eq!(transformer.on_frame(&frame).object_id, 13);
    }

    #[test]
    fn joined_estimates_are_used_until_they_are_too_old() {
        let mut transformer = FrameTransformer::new(Config::default());
        transformer.use_estimates();
        let mut frame = frame_with(Pose::IDENTITY, Pose::IDENTITY);
        frame.trace.capture_ns = 1_000_000_000;
        assert_eq!(transformer.on_frame(&frame).flags, flags::STALE, "no estimate yet");
        let estimate = |capture_ns: u64| ObjectPoseEstimate {
            trace: bus_types::TraceHeader::new(0, capture_ns),
            object_id: 0,
            flags: flags::VALID,
            pose: Pose { translation: [0.5, 0.0, 0.0], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] },
        };
        transformer.on_estimate(&estimate(960_000_000));
        transformer.on_estimate(&estimate(1_100_000_000)); // newer than the hand sample: not used
        let out = transformer.on_frame(&frame);
        assert_eq!(out.flags, flags::VALID);
        assert_eq!(out.object_pose_age_ns, 40_000_000);
        assert!((out.pose.translation[0] + 0.5).abs() < 1e-12, "in the estimated object's frame");
        frame.trace.capture_ns = 1_090_000_000; // 130 ms after the usable estimate
        let out = transformer.on_frame(&frame);
        assert_eq!(out.flags, flags::STALE, "too old: flagged, not silently wrong");
    }

    #[test]
    fn config_rejects_unknown_fields() {
        let value: toml::Value = toml::from_str("hand_bdy = \"x\"").unwrap();
        let issue = (DESCRIPTOR.validate_config)(&value).unwrap_err();
        assert_eq!(issue.path, vec!["hand_bdy".to_string()]);
    }
}

//! The wrist-controller node: an example of an extra subscriber the graph did not plan for
//! (attach it to a running pipeline with `mpf attach`). It turns each confident prediction into
//! a wrist target relative to the current hand pose — pronation/supination about the fingers'
//! axis (hand z), flexion/extension about the thumb axis (hand y) — and a pre-shape command,
//! at most `rate_hz` commands per second of capture time.
//!
//! By default it acts on commits only (`act_on = "commit"`): the pre-shape the commit rule
//! committed to over the reach so far, with the fused wrist pose, never a single frame's
//! flicker. `act_on = "frame"` acts on each confident frame, as before. A prediction is joined
//! only with a hand sample of the same object captured within `max_hand_age_ms` of it.

use bus_types::{ControllerCommand, GraspPrediction, HandInObject, Pose, ReachFlags, SampleFlags};
use pipeline_spec::{In, NodeKindDescriptor, NodeRole, Out};
use serde::{Deserialize, Serialize};

/// `[nodes.<id>.config]` of a wrist-controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Most commands per second (capture time).
    pub rate_hz: f64,
    /// Predictions less probable than this are not acted on (`act_on = "frame"`).
    pub min_probability: f32,
    /// `commit` (act on the committed pre-shape and the fused wrist pose) or `frame`.
    pub act_on: ActOn,
    /// The oldest hand sample (ms, capture time) a prediction may be joined with.
    pub max_hand_age_ms: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self { rate_hz: 50.0, min_probability: 0.3, act_on: ActOn::Commit, max_hand_age_ms: 50.0 }
    }
}

/// What the controller acts on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActOn {
    #[default]
    Commit,
    Frame,
}

impl pipeline_spec::CheckRanges for Config {
    fn check_ranges(&self) -> Result<(), pipeline_spec::ConfigIssue> {
        use pipeline_spec::check_range;
        check_range("rate_hz", self.rate_hz, 1e-3, 10_000.0)?;
        check_range("min_probability", f64::from(self.min_probability), 0.0, 1.0)?;
        check_range("max_hand_age_ms", self.max_hand_age_ms, 0.0, 10_000.0)
    }
}

/// The ports, declared once: the descriptor lists them and `main` opens them.
pub const PREDICTION: In<GraspPrediction> = In::new("prediction");
pub const HAND: In<HandInObject> = In::new("hand");
pub const COMMAND: Out<ControllerCommand> = Out::new("command");

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "wrist-controller",
    binary: "mpf-wrist-controller",
    role: NodeRole::Sink,
    summary: "predictions -> rate-limited wrist target (pronation, flexion) and pre-shape commands",
    inputs: &[PREDICTION.descriptor(), HAND.descriptor()],
    accepts_any_input: false,
    outputs: &[COMMAND.descriptor()],
    validate_config: pipeline_spec::validate_checked_config_as::<Config>,
};

/// The controller's logic.
pub struct WristController {
    config: Config,
    hand: Option<HandInObject>,
    last_command_ns: Option<u64>,
}

impl WristController {
    pub fn new(config: Config) -> Self {
        Self { config, hand: None, last_command_ns: None }
    }

    /// The latest hand pose in the object frame.
    pub fn on_hand(&mut self, hand: &HandInObject) {
        if hand.flags.contains(SampleFlags::VALID) {
            self.hand = Some(*hand);
        }
    }

    /// A command for this prediction, if it is valid, committed (or confident, acting on
    /// frames), joined with a hand sample of its object, and the rate allows one.
    pub fn on_prediction(&mut self, prediction: &GraspPrediction) -> Option<ControllerCommand> {
        if !prediction.flags.contains(SampleFlags::VALID) {
            return None;
        }
        let reach = &prediction.reach;
        let (preshape, wrist_pose) = match self.config.act_on {
            ActOn::Commit if reach.flags.contains(ReachFlags::COMMITTED) => {
                (reach.committed_preshape, reach.wrist_pose)
            }
            ActOn::Commit => return None,
            ActOn::Frame if prediction.best.probability >= self.config.min_probability => {
                (prediction.best.preshape, prediction.best.wrist_pose)
            }
            ActOn::Frame => return None,
        };
        let now = prediction.trace.capture_ns;
        // Never the hand of another object, nor a pose far from the prediction's moment.
        let hand = self.hand.filter(|h| {
            h.object_id == prediction.object_id
                && (now.abs_diff(h.trace.capture_ns) as f64) <= self.config.max_hand_age_ms * 1e6
        })?;
        let period = (1e9 / self.config.rate_hz.max(1e-3)) as u64;
        if self.last_command_ns.is_some_and(|last| now < last + period) {
            return None;
        }
        let current = hand.pose.to_isometry().ok()?;
        let target = wrist_pose.to_isometry().ok()?;
        let relative = current.inverse() * target;
        // Rotation about hand z (fingers' axis) = pronation; about hand y = flexion.
        let (_roll_x, pitch_y, yaw_z) = relative.rotation.euler_angles();
        self.last_command_ns = Some(now);
        Some(ControllerCommand {
            trace: prediction.trace,
            object_id: prediction.object_id,
            preshape,
            flags: SampleFlags::VALID,
            reserved: 0,
            pronation_rad: yaw_z,
            flexion_rad: pitch_y,
            wrist_target: Pose::from_isometry(&relative),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{GraspCandidate, TraceHeader};
    use nalgebra::{Isometry3, Vector3};

    fn prediction(capture_ns: u64, target: Isometry3<f64>, probability: f32) -> GraspPrediction {
        GraspPrediction {
            trace: TraceHeader::new(0, capture_ns),
            flags: SampleFlags::VALID,
            best: GraspCandidate {
                preshape: 2,
                cluster: 5,
                probability,
                reserved: 0,
                wrist_pose: Pose::from_isometry(&target),
            },
            ..Default::default()
        }
    }

    #[test]
    fn pronation_and_flexion_from_the_relative_wrist_pose_rate_limited() {
        let mut controller = WristController::new(Config {
            rate_hz: 10.0,
            min_probability: 0.3,
            act_on: ActOn::Frame,
            max_hand_age_ms: 1e12,
        });
        let hand = Isometry3::new(Vector3::new(0.1, 0.0, 0.2), Vector3::zeros());
        controller.on_hand(&HandInObject {
            flags: SampleFlags::VALID,
            pose: Pose::from_isometry(&hand),
            ..Default::default()
        });
        let target = hand * Isometry3::new(Vector3::zeros(), Vector3::new(0.0, 0.0, 0.4));
        let command = controller.on_prediction(&prediction(1_000_000_000, target, 0.9)).unwrap();
        assert!((command.pronation_rad - 0.4).abs() < 1e-9 && command.flexion_rad.abs() < 1e-9);
        assert_eq!(command.preshape, 2);
        assert!(controller.on_prediction(&prediction(1_050_000_000, target, 0.9)).is_none(), "rate limited to 10 Hz");
        assert!(controller.on_prediction(&prediction(1_100_000_000, target, 0.9)).is_some());
        assert!(controller.on_prediction(&prediction(2_000_000_000, target, 0.1)).is_none(), "not confident");
        let flex = hand * Isometry3::new(Vector3::zeros(), Vector3::new(0.0, 0.3, 0.0));
        let command = controller.on_prediction(&prediction(3_000_000_000, flex, 0.9)).unwrap();
        assert!((command.flexion_rad - 0.3).abs() < 1e-9 && command.pronation_rad.abs() < 1e-9);
    }

    #[test]
    fn by_default_only_commits_move_the_wrist_and_never_with_another_objects_hand() {
        let mut controller = WristController::new(Config {
            rate_hz: 1000.0,
            min_probability: 0.3,
            act_on: ActOn::default(),
            max_hand_age_ms: 50.0,
        });
        let hand = Isometry3::new(Vector3::new(0.1, 0.0, 0.2), Vector3::zeros());
        let t = 1_000_000_000;
        controller.on_hand(&HandInObject {
            trace: TraceHeader::new(0, t),
            object_id: 4,
            flags: SampleFlags::VALID,
            pose: Pose::from_isometry(&hand),
            ..Default::default()
        });
        let target = hand * Isometry3::new(Vector3::zeros(), Vector3::new(0.0, 0.0, 0.4));
        let mut p = prediction(t, target, 0.99);
        p.object_id = 4;
        assert!(controller.on_prediction(&p).is_none(), "a confident frame is not a commit");
        p.reach = bus_types::ReachState {
            flags: ReachFlags::IN_REACH | ReachFlags::COMMITTED,
            committed_preshape: 3,
            wrist_pose: Pose::from_isometry(&target),
            ..Default::default()
        };
        let command = controller.on_prediction(&p).expect("committed");
        assert_eq!(command.preshape, 3);
        assert!((command.pronation_rad - 0.4).abs() < 1e-9);
        let mut other = p;
        other.object_id = 5;
        other.trace.capture_ns = t + 10_000_000;
        assert!(controller.on_prediction(&other).is_none(), "the hand sample is of another object");
        let mut late = p;
        late.trace.capture_ns = t + 80_000_000;
        assert!(controller.on_prediction(&late).is_none(), "the hand sample is 80 ms old");
    }
}

//! The sample types themselves: one struct per kind of topic.

use crate::{FixedName, Pose, ReachFlags, SampleFlags, TraceHeader};
use iceoryx2::prelude::ZeroCopySend;

/// How many rigid bodies one mocap frame can carry.
pub const MAX_RIGID_BODIES: usize = 8;
/// How many runner-up grasps a prediction carries besides the best one.
pub const MAX_RUNNER_UPS: usize = 2;

/// One tracked rigid body in a mocap frame (world frame, Z up).
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct RigidBody {
    /// Streaming id (NatNet) or the synthetic rig's body id.
    pub id: u32,
    /// [`SampleFlags::VALID`] when tracked in this frame; an untracked body keeps its last
    /// pose but is never to be used as a measurement.
    pub flags: SampleFlags,
    /// Mean marker residual in metres (0 where the source does not report it).
    pub mean_error_m: f32,
    /// Reserved, zero.
    pub reserved: u32,
    /// The body's name from the model definitions (`hand`, `025_mug`, ...).
    pub name: FixedName,
    /// The body's pose in the world frame.
    pub pose: Pose,
}

impl RigidBody {
    /// Whether the body was tracked in this frame.
    pub fn is_valid(&self) -> bool {
        self.flags.contains(SampleFlags::VALID)
    }
}

/// One motion-capture frame: every tracked rigid body at one capture instant.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[type_name("mpf.MocapFrame.v1")]
#[repr(C)]
pub struct MocapFrame {
    pub trace: TraceHeader,
    /// The source's own frame number (NatNet frame number, rig frame index).
    pub frame_number: u64,
    /// How many entries of `bodies` are filled.
    pub n_bodies: u32,
    /// Reserved, zero.
    pub reserved: u32,
    pub bodies: [RigidBody; MAX_RIGID_BODIES],
}

impl MocapFrame {
    /// A frame of tracked bodies (`(id, name, pose)`; past [`MAX_RIGID_BODIES`] they are left
    /// out), numbered `origin_seq` and captured at `capture_ns`: what tests, benches and
    /// simple sources build a frame from.
    pub fn of_bodies(origin_seq: u64, capture_ns: u64, bodies: &[(u32, &str, Pose)]) -> MocapFrame {
        let mut frame = MocapFrame { trace: TraceHeader::new(origin_seq, capture_ns), ..Default::default() };
        for (slot, (id, name, pose)) in frame.bodies.iter_mut().zip(bodies) {
            *slot = RigidBody {
                id: *id,
                flags: SampleFlags::VALID,
                name: FixedName::new(name),
                pose: *pose,
                ..Default::default()
            };
            frame.n_bodies += 1;
        }
        frame
    }

    /// The filled bodies (a corrupt count from a foreign writer is clamped).
    pub fn bodies(&self) -> &[RigidBody] {
        &self.bodies[..(self.n_bodies as usize).min(MAX_RIGID_BODIES)]
    }

    /// The body with the given id, if the frame carries it.
    pub fn body_by_id(&self, id: u32) -> Option<&RigidBody> {
        self.bodies().iter().find(|body| body.id == id)
    }
}

/// An object's pose as an estimator (camera, mocap) reports it.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[type_name("mpf.ObjectPoseEstimate.v3")]
#[repr(C)]
pub struct ObjectPoseEstimate {
    /// `capture_ns` is when the camera took the image the estimate comes from.
    pub trace: TraceHeader,
    /// Index of the object in the catalogue.
    pub object_id: u32,
    /// [`SampleFlags::VALID`] when an estimate is available.
    pub flags: SampleFlags,
    /// When the estimate became available, on the capture clock (capture time plus the
    /// estimator's latency): a consumer joins it only with frames captured after this, so the
    /// join does not depend on which process ran first.
    pub available_ns: u64,
    /// The object's pose in the world frame.
    pub pose: Pose,
    /// The estimator's own uncertainty of this pose, as one standard deviation: of the position
    /// (m) and of the rotation (rad). Real estimators report a score or a covariance; 0 means
    /// mocap-grade (no uncertainty reported).
    pub translation_sigma_m: f32,
    pub rotation_sigma_rad: f32,
}

/// The hand's pose expressed in the object's frame: `inv(T_world_obj) * T_world_hand`.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[type_name("mpf.HandInObject.v3")]
#[repr(C)]
pub struct HandInObject {
    pub trace: TraceHeader,
    pub object_id: u32,
    /// VALID, STALE, REJECTED_INPUT, AUGMENTED (see [`SampleFlags`]).
    pub flags: SampleFlags,
    /// Age of the object pose used, relative to the hand sample's capture time (ns).
    pub object_pose_age_ns: u64,
    /// `T_obj_hand`.
    pub pose: Pose,
    /// The uncertainty of the object pose the hand is expressed in (the estimate's own, as
    /// [`ObjectPoseEstimate`] reports it; 0 for a mocap-tracked object).
    pub object_translation_sigma_m: f32,
    pub object_rotation_sigma_rad: f32,
    /// `T_world_obj`, the object pose the hand is expressed in: with it a reader tells the
    /// hand's own motion from the object's (a hand-over, where the object moves). Identity
    /// where no world is known.
    pub object_in_world: Pose,
}

impl HandInObject {
    /// The hand's position in the world (`object_in_world` applied to `pose`), if both are
    /// poses (finite, unit quaternions).
    pub fn hand_in_world_position(&self) -> Option<[f64; 3]> {
        let world = self.object_in_world.to_isometry().ok()? * self.pose.to_isometry().ok()?;
        Some(world.translation.vector.into())
    }

    /// One standard deviation (m) of the hand's position in the object frame that the object
    /// pose's uncertainty causes: the position's own, plus the rotation's lever over the hand's
    /// distance from the object's origin. 0 for a mocap-tracked object.
    pub fn position_uncertainty_m(&self) -> f64 {
        let [x, y, z] = self.pose.translation;
        let distance = (x * x + y * y + z * z).sqrt();
        let sigma = f64::from(self.object_translation_sigma_m) + distance * f64::from(self.object_rotation_sigma_rad);
        if sigma.is_finite() {
            sigma.max(0.0)
        } else {
            f64::INFINITY
        }
    }
}

/// One candidate grasp: a pre-shape, a cluster manifold and its mean wrist pose.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct GraspCandidate {
    /// Index into the object's pre-shape list (the model file names them).
    pub preshape: u32,
    /// Cluster index within the model's output classes.
    pub cluster: u32,
    /// Softmax probability of this class.
    pub probability: f32,
    /// Reserved, zero.
    pub reserved: u32,
    /// The cluster's wrist pose in the object frame.
    pub wrist_pose: Pose,
}

/// The answer from the reach so far: per-frame posteriors fused since the reach started, and
/// the commit rule's decision. All zero (no IN_REACH) at rest and between reaches.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct ReachState {
    pub flags: ReachFlags,
    /// The fused pre-shape (index into the model's pre-shapes) and its fused probability.
    pub preshape: u32,
    pub preshape_confidence: f32,
    /// The pre-shape committed to (meaningful with COMMITTED).
    pub committed_preshape: u32,
    /// The fused class and its probability.
    pub cluster: u32,
    pub cluster_probability: f32,
    /// Flips of the commitment in this reach so far.
    pub flips: u32,
    /// Estimated time (s) from this sample's capture to contact, never negative; meaningful
    /// with HAS_TIME_TO_CONTACT, zero otherwise.
    pub time_to_contact_s: f32,
    /// Capture time of the reach start (recognised causally, dated back to the last rest).
    pub reach_start_ns: u64,
    /// The fused class's wrist pose in the object frame.
    pub wrist_pose: Pose,
}

/// MPFNet's answer for one hand sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[type_name("mpf.GraspPrediction.v2")]
#[repr(C)]
pub struct GraspPrediction {
    pub trace: TraceHeader,
    pub object_id: u32,
    /// VALID when the prediction may be acted on; STALE or REJECTED_INPUT otherwise. Without
    /// VALID, `reach` carries nothing either.
    pub flags: SampleFlags,
    /// This frame's answer alone.
    pub best: GraspCandidate,
    pub runner_ups: [GraspCandidate; MAX_RUNNER_UPS],
    /// The answer from the reach so far.
    pub reach: ReachState,
}

/// What a controller asks of the prosthesis: a wrist target and a pre-shape.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[type_name("mpf.ControllerCommand.v1")]
#[repr(C)]
pub struct ControllerCommand {
    pub trace: TraceHeader,
    pub object_id: u32,
    /// The pre-shape to form.
    pub preshape: u32,
    /// VALID when the command may be executed.
    pub flags: SampleFlags,
    /// Reserved, zero.
    pub reserved: u32,
    /// Wrist pronation (+) / supination (-) target in radians.
    pub pronation_rad: f64,
    /// Wrist flexion (+) / extension (-) target in radians.
    pub flexion_rad: f64,
    /// The target wrist pose in the current hand frame.
    pub wrist_target: Pose,
}

/// The truth of one approach-grasp trial, as a rig's operator (or the synthetic rig) records
/// it: who reached for what, which grasp it ended in, and when.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[type_name("mpf.TrialAnnotation.v1")]
#[repr(C)]
pub struct TrialAnnotation {
    pub trace: TraceHeader,
    /// Trial index within the session.
    pub trial: u32,
    pub subject: u32,
    pub object_id: u32,
    pub preshape: u32,
    /// Grasp index within its (object, pre-shape) pair.
    pub grasp_id: u32,
    /// Placement index (0..16).
    pub placement: u32,
    /// Capture times (ns): the trial's first frame, the hand leaving rest, contact, last frame.
    pub rest_start_ns: u64,
    pub reach_start_ns: u64,
    pub contact_ns: u64,
    pub end_ns: u64,
    /// The object's yaw on the table (rad).
    pub object_yaw_rad: f64,
    /// The commanded wrist grasp pose in the object frame.
    pub grasp_in_object: Pose,
    /// The object's pose in the world.
    pub object_in_world: Pose,
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, offset_of, size_of};
    use iceoryx2::prelude::ZeroCopySend;

    // The Python ctypes mirror (tests/python/bus_types.py) asserts the same numbers.
    #[test]
    fn layouts_are_pinned() {
        assert_eq!(size_of::<RigidBody>(), 88);
        assert_eq!(offset_of!(RigidBody, mean_error_m), 8);
        assert_eq!(offset_of!(RigidBody, name), 16);
        assert_eq!(offset_of!(RigidBody, pose), 32);

        assert_eq!(size_of::<MocapFrame>(), 280 + 16 + 88 * MAX_RIGID_BODIES);
        assert_eq!(offset_of!(MocapFrame, frame_number), 280);
        assert_eq!(offset_of!(MocapFrame, n_bodies), 288);
        assert_eq!(offset_of!(MocapFrame, bodies), 296);

        assert_eq!(size_of::<ObjectPoseEstimate>(), 280 + 16 + 56 + 8);
        assert_eq!(offset_of!(ObjectPoseEstimate, translation_sigma_m), 352);
        assert_eq!(offset_of!(ObjectPoseEstimate, available_ns), 288);
        assert_eq!(offset_of!(ObjectPoseEstimate, pose), 296);

        assert_eq!(size_of::<HandInObject>(), 280 + 16 + 56 + 8 + 56);
        assert_eq!(offset_of!(HandInObject, object_translation_sigma_m), 352);
        assert_eq!(offset_of!(HandInObject, object_in_world), 360);
        assert_eq!(offset_of!(HandInObject, object_pose_age_ns), 288);
        assert_eq!(offset_of!(HandInObject, pose), 296);

        assert_eq!(size_of::<GraspCandidate>(), 72);
        assert_eq!(offset_of!(GraspCandidate, wrist_pose), 16);
        assert_eq!(size_of::<GraspPrediction>(), 280 + 8 + 72 * 3 + 96);
        assert_eq!(offset_of!(GraspPrediction, best), 288);
        assert_eq!(offset_of!(GraspPrediction, runner_ups), 360);
        assert_eq!(size_of::<ReachState>(), 96);
        assert_eq!(offset_of!(ReachState, reach_start_ns), 32);
        assert_eq!(offset_of!(ReachState, wrist_pose), 40);
        assert_eq!(offset_of!(GraspPrediction, reach), 504);

        assert_eq!(size_of::<ControllerCommand>(), 280 + 16 + 16 + 56);
        assert_eq!(offset_of!(ControllerCommand, pronation_rad), 296);
        assert_eq!(offset_of!(ControllerCommand, wrist_target), 312);

        assert_eq!(size_of::<TrialAnnotation>(), 456);
        assert_eq!(offset_of!(TrialAnnotation, rest_start_ns), 304);
        assert_eq!(offset_of!(TrialAnnotation, object_yaw_rad), 336);
        assert_eq!(offset_of!(TrialAnnotation, grasp_in_object), 344);
        assert_eq!(offset_of!(TrialAnnotation, object_in_world), 400);

        for align in [
            align_of::<MocapFrame>(),
            align_of::<ObjectPoseEstimate>(),
            align_of::<HandInObject>(),
            align_of::<GraspPrediction>(),
            align_of::<ControllerCommand>(),
        ] {
            assert_eq!(align, 8);
        }
    }

    #[test]
    fn type_names_are_explicit_and_versioned() {
        // SAFETY: type_name only reads a constant string.
        unsafe {
            assert_eq!(<MocapFrame as ZeroCopySend>::type_name(), "mpf.MocapFrame.v1");
            assert_eq!(<ObjectPoseEstimate as ZeroCopySend>::type_name(), "mpf.ObjectPoseEstimate.v3");
            assert_eq!(<HandInObject as ZeroCopySend>::type_name(), "mpf.HandInObject.v3");
            assert_eq!(<GraspPrediction as ZeroCopySend>::type_name(), "mpf.GraspPrediction.v2");
            assert_eq!(<ControllerCommand as ZeroCopySend>::type_name(), "mpf.ControllerCommand.v1");
            assert_eq!(<TrialAnnotation as ZeroCopySend>::type_name(), "mpf.TrialAnnotation.v1");
        }
    }
}

//! The frame-transformer node: from a mocap frame, the hand's pose in the object's frame,
//! `T_obj_hand = inv(T_world_obj) * T_world_hand`.
//!
//! One output sample per input frame, always, so downstream sequence numbers stay gap-free:
//! a frame in which either body is untracked, or carries a NaN or non-unit quaternion, gives a
//! sample without the VALID flag (and REJECTED_INPUT for bad numbers), never an invented pose.

use bus_types::{HandInObject, MocapFrame, ObjectPoseEstimate, Pose, SampleFlags, TrialAnnotation, TrialTimeline};
use pipeline_spec::{
    check_range, validate_checked_config_as, CheckRanges, ConfigIssue, In, NodeKindDescriptor, NodeRole, OptIn, Out,
};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// `[nodes.<id>.config]` of a frame-transformer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Name of the hand's rigid body in the mocap frame (default `hand`).
    pub hand_body: String,
    /// Name of the object's rigid body (default `object`).
    pub object_body: String,
    /// Catalogue index of the object, written into every output (default 0) until a trial
    /// annotation (optional `trials` input) names the object of the current trial.
    pub object_id: u32,
    /// With the `object` input wired (an estimator's poses): the oldest object pose (ms) a
    /// hand sample may be joined with; older gives a STALE sample, not a silently wrong one.
    pub max_object_age_ms: f64,
    /// With the `object` input wired: hold each frame until the estimator has released past
    /// its capture time, so the frame is joined with exactly the estimate a paced run joins it
    /// with. For replays faster than real time (`speed = 0`), where the estimator's hop runs
    /// behind the frames' direct path; `mpf run` sets it for them. Live, frames are joined at
    /// once (wall-clock order is the capture order there).
    pub wait_for_estimates: bool,
    /// With the `object` input wired: the object's pose is the mean of the estimates since it
    /// came to rest (the newest and every older one of this trial back to the first that differs
    /// from it by more than `rest_gate_m` or `rest_gate_deg`: there the object moved). An
    /// estimator's per-image jitter then averages out (its bias cannot). Off, each frame takes
    /// the newest estimate alone.
    pub refine_static_object: bool,
    pub rest_gate_m: f64,
    pub rest_gate_deg: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            hand_body: "hand".into(),
            object_body: "object".into(),
            object_id: 0,
            max_object_age_ms: 100.0,
            wait_for_estimates: false,
            refine_static_object: true,
            // Two estimates of a still object with the stub's 3 mm / 0.5 degree jitter per axis
            // differ by up to about 1.3 cm / 2.5 degrees (3 sigma).
            rest_gate_m: 0.02,
            rest_gate_deg: 4.0,
        }
    }
}

impl CheckRanges for Config {
    fn check_ranges(&self) -> Result<(), ConfigIssue> {
        check_range("max_object_age_ms", self.max_object_age_ms, 0.0, 60_000.0)?;
        check_range("rest_gate_m", self.rest_gate_m, 0.0, 1.0)?;
        check_range("rest_gate_deg", self.rest_gate_deg, 0.0, 180.0)
    }
}

/// The ports, declared once: the descriptor lists them and `main` opens them.
pub const MOCAP: In<MocapFrame> = In::new("mocap");
pub const TRIALS: OptIn<TrialAnnotation> = OptIn::new("trials");
pub const ESTIMATES: OptIn<ObjectPoseEstimate> = OptIn::new("object");
pub const HAND_IN_OBJECT: Out<HandInObject> = Out::new("hand_in_object");

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "frame-transformer",
    binary: "mpf-frame-transformer",
    role: NodeRole::Transform,
    summary: "hand pose in the object frame from mocap frames",
    inputs: &[MOCAP.descriptor(), TRIALS.descriptor(), ESTIMATES.descriptor()],
    accepts_any_input: false,
    outputs: &[HAND_IN_OBJECT.descriptor()],
    validate_config: validate_checked_config_as::<Config>,
};

/// Counts of what the transformer could not use, for its exit log.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct TransformStats {
    pub frames: u64,
    pub untracked: u64,
    pub rejected: u64,
    /// Frames with no usable estimate of the current object (none yet, or only estimates of
    /// another object or an earlier trial): flagged STALE.
    pub no_estimate: u64,
    /// Frames decided without waiting for the estimator to catch up (`wait_for_estimates`):
    /// the hold was full, or the input ended. They may join an older estimate than a paced
    /// run would (the age rule still applies).
    pub decided_early: u64,
}

/// How many frames `wait_for_estimates` holds at most (about 8.5 s at 240 Hz: longer than any
/// estimator dropout worth waiting for, and far more than an estimator's queue can lag by).
pub const MAX_HELD_FRAMES: usize = 2048;

/// How many usable estimates are kept (a 30 Hz camera: about two seconds).
const HELD_ESTIMATES: usize = 64;

/// The estimator's poses, split by what a frame may use.
#[derive(Debug, Default)]
struct EstimateJoin {
    /// Arrived but released by the frame being processed or a later one: not yet usable.
    arrived: VecDeque<ObjectPoseEstimate>,
    /// Released by an earlier frame, in release order.
    held: VecDeque<ObjectPoseEstimate>,
    /// The last refined pose and what it was computed from (the newest estimate's capture time,
    /// the object, the trial's start): frames between two estimates reuse it.
    refined_cache: Option<((u64, u32, u64), ObjectPoseEstimate)>,
}

impl EstimateJoin {
    /// Makes usable what was released before a frame captured at `capture_ns`. Which estimates a
    /// frame may use depends only on capture times, never on which process ran first, so a
    /// lock-stepped replay joins the same estimate with the same frame in every run, and a
    /// transformer that has fallen behind still uses the newest estimate released in time.
    fn release_before(&mut self, capture_ns: u64) {
        while self.arrived.front().is_some_and(|e| e.available_ns < capture_ns) {
            self.held.push_back(self.arrived.pop_front().expect("front"));
            if self.held.len() > HELD_ESTIMATES {
                self.held.pop_front();
            }
        }
    }

    /// The newest valid estimate of `object_id`, captured no earlier than `not_before_ns` (the
    /// trial's start) and no later than `capture_ns`.
    fn newest(&self, object_id: u32, not_before_ns: u64, capture_ns: u64) -> Option<&ObjectPoseEstimate> {
        self.held.iter().rev().find(|e| {
            e.flags.contains(SampleFlags::VALID)
                && e.object_id == object_id
                && (not_before_ns..=capture_ns).contains(&e.trace.capture_ns)
        })
    }
}

/// How far an estimate may be from the newest and still be of the same resting object.
#[derive(Debug, Clone, Copy)]
struct RestGate {
    translation_m: f64,
    rotation_rad: f64,
}

impl RestGate {
    fn admits(&self, newest: &nalgebra::Isometry3<f64>, other: &nalgebra::Isometry3<f64>) -> bool {
        (newest.translation.vector - other.translation.vector).norm() <= self.translation_m
            && newest.rotation.angle_to(&other.rotation) <= self.rotation_rad
    }
}

impl EstimateJoin {
    /// The newest usable estimate (as [`EstimateJoin::newest`]) with its pose replaced by the
    /// mean of the estimates of the object at rest: the newest and the older ones of this trial,
    /// back to the first outside `gate`. Rotations are averaged as sign-aligned quaternions
    /// (exact for the small spreads the gate admits). One estimate, or identical ones (mocap
    /// passed through), keep their pose to the bit.
    fn refined(
        &mut self,
        object_id: u32,
        not_before_ns: u64,
        capture_ns: u64,
        gate: RestGate,
    ) -> Option<ObjectPoseEstimate> {
        let newest = *self.newest(object_id, not_before_ns, capture_ns)?;
        let key = (newest.trace.capture_ns, object_id, not_before_ns);
        if let Some((cached, refined)) = &self.refined_cache {
            if *cached == key && refined.trace == newest.trace {
                return Some(*refined);
            }
        }
        let refined = self.mean_at_rest(newest, object_id, not_before_ns, gate);
        self.refined_cache = Some((key, refined));
        Some(refined)
    }

    fn mean_at_rest(
        &self,
        newest: ObjectPoseEstimate,
        object_id: u32,
        not_before_ns: u64,
        gate: RestGate,
    ) -> ObjectPoseEstimate {
        let Ok(anchor) = newest.pose.to_isometry() else { return newest };
        let q0 = anchor.rotation.into_inner();
        let (mut t, mut q, mut n, mut all_equal) = (anchor.translation.vector, q0.coords, 1.0, true);
        let older = self.held.iter().rev().filter(|e| {
            e.flags.contains(SampleFlags::VALID)
                && e.object_id == object_id
                && (not_before_ns..newest.trace.capture_ns).contains(&e.trace.capture_ns)
        });
        for estimate in older {
            // A run of estimates identical to the newest (mocap passed through at its rate)
            // leaves the mean where it is: counted, not converted.
            if all_equal && estimate.pose == newest.pose {
                n += 1.0;
                continue;
            }
            let Ok(pose) = estimate.pose.to_isometry() else { break };
            if !gate.admits(&anchor, &pose) {
                break;
            }
            all_equal = false;
            let qi = pose.rotation.into_inner().coords;
            let aligned = if qi.dot(&q0.coords) < 0.0 { -qi } else { qi };
            n += 1.0;
            t += (pose.translation.vector - t) / n;
            q += (aligned - q) / n;
        }
        if n == 1.0 || all_equal {
            return newest;
        }
        let rotation = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(q));
        let mean = nalgebra::Isometry3::from_parts(t.into(), rotation);
        ObjectPoseEstimate { pose: Pose::from_isometry(&mean), ..newest }
    }
}

/// The node's logic, free of any bus.
#[derive(Debug)]
pub struct FrameTransformer {
    config: Config,
    /// The trials announced; a frame belongs to the one its capture time falls in.
    timeline: TrialTimeline,
    /// Estimated object poses (when joined with an estimator).
    estimates: Option<EstimateJoin>,
    /// `wait_for_estimates`: frames (with their receive time) not decided yet, and the latest
    /// release time the estimator has shown (it releases in order, so every estimate released
    /// before it has arrived).
    held_frames: VecDeque<(MocapFrame, u64)>,
    released_through_ns: Option<u64>,
    pub stats: TransformStats,
}

impl FrameTransformer {
    pub fn new(config: Config) -> Self {
        Self {
            config,
            timeline: TrialTimeline::default(),
            estimates: None,
            held_frames: VecDeque::new(),
            released_through_ns: None,
            stats: TransformStats::default(),
        }
    }

    /// A frame received at `recv_ns`; the samples decided by it, in frame order, are appended
    /// to `out` with their frames' receive times. Without `wait_for_estimates` (or without an
    /// estimator) that is this frame's sample at once; with it, the frames whose estimates
    /// have all arrived.
    pub fn accept_frame(&mut self, frame: &MocapFrame, recv_ns: u64, out: &mut Vec<(HandInObject, u64)>) {
        if !(self.config.wait_for_estimates && self.estimates.is_some()) {
            out.push((self.on_frame(frame), recv_ns));
            return;
        }
        self.held_frames.push_back((*frame, recv_ns));
        self.release_held(out);
    }

    /// Decides the held frames the estimator has released past (and the oldest beyond the hold).
    fn release_held(&mut self, out: &mut Vec<(HandInObject, u64)>) {
        while self.held_frames.front().is_some_and(|(frame, _)| self.caught_up(frame))
            || self.held_frames.len() > MAX_HELD_FRAMES
        {
            self.decide_oldest_held(out);
        }
    }

    /// The input ended: every held frame is decided with what has arrived.
    pub fn flush(&mut self, out: &mut Vec<(HandInObject, u64)>) {
        while !self.held_frames.is_empty() {
            self.decide_oldest_held(out);
        }
    }

    /// Whether every estimate `frame` may join has arrived.
    fn caught_up(&self, frame: &MocapFrame) -> bool {
        self.released_through_ns.is_some_and(|t| t >= frame.trace.capture_ns)
    }

    fn decide_oldest_held(&mut self, out: &mut Vec<(HandInObject, u64)>) {
        if let Some((frame, recv_ns)) = self.held_frames.pop_front() {
            self.stats.decided_early += u64::from(!self.caught_up(&frame));
            out.push((self.on_frame(&frame), recv_ns));
        }
    }

    /// Frames held for the estimator (`wait_for_estimates`).
    pub fn held(&self) -> usize {
        self.held_frames.len()
    }

    /// An estimate arrived: the frames it lets through (`wait_for_estimates`) go to `out`.
    pub fn accept_estimate(&mut self, estimate: &ObjectPoseEstimate, out: &mut Vec<(HandInObject, u64)>) {
        self.on_estimate(estimate);
        self.release_held(out);
    }

    /// Take the object pose from an estimator's stream instead of the mocap frame.
    pub fn use_estimates(&mut self) {
        self.estimates = Some(EstimateJoin::default());
    }

    /// An estimated object pose arrived (in release order). It is used for frames captured
    /// after its release (`available_ns`), whether it arrives before or after them.
    pub fn on_estimate(&mut self, estimate: &ObjectPoseEstimate) {
        if let Some(join) = &mut self.estimates {
            join.arrived.push_back(*estimate);
            self.released_through_ns = self.released_through_ns.max(Some(estimate.available_ns));
        }
    }

    /// A trial was announced: from its first frame on, frames are expressed in its object.
    pub fn on_trial(&mut self, trial: &TrialAnnotation) {
        self.timeline.announce(*trial);
    }

    /// The hand-in-object sample for one frame (its trace copied from the frame).
    pub fn on_frame(&mut self, frame: &MocapFrame) -> HandInObject {
        self.stats.frames += 1;
        let capture_ns = frame.trace.capture_ns;
        let trial = self.timeline.at(capture_ns).map(|t| (t.object_id, t.rest_start_ns));
        let (object_id, trial_start_ns) = trial.unwrap_or((self.config.object_id, 0));
        let mut out = HandInObject { trace: frame.trace, object_id, ..Default::default() };
        if let Some(join) = &mut self.estimates {
            join.release_before(capture_ns);
        }
        let by_name = |name: &str| frame.bodies().iter().find(|b| b.name.as_string() == name);
        let Some(hand) = by_name(&self.config.hand_body).filter(|h| h.is_valid()) else {
            self.stats.untracked += 1;
            return out;
        };
        let object_pose = if let Some(join) = &mut self.estimates {
            // Only an estimate of this trial's object, taken during this trial: the estimate of
            // the previous object (or placement) is never joined with the new trial's frames.
            let estimate = if self.config.refine_static_object {
                let gate = RestGate {
                    translation_m: self.config.rest_gate_m,
                    rotation_rad: self.config.rest_gate_deg.to_radians(),
                };
                join.refined(object_id, trial_start_ns, capture_ns, gate)
            } else {
                join.newest(object_id, trial_start_ns, capture_ns).copied()
            };
            let Some(estimate) = estimate else {
                self.stats.no_estimate += 1;
                out.flags = SampleFlags::STALE;
                out.object_pose_age_ns = u64::MAX;
                return out;
            };
            out.object_pose_age_ns = capture_ns - estimate.trace.capture_ns;
            out.object_translation_sigma_m = estimate.translation_sigma_m;
            out.object_rotation_sigma_rad = estimate.rotation_sigma_rad;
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
                out.object_in_world = Pose::from_isometry(&world_object);
                out.flags = if stale { SampleFlags::STALE } else { SampleFlags::VALID };
            }
            _ => {
                self.stats.rejected += 1;
                out.flags = SampleFlags::REJECTED_INPUT;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::TraceHeader;
    use nalgebra::{Isometry3, Vector3};

    fn frame_with(hand: Pose, object: Pose) -> MocapFrame {
        MocapFrame { frame_number: 5, ..MocapFrame::of_bodies(5, 77, &[(1, "hand", hand), (2, "object", object)]) }
    }

    #[test]
    fn hand_in_object_is_inverse_object_times_hand() {
        let world_object = Isometry3::new(Vector3::new(0.5, 0.2, 0.0), Vector3::new(0.0, 0.0, 1.2));
        let world_hand = Isometry3::new(Vector3::new(0.3, 0.1, 0.2), Vector3::new(0.3, -0.2, 0.4));
        let mut transformer = FrameTransformer::new(Config::default());
        let out =
            transformer.on_frame(&frame_with(Pose::from_isometry(&world_hand), Pose::from_isometry(&world_object)));
        assert_eq!(out.flags, SampleFlags::VALID);
        assert_eq!(out.trace.origin_seq, 5);
        let object_hand = out.pose.to_isometry().unwrap();
        // Composing back gives the hand in the world, and the sample says where the object was.
        let recomposed = world_object * object_hand;
        assert!((recomposed.translation.vector - world_hand.translation.vector).norm() < 1e-12);
        let hand_position = out.hand_in_world_position().expect("both are poses");
        assert!((0..3).all(|k| (hand_position[k] - world_hand.translation.vector[k]).abs() < 1e-12));
        assert_eq!(out.object_in_world, Pose::from_isometry(&world_object));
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
        frame.bodies[1].flags = SampleFlags::empty();
        let out = transformer.on_frame(&frame);
        assert!(!out.flags.contains(SampleFlags::VALID));

        let mut frame = frame_with(Pose::IDENTITY, Pose::IDENTITY);
        frame.bodies[0].pose.rotation_xyzw = [0.0, 0.0, 0.0, 2.0];
        let out = transformer.on_frame(&frame);
        assert_eq!(out.flags, SampleFlags::REJECTED_INPUT);

        let mut frame = frame_with(Pose::IDENTITY, Pose::IDENTITY);
        frame.bodies[0].pose.translation[2] = f64::NAN;
        assert_eq!(transformer.on_frame(&frame).flags, SampleFlags::REJECTED_INPUT);
        assert_eq!(transformer.stats, TransformStats { frames: 3, untracked: 1, rejected: 2, ..Default::default() });
    }

    #[test]
    fn trial_annotations_name_the_object() {
        let mut transformer = FrameTransformer::new(Config { object_id: 3, ..Config::default() });
        let frame = frame_with(Pose::IDENTITY, Pose::IDENTITY);
        assert_eq!(transformer.on_frame(&frame).object_id, 3);
        transformer.on_trial(&TrialAnnotation { object_id: 13, ..Default::default() });
        assert_eq!(transformer.on_frame(&frame).object_id, 13);
    }

    /// A 240 Hz frame stream and a 30 Hz estimator releasing each pose 2 frames after its capture.
    fn stream_and_estimates() -> (Vec<MocapFrame>, Vec<ObjectPoseEstimate>) {
        let period = 4_166_667u64;
        let frames: Vec<MocapFrame> = (0..240u64)
            .map(|i| {
                let object = Pose { translation: [0.5 + i as f64 * 1e-3, 0.0, 0.0], ..Pose::IDENTITY };
                let mut frame = frame_with(Pose::IDENTITY, object);
                frame.trace = TraceHeader::new(i, 1_000_000_000 + i * period);
                frame
            })
            .collect();
        let estimates = frames
            .iter()
            .step_by(8)
            .filter_map(|f| {
                let released_by = frames.get(f.trace.origin_seq as usize + 2)?;
                Some(ObjectPoseEstimate {
                    trace: TraceHeader::new(f.trace.origin_seq, f.trace.capture_ns),
                    object_id: 0,
                    flags: SampleFlags::VALID,
                    available_ns: released_by.trace.capture_ns,
                    pose: f.bodies[1].pose,
                    ..Default::default()
                })
            })
            .collect();
        (frames, estimates)
    }

    /// Frames in runs of 50, each run before the estimates released by its frames (received at 7).
    fn fed_ahead_of_the_estimator(
        transformer: &mut FrameTransformer,
        frames: &[MocapFrame],
        estimates: &[ObjectPoseEstimate],
    ) -> Vec<(HandInObject, u64)> {
        let (mut out, mut next_estimate) = (Vec::new(), 0);
        for chunk in frames.chunks(50) {
            for frame in chunk {
                transformer.accept_frame(frame, 7, &mut out);
            }
            let last = chunk.last().expect("a run of frames").trace.capture_ns;
            while estimates.get(next_estimate).is_some_and(|e| e.available_ns <= last) {
                transformer.accept_estimate(&estimates[next_estimate], &mut out);
                next_estimate += 1;
            }
        }
        out
    }

    #[test]
    fn held_frames_join_the_estimate_a_paced_run_joins_whatever_arrives_first() {
        let (frames, estimates) = stream_and_estimates();
        // Paced: each estimate arrives as soon as it is released, before the next frame.
        let mut paced = FrameTransformer::new(Config::default());
        paced.use_estimates();
        let (mut expected, mut delivered) = (Vec::new(), 0);
        for frame in &frames {
            while estimates.get(delivered).is_some_and(|e| e.available_ns < frame.trace.capture_ns) {
                paced.on_estimate(&estimates[delivered]);
                delivered += 1;
            }
            expected.push(paced.on_frame(frame));
        }
        assert!(
            expected.iter().filter(|o| o.flags == SampleFlags::VALID).count() > 200,
            "most frames joined an estimate"
        );
        // As fast as possible, the estimator's hop behind.
        let mut fast = FrameTransformer::new(Config { wait_for_estimates: true, ..Config::default() });
        fast.use_estimates();
        let mut got = fed_ahead_of_the_estimator(&mut fast, &frames, &estimates);
        assert!(fast.held() > 0, "the last frames wait for an estimate released after them");
        fast.flush(&mut got);
        let got: Vec<HandInObject> = got
            .into_iter()
            .map(|(sample, recv_ns)| {
                assert_eq!(recv_ns, 7, "each sample keeps its frame's receive time");
                sample
            })
            .collect();
        assert_eq!(got, expected, "the same sample for every frame, in frame order");
        assert!(fast.stats.decided_early > 0 && fast.stats.decided_early < 8, "only the tail: {:?}", fast.stats);

        // Without waiting, the same arrival order joins older estimates (or none).
        let mut eager = FrameTransformer::new(Config::default());
        eager.use_estimates();
        let eager_out = fed_ahead_of_the_estimator(&mut eager, &frames, &estimates);
        let eager_out: Vec<HandInObject> = eager_out.into_iter().map(|(s, _)| s).collect();
        assert_ne!(eager_out, expected, "the race this mode exists for");
    }

    #[test]
    fn a_silent_estimator_holds_frames_only_up_to_the_limit() {
        let (frames, _) = stream_and_estimates();
        let mut transformer = FrameTransformer::new(Config { wait_for_estimates: true, ..Config::default() });
        transformer.use_estimates();
        let mut out = Vec::new();
        for i in 0..MAX_HELD_FRAMES + 10 {
            let mut frame = frames[i % frames.len()];
            frame.trace.capture_ns = 1_000_000_000 + i as u64 * 4_166_667;
            transformer.accept_frame(&frame, 0, &mut out);
        }
        assert_eq!(transformer.held(), MAX_HELD_FRAMES);
        assert_eq!(out.len(), 10, "the oldest beyond the limit are decided");
        assert!(out.iter().all(|(s, _)| s.flags == SampleFlags::STALE), "with no estimate: stale, never valid");
        assert_eq!(transformer.stats.decided_early, 10);
    }

    #[test]
    fn joined_estimates_are_used_until_they_are_too_old() {
        let mut transformer = FrameTransformer::new(Config::default());
        transformer.use_estimates();
        let mut frame = frame_with(Pose::IDENTITY, Pose::IDENTITY);
        frame.trace.capture_ns = 1_000_000_000;
        assert_eq!(transformer.on_frame(&frame).flags, SampleFlags::STALE, "no estimate yet");
        let estimate = |capture_ns: u64| ObjectPoseEstimate {
            trace: bus_types::TraceHeader::new(0, capture_ns),
            object_id: 0,
            flags: SampleFlags::VALID,
            available_ns: capture_ns,
            pose: Pose { translation: [0.5, 0.0, 0.0], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] },
            ..Default::default()
        };
        transformer.on_estimate(&estimate(960_000_000));
        transformer.on_estimate(&estimate(1_100_000_000)); // newer than the hand sample: not used
        let out = transformer.on_frame(&frame);
        assert_eq!(out.flags, SampleFlags::VALID);
        assert_eq!(out.object_pose_age_ns, 40_000_000);
        assert!((out.pose.translation[0] + 0.5).abs() < 1e-12, "in the estimated object's frame");
        frame.trace.capture_ns = 1_090_000_000; // 130 ms after the usable estimate
        let out = transformer.on_frame(&frame);
        assert_eq!(out.flags, SampleFlags::STALE, "too old: flagged, not silently wrong");
    }

    #[test]
    fn a_resting_objects_estimates_are_averaged_and_a_moved_object_starts_afresh() {
        // A 30 Hz estimator with per-image jitter (a deterministic pattern of +-3 mm and
        // +-0.5 degrees) of an object at x = 0.5 m that jumps to x = 0.8 m at 2 s.
        let truth = |capture_ns: u64| if capture_ns < 2_000 * MS { 0.5 } else { 0.8 };
        let jittered = |i: u64| {
            let capture_ns = i * 33 * MS;
            let sign = if i.is_multiple_of(2) { 1.0 } else { -1.0 };
            let rotation = nalgebra::UnitQuaternion::from_scaled_axis(Vector3::z() * sign * 0.5f64.to_radians());
            let pose = Isometry3::from_parts(Vector3::new(truth(capture_ns) + sign * 0.003, 0.0, 0.0).into(), rotation);
            ObjectPoseEstimate { pose: Pose::from_isometry(&pose), ..estimate_of(0, capture_ns, capture_ns, 0.0) }
        };
        let run = |refine: bool| {
            let mut transformer = FrameTransformer::new(Config { refine_static_object: refine, ..Config::default() });
            transformer.use_estimates();
            let mut errors = Vec::new();
            for i in 0..120u64 {
                transformer.on_estimate(&jittered(i));
                let capture_ns = i * 33 * MS + 1;
                let out = transformer.on_frame(&frame_at(capture_ns));
                assert_eq!(out.flags, SampleFlags::VALID);
                // The hand is at the world origin: in the object frame it is at -x.
                let object = out.pose.to_isometry().unwrap().inverse();
                let off = (object.translation.x - truth(capture_ns)).abs();
                errors.push((capture_ns, off, object.rotation.angle()));
            }
            errors
        };
        let (raw, refined) = (run(false), run(true));
        let at_rest = |errors: &[(u64, f64, f64)], from_ms: u64, to_ms: u64| {
            errors
                .iter()
                .filter(|(t, _, _)| (from_ms * MS..to_ms * MS).contains(t))
                .fold((0.0f64, 0.0f64), |(m, r), e| (m.max(e.1), r.max(e.2)))
        };
        let (raw_m, raw_rad) = at_rest(&raw, 1_000, 2_000);
        let (refined_m, refined_rad) = at_rest(&refined, 1_000, 2_000);
        assert!((raw_m - 0.003).abs() < 1e-9, "each raw estimate is 3 mm off: {raw_m}");
        assert!(refined_m < 0.0002 && refined_rad < 0.0005, "averaged at rest: {refined_m} m, {refined_rad} rad");
        assert!(raw_rad > 0.008);
        // The jump: the first estimate at the new place is used alone, not averaged with the old.
        let first_after = refined.iter().find(|(t, _, _)| *t >= 2_000 * MS).unwrap();
        assert!(first_after.1 <= 0.003 + 1e-9, "the moved object is not dragged back: {} m", first_after.1);
        let (late_m, _) = at_rest(&refined, 3_000, 4_000);
        assert!(late_m < 0.0002, "and averaged again at its new rest: {late_m}");
    }

    #[test]
    fn identical_estimates_keep_their_pose_to_the_bit() {
        let mut transformer = FrameTransformer::new(Config::default());
        transformer.use_estimates();
        let pose = Pose::from_isometry(&Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.3, -0.2, 0.7)));
        for i in 0..10 {
            transformer.on_estimate(&ObjectPoseEstimate { pose, ..estimate_of(0, i * 4 * MS, i * 4 * MS, 0.0) });
        }
        let mut plain = FrameTransformer::new(Config { refine_static_object: false, ..Config::default() });
        plain.use_estimates();
        plain.on_estimate(&ObjectPoseEstimate { pose, ..estimate_of(0, 36 * MS, 36 * MS, 0.0) });
        assert_eq!(transformer.on_frame(&frame_at(40 * MS)).pose, plain.on_frame(&frame_at(40 * MS)).pose);
    }

    fn estimate_of(object_id: u32, capture_ns: u64, available_ns: u64, x: f64) -> ObjectPoseEstimate {
        ObjectPoseEstimate {
            trace: bus_types::TraceHeader::new(0, capture_ns),
            object_id,
            flags: SampleFlags::VALID,
            available_ns,
            pose: Pose { translation: [x, 0.0, 0.0], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] },
            ..Default::default()
        }
    }

    fn frame_at(capture_ns: u64) -> MocapFrame {
        let mut frame = frame_with(Pose::IDENTITY, Pose::IDENTITY);
        frame.trace.capture_ns = capture_ns;
        frame
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn a_new_trial_never_joins_the_previous_objects_estimate() {
        let mut transformer = FrameTransformer::new(Config::default());
        transformer.use_estimates();
        transformer.on_trial(&TrialAnnotation { trial: 0, object_id: 3, rest_start_ns: 0, ..Default::default() });
        transformer.on_estimate(&estimate_of(3, 10 * MS, 40 * MS, 0.5));
        assert_eq!(transformer.on_frame(&frame_at(50 * MS)).flags, SampleFlags::VALID);
        // Trial 1 (object 5) starts at 100 ms; the stub still releases object 3's last frame.
        transformer.on_trial(&TrialAnnotation {
            trial: 1,
            object_id: 5,
            rest_start_ns: 100 * MS,
            ..Default::default()
        });
        transformer.on_estimate(&estimate_of(3, 90 * MS, 105 * MS, 0.5));
        let out = transformer.on_frame(&frame_at(110 * MS));
        assert_eq!((out.object_id, out.flags), (5, SampleFlags::STALE), "object 3's pose is not object 5's");
        assert_eq!(out.object_pose_age_ns, u64::MAX);
        // The same object in consecutive trials (another placement): an estimate taken before
        // the trial began is not used either.
        transformer.on_trial(&TrialAnnotation {
            trial: 2,
            object_id: 5,
            rest_start_ns: 200 * MS,
            ..Default::default()
        });
        transformer.on_estimate(&estimate_of(5, 150 * MS, 190 * MS, 0.7));
        assert_eq!(transformer.on_frame(&frame_at(195 * MS)).flags, SampleFlags::VALID, "trial 1's own estimate");
        assert_eq!(
            transformer.on_frame(&frame_at(205 * MS)).flags,
            SampleFlags::STALE,
            "trial 1's estimate in trial 2"
        );
        transformer.on_estimate(&estimate_of(5, 201 * MS, 230 * MS, 0.9));
        let out = transformer.on_frame(&frame_at(235 * MS));
        assert_eq!(out.flags, SampleFlags::VALID);
        assert!((out.pose.translation[0] + 0.9).abs() < 1e-12, "in trial 2's estimate");
        assert_eq!(transformer.stats.no_estimate, 2);
    }

    #[test]
    fn queued_frames_keep_their_own_trial() {
        let mut transformer = FrameTransformer::new(Config::default());
        transformer.on_trial(&TrialAnnotation { trial: 0, object_id: 3, rest_start_ns: 0, ..Default::default() });
        // Behind: trial 1's annotation is taken before trial 0's last frames.
        transformer.on_trial(&TrialAnnotation {
            trial: 1,
            object_id: 5,
            rest_start_ns: 100 * MS,
            ..Default::default()
        });
        assert_eq!(transformer.on_frame(&frame_at(96 * MS)).object_id, 3);
        assert_eq!(transformer.on_frame(&frame_at(100 * MS)).object_id, 5);
    }

    #[test]
    fn the_join_depends_on_capture_times_not_on_arrival_order() {
        // Frames every 4 ms; estimates released by some of them. Fed once as a lagging node
        // sees them (every estimate before every frame) and once interleaved as they were
        // released: the outputs are the same, and each frame uses the newest estimate released
        // by an earlier frame.
        let frames: Vec<u64> = (0..60).map(|i| i * 4 * MS).collect();
        let estimates: Vec<ObjectPoseEstimate> =
            (0..7).map(|k| estimate_of(0, k * 33 * MS, frames[(k as usize * 8) + 3], k as f64 * 0.1)).collect();
        let run = |estimates_first: bool| {
            let mut transformer = FrameTransformer::new(Config { max_object_age_ms: 1000.0, ..Config::default() });
            transformer.use_estimates();
            if estimates_first {
                estimates.iter().for_each(|e| transformer.on_estimate(e));
            }
            let mut out = Vec::new();
            for &t in &frames {
                out.push(transformer.on_frame(&frame_at(t)));
                if !estimates_first {
                    // released by this frame: the stub sends it right after seeing the frame
                    estimates.iter().filter(|e| e.available_ns == t).for_each(|e| transformer.on_estimate(e));
                }
            }
            out
        };
        let lagging = run(true);
        assert_eq!(lagging, run(false));
        for (out, &t) in lagging.iter().zip(&frames) {
            let newest = estimates.iter().rfind(|e| e.available_ns < t);
            match newest {
                Some(e) => {
                    assert_eq!(out.flags, SampleFlags::VALID, "frame at {t}");
                    assert_eq!(out.object_pose_age_ns, t - e.trace.capture_ns);
                }
                None => assert_eq!(out.flags, SampleFlags::STALE),
            }
        }
    }

    #[test]
    fn config_rejects_ages_that_would_ruin_a_run() {
        for bad in ["max_object_age_ms = -5.0", "max_object_age_ms = nan"] {
            let value: toml::Value = toml::from_str(bad).unwrap();
            let issue = (DESCRIPTOR.validate_config)(&value).unwrap_err();
            assert_eq!(issue.path, vec!["max_object_age_ms".to_string()], "{bad}: {}", issue.message);
            assert!(issue.message.contains("out of range"), "{}", issue.message);
        }
    }

    #[test]
    fn config_rejects_unknown_fields() {
        let value: toml::Value = toml::from_str("hand_bdy = \"x\"").unwrap();
        let issue = (DESCRIPTOR.validate_config)(&value).unwrap_err();
        assert_eq!(issue.path, vec!["hand_bdy".to_string()]);
    }
}

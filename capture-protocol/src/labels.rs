//! From mocap frames to what the annotator reads, and from a labelled reach to its
//! `TrialAnnotation`: shared by `mpf annotate`, the capture session's recorder and the Python
//! package, so all three label a reach the same way.

use crate::annotate::{Frames, SessionTrack};
use crate::protocol::PlannedTrial;
use bus_types::{MocapFrame, Pose, TraceHeader, TrialAnnotation};

/// Why the annotator cannot run on a recording's frames.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UnusableTrack {
    #[error("no mocap frames; record the hand and the object first")]
    NoFrames,
    /// `role` is `hand` or `object`: the option that names its body.
    #[error("no frame tracks a rigid body named `{body}`; name the {role}'s body (--{role}-body, {role}_body=)")]
    NeverTracked { body: String, role: &'static str },
}

/// The hand and object tracks of a recording's frames, with their world poses.
#[derive(Debug, Clone, Default)]
pub struct BodyTrack {
    /// Positions, validity and times: what the annotator segments.
    pub track: SessionTrack,
    pub hand: Vec<Pose>,
    pub object: Vec<Pose>,
}

impl BodyTrack {
    /// Appends one frame; a body the frame does not carry (by name) is untracked there.
    pub fn push(&mut self, frame: &MocapFrame, hand_body: &str, object_body: &str) {
        let body = |name: &str| frame.bodies().iter().find(|b| b.name.as_string() == name).copied();
        let (hand, object) = (body(hand_body), body(object_body));
        let t = &mut self.track;
        t.capture_ns.push(frame.trace.capture_ns);
        t.hand.push(hand.map(|b| b.pose.translation).unwrap_or_default());
        t.hand_valid.push(hand.is_some_and(|b| b.is_valid()));
        t.object.push(object.map(|b| b.pose.translation).unwrap_or_default());
        t.object_valid.push(object.is_some_and(|b| b.is_valid()));
        self.hand.push(hand.map(|b| b.pose).unwrap_or(Pose::IDENTITY));
        self.object.push(object.map(|b| b.pose).unwrap_or(Pose::IDENTITY));
    }

    /// Why the annotator cannot run on it: no frames, or a body never tracked (named, with
    /// what to change).
    pub fn check(&self, hand_body: &str, object_body: &str) -> Result<(), UnusableTrack> {
        if self.track.capture_ns.is_empty() {
            return Err(UnusableTrack::NoFrames);
        }
        for (name, valid, role) in
            [(hand_body, &self.track.hand_valid, "hand"), (object_body, &self.track.object_valid, "object")]
        {
            if !valid.iter().any(|v| *v) {
                return Err(UnusableTrack::NeverTracked { body: name.to_string(), role });
            }
        }
        Ok(())
    }

    /// The annotation of a reach found at `frames` and labelled `planned`.
    pub fn annotation(&self, planned: &PlannedTrial, frames: &Frames) -> TrialAnnotation {
        let t = &self.track.capture_ns;
        let times = [t[frames.rest_start], t[frames.reach_start], t[frames.contact], t[frames.end]];
        trial_annotation(planned, times, self.hand[frames.contact], self.object[frames.contact])
    }
}

/// The annotation of a reach labelled `planned`: `times` are the capture times of its first
/// frame, reach start, contact and last frame; `hand` and `object` their world poses at contact.
pub fn trial_annotation(planned: &PlannedTrial, times: [u64; 4], hand: Pose, object: Pose) -> TrialAnnotation {
    let grasp_in_object = match (hand.to_isometry(), object.to_isometry()) {
        (Ok(h), Ok(o)) => Pose::from_isometry(&(o.inverse() * h)),
        _ => Pose::IDENTITY,
    };
    let [rest_start_ns, reach_start_ns, contact_ns, end_ns] = times;
    TrialAnnotation {
        trace: TraceHeader::new(u64::from(planned.index), rest_start_ns),
        trial: planned.index,
        subject: planned.subject,
        object_id: planned.object_id,
        preshape: planned.preshape,
        grasp_id: 0,
        placement: 0,
        rest_start_ns,
        reach_start_ns,
        contact_ns,
        end_ns,
        object_yaw_rad: 0.0,
        grasp_in_object,
        object_in_world: object,
    }
}

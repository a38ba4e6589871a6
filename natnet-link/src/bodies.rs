//! Rigid bodies chosen by name, and NatNet frames turned into [`MocapFrame`]s.
//!
//! Motive streams rigid bodies by streaming id; the model definitions name them. A pipeline says
//! which Motive body is published under which name (`hand = "RightHand"`); a body missing from
//! a frame, untracked, or carrying a NaN / non-unit pose is published without the VALID flag and
//! with its last good pose, never invented.

use crate::axes::UpAxis;
use crate::clock::CaptureClock;
use bus_types::{
    FixedName, MocapFrame, Pose, RigidBody, SampleFlags, TraceHeader, MAX_RIGID_BODIES, UNIT_NORM_TOLERANCE,
};
use natnet::{FrameOfData, ModelDef};
use std::collections::BTreeMap;

/// Which Motive rigid body is published under which name: `(published, motive)`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BodySelection(pub Vec<(String, String)>);

impl BodySelection {
    pub fn from_map(map: &BTreeMap<String, String>) -> Self {
        Self(map.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
    }
}

/// The selection resolved against a server's model definitions.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyMap {
    /// `(streaming id, published name)`, in selection order.
    pub bodies: Vec<(i32, String)>,
}

/// A body selection that the server's model definitions cannot satisfy.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BodyMapError {
    #[error("{0} bodies selected; a mocap frame carries at most {MAX_RIGID_BODIES}")]
    TooMany(usize),
    #[error(
        "rigid body `{motive}` (for `{published}`) is not in Motive's model definitions; it streams: {}",
        if streamed.is_empty() { "no rigid bodies".to_string() } else { streamed.join(", ") }
    )]
    Undefined { motive: String, published: String, streamed: Vec<String> },
}

impl BodyMap {
    /// Resolves names; a name Motive does not define is an error listing the ones it does.
    pub fn resolve(selection: &BodySelection, model: &ModelDef) -> Result<Self, BodyMapError> {
        if selection.0.len() > MAX_RIGID_BODIES {
            return Err(BodyMapError::TooMany(selection.0.len()));
        }
        let defined: Vec<(&str, i32)> = model.rigid_bodies().collect();
        let mut bodies = Vec::new();
        for (published, motive) in &selection.0 {
            match defined.iter().find(|(name, _)| name == motive) {
                Some((_, id)) => bodies.push((*id, published.clone())),
                None => {
                    return Err(BodyMapError::Undefined {
                        motive: motive.clone(),
                        published: published.clone(),
                        streamed: defined.iter().map(|(n, _)| n.to_string()).collect(),
                    });
                }
            }
        }
        Ok(Self { bodies })
    }
}

/// What the converter saw, for the node's summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ConversionCounts {
    pub frames: u64,
    /// Selected bodies absent from a frame or flagged untracked by Motive.
    pub untracked: u64,
    /// Selected bodies with a NaN or non-unit pose.
    pub rejected_poses: u64,
    /// Frames Motive numbered but that never arrived (frame-number jumps).
    pub missed_frames: u64,
    /// Times the frame number fell (Motive playback looping, or a restart).
    pub restarts: u64,
}

/// Turns NatNet frames of one server into mocap frames.
#[derive(Debug)]
pub struct FrameConverter {
    map: BodyMap,
    up_axis: UpAxis,
    clock: CaptureClock,
    last_pose: Vec<Pose>,
    last_frame_number: Option<i32>,
    published: u64,
    counts: ConversionCounts,
}

impl FrameConverter {
    pub fn new(map: BodyMap, up_axis: UpAxis, ticks_per_s: u64) -> Self {
        let n = map.bodies.len();
        Self {
            map,
            up_axis,
            clock: CaptureClock::new(ticks_per_s),
            last_pose: vec![Pose::IDENTITY; n],
            last_frame_number: None,
            published: 0,
            counts: ConversionCounts::default(),
        }
    }

    pub fn counts(&self) -> ConversionCounts {
        self.counts
    }

    pub fn clock(&self) -> &CaptureClock {
        &self.clock
    }

    /// The mocap frame for `frame`, received at `received_ns` on the host clock. `origin_seq`
    /// counts published frames, so downstream gap counts measure the bus, not the network.
    pub fn convert(&mut self, frame: &FrameOfData, received_ns: u64) -> MocapFrame {
        if let Some(last) = self.last_frame_number {
            if frame.frame_number < last {
                self.counts.restarts += 1;
                self.clock.reset();
                tracing::info!(
                    from = last,
                    to = frame.frame_number,
                    "NatNet frame number fell: Motive playback looped or restarted"
                );
            } else if frame.frame_number > last + 1 {
                self.counts.missed_frames += (frame.frame_number - last - 1) as u64;
            }
        }
        self.last_frame_number = Some(frame.frame_number);
        let t = &frame.timing;
        let (capture_ns, _) =
            self.clock.capture_ns(received_ns, t.camera_mid_exposure, t.camera_data_received, t.transmit);
        let mut out = MocapFrame {
            trace: TraceHeader::new(self.published, capture_ns),
            frame_number: frame.frame_number as u32 as u64,
            n_bodies: self.map.bodies.len() as u32,
            ..Default::default()
        };
        for (slot, (id, name)) in self.map.bodies.iter().enumerate() {
            let mut body = RigidBody { id: *id as u32, name: FixedName::new(name), ..Default::default() };
            match frame.rigid_bodies.iter().find(|b| b.id == *id) {
                Some(rb) if rb.tracking_valid() => match self.pose_of(rb) {
                    Some(pose) => {
                        self.last_pose[slot] = pose;
                        body.flags = SampleFlags::VALID;
                        body.mean_error_m = rb.mean_marker_error;
                    }
                    None => self.counts.rejected_poses += 1,
                },
                _ => self.counts.untracked += 1,
            }
            body.pose = self.last_pose[slot];
            out.bodies[slot] = body;
        }
        self.published += 1;
        self.counts.frames += 1;
        out
    }

    fn pose_of(&self, rb: &natnet::RigidBody) -> Option<Pose> {
        let p = rb.position.map(f64::from);
        let q = rb.orientation.map(f64::from);
        if !p.iter().chain(&q).all(|v| v.is_finite()) {
            return None;
        }
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > UNIT_NORM_TOLERANCE {
            return None;
        }
        let (translation, rotation) = self.up_axis.to_z_up(p, q.map(|v| v / norm));
        Some(Pose { translation, rotation_xyzw: rotation })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use natnet::{DataSet, RigidBodyDef};

    fn model(names: &[(&str, i32)]) -> ModelDef {
        ModelDef {
            datasets: names
                .iter()
                .map(|(n, id)| {
                    DataSet::RigidBody(RigidBodyDef {
                        name: n.to_string(),
                        id: *id,
                        parent_id: -1,
                        offset: [0.0; 3],
                        tail: 0i32.to_le_bytes().to_vec(),
                    })
                })
                .collect(),
        }
    }

    fn body(id: i32, position: [f32; 3], orientation: [f32; 4], tracked: bool) -> natnet::RigidBody {
        natnet::RigidBody { id, position, orientation, mean_marker_error: 0.0002, params: u16::from(tracked) }
    }

    fn frame(number: i32, bodies: Vec<natnet::RigidBody>) -> FrameOfData {
        let server = natnet::SyntheticServer::new(natnet::Version::V4_1, 10_000_000);
        let mut f = server.frame(number, 1.0, &[]);
        f.rigid_bodies = bodies;
        f
    }

    fn selection() -> BodySelection {
        BodySelection(vec![("hand".into(), "RightHand".into()), ("object".into(), "Mug".into())])
    }

    #[test]
    fn names_resolve_and_a_missing_one_lists_the_streamed_ones() {
        let map = BodyMap::resolve(&selection(), &model(&[("Mug", 4), ("RightHand", 9)])).unwrap();
        assert_eq!(map.bodies, vec![(9, "hand".to_string()), (4, "object".to_string())]);
        let err = BodyMap::resolve(&selection(), &model(&[("Mug", 4), ("LeftHand", 3)])).unwrap_err().to_string();
        assert!(err.contains("`RightHand`") && err.contains("Mug, LeftHand"), "{err}");
    }

    #[test]
    fn untracked_nan_and_non_unit_bodies_are_never_valid() {
        let map = BodyMap::resolve(&selection(), &model(&[("RightHand", 1), ("Mug", 2)])).unwrap();
        let mut conv = FrameConverter::new(map, UpAxis::Y, 10_000_000);
        let q = [0.0, 0.0, 0.0, 1.0];
        let good =
            conv.convert(&frame(10, vec![body(1, [0.1, 0.2, 0.3], q, true), body(2, [1.0, 0.0, 0.0], q, true)]), 5);
        assert!(good.bodies().iter().all(|b| b.is_valid()));
        // Y up -> Z up: (0.1, 0.2, 0.3) -> (0.1, -0.3, 0.2).
        let t = good.bodies()[0].pose.translation;
        assert!((t[0] - 0.1).abs() < 1e-6 && (t[1] + 0.3).abs() < 1e-6 && (t[2] - 0.2).abs() < 1e-6, "{t:?}");
        let bad = conv.convert(
            &frame(11, vec![body(1, [f32::NAN, 0.0, 0.0], q, true), body(2, [0.0; 3], [0.0, 0.0, 0.0, 2.0], true)]),
            6,
        );
        assert!(bad.bodies().iter().all(|b| !b.is_valid()));
        assert_eq!(bad.bodies()[0].pose, good.bodies()[0].pose, "last good pose kept");
        let missing = conv.convert(&frame(13, vec![body(2, [0.0; 3], q, false)]), 7);
        assert!(missing.bodies().iter().all(|b| !b.is_valid()));
        assert_eq!(missing.trace.origin_seq, 2);
        let c = conv.counts();
        assert_eq!((c.rejected_poses, c.untracked, c.missed_frames), (2, 2, 1));
        conv.convert(&frame(3, vec![]), 8);
        assert_eq!(conv.counts().restarts, 1);
    }
}

//! From approach-grasp segments to field points.

use crate::pose::FieldPose;
use bus_types::MocapFrame;
use nalgebra::{Isometry3, Translation3};

/// How a segment becomes field points (defaults from NOTES.md).
#[derive(Debug, Clone, PartialEq)]
pub struct FieldOptions {
    /// Share of the segment dropped at its start (the common rest pose), 0.10.
    pub drop_start: f64,
    /// Share dropped at its end (too close to the grasp to matter), 0.30.
    pub drop_end: f64,
    /// Points per segment after uniform arc-length resampling, 50.
    pub points: usize,
    pub hand_body: String,
    pub object_body: String,
}

impl Default for FieldOptions {
    fn default() -> Self {
        Self { drop_start: 0.10, drop_end: 0.30, points: 50, hand_body: "hand".into(), object_body: "object".into() }
    }
}

/// One trial's segment and its labels.
#[derive(Debug, Clone)]
pub struct TrialData {
    pub trial: u32,
    pub subject: u32,
    pub object_id: u32,
    pub preshape: u32,
    /// The frames from the hand leaving rest to contact (inclusive).
    pub frames: Vec<MocapFrame>,
}

/// One point of the field.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldPoint {
    pub trial: u32,
    pub subject: u32,
    pub object_id: u32,
    pub preshape: u32,
    /// Position within the retained window by arc length, in [0, 1].
    pub progress: f64,
    /// The hand in the object frame.
    pub pose: FieldPose,
    /// The trial's final wrist pose in the object frame (measured at contact).
    pub grasp: FieldPose,
}

/// One trial's hand track around its reach, for evaluating predictions along the reach as a
/// live graph makes them (every frame, in time order, from before the hand leaves rest).
#[derive(Debug, Clone, PartialEq)]
pub struct ReachTrack {
    pub trial: u32,
    pub subject: u32,
    pub object_id: u32,
    pub preshape: u32,
    /// The truth: capture times of the hand leaving rest and of contact.
    pub reach_start_ns: u64,
    pub contact_ns: u64,
    /// The trial's final wrist pose in the object frame (the field points' `grasp`).
    pub grasp: FieldPose,
    /// Capture time and the hand in the object frame (None where either body was untracked).
    pub samples: Vec<(u64, Option<FieldPose>)>,
    /// The hand's and the object's positions in the world at each sample (None where either
    /// was untracked; empty where not known): a moving object's motion told from the hand's.
    pub in_world: Vec<Option<WorldPositions>>,
}

/// The hand's and the object's positions in the world (m).
pub type WorldPositions = ([f64; 3], [f64; 3]);

/// The hand's and the object's world positions in one frame, if both are tracked and sane.
pub fn positions_in_world(frame: &MocapFrame, options: &FieldOptions) -> Option<WorldPositions> {
    let hand = body_pose(frame, &options.hand_body)?.translation.vector;
    let object = body_pose(frame, &options.object_body)?.translation.vector;
    Some(([hand.x, hand.y, hand.z], [object.x, object.y, object.z]))
}

impl ReachTrack {
    /// Progress through the reach at capture time `t_ns` (0 at the start, 1 at contact).
    pub fn progress(&self, t_ns: u64) -> f64 {
        let span = self.contact_ns.saturating_sub(self.reach_start_ns).max(1) as f64;
        (t_ns as f64 - self.reach_start_ns as f64) / span
    }
}

/// The hand in the object frame in one frame, if both are tracked and sane.
pub fn hand_in_object(frame: &MocapFrame, options: &FieldOptions) -> Option<FieldPose> {
    let pose = body_pose(frame, &options.object_body)?.inverse() * body_pose(frame, &options.hand_body)?;
    Some(FieldPose::from_isometry(&pose))
}

/// Why a trial gave no points.
#[derive(Debug, Clone, PartialEq)]
pub enum FieldSkip {
    TooFewValidFrames { trial: u32, valid: usize },
    NoMotion { trial: u32 },
}

fn body_pose(frame: &MocapFrame, name: &str) -> Option<Isometry3<f64>> {
    let body = frame.bodies().iter().find(|b| b.name.as_string() == name)?;
    if !body.is_valid() {
        return None;
    }
    body.pose.to_isometry().ok()
}

/// The field points of one trial.
pub fn trial_points(trial: &TrialData, options: &FieldOptions) -> Result<Vec<FieldPoint>, FieldSkip> {
    // Hand in the object frame on every frame where both are tracked and sane.
    let in_object: Vec<Isometry3<f64>> = trial
        .frames
        .iter()
        .filter_map(|f| Some(body_pose(f, &options.object_body)?.inverse() * body_pose(f, &options.hand_body)?))
        .collect();
    if in_object.len() < 10 {
        return Err(FieldSkip::TooFewValidFrames { trial: trial.trial, valid: in_object.len() });
    }
    let grasp = FieldPose::from_isometry(in_object.last().expect("at least 10"));
    let n = in_object.len();
    let first = ((n as f64) * options.drop_start).round() as usize;
    let last = (((n as f64) * (1.0 - options.drop_end)).round() as usize).clamp(first + 1, n - 1);
    let kept = &in_object[first..=last];
    let mut cumulative = vec![0.0];
    for w in kept.windows(2) {
        let step = (w[1].translation.vector - w[0].translation.vector).norm();
        cumulative.push(cumulative.last().unwrap() + step);
    }
    let length = *cumulative.last().unwrap();
    if length < 1e-3 {
        return Err(FieldSkip::NoMotion { trial: trial.trial });
    }
    let count = options.points.max(2);
    let mut points = Vec::with_capacity(count);
    let mut segment = 0;
    for j in 0..count {
        let target = length * j as f64 / (count - 1) as f64;
        while segment + 2 < cumulative.len() && cumulative[segment + 1] < target {
            segment += 1;
        }
        let (l0, l1) = (cumulative[segment], cumulative[segment + 1]);
        let w = if l1 > l0 { ((target - l0) / (l1 - l0)).clamp(0.0, 1.0) } else { 0.0 };
        let (a, b) = (&kept[segment], &kept[segment + 1]);
        let translation = a.translation.vector.lerp(&b.translation.vector, w);
        let rotation = a.rotation.slerp(&b.rotation, w);
        let pose = FieldPose::from_isometry(&Isometry3::from_parts(Translation3::from(translation), rotation));
        points.push(FieldPoint {
            trial: trial.trial,
            subject: trial.subject,
            object_id: trial.object_id,
            preshape: trial.preshape,
            progress: j as f64 / (count - 1) as f64,
            pose,
            grasp,
        });
    }
    Ok(points)
}

/// The field of many trials, and the trials that gave no points.
pub fn build_field(trials: &[TrialData], options: &FieldOptions) -> (Vec<FieldPoint>, Vec<FieldSkip>) {
    let mut points = Vec::new();
    let mut skipped = Vec::new();
    for trial in trials {
        match trial_points(trial, options) {
            Ok(p) => points.extend(p),
            Err(skip) => skipped.push(skip),
        }
    }
    (points, skipped)
}

#[cfg(test)]
mod tests {
    use super::*;
    use object_free_helpers::*;

    mod object_free_helpers {
        use bus_types::{MocapFrame, Pose};
        use nalgebra::{Isometry3, Vector3};

        /// A straight reach whose speed varies, with the object rotated and placed away.
        pub fn frames(n: usize) -> (Vec<MocapFrame>, Isometry3<f64>) {
            let object = Isometry3::new(Vector3::new(0.4, 0.2, 0.0), Vector3::new(0.0, 0.0, 0.8));
            let frames = (0..n)
                .map(|i| {
                    let s = (i as f64 / (n - 1) as f64).powi(2);
                    let hand = Isometry3::new(
                        Vector3::new(0.0 + 0.35 * s, 0.0 + 0.15 * s, 0.1),
                        Vector3::new(0.0, 0.0, 0.5 * s),
                    );
                    MocapFrame::of_bodies(
                        i as u64,
                        i as u64,
                        &[(1, "hand", Pose::from_isometry(&hand)), (2, "object", Pose::from_isometry(&object))],
                    )
                })
                .collect();
            (frames, object)
        }
    }

    #[test]
    fn points_are_uniform_in_arc_length_and_in_the_object_frame() {
        let (frames, object) = frames(200);
        let trial = TrialData { trial: 3, subject: 1, object_id: 13, preshape: 0, frames: frames.clone() };
        let points = trial_points(&trial, &FieldOptions::default()).unwrap();
        assert_eq!(points.len(), 50);
        let steps: Vec<f64> = points.windows(2).map(|w| w[0].pose.distance_to(&w[1].pose).0).collect();
        let mean = steps.iter().sum::<f64>() / steps.len() as f64;
        assert!(steps.iter().all(|s| (s - mean).abs() < 0.02 * mean), "uniform spacing");
        // The grasp is the contact pose in the object frame.
        let last_hand = frames.last().unwrap().bodies[0].pose.to_isometry().unwrap();
        let expected = FieldPose::from_isometry(&(object.inverse() * last_hand));
        assert!(points[0].grasp.distance_to(&expected).0 < 1e-9);
        // The first point is 10 % into the segment (by time), not the rest pose.
        let start = FieldPose::from_isometry(&(object.inverse() * frames[20].bodies[0].pose.to_isometry().unwrap()));
        assert!(points[0].pose.distance_to(&start).0 < 1e-9);
        assert!(points.iter().all(|p| p.pose.rotation_xyzw[3] >= 0.0));
    }

    #[test]
    fn untracked_and_nan_frames_are_skipped_not_used() {
        let (mut frames, _) = frames(200);
        for f in frames.iter_mut().take(195) {
            f.bodies[0].flags = bus_types::SampleFlags::empty();
        }
        frames[196].bodies[0].pose.translation[0] = f64::NAN;
        let trial = TrialData { trial: 9, subject: 0, object_id: 0, preshape: 0, frames };
        assert_eq!(
            trial_points(&trial, &FieldOptions::default()),
            Err(FieldSkip::TooFewValidFrames { trial: 9, valid: 4 })
        );
    }
}

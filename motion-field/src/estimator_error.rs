//! An object-pose estimator's error as the hand sees it in the object's frame, for training a
//! model that an estimator will feed.
//!
//! A camera estimator reports the object at `T_world_obj * B * J`: a bias `B` constant over a
//! trial (the object is placed once, and the estimator is wrong about it the same way in every
//! image) and a jitter `J` drawn per camera frame, held until the next one. The hand, expressed
//! in that frame, is `(B J)^-1 * T_obj_hand`: the whole trajectory is moved rigidly, so a rotation
//! bias also moves the hand's position, by more the farther the hand is. The paper's Gaussian
//! noise on each point (`augment`) moves points independently and never rigidly; this is the
//! model the object-pose-stub node draws from, applied to whole trials.

use crate::field::{FieldPoint, ReachTrack};
use crate::pose::FieldPose;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use std::collections::BTreeMap;
use synthetic_rig::random::Rng;

/// The error model (the stub's config gives the numbers) and how many erroneous copies of each
/// trial to add.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorError {
    /// Bias sizes, drawn uniformly per trial: translation (m) and rotation (rad).
    pub bias_translation_m: [f64; 2],
    pub bias_rotation_rad: [f64; 2],
    /// Per-camera-frame jitter sigmas.
    pub jitter_translation_m: f64,
    pub jitter_rotation_rad: f64,
    /// The camera's rate: a jitter is held for one camera period.
    pub camera_rate_hz: f64,
    /// Copies added per trial, each with its own bias.
    pub copies: usize,
    pub seed: u64,
}

impl EstimatorError {
    /// One trial's bias: a random direction and axis, sizes drawn uniformly in the ranges.
    pub fn draw_bias(&self, rng: &mut Rng) -> Isometry3<f64> {
        let [t0, t1] = self.bias_translation_m;
        let [r0, r1] = self.bias_rotation_rad;
        let translation = rng.unit_vector() * rng.uniform(t0, t1);
        let rotation = UnitQuaternion::from_scaled_axis(rng.unit_vector() * rng.uniform(r0, r1));
        Isometry3::from_parts(translation.into(), rotation)
    }

    /// One camera frame's jitter.
    pub fn draw_jitter(&self, rng: &mut Rng) -> Isometry3<f64> {
        let t = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * self.jitter_translation_m;
        let r = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * self.jitter_rotation_rad;
        Isometry3::from_parts(t.into(), UnitQuaternion::from_scaled_axis(r))
    }

    fn camera_period_ns(&self) -> u64 {
        (1e9 / self.camera_rate_hz.max(1e-3)) as u64
    }

    /// The tracks plus `copies` erroneous versions of each: per copy one bias for the whole
    /// track and its grasp, and a jitter held for each camera period of capture time. Labels
    /// and times are unchanged; the grasp moves with the bias only (it is where the hand ends,
    /// seen in the biased frame).
    pub fn augment_tracks(&self, tracks: &[&ReachTrack]) -> Vec<ReachTrack> {
        let period = self.camera_period_ns();
        let mut out = Vec::with_capacity(tracks.len() * (self.copies + 1));
        for track in tracks {
            out.push((*track).clone());
            for copy in 0..self.copies {
                let mut rng = Rng::derive(self.seed, "estimator-error", trial_stream(track.trial, copy));
                let bias = self.draw_bias(&mut rng);
                let mut erroneous = (*track).clone();
                erroneous.grasp = seen_through(&bias, &track.grasp);
                let mut camera: Option<(u64, Isometry3<f64>)> = None;
                for (t, pose) in erroneous.samples.iter_mut() {
                    let due = camera.is_none_or(|(taken, _)| t.saturating_sub(taken) >= period);
                    if due {
                        camera = Some((*t, bias * self.draw_jitter(&mut rng)));
                    }
                    if let (Some(p), Some((_, error))) = (pose.as_mut(), &camera) {
                        *p = seen_through(error, p);
                    }
                }
                out.push(erroneous);
            }
        }
        out
    }

    /// The points plus `copies` erroneous versions of each, the bias drawn once per trial and
    /// copy (so a copy of a trial is one consistently wrong object frame) and a jitter per
    /// point. Labels unchanged.
    pub fn augment_points(&self, points: &[FieldPoint]) -> Vec<FieldPoint> {
        let mut biases: BTreeMap<(u32, usize), (Isometry3<f64>, Rng)> = BTreeMap::new();
        let mut out = Vec::with_capacity(points.len() * (self.copies + 1));
        for p in points {
            out.push(p.clone());
            for copy in 0..self.copies {
                let (bias, rng) = biases.entry((p.trial, copy)).or_insert_with(|| {
                    let mut rng = Rng::derive(self.seed, "estimator-error", trial_stream(p.trial, copy));
                    (self.draw_bias(&mut rng), rng)
                });
                let error = *bias * self.draw_jitter(rng);
                let mut erroneous = p.clone();
                erroneous.pose = seen_through(&error, &p.pose);
                erroneous.grasp = seen_through(bias, &p.grasp);
                out.push(erroneous);
            }
        }
        out
    }
}

/// The random stream of one trial's copy: independent of which other trials are trained on.
fn trial_stream(trial: u32, copy: usize) -> u64 {
    (u64::from(trial) << 8) | copy as u64
}

/// A pose in the object frame, seen in the frame an estimator with error `error` reports:
/// `error^-1 * pose`.
pub fn seen_through(error: &Isometry3<f64>, pose: &FieldPose) -> FieldPose {
    FieldPose::from_isometry(&(error.inverse() * pose.to_isometry()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> EstimatorError {
        EstimatorError {
            bias_translation_m: [0.01, 0.05],
            bias_rotation_rad: [1f64.to_radians(), 5f64.to_radians()],
            jitter_translation_m: 0.0,
            jitter_rotation_rad: 0.0,
            camera_rate_hz: 30.0,
            copies: 2,
            seed: 4,
        }
    }

    fn track(trial: u32) -> ReachTrack {
        let pose = |x: f64| FieldPose { translation: [x, 0.1, 0.05], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
        ReachTrack {
            trial,
            subject: 0,
            object_id: 3,
            preshape: 1,
            reach_start_ns: 0,
            contact_ns: 1_000_000_000,
            grasp: pose(0.02),
            samples: (0..240).map(|i| (i * 4_166_667, Some(pose(0.4 - i as f64 * 0.0015)))).collect(),
            in_world: Vec::new(),
        }
    }

    #[test]
    fn a_bias_moves_a_whole_trial_rigidly_and_within_its_ranges() {
        let error = model();
        let tracks = error.augment_tracks(&[&track(7)]);
        assert_eq!(tracks.len(), 3);
        assert_eq!(tracks[0], track(7), "the clean track comes first, unchanged");
        for copy in &tracks[1..] {
            // Rigid: the distance between any two samples is kept, and so is each sample's
            // distance to the grasp.
            let at = |t: &ReachTrack, i: usize| Vector3::from(t.samples[i].1.unwrap().translation);
            let (a, b) = (at(copy, 0), at(copy, 200));
            assert!(((a - b).norm() - (at(&tracks[0], 0) - at(&tracks[0], 200)).norm()).abs() < 1e-12);
            let g = Vector3::from(copy.grasp.translation);
            assert!(
                ((a - g).norm() - (at(&tracks[0], 0) - Vector3::from(tracks[0].grasp.translation)).norm()).abs()
                    < 1e-12
            );
            // The bias itself: recover it from the grasp.
            let bias = tracks[0].grasp.to_isometry() * copy.grasp.to_isometry().inverse();
            let angle = bias.rotation.angle().to_degrees();
            assert!((1.0 - 1e-9..=5.0 + 1e-9).contains(&angle), "{angle} deg");
            assert_ne!(copy.grasp, tracks[0].grasp);
        }
        assert_ne!(tracks[1].grasp, tracks[2].grasp, "each copy draws its own bias");
        // Reproducible, and the same trial gets the same bias however it is batched.
        assert_eq!(error.augment_tracks(&[&track(7)]), tracks);
        assert_eq!(error.augment_tracks(&[&track(2), &track(7)])[3..], tracks[..]);
    }

    #[test]
    fn jitter_is_held_for_a_camera_frame_and_points_share_their_trials_bias() {
        let error = EstimatorError {
            jitter_translation_m: 0.003,
            bias_translation_m: [0.0, 0.0],
            bias_rotation_rad: [0.0, 0.0],
            copies: 1,
            ..model()
        };
        let tracks = error.augment_tracks(&[&track(1)]);
        let offset = |i: usize| {
            Vector3::from(tracks[1].samples[i].1.unwrap().translation)
                - Vector3::from(tracks[0].samples[i].1.unwrap().translation)
        };
        // 240 Hz samples, a 30 Hz camera: 8 samples share one jitter.
        assert!((offset(0) - offset(7)).norm() < 1e-12);
        assert!((offset(0) - offset(8)).norm() > 1e-6);
        // Points of one trial share its bias (zero jitter here: the same rigid move).
        let error = EstimatorError { copies: 1, ..model() };
        let points: Vec<FieldPoint> = track(5).samples[..3]
            .iter()
            .map(|(_, p)| FieldPoint {
                trial: 5,
                subject: 0,
                object_id: 3,
                preshape: 1,
                progress: 0.0,
                pose: p.unwrap(),
                grasp: track(5).grasp,
            })
            .collect();
        let out = error.augment_points(&points);
        assert_eq!(out.len(), 6);
        let bias =
            |clean: &FieldPoint, noisy: &FieldPoint| clean.pose.to_isometry() * noisy.pose.to_isometry().inverse();
        let (b0, b2) = (bias(&out[0], &out[1]), bias(&out[4], &out[5]));
        assert!(
            (b0.translation.vector - b2.translation.vector).norm() < 1e-12
                && b0.rotation.angle_to(&b2.rotation) < 1e-12
        );
    }
}

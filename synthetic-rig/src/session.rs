//! A session: trial after trial, the frames a mocap system would have measured.
//!
//! Measurement model: wrist position noise 0.15 mm per axis and orientation noise about
//! 0.2 degrees on every frame, the object likewise; occasional tracking dropouts of 10-80 ms
//! while the hand is near the object, flagged invalid (the body keeps its last measured pose,
//! as Motive streams it) and never invented.

use crate::handover::{Handover, Scene};
use crate::kinematics::TrialMotion;
use crate::protocol::{plan_session, subjects, SessionOptions, Subject, TrialPlan};
use crate::random::Rng;
use crate::speed_profile::{HumanProfile, KinematicFamily, ReachDemand};
use bus_types::{FixedName, MocapFrame, Pose, RigidBody, SampleFlags, TraceHeader, TrialAnnotation};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use object_catalogue::Catalogue;

/// Capture time of a session's first frame (2026-01-01T00:00:00Z): fixed, so the same seed
/// gives the same file.
pub const SESSION_EPOCH_NS: u64 = 1_767_225_600_000_000_000;
/// Rigid-body ids and names of the rig.
pub const HAND_BODY: (u32, &str) = (1, "hand");
pub const OBJECT_BODY: (u32, &str) = (2, "object");
/// The giver's hand in a hand-over (tracked too, as a lab would track it).
pub const GIVER_BODY: (u32, &str) = (3, "giver");

const POSITION_NOISE_M: f64 = 0.000_15;
const ORIENTATION_NOISE_RAD: f64 = 0.2 * std::f64::consts::PI / 180.0 / 1.732_050_8;
/// Share of trials with one hand dropout near the object.
const DROPOUT_PROBABILITY: f64 = 0.35;
/// The hand counts as near the object within this distance of its grasp position.
const NEAR_OBJECT_M: f64 = 0.15;

/// One trial's annotation and frames.
#[derive(Debug, Clone)]
pub struct TrialRecording {
    pub plan: TrialPlan,
    pub annotation: TrialAnnotation,
    pub frames: Vec<MocapFrame>,
    /// Frame indices (within `frames`) of the reach start and of contact.
    pub reach_start_frame: usize,
    pub contact_frame: usize,
    /// The noise-free wrist pose at every frame (for checks).
    pub truth: Vec<Isometry3<f64>>,
    /// The noise-free object pose at every frame (constant on the table; it moves in a hand-over).
    pub object_truth: Vec<Isometry3<f64>>,
    /// The hand-over, for a hand-over trial.
    pub handover: Option<Handover>,
    pub motion: TrialMotion,
}

/// Generates a session's trials one by one, in order; the same options give the same frames.
pub struct Session {
    plan: Vec<TrialPlan>,
    /// Each (object, pre-shape)'s reach demand, for human speed profiles.
    demands: std::collections::BTreeMap<(u32, u32), ReachDemand>,
    subjects: Vec<Subject>,
    options: SessionOptions,
    next_trial: usize,
    next_frame: u64,
}

impl Session {
    pub fn new(catalogue: &Catalogue, options: SessionOptions) -> Result<Session, crate::protocol::SessionError> {
        if !(options.rate_hz.is_finite() && options.rate_hz >= 30.0 && options.rate_hz <= 2000.0) {
            return Err(crate::protocol::SessionError::RateOutOfRange(options.rate_hz));
        }
        let out_of_range =
            |name, value: f64, lo, hi, range| {
                (!(value.is_finite() && (lo..=hi).contains(&value)))
                    .then_some(crate::protocol::SessionError::OutOfRange { name, value, range })
            };
        let checks = [
            out_of_range("duration_scale", options.duration_scale, 0.3, 3.0, "0.3-3"),
            out_of_range("noise_scale", options.noise_scale, 0.0, 100.0, "0-100"),
            out_of_range("dropout_share", options.dropout_share.unwrap_or(0.0), 0.0, 1.0, "0-1"),
        ];
        if let Some(error) = checks.into_iter().flatten().next() {
            return Err(error);
        }
        let plan = plan_session(catalogue, &options)?;
        let mut demands = std::collections::BTreeMap::new();
        for object in &catalogue.objects {
            // The smallest size across which a hand can close on it.
            let [x, y, z] = object.shape.half_extents();
            let smallest = 2.0 * x.min(y).min(z);
            for &preshape in &object.preshapes {
                let name = catalogue.preshapes.get(preshape as usize).map(String::as_str).unwrap_or("");
                demands.insert((object.id, preshape), ReachDemand::of_grasp(name, smallest));
            }
        }
        Ok(Session {
            subjects: subjects(options.seed, options.subjects),
            plan,
            demands,
            options,
            next_trial: 0,
            next_frame: 0,
        })
    }

    /// Number of trials the session holds.
    pub fn trial_count(&self) -> usize {
        self.plan.len()
    }

    /// The plan of every trial.
    pub fn plan(&self) -> &[TrialPlan] {
        &self.plan
    }

    /// Capture time of frame `index` of the session.
    pub fn capture_ns(&self, index: u64) -> u64 {
        SESSION_EPOCH_NS + (index as f64 * 1e9 / self.options.rate_hz).round() as u64
    }

    fn measure(&self, pose: &Isometry3<f64>, rng: &mut Rng) -> Pose {
        let scale = self.options.noise_scale;
        let dp = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * POSITION_NOISE_M * scale;
        let dr = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * ORIENTATION_NOISE_RAD * scale;
        let noisy = Isometry3::from_parts(
            Translation3::from(pose.translation.vector + dp),
            UnitQuaternion::from_scaled_axis(dr) * pose.rotation,
        );
        Pose::from_isometry(&noisy)
    }
}

/// A dropout window (frames) while the hand is near the object, in some trials.
fn dropout_window(
    truth: &[Isometry3<f64>],
    reach_start_frame: usize,
    grasp_world: &Isometry3<f64>,
    period: f64,
    probability: f64,
    rng: &mut Rng,
) -> Option<std::ops::Range<usize>> {
    if rng.unit() >= probability {
        return None;
    }
    let near: Vec<usize> = (reach_start_frame..truth.len())
        .filter(|&i| (truth[i].translation.vector - grasp_world.translation.vector).norm() < NEAR_OBJECT_M)
        .collect();
    let (Some(&first), Some(&last)) = (near.first(), near.last()) else { return None };
    let length = ((rng.uniform(0.010, 0.080) / period).round() as usize).max(1);
    let start = first + rng.below((last - first + 1).saturating_sub(length).max(1));
    Some(start..start + length)
}

impl Session {
    /// The trial's frames as the rig measures them, numbered on from the previous trial's: the
    /// hand with measurement noise (its last pose, untracked, inside `dropout`), the object.
    fn measured_frames(
        &self,
        truth: &[Isometry3<f64>],
        dropout: Option<std::ops::Range<usize>>,
        object_truth: &[Isometry3<f64>],
        giver_truth: Option<&[Isometry3<f64>]>,
        rng: &mut Rng,
    ) -> Vec<MocapFrame> {
        let first_frame = self.next_frame;
        let mut frames = Vec::with_capacity(truth.len());
        let mut last_hand = Pose::from_isometry(&truth[0]);
        for (i, true_hand) in truth.iter().enumerate() {
            let seq = first_frame + i as u64;
            let mut frame = MocapFrame {
                trace: TraceHeader::new(seq, self.capture_ns(seq)),
                frame_number: seq,
                n_bodies: if giver_truth.is_some() { 3 } else { 2 },
                ..Default::default()
            };
            let hand_tracked = !dropout.as_ref().is_some_and(|d| d.contains(&i));
            if hand_tracked {
                last_hand = self.measure(true_hand, rng);
            }
            frame.bodies[0] = RigidBody {
                id: HAND_BODY.0,
                flags: if hand_tracked { SampleFlags::VALID } else { SampleFlags::empty() },
                mean_error_m: if hand_tracked { 0.000_2 } else { 0.0 },
                reserved: 0,
                name: FixedName::new(HAND_BODY.1),
                pose: last_hand,
            };
            frame.bodies[1] = RigidBody {
                id: OBJECT_BODY.0,
                flags: SampleFlags::VALID,
                mean_error_m: 0.000_15,
                reserved: 0,
                name: FixedName::new(OBJECT_BODY.1),
                pose: self.measure(&object_truth[i], rng),
            };
            if let Some(giver) = giver_truth {
                frame.bodies[2] = RigidBody {
                    id: GIVER_BODY.0,
                    flags: SampleFlags::VALID,
                    mean_error_m: 0.000_2,
                    reserved: 0,
                    name: FixedName::new(GIVER_BODY.1),
                    pose: self.measure(&giver[i], rng),
                };
            }
            frames.push(frame);
        }
        frames
    }
}

impl Session {
    /// The motion timed by the session's kinematic family. The human profile draws from its own
    /// random stream, so a trial's path, noise and dropouts are those of the minimum-jerk session.
    fn timed(&self, motion: TrialMotion, plan: &TrialPlan) -> TrialMotion {
        let mut rng = Rng::derive(self.options.seed, "speed-profile", plan.index as u64);
        let human = match self.options.kinematics {
            KinematicFamily::MinimumJerk => false,
            KinematicFamily::Human => true,
            KinematicFamily::Mixture => rng.unit() < 0.5,
        };
        if !human {
            return motion;
        }
        let demand = self.demands.get(&(plan.grasp.object_id, plan.grasp.preshape)).copied();
        let demand = demand.unwrap_or(ReachDemand { precision: 0.5 });
        let profile = HumanProfile::draw(demand, &mut rng);
        motion.with_human_profile(profile, demand.duration_scale())
    }
}

impl Iterator for Session {
    type Item = TrialRecording;

    fn next(&mut self) -> Option<TrialRecording> {
        let plan = self.plan.get(self.next_trial)?.clone();
        self.next_trial += 1;
        let subject = &self.subjects[plan.subject as usize];
        let mut rng = Rng::derive(self.options.seed, "trial", plan.index as u64);
        let handover = (self.options.scene == Scene::Handover).then(|| {
            // The giver and the timing from a stream of their own, the reach's path from the
            // trial's, as on the table.
            let mut giver_rng = Rng::derive(self.options.seed, "handover", plan.index as u64);
            Handover::draw(&plan, &subject.start, &mut giver_rng, |grasp| {
                self.timed(TrialMotion::new(subject.start, grasp, subject, &mut rng), &plan)
            })
        });
        let (motion, object_pose, grasp_world) = match &handover {
            Some(h) => (h.receiver.clone(), h.object_at_contact, h.object_at_contact * plan.grasp.pose),
            None => {
                let motion = TrialMotion::new(subject.start, plan.grasp_world(), subject, &mut rng);
                let mut motion = self.timed(motion, &plan);
                motion.phases.reach *= self.options.duration_scale;
                (motion, plan.object_pose(), plan.grasp_world())
            }
        };
        let period = 1.0 / self.options.rate_hz;
        let n_frames = (motion.phases.total() / period).ceil() as usize + 1;
        let reach_start_frame = (motion.phases.rest / period).ceil() as usize;
        let contact_frame = ((motion.phases.contact() / period).round() as usize).min(n_frames - 1);

        let times = (0..n_frames).map(|i| i as f64 * period);
        let truth: Vec<Isometry3<f64>> = match &handover {
            Some(h) => times.clone().map(|t| h.hand_at(t)).collect(),
            None => times.clone().map(|t| motion.pose_at(t)).collect(),
        };
        let object_truth: Vec<Isometry3<f64>> = match &handover {
            Some(h) => times.clone().map(|t| h.object_at(t)).collect(),
            None => vec![object_pose; n_frames],
        };
        let giver_truth: Option<Vec<Isometry3<f64>>> =
            handover.as_ref().map(|h| times.map(|t| h.giver_at(t)).collect());
        // A dropout window (frames) while the hand is near the object, in some trials.
        let dropout_share = self.options.dropout_share.unwrap_or(DROPOUT_PROBABILITY);
        let dropout = dropout_window(&truth, reach_start_frame, &grasp_world, period, dropout_share, &mut rng);

        let first_frame = self.next_frame;
        let frames = self.measured_frames(&truth, dropout, &object_truth, giver_truth.as_deref(), &mut rng);
        self.next_frame += n_frames as u64;

        let capture = |i: usize| self.capture_ns(first_frame + i as u64);
        let annotation = TrialAnnotation {
            trace: TraceHeader::new(plan.index as u64, capture(0)),
            trial: plan.index,
            subject: plan.subject,
            object_id: plan.grasp.object_id,
            preshape: plan.grasp.preshape,
            grasp_id: plan.grasp.id,
            placement: plan.placement.index,
            rest_start_ns: capture(0),
            reach_start_ns: capture(reach_start_frame),
            contact_ns: capture(contact_frame),
            end_ns: capture(n_frames - 1),
            object_yaw_rad: plan.object_yaw,
            grasp_in_object: Pose::from_isometry(&plan.grasp.pose),
            object_in_world: Pose::from_isometry(&object_pose),
        };
        Some(TrialRecording {
            plan,
            annotation,
            frames,
            reach_start_frame,
            contact_frame,
            truth,
            object_truth,
            handover,
            motion,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn session(trials: usize, seed: u64) -> Vec<TrialRecording> {
        let options = SessionOptions { seed, max_trials: Some(trials), ..Default::default() };
        Session::new(&Catalogue::ycb(), options).unwrap().collect()
    }

    fn speeds(trial: &TrialRecording, rate: f64) -> Vec<f64> {
        trial.truth.windows(2).map(|w| (w[1].translation.vector - w[0].translation.vector).norm() * rate).collect()
    }

    #[test]
    fn reach_kinematics_match_the_published_statistics() {
        let trials = session(300, 11);
        let rate = 240.0;
        let mut peak_ratios = Vec::new();
        for trial in &trials {
            let m = &trial.motion;
            let v = speeds(trial, rate);
            let reach = &v[trial.reach_start_frame..trial.contact_frame];
            let (peak_index, peak) =
                reach.iter().enumerate().fold((0, 0.0), |best, (i, &s)| if s > best.1 { (i, s) } else { best });
            let expected = 1.875 * m.path_length() / m.phases.reach;
            peak_ratios.push(peak / expected);
            assert!(
                (peak / expected - 1.0).abs() <= 0.15,
                "trial {}: peak {peak:.3} m/s vs 1.875 D/T = {expected:.3}",
                trial.plan.index
            );
            let peak_time = (peak_index as f64 + 0.5) / rate / m.phases.reach;
            assert!(
                (0.35..=0.55).contains(&peak_time),
                "trial {}: peak at {peak_time:.2} of the reach",
                trial.plan.index
            );
            // Low-velocity phase: after the via-point the hand moves slowly.
            let late_start = ((m.via_time() * m.phases.reach) * rate) as usize;
            let late_max = reach[late_start.min(reach.len() - 1)..].iter().cloned().fold(0.0, f64::max);
            assert!(late_max < 0.5 * peak, "trial {}: late speed {late_max:.3} vs peak {peak:.3}", trial.plan.index);
            // Durations in range.
            assert!((0.55..=1.5).contains(&m.phases.reach));
            // Every reach ends on its grasp: within 2 mm and 1 degree, measured with noise.
            let grasp = trial.plan.grasp_world();
            let contact = &trial.frames[trial.contact_frame].bodies[0];
            if contact.is_valid() {
                let measured = contact.pose.to_isometry().unwrap();
                assert!((measured.translation.vector - grasp.translation.vector).norm() < 0.002);
                assert!(measured.rotation.angle_to(&grasp.rotation).to_degrees() < 1.0);
            }
            let exact = m.pose_at(m.phases.contact());
            assert!((exact.translation.vector - grasp.translation.vector).norm() < 1e-9);
            assert!(exact.rotation.angle_to(&grasp.rotation) < 1e-9);
        }
        let mean_ratio = peak_ratios.iter().sum::<f64>() / peak_ratios.len() as f64;
        assert!((mean_ratio - 1.0).abs() < 0.1, "mean peak ratio {mean_ratio}");
    }

    #[test]
    fn rotation_leads_translation() {
        let trials = session(100, 5);
        let (mut rotation_mid, mut translation_mid) = (0.0, 0.0);
        for trial in &trials {
            let m = &trial.motion;
            let grasp = trial.plan.grasp_world();
            let p = m.phases;
            let at = |frac: f64| m.pose_at(p.rest + frac * p.reach);
            let start_dist = (trial.truth[0].translation.vector - grasp.translation.vector).norm();
            let start_angle = trial.truth[0].rotation.angle_to(&grasp.rotation).max(1e-6);
            let mid = at(0.5);
            translation_mid += 1.0 - (mid.translation.vector - grasp.translation.vector).norm() / start_dist;
            rotation_mid += 1.0 - mid.rotation.angle_to(&grasp.rotation) / start_angle;
            // When the rotation is done (but for the wobble) the hand is still travelling.
            assert!((0.7..=0.9).contains(&m.rotation_end()));
            let late = at(m.rotation_end());
            assert!(late.rotation.angle_to(&grasp.rotation).to_degrees() < 5.0);
            assert!((late.translation.vector - grasp.translation.vector).norm() > 0.000_5);
        }
        assert!(
            rotation_mid > translation_mid,
            "mid-reach: rotation {rotation_mid:.1} vs translation {translation_mid:.1} (sums over trials)"
        );
    }

    #[test]
    fn dropouts_are_flagged_short_and_near_the_object() {
        let trials = session(200, 7);
        let mut with_dropout = 0;
        for trial in &trials {
            let invalid: Vec<usize> =
                (0..trial.frames.len()).filter(|&i| !trial.frames[i].bodies[0].is_valid()).collect();
            if invalid.is_empty() {
                continue;
            }
            with_dropout += 1;
            let span = (invalid.last().unwrap() - invalid.first().unwrap() + 1) as f64 / 240.0;
            assert!(span <= 0.081 && invalid.len() as f64 / 240.0 >= 0.004, "dropout of {span} s");
            let grasp = trial.plan.grasp_world().translation.vector;
            for &i in &invalid {
                assert!((trial.truth[i].translation.vector - grasp).norm() < NEAR_OBJECT_M + 1e-9);
                // Not invented: an invalid body repeats the last measured pose.
                assert_eq!(trial.frames[i].bodies[0].pose, trial.frames[invalid[0] - 1].bodies[0].pose);
            }
        }
        assert!((40..=100).contains(&with_dropout), "{with_dropout} of 200 trials have a dropout");
    }

    #[test]
    fn same_seed_same_frames_and_continuous_clock() {
        let a = session(5, 3);
        let b = session(5, 3);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.frames, y.frames);
            assert_eq!(x.annotation, y.annotation);
        }
        let all: Vec<&MocapFrame> = a.iter().flat_map(|t| t.frames.iter()).collect();
        assert!(all
            .windows(2)
            .all(|w| w[1].frame_number == w[0].frame_number + 1 && w[1].trace.capture_ns > w[0].trace.capture_ns));
        assert_ne!(session(1, 4)[0].frames, a[0].frames);
    }
}

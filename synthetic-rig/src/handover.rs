//! Hand-over trials: a giver carries the object to the receiver, who reaches for it while it
//! moves, grasps it, and carries it away.
//!
//! What the rig does (sources and limits in `synthetic-rig/KINEMATICS.md`, "Hand-overs"):
//! - The giver's hand holds the object beyond the hand-over point (on the giver's side, lower,
//!   turned by up to 30 degrees) and carries it there along an arched minimum-jerk path in
//!   0.9-1.3 s; the object then sways a few millimetres in the giver's hand.
//! - The receiver sets off 0.15-0.45 s after the giver (Basili et al. 2009: the receiver reacts
//!   to the giver's movement), and reaches contact within 0.15 s before to 0.3 s after the object
//!   arrives. Its reach is the table reach to where the object will be at contact, locked onto
//!   the object as it approaches: the hand follows the object's remaining motion in proportion
//!   to its progress, so at contact it holds the grasp on the object exactly.
//! - At contact the receiver holds the object; the giver lets go 0.1-0.25 s later and draws its
//!   hand back; the receiver carries the object back to its rest.

use crate::kinematics::{min_jerk, TrialMotion};
use crate::protocol::TrialPlan;
use crate::random::Rng;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use std::f64::consts::PI;

/// Which trials a session holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scene {
    /// The object stands on the table (the protocol's placements).
    #[default]
    Table,
    /// A giver hands the object over (it moves until contact, then goes with the hand).
    Handover,
}

impl Scene {
    /// The name on the command line and in a pipeline file.
    pub fn name(self) -> &'static str {
        match self {
            Scene::Table => "table",
            Scene::Handover => "handover",
        }
    }

    /// The scene of a name (`table`, `handover`).
    pub fn from_name(name: &str) -> Option<Self> {
        [Scene::Table, Scene::Handover].into_iter().find(|s| s.name() == name)
    }
}

/// The giver's transport of the object to the hand-over point.
#[derive(Debug, Clone)]
pub struct GiverMotion {
    from: Isometry3<f64>,
    to: Isometry3<f64>,
    /// When the transport starts and how long it takes (s from the trial's start).
    pub start_s: f64,
    pub duration_s: f64,
    arch_m: f64,
    sway_axis: Unit<Vector3<f64>>,
    sway_m: f64,
    sway_rad: f64,
    sway_hz: f64,
}

impl GiverMotion {
    /// The giver's transport for `plan`: to the plan's placement raised 10-25 cm above the
    /// table (its yaw, a tilt of up to 6 degrees), from 30-45 cm farther from the receiver's
    /// start `receiver` and lower.
    fn draw(plan: &TrialPlan, receiver: &Vector3<f64>, rng: &mut Rng) -> Self {
        let table = plan.object_pose();
        let lift = rng.uniform(0.10, 0.25);
        let tilt_axis = Vector3::new(rng.normal(), rng.normal(), 0.0).try_normalize(1e-9).unwrap_or(Vector3::x());
        let tilt = UnitQuaternion::from_scaled_axis(tilt_axis * rng.uniform(0.0, 6.0).to_radians());
        let to = Isometry3::from_parts(
            Translation3::from(table.translation.vector + Vector3::z() * lift),
            tilt * table.rotation,
        );
        let away = (to.translation.vector - receiver).xy().try_normalize(1e-9).unwrap_or(nalgebra::Vector2::y());
        let back = rng.uniform(0.30, 0.45);
        let from_position = to.translation.vector + Vector3::new(away.x, away.y, 0.0) * back
            - Vector3::z() * rng.uniform(0.05, 0.12).min(lift);
        let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, rng.uniform(-30.0, 30.0).to_radians());
        Self {
            from: Isometry3::from_parts(Translation3::from(from_position), turn * to.rotation),
            to,
            start_s: rng.uniform(0.3, 0.6),
            duration_s: rng.uniform(0.9, 1.3),
            arch_m: rng.uniform(0.03, 0.06),
            sway_axis: Unit::new_normalize(rng.unit_vector()),
            sway_m: rng.uniform(0.002, 0.005),
            sway_rad: rng.uniform(0.5, 1.5).to_radians(),
            sway_hz: rng.uniform(0.8, 1.5),
        }
    }

    /// When the object arrives at the hand-over point (s from the trial's start).
    pub fn arrival_s(&self) -> f64 {
        self.start_s + self.duration_s
    }

    /// The object's pose in the giver's hand at `t`.
    pub fn pose_at(&self, t: f64) -> Isometry3<f64> {
        if t <= self.start_s {
            return self.from;
        }
        if t < self.arrival_s() {
            let s = min_jerk((t - self.start_s) / self.duration_s);
            let (a, b) = (self.from.translation.vector, self.to.translation.vector);
            let position = a + (b - a) * s + Vector3::z() * self.arch_m * (PI * s).sin();
            return Isometry3::from_parts(Translation3::from(position), self.from.rotation.slerp(&self.to.rotation, s));
        }
        // Held out: a sway that grows in over 0.3 s, so speed stays continuous at arrival.
        let held = t - self.arrival_s();
        let swing = (held / 0.3).min(1.0) * (2.0 * PI * self.sway_hz * held).sin();
        Isometry3::from_parts(
            Translation3::from(self.to.translation.vector + self.sway_axis.into_inner() * self.sway_m * swing),
            UnitQuaternion::from_axis_angle(&self.sway_axis, self.sway_rad * swing) * self.to.rotation,
        )
    }
}

/// One hand-over trial: the giver's transport, the receiver's reach, contact and release.
#[derive(Debug, Clone)]
pub struct Handover {
    pub giver: GiverMotion,
    /// The receiver's reach: its rest lasts until the receiver sets off, its reach ends at contact
    /// on the object's pose at contact.
    pub receiver: TrialMotion,
    grasp_in_object: Isometry3<f64>,
    /// The object's pose at contact.
    pub object_at_contact: Isometry3<f64>,
    /// The giver's hand in the object frame while it holds the object.
    giver_grip: Isometry3<f64>,
    release_s: f64,
    retract: Vector3<f64>,
}

impl Handover {
    /// Draws the giver and the timing from `rng` (the trial's own hand-over stream), then the
    /// receiver's reach with `reach` (given the start and the grasp in the world, it draws the
    /// path from the trial's stream, as a table trial does).
    pub fn draw(
        plan: &TrialPlan,
        receiver_start: &Isometry3<f64>,
        rng: &mut Rng,
        reach: impl FnOnce(Isometry3<f64>) -> TrialMotion,
    ) -> Self {
        let giver = GiverMotion::draw(plan, &receiver_start.translation.vector, rng);
        let sets_off = giver.start_s + rng.uniform(0.15, 0.45);
        let contact = (giver.arrival_s() + rng.uniform(-0.15, 0.30)).clamp(sets_off + 0.6, sets_off + 1.6);
        let object_at_contact = giver.pose_at(contact);
        let mut receiver = reach(object_at_contact * plan.grasp.pose);
        receiver.phases.rest = sets_off;
        receiver.phases.reach = contact - sets_off;
        // The giver holds the object from the far side, 4-6 cm beyond its centre.
        let toward = object_at_contact
            .inverse_transform_vector(&(receiver_start.translation.vector - object_at_contact.translation.vector));
        let far_side = -toward.xy().try_normalize(1e-9).unwrap_or(nalgebra::Vector2::x());
        let giver_grip = Isometry3::translation(far_side.x * 0.10, far_side.y * 0.10, 0.05);
        let retract =
            object_at_contact.transform_vector(&Vector3::new(far_side.x, far_side.y, 0.0)) * 0.25 - Vector3::z() * 0.15;
        Self {
            giver,
            receiver,
            grasp_in_object: plan.grasp.pose,
            object_at_contact,
            giver_grip,
            release_s: contact + rng.uniform(0.10, 0.25),
            retract,
        }
    }

    /// Time of contact (s from the trial's start).
    pub fn contact_s(&self) -> f64 {
        self.receiver.phases.contact()
    }

    /// The receiver's wrist at `t`: the table reach, locked onto the object's remaining motion
    /// as it progresses; after contact the hold and the return.
    pub fn hand_at(&self, t: f64) -> Isometry3<f64> {
        let table = self.receiver.pose_at(t);
        let p = self.receiver.phases;
        if t <= p.rest || t >= p.contact() {
            return table;
        }
        let lock = min_jerk((t - p.rest) / p.reach);
        let followed = self.giver.pose_at(t) * self.object_at_contact.inverse() * table;
        Isometry3::from_parts(
            Translation3::from(table.translation.vector.lerp(&followed.translation.vector, lock)),
            table.rotation.slerp(&followed.rotation, lock),
        )
    }

    /// The object at `t`: in the giver's hand until contact, then in the receiver's.
    pub fn object_at(&self, t: f64) -> Isometry3<f64> {
        if t < self.contact_s() {
            self.giver.pose_at(t)
        } else {
            self.hand_at(t) * self.grasp_in_object.inverse()
        }
    }

    /// The giver's wrist at `t`: on the object until it lets go, then drawn back over 0.6 s.
    pub fn giver_at(&self, t: f64) -> Isometry3<f64> {
        if t <= self.release_s {
            return self.object_at(t) * self.giver_grip;
        }
        let held = self.object_at(self.release_s) * self.giver_grip;
        let s = min_jerk((t - self.release_s) / 0.6);
        Isometry3::from_parts(Translation3::from(held.translation.vector + self.retract * s), held.rotation)
    }
}

#[cfg(test)]
mod tests {
    use crate::{Scene, Session, SessionOptions, TrialRecording};
    use object_catalogue::Catalogue;

    fn session(scene: Scene, trials: usize, seed: u64) -> Vec<TrialRecording> {
        let options = SessionOptions { seed, max_trials: Some(trials), scene, ..Default::default() };
        Session::new(&Catalogue::ycb(), options).unwrap().collect()
    }

    #[test]
    fn the_object_is_carried_to_the_receiver_who_grasps_it_and_takes_it_away() {
        for trial in session(Scene::Handover, 60, 4) {
            let h = trial.handover.as_ref().expect("a hand-over trial");
            let (start, contact) = (trial.reach_start_frame, trial.contact_frame);
            let o = &trial.object_truth;
            // The object travels 30 cm or more in the giver's hand, and the receiver sets off
            // after the giver did.
            let carried = (o[contact].translation.vector - o[0].translation.vector).norm();
            assert!(carried > 0.25, "trial {}: carried {carried:.2} m", trial.plan.index);
            assert!(h.receiver.phases.rest > h.giver.start_s);
            // The object still moves while the receiver reaches: it is not at rest at the start.
            let moved_in_reach = (o[contact].translation.vector - o[start].translation.vector).norm();
            assert!(moved_in_reach > 0.01, "trial {}: {moved_in_reach:.3} m", trial.plan.index);
            // At contact the wrist is on the grasp, on the object where it is then.
            let on_object = o[contact].inverse() * trial.truth[contact];
            assert!((on_object.translation.vector - trial.plan.grasp.pose.translation.vector).norm() < 1e-3);
            assert!(on_object.rotation.angle_to(&trial.plan.grasp.pose.rotation) < 0.01);
            // After contact it stays in the hand, through the hold and the return.
            for (object, hand) in o.iter().zip(&trial.truth).skip(contact + 1) {
                let held = object.inverse() * hand;
                assert!((held.translation.vector - trial.plan.grasp.pose.translation.vector).norm() < 1e-9);
            }
            let end = trial.truth.len() - 1;
            assert!((o[end].translation.vector - o[contact].translation.vector).norm() > 0.1, "taken away");
            // Three bodies are tracked: the receiver's hand, the object, the giver's hand; the
            // giver lets go and draws back.
            assert_eq!(trial.frames[0].n_bodies, 3);
            let giver = |i: usize| trial.frames[i].bodies[2].pose.to_isometry().unwrap().translation.vector;
            let object = |i: usize| trial.frames[i].bodies[1].pose.to_isometry().unwrap().translation.vector;
            assert!((giver(0) - object(0)).norm() < 0.15);
            assert!((giver(end) - object(end)).norm() > 0.2);
            // The annotation's object pose is the object's at contact.
            let annotated = trial.annotation.object_in_world.to_isometry().unwrap();
            assert!((annotated.translation.vector - o[contact].translation.vector).norm() < 2e-3);
        }
    }

    #[test]
    fn table_trials_are_unchanged_by_the_scene_option() {
        let table = session(Scene::Table, 3, 4);
        assert!(table.iter().all(|t| t.handover.is_none() && t.frames[0].n_bodies == 2));
        assert!(table.iter().all(|t| t.object_truth.iter().all(|o| *o == t.object_truth[0])));
    }
}

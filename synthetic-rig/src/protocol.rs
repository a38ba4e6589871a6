//! The capture protocol: subjects, placements, and which grasp each trial reaches.
//!
//! 16 placements (rays at 20, 40, ... 160 degrees x 0.30 m and 0.60 m from the start), 8
//! subjects with a style each, every (pair, grasp) reached once. The object's yaw is random per
//! trial, drawn among the yaws from which the subject can approach the grasp from their own
//! side (a real subject does not reach around the object): the grasp's approach axis, seen from
//! above, must point away from the subject within 80 degrees, unless it is mostly vertical.

use crate::grasps::{generate_grasps, Grasp};
use crate::random::Rng;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use object_catalogue::Catalogue;
use std::f64::consts::PI;

/// A virtual subject's style.
#[derive(Debug, Clone, PartialEq)]
pub struct Subject {
    pub id: u32,
    /// Scales the reach duration, in [0.85, 1.15].
    pub speed_factor: f64,
    /// Lateral path bump as a fraction of the distance, in [0.02, 0.06].
    pub curvature: f64,
    /// Side and strength of the lateral bump, in +-[0.6, 1].
    pub lateral_bias: f64,
    /// Lift of the path above the straight line (m), in [0.03, 0.08].
    pub lift: f64,
    /// The subject's rest pose of the wrist.
    pub start: Isometry3<f64>,
}

/// Where the object stands for a trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Index 0..16.
    pub index: u32,
    pub ray_deg: f64,
    pub distance_m: f64,
}

impl Placement {
    /// The 16 placements of the protocol.
    pub fn all() -> Vec<Placement> {
        let mut out = Vec::new();
        for (r, ray) in (1..=8).map(|k| k as f64 * 20.0).enumerate() {
            for (d, distance) in [0.30, 0.60].into_iter().enumerate() {
                out.push(Placement { index: (r * 2 + d) as u32, ray_deg: ray, distance_m: distance });
            }
        }
        out
    }

    /// The object's position on the table (world frame, start at the origin).
    pub fn position(&self) -> Vector3<f64> {
        let a = self.ray_deg.to_radians();
        Vector3::new(self.distance_m * a.cos(), self.distance_m * a.sin(), 0.0)
    }
}

/// One planned trial.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialPlan {
    pub index: u32,
    pub subject: u32,
    pub grasp: Grasp,
    pub placement: Placement,
    pub object_yaw: f64,
}

impl TrialPlan {
    /// The object's pose in the world.
    pub fn object_pose(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.placement.position()),
            UnitQuaternion::from_euler_angles(0.0, 0.0, self.object_yaw),
        )
    }

    /// The grasp's wrist pose in the world.
    pub fn grasp_world(&self) -> Isometry3<f64> {
        self.object_pose() * self.grasp.pose
    }
}

/// What a session covers.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionOptions {
    pub seed: u64,
    pub subjects: u32,
    /// Objects to include (names or short names); all when empty.
    pub objects: Vec<String>,
    pub grasps_per_pair: usize,
    /// Keep only the first this many trials of the shuffled plan.
    pub max_trials: Option<usize>,
    /// Frame rate (120, 240 or 360 Hz).
    pub rate_hz: f64,
    /// The reaches' speed profiles.
    pub kinematics: crate::KinematicFamily,
    /// Scales every reach's duration (1: the rig's; under 1 faster reaches).
    pub duration_scale: f64,
    /// Scales the marker-level measurement noise (1: the rig's 0.15 mm, 0.2 degrees).
    pub noise_scale: f64,
    /// Share of trials with a tracking dropout near the object (None: the rig's 35 %).
    pub dropout_share: Option<f64>,
    /// On the table, or handed over (a hand-over's timing is the giver's: `duration_scale` does
    /// not apply to it).
    pub scene: crate::Scene,
}

impl Default for SessionOptions {
    fn default() -> Self {
        Self {
            seed: 1,
            subjects: 8,
            objects: Vec::new(),
            grasps_per_pair: 100,
            max_trials: None,
            rate_hz: 240.0,
            kinematics: crate::KinematicFamily::MinimumJerk,
            duration_scale: 1.0,
            noise_scale: 1.0,
            dropout_share: None,
            scene: crate::Scene::Table,
        }
    }
}

/// The subjects of a session.
pub fn subjects(seed: u64, count: u32) -> Vec<Subject> {
    (0..count)
        .map(|id| {
            let mut rng = Rng::derive(seed, "subject", id as u64);
            let offset = Vector3::new(rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-0.01, 0.02));
            // Palm down, fingers forward (+y), the thumb to the left.
            let palm_down = UnitQuaternion::from_basis_unchecked(&[-Vector3::z(), -Vector3::x(), Vector3::y()]);
            let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, rng.uniform(-10.0, 10.0).to_radians());
            let side = if id % 2 == 0 { 1.0 } else { -1.0 };
            Subject {
                id,
                speed_factor: rng.uniform(0.85, 1.15),
                curvature: rng.uniform(0.02, 0.06),
                lateral_bias: side * rng.uniform(0.6, 1.0),
                lift: rng.uniform(0.03, 0.08),
                start: Isometry3::from_parts(
                    Translation3::from(Vector3::new(0.0, 0.0, 0.08) + offset),
                    yaw * palm_down,
                ),
            }
        })
        .collect()
}

/// A yaw from which `subject` can approach `grasp` at `placement` from their own side.
fn feasible_yaw(grasp: &Grasp, placement: &Placement, subject: &Subject, rng: &mut Rng) -> f64 {
    let approach = grasp.approach();
    let horizontal = (approach.x.powi(2) + approach.y.powi(2)).sqrt();
    let away = (placement.position() - subject.start.translation.vector).xy().normalize();
    for _ in 0..1000 {
        let yaw = rng.uniform(0.0, 2.0 * PI);
        if horizontal < 0.5 {
            return yaw;
        }
        let (s, c) = yaw.sin_cos();
        let world =
            nalgebra::Vector2::new(c * approach.x - s * approach.y, s * approach.x + c * approach.y) / horizontal;
        if world.dot(&away) >= 80f64.to_radians().cos() {
            return yaw;
        }
    }
    // Every approach direction points away from the subject for some yaw: unreachable.
    unreachable!("no feasible yaw in 1000 draws")
}

/// The shuffled plan of every trial of a session.
/// Why a session cannot be made from its options.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SessionError {
    #[error("unknown object `{name}`; the catalogue has: {known}")]
    UnknownObject { name: String, known: String },
    #[error("a session needs at least one subject")]
    NoSubjects,
    #[error("frame rate {0} Hz is out of range; use 120, 240 or 360")]
    RateOutOfRange(f64),
    #[error("unknown kinematic family `{0}`; use minimum-jerk, human or mixture")]
    UnknownKinematics(String),
    #[error("unknown scene `{0}`; use table or handover")]
    UnknownScene(String),
    #[error("{name} = {value} is out of range ({range})")]
    OutOfRange { name: &'static str, value: f64, range: &'static str },
}

pub fn plan_session(catalogue: &Catalogue, options: &SessionOptions) -> Result<Vec<TrialPlan>, SessionError> {
    let mut objects = Vec::new();
    if options.objects.is_empty() {
        objects.extend(catalogue.objects.iter());
    } else {
        for name in &options.objects {
            let object = catalogue.object(name).ok_or_else(|| SessionError::UnknownObject {
                name: name.clone(),
                known: catalogue.objects.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", "),
            })?;
            objects.push(object);
        }
    }
    if options.subjects == 0 {
        return Err(SessionError::NoSubjects);
    }
    let subjects = subjects(options.seed, options.subjects);
    let mut grasps: Vec<Grasp> = Vec::new();
    for object in objects {
        for &preshape in &object.preshapes {
            grasps.extend(generate_grasps(object, preshape, catalogue, options.grasps_per_pair, options.seed));
        }
    }
    let mut rng = Rng::derive(options.seed, "plan", 0);
    rng.shuffle(&mut grasps);
    let placements = Placement::all();
    let mut plan = Vec::with_capacity(grasps.len());
    for (index, grasp) in grasps.into_iter().enumerate() {
        let subject = &subjects[index % subjects.len()];
        // Every subject meets every placement: step the placement by one each round of subjects.
        let placement = placements[(index + index / subjects.len()) % placements.len()];
        let mut trial_rng = Rng::derive(options.seed, "yaw", index as u64);
        let object_yaw = feasible_yaw(&grasp, &placement, subject, &mut trial_rng);
        plan.push(TrialPlan { index: index as u32, subject: subject.id, grasp, placement, object_yaw });
    }
    if let Some(max) = options.max_trials {
        plan.truncate(max);
    }
    Ok(plan)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_protocol_has_4200_trials_balanced_over_subjects_and_placements() {
        let catalogue = Catalogue::ycb();
        let plan = plan_session(&catalogue, &SessionOptions::default()).unwrap();
        assert_eq!(plan.len(), 4200);
        let mut per_subject = [0; 8];
        let mut per_placement = [0; 16];
        for t in &plan {
            per_subject[t.subject as usize] += 1;
            per_placement[t.placement.index as usize] += 1;
        }
        assert!(per_subject.iter().all(|&n| n == 525));
        assert!(per_placement.iter().all(|&n| (260..=265).contains(&n)), "{per_placement:?}");
        let mut pairs = std::collections::BTreeSet::new();
        for t in &plan {
            pairs.insert((t.subject, t.placement.index));
        }
        assert_eq!(pairs.len(), 8 * 16, "every subject meets every placement");
        let distinct: std::collections::BTreeSet<(u32, u32, u32)> =
            plan.iter().map(|t| (t.grasp.object_id, t.grasp.preshape, t.grasp.id)).collect();
        assert_eq!(distinct.len(), 4200, "every (pair, grasp) once");
    }

    #[test]
    fn placements_are_the_protocols() {
        let all = Placement::all();
        assert_eq!(all.len(), 16);
        assert!(all
            .iter()
            .all(|p| p.ray_deg >= 20.0 && p.ray_deg <= 160.0 && (p.distance_m == 0.3 || p.distance_m == 0.6)));
        assert!((all[1].position().norm() - 0.6).abs() < 1e-12);
    }

    #[test]
    fn unknown_object_is_named() {
        let catalogue = Catalogue::ycb();
        let options = SessionOptions { objects: vec!["teapot".into()], ..Default::default() };
        assert!(plan_session(&catalogue, &options).unwrap_err().to_string().contains("unknown object `teapot`"));
    }
}

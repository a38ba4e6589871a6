//! Reach kinematics, frozen in NOTES.md before anything is measured.
//!
//! A trial is rest -> reach -> contact hold -> return. The reach transports the wrist along a
//! curved path (a cubic Bezier with a path bump and a lift) to a pre-grasp via-point 5-10 cm
//! back along the grasp's approach axis, then straight along that axis to the grasp. Progress
//! along the path follows a minimum-jerk-shaped profile that passes the via-point at 75-85 % of
//! the reach with a low approach speed (a quintic Hermite through the via-point, C2
//! everywhere). Orientation slerps to the grasp on a minimum-jerk profile that ends at 70-90 %
//! of the reach (rotation leads translation), plus a 2-5 degree wobble that vanishes at both
//! ends, so the reach ends exactly on the commanded grasp.

use crate::protocol::Subject;
use crate::random::Rng;
use crate::speed_profile::HumanProfile;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use std::f64::consts::PI;

/// Minimum-jerk position profile `s(t) = 10t^3 - 15t^4 + 6t^5` on [0, 1].
pub fn min_jerk(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// Quintic Hermite from (p0, v0, a0) to (p1, v1, a1) over duration `h`, at local time `t`.
#[allow(clippy::too_many_arguments)] // the formula's own parameters, named as in it
fn quintic(p0: f64, v0: f64, a0: f64, p1: f64, v1: f64, a1: f64, h: f64, t: f64) -> f64 {
    let s = (t / h).clamp(0.0, 1.0);
    let (s2, s3, s4, s5) = (s * s, s * s * s, s.powi(4), s.powi(5));
    let h00 = 1.0 - 10.0 * s3 + 15.0 * s4 - 6.0 * s5;
    let h10 = s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5;
    let h20 = 0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5;
    let h01 = 10.0 * s3 - 15.0 * s4 + 6.0 * s5;
    let h11 = -4.0 * s3 + 7.0 * s4 - 3.0 * s5;
    let h21 = 0.5 * s3 - s4 + 0.5 * s5;
    h00 * p0 + h10 * v0 * h + h20 * a0 * h * h + h01 * p1 + h11 * v1 * h + h21 * a1 * h * h
}

/// The durations of a trial's phases (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phases {
    pub rest: f64,
    pub reach: f64,
    pub hold: f64,
    pub ret: f64,
}

impl Phases {
    pub fn total(&self) -> f64 {
        self.rest + self.reach + self.hold + self.ret
    }
    /// Time of contact (end of the reach) from the trial's start.
    pub fn contact(&self) -> f64 {
        self.rest + self.reach
    }
}

/// Everything that fixes one trial's motion.
#[derive(Debug, Clone)]
pub struct TrialMotion {
    pub phases: Phases,
    start: Isometry3<f64>,
    grasp: Isometry3<f64>,
    /// Path samples (position, cumulative arc length) from start to grasp.
    path: Vec<(Vector3<f64>, f64)>,
    /// Fraction of the path length at the via-point, and when it is passed (fraction of T).
    via_fraction: f64,
    via_time: f64,
    /// Reach-time fraction at which the rotation is complete.
    rotation_end: f64,
    wobble_axis: Unit<Vector3<f64>>,
    wobble_amplitude: f64,
    wobble_frequency: f64,
    wobble_phase: f64,
    return_lift: f64,
    /// A human speed profile in place of the via-point profile (the `human` family).
    human: Option<HumanProfile>,
}

const PATH_SAMPLES: usize = 400;

impl TrialMotion {
    /// Draws a trial's motion for `subject` from `start` to `grasp` (world frame), the grasp's
    /// approach axis being the hand frame's x.
    pub fn new(start: Isometry3<f64>, grasp: Isometry3<f64>, subject: &Subject, rng: &mut Rng) -> Self {
        let reach = ((0.9 + 0.12 * rng.normal()) * subject.speed_factor).clamp(0.55, 1.5);
        let phases =
            Phases { rest: rng.uniform(0.3, 0.6), reach, hold: rng.uniform(0.25, 0.45), ret: rng.uniform(0.6, 0.9) };
        let p0 = start.translation.vector;
        let g = grasp.translation.vector;
        let approach = grasp.rotation * Vector3::x();
        let straight = (g - p0).norm();
        let via_time = rng.uniform(0.75, 0.85);
        // 5-10 cm back along the approach axis, but no more than a low-velocity approach
        // covers after the via-point (a smooth stop from under half the peak speed): on near
        // placements this shortens the final approach to about 3 cm.
        let via_back = rng.uniform(0.05, 0.10).min(0.45 * (1.0 - via_time) * straight);
        let v = g - approach * via_back;
        // Path bump: lateral (the subject's bias and curvature) and a lift, peaking mid-way.
        let direction = (v - p0).normalize();
        let mut lateral = direction.cross(&Vector3::z());
        if lateral.norm() < 1e-6 {
            lateral = Vector3::x();
        }
        let lateral = lateral.normalize();
        let bump = straight * subject.curvature * subject.lateral_bias;
        let lift = subject.lift * rng.uniform(0.8, 1.2);
        // A control point's offset d moves a cubic Bezier by at most 4/9 d.
        let c1 = p0 + (v - p0) / 3.0 + (lateral * bump + Vector3::z() * lift) * 2.25;
        let c2 = v - approach * ((v - p0).norm() / 3.0);
        let mut path = Vec::with_capacity(PATH_SAMPLES * 2);
        let mut length = 0.0;
        let mut previous = p0;
        for i in 0..=PATH_SAMPLES {
            let u = i as f64 / PATH_SAMPLES as f64;
            let w = 1.0 - u;
            let point = p0 * w * w * w + c1 * 3.0 * w * w * u + c2 * 3.0 * w * u * u + v * u * u * u;
            length += (point - previous).norm();
            previous = point;
            path.push((point, length));
        }
        let via_length = length;
        for i in 1..=PATH_SAMPLES / 4 {
            let point = v + (g - v) * (i as f64 / (PATH_SAMPLES / 4) as f64);
            length += (point - previous).norm();
            previous = point;
            path.push((point, length));
        }
        let wobble_axis = Unit::new_normalize(rng.unit_vector());
        Self {
            phases,
            start,
            grasp,
            via_fraction: via_length / length,
            via_time,
            rotation_end: rng.uniform(0.70, 0.90),
            path,
            wobble_axis,
            wobble_amplitude: rng.uniform(2.0, 5.0).to_radians(),
            wobble_frequency: rng.uniform(0.8, 1.6),
            wobble_phase: rng.uniform(0.0, 2.0 * PI),
            return_lift: rng.uniform(0.03, 0.06),
            human: None,
        }
    }

    /// The same path, its progress timed by a human speed profile over a reach `duration_scale`
    /// times as long (precision grips take longer).
    pub fn with_human_profile(mut self, profile: HumanProfile, duration_scale: f64) -> Self {
        self.phases.reach *= duration_scale;
        self.human = Some(profile);
        self
    }

    /// The human speed profile, if the reach follows one.
    pub fn human_profile(&self) -> Option<&HumanProfile> {
        self.human.as_ref()
    }

    /// Length of the reach path (m): the `D` of the published statistics.
    pub fn path_length(&self) -> f64 {
        self.path.last().map(|(_, l)| *l).unwrap_or(0.0)
    }

    /// When the via-point is passed, as a fraction of the reach duration.
    pub fn via_time(&self) -> f64 {
        self.via_time
    }

    /// When the rotation is complete, as a fraction of the reach duration.
    pub fn rotation_end(&self) -> f64 {
        self.rotation_end
    }

    /// Progress along the path (fraction of its length) at reach-time fraction `tau`.
    fn progress(&self, tau: f64) -> f64 {
        if let Some(human) = &self.human {
            return human.progress(tau);
        }
        let (tv, fv) = (self.via_time, self.via_fraction);
        // Speed at the via-point: that of the decelerating half of a minimum-jerk movement
        // over the remaining distance (1.875 times its mean), so the approach slows smoothly.
        let vv = 1.875 * (1.0 - fv) / (1.0 - tv);
        if tau <= tv {
            quintic(0.0, 0.0, 0.0, fv, vv, 0.0, tv, tau)
        } else {
            quintic(fv, vv, 0.0, 1.0, 0.0, 0.0, 1.0 - tv, tau - tv)
        }
    }

    fn point_at_length(&self, target: f64) -> Vector3<f64> {
        let index = self.path.partition_point(|(_, l)| *l < target);
        if index == 0 {
            return self.path[0].0;
        }
        if index >= self.path.len() {
            return self.path[self.path.len() - 1].0;
        }
        let (a, la) = self.path[index - 1];
        let (b, lb) = self.path[index];
        let w = if lb > la { (target - la) / (lb - la) } else { 0.0 };
        a + (b - a) * w
    }

    /// The true wrist pose at time `t` from the trial's start.
    pub fn pose_at(&self, t: f64) -> Isometry3<f64> {
        let p = &self.phases;
        if t <= p.rest {
            return self.start;
        }
        if t <= p.contact() {
            let tau = (t - p.rest) / p.reach;
            let position = if tau >= 1.0 {
                self.grasp.translation.vector
            } else {
                self.point_at_length(self.progress(tau) * self.path_length())
            };
            let rotation_progress = min_jerk(tau / self.rotation_end);
            let mut rotation = self.start.rotation.slerp(&self.grasp.rotation, rotation_progress);
            let window = (PI * tau).sin();
            let wobble = self.wobble_amplitude
                * window
                * (2.0 * PI * self.wobble_frequency * (t - p.rest) + self.wobble_phase).sin();
            rotation = UnitQuaternion::from_axis_angle(&self.wobble_axis, wobble) * rotation;
            return Isometry3::from_parts(Translation3::from(position), rotation);
        }
        if t <= p.contact() + p.hold {
            return self.grasp;
        }
        let s = min_jerk((t - p.contact() - p.hold) / p.ret);
        let from = self.grasp.translation.vector;
        let to = self.start.translation.vector;
        let position = from + (to - from) * s + Vector3::z() * self.return_lift * (PI * s).sin();
        Isometry3::from_parts(Translation3::from(position), self.grasp.rotation.slerp(&self.start.rotation, s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_jerk_peak_speed_is_1_875_at_mid_movement() {
        let dt = 1e-5;
        let speed = |t: f64| (min_jerk(t + dt) - min_jerk(t - dt)) / (2.0 * dt);
        assert!((speed(0.5) - 1.875).abs() < 1e-6);
        assert!(min_jerk(0.0) == 0.0 && (min_jerk(1.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn quintic_hits_its_end_conditions() {
        let h = 0.3;
        assert!((quintic(0.2, 1.0, 0.0, 0.8, 0.5, 0.0, h, 0.0) - 0.2).abs() < 1e-12);
        assert!((quintic(0.2, 1.0, 0.0, 0.8, 0.5, 0.0, h, h) - 0.8).abs() < 1e-12);
        let dt = 1e-6;
        let v_end =
            (quintic(0.2, 1.0, 0.0, 0.8, 0.5, 0.0, h, h) - quintic(0.2, 1.0, 0.0, 0.8, 0.5, 0.0, h, h - dt)) / dt;
        assert!((v_end - 0.5).abs() < 1e-3, "{v_end}");
    }
}

//! Baselines any reviewer asks for: where will the wrist end, from kinematics alone?
//!
//! Each takes the reach so far (capture time in s since the reach start, hand pose in the object
//! frame), oldest first, and answers a final wrist pose.
//! - [`current_pose`]: the hand's present pose taken as the grasp pose.
//! - [`constant_velocity`]: the present velocity (over the last `window_s`) carried on to the
//!   point of closest approach to the object (at most 1 s ahead); rotation held.
//! - [`minimum_jerk_endpoint`]: a minimum-jerk profile `x0 + (xf - x0) s(t / T)` fitted to the
//!   reach so far by least squares, over a grid of durations T; its end point xf. The rotation
//!   is fitted the same way on quaternion components (signs aligned with the start), normalised.

use motion_field::FieldPose;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// The present pose.
pub fn current_pose(history: &[(f64, FieldPose)]) -> Option<FieldPose> {
    history.last().map(|(_, p)| *p)
}

/// Constant velocity to the closest approach to the object's origin.
pub fn constant_velocity(history: &[(f64, FieldPose)], window_s: f64) -> Option<FieldPose> {
    let (t1, now) = history.last()?;
    let (t0, past) = history.iter().rev().find(|(t, _)| t1 - t >= window_s).or(history.first())?;
    if t1 <= t0 {
        return Some(*now);
    }
    let p = Vector3::from(now.translation);
    let v = (p - Vector3::from(past.translation)) / (t1 - t0);
    let ahead = if v.norm_squared() > 1e-12 { (-p.dot(&v) / v.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
    Some(FieldPose { translation: (p + v * ahead).into(), rotation_xyzw: now.rotation_xyzw })
}

fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// Least-squares end point of `values` (each `D` components) under profile `s_i`, and the residual.
fn fit_endpoint<const D: usize>(values: &[[f64; D]], profile: &[f64]) -> ([f64; D], f64) {
    let start = values[0];
    let ss: f64 = profile.iter().map(|s| s * s).sum();
    let mut end = start;
    if ss > 1e-12 {
        for d in 0..D {
            let num: f64 = values.iter().zip(profile).map(|(x, s)| s * (x[d] - start[d])).sum();
            end[d] = start[d] + num / ss;
        }
    }
    let residual = values
        .iter()
        .zip(profile)
        .map(|(x, s)| (0..D).map(|d| (x[d] - start[d] - s * (end[d] - start[d])).powi(2)).sum::<f64>())
        .sum();
    (end, residual)
}

/// The end point of the best-fitting minimum-jerk profile (needs at least 5 samples and 0.1 s).
pub fn minimum_jerk_endpoint(history: &[(f64, FieldPose)]) -> Option<FieldPose> {
    let elapsed = history.last()?.0 - history.first()?.0;
    if history.len() < 5 || elapsed < 0.1 {
        return current_pose(history);
    }
    // At most 40 samples, evenly spread: the fit's cost stays bounded over a long reach.
    let stride = history.len().div_ceil(40);
    let samples: Vec<&(f64, FieldPose)> = history.iter().step_by(stride).chain(history.last()).collect();
    let t0 = samples[0].0;
    let positions: Vec<[f64; 3]> = samples.iter().map(|(_, p)| p.translation).collect();
    let q0 = samples[0].1.rotation_xyzw;
    let rotations: Vec<[f64; 4]> = samples
        .iter()
        .map(|(_, p)| {
            let q = p.rotation_xyzw;
            let dot: f64 = q.iter().zip(&q0).map(|(a, b)| a * b).sum();
            if dot < 0.0 {
                q.map(|v| -v)
            } else {
                q
            }
        })
        .collect();
    // Durations from just past the present to four times the elapsed time (a reach seen for a
    // few tens of ms says little about its length; very long fits extrapolate from a profile
    // that has barely begun and run off).
    let longest = (4.0 * elapsed).clamp(0.5, 3.0);
    let mut best: Option<(f64, [f64; 3], f64)> = None;
    let mut duration = elapsed + 0.02;
    while duration <= longest {
        let profile: Vec<f64> = samples.iter().map(|(t, _)| min_jerk((t - t0) / duration)).collect();
        let (end, residual) = fit_endpoint(&positions, &profile);
        if best.is_none_or(|b| residual < b.2) {
            best = Some((duration, end, residual));
        }
        duration += 0.02;
    }
    // Refine the duration between its grid neighbours (the residual is smooth there).
    let residual_at = |duration: f64| {
        let profile: Vec<f64> = samples.iter().map(|(t, _)| min_jerk((t - t0) / duration)).collect();
        fit_endpoint(&positions, &profile)
    };
    let (coarse, _, _) = best?;
    let (mut lo, mut hi) = ((coarse - 0.02).max(elapsed + 1e-3), coarse + 0.02);
    for _ in 0..30 {
        let (a, b) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
        if residual_at(a).1 < residual_at(b).1 {
            hi = b;
        } else {
            lo = a;
        }
    }
    let duration = 0.5 * (lo + hi);
    let (translation, _) = residual_at(duration);
    // An end point over a metre from the hand is a fit that ran off, not a reach: hold the pose.
    let now = history.last()?.1;
    let jump = (Vector3::from(translation) - Vector3::from(now.translation)).norm();
    if !jump.is_finite() || jump > 1.0 {
        return Some(now);
    }
    let profile: Vec<f64> = samples.iter().map(|(t, _)| min_jerk((t - t0) / duration)).collect();
    let (q, _) = fit_endpoint(&rotations, &profile);
    let unit = UnitQuaternion::try_new(Quaternion::new(q[3], q[0], q[1], q[2]), 1e-9)?;
    let c = unit.quaternion();
    let sign = if c.w < 0.0 { -1.0 } else { 1.0 };
    Some(FieldPose { translation, rotation_xyzw: [sign * c.i, sign * c.j, sign * c.k, sign * c.w] })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64) -> FieldPose {
        FieldPose { translation: [x, 0.05, 0.0], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] }
    }

    #[test]
    fn minimum_jerk_recovers_the_end_of_a_minimum_jerk_reach_from_its_first_half() {
        let (start, end, duration) = (0.5, 0.05, 0.9);
        let history: Vec<(f64, FieldPose)> = (0..=108)
            .map(|i| i as f64 / 240.0)
            .map(|t| (t, pose(start + (end - start) * min_jerk(t / duration))))
            .collect();
        let predicted = minimum_jerk_endpoint(&history).unwrap();
        assert!((predicted.translation[0] - end).abs() < 0.01, "{predicted:?}");
        // The present pose is far from the end at half the reach; constant velocity overshoots
        // or stops short, but moves towards the object.
        let now = current_pose(&history).unwrap().translation[0];
        assert!((now - end).abs() > 0.15);
        let cv = constant_velocity(&history, 0.05).unwrap().translation[0];
        assert!(cv < now);
    }
}

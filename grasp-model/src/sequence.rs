//! The sequence model: a network whose input is the reach so far — the present hand pose and
//! its displacement over the last 40, 80 and 160 ms — predicting the grasp class (softmax) and,
//! jointly, a continuous final wrist pose (regression): translation and a 6-D rotation.
//!
//! Why a window and not a recurrent state: the filter in `reach::fusion` already carries the
//! long memory (and resets exactly per reach); what a single frame lacks is where the hand is
//! going, which a short window of displacements gives, with a plain MLP trained by the same
//! tooling (faer, a backward checked against finite differences) and a bounded, allocation-free
//! online state. Why 6-D for the rotation: the first two columns of the rotation matrix are a
//! continuous representation (Zhou et al., CVPR 2019), unlike quaternions (double cover, a sign
//! jump) or Euler angles (gimbal lock); Gram-Schmidt turns any 6 numbers back into a rotation.

use crate::encoding::encode_field;
use crate::fit::fit_normalisation;
use crate::frame::FrameOutput;
use motion_field::eval::ClassTable;
use motion_field::{FieldPose, ReachTrack};
use mpfnet::checkpoint::{InputKind, ObjectModel};
use mpfnet::{train_with, Regression, SequenceHead, TrainConfig, TrainReport};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use std::collections::BTreeMap;

/// Lags (s) of the window.
pub const LAGS_S: [f64; 3] = [0.04, 0.08, 0.16];
/// Inputs: the 7-D pose and a displacement (3) per lag.
pub const WINDOW_INPUTS: usize = 7 + 3 * LAGS_S.len();
/// Weight of the regression loss (normalised targets) beside the cross-entropy.
pub const REGRESSION_WEIGHT: f32 = 10.0;
/// Regressed outputs: translation (3) and the 6-D rotation.
pub const REGRESSED: usize = 9;
/// A lagged sample must be this close (s) to its lag.
const LAG_TOLERANCE_S: f64 = 0.015;

/// The window input at the last sample of `history` ((capture time s, pose), oldest first), or
/// None while the history is too short or has a gap at a lag.
pub fn window_features(history: &[(f64, FieldPose)]) -> Option<Vec<f32>> {
    let (now_t, now) = history.last()?;
    let mut features = encode_field(now, InputKind::SevenD);
    for lag in LAGS_S {
        let want = now_t - lag;
        // The sample nearest the lag (times ascend).
        let after = history.partition_point(|(t, _)| *t < want);
        let nearest = [after.checked_sub(1), Some(after)]
            .into_iter()
            .flatten()
            .filter_map(|i| history.get(i))
            .min_by(|a, b| (a.0 - want).abs().total_cmp(&(b.0 - want).abs()));
        let (t, past) = nearest?;
        if (t - want).abs() > LAG_TOLERANCE_S {
            return None;
        }
        features.extend((0..3).map(|k| (now.translation[k] - past.translation[k]) as f32));
    }
    Some(features)
}

/// The regression target of a final wrist pose seen from the present pose: the translation
/// still to go (object frame) and the rotation still to turn (`R_now^T R_grasp`, 6-D). Near
/// contact both tend to nothing, which a network learns far more easily than absolute poses.
pub fn grasp_target(grasp: &FieldPose, now: &FieldPose) -> Vec<f32> {
    let (g, n) = (grasp.to_isometry(), now.to_isometry());
    let rest = (n.rotation.inverse() * g.rotation).to_rotation_matrix();
    let m = rest.matrix();
    let mut out: Vec<f32> = (0..3).map(|k| (grasp.translation[k] - now.translation[k]) as f32).collect();
    out.extend([m[(0, 0)], m[(1, 0)], m[(2, 0)], m[(0, 1)], m[(1, 1)], m[(2, 1)]].map(|v| v as f32));
    out
}

/// The final wrist pose from regressed outputs (see [`grasp_target`]) and the present pose.
pub fn decode_target(values: &[f32], now: &FieldPose) -> Option<FieldPose> {
    let v = |i: usize| f64::from(values[i]);
    let a = Vector3::new(v(3), v(4), v(5));
    let b = Vector3::new(v(6), v(7), v(8));
    let x = a.try_normalize(1e-9)?;
    let y = (b - x * x.dot(&b)).try_normalize(1e-9)?;
    let z = x.cross(&y);
    let rest =
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])));
    let t = now.translation;
    let translation = nalgebra::Translation3::new(t[0] + v(0), t[1] + v(1), t[2] + v(2));
    let iso = nalgebra::Isometry3::from_parts(translation, now.to_isometry().rotation * rest);
    let pose = FieldPose::from_isometry(&iso);
    pose.translation.iter().chain(&pose.rotation_xyzw).all(|c| c.is_finite()).then_some(pose)
}

/// One frame's answer of the sequence head.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceOutput {
    pub frame: FrameOutput,
    pub wrist: Option<FieldPose>,
}

/// The answer of `object`'s sequence head for a window input (not normalised) taken at the
/// present pose `now`: class probabilities (the object's classes) and the regressed final wrist
/// pose.
pub fn predict_sequence(
    object: &ObjectModel,
    head: &SequenceHead,
    features: &[f32],
    now: &FieldPose,
    scratch: &mut (Vec<f32>, Vec<f32>),
) -> SequenceOutput {
    let out = head.network.forward_one(&head.normalise(features), scratch);
    let classes = object.classes().min(out.len());
    let probabilities = mpfnet::softmax(&out[..classes]);
    let regressed: Vec<f32> =
        out[classes..].iter().zip(&head.target_mean).zip(&head.target_std).map(|((v, m), s)| v * s + m).collect();
    let wrist = if regressed.len() == REGRESSED { decode_target(&regressed, now) } else { None };
    SequenceOutput { frame: FrameOutput { probabilities }, wrist }
}

/// Training samples of a track: every `every`-th frame from 0.1 s before the reach start to
/// contact whose window is complete, with its present pose.
fn track_samples(track: &ReachTrack, every: usize) -> Vec<(Vec<f32>, FieldPose)> {
    let mut history: Vec<(f64, FieldPose)> = Vec::new();
    let mut out = Vec::new();
    for (i, (t, pose)) in track.samples.iter().enumerate() {
        let Some(pose) = pose else { continue };
        history.push((*t as f64 * 1e-9, *pose));
        let progress = track.progress(*t);
        if i % every.max(1) != 0 || !(-0.1..=1.0).contains(&progress) {
            continue;
        }
        let keep_from = history.partition_point(|(ht, _)| *ht < *t as f64 * 1e-9 - 0.25);
        history.drain(..keep_from);
        if let Some(f) = window_features(&history) {
            out.push((f, *pose));
        }
    }
    out
}

/// Fits an object's sequence model on training reaches: classes from `table`/`class_of_trial`
/// (the single-frame model's), targets the trials' final wrist poses.
pub fn fit_sequence(
    tracks: &[&ReachTrack],
    table: &ClassTable,
    class_of_trial: &BTreeMap<u32, usize>,
    config: &TrainConfig,
    every: usize,
) -> Option<(SequenceHead, TrainReport)> {
    let (mut features, mut labels, mut targets) = (Vec::new(), Vec::new(), Vec::new());
    for track in tracks {
        let Some(&class) = class_of_trial.get(&track.trial) else { continue };
        for (f, now) in track_samples(track, every) {
            features.push(f);
            labels.push(class);
            targets.push(grasp_target(&track.grasp, &now));
        }
    }
    if features.is_empty() {
        return None;
    }
    let (mean, std) = fit_normalisation(&features);
    let (target_mean, target_std) = fit_normalisation(&targets);
    let normalise = |rows: &[Vec<f32>], m: &[f32], s: &[f32]| -> Vec<Vec<f32>> {
        rows.iter().map(|r| r.iter().zip(m).zip(s).map(|((x, m), s)| (x - m) / s).collect()).collect()
    };
    let x = normalise(&features, &mean, &std);
    let t = normalise(&targets, &target_mean, &target_std);
    let regression = Regression { targets: &t, weight: REGRESSION_WEIGHT };
    let (network, report) = train_with(&x, &labels, table.classes.len(), Some(regression), config, |_, _, _| {});
    Some((SequenceHead { network, input_mean: mean, input_std: std, target_mean, target_std }, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_6d_rotation_round_trips_and_the_window_needs_its_lags() {
        let grasp = FieldPose::from_isometry(&nalgebra::Isometry3::new(
            Vector3::new(0.1, -0.05, 0.2),
            Vector3::new(0.3, -1.2, 2.0),
        ));
        let now = FieldPose::from_isometry(&nalgebra::Isometry3::new(
            Vector3::new(0.3, 0.1, 0.2),
            Vector3::new(-0.5, 0.2, 0.1),
        ));
        let back = decode_target(&grasp_target(&grasp, &now), &now).unwrap();
        let (m, rad) = back.distance_to(&grasp);
        assert!(m < 1e-6 && rad < 1e-5, "{m} m {rad} rad");
        let pose = |x: f64| FieldPose { translation: [x, 0.0, 0.0], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
        let history: Vec<(f64, FieldPose)> =
            (0..=48).map(|i| (i as f64 / 240.0, pose(0.5 - 0.2 * i as f64 / 240.0))).collect();
        let f = window_features(&history).unwrap();
        assert_eq!(f.len(), WINDOW_INPUTS);
        // Moving at -0.2 m/s: 8 mm in 40 ms, 32 mm in 160 ms.
        // (to the nearest 240 Hz frame: within 1 mm)
        assert!((f[7] + 0.008).abs() < 1e-3 && (f[13] + 0.032).abs() < 1e-3, "{f:?}");
        assert!(window_features(&history[40..]).is_none(), "too short for the 160 ms lag");
    }
}

//! The sequence model: a network whose input is the reach so far — the present hand pose and
//! its displacement over the last 40, 80 and 160 ms — predicting the grasp class (softmax) and,
//! jointly, a continuous final wrist pose (regression of what is still to go, in log-polar form)
//! and the time left to contact.
//!
//! Why a window and not a recurrent state: the filter in `reach::fusion` already carries the
//! long memory (and resets exactly per reach); what a single frame lacks is where the hand is
//! going, which a short window of displacements gives, with a plain MLP trained by the same
//! tooling (faer, a backward checked against finite differences) and a bounded, allocation-free
//! online state.
//!
//! Why log-polar targets (the logarithm of the distance and of the angle still to go, and their
//! unit direction and axis): the error of a regression is roughly a constant share of the
//! target's spread, so an absolute target (we tried translation and a 6-D rotation, Zhou et al.
//! 2019) stayed 3 cm and 6 deg off in the last tenth of the reach, where the hand was 0.25 cm
//! from its grasp. In logarithms the error is relative, and shrinks as the hand closes in (0.3
//! cm, 0.9 deg there). The rotation still to turn is a rotation vector (axis, angle): continuous
//! except at half a turn, which a remaining turn approaches only at the start of a reach.

use crate::encoding::encode_field;
use crate::end_pose::EndPoseConfig;
use crate::fit::fit_normalisation;
use crate::frame::FrameOutput;
/// Where [`crate::end_pose`] reads it too.
pub use crate::frame::SequenceOutput;
use motion_field::eval::ClassTable;
use motion_field::{FieldPose, PoseMetric, ReachTrack};
use mpfnet::checkpoint::{InputKind, ObjectModel};
use mpfnet::{train_with, Regression, SequenceHead, TrainConfig, TrainReport};
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::BTreeMap;

/// Lags (s) of the window.
pub const LAGS_S: [f64; 3] = [0.04, 0.08, 0.16];
/// Inputs: the 7-D pose, and per lag the translation since then (3). (A rotation since then, 3
/// more per lag, made the held-out translation worse: 8.7 against 5.8 cm at mid-reach.)
pub const WINDOW_INPUTS: usize = 7 + 3 * LAGS_S.len();
/// The window and targets' name, saved with a head: a head trained on others is refused.
pub const WINDOW: &str = "pose7+dt3@40/80/160ms -> log-polar pose8+ttc";
/// Weight of the regression loss (normalised targets) beside the cross-entropy.
pub const REGRESSION_WEIGHT: f32 = 10.0;
/// Regressed outputs: the final wrist pose ([`POSE_VALUES`]) and the time to contact (s).
pub const REGRESSED: usize = POSE_VALUES + 1;

/// A sequence head this build cannot use; the message says what to do.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HeadError {
    #[error("its sequence head was trained on the window `{0}`, this build computes `{WINDOW}`: retrain it (mpf train --sequence)")]
    OtherWindow(String),
    #[error("its sequence head takes {inputs} inputs and gives {outputs} outputs; this build needs {WINDOW_INPUTS} and {needed} ({classes} classes, {REGRESSED} regressed)")]
    Shape { inputs: usize, outputs: usize, needed: usize, classes: usize },
}

/// A model this build cannot run: an object's sequence head reads a window it does not compute.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("object {object_id} ({object_name}): {head}")]
pub struct UnusableModel {
    pub object_id: u32,
    pub object_name: String,
    pub head: HeadError,
}

/// Checks an object's sequence head, if it has one, naming the object when it cannot be used.
pub fn check_object(object: &ObjectModel) -> Result<(), UnusableModel> {
    match &object.sequence {
        Some(head) => check_head(head, object.classes()).map_err(|head| UnusableModel {
            object_id: object.object_id,
            object_name: object.object_name.clone(),
            head,
        }),
        None => Ok(()),
    }
}

/// Whether this build can use `head` (its window and outputs).
pub fn check_head(head: &SequenceHead, classes: usize) -> Result<(), HeadError> {
    if head.window != WINDOW {
        let trained =
            if head.window.is_empty() { "pose7+dt3@40/80/160ms -> pose9 (unnamed, older)" } else { &head.window };
        return Err(HeadError::OtherWindow(trained.to_string()));
    }
    let (inputs, outputs) = (head.network.inputs(), head.network.outputs());
    if inputs != WINDOW_INPUTS || outputs != classes + REGRESSED {
        return Err(HeadError::Shape { inputs, outputs, needed: classes + REGRESSED, classes });
    }
    Ok(())
}
/// How much history a window needs kept (ns): a little over its longest lag.
pub const WINDOW_KEPT_NS: u64 = 250_000_000;

/// The two samples a lag falls between may be at most this far apart (s): a stream of 20 Hz
/// or faster is resampled on time, a tracking gap is not bridged.
const MAX_BRACKET_S: f64 = 0.05;

/// The window input at the last sample of `history` ((capture time ns, pose), oldest first), or
/// None while the history is too short or has a gap at a lag. Each lag's position is resampled on
/// time (linear between the samples around it), so the window means the same at any frame
/// rate: 100 Hz and 360 Hz give the same input for the same motion. Times stay integer
/// nanoseconds until they are differences, so the same stream shifted in time (a lock-stepped
/// replay starts its clock at the wall clock) gives the same bits.
pub fn window_features(history: &[(u64, FieldPose)]) -> Option<Vec<f32>> {
    let (now_t, now) = history.last()?;
    let mut features = encode_field(now, InputKind::SevenD);
    for lag in LAGS_S {
        let want = now_t.checked_sub((lag * 1e9).round() as u64)?;
        // The first sample at or after the lag (times ascend), and the one before it.
        let after = history.partition_point(|(t, _)| *t < want);
        let (t1, p1) = history.get(after)?;
        let past = if *t1 == want {
            p1.translation
        } else {
            let (t0, p0) = history.get(after.checked_sub(1)?)?;
            if (t1 - t0) as f64 * 1e-9 > MAX_BRACKET_S {
                return None;
            }
            let w = (want - t0) as f64 / (t1 - t0) as f64;
            [0, 1, 2].map(|k| p0.translation[k] + w * (p1.translation[k] - p0.translation[k]))
        };
        features.extend((0..3).map(|k| (now.translation[k] - past[k]) as f32));
    }
    Some(features)
}

/// Added to the distance (m) and the angle (rad) still to go before their logarithm.
const DISTANCE_FLOOR_M: f64 = 0.002;
const ANGLE_FLOOR_RAD: f64 = 0.01;
/// Values of a regressed final wrist pose (see [`grasp_target`]).
pub const POSE_VALUES: usize = 8;

/// The regression target of a final wrist pose seen from the present pose: the translation
/// still to go (object frame) and the rotation still to turn (`R_now^T R_grasp`), each as the
/// logarithm of its size and a unit direction (axis). In logarithms the network's error is
/// relative: the last centimetre is predicted as finely as the first thirty, so the answer
/// closes in on the hand as it nears the object (an absolute target left 3 cm there).
pub fn grasp_target(grasp: &FieldPose, now: &FieldPose) -> Vec<f32> {
    let (g, n) = (grasp.to_isometry(), now.to_isometry());
    let go = g.translation.vector - n.translation.vector;
    let turn = (n.rotation.inverse() * g.rotation).scaled_axis();
    let mut out = Vec::with_capacity(POSE_VALUES);
    for (v, floor) in [(go, DISTANCE_FLOOR_M), (turn, ANGLE_FLOOR_RAD)] {
        let size = v.norm();
        let direction = if size > 1e-12 { v / size } else { Vector3::zeros() };
        out.push((size + floor).ln() as f32);
        out.extend(direction.iter().map(|c| *c as f32));
    }
    out
}

/// The final wrist pose from regressed outputs (see [`grasp_target`]) and the present pose.
pub fn decode_target(values: &[f32], now: &FieldPose) -> Option<FieldPose> {
    let v = |i: usize| f64::from(values[i]);
    let part = |at: usize, floor: f64, most: f64| -> Vector3<f64> {
        let size = (v(at).exp() - floor).clamp(0.0, most);
        Vector3::new(v(at + 1), v(at + 2), v(at + 3))
            .try_normalize(1e-9)
            .map(|d| d * size)
            .unwrap_or_else(Vector3::zeros)
    };
    let go = part(0, DISTANCE_FLOOR_M, 10.0);
    // Short of a half turn: at exactly half a turn the end pose's quaternion is orthogonal to the
    // present one's, and which sign a blend of the two takes would hang on the last bit of the
    // input (the node and an offline replay through JSON text disagreed there).
    let turn = part(4, ANGLE_FLOOR_RAD, 0.999 * std::f64::consts::PI);
    let n = now.to_isometry();
    let iso = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::from(n.translation.vector + go),
        n.rotation * UnitQuaternion::from_scaled_axis(turn),
    );
    let pose = FieldPose::from_isometry(&iso);
    pose.translation.iter().chain(&pose.rotation_xyzw).all(|c| c.is_finite()).then_some(pose)
}

/// The answer of `object`'s sequence head for a window input (not normalised) taken at the
/// present pose `now`: class probabilities (the object's classes, reweighed by the regressed end
/// pose: see [`crate::end_pose`]), the regressed final wrist pose and the time to contact.
pub fn predict_sequence(
    object: &ObjectModel,
    head: &SequenceHead,
    features: &[f32],
    now: &FieldPose,
    end_pose: &EndPoseConfig,
    scratch: &mut (Vec<f32>, Vec<f32>),
) -> SequenceOutput {
    let out = head.network.forward_one(&head.normalise(features), scratch);
    sequence_output(object, head, &out, now, end_pose)
}

/// The head's answers for `samples` normalised window inputs stored one after another, at their
/// present poses `now`: bit for bit [`predict_sequence`] on each, the network run once for all.
pub fn predict_sequence_normalised(
    object: &ObjectModel,
    head: &SequenceHead,
    normalised: &[f32],
    now: &[FieldPose],
    end_pose: &EndPoseConfig,
    scratch: &mut (Vec<f32>, Vec<f32>),
) -> Vec<SequenceOutput> {
    let out = head.network.forward_samples(normalised, now.len(), scratch);
    out.chunks_exact(head.network.outputs().max(1))
        .zip(now)
        .map(|(logits, now)| sequence_output(object, head, logits, now, end_pose))
        .collect()
}

/// The answer from the head's raw outputs `out` (class logits, then the normalised regression).
fn sequence_output(
    object: &ObjectModel,
    head: &SequenceHead,
    out: &[f32],
    now: &FieldPose,
    end_pose: &EndPoseConfig,
) -> SequenceOutput {
    let classes = object.classes().min(out.len());
    let probabilities = mpfnet::softmax(&out[..classes]);
    let regressed: Vec<f32> =
        out[classes..].iter().zip(&head.target_mean).zip(&head.target_std).map(|((v, m), s)| v * s + m).collect();
    let mut output = SequenceOutput {
        now: *now,
        frame: FrameOutput { probabilities },
        wrist: None,
        time_to_contact_s: None,
        to_go_m: None,
    };
    if regressed.len() == REGRESSED {
        let ttc = f64::from(regressed[POSE_VALUES]);
        output.time_to_contact_s = ttc.is_finite().then_some(ttc.max(0.0));
        output.wrist = decode_target(&regressed, now);
        let size = |at: usize, floor: f64| (f64::from(regressed[at]).exp() - floor).max(0.0);
        let metric = PoseMetric::default();
        let to_go = size(0, DISTANCE_FLOOR_M).hypot(metric.rotation_weight * size(4, ANGLE_FLOOR_RAD));
        output.to_go_m = output.wrist.and(to_go.is_finite().then_some(to_go));
        end_pose.weigh_classes(object, &mut output);
    }
    output
}

/// Training samples of a track: every `every`-th frame from 0.1 of the reach before its start
/// to contact whose window is complete, with its present pose and capture time.
fn track_samples(track: &ReachTrack, every: usize) -> Vec<(Vec<f32>, FieldPose, u64)> {
    let mut history: Vec<(u64, FieldPose)> = Vec::new();
    let mut out = Vec::new();
    for (i, (t, pose)) in track.samples.iter().enumerate() {
        let Some(pose) = pose else { continue };
        history.push((*t, *pose));
        let progress = track.progress(*t);
        if i % every.max(1) != 0 || !(-0.1..=1.0).contains(&progress) {
            continue;
        }
        let keep_from = history.partition_point(|(ht, _)| *ht + WINDOW_KEPT_NS < *t);
        history.drain(..keep_from);
        if let Some(f) = window_features(&history) {
            out.push((f, *pose, *t));
        }
    }
    out
}

/// The training settings of a sequence head: `base` (epochs, batch, seed) with its own widths.
pub fn training_config(base: &TrainConfig, hidden: &[usize]) -> TrainConfig {
    TrainConfig { hidden: hidden.to_vec(), ..base.clone() }
}

/// A sequence head's training data: normalised window inputs, class labels, normalised
/// regression targets, and the normalisations (what a head keeps).
#[derive(Debug, Clone)]
pub struct SequenceTrainingSet {
    pub features: Vec<Vec<f32>>,
    pub labels: Vec<usize>,
    pub targets: Vec<Vec<f32>>,
    pub input_mean: Vec<f32>,
    pub input_std: Vec<f32>,
    pub target_mean: Vec<f32>,
    pub target_std: Vec<f32>,
}

/// The training set of an object's sequence head from its training reaches (every `every`-th
/// frame): classes from `class_of_trial` (the single-frame model's), targets the trials' final
/// wrist poses and times to contact. None without a usable sample.
pub fn training_set(
    tracks: &[&ReachTrack],
    class_of_trial: &BTreeMap<u32, usize>,
    every: usize,
) -> Option<SequenceTrainingSet> {
    let (mut features, mut labels, mut targets) = (Vec::new(), Vec::new(), Vec::new());
    for track in tracks {
        let Some(&class) = class_of_trial.get(&track.trial) else { continue };
        for (f, now, t) in track_samples(track, every) {
            features.push(f);
            labels.push(class);
            let mut target = grasp_target(&track.grasp, &now);
            target.push(track.contact_ns.saturating_sub(t) as f32 * 1e-9);
            targets.push(target);
        }
    }
    if features.is_empty() {
        return None;
    }
    let (input_mean, input_std) = fit_normalisation(&features);
    let (target_mean, target_std) = fit_normalisation(&targets);
    let normalise = |rows: &[Vec<f32>], m: &[f32], s: &[f32]| -> Vec<Vec<f32>> {
        rows.iter().map(|r| r.iter().zip(m).zip(s).map(|((x, m), s)| (x - m) / s).collect()).collect()
    };
    Some(SequenceTrainingSet {
        features: normalise(&features, &input_mean, &input_std),
        targets: normalise(&targets, &target_mean, &target_std),
        labels,
        input_mean,
        input_std,
        target_mean,
        target_std,
    })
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
    let set = training_set(tracks, class_of_trial, every)?;
    let regression = Regression { targets: &set.targets, weight: REGRESSION_WEIGHT };
    let (network, report) =
        train_with(&set.features, &set.labels, table.classes.len(), Some(regression), config, |_, _, _| {});
    let head = SequenceHead {
        network,
        window: WINDOW.to_string(),
        input_mean: set.input_mean,
        input_std: set.input_std,
        target_mean: set.target_mean,
        target_std: set.target_std,
    };
    Some((head, report))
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
        let history: Vec<(u64, FieldPose)> =
            (0..=48).map(|i| ((i as f64 / 240.0 * 1e9).round() as u64, pose(0.5 - 0.2 * i as f64 / 240.0))).collect();
        let f = window_features(&history).unwrap();
        assert_eq!(f.len(), WINDOW_INPUTS);
        // Moving at -0.2 m/s: 8 mm in 40 ms, 32 mm in 160 ms.
        // (to the nearest 240 Hz frame: within 1 mm)
        assert!((f[7] + 0.008).abs() < 1e-3 && (f[13] + 0.032).abs() < 1e-3, "{f:?}");
        assert!(window_features(&history[40..]).is_none(), "too short for the 160 ms lag");
    }

    fn ns(seconds: f64) -> u64 {
        (seconds * 1e9).round() as u64
    }

    #[test]
    fn a_window_means_the_same_at_any_frame_rate() {
        // A hand moving at a steady 0.3 m/s along x and 0.1 m/s along z, sampled at each rate
        // up to the same moment (1 s).
        let pose = |t: f64| FieldPose {
            translation: [0.5 - 0.3 * t, 0.1, 0.2 + 0.1 * t],
            rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
        };
        let stream = |hz: f64| -> Vec<(u64, FieldPose)> {
            (0..=hz as usize).map(|i| (ns(i as f64 / hz), pose(i as f64 / hz))).collect()
        };
        let reference = window_features(&stream(240.0)).unwrap();
        for hz in [30.0, 60.0, 100.0, 120.0, 180.0, 360.0, 1000.0] {
            let f = window_features(&stream(hz)).unwrap();
            let off = f.iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(off < 1e-6, "{hz} Hz: the window differs by {off}");
        }
        // The same stream a day later gives the same bits (a lock-stepped replay's clock).
        let later: Vec<(u64, FieldPose)> = stream(240.0).iter().map(|(t, p)| (t + 86_400_123_456_789, *p)).collect();
        assert_eq!(window_features(&later).unwrap(), reference);
        // A tracking gap at a lag is not bridged.
        let mut history = stream(240.0);
        history.retain(|(t, _)| !(800_000_000..900_000_000).contains(t));
        assert!(window_features(&history).is_none());
    }
}

//! The mpfnet-infer node: every hand-in-object sample through its object's network, and the
//! answer from the reach so far.
//!
//! It publishes this frame's best class (pre-shape, cluster, wrist pose in the object frame,
//! probability) and the two runner-ups, and, while a reach is under way (recognised causally
//! from kinematics), the posteriors fused since the reach began and the commit rule's decision
//! (`reach`). A sample that is not VALID (untracked, stale, rejected) or whose pose is NaN or
//! non-unit, or whose object has no network in the model, or whose output is not finite, gives
//! a prediction without the VALID flag: never a prediction made from bad input. The encoding,
//! the network pass, the fusion and the commit are the model library's (`grasp-model`), the
//! same lines `mpf eval` scores.

use bus_types::{
    GraspCandidate, GraspPrediction, HandInObject, Pose, ReachFlags, ReachState, SampleFlags, MAX_RUNNER_UPS,
};
use grasp_model::end_pose::{self, EndPoseConfig};
use grasp_model::sequence::{
    check_object, predict_sequence_normalised, window_features, SequenceOutput, WINDOW_KEPT_NS,
};
use grasp_model::{
    encode, FrameOutput, FramePredictor, ModelFile, ObjectModel, ReachConfig, ReachOutput, ReachPredictor,
};
use pipeline_spec::{In, NodeKindDescriptor, NodeRole, Out};
use reach::commit::CommitEvent;
use reach::onset::InWorld;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// `[nodes.<id>.config]` of an mpfnet-infer node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The model file (`mpf train` writes one; relative to where `mpf run` was started).
    pub model: PathBuf,
    /// Temporal fusion, the commit rule and the reach-onset detector (`[nodes.<id>.config.reach]`;
    /// defaults in ARCHITECTURE.md, "The reach so far").
    pub reach: ReachConfig,
}

impl Default for Config {
    fn default() -> Self {
        Self { model: PathBuf::from("models/mpfnet-7d-k100.safetensors"), reach: ReachConfig::default() }
    }
}

impl pipeline_spec::CheckRanges for Config {
    fn check_ranges(&self) -> Result<(), pipeline_spec::ConfigIssue> {
        use pipeline_spec::check_range;
        let (f, c, o) = (&self.reach.fusion, &self.reach.commit, &self.reach.onset);
        check_range("reach.fusion.switch_s", f.switch_s, 1e-3, 3600.0)?;
        check_range("reach.fusion.evidence_s", f.evidence_s, 1e-4, 60.0)?;
        check_range("reach.fusion.probability_floor", f.probability_floor, 1e-12, 0.5)?;
        check_range("reach.fusion.uncertainty_scale_m", f.uncertainty_scale_m, 0.0, 10.0)?;
        check_range("reach.fusion.object_motion_s", f.object_motion_s, 0.0, 60.0)?;
        check_range("reach.commit.confidence", c.confidence, 0.0, 1.0)?;
        check_range("reach.commit.margin", c.margin, 0.0, 1.0)?;
        check_range("reach.commit.hold_s", c.hold_s, 0.0, 60.0)?;
        check_range("reach.commit.flip_confidence", c.flip_confidence, 0.0, 1.0)?;
        check_range("reach.commit.flip_hold_s", c.flip_hold_s, 0.0, 60.0)?;
        check_range("reach.onset.rest_speed", o.rest_speed, 0.0, 10.0)?;
        check_range("reach.onset.move_speed", o.move_speed, o.rest_speed, 10.0)?;
        check_range("reach.onset.min_movement_s", o.min_movement_s, 0.0, 10.0)?;
        check_range("reach.onset.min_approach", o.min_approach, 0.0, 10.0)?;
        check_range("reach.onset.min_travel", o.min_travel, 0.0, 10.0)?;
        check_range("reach.onset.contact_fraction", o.contact_fraction, 0.0, 1.0)?;
        check_range("reach.onset.max_reach_s", o.max_reach_s, 0.01, 600.0)?;
        check_range("reach.onset.window_s", o.window_s, 1e-3, 1.0)?;
        check_range("reach.onset.max_gap_s", o.max_gap_s, 0.0, 60.0)?;
        check_range("reach.onset.object_moving_speed", o.object_moving_speed, 0.0, 1e9)?;
        check_range("reach.replay_s", self.reach.replay_s, 0.0, 10.0)?;
        let e = &self.reach.end_pose;
        check_range("reach.end_pose.relative_error", e.relative_error, 0.01, 10.0)?;
        check_range("reach.end_pose.error_floor_m", e.error_floor_m, 1e-4, 1.0)?;
        check_range("reach.end_pose.centroid_error_m", e.centroid_error_m, 1e-3, 1.0)
    }
}

/// The ports, declared once: the descriptor lists them and `main` opens them.
pub const HAND: In<HandInObject> = In::new("hand");
pub const PREDICTION: Out<GraspPrediction> = Out::new("prediction");

/// At most this many queued samples go through the networks together (more gain little: the
/// weights stay in cache from 8 on, and the first answer of a batch waits for the last).
pub const MAX_QUEUED: usize = 32;

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "mpfnet-infer",
    binary: "mpf-mpfnet-infer",
    role: NodeRole::Transform,
    summary: "grasp predictions from hand-in-object poses with an MPFNet model file",
    inputs: &[HAND.descriptor()],
    accepts_any_input: false,
    outputs: &[PREDICTION.descriptor()],
    validate_config: pipeline_spec::validate_checked_config_as::<Config>,
};

/// Counts of samples that got no prediction, and why.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct InferStats {
    pub samples: u64,
    pub predicted: u64,
    pub invalid_input: u64,
    pub unknown_object: u64,
    /// Outputs that were not finite (a network that overflows on this input): never VALID.
    pub bad_output: u64,
    /// Predictions that carried a fused reach state.
    pub in_reach: u64,
}

pub use grasp_model::sequence::UnusableModel;

/// The node's logic: a loaded model, its single-frame path and the reach state.
pub struct GraspPredictor {
    model: ModelFile,
    frame: FramePredictor,
    reach: ReachPredictor,
    end_pose: EndPoseConfig,
    /// The recent hand poses of the current object (capture time ns, pose), for the sequence
    /// head's window; bounded to the last `WINDOW_KEPT_NS`.
    window: Vec<(u64, motion_field::FieldPose)>,
    window_object: Option<u32>,
    scratch: (Vec<f32>, Vec<f32>),
    pub stats: InferStats,
}

impl GraspPredictor {
    /// The predictor for `model`; refused (with the object named) when a sequence head was
    /// trained on a window this build does not compute.
    pub fn new(model: ModelFile, reach: ReachConfig) -> Result<Self, UnusableModel> {
        for object in &model.objects {
            check_object(object)?;
        }
        let preshapes = model.preshapes.len();
        Ok(Self {
            model,
            frame: FramePredictor::default(),
            reach: ReachPredictor::new(reach, preshapes),
            end_pose: reach.end_pose,
            window: Vec::new(),
            window_object: None,
            scratch: (Vec::new(), Vec::new()),
            stats: InferStats::default(),
        })
    }

    /// The model in use.
    pub fn model(&self) -> &ModelFile {
        &self.model
    }

    /// The prediction for one sample (its trace copied).
    pub fn predict(&mut self, hand: &HandInObject) -> GraspPrediction {
        let mut out = Vec::with_capacity(1);
        self.predict_queued(std::slice::from_ref(hand), &mut out);
        out.pop().expect("one prediction per sample")
    }

    /// The predictions of samples queued together, in order, appended to `out`: bit for bit
    /// what [`predict`](Self::predict) gives each in turn, with each object's networks run once
    /// for the whole queue (the node's catch-up under backpressure).
    pub fn predict_queued(&mut self, hands: &[HandInObject], out: &mut Vec<GraspPrediction>) {
        let first = out.len();
        out.extend(hands.iter().map(|hand| self.unpredicted(hand)));
        let out = &mut out[first..];
        // The single frame of every usable sample, one network pass per object.
        let mut frames = self.frame_outputs(hands, out);
        // In order, as one by one: the candidates, the output check and the sequence window.
        let mut windows = Batches::default();
        for (s, hand) in hands.iter().enumerate() {
            let Some((object, frame)) = frames[s].take() else { continue };
            let Some(features) = self.candidates_and_window(object, hand, &frame, &mut out[s]) else {
                continue;
            };
            frames[s] = Some((object, frame));
            if let Some(features) = features {
                let head = self.model.objects[object].sequence.as_ref().expect("a window only with a head");
                windows.add(object, s, &head.normalise(&features));
            }
        }
        // The sequence heads, one pass per object.
        let mut sequences: Vec<Option<SequenceOutput>> = vec![None; hands.len()];
        for (object, batch) in windows.by_object {
            let model = &self.model.objects[object];
            let head = model.sequence.as_ref().expect("a window only with a head");
            let now: Vec<_> = batch.members.iter().map(|&s| field_pose(&hands[s].pose)).collect();
            let answers =
                predict_sequence_normalised(model, head, &batch.inputs, &now, &self.end_pose, &mut self.scratch);
            for (s, answer) in batch.members.into_iter().zip(answers) {
                sequences[s] = Some(answer).filter(|a| a.frame.is_finite());
            }
        }
        // The reach so far, in order: the sequence head's answer where the model has one (its
        // regressed wrist pose is the continuous answer), else the single frame's.
        for (s, hand) in hands.iter().enumerate() {
            let Some((object, frame)) = &frames[s] else { continue };
            let object = &self.model.objects[*object];
            let world =
                hand.hand_in_world_position().map(|h| InWorld { hand: h, object: hand.object_in_world.translation });
            let (t_ns, at) = (hand.trace.capture_ns, (Some(hand.pose.translation), world));
            let sigma = hand.position_uncertainty_m();
            let sequence = sequences[s].take();
            let fused = match object.sequence {
                Some(_) => self.reach.observe_in_world(object, t_ns, at, sequence.as_ref().map(|s| &s.frame), sigma),
                None => self.reach.observe_in_world(object, t_ns, at, Some(frame), sigma),
            };
            if let Some(fused) = fused {
                out[s].reach = reach_state(object, &fused, sequence.as_ref(), &self.end_pose);
                self.stats.in_reach += 1;
            }
            out[s].flags |= SampleFlags::VALID;
            self.stats.predicted += 1;
        }
    }

    /// A sample's prediction before any network: its trace and object, not VALID.
    fn unpredicted(&mut self, hand: &HandInObject) -> GraspPrediction {
        self.stats.samples += 1;
        GraspPrediction {
            trace: hand.trace,
            object_id: hand.object_id,
            flags: hand.flags & !SampleFlags::VALID,
            ..Default::default()
        }
    }

    /// The single-frame answer (object index, probabilities) of every sample that has one: a
    /// VALID, fresh, well-formed pose of an object the model knows. The others are counted and
    /// flagged in `out`.
    fn frame_outputs(
        &mut self,
        hands: &[HandInObject],
        out: &mut [GraspPrediction],
    ) -> Vec<Option<(usize, FrameOutput)>> {
        let mut inputs = Batches::default();
        for (s, hand) in hands.iter().enumerate() {
            let usable = hand.flags.contains(SampleFlags::VALID)
                && !hand.flags.intersects(SampleFlags::STALE | SampleFlags::REJECTED_INPUT);
            // An uncertainty that is not a size (NaN, negative: a foreign writer's), or an object
            // pose that is not a pose, is bad input like a NaN pose, not a certain object.
            let sigmas = [hand.object_translation_sigma_m, hand.object_rotation_sigma_rad];
            let object_known = hand.object_in_world.validate().is_ok();
            let encoded = match object_known && sigmas.iter().all(|s| s.is_finite() && *s >= 0.0) {
                true => encode(hand.pose.translation, hand.pose.rotation_xyzw, self.model.input).map_err(|_| ()),
                false => Err(()),
            };
            let encoded = match (usable, encoded) {
                (true, Ok(encoded)) => encoded,
                (_, encoded) => {
                    if encoded.is_err() {
                        out[s].flags |= SampleFlags::REJECTED_INPUT;
                    }
                    self.stats.invalid_input += 1;
                    continue;
                }
            };
            let Some(object) = self.model.objects.iter().position(|o| o.object_id == hand.object_id) else {
                self.stats.unknown_object += 1;
                continue;
            };
            inputs.add(object, s, &self.model.objects[object].normalise(&encoded));
        }
        let mut frames = vec![None; hands.len()];
        for (object, batch) in inputs.by_object {
            let answers =
                self.frame.predict_normalised(&self.model.objects[object], &batch.inputs, batch.members.len());
            for (s, frame) in batch.members.into_iter().zip(answers) {
                frames[s] = Some((object, frame));
            }
        }
        frames
    }

    /// Fills the best class and runner-ups; None when an output is not finite (counted, the
    /// prediction left without VALID). Else, for a model with a sequence head, the window input
    /// at this sample (None while the window is short), the window updated.
    fn candidates_and_window(
        &mut self,
        object: usize,
        hand: &HandInObject,
        frame: &FrameOutput,
        out: &mut GraspPrediction,
    ) -> Option<Option<Vec<f32>>> {
        let object = &self.model.objects[object];
        let order = frame.leading(1 + MAX_RUNNER_UPS);
        out.best = candidate(object, &frame.probabilities, order[0]);
        for (slot, class) in out.runner_ups.iter_mut().zip(order.iter().skip(1)) {
            *slot = candidate(object, &frame.probabilities, *class);
        }
        // The last check before a controller may act on it: every number sent is finite.
        let candidates = std::iter::once(&out.best).chain(&out.runner_ups);
        if !frame.is_finite()
            || candidates.clone().any(|c| !c.probability.is_finite() || c.wrist_pose.validate().is_err())
        {
            if self.stats.bad_output == 0 {
                tracing::warn!(object = hand.object_id, "the network gave a non-finite output; sent without VALID");
            }
            self.stats.bad_output += 1;
            return None;
        }
        if object.sequence.is_none() {
            return Some(None);
        }
        let t_ns = hand.trace.capture_ns;
        if self.window_object != Some(object.object_id) {
            self.window.clear();
            self.window_object = Some(object.object_id);
        }
        if self.window.last().is_some_and(|(t, _)| *t >= t_ns) {
            self.window.clear(); // time went back: a new stream
        }
        self.window.push((t_ns, field_pose(&hand.pose)));
        let old = self.window.partition_point(|(t, _)| *t + WINDOW_KEPT_NS < t_ns);
        self.window.drain(..old);
        Some(window_features(&self.window))
    }
}

/// Network inputs gathered per object (index in the model), with the samples they came from.
#[derive(Default)]
struct Batches {
    by_object: std::collections::BTreeMap<usize, Batch>,
}

#[derive(Default)]
struct Batch {
    members: Vec<usize>,
    inputs: Vec<f32>,
}

impl Batches {
    fn add(&mut self, object: usize, sample: usize, normalised: &[f32]) {
        let batch = self.by_object.entry(object).or_default();
        batch.members.push(sample);
        batch.inputs.extend_from_slice(normalised);
    }
}

fn field_pose(pose: &Pose) -> motion_field::FieldPose {
    motion_field::FieldPose { translation: pose.translation, rotation_xyzw: pose.rotation_xyzw }
}

fn candidate(object: &ObjectModel, probabilities: &[f32], class: usize) -> GraspCandidate {
    let t = object.class_translation[class];
    let r = object.class_rotation[class];
    GraspCandidate {
        preshape: object.class_preshape[class],
        cluster: class as u32,
        probability: probabilities[class],
        reserved: 0,
        wrist_pose: Pose { translation: t.map(f64::from), rotation_xyzw: r.map(f64::from) },
    }
}

/// The reach state sent: the fused answer, with (for a model with a sequence head) the head's
/// wrist pose estimate and time to contact; else the fused class's centroid.
fn reach_state(
    object: &ObjectModel,
    fused: &ReachOutput,
    sequence: Option<&SequenceOutput>,
    end_pose: &EndPoseConfig,
) -> ReachState {
    let mut state_flags = ReachFlags::IN_REACH;
    if fused.at_contact {
        state_flags |= ReachFlags::AT_CONTACT;
    }
    if fused.committed.is_some() {
        state_flags |= ReachFlags::COMMITTED;
    }
    if matches!(fused.event, CommitEvent::Flipped(_)) {
        state_flags |= ReachFlags::FLIPPED;
    }
    let centroid = end_pose::centroid(object, fused.class);
    let time_to_contact_s = sequence.and_then(|s| s.time_to_contact_s).filter(|t| t.is_finite());
    if time_to_contact_s.is_some() {
        state_flags |= ReachFlags::HAS_TIME_TO_CONTACT;
    }
    // With a sequence head the wrist pose is its own estimate: the centroid of the class its
    // frame answer prefers (reweighed by the regressed end pose) blended with that end pose and
    // the present pose. The fused class lags on purpose (it is sticky), and its centroid, when a
    // sibling class, pulled the answer a few millimetres off near contact.
    let wrist = sequence
        .and_then(|s| {
            let best = s.frame.best().map(|c| end_pose::centroid(object, c));
            end_pose.blend(best.as_ref(), s)
        })
        .unwrap_or(centroid);
    let wrist_pose = Pose { translation: wrist.translation, rotation_xyzw: wrist.rotation_xyzw };
    ReachState {
        flags: state_flags,
        preshape: fused.preshape,
        preshape_confidence: fused.preshape_confidence as f32,
        committed_preshape: fused.committed.unwrap_or(0),
        cluster: fused.class as u32,
        cluster_probability: fused.class_probability as f32,
        flips: fused.flips,
        time_to_contact_s: time_to_contact_s.unwrap_or(0.0) as f32,
        reach_start_ns: fused.reach_start_ns,
        wrist_pose,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::TraceHeader;
    use grasp_model::InputKind;
    use mpfnet::{Network, TrainConfig};

    fn model() -> ModelFile {
        let object = ObjectModel {
            object_id: 4,
            object_name: "x".into(),
            network: Network::new(&[7, 8, 8, 8, 8, 3], 1),
            input_mean: vec![0.0; 7],
            input_std: vec![1.0; 7],
            class_preshape: vec![0, 1, 1],
            class_cluster: vec![0, 0, 1],
            class_translation: vec![[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]],
            class_rotation: vec![[0.0, 0.0, 0.0, 1.0]; 3],
            sequence: None,
        };
        ModelFile {
            input: InputKind::SevenD,
            k: 2,
            preshapes: vec!["power".into(), "pinch".into()],
            objects: vec![object],
            train_config: TrainConfig::default(),
            dataset_hash: String::new(),
            notes: Default::default(),
        }
    }

    fn hand(flags: SampleFlags) -> HandInObject {
        HandInObject {
            trace: TraceHeader::new(9, 1),
            object_id: 4,
            flags,
            object_pose_age_ns: 0,
            pose: Pose { translation: [0.1, 0.2, 0.3], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] },
            ..Default::default()
        }
    }

    #[test]
    fn predicts_best_and_runner_ups_in_probability_order() {
        let mut predictor = GraspPredictor::new(model(), ReachConfig::default()).unwrap();
        let p = predictor.predict(&hand(SampleFlags::VALID));
        assert!(p.flags.contains(SampleFlags::VALID));
        assert_eq!(p.trace.origin_seq, 9);
        let probs = [p.best.probability, p.runner_ups[0].probability, p.runner_ups[1].probability];
        assert!(probs[0] >= probs[1] && probs[1] >= probs[2]);
        assert!((probs.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        let classes = [p.best.cluster, p.runner_ups[0].cluster, p.runner_ups[1].cluster];
        let mut sorted = classes;
        sorted.sort();
        assert_eq!(sorted, [0, 1, 2]);
    }

    #[test]
    fn bad_input_never_becomes_a_valid_prediction() {
        let mut predictor = GraspPredictor::new(model(), ReachConfig::default()).unwrap();
        assert!(!predictor.predict(&hand(SampleFlags::empty())).flags.contains(SampleFlags::VALID), "untracked");
        assert!(
            !predictor.predict(&hand(SampleFlags::VALID | SampleFlags::STALE)).flags.contains(SampleFlags::VALID),
            "stale"
        );
        let mut nan = hand(SampleFlags::VALID);
        nan.pose.translation[1] = f64::NAN;
        let p = predictor.predict(&nan);
        assert!(!p.flags.contains(SampleFlags::VALID));
        assert!(p.flags.contains(SampleFlags::REJECTED_INPUT));
        let mut non_unit = hand(SampleFlags::VALID);
        non_unit.pose.rotation_xyzw = [0.0, 0.0, 0.0, 1.5];
        assert!(!predictor.predict(&non_unit).flags.contains(SampleFlags::VALID));
        let mut other = hand(SampleFlags::VALID);
        other.object_id = 7;
        assert!(!predictor.predict(&other).flags.contains(SampleFlags::VALID), "no network for that object");
        assert_eq!(
            predictor.stats,
            InferStats { samples: 5, predicted: 0, invalid_input: 4, unknown_object: 1, bad_output: 0, in_reach: 0 }
        );
    }

    #[test]
    fn reach_settings_are_range_checked_with_their_path() {
        let value: toml::Value = toml::from_str("[reach.commit]\nconfidence = 1.5").unwrap();
        let issue = (DESCRIPTOR.validate_config)(&value).unwrap_err();
        assert_eq!(issue.path, vec!["reach", "commit", "confidence"]);
        let value: toml::Value = toml::from_str("[reach.fusion]\nswitch_s = nan").unwrap();
        assert!((DESCRIPTOR.validate_config)(&value).is_err());
        let value: toml::Value = toml::from_str("[reach.commit]\nconfidence = 0.95").unwrap();
        assert!((DESCRIPTOR.validate_config)(&value).is_ok(), "a partial table keeps the other defaults");
    }

    #[test]
    fn a_non_finite_output_is_never_valid() {
        // A model held in memory can still overflow (load refuses NaN weights, not huge ones).
        let mut m = model();
        for layer in &mut m.objects[0].network.layers {
            layer.weight.fill(1e30);
        }
        let mut predictor = GraspPredictor::new(m, ReachConfig::default()).unwrap();
        let mut huge = hand(SampleFlags::VALID);
        huge.pose.translation = [1e30, 1e30, 1e30];
        let p = predictor.predict(&huge);
        assert!(!p.flags.contains(SampleFlags::VALID), "{p:?}");
        assert_eq!(predictor.stats.bad_output, 1);
    }

    #[test]
    fn a_sequence_head_of_another_window_is_refused_naming_the_object() {
        use grasp_model::sequence::{REGRESSED, WINDOW, WINDOW_INPUTS};
        let head = |window: &str, inputs: usize| mpfnet::SequenceHead {
            network: Network::new(&[inputs, 8, 3 + REGRESSED], 3),
            window: window.into(),
            input_mean: vec![0.0; inputs],
            input_std: vec![1.0; inputs],
            target_mean: vec![0.0; REGRESSED],
            target_std: vec![1.0; REGRESSED],
        };
        let mut m = model();
        m.objects[0].sequence = Some(head("", WINDOW_INPUTS));
        let err = GraspPredictor::new(m.clone(), ReachConfig::default()).err().unwrap().to_string();
        assert!(err.contains("object 4 (x)") && err.contains("retrain"), "{err}");
        m.objects[0].sequence = Some(head(WINDOW, WINDOW_INPUTS + 1));
        let err = GraspPredictor::new(m.clone(), ReachConfig::default()).err().unwrap().to_string();
        assert!(err.contains(&format!("takes {} inputs", WINDOW_INPUTS + 1)), "{err}");
        m.objects[0].sequence = Some(head(WINDOW, WINDOW_INPUTS));
        assert!(GraspPredictor::new(m, ReachConfig::default()).is_ok());
    }
}

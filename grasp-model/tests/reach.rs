//! The reach predictor on the synthetic rig's trials: the causal onset detector finds the rig's
//! own reach starts, and the fused state starts afresh with every reach.

use grasp_model::{FrameOutput, ObjectModel, ReachConfig, ReachPredictor};
use reach::onset::{OnsetConfig, OnsetDetector, OnsetEvent};
use synthetic_rig::{Session, SessionOptions};

/// (capture time, hand position in the object frame if tracked), frame by frame.
type HandStream = Vec<(u64, Option<[f64; 3]>)>;

/// Hand positions in the object frame, frame by frame, and the rig's reach-start capture times.
fn rig_stream(seed: u64, trials: usize) -> (HandStream, Vec<(u64, u64)>) {
    let options = SessionOptions { seed, max_trials: Some(trials), ..Default::default() };
    let session = Session::new(&object_catalogue::Catalogue::ycb(), options).unwrap();
    let mut stream = Vec::new();
    let mut truth = Vec::new();
    for trial in session {
        let at = |i: usize| trial.frames[i].trace.capture_ns;
        truth.push((at(trial.reach_start_frame), at(trial.contact_frame)));
        for frame in &trial.frames {
            let (hand, object) = (&frame.bodies[0], &frame.bodies[1]);
            let position = (hand.is_valid() && object.is_valid()).then(|| {
                let relative = object.pose.to_isometry().unwrap().inverse() * hand.pose.to_isometry().unwrap();
                relative.translation.vector.into()
            });
            stream.push((frame.trace.capture_ns, position));
        }
    }
    (stream, truth)
}

#[test]
fn the_causal_onset_detector_finds_the_rig_reaches() {
    let (stream, truth) = rig_stream(21, 40);
    let mut detector = OnsetDetector::new(OnsetConfig::default());
    let mut found = Vec::new();
    for (t, position) in &stream {
        if let OnsetEvent::ReachStarted { start_ns } = detector.update(*t, *position) {
            found.push((start_ns, *t));
        }
    }
    let within = |a: u64, b: u64, ms: u64| a.abs_diff(b) <= ms * 1_000_000;
    let matched: Vec<(u64, u64)> = truth
        .iter()
        .filter_map(|(start, contact)| {
            found.iter().find(|(s, _)| within(*s, *start, 80)).map(|(_, recognised)| {
                // Recognised before contact, so the fusion has the reach to work with.
                assert!(recognised < contact, "recognised after contact");
                (*recognised - *start, contact - start)
            })
        })
        .collect();
    assert!(
        matched.len() as f64 >= 0.9 * truth.len() as f64,
        "{} of {} reach starts within 80 ms; found {:?}",
        matched.len(),
        truth.len(),
        found.len()
    );
    assert!(found.len() <= truth.len() + 2, "returns are not reaches: {} found for {}", found.len(), truth.len());
    // How late the causal rule knows: the median share of the reach elapsed at recognition.
    let mut late: Vec<f64> = matched.iter().map(|(l, d)| *l as f64 / *d as f64).collect();
    late.sort_by(f64::total_cmp);
    assert!(late[late.len() / 2] < 0.4, "median recognition at {:.0} % of the reach", 100.0 * late[late.len() / 2]);
}

fn model() -> ObjectModel {
    ObjectModel {
        object_id: 13,
        object_name: "025_mug".into(),
        network: mpfnet::Network::new(&[7, 8, 8, 8, 8, 3], 1),
        input_mean: vec![0.0; 7],
        input_std: vec![1.0; 7],
        class_preshape: vec![0, 1, 1],
        class_cluster: vec![0, 0, 1],
        class_translation: vec![[0.0; 3]; 3],
        class_rotation: vec![[0.0, 0.0, 0.0, 1.0]; 3],
        sequence: None,
    }
}

#[test]
fn fusion_and_commit_start_afresh_with_every_reach() {
    let (stream, truth) = rig_stream(5, 3);
    let model = model();
    // Thresholds this case is written for (the shipped ones are tuned on a session).
    let mut config = ReachConfig::default();
    config.commit.confidence = 0.9;
    config.commit.hold_s = 0.0;
    config.commit.flip_confidence = 0.999;
    let mut predictor = ReachPredictor::new(config, 2);
    // Every frame says class 0 in the first trial and class 2 after: the second reach must
    // commit to pre-shape 1 without first flipping away from the first reach's commitment.
    let second_trial_start = truth[1].0 - 300_000_000;
    let mut starts = std::collections::BTreeSet::new();
    let mut by_reach: std::collections::BTreeMap<u64, Vec<(Option<u32>, u32)>> = Default::default();
    for (t, position) in &stream {
        let probabilities = if *t < second_trial_start { vec![0.9, 0.05, 0.05] } else { vec![0.05, 0.05, 0.9] };
        let frame = FrameOutput { probabilities };
        if let Some(out) = predictor.observe(&model, *t, *position, position.map(|_| &frame)) {
            starts.insert(out.reach_start_ns);
            by_reach.entry(out.reach_start_ns).or_default().push((out.committed, out.flips));
        }
    }
    assert!(starts.len() >= 3, "one fused state per reach: {starts:?}");
    let reaches: Vec<&Vec<(Option<u32>, u32)>> = by_reach.values().collect();
    assert!(reaches[0].iter().any(|(c, _)| *c == Some(0)), "the first reach commits to pre-shape 0");
    for later in &reaches[1..] {
        assert!(
            later.iter().all(|(c, flips)| *c != Some(0) && *flips == 0),
            "no flip from the previous reach's commitment"
        );
        assert!(later.iter().any(|(c, _)| *c == Some(1)));
    }
}

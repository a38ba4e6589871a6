//! An uncertain object frame delays the commit; a certain one changes nothing.

mod stream;

use bus_types::{GraspPrediction, HandInObject, ReachFlags, SampleFlags};
use grasp_model::ReachConfig;
use mpf_mpfnet_infer::GraspPredictor;

/// Per reach (the stream's 1.8 s blocks): the sample index of the first commit, if any.
fn first_commits(predictions: &[GraspPrediction], per_reach: usize) -> Vec<Option<usize>> {
    predictions
        .chunks(per_reach)
        .map(|reach| reach.iter().position(|p| p.reach.flags.contains(ReachFlags::COMMITTED)))
        .collect()
}

fn predict(hands: &[HandInObject]) -> Vec<GraspPrediction> {
    let mut predictor = GraspPredictor::new(stream::shipped_model(), ReachConfig::default()).unwrap();
    hands.iter().map(|h| predictor.predict(h)).collect()
}

#[test]
fn an_uncertain_object_frame_commits_later_and_a_mocap_one_as_before() {
    let model = stream::shipped_model();
    let certain = stream::reaches(&model, 6);
    let per_reach = certain.len() / 6;
    let with_sigma = |translation_m: f32, rotation_rad: f32| -> Vec<HandInObject> {
        certain
            .iter()
            .map(|h| HandInObject {
                object_translation_sigma_m: translation_m,
                object_rotation_sigma_rad: rotation_rad,
                ..*h
            })
            .collect()
    };
    let baseline = predict(&certain);
    // Mocap-grade (sigma 0) is what the node answered before it read an uncertainty.
    let mut no_fusion_change = ReachConfig::default();
    no_fusion_change.fusion.uncertainty_scale_m = 0.0;
    let mut ignoring = GraspPredictor::new(model.clone(), no_fusion_change).unwrap();
    for (s, hand) in certain.iter().enumerate() {
        assert_eq!(bytemuck::bytes_of(&ignoring.predict(hand)), bytemuck::bytes_of(&baseline[s]), "sample {s}");
    }
    // A camera estimate 15 cm and 5 degrees uncertain: every reach still commits, later, and the
    // single-frame answers are untouched.
    let uncertain = predict(&with_sigma(0.15, 5f32.to_radians()));
    let (early, late) = (first_commits(&baseline, per_reach), first_commits(&uncertain, per_reach));
    let mut later = 0;
    for (r, (early, late)) in early.iter().zip(&late).enumerate() {
        let (Some(early), Some(late)) = (early, late) else { panic!("reach {r} not committed: {early:?} {late:?}") };
        assert!(late >= early, "reach {r}: the uncertain frame committed sooner ({late} < {early})");
        later += usize::from(late > early);
    }
    assert!(later >= 4, "only {later} of 6 reaches committed later");
    for (a, b) in baseline.iter().zip(&uncertain) {
        assert_eq!(a.best, b.best, "the frame's own answer does not depend on the uncertainty");
    }
    // An uncertainty that is not a size (a foreign writer's NaN or negative), or an object pose
    // with a non-unit quaternion, is rejected input, as a NaN pose is: nothing VALID comes of it.
    let unposed: Vec<HandInObject> = certain
        .iter()
        .map(|h| {
            let mut h = *h;
            h.object_in_world.rotation_xyzw = [0.0, 0.0, 0.3, 0.3];
            h
        })
        .collect();
    for broken in [predict(&with_sigma(f32::NAN, 0.0)), predict(&with_sigma(0.01, -1.0)), predict(&unposed)] {
        assert!(broken.iter().all(|p| !p.flags.contains(SampleFlags::VALID)));
        assert!(broken.iter().filter(|p| p.flags.contains(SampleFlags::REJECTED_INPUT)).count() > per_reach);
    }
}

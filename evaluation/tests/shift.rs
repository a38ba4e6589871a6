//! The shift protocol trains on one family and scores every family, each on its own session.

use evaluation::shift::{families, markdown, run, ShiftSettings};
use evaluation::training::TrainSettings;
use grasp_model::ReachConfig;
use motion_field::estimator_error::EstimatorError;
use mpfnet::checkpoint::InputKind;
use synthetic_rig::KinematicFamily;

#[test]
fn a_model_trained_on_one_family_is_scored_on_every_family() {
    let settings = ShiftSettings {
        train_on: vec![KinematicFamily::MinimumJerk],
        train_seed: 1,
        train_trials: Some(80),
        test_seed: 21,
        test_trials: 24,
        objects: vec!["mug".into()],
        train: TrainSettings {
            k: 5,
            input: InputKind::SevenD,
            noise: None,
            config: mpfnet::TrainConfig { hidden: vec![32, 32], max_epochs: 3, ..Default::default() },
            sequence_hidden: Some(vec![16, 16]),
        },
        reach: ReachConfig::default(),
        score_every: 8,
        estimator: EstimatorError {
            bias_translation_m: [0.01, 0.05],
            bias_rotation_rad: [0.02, 0.09],
            jitter_translation_m: 0.003,
            jitter_rotation_rad: 0.01,
            camera_rate_hz: 30.0,
            copies: 2,
            seed: 1,
        },
    };
    let mut steps = Vec::new();
    let table = run(&settings, None, |s| steps.push(s.to_string())).unwrap();
    assert_eq!(table.models, ["trained on minimum-jerk"]);
    let names: Vec<&str> = table.rows.iter().map(|(n, _, _)| n.as_str()).collect();
    assert_eq!(names, families().iter().map(|f| f.name).collect::<Vec<_>>());
    assert_eq!(names[0], "minimum-jerk", "the reference first");
    for (name, _, cells) in &table.rows {
        let commit = &cells[0].commit;
        // The mug's trials of the 24 (the plan shuffles every object's).
        assert!(commit.trials > 0, "{name}: no reach scored");
        assert!(commit.final_right <= commit.trials && commit.committed <= commit.trials);
        assert!((0.0..=1.0).contains(&cells[0].preshape_from_half));
    }
    // The same trials in every family: as many reaches, whatever the change.
    let trials: Vec<u64> = table.rows.iter().map(|(_, _, c)| c[0].commit.trials).collect();
    assert!(trials.iter().all(|t| *t == trials[0]), "{trials:?}");
    assert!(steps.iter().any(|s| s.contains("training on minimum-jerk")));
    let md = markdown(&table);
    assert!(md.contains("| estimator |") && md.contains("(+0.0)"), "{md}");
}

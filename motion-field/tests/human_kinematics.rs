//! The rig's kinematic families measured as the reach literature measures reaches.

use motion_field::reach_statistics::{measure_reach, MeasureRule, ReachStatistics};
use object_catalogue::Catalogue;
use synthetic_rig::{KinematicFamily, Session, SessionOptions};

/// Every measured reach of a 300-trial session, with its pre-shape's name.
fn measured(kinematics: KinematicFamily) -> Vec<(String, ReachStatistics)> {
    let catalogue = Catalogue::ycb();
    let options = SessionOptions { seed: 12, max_trials: Some(300), kinematics, ..Default::default() };
    Session::new(&catalogue, options)
        .unwrap()
        .filter_map(|trial| {
            let samples: Vec<(u64, Option<[f64; 3]>)> = trial
                .frames
                .iter()
                .map(|f| (f.trace.capture_ns, f.bodies[0].is_valid().then_some(f.bodies[0].pose.translation)))
                .collect();
            let window = (trial.annotation.reach_start_ns, trial.annotation.contact_ns);
            let stats = measure_reach(&samples, window, &MeasureRule::default())?;
            Some((catalogue.preshapes[trial.plan.grasp.preshape as usize].clone(), stats))
        })
        .collect()
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

#[test]
fn human_reaches_peak_early_for_precision_and_late_for_power_and_some_correct_themselves() {
    let human = measured(KinematicFamily::Human);
    assert!(human.len() >= 290, "{} of 300 measured", human.len());
    let peak_of = |names: &[&str]| {
        median(human.iter().filter(|(p, _)| names.contains(&p.as_str())).map(|(_, s)| s.peak_time_fraction).collect())
    };
    let (precision, power) = (peak_of(&["tripod", "pinch", "lateral"]), peak_of(&["power", "hook"]));
    assert!((0.25..=0.35).contains(&precision), "precision grips peak at {precision}");
    assert!((0.38..=0.50).contains(&power), "power grasps peak at {power}");
    let corrected = human.iter().filter(|(_, s)| s.secondary_peaks > 0).count() as f64 / human.len() as f64;
    assert!((0.05..=0.35).contains(&corrected), "{corrected} of reaches correct themselves");
    let ratio = median(human.iter().map(|(_, s)| s.peak_over_mean).collect());
    assert!((1.6..=2.5).contains(&ratio), "peak / mean {ratio}");

    // The rig's original family: one movement each, the same paths.
    let minimum_jerk = measured(KinematicFamily::MinimumJerk);
    let peak = median(minimum_jerk.iter().map(|(_, s)| s.peak_time_fraction).collect());
    assert!((0.39..=0.46).contains(&peak), "minimum-jerk peaks at {peak}");
    assert!(minimum_jerk.iter().all(|(_, s)| s.secondary_peaks == 0));
    let curvature = |set: &[(String, ReachStatistics)]| median(set.iter().map(|(_, s)| s.index_of_curvature).collect());
    assert!((curvature(&human) - curvature(&minimum_jerk)).abs() < 0.02, "the same paths");
}

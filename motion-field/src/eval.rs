//! Protocols and metrics (NOTES.md, "Metrics and protocols").
//!
//! - `point`: a random split of field points. The only split under which K = 100 has a label
//!   for every test point, most likely the paper's; it inflates accuracy (a test point's
//!   neighbours on the same trajectory are in training).
//! - `trial`: whole trials held out. A held-out trial's label is the nearest training cluster
//!   of its pre-shape.
//! - `subject`: one subject's trials held out (leave one subject out).

use crate::cluster::{cluster_grasps, PoseMetric};
use crate::field::FieldPoint;
use crate::pose::FieldPose;
use std::collections::BTreeMap;
use synthetic_rig::random::Rng;

/// One output class of an object's model.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspClass {
    pub preshape: u32,
    /// Cluster index within its pre-shape.
    pub cluster: usize,
    pub pose: FieldPose,
}

/// An object's classes: every pre-shape's clusters, concatenated (M = K x C).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ClassTable {
    pub classes: Vec<GraspClass>,
}

impl ClassTable {
    /// Clusters the grasps of the training trials (one grasp per trial) into `k` per
    /// pre-shape; returns the table and each training trial's class.
    pub fn from_training(
        points: &[&FieldPoint],
        k: usize,
        metric: &PoseMetric,
        seed: u64,
    ) -> (ClassTable, BTreeMap<u32, usize>) {
        let mut by_preshape: BTreeMap<u32, BTreeMap<u32, FieldPose>> = BTreeMap::new();
        for p in points {
            by_preshape.entry(p.preshape).or_default().insert(p.trial, p.grasp);
        }
        let mut table = ClassTable::default();
        let mut class_of_trial = BTreeMap::new();
        for (preshape, trials) in by_preshape {
            let ids: Vec<u32> = trials.keys().copied().collect();
            let poses: Vec<FieldPose> = trials.values().copied().collect();
            let clustering = cluster_grasps(&poses, k, metric, seed ^ preshape as u64);
            let offset = table.classes.len();
            for (cluster, pose) in clustering.centres.iter().enumerate() {
                table.classes.push(GraspClass { preshape, cluster, pose: *pose });
            }
            for (trial, cluster) in ids.iter().zip(&clustering.assignment) {
                class_of_trial.insert(*trial, offset + cluster);
            }
        }
        (table, class_of_trial)
    }

    /// The class nearest to `grasp` among those of `preshape` (the label of a held-out trial).
    pub fn nearest_of_preshape(&self, preshape: u32, grasp: &FieldPose, metric: &PoseMetric) -> Option<usize> {
        self.classes
            .iter()
            .enumerate()
            .filter(|(_, c)| c.preshape == preshape)
            .min_by(|a, b| metric.distance(&a.1.pose, grasp).total_cmp(&metric.distance(&b.1.pose, grasp)))
            .map(|(i, _)| i)
    }
}

/// How points are split into training and test sets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Protocol {
    Point,
    Trial,
    /// Hold out this subject.
    Subject(u32),
}

impl Protocol {
    pub fn name(&self) -> String {
        match self {
            Protocol::Point => "point".into(),
            Protocol::Trial => "trial".into(),
            Protocol::Subject(s) => format!("subject-{s}"),
        }
    }
}

/// Indices of training and test points.
pub fn split(points: &[FieldPoint], protocol: Protocol, test_fraction: f64, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut rng = Rng::derive(seed, "split", 0);
    let (mut train, mut test) = (Vec::new(), Vec::new());
    match protocol {
        Protocol::Point => {
            for i in 0..points.len() {
                if rng.unit() < test_fraction {
                    test.push(i)
                } else {
                    train.push(i)
                }
            }
        }
        Protocol::Trial => {
            let mut trials: Vec<u32> = points.iter().map(|p| p.trial).collect();
            trials.sort_unstable();
            trials.dedup();
            let held: std::collections::BTreeSet<u32> =
                trials.into_iter().filter(|_| rng.unit() < test_fraction).collect();
            for (i, p) in points.iter().enumerate() {
                if held.contains(&p.trial) {
                    test.push(i)
                } else {
                    train.push(i)
                }
            }
        }
        Protocol::Subject(s) => {
            for (i, p) in points.iter().enumerate() {
                if p.subject == s {
                    test.push(i)
                } else {
                    train.push(i)
                }
            }
        }
    }
    (train, test)
}

/// Metrics over a set of predictions.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Metrics {
    pub points: usize,
    pub correct: usize,
    pub preshape_correct: usize,
    /// Sum of error distances (m) and rotation errors (rad), for means.
    pub error_m_sum: f64,
    pub rotation_rad_sum: f64,
}

impl Metrics {
    pub fn accuracy(&self) -> f64 {
        self.correct as f64 / self.points.max(1) as f64
    }
    pub fn preshape_accuracy(&self) -> f64 {
        self.preshape_correct as f64 / self.points.max(1) as f64
    }
    pub fn error_cm(&self) -> f64 {
        100.0 * self.error_m_sum / self.points.max(1) as f64
    }
    pub fn rotation_deg(&self) -> f64 {
        self.rotation_rad_sum.to_degrees() / self.points.max(1) as f64
    }
    fn add(&mut self, correct: bool, preshape_correct: bool, error_m: f64, rotation_rad: f64) {
        self.points += 1;
        self.correct += correct as usize;
        self.preshape_correct += preshape_correct as usize;
        self.error_m_sum += error_m;
        self.rotation_rad_sum += rotation_rad;
    }
}

/// A whole evaluation: overall, by tenth of the approach, and per trial.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Evaluation {
    pub overall: Metrics,
    pub by_tenth: [Metrics; 10],
    /// Per test trial: the earliest progress after which every prediction is right (None
    /// if its last prediction is wrong).
    pub stays_right_from: Vec<Option<f64>>,
}

impl Evaluation {
    /// Scores `predicted[i]` (a class index) for `test[i]` against `label[i]`.
    pub fn score(classes: &ClassTable, test: &[&FieldPoint], labels: &[usize], predicted: &[usize]) -> Evaluation {
        let mut eval = Evaluation::default();
        let mut per_trial: BTreeMap<u32, Vec<(f64, bool)>> = BTreeMap::new();
        for ((point, &label), &guess) in test.iter().zip(labels).zip(predicted) {
            let class = &classes.classes[guess.min(classes.classes.len() - 1)];
            let correct = guess == label;
            let (error_m, rotation) = class.pose.distance_to(&point.grasp);
            let preshape_correct = class.preshape == point.preshape;
            eval.overall.add(correct, preshape_correct, error_m, rotation);
            let tenth = ((point.progress * 10.0) as usize).min(9);
            eval.by_tenth[tenth].add(correct, preshape_correct, error_m, rotation);
            per_trial.entry(point.trial).or_default().push((point.progress, correct));
        }
        for (_, mut seq) in per_trial {
            seq.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut from = None;
            for (progress, correct) in seq.iter().rev() {
                if *correct {
                    from = Some(*progress)
                } else {
                    break;
                }
            }
            eval.stays_right_from.push(from);
        }
        eval
    }

    /// Median progress from which trials stay right (trials never right count as 1.0).
    pub fn median_stays_right_from(&self) -> Option<f64> {
        let mut v: Vec<f64> = self.stays_right_from.iter().map(|f| f.unwrap_or(1.0)).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        Some(v[v.len() / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(trial: u32, subject: u32, progress: f64, grasp_x: f64) -> FieldPoint {
        let grasp = FieldPose { translation: [grasp_x, 0.0, 0.0], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
        FieldPoint { trial, subject, object_id: 0, preshape: 0, progress, pose: grasp, grasp }
    }

    #[test]
    fn splits_hold_out_whole_trials_and_subjects() {
        let points: Vec<FieldPoint> =
            (0..40).flat_map(|t| (0..5).map(move |j| point(t, t % 4, j as f64 / 4.0, t as f64))).collect();
        let (train, test) = split(&points, Protocol::Trial, 0.25, 1);
        let train_trials: std::collections::BTreeSet<u32> = train.iter().map(|&i| points[i].trial).collect();
        assert!(test.iter().all(|&i| !train_trials.contains(&points[i].trial)));
        assert!(!test.is_empty());
        let (_, test) = split(&points, Protocol::Subject(2), 0.0, 1);
        assert!(test.iter().all(|&i| points[i].subject == 2) && test.len() == 50);
    }

    #[test]
    fn metrics_by_tenth_and_stays_right() {
        let classes = ClassTable {
            classes: vec![
                GraspClass { preshape: 0, cluster: 0, pose: point(0, 0, 0.0, 0.0).grasp },
                GraspClass { preshape: 1, cluster: 0, pose: point(0, 0, 0.0, 0.1).grasp },
            ],
        };
        let test: Vec<FieldPoint> = (0..5).map(|j| point(7, 0, j as f64 / 4.0, 0.0)).collect();
        let refs: Vec<&FieldPoint> = test.iter().collect();
        // Wrong, wrong, right, wrong, right: stays right only from the last point.
        let eval = Evaluation::score(&classes, &refs, &[0; 5], &[1, 1, 0, 1, 0]);
        assert_eq!(eval.overall.correct, 2);
        assert!((eval.overall.error_cm() - 6.0).abs() < 1e-9, "3 wrong x 10 cm / 5");
        assert_eq!(eval.stays_right_from, vec![Some(1.0)]);
        assert_eq!(eval.by_tenth[9].points, 1);
        let eval = Evaluation::score(&classes, &refs, &[0; 5], &[1, 0, 0, 0, 0]);
        assert_eq!(eval.stays_right_from, vec![Some(0.25)]);
    }

    #[test]
    fn held_out_trials_get_the_nearest_cluster_of_their_preshape() {
        let points: Vec<FieldPoint> = (0..10).map(|t| point(t, 0, 0.0, t as f64 * 0.1)).collect();
        let refs: Vec<&FieldPoint> = points.iter().collect();
        let (table, of_trial) = ClassTable::from_training(&refs, 100, &PoseMetric::default(), 1);
        assert_eq!(table.classes.len(), 10, "K >= n: one class per grasp");
        assert_eq!(of_trial[&3], 3);
        let query = FieldPose { translation: [0.31, 0.0, 0.0], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
        assert_eq!(table.nearest_of_preshape(0, &query, &PoseMetric::default()), Some(3));
        assert_eq!(table.nearest_of_preshape(5, &query, &PoseMetric::default()), None);
    }
}

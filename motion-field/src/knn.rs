//! The k-nearest-neighbour baseline: the majority class among the closest field points.

use crate::cluster::PoseMetric;
use crate::pose::FieldPose;

/// A labelled training point of the baseline.
#[derive(Debug, Clone, Copy)]
pub struct KnnPoint {
    pub pose: FieldPose,
    pub class: usize,
}

/// The class voted by the `k` nearest points (ties to the nearest); 3-D inputs compare
/// translations only.
pub fn knn_classify(
    train: &[KnnPoint],
    query: &FieldPose,
    k: usize,
    seven_d: bool,
    metric: &PoseMetric,
) -> Option<usize> {
    let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
    for p in train {
        let d = if seven_d { metric.distance(&p.pose, query) } else { p.pose.distance_to(query).0 };
        if best.len() < k || d < best[best.len() - 1].0 {
            let at = best.partition_point(|(bd, _)| *bd < d);
            best.insert(at, (d, p.class));
            best.truncate(k);
        }
    }
    let mut votes: Vec<(usize, usize, f64)> = Vec::new(); // class, count, nearest distance
    for (d, c) in &best {
        match votes.iter_mut().find(|(vc, _, _)| vc == c) {
            Some(v) => v.1 += 1,
            None => votes.push((*c, 1, *d)),
        }
    }
    votes.sort_by(|a, b| b.1.cmp(&a.1).then(a.2.total_cmp(&b.2)));
    votes.first().map(|v| v.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn votes_the_majority_of_the_nearest() {
        let at = |x: f64| FieldPose { translation: [x, 0.0, 0.0], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
        let train = [
            KnnPoint { pose: at(0.0), class: 1 },
            KnnPoint { pose: at(0.01), class: 1 },
            KnnPoint { pose: at(0.02), class: 2 },
            KnnPoint { pose: at(1.0), class: 3 },
        ];
        assert_eq!(knn_classify(&train, &at(0.015), 3, true, &PoseMetric::default()), Some(1));
        assert_eq!(knn_classify(&train, &at(0.9), 1, false, &PoseMetric::default()), Some(3));
    }
}

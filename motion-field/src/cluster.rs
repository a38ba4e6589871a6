//! Grasp clustering: each pre-shape's wrist poses into K manifolds.

use crate::pose::FieldPose;
use nalgebra::{Matrix4, Quaternion, SymmetricEigen, UnitQuaternion, Vector3, Vector4};
use synthetic_rig::random::Rng;

/// The distance between poses: `sqrt(|dt|^2 + (w * angle)^2)`; `w` (m per radian, default
/// 0.1) weighs rotation against translation: 10 cm of translation count as much as 1 rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseMetric {
    pub rotation_weight: f64,
}

impl Default for PoseMetric {
    fn default() -> Self {
        Self { rotation_weight: 0.1 }
    }
}

impl PoseMetric {
    pub fn distance(&self, a: &FieldPose, b: &FieldPose) -> f64 {
        let (dt, angle) = a.distance_to(b);
        (dt * dt + (self.rotation_weight * angle).powi(2)).sqrt()
    }
}

/// The average of unit quaternions: the eigenvector of the largest eigenvalue of `sum q q^T`
/// (sign-invariant, unlike a plain mean).
pub fn average_rotation(rotations: &[[f64; 4]]) -> [f64; 4] {
    let mut m = Matrix4::zeros();
    for q in rotations {
        let v = Vector4::from(*q);
        m += v * v.transpose();
    }
    let eigen = SymmetricEigen::new(m);
    let (index, _) = eigen
        .eigenvalues
        .iter()
        .enumerate()
        .fold((0, f64::MIN), |best, (i, &v)| if v > best.1 { (i, v) } else { best });
    let v = eigen.eigenvectors.column(index);
    let q = UnitQuaternion::from_quaternion(Quaternion::new(v[3], v[0], v[1], v[2]));
    let q = q.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.i, s * q.j, s * q.k, s * q.w]
}

/// The mean pose of a set: mean translation, averaged quaternion.
pub fn mean_pose(poses: &[&FieldPose]) -> FieldPose {
    let mut t = Vector3::zeros();
    for p in poses {
        t += Vector3::from(p.translation);
    }
    t /= poses.len().max(1) as f64;
    let rotations: Vec<[f64; 4]> = poses.iter().map(|p| p.rotation_xyzw).collect();
    FieldPose { translation: t.into(), rotation_xyzw: average_rotation(&rotations) }
}

/// The result of clustering one pre-shape's grasps.
#[derive(Debug, Clone, PartialEq)]
pub struct Clustering {
    /// Cluster of each input pose.
    pub assignment: Vec<usize>,
    /// Each cluster's pose.
    pub centres: Vec<FieldPose>,
}

impl Clustering {
    /// The cluster whose centre is nearest to `pose`.
    pub fn nearest(&self, pose: &FieldPose, metric: &PoseMetric) -> usize {
        let mut best = (0, f64::MAX);
        for (i, c) in self.centres.iter().enumerate() {
            let d = metric.distance(pose, c);
            if d < best.1 {
                best = (i, d);
            }
        }
        best.0
    }
}

/// Seeded k-means++ with Lloyd iterations. With `k >= poses.len()` every pose is its own
/// cluster (K = 100 for 100 grasps: no clustering).
pub fn cluster_grasps(poses: &[FieldPose], k: usize, metric: &PoseMetric, seed: u64) -> Clustering {
    let n = poses.len();
    if n == 0 {
        return Clustering { assignment: Vec::new(), centres: Vec::new() };
    }
    if k >= n {
        return Clustering { assignment: (0..n).collect(), centres: poses.to_vec() };
    }
    let k = k.max(1);
    let mut rng = Rng::derive(seed, "kmeans", n as u64 * 1000 + k as u64);
    let mut centres = vec![poses[rng.below(n)]];
    let mut nearest_sq: Vec<f64> = poses.iter().map(|p| metric.distance(p, &centres[0]).powi(2)).collect();
    while centres.len() < k {
        let total: f64 = nearest_sq.iter().sum();
        let mut pick = rng.unit() * total;
        let mut chosen = n - 1;
        for (i, d) in nearest_sq.iter().enumerate() {
            if pick < *d {
                chosen = i;
                break;
            }
            pick -= d;
        }
        centres.push(poses[chosen]);
        for (i, p) in poses.iter().enumerate() {
            nearest_sq[i] = nearest_sq[i].min(metric.distance(p, &centres[centres.len() - 1]).powi(2));
        }
    }
    let mut assignment = vec![usize::MAX; n];
    for _ in 0..100 {
        let mut changed = false;
        for (i, p) in poses.iter().enumerate() {
            let c = Clustering { assignment: Vec::new(), centres: centres.clone() }.nearest(p, metric);
            if assignment[i] != c {
                assignment[i] = c;
                changed = true;
            }
        }
        for (j, centre) in centres.iter_mut().enumerate() {
            let members: Vec<&FieldPose> =
                poses.iter().zip(&assignment).filter(|(_, a)| **a == j).map(|(p, _)| p).collect();
            if !members.is_empty() {
                *centre = mean_pose(&members);
            }
        }
        if !changed {
            break;
        }
    }
    Clustering { assignment, centres }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Vector3};

    fn pose(x: f64, yaw: f64) -> FieldPose {
        FieldPose::from_isometry(&Isometry3::new(Vector3::new(x, 0.0, 0.0), Vector3::new(0.0, 0.0, yaw)))
    }

    #[test]
    fn averaged_quaternion_ignores_sign() {
        let q = pose(0.0, 0.4).rotation_xyzw;
        let flipped = q.map(|v| -v);
        let avg = average_rotation(&[q, flipped, q]);
        let d: f64 = avg.iter().zip(&q).map(|(a, b)| (a - b).abs()).sum();
        assert!(d < 1e-9, "{avg:?} vs {q:?}");
    }

    #[test]
    fn separates_obvious_groups_reproducibly_and_k_equal_n_is_identity() {
        let poses: Vec<FieldPose> = (0..30)
            .map(|i| pose(if i < 15 { 0.0 } else { 0.5 } + 0.001 * i as f64, if i < 15 { 0.1 } else { 2.0 }))
            .collect();
        let metric = PoseMetric::default();
        let c = cluster_grasps(&poses, 2, &metric, 7);
        assert!(c.assignment[..15].iter().all(|&a| a == c.assignment[0]));
        assert!(c.assignment[15..].iter().all(|&a| a == c.assignment[15]));
        assert_ne!(c.assignment[0], c.assignment[15]);
        assert_eq!(c, cluster_grasps(&poses, 2, &metric, 7));
        let identity = cluster_grasps(&poses, 30, &metric, 7);
        assert_eq!(identity.assignment, (0..30).collect::<Vec<_>>());
        assert_eq!(identity.centres, poses);
    }
}

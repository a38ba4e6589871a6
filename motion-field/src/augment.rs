//! Gaussian noise on field points, for robustness to pose-estimation error.

use crate::estimator_error::EstimatorError;
use crate::field::{FieldPoint, ReachTrack};
use crate::pose::FieldPose;
use nalgebra::{UnitQuaternion, Vector3};
use synthetic_rig::random::Rng;

/// Noise sigmas (defaults from NOTES.md: 2 cm, 5 degrees) and copies per point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseOptions {
    pub translation_sigma_m: f64,
    pub rotation_sigma_rad: f64,
    /// Noisy copies added per original point.
    pub copies: usize,
    pub seed: u64,
}

impl Default for NoiseOptions {
    fn default() -> Self {
        Self { translation_sigma_m: 0.02, rotation_sigma_rad: 5f64.to_radians(), copies: 2, seed: 1 }
    }
}

/// One noisy version of a pose.
pub fn perturb(pose: &FieldPose, options: &NoiseOptions, rng: &mut Rng) -> FieldPose {
    let iso = pose.to_isometry();
    let dt = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * options.translation_sigma_m;
    let dr = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * options.rotation_sigma_rad;
    let noisy = nalgebra::Isometry3::from_parts(
        (iso.translation.vector + dt).into(),
        UnitQuaternion::from_scaled_axis(dr) * iso.rotation,
    );
    FieldPose::from_isometry(&noisy)
}

/// The points plus `copies` noisy versions of each (labels unchanged).
pub fn augment(points: &[FieldPoint], options: &NoiseOptions) -> Vec<FieldPoint> {
    let mut rng = Rng::derive(options.seed, "augment", 0);
    let mut out = Vec::with_capacity(points.len() * (options.copies + 1));
    for p in points {
        out.push(p.clone());
        for _ in 0..options.copies {
            let mut noisy = p.clone();
            noisy.pose = perturb(&p.pose, options, &mut rng);
            out.push(noisy);
        }
    }
    out
}

/// What a model is trained to withstand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrainingNoise {
    /// The paper's: independent Gaussian noise on each point.
    Gaussian(NoiseOptions),
    /// An object-pose estimator's: a rigid bias per trial and a jitter per camera frame.
    Estimator(EstimatorError),
}

impl TrainingNoise {
    /// The field points with their noisy copies.
    pub fn augment_points(&self, points: &[FieldPoint]) -> Vec<FieldPoint> {
        match self {
            TrainingNoise::Gaussian(options) => augment(points, options),
            TrainingNoise::Estimator(error) => error.augment_points(points),
        }
    }

    /// The reach tracks a sequence head trains on, with their noisy copies. The paper's noise
    /// is on points only, so it leaves the tracks as they are.
    pub fn augment_tracks(&self, tracks: &[&ReachTrack]) -> Vec<ReachTrack> {
        match self {
            TrainingNoise::Gaussian(_) => tracks.iter().map(|t| (*t).clone()).collect(),
            TrainingNoise::Estimator(error) => error.augment_tracks(tracks),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_the_requested_sigma() {
        let options = NoiseOptions { copies: 1, ..Default::default() };
        let mut rng = Rng::derive(3, "t", 0);
        let base = FieldPose { translation: [0.1, 0.2, 0.3], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
        let n = 4000;
        let (mut sq_t, mut sq_r) = (0.0, 0.0);
        for _ in 0..n {
            let p = perturb(&base, &options, &mut rng);
            let (dt, dr) = p.distance_to(&base);
            sq_t += dt * dt;
            sq_r += dr * dr;
        }
        // Three axes: E|d|^2 = 3 sigma^2.
        let sigma_t = (sq_t / n as f64 / 3.0).sqrt();
        let sigma_r = (sq_r / n as f64 / 3.0).sqrt();
        assert!((sigma_t - 0.02).abs() < 0.001, "{sigma_t}");
        assert!((sigma_r - 5f64.to_radians()).abs() < 0.003, "{sigma_r}");
    }
}

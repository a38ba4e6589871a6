//! The noise-augmenter node: Gaussian noise on the translation and rotation of hand-in-object
//! poses, for robustness runs. Seeded; its config (seed, sigmas) is written into every
//! recording of the run by the logger (`mpf.pipeline` metadata), so a replay is reproducible.
//! Noisy samples carry the AUGMENTED flag; invalid samples pass through untouched.

use bus_types::{HandInObject, Pose, SampleFlags};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use pipeline_spec::{validate_config_as, In, NodeKindDescriptor, NodeRole, Out};
use seeded::Rng;
use serde::{Deserialize, Serialize};

/// `[nodes.<id>.config]` of a noise-augmenter (defaults: NOTES.md's 2 cm and 5 degrees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub translation_sigma_m: f64,
    pub rotation_sigma_deg: f64,
    pub seed: u64,
}

impl Default for Config {
    fn default() -> Self {
        Self { translation_sigma_m: 0.02, rotation_sigma_deg: 5.0, seed: 1 }
    }
}

/// The ports, declared once: the descriptor lists them and `main` opens them.
pub const HAND_IN: In<HandInObject> = In::new("hand");
pub const HAND_OUT: Out<HandInObject> = Out::new("hand");

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "noise-augmenter",
    binary: "mpf-noise-augmenter",
    role: NodeRole::Transform,
    summary: "seeded Gaussian noise on hand-in-object poses (robustness runs)",
    inputs: &[HAND_IN.descriptor()],
    accepts_any_input: false,
    outputs: &[HAND_OUT.descriptor()],
    validate_config: validate_config_as::<Config>,
};

/// The augmenter's logic.
pub struct NoiseAugmenter {
    config: Config,
    rng: Rng,
}

impl NoiseAugmenter {
    pub fn new(config: Config) -> Self {
        Self { rng: Rng::derive(config.seed, "noise-augmenter", 0), config }
    }

    /// The sample with noise added (VALID samples only).
    pub fn augment(&mut self, sample: &HandInObject) -> HandInObject {
        let mut out = *sample;
        if !sample.flags.contains(SampleFlags::VALID) {
            return out;
        }
        let Ok(pose) = sample.pose.to_isometry() else {
            out.flags = (out.flags & !SampleFlags::VALID) | SampleFlags::REJECTED_INPUT;
            return out;
        };
        let dt =
            Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal()) * self.config.translation_sigma_m;
        let dr = Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal())
            * self.config.rotation_sigma_deg.to_radians();
        let noisy = Isometry3::from_parts(
            (pose.translation.vector + dt).into(),
            UnitQuaternion::from_scaled_axis(dr) * pose.rotation,
        );
        out.pose = Pose::from_isometry(&noisy);
        out.flags |= SampleFlags::AUGMENTED;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeded_noise_of_the_requested_size_on_valid_samples_only() {
        let sample = HandInObject {
            flags: SampleFlags::VALID,
            pose: Pose { translation: [0.1, 0.2, 0.3], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] },
            ..Default::default()
        };
        let config = Config { translation_sigma_m: 0.02, rotation_sigma_deg: 5.0, seed: 4 };
        let mut a = NoiseAugmenter::new(config.clone());
        let mut b = NoiseAugmenter::new(config);
        let n = 3000;
        let mut sq = 0.0;
        for _ in 0..n {
            let x = a.augment(&sample);
            assert_eq!(x, b.augment(&sample), "same seed, same noise");
            assert_eq!(x.flags, SampleFlags::VALID | SampleFlags::AUGMENTED);
            assert!(x.pose.validate().is_ok());
            sq += (0..3).map(|k| (x.pose.translation[k] - sample.pose.translation[k]).powi(2)).sum::<f64>();
        }
        let sigma = (sq / n as f64 / 3.0).sqrt();
        assert!((sigma - 0.02).abs() < 0.001, "{sigma}");
        let invalid = HandInObject { flags: SampleFlags::STALE, ..sample };
        assert_eq!(a.augment(&invalid), invalid, "untouched");
    }
}

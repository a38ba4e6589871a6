//! A rigid pose as it travels on the bus, and its conversions to and from nalgebra.

use iceoryx2::prelude::ZeroCopySend;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

/// Tolerance on `|q| - 1` above which a quaternion is rejected rather than renormalised.
pub const UNIT_NORM_TOLERANCE: f64 = 1e-3;

/// A rigid transform: translation in metres, rotation as a unit quaternion `[x, y, z, w]`.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct Pose {
    pub translation: [f64; 3],
    pub rotation_xyzw: [f64; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

/// Why a pose may not travel downstream.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PoseError {
    /// A component is NaN or infinite.
    NotFinite,
    /// The quaternion's norm is off unit by more than [`UNIT_NORM_TOLERANCE`].
    NonUnitQuaternion { norm: f64 },
}

impl core::fmt::Display for PoseError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PoseError::NotFinite => write!(f, "pose has a NaN or infinite component"),
            PoseError::NonUnitQuaternion { norm } => {
                write!(f, "quaternion norm is {norm:.6}, expected 1 (+-{UNIT_NORM_TOLERANCE})")
            }
        }
    }
}

impl std::error::Error for PoseError {}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose = Pose { translation: [0.0; 3], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };

    /// Checks that the pose may be used: finite, and a unit quaternion.
    pub fn validate(&self) -> Result<(), PoseError> {
        if !self.translation.iter().chain(self.rotation_xyzw.iter()).all(|v| v.is_finite()) {
            return Err(PoseError::NotFinite);
        }
        let norm = self.rotation_xyzw.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > UNIT_NORM_TOLERANCE {
            return Err(PoseError::NonUnitQuaternion { norm });
        }
        Ok(())
    }

    /// Converts a validated pose; the quaternion is renormalised (it is within tolerance).
    pub fn to_isometry(&self) -> Result<Isometry3<f64>, PoseError> {
        self.validate()?;
        let [x, y, z, w] = self.rotation_xyzw;
        let rotation = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let [tx, ty, tz] = self.translation;
        Ok(Isometry3::from_parts(Translation3::new(tx, ty, tz), rotation))
    }

    /// The pose of an isometry, with the canonical quaternion sign `w >= 0`.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let q = iso.rotation.quaternion();
        let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
        Pose {
            translation: [iso.translation.x, iso.translation.y, iso.translation.z],
            rotation_xyzw: [sign * q.i, sign * q.j, sign * q.k, sign * q.w],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{offset_of, size_of};
    use nalgebra::Vector3;

    #[test]
    fn layout_is_pinned() {
        assert_eq!(size_of::<Pose>(), 56);
        assert_eq!(offset_of!(Pose, rotation_xyzw), 24);
    }

    #[test]
    fn isometry_round_trip_keeps_canonical_sign() {
        let iso = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, 0.5, -2.9));
        let pose = Pose::from_isometry(&iso);
        assert!(pose.rotation_xyzw[3] >= 0.0);
        let back = pose.to_isometry().unwrap();
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-12);
    }

    #[test]
    fn rejects_nan_and_non_unit() {
        let mut pose = Pose::IDENTITY;
        pose.translation[1] = f64::NAN;
        assert_eq!(pose.validate(), Err(PoseError::NotFinite));
        let pose = Pose { translation: [0.0; 3], rotation_xyzw: [0.0, 0.0, 0.0, 1.1] };
        assert!(matches!(pose.validate(), Err(PoseError::NonUnitQuaternion { .. })));
        assert!(pose.to_isometry().is_err());
    }
}

//! The pose of a field point as the network sees it.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// A hand pose in the object frame: translation (m) and quaternion `[x, y, z, w]` with the
/// canonical sign `w >= 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldPose {
    pub translation: [f64; 3],
    pub rotation_xyzw: [f64; 4],
}

impl FieldPose {
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let q = iso.rotation.quaternion();
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        Self { translation: iso.translation.vector.into(), rotation_xyzw: [s * q.i, s * q.j, s * q.k, s * q.w] }
    }

    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [x, y, z, w] = self.rotation_xyzw;
        Isometry3::from_parts(
            Translation3::from(Vector3::from(self.translation)),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        )
    }

    /// Translation distance (m) and rotation angle (rad) to another pose.
    pub fn distance_to(&self, other: &FieldPose) -> (f64, f64) {
        let dt = (Vector3::from(self.translation) - Vector3::from(other.translation)).norm();
        let a = self.to_isometry().rotation.angle_to(&other.to_isometry().rotation);
        (dt, a)
    }
}

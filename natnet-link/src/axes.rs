//! Motive streams in a Y-up world unless its streaming up-axis is set to Z; mpf's world is Z up.
//!
//! Y-up (x right, y up, z toward the viewer) to Z-up is the rotation of +90 deg about x:
//! `(x, y, z) -> (x, -z, y)`, and orientations are conjugated by the same rotation.

use serde::{Deserialize, Serialize};

/// Which axis the stream's world has pointing up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// Motive's default.
    #[default]
    Y,
    Z,
}

const HALF_SQRT2: f64 = std::f64::consts::FRAC_1_SQRT_2;
/// +90 deg about x (Y-up to Z-up) and its inverse, `[x, y, z, w]`.
const Y_TO_Z: [f64; 4] = [HALF_SQRT2, 0.0, 0.0, HALF_SQRT2];
const Z_TO_Y: [f64; 4] = [-HALF_SQRT2, 0.0, 0.0, HALF_SQRT2];

/// `q1 * q2` for `[x, y, z, w]` quaternions.
fn mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

impl UpAxis {
    /// A pose of this stream's world expressed in the Z-up world.
    pub fn to_z_up(self, position: [f64; 3], rotation_xyzw: [f64; 4]) -> ([f64; 3], [f64; 4]) {
        match self {
            UpAxis::Z => (position, rotation_xyzw),
            UpAxis::Y => {
                let [x, y, z] = position;
                ([x, -z, y], mul(mul(Y_TO_Z, rotation_xyzw), Z_TO_Y))
            }
        }
    }

    /// A Z-up pose expressed in this stream's world (what a simulated server sends).
    pub fn from_z_up(self, position: [f64; 3], rotation_xyzw: [f64; 4]) -> ([f64; 3], [f64; 4]) {
        match self {
            UpAxis::Z => (position, rotation_xyzw),
            UpAxis::Y => {
                let [x, y, z] = position;
                ([x, z, -y], mul(mul(Z_TO_Y, rotation_xyzw), Y_TO_Z))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};

    fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        let q = UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]));
        let r = q * Vector3::new(v[0], v[1], v[2]);
        [r.x, r.y, r.z]
    }

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn motive_up_becomes_z_and_frames_stay_right_handed() {
        let (up, _) = UpAxis::Y.to_z_up([0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
        assert!(close(up, [0.0, 0.0, 1.0]));
        let (toward_viewer, _) = UpAxis::Y.to_z_up([0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]);
        assert!(close(toward_viewer, [0.0, -1.0, 0.0]));
        // A body yawed 90 deg about Motive's up axis is yawed 90 deg about Z after conversion.
        let yaw = [0.0, HALF_SQRT2, 0.0, HALF_SQRT2];
        let (_, q) = UpAxis::Y.to_z_up([0.0; 3], yaw);
        // (Motive: +90 deg about y takes x to -z, which is +y in the Z-up world.)
        assert!(close(rotate(q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]));
        // Rotating a body-fixed vector then converting equals converting then rotating.
        let q0 = [0.1, -0.3, 0.2, 0.927_361_8];
        let v = [0.3, -0.7, 0.2];
        let (converted, qz) = UpAxis::Y.to_z_up([0.0; 3], q0);
        let (rv, _) = UpAxis::Y.to_z_up(rotate(q0, v), [0.0, 0.0, 0.0, 1.0]);
        let (vz, _) = UpAxis::Y.to_z_up(v, [0.0, 0.0, 0.0, 1.0]);
        assert!(close(converted, [0.0; 3]));
        assert!(close(rotate(qz, vz), rv));
    }

    #[test]
    fn round_trip_is_exact_to_rounding() {
        let p = [0.4, 1.2, -0.3];
        let q = [0.1, -0.3, 0.2, 0.927_361_8];
        let (py, qy) = UpAxis::Y.from_z_up(p, q);
        let (pz, qz) = UpAxis::Y.to_z_up(py, qy);
        assert!(close(pz, p));
        assert!(qz.iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-12));
        assert_eq!(UpAxis::Z.to_z_up(p, q), (p, q));
    }
}

//! Pose to network input.

use motion_field::FieldPose;
use mpfnet::checkpoint::InputKind;

/// A pose that cannot be fed to a network.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    #[error("the pose has a non-finite value")]
    NotFinite,
    #[error("the rotation is not a unit quaternion (norm {0})")]
    NotUnit(f64),
}

/// The network input of a hand pose in the object frame: 3-D (translation, m) or 7-D
/// (quaternion `[x, y, z, w]` with the canonical sign `w >= 0`, then translation). q and -q are
/// the same rotation; the sign rule makes the network see one of them.
pub fn encode(translation: [f64; 3], rotation_xyzw: [f64; 4], input: InputKind) -> Result<Vec<f32>, EncodeError> {
    if translation.iter().chain(&rotation_xyzw).any(|v| !v.is_finite()) {
        return Err(EncodeError::NotFinite);
    }
    let norm = rotation_xyzw.iter().map(|v| v * v).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > bus_types::UNIT_NORM_TOLERANCE {
        return Err(EncodeError::NotUnit(norm));
    }
    let t = translation.map(|v| v as f32);
    Ok(match input {
        InputKind::SevenD => {
            let sign = if rotation_xyzw[3] < 0.0 { -1.0 } else { 1.0 };
            let q = rotation_xyzw.map(|v| (sign * v) as f32);
            vec![q[0], q[1], q[2], q[3], t[0], t[1], t[2]]
        }
        InputKind::ThreeD => t.to_vec(),
    })
}

/// [`encode`] for a field point's pose (finite and unit by construction).
pub fn encode_field(pose: &FieldPose, input: InputKind) -> Vec<f32> {
    encode(pose.translation, pose.rotation_xyzw, input).unwrap_or_else(|_| vec![f32::NAN; input.dims()])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sign_rule_makes_q_and_minus_q_one_input() {
        let q = [0.1f64, -0.2, 0.3, -(1.0f64 - 0.14).sqrt()];
        let minus_q = q.map(|v| -v);
        let a = encode([0.1, 0.2, 0.3], q, InputKind::SevenD).unwrap();
        assert_eq!(a, encode([0.1, 0.2, 0.3], minus_q, InputKind::SevenD).unwrap());
        assert!(a[3] >= 0.0);
        assert_eq!(encode([0.1, 0.2, 0.3], q, InputKind::ThreeD).unwrap(), vec![0.1, 0.2, 0.3]);
        assert_eq!(encode([f64::NAN, 0.0, 0.0], q, InputKind::ThreeD), Err(EncodeError::NotFinite));
        assert!(matches!(encode([0.0; 3], [0.0, 0.0, 0.0, 2.0], InputKind::SevenD), Err(EncodeError::NotUnit(_))));
    }
}

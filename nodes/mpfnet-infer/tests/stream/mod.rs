//! A hand-in-object stream for the shipped model (shared by the test and the bench): reaches at
//! 240 Hz to class centroids of two objects in turn (rest, a 1.2 s minimum-jerk approach, hold),
//! with now and then an untracked, a stale or a NaN sample.

use bus_types::{HandInObject, Pose, SampleFlags, TraceHeader};
use grasp_model::ModelFile;
use nalgebra::{UnitQuaternion, Vector3};

pub fn shipped_model() -> ModelFile {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/mpfnet-7d-k100.safetensors");
    ModelFile::load(std::path::Path::new(path)).expect("the shipped model loads")
}

pub fn reaches(model: &ModelFile, reaches: usize) -> Vec<HandInObject> {
    let mut stream = Vec::new();
    let rate_hz = 240.0;
    for r in 0..reaches {
        let object = &model.objects[r % 2];
        let class = (r * 37) % object.classes();
        let grasp = Vector3::from(object.class_translation[class].map(f64::from));
        let [x, y, z, w] = object.class_rotation[class].map(f64::from);
        let grasp_rotation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        let start = grasp + Vector3::new(0.3, 0.2 - 0.04 * (r % 3) as f64, 0.25);
        let start_rotation = grasp_rotation * UnitQuaternion::from_euler_angles(0.4, -0.3, 0.6);
        for i in 0..(1.8 * rate_hz) as usize {
            let t = i as f64 / rate_hz;
            let s = ((t - 0.3) / 1.2).clamp(0.0, 1.0);
            let progress = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
            let translation = start + (grasp - start) * progress;
            let rotation = start_rotation.slerp(&grasp_rotation, progress);
            let q = rotation.coords;
            let seq = stream.len() as u64;
            let mut sample = HandInObject {
                trace: TraceHeader::new(seq, 1_000_000_000 + seq * 4_166_667),
                object_id: object.object_id,
                flags: SampleFlags::VALID,
                object_pose_age_ns: 0,
                pose: Pose { translation: translation.into(), rotation_xyzw: [q.x, q.y, q.z, q.w] },
                ..Default::default()
            };
            match seq % 400 {
                97 => sample.flags = SampleFlags::empty(),
                131 => sample.pose.translation[1] = f64::NAN,
                173 => sample.flags |= SampleFlags::STALE,
                _ => {}
            }
            stream.push(sample);
        }
    }
    stream
}

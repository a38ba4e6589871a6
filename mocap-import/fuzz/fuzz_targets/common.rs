//! What every importer's fuzz target checks: reading a take from outside never panics, and what
//! it yields is sound: every body pose a frame carries is a finite translation and a unit
//! quaternion, every marker finite, and solving a marker set over its markers gives only sound
//! poses too. Half the inputs corrupt a small valid take of the format (one byte changed, or the
//! file cut), so the fuzzer reaches past the header into the rows or the data blocks.

use mocap_import::marker_set::{BodyMarkers, BodySolver, MarkerSet};
use mocap_import::{RawFrame, TakeReader};

pub fn take_bytes(data: &[u8], seed: &[u8]) -> Vec<u8> {
    match data.split_first() {
        Some((&mode, rest)) if mode & 1 == 1 && rest.len() >= 4 => {
            let mut bytes = seed.to_vec();
            let at = u32::from_le_bytes([rest[0], rest[1], rest[2], rest[3]]) as usize % bytes.len().max(1);
            if mode & 2 == 2 {
                bytes.truncate(at);
            } else if let Some(b) = bytes.get_mut(at) {
                *b = rest.get(4).copied().unwrap_or(0);
            }
            bytes
        }
        _ => data.to_vec(),
    }
}

pub fn check(reader: &mut dyn TakeReader) {
    let header = reader.header().clone();
    // A body of the take's first three names that no other marker shares (a name two markers
    // share is refused by the solver, as it must be: that refusal is checked, not skipped).
    let unique: Vec<String> = header
        .markers
        .iter()
        .filter(|m| header.markers.iter().filter(|n| n == m).count() == 1)
        .take(3)
        .cloned()
        .collect();
    if let Some(shared) = header.markers.iter().find(|m| header.markers.iter().filter(|n| n == m).count() > 1) {
        let set = MarkerSet {
            body: [("b".to_string(), BodyMarkers { markers: vec![shared.clone(); 3], local_mm: vec![] })].into(),
            max_residual_mm: 5.0,
        };
        assert!(BodySolver::resolve(&set, &header.markers, "fuzz").is_err(), "a shared name is refused");
    }
    let mut solver = (unique.len() == 3).then(|| {
        let set = MarkerSet {
            body: [("b".to_string(), BodyMarkers { markers: unique, local_mm: vec![] })].into(),
            max_residual_mm: 5.0,
        };
        BodySolver::resolve(&set, &header.markers, "fuzz").expect("names taken from the take resolve")
    });
    let mut frame = RawFrame::for_header(&header);
    // Fuzz inputs are small: 200 frames (fewer of a wide take) reach every branch a longer
    // take would, and keep an execution cheap.
    let width = header.markers.len() + header.bodies.len() + 1;
    for _ in 0..(200.min(200_000 / width)).max(1) {
        match reader.next_frame(&mut frame) {
            Ok(true) => {}
            Ok(false) | Err(_) => break,
        }
        assert!(frame.time_s.is_finite());
        for body in frame.bodies.iter().flatten() {
            assert!(body.pose.to_isometry().is_ok(), "{:?}", body.pose);
        }
        for m in frame.markers.iter().flatten() {
            assert!(m.iter().all(|v| v.is_finite()));
        }
        if let Some(solver) = solver.as_mut() {
            solver.learn_templates(&frame.markers);
            for body in solver.solve(&frame.markers).into_iter().flatten() {
                assert!(body.pose.to_isometry().is_ok(), "{:?}", body.pose);
            }
        }
    }
    let _ = reader.notes();
}

/// A small take: two bodies over 6 frames, one untracked for a while.
pub fn session() -> Vec<bus_types::MocapFrame> {
    (0..6u64)
        .map(|i| {
            let pose = bus_types::Pose { translation: [0.1 * i as f64, 0.2, 0.8], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
            let mut f = bus_types::MocapFrame::of_bodies(i, i * 4_166_667, &[(1, "hand", pose), (2, "object", pose)]);
            if i == 3 {
                f.bodies[1].flags = bus_types::SampleFlags::empty();
            }
            f
        })
        .collect()
}

pub fn written(export: mocap_import::export::Export) -> Vec<u8> {
    let path = std::env::temp_dir().join(format!("mpf-fuzz-seed-{}-{export:?}", std::process::id()));
    mocap_import::export::write_session(&path, &session(), 240.0, export).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    bytes
}

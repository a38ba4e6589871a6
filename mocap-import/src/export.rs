//! A session's mocap frames written as a lab's software would export them, in every format
//! `mpf import` reads: the round-trip tests' and the import bench's stand-in for real takes.
//! Markers are placed on each body by a fixed cluster, so a marker set with the same
//! `local_mm` solves the bodies' own poses back.

use crate::c3d::{write_c3d, Storage};
use crate::marker_set::{BodyMarkers, MarkerSet};
use crate::motive_csv::{write_motive_csv, CsvLayout, RotationType};
use crate::qtm_tsv::{write_bodies_tsv, write_markers_tsv};
use crate::take::{BodySample, RawFrame};
use bus_types::MocapFrame;
use nalgebra::{Point3, Vector3};
use std::path::Path;

/// Marker positions in each body's frame (m): four markers, as a rigid-body marker cluster.
pub const CLUSTER_M: [[f64; 3]; 4] = [[0.03, 0.0, 0.0], [0.0, 0.04, 0.0], [0.0, 0.0, 0.05], [-0.02, -0.02, 0.01]];

/// An export format of [`write_session`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Export {
    /// Motive CSV with rigid bodies (quaternions, millimetres).
    MotiveBodies,
    /// Motive CSV with markers only.
    MotiveMarkers,
    /// C3D, float storage, with analog channels.
    C3dFloat,
    /// C3D, integer storage at 0.1 mm.
    C3dInteger,
    /// QTM TSV of 3D markers.
    QtmMarkers,
    /// QTM TSV of 6DOF bodies.
    QtmBodies,
}

impl Export {
    pub const ALL: [Export; 6] = [
        Export::MotiveBodies,
        Export::MotiveMarkers,
        Export::C3dFloat,
        Export::C3dInteger,
        Export::QtmMarkers,
        Export::QtmBodies,
    ];

    /// Whether the export carries markers (and needs [`marker_set`] to import).
    pub fn has_markers(self) -> bool {
        matches!(self, Export::MotiveMarkers | Export::C3dFloat | Export::C3dInteger | Export::QtmMarkers)
    }

    pub fn extension(self) -> &'static str {
        match self {
            Export::MotiveBodies | Export::MotiveMarkers => "csv",
            Export::C3dFloat | Export::C3dInteger => "c3d",
            Export::QtmMarkers | Export::QtmBodies => "tsv",
        }
    }
}

/// The body names of a session (those of its first frame).
pub fn body_names(frames: &[MocapFrame]) -> Vec<String> {
    frames.first().map(|f| f.bodies().iter().map(|b| b.name.as_string()).collect()).unwrap_or_default()
}

/// The marker set that solves [`write_session`]'s markers back into the bodies' poses.
pub fn marker_set(bodies: &[String]) -> MarkerSet {
    let body = bodies
        .iter()
        .map(|b| {
            let markers = (1..=CLUSTER_M.len()).map(|i| format!("{b}:M{i}")).collect();
            let local_mm = CLUSTER_M.iter().map(|p| p.map(|v| v * 1000.0)).collect();
            (b.clone(), BodyMarkers { markers, local_mm })
        })
        .collect();
    MarkerSet { body, max_residual_mm: 5.0 }
}

/// Per frame, every marker's position (metres; `None` where it is not seen).
pub type MarkerFrames = Vec<Vec<Option<[f64; 3]>>>;

/// Each body's cluster markers in every frame (`None` where the body is untracked).
pub fn markers_of(frames: &[MocapFrame]) -> (Vec<String>, MarkerFrames) {
    let names = body_names(frames);
    let labels = names.iter().flat_map(|b| (1..=CLUSTER_M.len()).map(move |i| format!("{b}:M{i}"))).collect();
    let markers = frames
        .iter()
        .map(|frame| {
            frame
                .bodies()
                .iter()
                .flat_map(|body| {
                    let pose = body.pose.to_isometry().ok().filter(|_| body.is_valid());
                    CLUSTER_M.iter().map(move |l| pose.map(|p| (p * Point3::from(Vector3::from(*l))).coords.into()))
                })
                .collect()
        })
        .collect();
    (labels, markers)
}

fn raw_frames(
    frames: &[MocapFrame],
    rate_hz: f64,
    with_bodies: bool,
    markers: Option<&[Vec<Option<[f64; 3]>>]>,
) -> Vec<RawFrame> {
    frames
        .iter()
        .enumerate()
        .map(|(i, frame)| RawFrame {
            frame_number: i as u64,
            time_s: i as f64 / rate_hz,
            bodies: if with_bodies {
                frame
                    .bodies()
                    .iter()
                    .map(|b| b.is_valid().then_some(BodySample { pose: b.pose, mean_error_m: b.mean_error_m }))
                    .collect()
            } else {
                vec![]
            },
            markers: markers.map(|m| m[i].clone()).unwrap_or_default(),
        })
        .collect()
}

/// Writes `frames` (a session at `rate_hz`) to `path` as `export`.
pub fn write_session(path: &Path, frames: &[MocapFrame], rate_hz: f64, export: Export) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(path)?);
    let names = body_names(frames);
    let ids: Vec<u32> = frames.first().map(|f| f.bodies().iter().map(|b| b.id).collect()).unwrap_or_default();
    match export {
        Export::MotiveBodies | Export::MotiveMarkers => {
            let markers = (export == Export::MotiveMarkers).then(|| markers_of(frames));
            let layout = CsvLayout {
                bodies: if markers.is_none() { names.into_iter().zip(ids).collect() } else { vec![] },
                markers: markers.as_ref().map(|m| m.0.clone()).unwrap_or_default(),
                rate_hz,
                units: "Millimeters".into(),
                rotation: RotationType::Quaternion,
            };
            let raw = raw_frames(frames, rate_hz, markers.is_none(), markers.as_ref().map(|m| m.1.as_slice()));
            write_motive_csv(&mut out, &layout, &raw)?;
        }
        Export::C3dFloat | Export::C3dInteger => {
            let (labels, markers) = markers_of(frames);
            let storage = if export == Export::C3dFloat { Storage::Float } else { Storage::Integer };
            write_c3d(&mut out, &labels, &markers, rate_hz, storage, if storage == Storage::Float { 2 } else { 0 })?;
        }
        Export::QtmMarkers => {
            let (labels, markers) = markers_of(frames);
            write_markers_tsv(&mut out, &labels, &markers, rate_hz)?;
        }
        Export::QtmBodies => {
            let poses: Vec<Vec<_>> =
                frames.iter().map(|f| f.bodies().iter().map(|b| b.is_valid().then_some(b.pose)).collect()).collect();
            write_bodies_tsv(&mut out, &names, &poses, rate_hz)?;
        }
    }
    std::io::Write::flush(&mut out)
}

//! C3D marker files (through the `c3dio` crate) as mocap frames: a marker set names which
//! markers form each rigid body, and each body's pose is solved from its markers per frame
//! (Kabsch: the rotation and translation that best map the body's marker template onto the
//! markers seen), with the RMS residual kept as the body's mean error. A body with fewer than
//! three markers seen, or a residual above the limit, is untracked in that frame (counted,
//! never invented).
//!
//! The body frame: the marker set may give each marker's position in the body (`local_mm`);
//! otherwise the first frame that sees every marker of the body defines it (origin at their
//! centroid, axes the world's). Lengths follow `POINT:UNITS` (mm, cm or m) into metres; the
//! world is taken as Z-up, the C3D convention of biomechanics (Motive exports it so when its
//! axes are set for Visual3D).

use bus_types::{FixedName, MocapFrame, Pose, RigidBody, SampleFlags, TraceHeader, MAX_RIGID_BODIES};
use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// A C3D import that cannot go on.
#[derive(Debug, thiserror::Error)]
pub enum C3dError {
    #[error("{path}: not a C3D file c3dio can read ({message})")]
    Parse { path: String, message: String },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

/// `[body.<name>]` tables: which markers form each body.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerSet {
    pub body: BTreeMap<String, BodyMarkers>,
    /// Largest RMS marker residual (mm) of a pose still called tracked (default 5).
    #[serde(default = "five")]
    pub max_residual_mm: f64,
}

fn five() -> f64 {
    5.0
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyMarkers {
    pub markers: Vec<String>,
    /// Each marker's position in the body frame (mm), in `markers` order.
    #[serde(default)]
    pub local_mm: Vec<[f64; 3]>,
}

/// What an import found, beside its frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct C3dReport {
    pub rate_hz: f64,
    pub units: String,
    /// Per body: frames it was untracked in (too few markers, or too large a residual).
    pub untracked: BTreeMap<String, usize>,
    /// Per body: the largest RMS residual of a tracked frame (m).
    pub worst_residual_m: BTreeMap<String, f64>,
}

/// The rotation and translation that best map `from` onto `to` (least squares), and the RMS
/// distance left.
pub fn kabsch(from: &[Point3<f64>], to: &[Point3<f64>]) -> Option<(Rotation3<f64>, Vector3<f64>, f64)> {
    if from.len() < 3 || from.len() != to.len() {
        return None;
    }
    let n = from.len() as f64;
    let cf = from.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let ct = to.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut h = Matrix3::zeros();
    for (f, t) in from.iter().zip(to) {
        h += (f.coords - cf) * (t.coords - ct).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (v_t.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0; // a reflection is not a pose
    }
    let rotation = Rotation3::from_matrix_unchecked(v_t.transpose() * d * u.transpose());
    let translation = ct - rotation * cf;
    let rms =
        (from.iter().zip(to).map(|(f, t)| (rotation * f.coords + translation - t.coords).norm_squared()).sum::<f64>()
            / n)
            .sqrt();
    Some((rotation, translation, rms))
}

/// A C3D take opened and checked against a marker set: its frames are solved one at a time
/// ([`C3dTake::next_frame`]), so no more than the file's own marker data is held in memory.
pub struct C3dTake {
    c3d: c3dio::C3d,
    metres: f64,
    /// Per body: its name, the file's column of each of its markers, the markers in its frame.
    bodies: Vec<(String, Vec<usize>, Vec<Point3<f64>>)>,
    max_residual: f64,
    base_ns: u64,
    next: usize,
    /// Filled in as frames are solved (the rate and units at once).
    pub report: C3dReport,
}

impl C3dTake {
    /// Opens `path` for `set`; capture times start at `base_ns`.
    pub fn open(path: &Path, set: &MarkerSet, base_ns: u64) -> Result<Self, C3dError> {
        let name = path.display().to_string();
        let invalid = |message: String| C3dError::Invalid { path: name.clone(), message };
        let c3d = c3dio::C3d::load_path(path.to_path_buf())
            .map_err(|e| C3dError::Parse { path: name.clone(), message: parse_reason(&e) })?;
        let points = &c3d.points;
        let labels: Vec<String> = points.labels.iter().map(|l| l.trim().to_string()).collect();
        let units: String = points.units.iter().collect::<String>().trim().to_string();
        let metres = match units.as_str() {
            "mm" => 0.001,
            "cm" => 0.01,
            "m" => 1.0,
            other => return Err(invalid(format!("POINT:UNITS is `{other}`; expected mm, cm or m"))),
        };
        let rate_hz = f64::from(points.frame_rate);
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(invalid(format!("POINT:RATE is {rate_hz}")));
        }
        if set.body.len() > MAX_RIGID_BODIES {
            return Err(invalid(format!(
                "the marker set names {} bodies; at most {MAX_RIGID_BODIES} are carried",
                set.body.len()
            )));
        }
        // Column of every marker of every body.
        let mut bodies = Vec::new();
        for (body, spec) in &set.body {
            let mut columns = Vec::new();
            for marker in &spec.markers {
                let column = labels.iter().position(|l| l == marker).ok_or_else(|| {
                    invalid(format!(
                        "the marker set's body `{body}` names marker `{marker}`, which the file does not have (its markers: {})",
                        labels.join(", ")
                    ))
                })?;
                columns.push(column);
            }
            if columns.len() < 3 {
                return Err(invalid(format!("body `{body}` has {} markers; a pose needs at least 3", columns.len())));
            }
            if !spec.local_mm.is_empty() && spec.local_mm.len() != columns.len() {
                return Err(invalid(format!(
                    "body `{body}`: {} `local_mm` positions for {} markers",
                    spec.local_mm.len(),
                    columns.len()
                )));
            }
            bodies.push((
                body.clone(),
                columns,
                spec.local_mm.iter().map(|p| Point3::from(Vector3::from(*p) * 0.001)).collect::<Vec<_>>(),
            ));
        }
        let mut take = Self {
            c3d,
            metres,
            bodies: Vec::new(),
            max_residual: set.max_residual_mm * 0.001,
            base_ns,
            next: 0,
            report: C3dReport { rate_hz, units, ..Default::default() },
        };
        // Templates from the first complete frame where the marker set gives none.
        let frames_n = take.frames();
        for (body, columns, template) in &mut bodies {
            if template.is_empty() {
                let full = (0..frames_n).find(|&f| columns.iter().all(|&c| take.seen(f, c).is_some())).ok_or_else(|| {
                    invalid(format!(
                        "no frame sees every marker of body `{body}`; give their positions as `local_mm` in the marker set"
                    ))
                })?;
                let markers: Vec<Point3<f64>> = columns.iter().map(|&c| take.seen(full, c).expect("seen")).collect();
                let centroid = markers.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / markers.len() as f64;
                *template = markers.iter().map(|p| Point3::from(p.coords - centroid)).collect();
            }
        }
        take.bodies = bodies;
        Ok(take)
    }

    /// Frames in the take.
    pub fn frames(&self) -> usize {
        self.c3d.points.points.rows()
    }

    /// Marker `column` at `frame` (metres), if the file has it there.
    fn seen(&self, frame: usize, column: usize) -> Option<Point3<f64>> {
        let p = &self.c3d.points.points[frame][column];
        let v = Vector3::new(f64::from(p.point[0]), f64::from(p.point[1]), f64::from(p.point[2])) * self.metres;
        // A missing marker: a negative residual, or the all-zero point exporters write for it.
        (p.residual >= 0.0 && v.norm() > 0.0 && v.iter().all(|x| x.is_finite())).then(|| Point3::from(v))
    }

    /// The next frame with every body solved (untracked where too few markers are seen or the
    /// residual is too large); none after the last.
    pub fn next_frame(&mut self) -> Option<MocapFrame> {
        let f = self.next;
        if f >= self.frames() {
            return None;
        }
        self.next += 1;
        let capture_ns = self.base_ns + (f as f64 * 1e9 / self.report.rate_hz).round() as u64;
        let mut frame = MocapFrame {
            trace: TraceHeader::new(f as u64, capture_ns),
            frame_number: f as u64,
            n_bodies: self.bodies.len() as u32,
            ..Default::default()
        };
        for (b, (body, columns, template)) in self.bodies.iter().enumerate() {
            let mut rigid = RigidBody { id: b as u32 + 1, name: FixedName::new(body), ..Default::default() };
            let (from, to): (Vec<_>, Vec<_>) =
                columns.iter().zip(template).filter_map(|(&c, l)| self.seen(f, c).map(|p| (*l, p))).unzip();
            match kabsch(&from, &to).filter(|(_, _, rms)| *rms <= self.max_residual) {
                Some((rotation, translation, rms)) => {
                    let q = UnitQuaternion::from_rotation_matrix(&rotation);
                    rigid.pose = Pose { translation: translation.into(), rotation_xyzw: [q.i, q.j, q.k, q.w] };
                    rigid.flags = SampleFlags::VALID;
                    rigid.mean_error_m = rms as f32;
                    let worst = self.report.worst_residual_m.entry(body.clone()).or_insert(0.0);
                    *worst = worst.max(rms);
                }
                None => *self.report.untracked.entry(body.clone()).or_insert(0) += 1,
            }
            frame.bodies[b] = rigid;
        }
        Some(frame)
    }
}

/// Reads `path` and solves every body of `set` per frame; capture times start at `base_ns`.
pub fn read_c3d(path: &Path, set: &MarkerSet, base_ns: u64) -> Result<(Vec<MocapFrame>, C3dReport), C3dError> {
    let mut take = C3dTake::open(path, set, base_ns)?;
    let mut frames = Vec::with_capacity(take.frames());
    while let Some(frame) = take.next_frame() {
        frames.push(frame);
    }
    Ok((frames, take.report))
}

/// Writes marker positions (metres; `None` for a missing marker, written as the all-zero point)
/// as a C3D file in millimetres, 0.1 mm integer resolution: the tests' stand-in for a take
/// exported from a real rig. `c3dio` 0.8 writes integer point data faithfully (its float data
/// reads back as the wrong format, and negative residuals do not survive).
pub fn write_c3d(
    path: &Path,
    labels: &[String],
    frames: &[Vec<Option<[f64; 3]>>],
    rate_hz: f64,
) -> Result<(), C3dError> {
    let name = path.display().to_string();
    let mut c3d = c3dio::C3d::new();
    for group in ["POINT", "ANALOG", "FORCE_PLATFORM", "EVENT", "MANUFACTURER", "SEG", "TRIAL"] {
        c3d.parameters.insert_group(group, String::new());
    }
    let mut grid = grid::Grid::new(frames.len(), labels.len());
    for (f, markers) in frames.iter().enumerate() {
        for (m, marker) in markers.iter().enumerate() {
            let point = marker.map(|p| p.map(|v| (v * 1000.0) as f32)).unwrap_or([0.0; 3]);
            grid[f][m] = c3dio::data::MarkerPoint { point, residual: 0.0, cameras: [marker.is_some(); 7] };
        }
    }
    c3d.points.points = grid;
    c3d.points.labels = labels.to_vec();
    c3d.points.descriptions = vec![String::new(); labels.len()];
    c3d.points.units = ['m', 'm', ' ', ' '];
    c3d.points.frame_rate = rate_hz as f32;
    c3d.points.scale_factor = 0.1;
    c3d.points.format = c3dio::data::DataFormat::Integer;
    c3d.write_path(path.to_path_buf())
        .map(|_| ())
        .map_err(|e| C3dError::Invalid { path: name, message: format!("cannot write: {}", write_reason(&e)) })
}

/// c3dio's reason for a load that failed: an I/O error by its own message, not as a Debug dump.
fn parse_reason(error: &c3dio::C3dParseError) -> String {
    match error {
        c3dio::C3dParseError::ReadError(io) => io.to_string(),
        other => other.to_string(),
    }
}

/// c3dio's reason for a write that failed, as [`parse_reason`] gives a load's.
fn write_reason(error: &c3dio::C3dWriteError) -> String {
    use c3dio::C3dWriteError as E;
    match error {
        E::WriteError(_, io) | E::WriteHeaderError(io) | E::WriteParametersError(io) | E::WriteDataError(io) => {
            io.to_string()
        }
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kabsch_recovers_a_pose_and_refuses_too_few_markers() {
        let local = [
            Point3::new(0.03, 0.0, 0.0),
            Point3::new(0.0, 0.04, 0.0),
            Point3::new(0.0, 0.0, 0.05),
            Point3::new(-0.02, -0.02, 0.01),
        ];
        let rotation = Rotation3::from_euler_angles(0.4, -0.7, 2.0);
        let translation = Vector3::new(0.5, -0.2, 0.9);
        let seen: Vec<Point3<f64>> = local.iter().map(|p| Point3::from(rotation * p.coords + translation)).collect();
        let (r, t, rms) = kabsch(&local, &seen).unwrap();
        let off = |r: &Rotation3<f64>| (r.matrix() - rotation.matrix()).norm();
        assert!(off(&r) < 1e-9 && (t - translation).norm() < 1e-9 && rms < 1e-9);
        // Three of four markers still give the pose; two do not.
        let (r, _, _) = kabsch(&local[..3], &seen[..3]).unwrap();
        assert!(off(&r) < 1e-9);
        assert!(kabsch(&local[..2], &seen[..2]).is_none());
    }
}

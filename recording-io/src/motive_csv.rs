//! Motive's CSV export of rigid bodies (OptiTrack Motive 2.x/3.x, header enabled, Rotation Type
//! = Quaternion), read as mocap frames.
//!
//! The layout: line 1 holds `key,value` pairs (`Format Version`, `Capture Frame Rate`,
//! `Export Frame Rate`, `Rotation Type`, `Length Units`, ...); after a blank line, five header
//! rows name each column's asset type (`Rigid Body`, `Rigid Body Marker`, `Marker`), asset
//! name, asset id, quantity (`Rotation`, `Position`, `Mean Marker Error`) and axis (`X`, `Y`,
//! `Z`, `W`); the first two columns are `Frame` and `Time (Seconds)`. Then one row per frame;
//! an untracked body's cells are empty. Only rigid bodies are read.
//!
//! Conversion: lengths to metres; Motive's Y-up world to our Z-up one, (x, y, z) -> (x, -z, y),
//! a +90 deg turn r about x applied to the world: positions turn, orientations become r q (each
//! body keeps the local axes Motive gave it, so a pose in another body's frame is unchanged),
//! unless the export was made Z-up.

use bus_types::{FixedName, MocapFrame, Pose, RigidBody, SampleFlags, TraceHeader, MAX_RIGID_BODIES};
use std::io::BufRead;

/// A Motive CSV that cannot be read; `line` is 1-based.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    #[error("{file}:{line}: {message}")]
    At { file: String, line: usize, message: String },
    #[error("cannot read {file}: {source}")]
    Io { file: String, source: std::io::Error },
}

/// Which axis is up in the export (Motive's default is Y).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpAxis {
    Y,
    Z,
}

/// What the header says.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvHeader {
    pub export_rate_hz: f64,
    pub capture_rate_hz: f64,
    /// Metres per length unit of the file.
    pub metres_per_unit: f64,
    pub units: String,
    pub bodies: Vec<String>,
}

/// A rigid body's pose columns, (quantity, axis), in the order a Motive export writes them.
const POSE_COLUMNS: [(&str, &str); 7] = [
    ("Rotation", "X"),
    ("Rotation", "Y"),
    ("Rotation", "Z"),
    ("Rotation", "W"),
    ("Position", "X"),
    ("Position", "Y"),
    ("Position", "Z"),
];

struct BodyColumns {
    name: String,
    id: u32,
    /// `Mean Marker Error`, when exported.
    error_column: Option<usize>,
    /// Rotation X, Y, Z, W then position X, Y, Z.
    columns: [usize; 7],
}

/// Streams the frames of a Motive CSV export.
pub struct MotiveCsv<R: BufRead> {
    file: String,
    lines: std::io::Lines<R>,
    line: usize,
    pub header: CsvHeader,
    bodies: Vec<BodyColumns>,
    up: UpAxis,
    base_ns: u64,
    /// Time and frame number of the last row, to check the spacing.
    previous: Option<(f64, u64)>,
}

fn header_pairs(line: &str) -> Vec<(String, String)> {
    let cells: Vec<&str> = line.split(',').collect();
    cells.chunks(2).filter(|c| c.len() == 2).map(|c| (c[0].trim().to_string(), c[1].trim().to_string())).collect()
}

impl<R: BufRead> MotiveCsv<R> {
    /// Reads the header; `file` names the input in errors; `base_ns` is the capture time of
    /// the take's time 0.
    pub fn new(file: &str, reader: R, up: UpAxis, base_ns: u64) -> Result<Self, CsvError> {
        let mut csv = MotiveCsv {
            file: file.to_string(),
            lines: reader.lines(),
            line: 0,
            header: CsvHeader {
                export_rate_hz: 0.0,
                capture_rate_hz: 0.0,
                metres_per_unit: 1.0,
                units: String::new(),
                bodies: vec![],
            },
            bodies: vec![],
            up,
            base_ns,
            previous: None,
        };
        csv.read_metadata_line()?;
        let rows = csv.read_column_rows()?;
        csv.resolve_bodies(&rows)?;
        Ok(csv)
    }

    /// Line 1: the format, rotation type, frame rates and length units.
    fn read_metadata_line(&mut self) -> Result<(), CsvError> {
        let first = self.next_line()?.ok_or_else(|| self.error("empty file: not a Motive CSV export"))?;
        let pairs = header_pairs(&first);
        let get = |key: &str| pairs.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str());
        if get("Format Version").is_none() {
            return Err(
                self.error("not a Motive CSV export (no `Format Version` in line 1); export with the header enabled")
            );
        }
        if let Some(rotation) = get("Rotation Type").filter(|r| *r != "Quaternion") {
            return Err(self.error(&format!("rotations are `{rotation}`; export with Rotation Type = Quaternion")));
        }
        let rate = |key: &str| get(key).and_then(|v| v.parse::<f64>().ok()).filter(|r| r.is_finite() && *r > 0.0);
        self.header.export_rate_hz =
            rate("Export Frame Rate").ok_or_else(|| self.error("no valid `Export Frame Rate` in the header"))?;
        self.header.capture_rate_hz = rate("Capture Frame Rate").unwrap_or(self.header.export_rate_hz);
        let units = get("Length Units").unwrap_or("Meters").to_string();
        self.header.metres_per_unit = match units.as_str() {
            "Meters" => 1.0,
            "Centimeters" => 0.01,
            "Millimeters" => 0.001,
            other => {
                return Err(self.error(&format!("unknown Length Units `{other}` (Meters, Centimeters or Millimeters)")))
            }
        };
        self.header.units = units;
        Ok(())
    }

    /// The five column header rows (types, names, ids, quantities, axes), blank lines skipped.
    fn read_column_rows(&mut self) -> Result<Vec<Vec<String>>, CsvError> {
        let mut rows = Vec::new();
        while rows.len() < 5 {
            let line = self.next_line()?.ok_or_else(|| self.error("the file ends inside its column header rows"))?;
            if !line.trim().is_empty() {
                rows.push(line.split(',').map(|c| c.trim().to_string()).collect::<Vec<_>>());
            }
        }
        Ok(rows)
    }

    /// Each rigid body's columns (its pose's seven, and its marker error where exported).
    fn resolve_bodies(&mut self, rows: &[Vec<String>]) -> Result<(), CsvError> {
        let (types, names, ids, quantities, axes) = (&rows[0], &rows[1], &rows[2], &rows[3], &rows[4]);
        if axes.first().map(String::as_str) != Some("Frame") {
            return Err(self.error("expected the column row `Frame,Time (Seconds),X,Y,...` here"));
        }
        let mut order: Vec<String> = Vec::new();
        for (c, ty) in types.iter().enumerate().skip(2) {
            if ty == "Rigid Body" && !order.contains(&names[c]) {
                order.push(names[c].clone());
            }
        }
        if order.is_empty() {
            return Err(self.error("no rigid body columns; export with Rigid Bodies enabled"));
        }
        if order.len() > MAX_RIGID_BODIES {
            return Err(self.error(&format!("{} rigid bodies; at most {MAX_RIGID_BODIES} are carried", order.len())));
        }
        for name in &order {
            let find = |quantity: &str, axis: &str| {
                (2..types.len()).find(|&c| {
                    types[c] == "Rigid Body"
                        && names.get(c) == Some(name)
                        && quantities.get(c).map(String::as_str) == Some(quantity)
                        && axes.get(c).map(String::as_str) == Some(axis)
                })
            };
            let mut columns = [0usize; 7];
            for (k, (quantity, axis)) in POSE_COLUMNS.into_iter().enumerate() {
                columns[k] = find(quantity, axis).ok_or_else(|| {
                    self.error(&format!("rigid body `{name}` has no `{quantity} {axis}` column; export its rotation (as a quaternion) and position"))
                })?;
            }
            let id = ids.get(columns[0]).and_then(|v| v.parse().ok()).unwrap_or(0);
            let error_column = find("Mean Marker Error", "");
            self.bodies.push(BodyColumns { name: name.clone(), id, error_column, columns });
        }
        self.header.bodies = order;
        Ok(())
    }

    fn error(&self, message: &str) -> CsvError {
        CsvError::At { file: self.file.clone(), line: self.line.max(1), message: message.to_string() }
    }

    fn next_line(&mut self) -> Result<Option<String>, CsvError> {
        match self.lines.next() {
            None => Ok(None),
            Some(Ok(line)) => {
                self.line += 1;
                Ok(Some(line))
            }
            Some(Err(source)) => Err(CsvError::Io { file: self.file.clone(), source }),
        }
    }

    /// Z-up metres of a Motive position.
    fn position(&self, v: [f64; 3]) -> [f64; 3] {
        let s = self.header.metres_per_unit;
        match self.up {
            UpAxis::Y => [v[0] * s, -v[2] * s, v[1] * s],
            UpAxis::Z => [v[0] * s, v[1] * s, v[2] * s],
        }
    }

    /// A Motive orientation (x, y, z, w) in the Z-up world: r q, r = +90 deg about x.
    fn rotation(&self, q: [f64; 4]) -> [f64; 4] {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let [x, y, z, w] = q;
        match self.up {
            UpAxis::Y => [s * (x + w), s * (y - z), s * (z + y), s * (w - x)],
            UpAxis::Z => q,
        }
    }

    /// The next frame; `None` at the end. Rows whose time does not follow the export rate (a
    /// file cut together from takes of another rate) are an error at their line.
    pub fn next_frame(&mut self) -> Result<Option<MocapFrame>, CsvError> {
        let line = loop {
            match self.next_line()? {
                None => return Ok(None),
                Some(l) if l.trim().is_empty() => continue,
                Some(l) => break l,
            }
        };
        let cells: Vec<&str> = line.split(',').collect();
        let number = |c: usize| cells.get(c).map(|v| v.trim()).filter(|v| !v.is_empty());
        let frame_number: u64 = number(0)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| self.error(&format!("`{}` is not a frame number", cells[0])))?;
        let time: f64 = number(1)
            .and_then(|v| v.parse().ok())
            .filter(|t: &f64| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| self.error("no valid time in the second column"))?;
        let period = 1.0 / self.header.export_rate_hz;
        if let Some((previous, previous_frame)) = self.previous {
            let expected = (frame_number.saturating_sub(previous_frame)) as f64 * period;
            if (time - previous - expected).abs() > 0.5 * period {
                return Err(self.error(&format!(
                    "frame {frame_number} comes {:.1} ms after frame {previous_frame}, but the header's Export Frame Rate is {} Hz ({:.1} ms): rows of another rate?",
                    1e3 * (time - previous),
                    self.header.export_rate_hz,
                    1e3 * expected
                )));
            }
        }
        self.previous = Some((time, frame_number));
        let mut frame = MocapFrame {
            trace: TraceHeader::new(frame_number, self.base_ns + (time * 1e9).round() as u64),
            frame_number,
            n_bodies: self.bodies.len() as u32,
            ..Default::default()
        };
        for (b, body) in self.bodies.iter().enumerate() {
            let values: Vec<Option<f64>> =
                body.columns.iter().map(|&c| number(c).and_then(|v| v.parse().ok())).collect();
            let mut rigid = RigidBody { id: body.id, name: FixedName::new(&body.name), ..Default::default() };
            if values.iter().all(|v| v.is_some_and(f64::is_finite)) {
                let v: Vec<f64> = values.into_iter().map(|v| v.unwrap_or(0.0)).collect();
                let q = self.rotation([v[0], v[1], v[2], v[3]]);
                let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
                if (norm - 1.0).abs() > 1e-3 {
                    return Err(
                        self.error(&format!("rigid body `{}`: its quaternion has norm {norm:.4}, not 1", body.name))
                    );
                }
                rigid.pose =
                    Pose { translation: self.position([v[4], v[5], v[6]]), rotation_xyzw: q.map(|x| x / norm) };
                rigid.flags = SampleFlags::VALID;
                if let Some(error) = body.error_column.and_then(number).and_then(|v| v.parse::<f64>().ok()) {
                    rigid.mean_error_m = (error * self.header.metres_per_unit) as _;
                }
            } else if values.iter().any(|v| v.is_some()) {
                return Err(
                    self.error(&format!("rigid body `{}` has some of its cells empty: a cut or edited row", body.name))
                );
            }
            frame.bodies[b] = rigid;
        }
        Ok(Some(frame))
    }

    /// The line last read (1-based).
    pub fn line(&self) -> usize {
        self.line
    }
}

/// Writes frames in Motive's CSV layout (Y-up, the given units), as a Motive export would: the
/// tests' stand-in for a take from a real rig.
pub fn write_motive_csv(
    out: &mut impl std::io::Write,
    frames: &[MocapFrame],
    rate_hz: f64,
    units: &str,
) -> std::io::Result<()> {
    let scale = match units {
        "Millimeters" => 1000.0,
        "Centimeters" => 100.0,
        _ => 1.0,
    };
    let names: Vec<(String, u32)> =
        frames.first().map(|f| f.bodies().iter().map(|b| (b.name.as_string(), b.id)).collect()).unwrap_or_default();
    writeln!(
        out,
        "Format Version,1.23,Take Name,mpf,Take Notes,,Capture Frame Rate,{rate_hz:.6},Export Frame Rate,{rate_hz:.6},Capture Start Time,2026-12-16 10.00.00.000 AM,Capture Start Frame,0,Total Frames in Take,{n},Total Exported Frames,{n},Rotation Type,Quaternion,Length Units,{units},Coordinate Space,Global",
        n = frames.len()
    )?;
    writeln!(out)?;
    let mut rows: [String; 5] =
        [",Type".into(), ",Name".into(), ",ID".into(), ",".into(), "Frame,Time (Seconds)".into()];
    for (name, id) in &names {
        for (quantity, axis) in POSE_COLUMNS.into_iter().chain([("Mean Marker Error", "")]) {
            for (row, value) in rows.iter_mut().zip(["Rigid Body", name.as_str(), &id.to_string(), quantity, axis]) {
                row.push(',');
                row.push_str(value);
            }
        }
    }
    for row in &rows {
        writeln!(out, "{row}")?;
    }
    let t0 = frames.first().map(|f| f.trace.capture_ns).unwrap_or(0);
    for (i, frame) in frames.iter().enumerate() {
        write!(out, "{i},{:.6}", (frame.trace.capture_ns - t0) as f64 / 1e9)?;
        for body in frame.bodies() {
            if body.is_valid() {
                let [x, y, z] = body.pose.translation;
                // Z-up to Motive's Y-up, the inverse of the import: (x, y, z) -> (x, z, -y) and
                // q -> r^-1 q.
                let [a, b, c, d] = body.pose.rotation_xyzw;
                let s = std::f64::consts::FRAC_1_SQRT_2;
                let (qx, qy, qz, qw) = (s * (a - d), s * (b + c), s * (c - b), s * (d + a));
                write!(
                    out,
                    ",{qx:.9},{qy:.9},{qz:.9},{qw:.9},{:.6},{:.6},{:.6},0.000100",
                    x * scale,
                    z * scale,
                    -y * scale
                )?;
            } else {
                write!(out, ",,,,,,,,")?;
            }
        }
        writeln!(out)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(i: u64, valid: bool) -> MocapFrame {
        let mut f =
            MocapFrame { trace: TraceHeader::new(i, 1_000_000_000 + i * 4_166_667), n_bodies: 2, ..Default::default() };
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.2, 0.1 * i as f64);
        let pose = Pose { translation: [0.1 * i as f64, 0.2, 0.3], rotation_xyzw: [q.i, q.j, q.k, q.w] };
        f.bodies[0] =
            RigidBody { id: 1, flags: SampleFlags::VALID, name: FixedName::new("hand"), pose, ..Default::default() };
        f.bodies[1] = RigidBody {
            id: 2,
            flags: if valid { SampleFlags::VALID } else { SampleFlags::empty() },
            name: FixedName::new("object"),
            pose,
            ..Default::default()
        };
        f
    }

    #[test]
    fn a_take_written_in_motives_layout_reads_back_as_the_same_frames() {
        let frames: Vec<MocapFrame> = (0..5).map(|i| frame(i, i != 3)).collect();
        let mut text = Vec::new();
        write_motive_csv(&mut text, &frames, 240.0, "Millimeters").unwrap();
        let mut csv = MotiveCsv::new("take.csv", &text[..], UpAxis::Y, 1_000_000_000).unwrap();
        assert_eq!(csv.header.bodies, ["hand", "object"]);
        assert_eq!(csv.header.units, "Millimeters");
        let mut read = Vec::new();
        while let Some(f) = csv.next_frame().unwrap() {
            read.push(f);
        }
        assert_eq!(read.len(), 5);
        for (a, b) in read.iter().zip(&frames) {
            assert!(a.trace.capture_ns.abs_diff(b.trace.capture_ns) < 1_000);
            for (x, y) in a.bodies().iter().zip(b.bodies()) {
                assert_eq!((x.name, x.id, x.is_valid()), (y.name, y.id, y.is_valid()));
                if y.is_valid() {
                    for k in 0..3 {
                        assert!((x.pose.translation[k] - y.pose.translation[k]).abs() < 1e-6);
                    }
                    let dot: f64 = x.pose.rotation_xyzw.iter().zip(&y.pose.rotation_xyzw).map(|(p, q)| p * q).sum();
                    assert!(dot.abs() > 1.0 - 1e-12, "same rotation");
                }
            }
        }
    }

    #[test]
    fn bad_exports_are_refused_at_their_line() {
        let frames: Vec<MocapFrame> = (0..3).map(|i| frame(i, true)).collect();
        let mut text = Vec::new();
        write_motive_csv(&mut text, &frames, 240.0, "Meters").unwrap();
        let text = String::from_utf8(text).unwrap();
        let euler = text.replace("Rotation Type,Quaternion", "Rotation Type,XYZ");
        let error = MotiveCsv::new("t.csv", euler.as_bytes(), UpAxis::Y, 0).err().unwrap().to_string();
        assert!(error.starts_with("t.csv:1: rotations are `XYZ`; export with Rotation Type = Quaternion"), "{error}");
        // Drop the object's position Z column from the header rows.
        let lines: Vec<&str> = text.lines().collect();
        let cut: Vec<String> =
            lines
                .iter()
                .enumerate()
                .map(|(i, l)| {
                    if (2..7).contains(&i) {
                        l.split(',').take(16).collect::<Vec<_>>().join(",")
                    } else {
                        l.to_string()
                    }
                })
                .collect();
        let error = MotiveCsv::new("t.csv", cut.join("\n").as_bytes(), UpAxis::Y, 0).err().unwrap().to_string();
        assert!(error.contains("rigid body `object` has no `Position Z` column"), "{error}");
        let edited = text.replacen("\n1,", "\n1,x", 1);
        let mut csv = MotiveCsv::new("t.csv", edited.as_bytes(), UpAxis::Y, 0).unwrap();
        assert!(csv.next_frame().unwrap().is_some());
        let error = csv.next_frame().err().unwrap().to_string();
        assert!(error.starts_with("t.csv:9: no valid time"), "{error}");
    }
}

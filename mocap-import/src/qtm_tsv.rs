//! Qualisys QTM's TSV exports, 3D markers (`DATA_INCLUDED 3D`) and 6DOF bodies (`6D`), read
//! line by line.
//!
//! The layout: `KEY<TAB>value...` header lines (`NO_OF_FRAMES`, `FREQUENCY`, `MARKER_NAMES` or
//! `BODY_NAMES`, ...), then, where the export includes it, a row of column names (`Frame`,
//! `Time`, `<marker> X`, ... or, for 6DOF, `X Y Z Roll Pitch Yaw Residual Rot[0] ... Rot[8]` per
//! body), then one row per frame. QTM writes lengths in millimetres, Z up. A missing marker is
//! written as zeros (or left empty, or NaN); an untracked body as NaN. A 6DOF body's
//! orientation is its rotation matrix, `Rot[0..8]` column by column.

use crate::take::{BodySample, RawFrame, TakeFormat, TakeHeader, TakeReader, UpAxis};
use crate::ImportError;
use bus_types::Pose;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};
use std::io::BufRead;

/// Which export this is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TsvKind {
    Markers,
    Bodies,
}

/// Columns of one body in a 6DOF export.
#[derive(Debug, Clone)]
struct BodyColumns {
    position: [usize; 3],
    rotation: [usize; 9],
    residual: Option<usize>,
}

/// A QTM TSV take, read row by row.
pub struct QtmTsv<R: BufRead> {
    file: String,
    input: R,
    line: u64,
    text: String,
    header: TakeHeader,
    kind: TsvKind,
    /// Columns of each marker's X, Y, Z (3D) .
    marker_columns: Vec<[usize; 3]>,
    bodies: Vec<BodyColumns>,
    frame_column: Option<usize>,
    time_column: Option<usize>,
    /// A data row read while looking for the column names.
    pending: Option<String>,
    rows: u64,
    previous_time: Option<f64>,
}

impl QtmTsv<std::io::BufReader<std::fs::File>> {
    pub fn open(path: &std::path::Path, up: Option<UpAxis>) -> Result<Self, ImportError> {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|e| ImportError::io(&name, &e))?;
        Self::new(&name, std::io::BufReader::with_capacity(1 << 20, file), up)
    }
}

impl<R: BufRead> QtmTsv<R> {
    pub fn new(file: &str, input: R, up: Option<UpAxis>) -> Result<Self, ImportError> {
        let mut tsv = QtmTsv {
            file: file.to_string(),
            input,
            line: 0,
            text: String::new(),
            header: TakeHeader {
                format: TakeFormat::QtmTsv,
                rate_hz: 0.0,
                units: "mm".to_string(),
                bodies: vec![],
                body_ids: vec![],
                markers: vec![],
                claimed_frames: None,
                up: up.unwrap_or(UpAxis::Z),
            },
            kind: TsvKind::Markers,
            marker_columns: vec![],
            bodies: vec![],
            frame_column: None,
            time_column: None,
            pending: None,
            rows: 0,
            previous_time: None,
        };
        tsv.read_header()?;
        Ok(tsv)
    }

    fn error(&self, column: Option<u64>, message: impl Into<String>) -> ImportError {
        ImportError::line(&self.file, self.line.max(1), column, message)
    }

    /// The next line (without its line end) into `self.text`; `false` at the end.
    fn next_line(&mut self) -> Result<bool, ImportError> {
        self.text.clear();
        match self.input.read_line(&mut self.text) {
            Ok(0) => Ok(false),
            Ok(_) => {
                self.line += 1;
                if self.line == 1 && self.text.starts_with('\u{feff}') {
                    self.text.drain(..3);
                }
                while self.text.ends_with('\n') || self.text.ends_with('\r') {
                    self.text.pop();
                }
                Ok(true)
            }
            Err(e) if e.kind() == std::io::ErrorKind::InvalidData => {
                Err(self.error(None, "not UTF-8 text: export the TSV from QTM again"))
            }
            Err(e) => Err(ImportError::io(&self.file, &e)),
        }
    }

    fn read_header(&mut self) -> Result<(), ImportError> {
        let mut included: Option<String> = None;
        let mut frames_claimed = None;
        loop {
            if !self.next_line()? {
                return Err(self.error(None, "the file ends in its header: no data rows"));
            }
            let cells: Vec<String> = self.text.split('\t').map(|c| c.trim().to_string()).collect();
            let key = cells[0].as_str();
            let first = cells.get(1).cloned().unwrap_or_default();
            match key {
                "" if cells.len() == 1 => continue,
                "NO_OF_FRAMES" => frames_claimed = first.parse::<u64>().ok(),
                "FREQUENCY" => {
                    self.header.rate_hz = first
                        .parse::<f64>()
                        .ok()
                        .filter(|r| r.is_finite() && *r > 0.0)
                        .ok_or_else(|| self.error(Some(2), format!("FREQUENCY `{first}` is not a frame rate")))?;
                }
                "DATA_INCLUDED" => included = Some(first),
                "MARKER_NAMES" => self.header.markers = cells[1..].iter().filter(|c| !c.is_empty()).cloned().collect(),
                "BODY_NAMES" => self.header.bodies = cells[1..].iter().filter(|c| !c.is_empty()).cloned().collect(),
                "Frame" | "Time" => {
                    self.resolve_named_columns(&cells)?;
                    break;
                }
                k if k.chars().next().is_some_and(|c| c.is_ascii_uppercase())
                    && k.chars().all(|c| c.is_ascii_uppercase() || c == '_' || c.is_ascii_digit()) => {}
                _ => {
                    // A data row straight after the header: the export has no column names.
                    self.pending = Some(self.text.clone());
                    self.resolve_positional_columns(cells.len())?;
                    break;
                }
            }
        }
        if self.line == 1 && frames_claimed.is_none() {
            return Err(self.error(None, "not a QTM TSV export (no NO_OF_FRAMES header line)"));
        }
        if self.header.rate_hz == 0.0 {
            return Err(self.error(None, "no FREQUENCY in the header"));
        }
        match included.as_deref() {
            Some("3D") | Some("6D") | None => {}
            Some(other) => {
                return Err(self.error(Some(2), format!("DATA_INCLUDED is `{other}`; export 3D or 6DOF data as TSV")))
            }
        }
        self.header.claimed_frames = frames_claimed;
        self.header.body_ids = (1..=self.header.bodies.len() as u32).collect();
        Ok(())
    }

    fn resolve_named_columns(&mut self, cells: &[String]) -> Result<(), ImportError> {
        self.frame_column = cells.iter().position(|c| c == "Frame");
        self.time_column = cells.iter().position(|c| c == "Time");
        if !self.header.bodies.is_empty() {
            self.kind = TsvKind::Bodies;
            // Each body's columns: the k-th `X`, `Rot[0]`, ... (or `<body> X`, ...).
            let nth = |name: &str, k: usize, body: &str| {
                let plain: Vec<usize> = (0..cells.len()).filter(|&c| cells[c] == name).collect();
                plain.get(k).copied().or_else(|| cells.iter().position(|c| *c == format!("{body} {name}")))
            };
            for (k, body) in self.header.bodies.clone().iter().enumerate() {
                let find = |name: &str| {
                    nth(name, k, body).ok_or_else(|| {
                        self.error(
                            None,
                            format!("body `{body}` has no `{name}` column; export 6DOF with the rotation matrix"),
                        )
                    })
                };
                let position = [find("X")?, find("Y")?, find("Z")?];
                let mut rotation = [0usize; 9];
                for (i, slot) in rotation.iter_mut().enumerate() {
                    *slot = find(&format!("Rot[{i}]"))?;
                }
                self.bodies.push(BodyColumns { position, rotation, residual: nth("Residual", k, body) });
            }
            return Ok(());
        }
        if self.header.markers.is_empty() {
            return Err(self.error(None, "no MARKER_NAMES or BODY_NAMES in the header"));
        }
        for marker in self.header.markers.clone() {
            let find = |axis: &str| {
                cells
                    .iter()
                    .position(|c| *c == format!("{marker} {axis}"))
                    .ok_or_else(|| self.error(None, format!("marker `{marker}` has no `{marker} {axis}` column")))
            };
            self.marker_columns.push([find("X")?, find("Y")?, find("Z")?]);
        }
        Ok(())
    }

    /// Columns by position: three per marker, from the first.
    fn resolve_positional_columns(&mut self, cells: usize) -> Result<(), ImportError> {
        if !self.header.bodies.is_empty() {
            return Err(self.error(None, "a 6DOF export without its column names; export with them"));
        }
        let n = self.header.markers.len();
        if n == 0 {
            return Err(self.error(None, "no MARKER_NAMES in the header"));
        }
        let offset = if cells == 3 * n + 2 { 2 } else { 0 };
        if offset == 2 {
            self.frame_column = Some(0);
            self.time_column = Some(1);
        }
        self.marker_columns = (0..n).map(|m| [offset + 3 * m, offset + 3 * m + 1, offset + 3 * m + 2]).collect();
        Ok(())
    }

    fn number(&self, cells: &[&str], c: usize) -> Result<Option<f64>, ImportError> {
        let Some(cell) = cells.get(c).map(|v| v.trim()) else { return Ok(None) };
        if cell.is_empty() || cell.eq_ignore_ascii_case("nan") || cell.eq_ignore_ascii_case("null") {
            return Ok(None);
        }
        cell.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .map(Some)
            .ok_or_else(|| self.error(Some(c as u64 + 1), format!("`{cell}` is not a number")))
    }

    fn body(&self, cells: &[&str], body: &BodyColumns, name: &str) -> Result<Option<BodySample>, ImportError> {
        let mut p = [0.0; 3];
        for (k, &c) in body.position.iter().enumerate() {
            match self.number(cells, c)? {
                Some(v) => p[k] = v * 0.001,
                None => return Ok(None),
            }
        }
        let mut r = [0.0; 9];
        for (k, &c) in body.rotation.iter().enumerate() {
            match self.number(cells, c)? {
                Some(v) => r[k] = v,
                None => return Ok(None),
            }
        }
        let residual = match body.residual {
            Some(c) => self.number(cells, c)?.unwrap_or(0.0),
            None => 0.0,
        };
        if residual < 0.0 {
            return Ok(None);
        }
        let m = Matrix3::from_column_slice(&r);
        if (m.transpose() * m - Matrix3::identity()).abs().max() > 1e-3 || m.determinant() < 0.0 {
            return Err(self.error(
                Some(body.rotation[0] as u64 + 1),
                format!("body `{name}`: Rot[0..8] is not a rotation matrix"),
            ));
        }
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        let q = self.header.up.rotation([q.i, q.j, q.k, q.w]);
        Ok(Some(BodySample {
            pose: Pose { translation: self.header.up.position(p), rotation_xyzw: q },
            mean_error_m: (residual * 0.001) as f32,
        }))
    }
}

impl<R: BufRead> TakeReader for QtmTsv<R> {
    fn header(&self) -> &TakeHeader {
        &self.header
    }

    fn next_frame(&mut self, frame: &mut RawFrame) -> Result<bool, ImportError> {
        let row = match self.pending.take() {
            Some(row) => row,
            None => loop {
                if !self.next_line()? {
                    return Ok(false);
                }
                if !self.text.trim().is_empty() {
                    break std::mem::take(&mut self.text);
                }
            },
        };
        let parsed = self.parse_row(&row, frame);
        // The row's buffer is the next line's: a row costs no allocation.
        self.text = row;
        parsed
    }

    fn notes(&self) -> Vec<String> {
        match self.header.claimed_frames {
            Some(claimed) if claimed > self.rows => {
                vec![format!(
                    "the header promises {claimed} frames, but the file holds {}: imported the {} it holds",
                    self.rows, self.rows
                )]
            }
            _ => vec![],
        }
    }
}

impl<R: BufRead> QtmTsv<R> {
    /// One data row into `frame`.
    fn parse_row(&mut self, row: &str, frame: &mut RawFrame) -> Result<bool, ImportError> {
        let cells: Vec<&str> = row.split('\t').collect();
        let index = self.rows;
        self.rows += 1;
        frame.frame_number = match self.frame_column {
            Some(c) => self
                .number(&cells, c)?
                .filter(|v| *v >= 0.0 && v.fract() == 0.0)
                .ok_or_else(|| self.error(Some(c as u64 + 1), "no frame number"))? as u64,
            None => index + 1,
        };
        frame.time_s = match self.time_column {
            Some(c) => self.number(&cells, c)?.ok_or_else(|| self.error(Some(c as u64 + 1), "no time"))?,
            None => index as f64 / self.header.rate_hz,
        };
        let period = 1.0 / self.header.rate_hz;
        if let Some(previous) = self.previous_time {
            if frame.time_s <= previous || frame.time_s - previous > 1.5 * period + 1e-9 && self.frame_column.is_none()
            {
                return Err(self.error(
                    self.time_column.map(|c| c as u64 + 1),
                    format!("time {} s does not follow {previous} s at {} Hz", frame.time_s, self.header.rate_hz),
                ));
            }
        }
        self.previous_time = Some(frame.time_s);
        // QTM writes times to 10 us: on the rate's grid, the grid's time is the exact one.
        let on_grid = index as f64 * period;
        if (frame.time_s - on_grid).abs() <= 1e-5 {
            frame.time_s = on_grid;
        }
        frame.markers.clear();
        for m in 0..self.marker_columns.len() {
            let [x, y, z] = self.marker_columns[m];
            let v = [self.number(&cells, x)?, self.number(&cells, y)?, self.number(&cells, z)?];
            let point = match v {
                [Some(x), Some(y), Some(z)] if [x, y, z] != [0.0; 3] => {
                    Some(self.header.up.position([x * 0.001, y * 0.001, z * 0.001]))
                }
                _ => None,
            };
            frame.markers.push(point);
        }
        frame.bodies.clear();
        for b in 0..self.bodies.len() {
            let sample = self.body(&cells, &self.bodies[b], &self.header.bodies[b])?;
            frame.bodies.push(sample);
        }
        Ok(true)
    }
}

/// Writes a 3D-marker TSV as QTM exports it (with `Frame` and `Time` columns; millimetres;
/// a missing marker as zeros): the tests' stand-in for a QTM take.
pub fn write_markers_tsv(
    out: &mut impl std::io::Write,
    labels: &[String],
    frames: &[Vec<Option<[f64; 3]>>],
    rate_hz: f64,
) -> std::io::Result<()> {
    writeln!(out, "NO_OF_FRAMES\t{}", frames.len())?;
    writeln!(out, "NO_OF_CAMERAS\t8")?;
    writeln!(out, "NO_OF_MARKERS\t{}", labels.len())?;
    writeln!(out, "FREQUENCY\t{rate_hz}")?;
    writeln!(out, "NO_OF_ANALOG\t0\nANALOG_FREQUENCY\t0\nDESCRIPTION\t--")?;
    writeln!(out, "TIME_STAMP\t2026-12-19, 10:00:00.000\t0.0")?;
    writeln!(out, "DATA_INCLUDED\t3D")?;
    writeln!(out, "MARKER_NAMES\t{}", labels.join("\t"))?;
    writeln!(out, "TRAJECTORY_TYPES\t{}", vec!["Measured"; labels.len()].join("\t"))?;
    let columns: Vec<String> = labels.iter().flat_map(|l| ["X", "Y", "Z"].map(|a| format!("{l} {a}"))).collect();
    writeln!(out, "Frame\tTime\t{}", columns.join("\t"))?;
    for (f, markers) in frames.iter().enumerate() {
        write!(out, "{}\t{:.5}", f + 1, f as f64 / rate_hz)?;
        for m in 0..labels.len() {
            let p = markers.get(m).copied().flatten().map(|p| p.map(|v| v * 1000.0)).unwrap_or([0.0; 3]);
            write!(out, "\t{:.6}\t{:.6}\t{:.6}", p[0], p[1], p[2])?;
        }
        writeln!(out)?;
    }
    Ok(())
}

/// Writes a 6DOF TSV as QTM exports it (millimetres, rotation matrices column by column; an
/// untracked body as NaN).
pub fn write_bodies_tsv(
    out: &mut impl std::io::Write,
    names: &[String],
    frames: &[Vec<Option<Pose>>],
    rate_hz: f64,
) -> std::io::Result<()> {
    writeln!(out, "NO_OF_FRAMES\t{}\nNO_OF_CAMERAS\t8\nNO_OF_BODIES\t{}", frames.len(), names.len())?;
    writeln!(out, "FREQUENCY\t{rate_hz}\nNO_OF_ANALOG\t0\nANALOG_FREQUENCY\t0\nDESCRIPTION\t--")?;
    writeln!(out, "TIME_STAMP\t2026-12-19, 10:00:00.000\t0.0\nDATA_INCLUDED\t6D")?;
    writeln!(out, "BODY_NAMES\t{}", names.join("\t"))?;
    let per_body =
        "X\tY\tZ\tRoll\tPitch\tYaw\tResidual\tRot[0]\tRot[1]\tRot[2]\tRot[3]\tRot[4]\tRot[5]\tRot[6]\tRot[7]\tRot[8]";
    writeln!(out, "Frame\tTime\t{}", vec![per_body; names.len()].join("\t"))?;
    for (f, bodies) in frames.iter().enumerate() {
        write!(out, "{}\t{:.5}", f + 1, f as f64 / rate_hz)?;
        for b in 0..names.len() {
            match bodies.get(b).copied().flatten() {
                Some(pose) => {
                    let [x, y, z, w] = pose.rotation_xyzw;
                    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
                    let r = q.to_rotation_matrix();
                    let (roll, pitch, yaw) = r.euler_angles();
                    let t = pose.translation.map(|v| v * 1000.0);
                    write!(
                        out,
                        "\t{:.6}\t{:.6}\t{:.6}\t{:.6}\t{:.6}\t{:.6}\t0.500",
                        t[0],
                        t[1],
                        t[2],
                        roll.to_degrees(),
                        pitch.to_degrees(),
                        yaw.to_degrees()
                    )?;
                    for v in r.matrix().as_slice() {
                        write!(out, "\t{v:.9}")?;
                    }
                }
                None => write!(out, "{}", "\tNaN".repeat(16))?,
            }
        }
        writeln!(out)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marker_and_body_exports_read_back_as_written() {
        let labels: Vec<String> = ["hand1", "hand2", "mug 1"].map(String::from).to_vec();
        let frames: Vec<Vec<Option<[f64; 3]>>> = (0..20)
            .map(|f| (0..3).map(|m| (f != m * 5).then_some([0.1 * m as f64, 0.002 * f as f64, 0.8])).collect())
            .collect();
        let mut text = Vec::new();
        write_markers_tsv(&mut text, &labels, &frames, 100.0).unwrap();
        let mut tsv = QtmTsv::new("t.tsv", &text[..], None).unwrap();
        assert_eq!(tsv.header().markers, labels);
        let mut frame = RawFrame::for_header(tsv.header());
        let mut n = 0;
        while tsv.next_frame(&mut frame).unwrap() {
            for (p, q) in frame.markers.iter().zip(&frames[n]) {
                assert_eq!(p.is_some(), q.is_some());
                if let (Some(p), Some(q)) = (p, q) {
                    assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-9));
                }
            }
            n += 1;
        }
        assert_eq!(n, 20);
        let q = UnitQuaternion::from_euler_angles(0.3, -1.0, 2.5);
        let pose = Pose { translation: [0.5, -0.1, 0.9], rotation_xyzw: [q.i, q.j, q.k, q.w] };
        let bodies = vec![vec![Some(pose), None], vec![None, Some(pose)]];
        let mut text = Vec::new();
        write_bodies_tsv(&mut text, &["hand".into(), "mug".into()], &bodies, 120.0).unwrap();
        let mut tsv = QtmTsv::new("b.tsv", &text[..], None).unwrap();
        assert_eq!(tsv.header().bodies, ["hand", "mug"]);
        let mut frame = RawFrame::for_header(tsv.header());
        assert!(tsv.next_frame(&mut frame).unwrap());
        let got = frame.bodies[0].unwrap().pose;
        let dot: f64 = got.rotation_xyzw.iter().zip(&pose.rotation_xyzw).map(|(a, b)| a * b).sum();
        assert!(dot.abs() > 1.0 - 1e-12 && (got.translation[0] - 0.5).abs() < 1e-9);
        assert!(frame.bodies[1].is_none());
        assert!(tsv.next_frame(&mut frame).unwrap() && frame.bodies[0].is_none() && frame.bodies[1].is_some());
    }

    #[test]
    fn bad_cells_are_named_by_line_and_column() {
        let labels: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let frames = vec![vec![Some([0.1, 0.2, 0.3]); 3]; 3];
        let mut text = Vec::new();
        write_markers_tsv(&mut text, &labels, &frames, 100.0).unwrap();
        let text = String::from_utf8(text).unwrap().replacen("\t200.000000", "\t2x0", 1);
        let mut tsv = QtmTsv::new("t.tsv", text.as_bytes(), None).unwrap();
        let mut frame = RawFrame::for_header(tsv.header());
        let error = tsv.next_frame(&mut frame).unwrap_err().to_string();
        assert_eq!(error, "t.tsv:13:4: `2x0` is not a number");
        let error = QtmTsv::new("e.tsv", &b"hello\tworld\n"[..], None).err().unwrap().to_string();
        assert!(error.starts_with("e.tsv:1:"), "{error}");
    }
}

//! OptiTrack Motive's CSV export (Motive 1.1x to 3.x), read row by row: rigid bodies, bones and
//! markers, in any column order.
//!
//! The layout: row 1 holds `key,value` pairs (`Format Version`, `Export Frame Rate`, `Rotation
//! Type`, `Length Units`, `Total Exported Frames`, a capture date in the export's locale, ...).
//! Header rows follow, each named by its second cell: `Type` (`Rigid Body`, `Rigid Body Marker`,
//! `Marker`, `Bone`, `Bone Marker`), `Name`, `ID`, then a row of quantities (`Rotation`,
//! `Position`, `Mean Marker Error`, `Marker Quality`) and the row of axes, which starts with
//! `Frame`. Then one row per frame; an untracked asset's cells are blank (never zero). Cells may
//! be quoted.
//!
//! Read: rigid bodies and bones as bodies (a quaternion, or XYZ Euler angles in degrees, R =
//! Rx Ry Rz), markers as markers. Rigid body markers and bone markers are left out: they are
//! where the solved asset puts its markers, not where they were seen. Lengths into metres;
//! Motive's Y-up world into mpf's Z-up one unless the export is Z-up.

use crate::take::{metres_per_unit, unit_quaternion, BodySample, RawFrame, TakeFormat, TakeHeader, TakeReader, UpAxis};
use crate::ImportError;
use bus_types::Pose;
use nalgebra::{UnitQuaternion, Vector3};

/// How the export writes orientations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RotationType {
    Quaternion,
    /// Euler angles in degrees, R = Rx Ry Rz.
    Xyz,
}

#[derive(Debug, Clone)]
struct BodyColumns {
    /// Rotation X, Y, Z (, W) then position X, Y, Z.
    rotation: Vec<usize>,
    position: [usize; 3],
    error: Option<usize>,
}

/// A Motive CSV take, read row by row.
pub struct MotiveCsv<R: std::io::BufRead> {
    file: String,
    input: R,
    line: u64,
    text: String,
    record: Cells,
    header: TakeHeader,
    metres: f64,
    rotation: RotationType,
    bodies: Vec<BodyColumns>,
    markers: Vec<[usize; 3]>,
    previous: Option<(f64, u64)>,
    /// The first row's frame number and time.
    first_frame: Option<(u64, f64)>,
    rows: u64,
    /// Rows with a body's pose cells partly blank: untracked there, counted.
    partial_rows: u64,
    first_partial: Option<u64>,
    /// Poses written as the identity at the origin: Motive's placeholder for untracked.
    placeholders: u64,
    left_out: Vec<String>,
}

impl MotiveCsv<std::io::BufReader<std::fs::File>> {
    pub fn open(path: &std::path::Path, up: Option<UpAxis>) -> Result<Self, ImportError> {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|e| ImportError::io(&name, &e))?;
        Self::new(&name, std::io::BufReader::with_capacity(1 << 20, file), up)
    }
}

/// One CSV line's cells, unquoted (`"a,b"` is one cell, `""` inside quotes is a quote); the
/// strings are kept between lines so a row costs no allocation.
#[derive(Debug, Default)]
pub struct Cells {
    cells: Vec<String>,
    len: usize,
}

impl Cells {
    /// Splits `line`; `Err(column)` (1-based) where a quoted cell is not closed.
    pub fn split(&mut self, line: &str) -> Result<(), usize> {
        self.len = 0;
        if !line.contains('"') {
            // Most rows: no quotes, each cell a slice.
            for cell in line.split(',') {
                let c = self.next_cell();
                self.cells[c].push_str(cell);
            }
            return Ok(());
        }
        let mut cell = self.next_cell();
        let mut quoted = false;
        let mut chars = line.char_indices().peekable();
        let mut opened_at = 0;
        while let Some((i, c)) = chars.next() {
            match (quoted, c) {
                (false, ',') => cell = self.next_cell(),
                (false, '"') if self.cells[self.len - 1].is_empty() => {
                    quoted = true;
                    opened_at = i;
                }
                (true, '"') if chars.peek().map(|p| p.1) == Some('"') => {
                    chars.next();
                    self.cells[cell].push('"');
                }
                (true, '"') => quoted = false,
                (_, c) => self.cells[cell].push(c),
            }
        }
        if quoted {
            return Err(line[..opened_at].chars().filter(|c| *c == ',').count() + 1);
        }
        Ok(())
    }

    fn next_cell(&mut self) -> usize {
        if self.len == self.cells.len() {
            self.cells.push(String::new());
        }
        self.cells[self.len].clear();
        self.len += 1;
        self.len - 1
    }

    pub fn get(&self, c: usize) -> Option<&str> {
        (c < self.len).then(|| self.cells[c].as_str())
    }

    pub fn iter(&self) -> impl Iterator<Item = &str> {
        self.cells[..self.len].iter().map(String::as_str)
    }
}

/// The header rows of the columns, by what their second cell names.
#[derive(Default)]
struct ColumnRows {
    types: Vec<String>,
    names: Vec<String>,
    ids: Vec<String>,
    quantities: Vec<String>,
    axes: Vec<String>,
    /// Rows whose first two cells are empty, in file order: the quantities alone in Motive 2.x;
    /// types, names, IDs and quantities in older exports (Format Version 1.21), which label no
    /// header row.
    unlabelled: Vec<Vec<String>>,
}

impl ColumnRows {
    /// Gives the unlabelled rows their meaning. With labelled `Type` and `Name` rows the last
    /// unlabelled one holds the quantities; without them (Motive 1.x) the rows come in the
    /// order Motive writes them: types, names, IDs (if present), quantities.
    fn assign_unlabelled(&mut self) {
        let mut rows = std::mem::take(&mut self.unlabelled);
        if self.types.is_empty() && self.names.is_empty() && rows.len() >= 3 {
            self.quantities = rows.pop().unwrap_or_default();
            let mut rows = rows.into_iter();
            self.types = rows.next().unwrap_or_default();
            self.names = rows.next().unwrap_or_default();
            self.ids = rows.next().unwrap_or_default();
        } else if let Some(quantities) = rows.pop() {
            self.quantities = quantities;
        }
    }
}

impl<R: std::io::BufRead> MotiveCsv<R> {
    /// Reads the header; `file` names the input in errors.
    pub fn new(file: &str, input: R, up: Option<UpAxis>) -> Result<Self, ImportError> {
        let mut csv = MotiveCsv {
            file: file.to_string(),
            input,
            line: 0,
            text: String::new(),
            record: Cells::default(),
            header: TakeHeader {
                format: TakeFormat::MotiveCsv,
                rate_hz: 0.0,
                units: String::new(),
                bodies: vec![],
                body_ids: vec![],
                markers: vec![],
                claimed_frames: None,
                up: up.unwrap_or(UpAxis::Y),
            },
            metres: 1.0,
            rotation: RotationType::Quaternion,
            bodies: vec![],
            markers: vec![],
            previous: None,
            first_frame: None,
            rows: 0,
            partial_rows: 0,
            first_partial: None,
            placeholders: 0,
            left_out: vec![],
        };
        csv.read_metadata_row()?;
        let rows = csv.read_column_rows()?;
        csv.resolve_columns(&rows)?;
        Ok(csv)
    }

    fn line(&self) -> u64 {
        self.line.max(1)
    }

    fn error(&self, column: Option<usize>, message: impl Into<String>) -> ImportError {
        ImportError::line(&self.file, self.line(), column.map(|c| c as u64 + 1), message)
    }

    /// The next line's cells into `self.record`; `false` at the end.
    fn read(&mut self) -> Result<bool, ImportError> {
        self.text.clear();
        match self.input.read_line(&mut self.text) {
            Ok(0) => return Ok(false),
            Ok(_) => self.line += 1,
            Err(e) if e.kind() == std::io::ErrorKind::InvalidData => {
                return Err(ImportError::line(
                    &self.file,
                    self.line + 1,
                    None,
                    "not UTF-8 text: export the CSV from Motive again",
                ))
            }
            Err(e) => return Err(ImportError::io(&self.file, &e)),
        }
        let mut text = self.text.trim_end_matches(['\n', '\r']);
        if self.line == 1 {
            text = text.trim_start_matches('\u{feff}');
        }
        if let Err(column) = self.record.split(text) {
            return Err(ImportError::line(&self.file, self.line, Some(column as u64), "a quoted cell is not closed"));
        }
        Ok(true)
    }

    /// Row 1: the format, rotation type, frame rates and length units.
    fn read_metadata_row(&mut self) -> Result<(), ImportError> {
        if !self.read()? {
            return Err(self.error(None, "empty file: not a Motive CSV export"));
        }
        let cells: Vec<String> = self.record.iter().map(|c| c.trim().to_string()).collect();
        let get = |key: &str| cells.chunks(2).find(|c| c[0] == key).and_then(|c| c.get(1)).map(String::as_str);
        if get("Format Version").is_none() {
            return Err(self.error(
                Some(0),
                "not a Motive CSV export (no `Format Version` in row 1); export with the header enabled",
            ));
        }
        let column_of = |key: &str| cells.iter().position(|c| c == key).map(|c| c + 1);
        self.rotation = match get("Rotation Type").unwrap_or("Quaternion") {
            "Quaternion" => RotationType::Quaternion,
            "XYZ" => RotationType::Xyz,
            other => {
                return Err(self.error(
                    column_of("Rotation Type"),
                    format!("rotations are `{other}` Euler angles; export with Rotation Type = Quaternion (or XYZ)"),
                ))
            }
        };
        if let Some(space) = get("Coordinate Space").filter(|s| *s != "Global") {
            return Err(self.error(
                column_of("Coordinate Space"),
                format!("coordinates are `{space}`; export with Coordinate Space = Global"),
            ));
        }
        let rate = |key: &str| get(key).and_then(|v| v.parse::<f64>().ok()).filter(|r| r.is_finite() && *r > 0.0);
        self.header.rate_hz = rate("Export Frame Rate")
            .or_else(|| rate("Capture Frame Rate"))
            .ok_or_else(|| self.error(column_of("Export Frame Rate"), "no valid `Export Frame Rate` in the header"))?;
        let units = get("Length Units").unwrap_or("Meters").to_string();
        self.metres = metres_per_unit(&units).ok_or_else(|| {
            self.error(
                column_of("Length Units"),
                format!("unknown Length Units `{units}` (Meters, Centimeters or Millimeters)"),
            )
        })?;
        self.header.units = units;
        self.header.claimed_frames = get("Total Exported Frames").and_then(|v| v.parse().ok());
        Ok(())
    }

    /// The header rows up to and with the row of axes (`Frame,Time,...`).
    fn read_column_rows(&mut self) -> Result<ColumnRows, ImportError> {
        let mut rows = ColumnRows::default();
        loop {
            if !self.read()? {
                return Err(self.error(None, "the file ends inside its column header rows"));
            }
            let cells: Vec<String> = self.record.iter().map(|c| c.trim().to_string()).collect();
            let first = cells.first().map_or("", String::as_str);
            let second = cells.get(1).map_or("", String::as_str);
            match (first, second) {
                ("Frame", _) => {
                    rows.axes = cells;
                    rows.assign_unlabelled();
                    return Ok(rows);
                }
                (_, "Type") => rows.types = cells,
                (_, "Name") => rows.names = cells,
                (_, "ID") => rows.ids = cells,
                // A row of empty cells is no header row (it would shift the unlabelled ones).
                ("", "") if cells.len() > 2 && cells.iter().any(|c| !c.is_empty()) => rows.unlabelled.push(cells),
                _ => {}
            }
        }
    }

    /// Each body's and marker's columns.
    fn resolve_columns(&mut self, rows: &ColumnRows) -> Result<(), ImportError> {
        if rows.types.is_empty() || rows.names.is_empty() {
            return Err(self.error(None, "no `Type` and `Name` header rows above the `Frame` row"));
        }
        let cell = |row: &Vec<String>, c: usize| row.get(c).map_or("", String::as_str).to_string();
        let mut order: Vec<(String, String)> = Vec::new();
        for c in 2..rows.types.len() {
            let (ty, name) = (cell(&rows.types, c), cell(&rows.names, c));
            if !order.contains(&(ty.clone(), name.clone())) {
                order.push((ty, name));
            }
        }
        let find = |ty: &str, name: &str, quantity: &str, axis: &str| {
            (2..rows.types.len()).find(|&c| {
                rows.types[c] == ty
                    && cell(&rows.names, c) == name
                    && cell(&rows.quantities, c) == quantity
                    && cell(&rows.axes, c) == axis
            })
        };
        for (ty, name) in &order {
            match ty.as_str() {
                "Rigid Body" | "Bone" => {
                    let need = |quantity: &str, axis: &str| {
                        find(ty, name, quantity, axis).ok_or_else(|| {
                            self.error(
                                None,
                                format!(
                                    "{} `{name}` has no `{quantity} {axis}` column; export its rotation and position",
                                    ty.to_lowercase()
                                ),
                            )
                        })
                    };
                    let rotation = match self.rotation {
                        RotationType::Quaternion => {
                            vec![
                                need("Rotation", "X")?,
                                need("Rotation", "Y")?,
                                need("Rotation", "Z")?,
                                need("Rotation", "W")?,
                            ]
                        }
                        RotationType::Xyz => {
                            vec![need("Rotation", "X")?, need("Rotation", "Y")?, need("Rotation", "Z")?]
                        }
                    };
                    let position = [need("Position", "X")?, need("Position", "Y")?, need("Position", "Z")?];
                    // `Error Per Marker` in exports before Motive 2.
                    let error =
                        find(ty, name, "Mean Marker Error", "").or_else(|| find(ty, name, "Error Per Marker", ""));
                    let id =
                        rows.ids.get(position[0]).and_then(|v| v.parse().ok()).unwrap_or(self.bodies.len() as u32 + 1);
                    self.bodies.push(BodyColumns { rotation, position, error });
                    self.header.bodies.push(name.clone());
                    self.header.body_ids.push(id);
                }
                "Marker" => {
                    let need = |axis: &str| {
                        find(ty, name, "Position", axis)
                            .ok_or_else(|| self.error(None, format!("marker `{name}` has no `Position {axis}` column")))
                    };
                    self.markers.push([need("X")?, need("Y")?, need("Z")?]);
                    self.header.markers.push(name.clone());
                }
                other => {
                    if !self.left_out.iter().any(|t| t == other) {
                        self.left_out.push(other.to_string());
                    }
                }
            }
        }
        if self.bodies.is_empty() && self.markers.is_empty() {
            return Err(
                self.error(None, "no rigid body, bone or marker columns: export with Rigid Bodies or Markers enabled")
            );
        }
        Ok(())
    }

    fn number(&self, c: usize) -> Result<Option<f64>, ImportError> {
        let cell = self.record.get(c).map_or("", str::trim);
        if cell.is_empty() {
            return Ok(None);
        }
        cell.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .map(Some)
            .ok_or_else(|| self.error(Some(c), format!("`{cell}` is not a number")))
    }

    fn body(&mut self, b: usize) -> Result<Option<BodySample>, ImportError> {
        let body = &self.bodies[b];
        let mut rotation = [0.0; 4];
        let mut position = [0.0; 3];
        let mut seen = 0;
        let columns = body.rotation.iter().chain(&body.position).copied().collect::<Vec<_>>();
        for (k, &c) in columns.iter().enumerate() {
            if let Some(v) = self.number(c)? {
                seen += 1;
                if k < body.rotation.len() {
                    rotation[k] = v;
                } else {
                    position[k - body.rotation.len()] = v;
                }
            }
        }
        if seen == 0 {
            return Ok(None);
        }
        if seen < columns.len() {
            self.partial_rows += 1;
            self.first_partial.get_or_insert(self.line());
            return Ok(None);
        }
        if position == [0.0; 3]
            && rotation[..3] == [0.0; 3]
            && (rotation[3] == 1.0 || self.rotation == RotationType::Xyz)
        {
            // Motive writes an untracked body as the identity at the origin in some exports.
            self.placeholders += 1;
            return Ok(None);
        }
        let q = match self.rotation {
            RotationType::Quaternion => unit_quaternion(rotation).ok_or_else(|| {
                let norm = rotation.iter().map(|x| x * x).sum::<f64>().sqrt();
                self.error(
                    Some(body.rotation[0]),
                    format!("{}: its quaternion has norm {norm:.4}, not 1", self.header.bodies[b]),
                )
            })?,
            RotationType::Xyz => {
                let q = euler_xyz(rotation[0], rotation[1], rotation[2]);
                [q.i, q.j, q.k, q.w]
            }
        };
        let up = self.header.up;
        let mean_error_m = match body.error {
            Some(c) => self.number(c)?.map_or(0.0, |e| (e * self.metres) as f32),
            None => 0.0,
        };
        Ok(Some(BodySample {
            pose: Pose { translation: up.position(position.map(|v| v * self.metres)), rotation_xyzw: up.rotation(q) },
            mean_error_m,
        }))
    }
}

/// R = Rx(x) Ry(y) Rz(z), angles in degrees.
pub fn euler_xyz(x: f64, y: f64, z: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), x.to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), y.to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), z.to_radians())
}

impl<R: std::io::BufRead> TakeReader for MotiveCsv<R> {
    fn header(&self) -> &TakeHeader {
        &self.header
    }

    fn next_frame(&mut self, frame: &mut RawFrame) -> Result<bool, ImportError> {
        loop {
            if !self.read()? {
                return Ok(false);
            }
            if self.record.iter().any(|c| !c.trim().is_empty()) {
                break;
            }
        }
        let frame_number =
            self.number(0)?
                .filter(|v| *v >= 0.0 && v.fract() == 0.0)
                .ok_or_else(|| self.error(Some(0), "no frame number in the first column"))? as u64;
        let time = self
            .number(1)?
            .filter(|t| *t >= 0.0)
            .ok_or_else(|| self.error(Some(1), "no valid time in the second column"))?;
        let period = 1.0 / self.header.rate_hz;
        if let Some((previous, previous_frame)) = self.previous {
            let expected = frame_number.saturating_sub(previous_frame) as f64 * period;
            if frame_number <= previous_frame || (time - previous - expected).abs() > 0.5 * period {
                return Err(self.error(Some(1), format!(
                    "frame {frame_number} comes {:.1} ms after frame {previous_frame}, but the header's Export Frame Rate is {} Hz ({:.1} ms): rows of another rate?",
                    1e3 * (time - previous),
                    self.header.rate_hz,
                    1e3 * expected
                )));
            }
        }
        self.previous = Some((time, frame_number));
        let first = *self.first_frame.get_or_insert((frame_number, time));
        self.rows += 1;
        // Motive writes times to the microsecond: on the export rate's grid, the grid's time is
        // the exact one (so every format of one take gives the same capture times).
        let on_grid = first.1 + (frame_number - first.0) as f64 * period;
        let time = if (time - on_grid).abs() <= 1e-6 { on_grid } else { time };
        frame.frame_number = frame_number;
        frame.time_s = time;
        frame.bodies.clear();
        for b in 0..self.bodies.len() {
            let sample = self.body(b)?;
            frame.bodies.push(sample);
        }
        frame.markers.clear();
        for m in 0..self.markers.len() {
            let [x, y, z] = self.markers[m];
            let point = match [self.number(x)?, self.number(y)?, self.number(z)?] {
                [Some(x), Some(y), Some(z)] => Some(self.header.up.position([x, y, z].map(|v| v * self.metres))),
                _ => None,
            };
            frame.markers.push(point);
        }
        Ok(true)
    }

    fn notes(&self) -> Vec<String> {
        let mut notes = Vec::new();
        if let Some(line) = self.first_partial {
            notes.push(format!(
                "{} body poses had some of their cells blank (first at line {line}): read as untracked",
                self.partial_rows
            ));
        }
        if self.placeholders > 0 {
            notes.push(format!(
                "{} body poses were the identity at the origin, Motive's placeholder for an untracked body: read as untracked",
                self.placeholders
            ));
        }
        if !self.left_out.is_empty() {
            notes.push(format!(
                "left out: {} columns (where the solved asset puts its markers)",
                self.left_out.join(", ")
            ));
        }
        if let Some(claimed) = self.header.claimed_frames.filter(|c| *c > self.rows) {
            notes.push(format!(
                "the header promises {claimed} frames, but the file holds {}: imported the {} it holds",
                self.rows, self.rows
            ));
        }
        notes
    }
}

/// What [`write_motive_csv`] writes.
#[derive(Debug, Clone)]
pub struct CsvLayout {
    pub bodies: Vec<(String, u32)>,
    pub markers: Vec<String>,
    pub rate_hz: f64,
    /// `Meters`, `Centimeters` or `Millimeters`.
    pub units: String,
    pub rotation: RotationType,
}

/// Writes frames (Z-up metres, as [`RawFrame`]s) in Motive's CSV layout, Y-up, as Motive 2.x
/// exports them: the tests' stand-in for a take from a real rig.
pub fn write_motive_csv(out: &mut impl std::io::Write, layout: &CsvLayout, frames: &[RawFrame]) -> std::io::Result<()> {
    let scale = 1.0 / metres_per_unit(&layout.units).unwrap_or(1.0);
    let rotation = if layout.rotation == RotationType::Xyz { "XYZ" } else { "Quaternion" };
    writeln!(
        out,
        "Format Version,1.23,Take Name,mpf,Take Notes,,Capture Frame Rate,{r:.6},Export Frame Rate,{r:.6},Capture Start Time,2026-12-16 10.00.00.000 AM,Capture Start Frame,0,Total Frames in Take,{n},Total Exported Frames,{n},Rotation Type,{rotation},Length Units,{u},Coordinate Space,Global",
        r = layout.rate_hz,
        n = frames.len(),
        u = layout.units
    )?;
    writeln!(out)?;
    let mut rows: [String; 5] =
        [",Type".into(), ",Name".into(), ",ID".into(), ",".into(), "Frame,Time (Seconds)".into()];
    let axes: &[&str] = if layout.rotation == RotationType::Xyz { &["X", "Y", "Z"] } else { &["X", "Y", "Z", "W"] };
    for (name, id) in &layout.bodies {
        let columns = axes
            .iter()
            .map(|a| ("Rotation", *a))
            .chain(["X", "Y", "Z"].map(|a| ("Position", a)))
            .chain([("Mean Marker Error", "")]);
        for (quantity, axis) in columns {
            for (row, value) in rows.iter_mut().zip(["Rigid Body", name.as_str(), &id.to_string(), quantity, axis]) {
                row.push(',');
                row.push_str(value);
            }
        }
    }
    for (m, name) in layout.markers.iter().enumerate() {
        for axis in ["X", "Y", "Z"] {
            for (row, value) in
                rows.iter_mut().zip(["Marker", name.as_str(), &format!("1:{}", m + 1), "Position", axis])
            {
                row.push(',');
                row.push_str(&quote(value));
            }
        }
    }
    for row in &rows {
        writeln!(out, "{row}")?;
    }
    for frame in frames {
        write!(out, "{},{:.6}", frame.frame_number, frame.time_s)?;
        for body in &frame.bodies {
            match body {
                Some(sample) => {
                    let [x, y, z] = sample.pose.translation.map(|v| v * scale);
                    // Z-up to Motive's Y-up, the inverse of the import: (x, y, z) -> (x, z, -y), q -> r^-1 q.
                    let [a, b, c, d] = sample.pose.rotation_xyzw;
                    let s = std::f64::consts::FRAC_1_SQRT_2;
                    let (qx, qy, qz, qw) = (s * (a - d), s * (b + c), s * (c - b), s * (d + a));
                    match layout.rotation {
                        RotationType::Quaternion => write!(out, ",{qx:.9},{qy:.9},{qz:.9},{qw:.9}")?,
                        RotationType::Xyz => {
                            let (ex, ey, ez) =
                                xyz_angles(UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz)));
                            write!(out, ",{ex:.9},{ey:.9},{ez:.9}")?;
                        }
                    }
                    write!(out, ",{x:.6},{z:.6},{:.6},{:.6}", -y, f64::from(sample.mean_error_m) * scale)?;
                }
                None => write!(out, "{}", ",".repeat(axes.len() + 4))?,
            }
        }
        for marker in &frame.markers {
            match marker {
                Some([x, y, z]) => write!(out, ",{:.6},{:.6},{:.6}", x * scale, z * scale, -y * scale)?,
                None => write!(out, ",,,")?,
            }
        }
        writeln!(out)?;
    }
    Ok(())
}

fn quote(cell: &str) -> String {
    if cell.contains(',') || cell.contains('"') {
        format!("\"{}\"", cell.replace('"', "\"\""))
    } else {
        cell.to_string()
    }
}

/// The angles (degrees) of R = Rx Ry Rz.
fn xyz_angles(q: UnitQuaternion<f64>) -> (f64, f64, f64) {
    let m = q.to_rotation_matrix().into_inner();
    // R = Rx Ry Rz: m[0,2] = sin y, m[1,2] = -sin x cos y, m[2,2] = cos x cos y,
    // m[0,1] = -cos y sin z, m[0,0] = cos y cos z.
    let y = m[(0, 2)].clamp(-1.0, 1.0).asin();
    let x = (-m[(1, 2)]).atan2(m[(2, 2)]);
    let z = (-m[(0, 1)]).atan2(m[(0, 0)]);
    (x.to_degrees(), y.to_degrees(), z.to_degrees())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(markers: usize) -> (CsvLayout, Vec<RawFrame>) {
        let layout = CsvLayout {
            bodies: vec![("hand".into(), 1), ("object".into(), 2)],
            markers: (0..markers).map(|m| format!("Sub, A:M{m}")).collect(),
            rate_hz: 120.0,
            units: "Millimeters".into(),
            rotation: RotationType::Quaternion,
        };
        let frames = (0..6)
            .map(|i| {
                let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 0.1 * i as f64);
                let pose = Pose { translation: [0.1 * i as f64, 0.2, 0.3], rotation_xyzw: [q.i, q.j, q.k, q.w] };
                RawFrame {
                    frame_number: i,
                    time_s: i as f64 / 120.0,
                    bodies: vec![
                        Some(BodySample { pose, mean_error_m: 0.0001 }),
                        (i != 3).then_some(BodySample { pose, mean_error_m: 0.0 }),
                    ],
                    markers: (0..markers)
                        .map(|m| (i as usize != m).then_some([0.01 * m as f64, 0.5, 0.02 * i as f64]))
                        .collect(),
                }
            })
            .collect();
        (layout, frames)
    }

    fn read_all(text: &[u8]) -> (TakeHeader, Vec<RawFrame>) {
        let mut csv = MotiveCsv::new("take.csv", text, None).unwrap();
        let mut frame = RawFrame::for_header(csv.header());
        let mut out = Vec::new();
        while csv.next_frame(&mut frame).unwrap() {
            out.push(frame.clone());
        }
        (csv.header().clone(), out)
    }

    fn same(a: &[RawFrame], b: &[RawFrame]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x.time_s - y.time_s).abs() < 1e-6);
            for (p, q) in x.bodies.iter().zip(&y.bodies) {
                assert_eq!(p.is_some(), q.is_some());
                if let (Some(p), Some(q)) = (p, q) {
                    assert!((0..3).all(|k| (p.pose.translation[k] - q.pose.translation[k]).abs() < 1e-6));
                    let dot: f64 = p.pose.rotation_xyzw.iter().zip(&q.pose.rotation_xyzw).map(|(a, b)| a * b).sum();
                    assert!(dot.abs() > 1.0 - 1e-10, "same rotation: {dot}");
                }
            }
            for (p, q) in x.markers.iter().zip(&y.markers) {
                assert_eq!(p.is_some(), q.is_some());
                if let (Some(p), Some(q)) = (p, q) {
                    assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-6));
                }
            }
        }
    }

    #[test]
    fn bodies_markers_and_euler_angles_read_back_as_written() {
        for rotation in [RotationType::Quaternion, RotationType::Xyz] {
            let (mut layout, written) = frames(3);
            layout.rotation = rotation;
            let mut text = Vec::new();
            write_motive_csv(&mut text, &layout, &written).unwrap();
            let (header, read) = read_all(&text);
            assert_eq!(header.bodies, ["hand", "object"]);
            assert_eq!(header.markers, ["Sub, A:M0", "Sub, A:M1", "Sub, A:M2"], "quoted names");
            assert_eq!(header.units, "Millimeters");
            same(&read, &written);
        }
    }

    #[test]
    fn columns_in_any_order_and_a_localised_date_read_the_same() {
        let (layout, written) = frames(2);
        let mut text = Vec::new();
        write_motive_csv(&mut text, &layout, &written).unwrap();
        let text =
            String::from_utf8(text).unwrap().replace("2026-12-16 10.00.00.000 AM", "2026-12-16 10.00.00.000 下午");
        // Reverse the columns after Frame and Time, in every row but the first.
        let lines: Vec<String> = text
            .lines()
            .enumerate()
            .map(|(i, line)| {
                if i < 2 {
                    return line.to_string();
                }
                let mut record = Cells::default();
                record.split(line).unwrap();
                let mut cells: Vec<String> = record.iter().map(quote).collect();
                cells[2..].reverse();
                cells.join(",")
            })
            .collect();
        let (header, read) = read_all(lines.join("\n").as_bytes());
        assert_eq!(header.bodies, ["object", "hand"]);
        let mut expected = written.clone();
        for frame in &mut expected {
            frame.bodies.reverse();
            frame.markers.reverse();
        }
        same(&read, &expected);
    }

    /// Motive 1.x (Format Version 1.21): no `Type`, `Name` and `ID` labels, quoted IDs,
    /// `Frame,Time`, `Error Per Marker` and unnamed `Marker Quality` axes. The file is ours,
    /// written in that layout.
    #[test]
    fn a_motive_1_21_export_with_unlabelled_header_rows_reads() {
        let text = include_str!("../tests/data/motive_1.21_unlabelled_header.csv");
        // A row of empty cells among the header rows changes nothing.
        let padded = text.replacen("\n,,Rigid Body", "\n,,,,,\n,,Rigid Body", 1);
        assert_eq!(read_all(padded.as_bytes()).0, read_all(text.as_bytes()).0);
        let (header, frames) = read_all(text.as_bytes());
        assert_eq!(header.bodies, ["hand", "cup"]);
        assert_eq!(header.body_ids, [1, 2], "the quoted IDs");
        assert_eq!(header.markers, ["Unlabeled 1000"]);
        assert_eq!(header.rate_hz, 120.0);
        assert_eq!(frames.len(), 4);
        let hand = frames[1].bodies[0].as_ref().unwrap();
        let expected = UpAxis::Y.position([0.11, 0.905, -0.195]);
        assert!((0..3).all(|k| (hand.pose.translation[k] - expected[k]).abs() < 1e-9), "{hand:?}");
        let q = UpAxis::Y.rotation([0.0, 0.0, 0.087156, 0.996195]);
        let dot: f64 = hand.pose.rotation_xyzw.iter().zip(&q).map(|(a, b)| a * b).sum();
        assert!(dot.abs() > 1.0 - 1e-9, "{hand:?}");
        assert!((hand.mean_error_m - 0.00041).abs() < 1e-9, "Error Per Marker read: {hand:?}");
        assert!(frames[2].bodies[1].is_none() && frames[2].markers[0].is_none(), "blank cells are untracked");
        assert!(frames[3].bodies[1].is_some());
        let marker = frames[0].markers[0].unwrap();
        assert_eq!(marker, UpAxis::Y.position([0.4, 0.01, 0.1]));
        assert!((frames[3].time_s - 0.025).abs() < 1e-9);
        let csv = MotiveCsv::new("old.csv", text.as_bytes(), None).unwrap();
        assert!(csv.notes().iter().any(|n| n.contains("Rigid Body Marker")), "{:?}", csv.notes());
    }

    #[test]
    fn bad_exports_are_refused_at_their_line_and_column() {
        let (layout, written) = frames(0);
        let mut text = Vec::new();
        write_motive_csv(&mut text, &layout, &written).unwrap();
        let text = String::from_utf8(text).unwrap();
        let euler = text.replace("Rotation Type,Quaternion", "Rotation Type,ZYX");
        let error = MotiveCsv::new("t.csv", euler.as_bytes(), None).err().unwrap().to_string();
        assert_eq!(
            error,
            "t.csv:1:20: rotations are `ZYX` Euler angles; export with Rotation Type = Quaternion (or XYZ)"
        );
        let edited = text.replacen("\n1,0.008333,", "\n1,0.008333,0.x", 1);
        let mut csv = MotiveCsv::new("t.csv", edited.as_bytes(), None).unwrap();
        let mut frame = RawFrame::for_header(csv.header());
        assert!(csv.next_frame(&mut frame).unwrap());
        let error = csv.next_frame(&mut frame).unwrap_err().to_string();
        assert!(error.starts_with("t.csv:9:3: `0.x"), "{error}");
        let none = "Format Version,1.23,Export Frame Rate,120\n\n,Type\n,Name\n,ID\n,,\nFrame,Time (Seconds)\n";
        let error = MotiveCsv::new("n.csv", none.as_bytes(), None).err().unwrap().to_string();
        assert!(error.contains("no rigid body, bone or marker columns"), "{error}");
    }
}

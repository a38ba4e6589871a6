//! C3D, read as it streams: the header block and the parameter section are parsed once, then
//! the 3D data one frame at a time (analog samples between frames are skipped), so memory stays
//! flat with the file's length.
//!
//! What real exporters write, and how it is read:
//! - processor types Intel (84), DEC (85: VAX floats, little-endian integers) and MIPS (86:
//!   big-endian);
//! - integer storage (scaled by `POINT:SCALE`) and float storage (a negative scale);
//! - a negative fourth word (the residual) means the marker is invalid in that frame; so does the
//!   all-zero point some exporters write for it;
//! - `POINT:UNITS` into metres (mm when absent, and said so); labels from `POINT:LABELS` and
//!   `LABELS2`, ... past 255 markers (Vicon's `Subject:Marker` names kept whole);
//! - the frame count from the header, or from `POINT:FRAMES` / `TRAJECTORIES:ACTUAL_END_FIELD`
//!   past 65535 frames; a file that holds fewer frames than it claims gives what it holds and
//!   says so.
//!
//! A parameter record that runs outside the section ends the walk there (the parameters before
//! it are kept, and a note says where); a parameter the import needs that is missing or
//! malformed is an error naming it and its byte offset.

mod parameters;
mod write;

pub use parameters::{NotCharacters, Parameter, Parameters, Processor};
pub use write::{write_c3d, Storage};

use crate::take::{metres_per_unit, RawFrame, TakeFormat, TakeHeader, TakeReader, UpAxis};
use crate::ImportError;
use parameters::BLOCK;
use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};

/// A C3D take, read frame by frame.
pub struct C3dReader<R: Read + Seek> {
    file: String,
    input: std::io::BufReader<R>,
    header: TakeHeader,
    processor: Processor,
    float: bool,
    scale: f64,
    metres: f64,
    frame_bytes: usize,
    point_count: usize,
    first_frame: u64,
    /// Frames the file holds whole (at most the claimed count).
    held: u64,
    next: u64,
    buffer: Vec<u8>,
    notes: Vec<String>,
    pub parameters: Parameters,
}

impl C3dReader<std::fs::File> {
    pub fn open(path: &std::path::Path, up: Option<UpAxis>) -> Result<Self, ImportError> {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|e| ImportError::io(&name, &e))?;
        Self::new(&name, file, up)
    }
}

impl<R: Read + Seek> C3dReader<R> {
    /// Reads the header and parameters of `input`; `file` names it in errors.
    pub fn new(file: &str, input: R, up: Option<UpAxis>) -> Result<Self, ImportError> {
        let mut input = std::io::BufReader::with_capacity(1 << 16, input);
        let io = |e: std::io::Error| ImportError::io(file, &e);
        let length = input.seek(SeekFrom::End(0)).map_err(io)?;
        input.seek(SeekFrom::Start(0)).map_err(io)?;
        let mut head = [0u8; BLOCK as usize];
        read_exact_or(&mut input, &mut head, file, 0, "the file is shorter than a C3D header (512 bytes)")?;
        if head[1] != 0x50 {
            return Err(ImportError::byte(
                file,
                1,
                None,
                format!("not a C3D file (byte 1 is {:#04x}, not 0x50)", head[1]),
            ));
        }
        let parameter_block = u64::from(head[0]).max(1);
        let section_start = (parameter_block - 1) * BLOCK;
        input.seek(SeekFrom::Start(section_start)).map_err(io)?;
        let mut first = [0u8; 4];
        read_exact_or(&mut input, &mut first, file, section_start, "the parameter section is missing")?;
        let processor = Processor::from_code(first[3]).ok_or_else(|| {
            ImportError::byte(
                file,
                section_start + 3,
                None,
                format!("unknown processor type {} (84, 85 or 86)", first[3]),
            )
        })?;
        let blocks = u64::from(first[2]).max(1);
        let section_length = (blocks * BLOCK).min(length.saturating_sub(section_start));
        let mut section = vec![0u8; section_length as usize];
        input.seek(SeekFrom::Start(section_start)).map_err(io)?;
        read_exact_or(&mut input, &mut section, file, section_start, "the parameter section is cut short")?;
        let parameters = Parameters::parse(&section, section_start, processor);
        Self::from_parts(file, input, length, &head, parameters, processor, up)
    }

    fn from_parts(
        file: &str,
        mut input: std::io::BufReader<R>,
        length: u64,
        head: &[u8],
        parameters: Parameters,
        processor: Processor,
        up: Option<UpAxis>,
    ) -> Result<Self, ImportError> {
        let mut notes = Vec::new();
        if let Some(damage) = &parameters.damage {
            notes.push(format!("the parameter section is damaged at {damage}; the parameters before it were read"));
        }
        let missing = |name: &str, what: &str| {
            let offset = parameters.get(name).map_or(0, |p| p.offset);
            ImportError::byte(file, offset, Some(name), what.to_string())
        };
        let header_word = |word: usize| processor.u16(&head[2 * (word - 1)..2 * word]);
        let point_count = parameters.count("POINT:USED").unwrap_or(u64::from(header_word(2))) as usize;
        let analog_words = usize::from(header_word(3));
        let first_frame = u64::from(header_word(4));
        let last_frame = u64::from(header_word(5));
        let scale = parameters.float("POINT:SCALE").unwrap_or_else(|| processor.f32(&head[12..16]));
        let rate = parameters.float("POINT:RATE").unwrap_or_else(|| processor.f32(&head[20..24]));
        if !(rate.is_finite() && rate > 0.0 && rate <= 100_000.0) {
            return Err(missing("POINT:RATE", &format!("the frame rate is {rate}; expected a rate in (0, 100000] Hz")));
        }
        if !scale.is_finite() || scale == 0.0 {
            return Err(missing("POINT:SCALE", &format!("the scale is {scale}; expected a non-zero number")));
        }
        let data_block =
            parameters.count("POINT:DATA_START").filter(|b| *b > 0).unwrap_or(u64::from(header_word(9))).max(1);
        let claimed = claimed_frames(&parameters, first_frame, last_frame);
        let float = scale < 0.0;
        let word = if float { 4 } else { 2 };
        let frame_bytes = (point_count * 4 + analog_words) * word;
        let data_offset = (data_block - 1) * BLOCK;
        let held = frames_held(file, length, data_offset, frame_bytes, point_count, claimed)?;
        let labels = point_labels(&parameters, point_count).map_err(|(name, why)| missing(&name, &why))?;
        let (units, metres) = point_units(&parameters, &mut notes).map_err(|why| missing("POINT:UNITS", &why))?;
        if held < claimed {
            notes.push(format!(
                "the header promises {claimed} frames, but the file holds {held}: imported the {held} it holds"
            ));
        }
        input.seek(SeekFrom::Start(data_offset)).map_err(|e| ImportError::io(file, &e))?;
        let header = TakeHeader {
            format: TakeFormat::C3d,
            rate_hz: f64::from(rate),
            units,
            bodies: vec![],
            body_ids: vec![],
            markers: labels,
            claimed_frames: Some(claimed),
            up: up.unwrap_or(UpAxis::Z),
        };
        Ok(Self {
            file: file.to_string(),
            input,
            header,
            processor,
            float,
            scale: f64::from(scale.abs()),
            metres,
            frame_bytes,
            point_count,
            first_frame,
            held: held.min(claimed),
            next: 0,
            buffer: vec![0; frame_bytes],
            notes,
            parameters,
        })
    }

    /// The point in slot `m` of the frame in the buffer (metres, Z-up), if valid.
    fn point(&self, m: usize) -> Option<[f64; 3]> {
        let p = self.processor;
        let (v, residual) = if self.float {
            let b = &self.buffer[m * 16..m * 16 + 16];
            let v = [p.f32(&b[0..4]), p.f32(&b[4..8]), p.f32(&b[8..12])].map(f64::from);
            (v, p.f32(&b[12..16]))
        } else {
            let b = &self.buffer[m * 8..m * 8 + 8];
            let v = [p.i16(&b[0..2]), p.i16(&b[2..4]), p.i16(&b[4..6])].map(|x| f64::from(x) * self.scale);
            (v, f32::from(p.i16(&b[6..8])))
        };
        let valid = residual >= 0.0 && !residual.is_nan() && v.iter().all(|x| x.is_finite()) && v != [0.0; 3];
        valid.then(|| self.header.up.position(v.map(|x| x * self.metres)))
    }
}

fn read_exact_or(
    input: &mut impl Read,
    buffer: &mut [u8],
    file: &str,
    offset: u64,
    what: &str,
) -> Result<(), ImportError> {
    input.read_exact(buffer).map_err(|e| match e.kind() {
        std::io::ErrorKind::UnexpectedEof => ImportError::byte(file, offset, None, what.to_string()),
        _ => ImportError::io(file, &e),
    })
}

/// The whole frames the data holds; a file holding none is refused (before its labels are built:
/// a header may claim 65535 points).
fn frames_held(
    file: &str,
    length: u64,
    data_offset: u64,
    frame_bytes: usize,
    point_count: usize,
    claimed: u64,
) -> Result<u64, ImportError> {
    // A file with no points and no analog samples has nothing to read per frame.
    let held = if frame_bytes == 0 { 0 } else { length.saturating_sub(data_offset) / frame_bytes as u64 };
    if held == 0 || claimed == 0 {
        return Err(ImportError::byte(
            file,
            data_offset,
            None,
            format!("no complete frame of {point_count} points in the file (its header claims {claimed} frames)"),
        ));
    }
    Ok(held)
}

/// `POINT:UNITS` and metres per unit (millimetres, with a note, where the file gives none).
fn point_units(parameters: &Parameters, notes: &mut Vec<String>) -> Result<(String, f64), String> {
    let units = match parameters.strings("POINT:UNITS").map_err(|e| e.to_string())? {
        Some(u) if !u.is_empty() && !u[0].is_empty() => u[0].clone(),
        _ => {
            notes.push("no POINT:UNITS: read as millimetres".to_string());
            "mm".to_string()
        }
    };
    let metres = metres_per_unit(&units).ok_or_else(|| format!("the unit is `{units}`; expected mm, cm or m"))?;
    Ok((units, metres))
}

/// The markers' labels (`POINT:LABELS`, then `LABELS2`, ...), one per point; unlabelled points
/// are `M<n>`, and a repeated label gets `#<k>` so that every marker has its own name.
fn point_labels(parameters: &Parameters, count: usize) -> Result<Vec<String>, (String, String)> {
    let mut labels = Vec::with_capacity(count);
    for k in 1.. {
        let name = if k == 1 { "POINT:LABELS".to_string() } else { format!("POINT:LABELS{k}") };
        match parameters.strings(&name).map_err(|why| (name.clone(), why.to_string()))? {
            Some(more) => labels.extend(more),
            None => break,
        }
        if labels.len() >= count {
            break;
        }
    }
    labels.truncate(count);
    while labels.len() < count {
        labels.push(String::new());
    }
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for (i, label) in labels.iter_mut().enumerate() {
        if label.is_empty() {
            *label = format!("M{}", i + 1);
        }
        let n = seen.entry(label.clone()).or_insert(0);
        *n += 1;
        if *n > 1 {
            *label = format!("{label}#{n}");
        }
    }
    Ok(labels)
}

/// The frame count: the header's last - first + 1, or a parameter's where the header's 16 bits
/// overflow (Vicon's `TRAJECTORIES:ACTUAL_END_FIELD`, `POINT:FRAMES`).
fn claimed_frames(parameters: &Parameters, first: u64, last: u64) -> u64 {
    let from_header = if last >= first { last - first + 1 } else { 0 };
    let from_fields =
        parameters.get("TRAJECTORIES:ACTUAL_END_FIELD").filter(|p| p.kind == 2 && p.data.len() >= 4).and_then(|p| {
            let processor = parameters.processor?;
            let end = u64::from(processor.u16(&p.data[0..2])) + 65536 * u64::from(processor.u16(&p.data[2..4]));
            let start = parameters
                .get("TRAJECTORIES:ACTUAL_START_FIELD")
                .filter(|s| s.kind == 2 && s.data.len() >= 4)
                .map(|s| u64::from(processor.u16(&s.data[0..2])) + 65536 * u64::from(processor.u16(&s.data[2..4])))
                .unwrap_or(first);
            (end >= start).then(|| end - start + 1)
        });
    let from_point = parameters.count("POINT:FRAMES");
    [Some(from_header), from_fields, from_point].into_iter().flatten().max().unwrap_or(0)
}

impl<R: Read + Seek> TakeReader for C3dReader<R> {
    fn header(&self) -> &TakeHeader {
        &self.header
    }

    fn next_frame(&mut self, frame: &mut RawFrame) -> Result<bool, ImportError> {
        if self.next >= self.held {
            return Ok(false);
        }
        let offset = self.input.stream_position().unwrap_or(0);
        if let Err(e) = self.input.read_exact(&mut self.buffer) {
            // The length said the frame is there: a file that shrank, or a device error.
            self.held = self.next;
            return Err(ImportError::byte(&self.file, offset, None, format!("cannot read frame {}: {e}", self.next)));
        }
        frame.frame_number = self.first_frame + self.next;
        frame.time_s = self.next as f64 / self.header.rate_hz;
        frame.bodies.clear();
        frame.markers.clear();
        for m in 0..self.point_count {
            let point = self.point(m);
            frame.markers.push(point);
        }
        self.next += 1;
        Ok(true)
    }

    fn notes(&self) -> Vec<String> {
        self.notes.clone()
    }
}

impl<R: Read + Seek> C3dReader<R> {
    /// Bytes per 3D frame (points and analog samples).
    pub fn frame_bytes(&self) -> usize {
        self.frame_bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn take() -> (Vec<String>, crate::export::MarkerFrames) {
        let labels: Vec<String> = ["Sub:RWRA", "Sub:RWRB", "Sub:RFIN", "Box1"].map(String::from).to_vec();
        let frames = (0..50)
            .map(|f| {
                (0..4)
                    .map(|m| (f % 7 != m).then(|| [0.1 * m as f64 + 0.001 * f as f64, -0.2, 0.9 + 0.01 * m as f64]))
                    .collect()
            })
            .collect();
        (labels, frames)
    }

    fn read_all<R: Read + Seek>(reader: &mut C3dReader<R>) -> Vec<Vec<Option<[f64; 3]>>> {
        let mut frame = RawFrame::for_header(reader.header());
        let mut out = Vec::new();
        while reader.next_frame(&mut frame).unwrap() {
            out.push(frame.markers.clone());
        }
        out
    }

    fn close(a: &[Vec<Option<[f64; 3]>>], b: &[Vec<Option<[f64; 3]>>], tolerance: f64) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            for (p, q) in x.iter().zip(y) {
                match (p, q) {
                    (Some(p), Some(q)) => assert!((0..3).all(|k| (p[k] - q[k]).abs() < tolerance), "{p:?} {q:?}"),
                    (None, None) => {}
                    _ => panic!("validity differs: {p:?} {q:?}"),
                }
            }
        }
    }

    #[test]
    fn both_storages_with_analog_channels_read_back_as_written() {
        let (labels, frames) = take();
        for (storage, tolerance) in [(Storage::Float, 1e-6), (Storage::Integer, 1e-4)] {
            let mut bytes = Vec::new();
            write_c3d(&mut bytes, &labels, &frames, 200.0, storage, 3).unwrap();
            let mut reader = C3dReader::new("t.c3d", std::io::Cursor::new(bytes), None).unwrap();
            assert_eq!(reader.header().markers, labels);
            assert_eq!(reader.header().rate_hz, 200.0);
            assert_eq!(reader.header().claimed_frames, Some(50));
            close(&read_all(&mut reader), &frames, tolerance);
            assert!(reader.notes().is_empty(), "{:?}", reader.notes());
        }
    }

    #[test]
    fn a_file_that_claims_more_frames_than_it_holds_gives_what_it_holds_and_says_so() {
        let (labels, frames) = take();
        let mut bytes = Vec::new();
        write_c3d(&mut bytes, &labels, &frames, 30.0, Storage::Float, 0).unwrap();
        let cut = 512 * 2 + 29 * 4 * 16 + 7;
        bytes.truncate(cut);
        let mut reader = C3dReader::new("cut.c3d", std::io::Cursor::new(bytes), None).unwrap();
        assert_eq!(read_all(&mut reader).len(), 29);
        assert_eq!(reader.notes(), ["the header promises 50 frames, but the file holds 29: imported the 29 it holds"]);
    }

    #[test]
    fn a_file_c3dio_wrote_reads_as_c3dio_reads_it() {
        // c3dio writes integer points; it is an independent writer of the same format.
        let (labels, frames) = take();
        let mut c3d = c3dio::C3d::new();
        for group in ["POINT", "ANALOG", "FORCE_PLATFORM", "EVENT", "MANUFACTURER", "SEG", "TRIAL"] {
            c3d.parameters.insert_group(group, String::new());
        }
        let mut points = grid::Grid::new(frames.len(), labels.len());
        for (f, markers) in frames.iter().enumerate() {
            for (m, marker) in markers.iter().enumerate() {
                let point = marker.map(|p| p.map(|v| (v * 1000.0) as f32)).unwrap_or([0.0; 3]);
                // c3dio marks a residual of 0 invalid: a seen marker gets a positive one.
                let residual = if marker.is_some() { 0.5 } else { -1.0 };
                points[f][m] = c3dio::data::MarkerPoint { point, residual, cameras: [marker.is_some(); 7] };
            }
        }
        c3d.points.points = points;
        c3d.points.labels = labels.clone();
        c3d.points.descriptions = vec![String::new(); labels.len()];
        c3d.points.units = ['m', 'm', ' ', ' '];
        c3d.points.frame_rate = 240.0;
        c3d.points.scale_factor = 0.1;
        c3d.points.format = c3dio::data::DataFormat::Integer;
        let path = std::env::temp_dir().join(format!("mpf-c3dio-{}.c3d", std::process::id()));
        c3d.write_path(path.clone()).unwrap();
        let mut reader = C3dReader::open(&path, None).unwrap();
        assert_eq!(reader.header().markers, labels);
        assert_eq!(reader.header().rate_hz, 240.0);
        close(&read_all(&mut reader), &frames, 1e-4);
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn a_parameter_whose_dimensions_overflow_ends_the_walk_with_a_note() {
        // Found by the fuzzer: a record of 40 dimensions of 255 (255^40 overflows usize).
        let mut section = vec![0u8, 0x50, 1, 84];
        section.extend([5, 0xff, b'P', b'O', b'I', b'N', b'T', 3, 0, 0]);
        section.extend([4, 1, b'U', b'S', b'E', b'D', 0, 0, 2, 40]);
        section.extend(std::iter::repeat_n(255u8, 40));
        section.resize(512, 0);
        let parameters = Parameters::parse(&section, 512, Processor::Intel);
        assert!(
            parameters.damage.as_deref().is_some_and(|d| d.contains("runs past the section")),
            "{:?}",
            parameters.damage
        );
        assert!(parameters.get("POINT:USED").is_none());
        // Also found by the fuzzer: a group of id -128 (its negation overflows an i8).
        let mut section = vec![0u8, 0x50, 1, 84];
        section.extend([5, 0x80, b'P', b'O', b'I', b'N', b'T', 3, 0, 0]);
        section.resize(512, 0);
        let parameters = Parameters::parse(&section, 512, Processor::Intel);
        assert!(parameters.damage.is_none() && parameters.by_name.is_empty());
    }

    #[test]
    fn broken_headers_name_the_byte_and_the_parameter() {
        let (labels, frames) = take();
        let mut bytes = Vec::new();
        write_c3d(&mut bytes, &labels, &frames, 100.0, Storage::Float, 0).unwrap();
        let mut wrong = bytes.clone();
        wrong[1] = 0x51;
        let error = C3dReader::new("w.c3d", std::io::Cursor::new(wrong), None).err().unwrap().to_string();
        assert_eq!(error, "w.c3d: byte 1: not a C3D file (byte 1 is 0x51, not 0x50)");
        let units = bytes.windows(2).position(|w| w == b"mm").unwrap();
        let mut inches = bytes.clone();
        inches[units..units + 2].copy_from_slice(b"in");
        let error = C3dReader::new("i.c3d", std::io::Cursor::new(inches), None).err().unwrap().to_string();
        assert!(
            error.starts_with("i.c3d: byte ")
                && error.ends_with("(parameter POINT:UNITS): the unit is `in`; expected mm, cm or m"),
            "{error}"
        );
        let error =
            C3dReader::new("s.c3d", std::io::Cursor::new(bytes[..300].to_vec()), None).err().unwrap().to_string();
        assert_eq!(error, "s.c3d: byte 0: the file is shorter than a C3D header (512 bytes)");
    }
}

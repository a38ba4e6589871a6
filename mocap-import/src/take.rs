//! What every importer gives: a take's header, then its frames one at a time, in metres and in
//! mpf's Z-up world, before any rigid body is solved from markers.

use crate::ImportError;
use bus_types::Pose;

/// The formats `mpf import` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TakeFormat {
    /// OptiTrack Motive's CSV export (rigid bodies, bones and markers).
    MotiveCsv,
    /// C3D, from any vendor (Vicon, Qualisys, Motive, Optotrak).
    C3d,
    /// Qualisys QTM's TSV export (3D markers or 6DOF bodies).
    QtmTsv,
}

impl TakeFormat {
    pub const ALL: [TakeFormat; 3] = [TakeFormat::MotiveCsv, TakeFormat::C3d, TakeFormat::QtmTsv];

    /// The name `mpf import` takes.
    pub fn name(self) -> &'static str {
        match self {
            TakeFormat::MotiveCsv => "motive-csv",
            TakeFormat::C3d => "c3d",
            TakeFormat::QtmTsv => "qtm-tsv",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The up axis of the format's usual export: Motive's world is Y-up, C3D's and QTM's Z-up.
    pub fn usual_up(self) -> UpAxis {
        match self {
            TakeFormat::MotiveCsv => UpAxis::Y,
            TakeFormat::C3d | TakeFormat::QtmTsv => UpAxis::Z,
        }
    }
}

/// Which axis is up in the file's world.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpAxis {
    Y,
    Z,
}

impl UpAxis {
    /// A file position (already in metres) in mpf's Z-up world: Y-up turns by +90 deg about x,
    /// (x, y, z) -> (x, -z, y).
    pub fn position(self, v: [f64; 3]) -> [f64; 3] {
        match self {
            UpAxis::Y => [v[0], -v[2], v[1]],
            UpAxis::Z => v,
        }
    }

    /// A file orientation (x, y, z, w) in the Z-up world: r q with r the same turn (each body
    /// keeps its own axes, so a pose in another body's frame is unchanged).
    pub fn rotation(self, q: [f64; 4]) -> [f64; 4] {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let [x, y, z, w] = q;
        match self {
            UpAxis::Y => [s * (x + w), s * (y - z), s * (z + y), s * (w - x)],
            UpAxis::Z => q,
        }
    }

    /// How the import changes the axes, for the recording's `mpf.import` record.
    pub fn describe(self) -> &'static str {
        match self {
            UpAxis::Y => "Y-up -> Z-up: (x, y, z) -> (x, -z, y), orientations r q",
            UpAxis::Z => "Z-up, unchanged",
        }
    }
}

/// What a take's header says.
#[derive(Debug, Clone, PartialEq)]
pub struct TakeHeader {
    pub format: TakeFormat,
    /// Frames per second of the rows (the export rate).
    pub rate_hz: f64,
    /// The length unit as the file names it (`Millimeters`, `mm`).
    pub units: String,
    /// The bodies whose poses the file carries, in [`RawFrame::bodies`] order.
    pub bodies: Vec<String>,
    /// Each body's id in the file (its order, from 1, where the file has none).
    pub body_ids: Vec<u32>,
    /// The markers the file carries, in [`RawFrame::markers`] order.
    pub markers: Vec<String>,
    /// The frame count the header promises, where it gives one.
    pub claimed_frames: Option<u64>,
    pub up: UpAxis,
}

/// A body's pose as the file gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodySample {
    /// Metres, Z-up; a unit quaternion.
    pub pose: Pose,
    /// The mean marker error the file gives (m), 0 where none.
    pub mean_error_m: f32,
}

/// One frame of a take: every body and marker of the header, `None` where untracked.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RawFrame {
    pub frame_number: u64,
    /// Seconds from the take's first frame.
    pub time_s: f64,
    pub bodies: Vec<Option<BodySample>>,
    /// Metres, Z-up.
    pub markers: Vec<Option<[f64; 3]>>,
}

impl RawFrame {
    /// An empty frame shaped for `header`.
    pub fn for_header(header: &TakeHeader) -> Self {
        RawFrame {
            frame_number: 0,
            time_s: 0.0,
            bodies: vec![None; header.bodies.len()],
            markers: vec![None; header.markers.len()],
        }
    }
}

/// A take read one frame at a time.
pub trait TakeReader {
    fn header(&self) -> &TakeHeader;
    /// Fills `frame` (shaped by [`RawFrame::for_header`]) with the next frame; `false` at the end.
    fn next_frame(&mut self, frame: &mut RawFrame) -> Result<bool, ImportError>;
    /// What the reader noticed on the way that the user should hear: a file that holds fewer
    /// frames than its header claims, rows it could not use.
    fn notes(&self) -> Vec<String>;
}

/// A unit name as files write it, in metres.
pub fn metres_per_unit(units: &str) -> Option<f64> {
    match units.trim().to_ascii_lowercase().as_str() {
        "mm" | "millimeters" | "millimetres" | "millimeter" => Some(0.001),
        "cm" | "centimeters" | "centimetres" | "centimeter" => Some(0.01),
        "m" | "meters" | "metres" | "meter" => Some(1.0),
        _ => None,
    }
}

/// `q` scaled to unit length when it is a rotation (norm within 1e-3 of 1); `None` otherwise.
pub fn unit_quaternion(q: [f64; 4]) -> Option<[f64; 4]> {
    let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    (norm.is_finite() && (norm - 1.0).abs() <= 1e-3).then(|| q.map(|x| x / norm))
}

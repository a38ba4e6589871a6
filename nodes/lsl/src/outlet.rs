//! `lsl-outlet`: predictions and commits as LSL streams, for programs that speak LSL and not
//! iceoryx2 or Zenoh (LabVIEW, MATLAB, Unity, a task script, LabRecorder).
//!
//! - `<name>-predictions` (type `Prediction`, irregular rate, float64): one sample per
//!   prediction, the channels of [`CHANNELS`], described in the stream's `desc/channels` with
//!   labels and units, and the pre-shape names in `desc/preshapes`.
//! - `<name>-commits` (type `Markers`, irregular, string): the committed pre-shape's name, once
//!   per reach, when the commit rule commits.
//!
//! Each sample's LSL timestamp is the prediction's capture time on LSL's clock, so it lines
//! up with other LSL streams recorded on the same clock.

use crate::clock::ClockMap;
pub use crate::kinds::{OutletConfig, OUTLET_DESCRIPTOR, PREDICTION};
use bus_types::{GraspPrediction, ReachFlags, SampleFlags};
use lsl::ExPushable;
use std::time::{Duration, Instant};

/// The predictions stream's channels: label and unit, in sample order.
pub const CHANNELS: [(&str, &str); 19] = [
    ("valid", "bool"),
    ("object_id", "id"),
    ("sequence", "frame"),
    ("preshape", "index"),
    ("cluster", "index"),
    ("probability", "probability"),
    ("wrist_x", "m"),
    ("wrist_y", "m"),
    ("wrist_z", "m"),
    ("wrist_qx", "quaternion"),
    ("wrist_qy", "quaternion"),
    ("wrist_qz", "quaternion"),
    ("wrist_qw", "quaternion"),
    ("in_reach", "bool"),
    ("committed", "bool"),
    ("fused_preshape", "index"),
    ("fused_confidence", "probability"),
    ("committed_preshape", "index"),
    ("time_to_contact", "s"),
];

/// One prediction as a sample of the predictions stream. The wrist pose is the reach's fused
/// one when the reach has one (after a commit), else the frame's own; an unknown time to
/// contact is NaN.
pub fn prediction_row(p: &GraspPrediction) -> Vec<f64> {
    let reach = &p.reach;
    let has = |flag: ReachFlags| if reach.flags.contains(flag) { 1.0 } else { 0.0 };
    let wrist = if reach.flags.contains(ReachFlags::COMMITTED) { &reach.wrist_pose } else { &p.best.wrist_pose };
    let [x, y, z] = wrist.translation;
    let [qx, qy, qz, qw] = wrist.rotation_xyzw;
    let ttc = if reach.flags.contains(ReachFlags::HAS_TIME_TO_CONTACT) {
        f64::from(reach.time_to_contact_s)
    } else {
        f64::NAN
    };
    vec![
        if p.flags.contains(SampleFlags::VALID) { 1.0 } else { 0.0 },
        f64::from(p.object_id),
        p.trace.origin_seq as f64,
        f64::from(p.best.preshape),
        f64::from(p.best.cluster),
        f64::from(p.best.probability),
        x,
        y,
        z,
        qx,
        qy,
        qz,
        qw,
        has(ReachFlags::IN_REACH),
        has(ReachFlags::COMMITTED),
        f64::from(reach.preshape),
        f64::from(reach.preshape_confidence),
        f64::from(reach.committed_preshape),
        ttc,
    ]
}

/// Finds the prediction at which a reach commits: the COMMITTED flag rising, or set on a
/// reach that started later than the last committed one.
#[derive(Debug, Default)]
pub struct CommitEdges {
    last: Option<(u32, u64)>,
}

impl CommitEdges {
    /// The committed pre-shape when `p` is the commit of its reach.
    pub fn on(&mut self, p: &GraspPrediction) -> Option<u32> {
        let committed = p.flags.contains(SampleFlags::VALID) && p.reach.flags.contains(ReachFlags::COMMITTED);
        if !committed {
            if !p.reach.flags.contains(ReachFlags::IN_REACH) {
                self.last = None;
            }
            return None;
        }
        let key = (p.object_id, p.reach.reach_start_ns);
        if self.last == Some(key) {
            return None;
        }
        self.last = Some(key);
        Some(p.reach.committed_preshape)
    }
}

/// The two LSL outlets of one node.
pub struct PredictionOutlet {
    predictions: lsl::StreamOutlet,
    commits: lsl::StreamOutlet,
    edges: CommitEdges,
    preshapes: Vec<String>,
    clock: ClockMap,
    measured: Instant,
    pushed: u64,
}

/// How often the clock offset is measured again.
const REMEASURE: Duration = Duration::from_secs(5);

impl PredictionOutlet {
    /// Declares both streams; `source_id` lets a consumer resume after a restart.
    pub fn open(config: &OutletConfig, source_id: &str) -> anyhow::Result<Self> {
        let preshapes = if config.preshapes.is_empty() {
            object_catalogue::Catalogue::ycb().preshapes.clone()
        } else {
            config.preshapes.clone()
        };
        let mut info = lsl::StreamInfo::new(
            &format!("{}-predictions", config.name),
            "Prediction",
            CHANNELS.len() as u32,
            lsl::IRREGULAR_RATE,
            lsl::ChannelFormat::Double64,
            &format!("{source_id}:predictions"),
        )
        .map_err(lsl_error("declare the predictions stream"))?;
        describe(&mut info, &preshapes, true);
        let mut marker_info = lsl::StreamInfo::new(
            &format!("{}-commits", config.name),
            "Markers",
            1,
            lsl::IRREGULAR_RATE,
            lsl::ChannelFormat::String,
            &format!("{source_id}:commits"),
        )
        .map_err(lsl_error("declare the commits stream"))?;
        describe(&mut marker_info, &preshapes, false);
        // Chunk size 1: a consumer gets each prediction as soon as it is pushed.
        let predictions = lsl::StreamOutlet::new(&info, 1, 360).map_err(lsl_error("open the predictions outlet"))?;
        let commits = lsl::StreamOutlet::new(&marker_info, 1, 360).map_err(lsl_error("open the commits outlet"))?;
        Ok(Self {
            predictions,
            commits,
            edges: CommitEdges::default(),
            preshapes,
            clock: ClockMap::measure(),
            measured: Instant::now(),
            pushed: 0,
        })
    }

    /// Waits up to `seconds` for a consumer of the predictions; whether one came.
    pub fn wait_for_consumers(&self, seconds: f64) -> bool {
        seconds <= 0.0 || self.predictions.wait_for_consumers(seconds)
    }

    /// Publishes one prediction, and its commit marker if it is one.
    pub fn push(&mut self, p: &GraspPrediction) -> anyhow::Result<()> {
        if self.measured.elapsed() >= REMEASURE {
            self.clock = ClockMap::measure();
            self.measured = Instant::now();
        }
        let stamp = self.clock.lsl_time(p.trace.capture_ns);
        self.predictions.push_sample_ex(&prediction_row(p), stamp, true).map_err(lsl_error("push a prediction"))?;
        if let Some(preshape) = self.edges.on(p) {
            let name = self.preshapes.get(preshape as usize).cloned().unwrap_or_else(|| format!("preshape-{preshape}"));
            self.commits.push_sample_ex(&vec![name], stamp, true).map_err(lsl_error("push a commit"))?;
        }
        self.pushed += 1;
        Ok(())
    }

    /// Predictions pushed so far.
    pub fn pushed(&self) -> u64 {
        self.pushed
    }
}

/// The stream's description: channels with labels and units (the predictions stream), the
/// pre-shape names, and who made it.
fn describe(info: &mut lsl::StreamInfo, preshapes: &[String], channels: bool) {
    let mut desc = info.desc();
    if channels {
        let mut list = desc.append_child("channels");
        for (label, unit) in CHANNELS {
            let mut channel = list.append_child("channel");
            channel.append_child_value("label", label);
            channel.append_child_value("unit", unit);
            channel.append_child_value("type", "Prediction");
        }
    }
    let mut names = desc.append_child("preshapes");
    for name in preshapes {
        names.append_child_value("preshape", name);
    }
    let mut acquisition = desc.append_child("acquisition");
    acquisition.append_child_value("manufacturer", "mpf");
    acquisition.append_child_value("timestamps", "capture time of the mocap frame, on LSL's clock");
}

fn lsl_error(doing: &'static str) -> impl Fn(lsl::Error) -> anyhow::Error {
    move |e| anyhow::anyhow!("liblsl: cannot {doing}: {e:?}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{Pose, TraceHeader};

    fn prediction(flags: ReachFlags, reach_start_ns: u64, committed_preshape: u32) -> GraspPrediction {
        let mut p = GraspPrediction {
            trace: TraceHeader::new(5, 1_000),
            object_id: 2,
            flags: SampleFlags::VALID,
            ..Default::default()
        };
        p.best.preshape = 1;
        p.best.probability = 0.75;
        p.best.wrist_pose = Pose { translation: [0.1, 0.2, 0.3], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
        p.reach.flags = flags;
        p.reach.reach_start_ns = reach_start_ns;
        p.reach.committed_preshape = committed_preshape;
        p.reach.wrist_pose = Pose { translation: [0.4, 0.5, 0.6], rotation_xyzw: [0.0, 0.0, 1.0, 0.0] };
        p
    }

    #[test]
    fn a_row_has_one_value_per_channel_in_order() {
        let p = prediction(ReachFlags::IN_REACH, 10, 0);
        let row = prediction_row(&p);
        assert_eq!(row.len(), CHANNELS.len());
        assert_eq!(&row[..7], &[1.0, 2.0, 5.0, 1.0, 0.0, 0.75, 0.1]);
        assert_eq!(row[13], 1.0);
        assert!(row[18].is_nan(), "no time to contact is NaN");
        let committed = prediction_row(&prediction(ReachFlags::IN_REACH | ReachFlags::COMMITTED, 10, 3));
        assert_eq!(&committed[6..9], &[0.4, 0.5, 0.6], "a committed reach gives its fused wrist pose");
        assert_eq!(committed[14], 1.0);
    }

    #[test]
    fn a_reach_commits_once_and_the_next_reach_again() {
        let mut edges = CommitEdges::default();
        let reaching = ReachFlags::IN_REACH;
        let committed = ReachFlags::IN_REACH | ReachFlags::COMMITTED;
        assert_eq!(edges.on(&prediction(reaching, 10, 0)), None);
        assert_eq!(edges.on(&prediction(committed, 10, 3)), Some(3));
        assert_eq!(edges.on(&prediction(committed, 10, 3)), None, "held, not committed again");
        assert_eq!(edges.on(&prediction(committed, 20, 1)), Some(1), "a later reach");
        assert_eq!(edges.on(&prediction(ReachFlags::empty(), 0, 0)), None);
        assert_eq!(edges.on(&prediction(committed, 20, 1)), Some(1), "after the hand left");
    }
}

//! What a take holds, before it is imported or trained on: its bodies and markers with their
//! tracked share and gaps, its rate and jitter, its extent and the up axis the data suggest,
//! each body's speed over time, and the groups of markers that move rigidly together (from
//! which a marker set is proposed).

use crate::marker_set::{BodyMarkers, MarkerSet};
use crate::take::{RawFrame, TakeHeader, TakeReader};
use crate::ImportError;
use std::collections::BTreeMap;

/// One body's or marker's tracking.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Track {
    pub name: String,
    pub tracked: u64,
    /// Runs of untracked frames between tracked ones (leading and trailing runs included).
    pub gaps: u64,
    pub longest_gap_frames: u64,
    run: u64,
}

impl Track {
    fn new(name: &str) -> Self {
        Track { name: name.to_string(), ..Default::default() }
    }

    fn see(&mut self, seen: bool) {
        if seen {
            self.tracked += 1;
            self.run = 0;
        } else {
            if self.run == 0 {
                self.gaps += 1;
            }
            self.run += 1;
            self.longest_gap_frames = self.longest_gap_frames.max(self.run);
        }
    }

    /// The share of `frames` it was tracked in.
    pub fn share(&self, frames: u64) -> f64 {
        if frames == 0 {
            0.0
        } else {
            self.tracked as f64 / frames as f64
        }
    }
}

/// A speed series, decimated to at most [`SPEED_POINTS`] points (each the largest speed of its
/// span), so memory is flat with the take's length.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpeedSeries {
    pub name: String,
    /// (seconds, m/s).
    pub points: Vec<(f64, f64)>,
    span: usize,
    pending: Option<(f64, f64, usize)>,
    last: Option<(f64, [f64; 3])>,
    pub peak_m_s: f64,
}

pub const SPEED_POINTS: usize = 2000;

impl SpeedSeries {
    fn new(name: &str) -> Self {
        SpeedSeries { name: name.to_string(), span: 1, ..Default::default() }
    }

    fn see(&mut self, time: f64, position: Option<[f64; 3]>) {
        let Some(p) = position else {
            self.last = None;
            return;
        };
        if let Some((t0, p0)) = self.last {
            let dt = time - t0;
            if dt > 0.0 {
                let v = ((p[0] - p0[0]).powi(2) + (p[1] - p0[1]).powi(2) + (p[2] - p0[2]).powi(2)).sqrt() / dt;
                self.peak_m_s = self.peak_m_s.max(v);
                let (t, peak, n) = self.pending.unwrap_or((time, 0.0, 0));
                let pending = (t, peak.max(v), n + 1);
                if pending.2 >= self.span {
                    self.points.push((pending.0, pending.1));
                    self.pending = None;
                } else {
                    self.pending = Some(pending);
                }
                if self.points.len() >= SPEED_POINTS {
                    self.points =
                        self.points.chunks(2).map(|c| (c[0].0, c.iter().map(|p| p.1).fold(0.0, f64::max))).collect();
                    self.span *= 2;
                }
            }
        }
        self.last = Some((time, p));
    }
}

/// Running distance statistics of a marker pair.
#[derive(Debug, Clone, Copy, Default)]
struct PairStats {
    n: u64,
    mean: f64,
    m2: f64,
}

impl PairStats {
    fn add(&mut self, d: f64) {
        self.n += 1;
        let delta = d - self.mean;
        self.mean += delta / self.n as f64;
        self.m2 += delta * (d - self.mean);
    }

    fn std(&self) -> f64 {
        if self.n < 2 {
            f64::INFINITY
        } else {
            (self.m2 / (self.n - 1) as f64).sqrt()
        }
    }
}

/// How to inspect.
#[derive(Debug, Clone)]
pub struct InspectOptions {
    /// Two markers are rigid together when their distance varies by less than this (m, std).
    pub rigid_tolerance_m: f64,
    /// Pair distances are sampled on at most this many frames.
    pub pair_frames: u64,
}

impl Default for InspectOptions {
    fn default() -> Self {
        InspectOptions { rigid_tolerance_m: 0.002, pair_frames: 3000 }
    }
}

/// What [`inspect`] found.
#[derive(Debug, Clone)]
pub struct TakeReport {
    pub header: TakeHeader,
    pub frames: u64,
    pub duration_s: f64,
    /// Frame intervals: median, and the largest deviation from it (s).
    pub median_interval_s: f64,
    pub jitter_s: f64,
    /// Intervals more than half a period off the header's rate (a dropped or doubled frame).
    pub irregular_intervals: u64,
    pub bodies: Vec<Track>,
    pub markers: Vec<Track>,
    /// Per axis of mpf's Z-up world: the smallest and largest position seen (m).
    pub extent: [(f64, f64); 3],
    /// The axis (0, 1, 2 = x, y, z as imported) that looks up, if one does.
    pub suggested_up: Option<usize>,
    pub speeds: Vec<SpeedSeries>,
    /// Each marker's speed, in header order.
    pub marker_speeds: Vec<SpeedSeries>,
    /// Groups of markers (indices) moving rigidly together, three or more each.
    pub rigid_groups: Vec<Vec<usize>>,
    pub notes: Vec<String>,
}

/// Reads the whole take once.
pub fn inspect(reader: &mut dyn TakeReader, options: &InspectOptions) -> Result<TakeReport, ImportError> {
    let mut inspector = Inspector::new(reader.header().clone(), options);
    let mut frame = RawFrame::for_header(reader.header());
    while reader.next_frame(&mut frame)? {
        inspector.see(&frame);
    }
    Ok(inspector.finish(reader.notes()))
}

/// [`inspect`] one frame at a time, for takes that are pushed (a recording's messages) rather
/// than pulled; bodies may be added as they first appear ([`Inspector::add_body`]).
pub struct Inspector {
    header: TakeHeader,
    bodies: Vec<Track>,
    markers: Vec<Track>,
    speeds: Vec<SpeedSeries>,
    marker_speeds: Vec<SpeedSeries>,
    pairs: Option<Vec<PairStats>>,
    stride: u64,
    tolerance: f64,
    extent: [(f64, f64); 3],
    axis_positive: [u64; 3],
    axis_samples: u64,
    intervals: Vec<f64>,
    previous_time: Option<f64>,
    frames: u64,
    first_time: f64,
    last_time: f64,
}

impl Inspector {
    pub fn new(header: TakeHeader, options: &InspectOptions) -> Self {
        let m = header.markers.len();
        let pairs = (m <= 400).then(|| vec![PairStats::default(); m * m.saturating_sub(1) / 2]);
        let stride = header.claimed_frames.map_or(1, |n| (n / options.pair_frames.max(1)).max(1));
        Inspector {
            bodies: header.bodies.iter().map(|n| Track::new(n)).collect(),
            markers: header.markers.iter().map(|n| Track::new(n)).collect(),
            speeds: header.bodies.iter().map(|n| SpeedSeries::new(n)).collect(),
            marker_speeds: header.markers.iter().map(|n| SpeedSeries::new(n)).collect(),
            header,
            pairs,
            stride,
            tolerance: options.rigid_tolerance_m,
            extent: [(f64::INFINITY, f64::NEG_INFINITY); 3],
            axis_positive: [0; 3],
            axis_samples: 0,
            intervals: Vec::new(),
            previous_time: None,
            frames: 0,
            first_time: 0.0,
            last_time: 0.0,
        }
    }

    /// A body first seen now: untracked in every frame before.
    pub fn add_body(&mut self, name: &str) -> usize {
        let mut track = Track::new(name);
        if self.frames > 0 {
            track.gaps = 1;
            track.run = self.frames;
            track.longest_gap_frames = self.frames;
        }
        self.bodies.push(track);
        self.speeds.push(SpeedSeries::new(name));
        self.header.bodies.push(name.to_string());
        self.header.body_ids.push(self.header.bodies.len() as u32);
        self.header.bodies.len() - 1
    }

    /// The next frame, shaped by the header (with the bodies added so far).
    pub fn see(&mut self, frame: &RawFrame) {
        if self.frames == 0 {
            self.first_time = frame.time_s;
        }
        self.last_time = frame.time_s;
        if let Some(t) = self.previous_time {
            self.intervals.push(frame.time_s - t);
        }
        self.previous_time = Some(frame.time_s);
        for b in 0..self.bodies.len() {
            let sample = frame.bodies.get(b).copied().flatten();
            self.bodies[b].see(sample.is_some());
            self.speeds[b].see(frame.time_s, sample.map(|s| s.pose.translation));
            if let Some(s) = sample {
                self.position(s.pose.translation);
            }
        }
        for (k, marker) in frame.markers.iter().enumerate().take(self.markers.len()) {
            self.markers[k].see(marker.is_some());
            self.marker_speeds[k].see(frame.time_s, *marker);
            if let Some(p) = marker {
                self.position(*p);
            }
        }
        if self.frames.is_multiple_of(self.stride) {
            if let Some(pairs) = self.pairs.as_mut() {
                let m = self.markers.len().min(frame.markers.len());
                let mut k = 0;
                for i in 0..m {
                    for j in i + 1..m {
                        if let (Some(a), Some(b)) = (frame.markers[i], frame.markers[j]) {
                            pairs[k]
                                .add(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt());
                        }
                        k += 1;
                    }
                }
            }
        }
        self.frames += 1;
    }

    fn position(&mut self, p: [f64; 3]) {
        self.axis_samples += 1;
        for ((extent, positive), v) in self.extent.iter_mut().zip(&mut self.axis_positive).zip(p) {
            *extent = (extent.0.min(v), extent.1.max(v));
            *positive += u64::from(v > 0.0);
        }
    }

    /// The report, with the reader's `notes`.
    pub fn finish(mut self, mut notes: Vec<String>) -> TakeReport {
        self.intervals.sort_by(f64::total_cmp);
        let intervals = &self.intervals;
        let median = intervals.get(intervals.len() / 2).copied().unwrap_or(1.0 / self.header.rate_hz.max(1e-9));
        let jitter = intervals.first().map_or(0.0, |lo| (median - lo).max(intervals[intervals.len() - 1] - median));
        // A recording has no header rate: its median interval stands in.
        let period = if self.header.rate_hz > 0.0 { 1.0 / self.header.rate_hz } else { median };
        if self.header.rate_hz <= 0.0 && median > 0.0 {
            self.header.rate_hz = 1.0 / median;
        }
        let irregular = intervals.iter().filter(|d| (**d - period).abs() > 0.5 * period).count() as u64;
        let suggested_up = suggest_up(&self.extent, &self.axis_positive, self.axis_samples);
        let m = self.markers.len();
        let rigid_groups = match &self.pairs {
            Some(pairs) => rigid_groups(m, pairs, self.tolerance),
            None => {
                notes.push(format!("{m} markers: too many to look for rigid groups"));
                vec![]
            }
        };
        TakeReport {
            header: self.header,
            frames: self.frames,
            duration_s: self.last_time - self.first_time,
            median_interval_s: median,
            jitter_s: jitter,
            irregular_intervals: irregular,
            bodies: self.bodies,
            markers: self.markers,
            extent: self.extent,
            suggested_up,
            speeds: self.speeds,
            marker_speeds: self.marker_speeds,
            rigid_groups,
            notes,
        }
    }
}

/// The up axis: of the axes whose positions are positive in at least 99 % of samples (things
/// stand above the floor), the one with the smallest range (a reach moves across a table more
/// than up from it).
fn suggest_up(extent: &[(f64, f64); 3], positive: &[u64; 3], samples: u64) -> Option<usize> {
    if samples == 0 {
        return None;
    }
    (0..3)
        .filter(|&a| positive[a] as f64 >= 0.99 * samples as f64)
        .min_by(|&a, &b| (extent[a].1 - extent[a].0).total_cmp(&(extent[b].1 - extent[b].0)))
}

/// Markers joined when their distance is steady (std below `tolerance`, seen together in at
/// least 10 sampled frames, at least 5 mm apart); groups of three or more.
fn rigid_groups(m: usize, pairs: &[PairStats], tolerance: f64) -> Vec<Vec<usize>> {
    let mut parent: Vec<usize> = (0..m).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut k = 0;
    for i in 0..m {
        for j in i + 1..m {
            let p = pairs[k];
            k += 1;
            if p.n >= 10 && p.mean > 0.005 && p.std() < tolerance {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    let mut groups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for i in 0..m {
        let r = root(&mut parent, i);
        groups.entry(r).or_default().push(i);
    }
    groups.into_values().filter(|g| g.len() >= 3).collect()
}

impl TakeReport {
    /// A marker set with one body per rigid group, named by the markers' common prefix (or
    /// `body<k>`), every marker by its name.
    pub fn proposed_marker_set(&self) -> MarkerSet {
        let mut body = BTreeMap::new();
        for (k, group) in self.rigid_groups.iter().enumerate() {
            let names: Vec<String> = group.iter().map(|&i| self.header.markers[i].clone()).collect();
            let mut name = common_prefix(&names).trim_end_matches(|c: char| !c.is_alphanumeric()).to_string();
            if name.is_empty() || body.contains_key(&name) {
                name = format!("body{}", k + 1);
            }
            body.insert(name, BodyMarkers { markers: names, local_mm: vec![] });
        }
        MarkerSet { body, max_residual_mm: 5.0 }
    }
}

fn common_prefix(names: &[String]) -> String {
    let Some(first) = names.first() else { return String::new() };
    let mut end = first.len();
    for name in &names[1..] {
        end = end.min(first.bytes().zip(name.bytes()).take_while(|(a, b)| a == b).count());
    }
    while !first.is_char_boundary(end) {
        end -= 1;
    }
    first[..end].to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::take::{TakeFormat, UpAxis};

    /// Three markers on a moving rigid body, two that move apart, at 100 Hz with one dropped frame.
    struct Synthetic {
        header: TakeHeader,
        next: u64,
    }

    impl TakeReader for Synthetic {
        fn header(&self) -> &TakeHeader {
            &self.header
        }
        fn next_frame(&mut self, frame: &mut RawFrame) -> Result<bool, ImportError> {
            if self.next >= 500 {
                return Ok(false);
            }
            let i = self.next;
            self.next += if i == 200 { 2 } else { 1 };
            let t = i as f64 / 100.0;
            let x = 0.3 * t;
            frame.time_s = t;
            frame.frame_number = i;
            frame.markers = vec![
                Some([x, 0.0, 0.8]),
                Some([x + 0.05, 0.0, 0.8]),
                (!i.is_multiple_of(50)).then_some([x, 0.04, 0.82]),
                Some([0.0, 0.1 * t, 0.9]),
                Some([0.0, -0.1 * t, 0.9]),
            ];
            Ok(true)
        }
        fn notes(&self) -> Vec<String> {
            vec![]
        }
    }

    #[test]
    fn a_take_is_summarised_and_its_rigid_markers_proposed_as_a_body() {
        let header = TakeHeader {
            format: TakeFormat::C3d,
            rate_hz: 100.0,
            units: "mm".into(),
            bodies: vec![],
            body_ids: vec![],
            markers: ["Hand:A", "Hand:B", "Hand:C", "Elbow", "Shoulder"].map(String::from).to_vec(),
            claimed_frames: Some(500),
            up: UpAxis::Z,
        };
        let mut take = Synthetic { header, next: 0 };
        let report = inspect(&mut take, &InspectOptions::default()).unwrap();
        assert_eq!(report.frames, 499);
        assert_eq!(report.irregular_intervals, 1);
        assert!((report.median_interval_s - 0.01).abs() < 1e-12);
        assert_eq!(report.markers[2].gaps, 10);
        assert_eq!(report.markers[2].tracked, 489);
        assert_eq!(report.rigid_groups, vec![vec![0, 1, 2]]);
        assert_eq!(report.suggested_up, Some(2));
        let set = report.proposed_marker_set();
        assert_eq!(set.body.keys().collect::<Vec<_>>(), ["Hand"]);
        assert_eq!(set.body["Hand"].markers, ["Hand:A", "Hand:B", "Hand:C"]);
    }
}

//! The logger node: every sample of its inputs into one MCAP file.
//!
//! It never loses a sample silently. Every sample carries its source frame's `origin_seq`;
//! per topic the logger counts samples received, sequence gaps (frames lost upstream or in a
//! full buffer) and repeats (history re-delivered after a restart). The counts go into the
//! file's `mpf.logger` metadata at a clean stop and onto a `/mpf/logger_stats` channel at
//! every flush, so even a killed logger's file says what it saw. Chunks are closed every
//! `flush_interval_ms`, bounding what a kill can lose.
//!
//! A recording may be several files (`recording_io::segment_chain`): the logger rolls over to
//! the next segment after `segment_s` or `segment_mb`, and a restarted logger writes the next
//! one instead of overwriting. Counts are cumulative: a restart resumes them from the last
//! stats the earlier segment holds, so the last segment's `mpf.logger` covers the recording.

use bus_types::TopicType;
use pipeline_spec::{validate_config_as, NodeKindDescriptor, NodeRole};
/// Where a logger writes (recording-io owns the segments' names).
pub use recording_io::next_segment;
use recording_io::{RecordingWriter, WriterOptions};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// How the recording's chunks are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    #[default]
    Zstd,
    Lz4,
    None,
}

/// `[nodes.<id>.config]` of a logger; a field left out takes its default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Output file; `{run_id}` and `{node}` are replaced (default `recordings/{run_id}.mcap`).
    pub file: String,
    /// Close the open chunk this often (ms), so a killed logger loses at most this much.
    pub flush_interval_ms: u64,
    pub compression: Compression,
    /// Also write Foxglove views (`/tf`, poses) for the 3D panel (default true).
    pub foxglove_views: bool,
    /// Frame name of object-frame poses in the views (default `object`).
    pub object_frame: String,
    /// Start the next segment after this many seconds (0: never; default 900). Readers given
    /// the first file read every segment. Besides bounding what a damaged file costs, this
    /// bounds the writer's memory: the MCAP summary's chunk index grows with every chunk
    /// (about 6 MiB an hour at the default flush interval).
    pub segment_s: f64,
    /// Start the next segment once the file reaches this many MiB (0: never; default 1024).
    pub segment_mb: u64,
    /// How our sample channels are encoded: `protobuf` (default; the schema a
    /// FileDescriptorSet, which Foxglove and `mcap-protobuf-support` decode) or `json`.
    pub encoding: recording_io::SampleEncoding,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            file: "recordings/{run_id}.mcap".into(),
            flush_interval_ms: 500,
            compression: Compression::Zstd,
            foxglove_views: true,
            object_frame: "object".into(),
            segment_s: 900.0,
            segment_mb: 1024,
            encoding: recording_io::SampleEncoding::default(),
        }
    }
}

impl Config {
    /// Whether a segment open for `open_s` seconds and `bytes` long is due to roll over.
    pub fn segment_due(&self, open_s: f64, bytes: u64) -> bool {
        (self.segment_s > 0.0 && open_s >= self.segment_s)
            || (self.segment_mb > 0 && bytes >= self.segment_mb.saturating_mul(1024 * 1024))
    }

    /// The output path for a run and node id.
    pub fn path_for(&self, run_id: &str, node: &str) -> PathBuf {
        PathBuf::from(self.file.replace("{run_id}", run_id).replace("{node}", node))
    }

    /// The writer options this config asks for.
    pub fn writer_options(&self) -> anyhow::Result<WriterOptions> {
        let compression = match self.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        };
        Ok(WriterOptions {
            compression,
            foxglove_views: self.foxglove_views,
            object_frame: self.object_frame.clone(),
            sample_encoding: self.encoding,
            // zstd 1, as a bulk import writes: a recorder keeps up with the graph first (the
            // bench's protobuf file came out 0.99x the size at zstd 3; BENCHMARKS.md).
            compression_level: 1,
            ..Default::default()
        })
    }
}

fn validate(value: &pipeline_spec::TomlValue) -> Result<serde_json::Value, pipeline_spec::ConfigIssue> {
    let json = validate_config_as::<Config>(value)?;
    let config: Config = serde_json::from_value(json.clone())
        .map_err(|e| pipeline_spec::ConfigIssue { path: vec![], message: e.to_string() })?;
    if !(config.segment_s.is_finite() && (config.segment_s == 0.0 || config.segment_s >= 1.0)) {
        return Err(pipeline_spec::ConfigIssue {
            path: vec!["segment_s".into()],
            message: format!("segment_s = {} must be 0 (never) or at least 1 s", config.segment_s),
        });
    }
    Ok(json)
}

/// What the pipeline validator knows of this kind.
pub const DESCRIPTOR: NodeKindDescriptor = NodeKindDescriptor {
    kind: "logger",
    binary: "mpf-logger",
    role: NodeRole::Sink,
    summary: "records its inputs (any names, any types; `*` for every topic) into one MCAP file",
    inputs: &[],
    accepts_any_input: true,
    outputs: &[],
    validate_config: validate,
};

/// Sequence accounting for one topic.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct TopicCounts {
    pub received: u64,
    /// Source frames missing between consecutive samples.
    pub gaps: u64,
    /// Samples whose sequence was not above the last one (history re-delivered, replays).
    pub repeats: u64,
    pub first_seq: Option<u64>,
    pub last_seq: Option<u64>,
    /// Where the topic's numbering starts (0: `origin_seq` starts at 0 per run), when known:
    /// samples before the first one received are lost too.
    #[serde(skip)]
    pub numbered_from: Option<u64>,
    /// Rate-limited by design (a controller's commands): sequence gaps are not losses.
    #[serde(skip)]
    pub sparse: bool,
}

impl TopicCounts {
    /// Accounts for one sample with sequence `seq`; returns the sequences it shows lost
    /// (`from..seq`), if any.
    pub fn observe(&mut self, seq: u64) -> Option<(u64, u64)> {
        self.received += 1;
        let from = match self.last_seq {
            None => {
                self.first_seq = Some(seq);
                self.numbered_from
            }
            Some(last) if seq > last => Some(last + 1),
            Some(_) => {
                self.repeats += 1;
                return None;
            }
        };
        self.last_seq = Some(seq);
        let from = from.filter(|f| seq > *f && !self.sparse)?;
        self.gaps += seq - from;
        Some((from, seq))
    }
}

/// Topics whose `origin_seq` counts the same frames: a frame lost upstream shows as a gap on
/// each of them, and is one loss. Mocap frames and what is derived from them share the source's
/// numbering; object estimates and trial annotations have their own.
fn numbering_domain(ty: Option<TopicType>) -> u8 {
    match ty {
        Some(TopicType::MocapFrame | TopicType::HandInObject | TopicType::GraspPrediction) => 0,
        Some(TopicType::ControllerCommand) => 1,
        Some(TopicType::ObjectPoseEstimate) => 2,
        Some(TopicType::TrialAnnotation) => 3,
        None => 4,
    }
}

/// The sequences in `ranges` (half-open), each counted once.
fn distinct(mut ranges: Vec<(u64, u64)>) -> u64 {
    ranges.sort_unstable();
    let (mut total, mut covered_to) = (0u64, 0u64);
    for (from, to) in ranges {
        let from = from.max(covered_to);
        if to > from {
            total += to - from;
            covered_to = to;
        }
    }
    total
}

/// What an earlier segment of this logger left: its counts at its last flush, and the samples
/// after that flush that survived (a killed logger's intact tail), to be counted on top.
#[derive(Debug, Default)]
pub struct EarlierSegment {
    pub counts: BTreeMap<String, TopicCounts>,
    pub total_gaps: u64,
    /// (bus topic, sequence) of samples after the last stats, in file order.
    pub tail: Vec<(String, u64)>,
    /// Whether the segment broke off (a killed logger's file).
    pub damaged: bool,
}

impl EarlierSegment {
    /// Reads the segment a restarted logger continues (its intact part).
    pub fn read(segment: &Path, topics: &[&str]) -> Self {
        let by_mcap: BTreeMap<String, String> =
            topics.iter().map(|t| (recording_io::mcap_topic(t), t.to_string())).collect();
        let mut earlier = EarlierSegment::default();
        let damage = recording_io::stream_messages(segment, |m| {
            if m.topic == STATS_TOPIC {
                let Ok(stats) = serde_json::from_slice::<Stats>(m.data) else { return };
                earlier.counts = stats.topics;
                earlier.total_gaps = stats.total_gaps;
                earlier.tail.clear();
            } else if let Some(topic) = by_mcap.get(m.topic).filter(|_| m.schema_name.starts_with("mpf.")) {
                earlier.tail.push((topic.clone(), u64::from(m.sequence)));
            }
        });
        earlier.damaged = !matches!(damage, Ok(None));
        earlier
    }
}

/// The stats message a logger writes at every flush (`/mpf/logger_stats`).
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(default)]
struct Stats {
    topics: BTreeMap<String, TopicCounts>,
    /// `total.gaps` so far (each lost frame once).
    total_gaps: u64,
}

const STATS_TOPIC: &str = "/mpf/logger_stats";

/// Which clock a recording's MCAP `log_time` follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogClock {
    /// When the logger received the sample (live runs: the file also holds every hop's latency).
    Receive,
    /// The sample's capture time; its receive time goes into the publish time. Lock-stepped runs run on a virtual capture clock far ahead of
    /// the wall clock; Foxglove plays by log time, so only this keeps playback at real speed
    /// with transforms in step with the clock.
    Capture,
}

impl LogClock {
    fn name(self) -> &'static str {
        match self {
            LogClock::Receive => "receive",
            LogClock::Capture => "capture",
        }
    }
}

/// The logger's logic: counts and writes; the node binary feeds it samples and flush ticks.
pub struct Logger {
    writer: Option<RecordingWriter>,
    pub counts: BTreeMap<String, TopicCounts>,
    /// The sequences each topic showed lost, for totals that count a frame once.
    missing: BTreeMap<String, Vec<(u64, u64)>>,
    topic_types: BTreeMap<String, TopicType>,
    clock: LogClock,
    /// The latest capture time recorded (the log time of stats under [`LogClock::Capture`]).
    latest_capture_ns: u64,
    /// `total.gaps` of earlier segments (their ranges are not kept).
    carried_gaps: u64,
    /// A sample's JSON bytes, reused from sample to sample.
    scratch: Vec<u8>,
}

impl Logger {
    /// Opens the output file and records the run's identity as metadata.
    pub fn create(
        path: &std::path::Path,
        options: WriterOptions,
        run_metadata: BTreeMap<String, String>,
    ) -> anyhow::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
        }
        let mut writer = RecordingWriter::create(path, options)?;
        writer.write_metadata("mpf.run", run_metadata)?;
        Ok(Self {
            writer: Some(writer),
            counts: BTreeMap::new(),
            missing: BTreeMap::new(),
            topic_types: BTreeMap::new(),
            clock: LogClock::Receive,
            latest_capture_ns: 0,
            carried_gaps: 0,
            scratch: Vec::new(),
        })
    }

    /// Finishes this segment (its `mpf.logger` counts so far) and continues in `next`, whose
    /// `mpf.run` metadata is `run_metadata`; counts carry on. Returns the finished segment.
    pub fn roll(
        &mut self,
        next: &std::path::Path,
        options: WriterOptions,
        run_metadata: BTreeMap<String, String>,
    ) -> anyhow::Result<std::path::PathBuf> {
        let finished = self.finish()?;
        let mut writer = RecordingWriter::create(next, options)?;
        writer.write_metadata("mpf.run", run_metadata)?;
        self.writer = Some(writer);
        Ok(finished)
    }

    /// Bytes written to the open segment so far (up to its last flush).
    pub fn segment_bytes(&self) -> u64 {
        self.writer.as_ref().and_then(|w| std::fs::metadata(w.path()).ok()).map(|m| m.len()).unwrap_or(0)
    }

    /// Chooses the clock of `log_time` (before the first sample).
    pub fn set_log_clock(&mut self, clock: LogClock) {
        self.clock = clock;
    }

    /// The log time of something written at wall-clock `now_ns` that is not a sample.
    pub fn log_time_at(&self, now_ns: u64) -> u64 {
        match self.clock {
            LogClock::Receive => now_ns,
            LogClock::Capture => self.latest_capture_ns,
        }
    }

    /// Writes a metadata record.
    pub fn write_metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> anyhow::Result<()> {
        self.writer()?.write_metadata(name, entries)?;
        Ok(())
    }

    /// Carries a file inside the recording (MCAP attachment), such as a node's run summary.
    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8], log_time: u64) -> anyhow::Result<()> {
        self.writer()?.attach(name, media_type, data, log_time)?;
        Ok(())
    }

    /// Continues the counts of an earlier segment (a restart): from its last stats, then its
    /// intact samples after them; samples after those count gaps from the last one, and the
    /// history re-delivered to a restarted logger counts as repeats, not as new samples.
    pub fn continue_from(&mut self, earlier: &EarlierSegment) {
        for (topic, counts) in &earlier.counts {
            let mine = self.counts.entry(topic.clone()).or_default();
            *mine = TopicCounts { numbered_from: mine.numbered_from, sparse: mine.sparse, ..*counts };
        }
        self.carried_gaps = earlier.total_gaps;
        for (topic, seq) in &earlier.tail {
            if let Some(lost) = self.counts.entry(topic.clone()).or_default().observe(*seq) {
                self.missing.entry(topic.clone()).or_default().push(lost);
            }
        }
    }

    /// Registers a topic so it shows in the counts even if nothing arrives. For a logger there
    /// from the start (`from_start`) its numbering starts at 0, so samples before the first one
    /// received count as lost; a controller's commands are rate-limited by design.
    pub fn expect_topic(&mut self, topic: &str, ty: TopicType, from_start: bool) {
        let counts = self.counts.entry(topic.to_string()).or_default();
        counts.numbered_from = from_start.then_some(0);
        counts.sparse = ty == TopicType::ControllerCommand;
        self.topic_types.insert(topic.to_string(), ty);
    }

    fn writer(&mut self) -> anyhow::Result<&mut RecordingWriter> {
        self.writer.as_mut().ok_or_else(|| anyhow::anyhow!("the logger was already finished"))
    }

    /// Records one sample.
    pub fn record(&mut self, sample: &node_kit::AnySample) -> anyhow::Result<()> {
        // The topic's name is copied once, when it is first seen, not for every sample.
        if !self.counts.contains_key(&sample.topic) {
            self.counts.insert(sample.topic.clone(), TopicCounts::default());
        }
        let counts = self.counts.get_mut(&sample.topic).expect("inserted above");
        if let Some(lost) = counts.observe(sample.trace.origin_seq) {
            self.missing.entry(sample.topic.clone()).or_default().push(lost);
        }
        self.latest_capture_ns = self.latest_capture_ns.max(sample.trace.capture_ns);
        let writer = self.writer.as_mut().ok_or_else(|| anyhow::anyhow!("the logger was already finished"))?;
        // On the receive clock the publish time is the capture time; on the capture clock it
        // keeps the receive time, for latency.
        let (log_time, publish_time) = match self.clock {
            LogClock::Receive => (sample.recv_ns, sample.trace.capture_ns),
            LogClock::Capture => (sample.trace.capture_ns, sample.recv_ns),
        };
        // The sample's own channel and its views, both straight from the sample (no JSON tree).
        self.scratch.clear();
        match writer.sample_encoding() {
            recording_io::SampleEncoding::Protobuf => sample.write_proto(&mut self.scratch),
            recording_io::SampleEncoding::Json => sample.write_json(&mut self.scratch),
        }
        writer.write_sample_encoded(&sample.topic, sample.ty, &sample.trace, &self.scratch, log_time, publish_time)?;
        if writer.writes_views() && recording_io::has_views(sample.ty) {
            let (sequence, bytes) = (sample.trace.origin_seq, sample.sample.bytes());
            writer.write_views_of_bytes(&sample.topic, sample.ty, bytes, sequence, log_time, publish_time)?;
        }
        Ok(())
    }

    fn stats_json(&self) -> serde_json::Value {
        serde_json::to_value(&self.counts).unwrap_or_default()
    }

    /// Closes the open chunk, preceded by a stats message, so a kill loses nothing before it.
    pub fn flush(&mut self, now_ns: u64) -> anyhow::Result<()> {
        let stats = serde_json::json!({ "topics": self.stats_json(), "total_gaps": self.totals().gaps });
        let schema = br#"{"type":"object","properties":{"topics":{"type":"object"},"total_gaps":{"type":"integer"}}}"#;
        let at = self.log_time_at(now_ns);
        self.writer()?.write_json(STATS_TOPIC, "mpf.LoggerStats.v1", schema, &stats, 0, at, at)?;
        self.writer()?.flush()?;
        Ok(())
    }

    /// Totals over every topic; `gaps` counts each lost frame once, however many topics derived
    /// from it show the gap.
    pub fn totals(&self) -> TopicCounts {
        let mut totals = self.counts.values().fold(TopicCounts::default(), |mut acc, c| {
            acc.received += c.received;
            acc.repeats += c.repeats;
            acc
        });
        let mut by_domain: BTreeMap<u8, Vec<(u64, u64)>> = BTreeMap::new();
        for (topic, ranges) in &self.missing {
            let domain = numbering_domain(self.topic_types.get(topic).copied());
            by_domain.entry(domain).or_default().extend(ranges.iter().copied());
        }
        totals.gaps = self.carried_gaps + by_domain.into_values().map(distinct).sum::<u64>();
        totals
    }

    /// Writes the counts as `mpf.logger` metadata and the summary; checks the result.
    pub fn finish(&mut self) -> anyhow::Result<std::path::PathBuf> {
        let mut metadata = BTreeMap::new();
        for (topic, c) in &self.counts {
            metadata.insert(format!("{topic}.received"), c.received.to_string());
            metadata.insert(format!("{topic}.gaps"), c.gaps.to_string());
            metadata.insert(format!("{topic}.repeats"), c.repeats.to_string());
            if let (Some(first), Some(last)) = (c.first_seq, c.last_seq) {
                metadata.insert(format!("{topic}.first_seq"), first.to_string());
                metadata.insert(format!("{topic}.last_seq"), last.to_string());
            }
        }
        let totals = self.totals();
        metadata.insert("total.received".into(), totals.received.to_string());
        metadata.insert("total.gaps".into(), totals.gaps.to_string());
        metadata.insert("total.repeats".into(), totals.repeats.to_string());
        metadata.insert("log_time".into(), self.clock.name().into());
        let mut writer = self.writer.take().ok_or_else(|| anyhow::anyhow!("the logger was already finished"))?;
        writer.write_metadata("mpf.logger", metadata)?;
        let path = writer.path().to_path_buf();
        writer.finish()?;
        Ok(path)
    }
}

/// The metadata every segment of a recording carries: the run, the logger, its topics and
/// which start of the logger wrote it.
pub fn run_metadata(spec: &node_kit::NodeSpec, topics: &[&str], start: u32) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("run_id".to_string(), spec.run_id.clone()),
        ("logger_node".to_string(), spec.node_id.clone()),
        ("topics".to_string(), topics.join(",")),
        ("start".to_string(), start.to_string()),
    ])
}

/// Every node's kind and config (seeds, sigmas, files), so each segment says how it was made.
pub fn pipeline_metadata(spec: &node_kit::NodeSpec) -> BTreeMap<String, String> {
    spec.pipeline
        .as_object()
        .map(|nodes| nodes.iter().map(|(id, v)| (id.clone(), v.to_string())).collect())
        .unwrap_or_default()
}

/// The clock log times follow. A source replaying at another speed than recorded stamps the
/// recorded spacing, so capture times run ahead of (or behind) the wall clock, as in lock-step,
/// where the capture clock is virtual: Foxglove plays by log time, so log on the capture clock.
pub fn log_clock_for(spec: &node_kit::NodeSpec) -> LogClock {
    let off_pace = spec
        .pipeline
        .as_object()
        .is_some_and(|nodes| nodes.values().any(|n| n["config"]["speed"].as_f64().is_some_and(|speed| speed != 1.0)));
    if spec.lockstep.is_some() || off_pace {
        LogClock::Capture
    } else {
        LogClock::Receive
    }
}

impl Logger {
    /// Attaches every node summary (`*.md` in `dir`) to the recording: sinks stop before
    /// recorders, so their summaries (online-eval's scores) are written by now.
    pub fn attach_summaries(&mut self, dir: &Path, now_ns: u64) -> anyhow::Result<()> {
        let mut summaries: Vec<_> = std::fs::read_dir(dir).into_iter().flatten().flatten().map(|e| e.path()).collect();
        summaries.sort();
        for file in summaries.iter().filter(|p| p.extension().is_some_and(|e| e == "md")) {
            let name = format!("summaries/{}", file.file_name().unwrap_or_default().to_string_lossy());
            match std::fs::read(file) {
                Ok(bytes) => self.attach(&name, "text/markdown", &bytes, self.log_time_at(now_ns))?,
                Err(e) => tracing::warn!("cannot attach {}: {e}", file.display()),
            }
        }
        Ok(())
    }

    /// What was lost, per topic, where `mpf run` looks at exit (a recorder that lost samples
    /// fails the run): `<dir>/<node>.json`. A report that cannot be written is logged.
    pub fn write_loss_report(&self, file: &Path, dir: &Path, node: &str) {
        let totals = self.totals();
        let by_topic: BTreeMap<&str, u64> =
            self.counts.iter().filter(|(_, c)| c.gaps > 0).map(|(t, c)| (t.as_str(), c.gaps)).collect();
        let report =
            serde_json::json!({ "file": file.display().to_string(), "gaps": totals.gaps, "by_topic": by_topic });
        let written = std::fs::create_dir_all(dir)
            .and_then(|()| std::fs::write(dir.join(format!("{node}.json")), report.to_string()));
        if let Err(e) = written {
            tracing::warn!("cannot write the loss report into {}: {e}", dir.display());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{MocapFrame, TraceHeader};

    /// A mocap frame on `source.mocap` with sequence `seq`, as the logger receives it.
    fn mocap_sample(seq: u64) -> node_kit::AnySample {
        let frame = MocapFrame { trace: TraceHeader::new(seq, 10 + seq), ..Default::default() };
        node_kit::AnySample::new("source.mocap", frame, 20 + seq)
    }

    #[test]
    fn counts_gaps_and_repeats_exactly() {
        let mut c = TopicCounts::default();
        for seq in [3, 4, 5, 9, 10, 8, 10, 11] {
            c.observe(seq);
        }
        let expected = TopicCounts {
            received: 8,
            gaps: 3,
            repeats: 2,
            first_seq: Some(3),
            last_seq: Some(11),
            ..Default::default()
        };
        assert_eq!(c, expected);
        // A topic numbered from 0 whose first sample is 5945 lost 5945.
        let mut late = TopicCounts { numbered_from: Some(0), ..Default::default() };
        assert_eq!(late.observe(5945), Some((0, 5945)));
        assert_eq!(late.gaps, 5945);
        // A rate-limited topic's gaps are by design.
        let mut sparse = TopicCounts { numbered_from: Some(0), sparse: true, ..Default::default() };
        for seq in [4, 8, 12] {
            assert_eq!(sparse.observe(seq), None);
        }
        assert_eq!(sparse.gaps, 0);
    }

    #[test]
    fn a_frame_lost_upstream_is_one_loss_however_many_topics_show_it() {
        let dir = std::env::temp_dir().join(format!("mpf-logger-dedupe-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut logger = Logger::create(&dir.join("x.mcap"), Default::default(), BTreeMap::new()).unwrap();
        for (topic, ty) in [
            ("source.mocap", TopicType::MocapFrame),
            ("transformer.hand_in_object", TopicType::HandInObject),
            ("controller.command", TopicType::ControllerCommand),
        ] {
            logger.expect_topic(topic, ty, true);
        }
        // Frame 2 never made it: mocap, hand and prediction all miss it; the hand also lost 4.
        // A default sample of the topic's type: only the numbering matters here.
        struct Numbered<'t>(&'t str, u64);
        impl bus_types::TopicTypeVisitor for Numbered<'_> {
            type Output = node_kit::AnySample;
            fn visit<T: bus_types::BusSample>(self) -> node_kit::AnySample {
                let mut sample = T::default();
                *sample.trace_mut() = TraceHeader::new(self.1, 1_000 + self.1);
                node_kit::AnySample::new(self.0, sample, 0)
            }
        }
        let mut sample = |topic: &str, ty: TopicType, seq: u64| {
            logger.record(&ty.visit(Numbered(topic, seq))).unwrap();
        };
        for seq in [0, 1, 3, 4, 5] {
            sample("source.mocap", TopicType::MocapFrame, seq);
        }
        for seq in [0, 1, 3, 5] {
            sample("transformer.hand_in_object", TopicType::HandInObject, seq);
        }
        // Commands every other frame, by design.
        for seq in [1, 3, 5] {
            sample("controller.command", TopicType::ControllerCommand, seq);
        }
        assert_eq!(logger.counts["source.mocap"].gaps, 1);
        assert_eq!(logger.counts["transformer.hand_in_object"].gaps, 2);
        assert_eq!(logger.counts["controller.command"].gaps, 0);
        assert_eq!(logger.totals().gaps, 2, "frames 2 and 4, each once");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn writes_samples_stats_and_metadata() {
        let dir = std::env::temp_dir().join(format!("mpf-logger-{}", std::process::id()));
        let path = dir.join("out.mcap");
        let mut logger =
            Logger::create(&path, WriterOptions::default(), BTreeMap::from([("run_id".into(), "t".into())])).unwrap();
        logger.expect_topic("idle.topic", TopicType::HandInObject, true);
        for seq in [0u64, 1, 2, 4] {
            let frame = MocapFrame { trace: TraceHeader::new(seq, 10 + seq), ..Default::default() };
            let sample = node_kit::AnySample::new("source.mocap", frame, 20 + seq);
            logger.record(&sample).unwrap();
        }
        logger.flush(100).unwrap();
        logger.finish().unwrap();
        let recording = recording_io::read_recording(&path, |_| true).unwrap();
        assert!(recording.damage.is_none());
        assert_eq!(recording.messages.iter().filter(|m| m.topic == "/source/mocap").count(), 4);
        assert_eq!(recording.messages.iter().filter(|m| m.topic == "/mpf/logger_stats").count(), 1);
        let meta = &recording.metadata["mpf.logger"];
        assert_eq!(meta["source.mocap.gaps"], "1");
        assert_eq!(meta["idle.topic.received"], "0");
        assert_eq!(recording.metadata["mpf.run"]["run_id"], "t");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_recorder_never_overwrites_and_a_restart_continues_the_counts() {
        let dir = std::env::temp_dir().join(format!("mpf-logger-seg-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let configured = dir.join("run.mcap");
        assert_eq!(next_segment(&configured), (configured.clone(), vec![]));
        // First start writes 0..=9, then is killed before finishing its file.
        let mut first = Logger::create(&configured, WriterOptions::default(), BTreeMap::new()).unwrap();
        let sample = mocap_sample;
        for seq in 0..10 {
            first.record(&sample(seq)).unwrap();
        }
        first.flush(100).unwrap();
        std::mem::forget(first); // a kill: no summary, no footer
        let (second_path, earlier) = next_segment(&configured);
        assert_eq!(second_path, dir.join("run-1.mcap"));
        assert_eq!(earlier, vec![configured.clone()]);
        let earlier = EarlierSegment::read(&configured, &["source.mocap"]);
        assert_eq!(earlier.counts["source.mocap"].last_seq, Some(9));
        let mut second = Logger::create(&second_path, WriterOptions::default(), BTreeMap::new()).unwrap();
        second.expect_topic("source.mocap", TopicType::MocapFrame, true);
        second.continue_from(&earlier);
        // The history re-delivers 9; 10..=12 were lost while no logger ran; 13 arrives.
        second.record(&sample(9)).unwrap();
        second.record(&sample(13)).unwrap();
        // Cumulative: the first segment's 10 samples are counted on.
        let counts = second.counts["source.mocap"];
        assert_eq!((counts.gaps, counts.repeats, counts.received), (3, 1, 12));
        second.finish().unwrap();
        // The first segment is still there, with its samples.
        let kept = recording_io::read_recording(&configured, |_| true).unwrap();
        assert_eq!(kept.messages.iter().filter(|m| m.topic == "/source/mocap").count(), 10);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_rollover_continues_the_counts_and_readers_get_every_segment() {
        let dir = std::env::temp_dir().join(format!("mpf-logger-roll-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let first_path = dir.join("run.mcap");
        let run = BTreeMap::from([("run_id".to_string(), "r".to_string())]);
        let mut logger = Logger::create(&first_path, WriterOptions::default(), run.clone()).unwrap();
        logger.expect_topic("source.mocap", TopicType::MocapFrame, true);
        let sample = mocap_sample;
        for seq in [0, 1, 3] {
            logger.record(&sample(seq)).unwrap();
        }
        logger.flush(100).unwrap();
        let config: Config = serde_json::from_value(serde_json::json!({ "segment_s": 1.0 })).unwrap();
        assert!(!config.segment_due(0.5, 10) && config.segment_due(1.0, 10));
        let (next, _) = next_segment(&first_path);
        let mut meta = run.clone();
        meta.insert("previous_segment".into(), first_path.display().to_string());
        assert_eq!(logger.roll(&next, WriterOptions::default(), meta).unwrap(), first_path);
        for seq in [4, 6] {
            logger.record(&sample(seq)).unwrap();
        }
        logger.finish().unwrap();
        let first = recording_io::read_recording(&first_path, |_| true).unwrap();
        assert_eq!(first.metadata["mpf.logger"]["source.mocap.gaps"], "1", "a complete first segment");
        let session = recording_io::read_session(&first_path, |_| true).unwrap();
        assert_eq!(session.segments, [first_path.clone(), dir.join("run-1.mcap")]);
        let seqs: Vec<u32> =
            session.messages.iter().filter(|m| m.topic == "/source/mocap").map(|m| m.sequence).collect();
        assert_eq!(seqs, [0, 1, 3, 4, 6]);
        // The last segment's counts cover the recording.
        assert_eq!(session.metadata["mpf.logger"]["source.mocap.gaps"], "2");
        assert_eq!(session.metadata["mpf.logger"]["total.gaps"], "2");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn lock_stepped_recordings_log_on_the_capture_clock() {
        let dir = std::env::temp_dir().join(format!("mpf-logger-clock-{}", std::process::id()));
        let path = dir.join("out.mcap");
        let mut logger = Logger::create(&path, WriterOptions::default(), BTreeMap::new()).unwrap();
        logger.set_log_clock(LogClock::Capture);
        for seq in 0..3u64 {
            let frame = MocapFrame { trace: TraceHeader::new(seq, 1_000 + seq * 4_000_000), ..Default::default() };
            // Received on the wall clock, far behind a virtual clock.
            let sample = node_kit::AnySample::new("source.mocap", frame, 26_000_000_000 + seq);
            logger.record(&sample).unwrap();
        }
        logger.flush(99_000_000_000).unwrap();
        logger.finish().unwrap();
        let recording = recording_io::read_recording(&path, |_| true).unwrap();
        for m in &recording.messages {
            let capture = m.json().unwrap().pointer("/trace/capture_ns").and_then(|v| v.as_u64());
            match m.topic.as_str() {
                "/mpf/logger_stats" => assert_eq!(m.log_time, 1_000 + 8_000_000),
                _ => assert_eq!(Some(m.log_time), capture.or(Some(m.log_time)), "{}", m.topic),
            }
        }
        assert!(recording.messages.iter().filter(|m| m.topic == "/source/mocap").all(|m| m.log_time < 9_000_000));
        assert_eq!(recording.metadata["mpf.logger"]["log_time"], "capture");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn rejects_unknown_compression_at_validation() {
        let value: toml::Value = toml::from_str("compression = \"brotli\"").unwrap();
        let issue = (DESCRIPTOR.validate_config)(&value).unwrap_err();
        assert_eq!(issue.path, vec!["compression".to_string()]);
    }
}

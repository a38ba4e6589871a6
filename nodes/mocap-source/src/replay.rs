//! `backend = "replay"`: the mocap frames (and trial annotations, if any) of a recording.

use crate::schedule::{Schedule, SourceItem};
use anyhow::{anyhow, bail, Context};
use bus_types::{MocapFrame, TopicType, TrialAnnotation};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError};

/// `backend = "replay"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayConfig {
    /// The MCAP recording (relative paths are relative to where `mpf run` was started).
    pub file: PathBuf,
    /// MCAP topic of the mocap frames; default: the first channel with schema
    /// `mpf.MocapFrame.v1`.
    #[serde(default)]
    pub topic: Option<String>,
    /// Replay speed factor (1 = recorded rate, 2 = twice as fast); 0 = as fast as possible.
    #[serde(default = "one")]
    pub speed: f64,
    /// Start again from the beginning (after `start_offset_s`) when the recording ends.
    #[serde(default, rename = "loop")]
    pub loop_playback: bool,
    /// Seconds of the recording to skip at the start.
    #[serde(default)]
    pub start_offset_s: f64,
    /// Stop after this many frames (all loops together).
    #[serde(default)]
    pub max_frames: Option<u64>,
}

fn one() -> f64 {
    1.0
}

/// Items a reader thread may have decoded ahead of the schedule (about 1.5 MB of frames):
/// the read-ahead, all a replay holds of its recording whatever the file's size.
pub const READ_AHEAD: usize = 2048;
/// Items are released once an item this much later (capture time) was read: a trial
/// annotation logged just after the first frames of its trial still goes out before them.
const REORDER_NS: u64 = 1_000_000_000;
/// Below this many queued items, the stream tops the schedule up.
const LOW_WATER: usize = 256;
/// At most this many items moved into the schedule per top-up, so a step stays short.
const TOP_UP: usize = 1024;

/// A recording's items, in capture order (all of them: for tests and benchmarks; the source
/// streams with [`ReplayStream`]).
#[derive(Debug)]
pub struct LoadedRecording {
    pub items: Vec<SourceItem>,
    pub frames: usize,
    pub trials: usize,
    /// Capture span of the items plus one frame period: how far a loop pass moves the clock.
    pub pass_ns: u64,
    /// Set when the file broke off; the items are its intact part.
    pub damage: Option<String>,
}

/// What one pass over a recording held.
#[derive(Debug, Clone, Default)]
pub struct PassSummary {
    pub frames: usize,
    pub trials: usize,
    /// Capture span of the frames plus one frame period: how far a loop pass moves the clock.
    pub pass_ns: u64,
    /// Set when the file broke off; the pass replayed its intact part.
    pub damage: Option<String>,
}

/// Items travel from the reader in batches of this many: one hand-off (and wake-up) per
/// batch, not per frame.
const BATCH: usize = 64;

enum StreamEvent {
    Items(Vec<SourceItem>),
    End(PassSummary),
    Failed(String),
}

/// The mocap frames (and trial annotations) of a recording and of the segments after it,
/// decoded by a reader thread into a bounded queue: the file is mapped and read once per pass,
/// every other channel (the Foxglove views) is skipped without decoding, and the source holds
/// at most [`READ_AHEAD`] items whatever the recording's length.
pub struct ReplayStream {
    path: PathBuf,
    topic: Option<String>,
    start_offset_s: f64,
    events: Receiver<StreamEvent>,
    /// Read but not yet released, in capture order (ties in read order). A deque, not a map:
    /// a recording is almost in order, so nearly every item goes on the back and leaves from
    /// the front, where a tree moved kilobyte items within its nodes on every insert.
    reorder: VecDeque<(u64, SourceItem)>,
    newest_ns: u64,
    /// Set once the current pass's reader has finished.
    ended: Option<PassSummary>,
    /// The first pass's summary (loop passes move the clock by its span).
    first_pass: Option<PassSummary>,
}

impl ReplayStream {
    /// Starts reading `path` (and its later segments), skipping `start_offset_s` of it.
    pub fn open(path: &Path, topic: Option<&str>, start_offset_s: f64) -> anyhow::Result<ReplayStream> {
        // A missing or unreadable file is an error now, not when the first frame is due.
        std::fs::File::open(path).with_context(|| format!("cannot replay {}", path.display()))?;
        let mut stream = ReplayStream {
            path: path.to_path_buf(),
            topic: topic.map(str::to_string),
            start_offset_s,
            events: std::sync::mpsc::sync_channel(1).1,
            reorder: VecDeque::new(),
            newest_ns: 0,
            ended: None,
            first_pass: None,
        };
        stream.start_pass();
        Ok(stream)
    }

    fn start_pass(&mut self) {
        let (send, events) = std::sync::mpsc::sync_channel(READ_AHEAD / BATCH);
        let (path, topic, offset) = (self.path.clone(), self.topic.clone(), self.start_offset_s);
        // Detached: a source that stops mid-pass exits its process, and the reader with it.
        std::thread::Builder::new()
            .name("replay-reader".into())
            .spawn(move || {
                let event = match read_pass(&path, topic.as_deref(), offset, &send) {
                    Ok(summary) => StreamEvent::End(summary),
                    Err(e) => StreamEvent::Failed(format!("{e:#}")),
                };
                let _ = send.send(event);
            })
            .expect("spawning the replay reader thread");
        self.events = events;
        self.ended = None;
        self.newest_ns = 0;
    }

    /// The first pass's summary, once it has been read to its end.
    pub fn summary(&self) -> Option<&PassSummary> {
        self.first_pass.as_ref()
    }

    /// Tops `schedule` up. With `looping`, a pass that ended starts again (once the schedule
    /// has released it all, so the next pass's clock offset applies to it alone). Returns false
    /// when nothing more will come.
    pub fn refill(&mut self, schedule: &mut Schedule, looping: bool) -> anyhow::Result<bool> {
        if schedule.queued() >= LOW_WATER {
            return Ok(true);
        }
        let mut moved = 0;
        while moved < TOP_UP {
            if self.ended.is_some() {
                moved += self.release(schedule, true);
                if !looping {
                    return Ok(false);
                }
                if schedule.queued() > 0 {
                    return Ok(true);
                }
                let pass_ns = self.first_pass.as_ref().map_or(0, |p| p.pass_ns);
                schedule.next_pass(pass_ns);
                self.start_pass();
            }
            // Block when the schedule ran dry (what the reorder buffer holds waits for later
            // reads); otherwise take only what is ready.
            let event = if schedule.queued() == 0 {
                self.events.recv().map_err(|_| anyhow!("the replay reader of {} stopped", self.path.display()))?
            } else {
                match self.events.try_recv() {
                    Ok(event) => event,
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => {
                        bail!("the replay reader of {} stopped", self.path.display())
                    }
                }
            };
            match event {
                StreamEvent::Items(items) => {
                    for item in items {
                        self.newest_ns = self.newest_ns.max(item.capture_ns());
                        self.hold(item);
                    }
                    moved += self.release(schedule, false);
                    if schedule.queued() > 0 && self.reorder.len() > TOP_UP {
                        break;
                    }
                }
                StreamEvent::End(summary) => {
                    if self.first_pass.is_none() {
                        if let Some(damage) = &summary.damage {
                            tracing::error!("{damage}; replayed its {} intact mocap frames", summary.frames);
                        }
                        tracing::info!(file = %self.path.display(), frames = summary.frames, trials = summary.trials, "recording read to its end");
                        self.first_pass = Some(summary.clone());
                    }
                    self.ended = Some(summary);
                }
                StreamEvent::Failed(message) => bail!(message),
            }
        }
        Ok(true)
    }

    /// Holds `item` in capture order, after every item of the same capture time read before it.
    fn hold(&mut self, item: SourceItem) {
        let capture = item.capture_ns();
        if self.reorder.back().is_none_or(|(last, _)| *last <= capture) {
            self.reorder.push_back((capture, item));
        } else {
            let at = self.reorder.partition_point(|(held, _)| *held <= capture);
            self.reorder.insert(at, (capture, item));
        }
    }

    /// Moves into `schedule` what no later read can precede (or everything, at a pass's end).
    fn release(&mut self, schedule: &mut Schedule, all: bool) -> usize {
        let mut moved = 0;
        while let Some((capture, _)) = self.reorder.front() {
            if !all && capture + REORDER_NS > self.newest_ns {
                break;
            }
            let (_, item) = self.reorder.pop_front().expect("a front item");
            schedule.push(std::iter::once(item));
            moved += 1;
        }
        moved
    }
}

/// One pass: every frame and annotation of `path`'s segments into `send`, in file order.
fn read_pass(
    path: &Path,
    topic: Option<&str>,
    start_offset_s: f64,
    send: &SyncSender<StreamEvent>,
) -> anyhow::Result<PassSummary> {
    let mut pass = Pass {
        path,
        offset_ns: (start_offset_s.max(0.0) * 1e9) as u64,
        chosen: topic.map(str::to_string),
        failure: None,
        messages: 0,
        frames: 0,
        trials: 0,
        first_ns: None,
        last_seen_ns: 0,
        first_frame_ns: None,
        last_frame_ns: 0,
        receiver_gone: false,
        batch: Vec::with_capacity(BATCH),
        send,
    };
    let (segments, damage) = recording_io::stream_session(path, |m| pass.take(m))
        .with_context(|| format!("cannot replay {}", path.display()))?;
    if !pass.batch.is_empty() {
        let _ = send.send(StreamEvent::Items(std::mem::take(&mut pass.batch)));
    }
    if let Some(e) = pass.failure.take() {
        return Err(e);
    }
    if segments.len() > 1 {
        tracing::info!(segments = segments.len(), first = %path.display(), "replaying a recording in segments");
    }
    pass.summary(start_offset_s, damage.map(|d| d.to_string()))
}

/// What one pass over a recording has seen so far, and the batch it is filling.
struct Pass<'a> {
    path: &'a Path,
    /// The schema names looked for, once per pass (not once per message).
    offset_ns: u64,
    /// The frames' channel: the one named, or the first with the frame schema.
    chosen: Option<String>,
    failure: Option<anyhow::Error>,
    messages: usize,
    frames: usize,
    trials: usize,
    first_ns: Option<u64>,
    last_seen_ns: u64,
    first_frame_ns: Option<u64>,
    last_frame_ns: u64,
    receiver_gone: bool,
    batch: Vec<SourceItem>,
    send: &'a SyncSender<StreamEvent>,
}

impl Pass<'_> {
    /// One message of the recording: a frame or an annotation is decoded, counted and batched
    /// (past the start offset); views and other channels are passed over.
    fn take(&mut self, m: recording_io::MessageRef<'_>) {
        self.messages += 1;
        if self.failure.is_some() || self.receiver_gone {
            return;
        }
        let ty = recording_io::topic_type_of(&m);
        if self.chosen.is_none() && ty == Some(TopicType::MocapFrame) {
            self.chosen = Some(m.topic.to_string());
        }
        let is_frames = self.chosen.as_deref() == Some(m.topic);
        if !is_frames && ty != Some(TopicType::TrialAnnotation) {
            return; // views and other channels: not decoded
        }
        let item = match self.decode(&m, is_frames) {
            Ok(item) => item,
            Err(e) => {
                self.failure = Some(e);
                return;
            }
        };
        let capture = item.capture_ns();
        let first = *self.first_ns.get_or_insert(capture);
        self.last_seen_ns = self.last_seen_ns.max(capture);
        if capture < first + self.offset_ns {
            return;
        }
        match item {
            SourceItem::Frame(_) => {
                self.frames += 1;
                self.first_frame_ns = Some(self.first_frame_ns.map_or(capture, |f| f.min(capture)));
                self.last_frame_ns = self.last_frame_ns.max(capture);
            }
            SourceItem::Trial(_) => self.trials += 1,
        }
        self.batch.push(item);
        if self.batch.len() == BATCH {
            let full = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
            self.receiver_gone = self.send.send(StreamEvent::Items(full)).is_err();
        }
    }

    fn decode(&self, m: &recording_io::MessageRef<'_>, is_frames: bool) -> anyhow::Result<SourceItem> {
        let (path, index) = (self.path.display(), self.messages - 1);
        if !is_frames {
            let trial = recording_io::decode_as::<TrialAnnotation>(m.message_encoding, m.data)
                .with_context(|| format!("{path}: message {index} on `{}` is not a trial annotation", m.topic))?;
            return Ok(SourceItem::Trial(trial));
        }
        if recording_io::topic_type_of(m) != Some(TopicType::MocapFrame) {
            let expected = TopicType::MocapFrame.type_name();
            bail!("{path}: channel `{}` has schema `{}`, expected {expected}", m.topic, m.schema_name);
        }
        let frame = recording_io::decode_as::<MocapFrame>(m.message_encoding, m.data)
            .with_context(|| format!("{path}: message {index} on `{}` is not a mocap frame", m.topic))?;
        Ok(SourceItem::Frame(frame))
    }

    /// The pass's counts and span, or why the recording cannot be replayed.
    fn summary(&self, start_offset_s: f64, damage: Option<String>) -> anyhow::Result<PassSummary> {
        let path = self.path.display();
        if self.messages == 0 {
            bail!(
                "{path} holds no messages (an empty recording{}); replay a recording with mocap frames",
                if damage.is_some() { ", damaged before its first message" } else { "" }
            );
        }
        let Some(chosen) = &self.chosen else {
            let frame_schema = TopicType::MocapFrame.type_name();
            bail!("{path} has no channel with schema {frame_schema}; record mocap frames first, or name the channel with `topic`");
        };
        if self.frames == 0 {
            if let Some(first) = self.first_ns.filter(|_| self.offset_ns > 0) {
                let recorded_s = (self.last_seen_ns - first) as f64 / 1e9;
                bail!("{path}: start_offset_s = {start_offset_s} is past the end of the recording ({recorded_s:.1} s long)");
            }
            bail!("{path}: channel `{chosen}` holds no mocap frames");
        }
        let span = self.first_frame_ns.map_or(0, |f| self.last_frame_ns - f);
        let period = if self.frames > 1 { span / (self.frames as u64 - 1) } else { 0 };
        Ok(PassSummary { frames: self.frames, trials: self.trials, pass_ns: span + period, damage })
    }
}

/// Every item of one pass of `path`, in capture order (the stream drained; for tests and
/// benchmarks: a source never holds a whole recording).
pub fn load_recording(path: &Path, topic: Option<&str>, start_offset_s: f64) -> anyhow::Result<LoadedRecording> {
    let mut stream = ReplayStream::open(path, topic, start_offset_s)?;
    let mut schedule = Schedule::new(crate::schedule::Pacing::AsFastAsPossible);
    let mut items = Vec::new();
    loop {
        let more = stream.refill(&mut schedule, false)?;
        while schedule.skip_front_into(&mut items) {}
        if !more {
            break;
        }
    }
    let summary = stream.summary().cloned().unwrap_or_default();
    Ok(LoadedRecording {
        items,
        frames: summary.frames,
        trials: summary.trials,
        pass_ns: summary.pass_ns,
        damage: summary.damage,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{BusJson, TraceHeader};

    /// `n` frames at 240 Hz with a trial annotation every 1000 frames, logged just after its
    /// trial's first frame (as a logger draining two ports may).
    fn write_long_recording(path: &Path, n: u64) {
        let mut writer = recording_io::RecordingWriter::create(path, Default::default()).unwrap();
        let period = 1_000_000_000 / 240;
        for i in 0..n {
            let capture = 1_000_000_000 + i * period;
            let frame = MocapFrame { trace: TraceHeader::new(i, capture), frame_number: i, ..Default::default() };
            writer.write_sample("source.mocap", TopicType::MocapFrame, &frame.to_json(), capture).unwrap();
            if i % 1000 == 1 {
                let trial = TrialAnnotation { rest_start_ns: capture - period, ..Default::default() };
                writer.write_sample("source.trials", TopicType::TrialAnnotation, &trial.to_json(), capture).unwrap();
            }
        }
        writer.finish().unwrap();
    }

    #[test]
    fn a_recording_far_larger_than_the_read_ahead_streams_in_order_with_flat_memory() {
        let path = std::env::temp_dir().join(format!("mpf-stream-{}.mcap", std::process::id()));
        let n = 40_000u64;
        write_long_recording(&path, n);
        let before = recording_io::resident_kb().unwrap();
        let mut stream = ReplayStream::open(&path, None, 0.0).unwrap();
        let mut schedule = Schedule::new(crate::schedule::Pacing::AsFastAsPossible);
        let (mut frames, mut trials, mut last_capture, mut peak) = (0u64, 0u64, 0u64, before);
        let mut drained = Vec::new();
        loop {
            let more = stream.refill(&mut schedule, false).unwrap();
            while schedule.skip_front_into(&mut drained) {}
            for item in drained.drain(..) {
                assert!(item.capture_ns() >= last_capture, "released in capture order");
                last_capture = item.capture_ns();
                match item {
                    SourceItem::Frame(f) => {
                        assert_eq!(f.frame_number, frames);
                        frames += 1;
                    }
                    SourceItem::Trial(_) => trials += 1,
                }
            }
            peak = peak.max(recording_io::resident_kb().unwrap());
            if !more {
                break;
            }
        }
        assert_eq!((frames, trials), (n, 40));
        // Holding every frame would take n * size_of::<MocapFrame>() (about 40 MB); the stream
        // holds its read-ahead.
        let held_mb = (peak - before) as f64 / 1024.0;
        let all_mb = (n as usize * std::mem::size_of::<MocapFrame>()) as f64 / (1 << 20) as f64;
        assert!(held_mb < all_mb / 3.0, "resident grew {held_mb:.1} MB; all frames are {all_mb:.1} MB");
        let summary = stream.summary().unwrap();
        assert_eq!(summary.frames, n as usize);
        assert_eq!(summary.pass_ns, n * (1_000_000_000 / 240));
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn a_loop_pass_continues_the_clock() {
        let path = std::env::temp_dir().join(format!("mpf-stream-loop-{}.mcap", std::process::id()));
        write_long_recording(&path, 300);
        let mut stream = ReplayStream::open(&path, None, 0.0).unwrap();
        let mut schedule = Schedule::new(crate::schedule::Pacing::AsFastAsPossible);
        let mut captures = Vec::new();
        while captures.len() < 600 {
            assert!(stream.refill(&mut schedule, true).unwrap());
            if let Some(SourceItem::Frame(f)) = schedule.release_next(0) {
                captures.push(f.trace.capture_ns);
            }
        }
        let period = 1_000_000_000 / 240;
        assert!(captures.windows(2).all(|w| w[1] - w[0] == period), "one clock across the loop");
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn an_empty_recording_says_it_is_empty() {
        let path = std::env::temp_dir().join(format!("mpf-empty-{}.mcap", std::process::id()));
        recording_io::RecordingWriter::create(&path, Default::default()).unwrap().finish().unwrap();
        let error = super::load_recording(&path, None, 0.0).unwrap_err().to_string();
        assert!(error.contains("holds no messages (an empty recording)"), "{error}");
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn an_offset_past_the_end_is_an_error_that_says_how_long_the_recording_is() {
        let small = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recordings/small.mcap");
        let error = super::load_recording(&small, None, 1e6).unwrap_err().to_string();
        assert!(error.contains("past the end of the recording") && error.contains(" s long"), "{error}");
    }
}

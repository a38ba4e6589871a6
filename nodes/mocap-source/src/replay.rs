//! Replay of recorded mocap frames on one capture-time clock.

use anyhow::{bail, Context};
use bus_types::{BusJson, MocapFrame, TraceHeader};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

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

/// The recording's mocap frames and a note on damage, if the file broke off.
pub fn load_frames(path: &Path, topic: Option<&str>) -> anyhow::Result<(Vec<MocapFrame>, Option<String>)> {
    let recording = recording_io::read_recording(path, |_| true)
        .with_context(|| format!("cannot replay {}", path.display()))?;
    let schema = bus_types::TopicType::MocapFrame.type_name();
    let chosen_topic = match topic {
        Some(t) => t.to_string(),
        None => match recording.messages.iter().find(|m| m.schema_name == schema) {
            Some(m) => m.topic.clone(),
            None => bail!("{} has no channel with schema {schema}; record mocap frames first, or name the channel with `topic`", path.display()),
        },
    };
    let mut frames = Vec::new();
    for (index, message) in recording.messages.iter().enumerate().filter(|(_, m)| m.topic == chosen_topic) {
        if message.schema_name != schema {
            bail!("{}: channel `{chosen_topic}` has schema `{}`, expected {schema}", path.display(), message.schema_name);
        }
        let json = message.json().with_context(|| format!("{}: message {index} on `{chosen_topic}` is not JSON", path.display()))?;
        let frame = MocapFrame::from_json(&json)
            .with_context(|| format!("{}: message {index} on `{chosen_topic}` is not a mocap frame", path.display()))?;
        frames.push(frame);
    }
    if frames.is_empty() {
        bail!("{}: channel `{chosen_topic}` holds no mocap frames", path.display());
    }
    Ok((frames, recording.damage.map(|d| d.to_string())))
}

/// When each frame is due, for a replay started at some host time.
#[derive(Debug)]
pub struct ReplaySchedule {
    frames: Vec<MocapFrame>,
    /// First frame index after the start offset.
    first: usize,
    speed: f64,
    loop_playback: bool,
    max_frames: Option<u64>,
    /// Host time at which the current pass's first frame is due.
    pass_start_ns: u64,
    next: usize,
    released: u64,
    started: bool,
}

/// Frames released per call when replaying as fast as possible, so shutdown stays responsive.
const FAST_BATCH: usize = 64;

impl ReplaySchedule {
    pub fn new(frames: Vec<MocapFrame>, config: &ReplayConfig) -> Self {
        let t0 = frames.first().map(|f| f.trace.capture_ns).unwrap_or(0);
        let offset_ns = (config.start_offset_s.max(0.0) * 1e9) as u64;
        let first = frames.iter().position(|f| f.trace.capture_ns >= t0 + offset_ns).unwrap_or(frames.len());
        Self {
            frames,
            first,
            speed: config.speed.max(0.0),
            loop_playback: config.loop_playback,
            max_frames: config.max_frames,
            pass_start_ns: 0,
            next: first,
            released: 0,
            started: false,
        }
    }

    /// Frames that will be replayed in one pass.
    pub fn frames_per_pass(&self) -> usize {
        self.frames.len() - self.first
    }

    fn offset_ns(&self, index: usize) -> u64 {
        let dt = self.frames[index].trace.capture_ns.saturating_sub(self.frames[self.first].trace.capture_ns);
        (dt as f64 / self.speed) as u64
    }

    fn finished(&self) -> bool {
        self.max_frames.is_some_and(|m| self.released >= m) || self.first >= self.frames.len()
            || (self.next >= self.frames.len() && !self.loop_playback)
    }

    /// Every frame due at `now_ns`, re-stamped: `origin_seq` counts released frames across
    /// loops, `capture_ns` is the host time the frame was due (the live time it stands for),
    /// `frame_number` is kept from the recording.
    pub fn due(&mut self, now_ns: u64) -> Vec<MocapFrame> {
        if !self.started {
            self.started = true;
            self.pass_start_ns = now_ns;
        }
        let mut out = Vec::new();
        while !self.finished() {
            if self.next >= self.frames.len() {
                // Loop: the next pass starts one mean frame period after this one ended.
                let pass = self.offset_ns(self.frames.len() - 1);
                let period = if self.frames_per_pass() > 1 { pass / (self.frames_per_pass() as u64 - 1) } else { 0 };
                self.pass_start_ns += pass + period;
                self.next = self.first;
            }
            let due_ns = if self.speed == 0.0 { now_ns } else { self.pass_start_ns + self.offset_ns(self.next) };
            if due_ns > now_ns || (self.speed == 0.0 && out.len() >= FAST_BATCH) {
                break;
            }
            let mut frame = self.frames[self.next];
            frame.trace = TraceHeader::new(self.released, due_ns);
            out.push(frame);
            self.released += 1;
            self.next += 1;
        }
        out
    }

    /// How long until the next frame is due; `None` once the replay is over.
    pub fn next_due_in(&self, now_ns: u64) -> Option<Duration> {
        if self.finished() {
            return None;
        }
        if self.speed == 0.0 || self.next >= self.frames.len() {
            return Some(Duration::ZERO);
        }
        let due_ns = self.pass_start_ns + self.offset_ns(self.next);
        Some(Duration::from_nanos(due_ns.saturating_sub(now_ns)))
    }

    /// Frames released so far.
    pub fn released(&self) -> u64 {
        self.released
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(n: u64, period_ns: u64) -> Vec<MocapFrame> {
        (0..n).map(|i| MocapFrame { trace: TraceHeader::new(i, 1_000_000 + i * period_ns), frame_number: 100 + i, ..Default::default() }).collect()
    }

    fn config(speed: f64) -> ReplayConfig {
        ReplayConfig { file: "x".into(), topic: None, speed, loop_playback: false, start_offset_s: 0.0, max_frames: None }
    }

    #[test]
    fn releases_on_the_recorded_clock_scaled_by_speed() {
        let mut schedule = ReplaySchedule::new(frames(10, 4_000_000), &config(2.0));
        let start = 5_000_000_000;
        assert_eq!(schedule.due(start).len(), 1);
        // At 2x, frames 4 ms apart are due every 2 ms.
        assert_eq!(schedule.next_due_in(start), Some(Duration::from_millis(2)));
        let batch = schedule.due(start + 7_000_000);
        assert_eq!(batch.iter().map(|f| f.trace.origin_seq).collect::<Vec<_>>(), vec![1, 2, 3]);
        assert_eq!(batch[2].trace.capture_ns, start + 6_000_000);
        assert_eq!(batch[2].frame_number, 103);
        let rest = schedule.due(start + 1_000_000_000);
        assert_eq!(rest.len(), 6);
        assert_eq!(schedule.next_due_in(start + 1_000_000_000), None);
    }

    #[test]
    fn loops_with_continuous_sequence_and_offset() {
        let mut cfg = config(1.0);
        cfg.loop_playback = true;
        cfg.start_offset_s = 0.008; // skip the first two frames (4 ms apart)
        cfg.max_frames = Some(20);
        let mut schedule = ReplaySchedule::new(frames(10, 4_000_000), &cfg);
        assert_eq!(schedule.frames_per_pass(), 8);
        let out = schedule.due(0).into_iter().chain(schedule.due(10_000_000_000)).collect::<Vec<_>>();
        assert_eq!(out.len(), 20);
        assert_eq!(out[0].frame_number, 102);
        assert_eq!(out[8].frame_number, 102);
        assert!(out.windows(2).all(|w| w[1].trace.origin_seq == w[0].trace.origin_seq + 1));
        assert!(out.windows(2).all(|w| w[1].trace.capture_ns > w[0].trace.capture_ns));
        assert_eq!(schedule.next_due_in(10_000_000_000), None);
    }

    #[test]
    fn as_fast_as_possible_batches() {
        let mut schedule = ReplaySchedule::new(frames(100, 4_000_000), &config(0.0));
        assert_eq!(schedule.due(0).len(), FAST_BATCH);
        assert_eq!(schedule.next_due_in(0), Some(Duration::ZERO));
        assert_eq!(schedule.due(0).len(), 100 - FAST_BATCH);
        assert_eq!(schedule.next_due_in(0), None);
    }
}

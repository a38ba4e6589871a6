//! `backend = "replay"`: the mocap frames (and trial annotations, if any) of a recording.

use crate::schedule::SourceItem;
use anyhow::{bail, Context};
use bus_types::{BusJson, MocapFrame, TopicType, TrialAnnotation};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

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

/// A recording's items, in capture order.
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

/// Loads the mocap frames (and trial annotations) of `path` (and of the segments after it),
/// skipping `start_offset_s`.
pub fn load_recording(path: &Path, topic: Option<&str>, start_offset_s: f64) -> anyhow::Result<LoadedRecording> {
    // Every segment of it, when a logger rolled over or restarted while recording it.
    let recording =
        recording_io::read_session(path, |_| true).with_context(|| format!("cannot replay {}", path.display()))?;
    if recording.segments.len() > 1 {
        tracing::info!(segments = recording.segments.len(), first = %path.display(), "replaying a recording in segments");
    }
    let frame_schema = TopicType::MocapFrame.type_name();
    let trial_schema = TopicType::TrialAnnotation.type_name();
    if recording.messages.is_empty() {
        bail!(
            "{} holds no messages (an empty recording{}); replay a recording with mocap frames",
            path.display(),
            if recording.damage.is_some() { ", damaged before its first message" } else { "" }
        );
    }
    let chosen_topic = match topic {
        Some(t) => t.to_string(),
        None => match recording.messages.iter().find(|m| m.schema_name == frame_schema) {
            Some(m) => m.topic.clone(),
            None => bail!("{} has no channel with schema {frame_schema}; record mocap frames first, or name the channel with `topic`", path.display()),
        },
    };
    let mut items = Vec::new();
    let (mut frames, mut trials) = (0, 0);
    for (index, message) in recording.messages.iter().enumerate() {
        let is_frames = message.topic == chosen_topic;
        if !is_frames && message.schema_name != trial_schema {
            continue;
        }
        let json = message
            .json()
            .with_context(|| format!("{}: message {index} on `{}` is not JSON", path.display(), message.topic))?;
        if is_frames {
            if message.schema_name != frame_schema {
                bail!(
                    "{}: channel `{chosen_topic}` has schema `{}`, expected {frame_schema}",
                    path.display(),
                    message.schema_name
                );
            }
            let frame = MocapFrame::from_json(&json).with_context(|| {
                format!("{}: message {index} on `{chosen_topic}` is not a mocap frame", path.display())
            })?;
            items.push(SourceItem::Frame(frame));
            frames += 1;
        } else {
            let trial = TrialAnnotation::from_json(&json).with_context(|| {
                format!("{}: message {index} on `{}` is not a trial annotation", path.display(), message.topic)
            })?;
            items.push(SourceItem::Trial(trial));
            trials += 1;
        }
    }
    if frames == 0 {
        bail!("{}: channel `{chosen_topic}` holds no mocap frames", path.display());
    }
    items.sort_by_key(SourceItem::capture_ns);
    let first = items[0].capture_ns();
    let offset_ns = (start_offset_s.max(0.0) * 1e9) as u64;
    let recorded_s = items.last().map(|l| (l.capture_ns() - first) as f64 / 1e9).unwrap_or(0.0);
    items.retain(|i| i.capture_ns() >= first + offset_ns);
    if !items.iter().any(|i| matches!(i, SourceItem::Frame(_))) {
        bail!(
            "{}: start_offset_s = {start_offset_s} is past the end of the recording ({recorded_s:.1} s long)",
            path.display()
        );
    }
    let captures: Vec<u64> = items
        .iter()
        .filter_map(|i| if let SourceItem::Frame(f) = i { Some(f.trace.capture_ns) } else { None })
        .collect();
    let span = captures.last().zip(captures.first()).map(|(l, f)| l - f).unwrap_or(0);
    let period = if captures.len() > 1 { span / (captures.len() as u64 - 1) } else { 0 };
    Ok(LoadedRecording {
        frames: captures.len(),
        trials,
        items,
        pass_ns: span + period,
        damage: recording.damage.map(|d| d.to_string()),
    })
}

#[cfg(test)]
mod tests {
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

//! `lsl-inlet`: other LSL streams recorded beside the run, on one clock with the mocap.
//!
//! Every stream the resolver finds (all, or those matching `query`, an LSL XPath predicate such
//! as `type='EMG'`) is recorded to its own MCAP channel `/lsl/<stream name>`, one message per
//! sample: `lsl_time` (the outlet's timestamp mapped onto this host's LSL clock with LSL's time
//! correction), `remote_time` (the outlet's own timestamp), `time_ns` (the same instant on mpf's
//! clock) and `values`. The stream's full description is a metadata record `lsl:<topic>`; the
//! clock mapping (mpf minus LSL, and each stream's time correction) is the `/lsl/clock`
//! channel, written when measured. A stream that vanishes is reported and the others go on; one
//! that comes back in another format is recorded under a new topic; a flood is read at most
//! `max_chunk` samples per stream per wake, so it cannot starve the rest.

use crate::clock::ClockMap;
pub use crate::kinds::{InletConfig, INLET_DESCRIPTOR};
use lsl::Pullable;
use node_kit::now_ns;
use recording_io::{RecordingWriter, WriterOptions};

use serde_json::json;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The schema name of a recorded LSL sample's channel: recording-io owns the format, as it
/// reads it back (`read_sample_tables`).
pub use recording_io::LSL_SAMPLE_SCHEMA as SAMPLE_SCHEMA;

fn sample_schema() -> Vec<u8> {
    let schema = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": SAMPLE_SCHEMA,
        "type": "object",
        "required": ["lsl_time", "remote_time", "time_ns", "values"],
        "properties": {
            "lsl_time": {"type": "number", "description": "s, this host's LSL clock (time-corrected)"},
            "remote_time": {"type": "number", "description": "s, the outlet's own timestamp"},
            "time_ns": {"type": "integer", "description": "the same instant on mpf's clock"},
            "values": {"type": "array", "items": {"type": ["number", "string", "null"]}}
        }
    });
    serde_json::to_vec(&schema).expect("schemas serialise")
}

/// One stream being recorded.
struct Recorded {
    name: String,
    topic: String,
    inlet: lsl::StreamInlet,
    text: bool,
    correction_s: f64,
    samples: u64,
    behind_warned: bool,
}

/// What a stream's format is, to tell a restarted device from one that changed.
#[derive(Debug, Clone, PartialEq)]
struct Shape {
    format: String,
    channels: i32,
}

/// The recorder: resolves streams, reads them, writes them.
pub struct InletRecorder {
    config: InletConfig,
    writer: RecordingWriter,
    resolver: lsl::ContinuousResolver,
    streams: Vec<Recorded>,
    known: BTreeSet<String>,
    topics: BTreeMap<String, Shape>,
    clock: ClockMap,
    last_resolve: Option<Instant>,
    last_clock: Instant,
    last_flush: Instant,
    schema: Vec<u8>,
    lost: u64,
    /// Samples of the streams lost so far, by topic (the live ones count in `streams`).
    lost_samples: BTreeMap<String, u64>,
}

impl InletRecorder {
    /// Creates the file and starts resolving.
    pub fn create(config: InletConfig, path: &Path, metadata: BTreeMap<String, String>) -> anyhow::Result<Self> {
        if path.exists() {
            anyhow::bail!("{} exists: give the lsl-inlet another `file` (it never overwrites)", path.display());
        }
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
        }
        let options = WriterOptions { foxglove_views: false, ..WriterOptions::default() };
        let mut writer = RecordingWriter::create(path, options)?;
        writer.write_metadata("mpf.run", metadata)?;
        let forget_after = (config.resolve_every_s * 5.0).max(5.0);
        let resolver = if config.query.is_empty() {
            lsl::ContinuousResolver::new(forget_after)
        } else {
            lsl::ContinuousResolver::new_with_pred(&config.query, forget_after)
        }
        .map_err(|e| anyhow::anyhow!("liblsl: cannot start resolving `{}`: {e:?}", config.query))?;
        Ok(Self {
            config,
            writer,
            resolver,
            streams: Vec::new(),
            known: BTreeSet::new(),
            topics: BTreeMap::new(),
            clock: ClockMap::measure(),
            last_resolve: None,
            last_clock: Instant::now(),
            last_flush: Instant::now(),
            schema: sample_schema(),
            lost: 0,
            lost_samples: BTreeMap::new(),
        })
    }

    /// One wake: new streams, new samples, the clock, the flush. Never fails for what a stream
    /// does; only for the file.
    pub fn step(&mut self) -> anyhow::Result<()> {
        if self.last_resolve.is_none_or(|t| t.elapsed().as_secs_f64() >= self.config.resolve_every_s) {
            self.resolve()?;
            self.last_resolve = Some(Instant::now());
        }
        if self.last_clock.elapsed().as_secs_f64() >= self.config.clock_every_s {
            self.measure_clock()?;
        }
        let mut index = 0;
        while index < self.streams.len() {
            match self.read(index) {
                Ok(()) => index += 1,
                Err(e) => {
                    let gone = self.streams.remove(index);
                    // Its uid stays known: a restarted outlet has a new one and is picked up anew.
                    tracing::warn!(stream = %gone.name, topic = %gone.topic, samples = gone.samples, error = %e, "an LSL stream was lost; the others go on (it is recorded again if its outlet comes back)");
                    self.lost += 1;
                    *self.lost_samples.entry(gone.topic).or_default() += gone.samples;
                }
            }
        }
        if self.last_flush.elapsed() >= Duration::from_millis(self.config.flush_interval_ms) {
            self.writer.flush()?;
            self.last_flush = Instant::now();
        }
        Ok(())
    }

    /// Samples recorded so far, by topic (streams since lost included).
    pub fn counts(&self) -> BTreeMap<String, u64> {
        let mut counts = self.lost_samples.clone();
        for s in &self.streams {
            *counts.entry(s.topic.clone()).or_default() += s.samples;
        }
        counts
    }

    /// Reads what is left and closes the file, with a summary record.
    pub fn finish(mut self) -> anyhow::Result<PathBuf> {
        for index in 0..self.streams.len() {
            let _ = self.read(index);
        }
        let mut summary: BTreeMap<String, String> =
            self.counts().into_iter().map(|(topic, n)| (format!("samples:{topic}"), n.to_string())).collect();
        summary.insert("streams_lost".into(), self.lost.to_string());
        self.writer.write_metadata("lsl.summary", summary)?;
        let path = self.writer.path().to_path_buf();
        self.writer.finish()?;
        Ok(path)
    }

    fn resolve(&mut self) -> anyhow::Result<()> {
        let found = match self.resolver.results() {
            Ok(found) => found,
            Err(e) => {
                tracing::warn!(error = ?e, "liblsl: resolving failed; trying again");
                return Ok(());
            }
        };
        for info in found {
            let uid = info.uid();
            if self.known.contains(&uid)
                || (!self.config.include_own && info.source_id().starts_with(crate::OWN_SOURCE_PREFIX))
            {
                continue;
            }
            self.known.insert(uid.clone());
            if let Err(e) = self.open(&info, uid) {
                tracing::warn!(stream = %info.stream_name(), error = %e, "cannot record an LSL stream");
            }
        }
        Ok(())
    }

    fn open(&mut self, info: &lsl::StreamInfo, uid: String) -> anyhow::Result<()> {
        // No silent recovery: a vanished outlet is an error the recorder reports.
        let inlet = lsl::StreamInlet::new(info, self.config.max_buffer_s as i32, 0, false)
            .map_err(|e| anyhow::anyhow!("liblsl: cannot open an inlet: {e:?}"))?;
        let full = inlet.info(2.0).map_err(|e| anyhow::anyhow!("liblsl: no stream description: {e:?}"))?;
        inlet.open_stream(2.0).map_err(|e| anyhow::anyhow!("liblsl: cannot open the stream: {e:?}"))?;
        let correction_s = inlet.time_correction(2.0).unwrap_or(0.0);
        let shape = Shape { format: format!("{:?}", full.channel_format()), channels: full.channel_count() };
        let topic = self.topic_for(&full.stream_name(), &shape);
        let metadata = BTreeMap::from([
            ("name".to_string(), full.stream_name()),
            ("type".to_string(), full.stream_type()),
            ("channel_count".to_string(), full.channel_count().to_string()),
            ("nominal_srate".to_string(), full.nominal_srate().to_string()),
            ("channel_format".to_string(), shape.format.clone()),
            ("source_id".to_string(), full.source_id()),
            ("hostname".to_string(), full.hostname()),
            ("uid".to_string(), uid.clone()),
            ("created_at".to_string(), full.created_at().to_string()),
            ("xml".to_string(), full.to_xml().unwrap_or_default()),
        ]);
        self.writer.write_metadata(&format!("lsl:{topic}"), metadata)?;
        tracing::info!(stream = %full.stream_name(), topic = %topic, channels = shape.channels, format = %shape.format, rate = full.nominal_srate(), "recording an LSL stream");
        let text = full.channel_format() == lsl::ChannelFormat::String;
        self.streams.push(Recorded {
            name: full.stream_name(),
            topic,
            inlet,
            text,
            correction_s,
            samples: 0,
            behind_warned: false,
        });
        self.write_clock()?;
        Ok(())
    }

    /// `/lsl/<name>`, or `/lsl/<name>~2` ... when that topic holds a stream of another shape.
    fn topic_for(&mut self, name: &str, shape: &Shape) -> String {
        let base = format!("/lsl/{}", topic_name(name));
        for n in 1.. {
            let topic = if n == 1 { base.clone() } else { format!("{base}~{n}") };
            match self.topics.get(&topic) {
                None => {
                    self.topics.insert(topic.clone(), shape.clone());
                    return topic;
                }
                Some(existing) if existing == shape => return topic,
                Some(existing) => {
                    if n == 1 {
                        tracing::warn!(stream = name, was = ?existing, now = ?shape, "an LSL stream came back in another format: recorded under a new topic");
                    }
                }
            }
        }
        unreachable!("an unbounded search ends")
    }

    fn read(&mut self, index: usize) -> Result<(), lsl::Error> {
        let max_chunk = self.config.max_chunk;
        for _ in 0..max_chunk {
            let stream = &self.streams[index];
            let (values, remote) = if stream.text {
                let (v, t): (Vec<String>, f64) = stream.inlet.pull_sample(0.0)?;
                (json!(v), t)
            } else {
                let (v, t): (Vec<f64>, f64) = stream.inlet.pull_sample(0.0)?;
                (json!(v), t)
            };
            if remote == 0.0 {
                return Ok(());
            }
            self.write_sample(index, values, remote).map_err(|e| {
                tracing::error!(error = %e, "cannot write an LSL sample");
                lsl::Error::Internal
            })?;
        }
        let stream = &mut self.streams[index];
        if !stream.behind_warned {
            stream.behind_warned = true;
            tracing::warn!(stream = %stream.name, max_chunk, "an LSL stream sends faster than it is read: it is read max_chunk samples a wake, and LSL drops what its buffer cannot hold");
        }
        Ok(())
    }

    fn write_sample(&mut self, index: usize, values: serde_json::Value, remote: f64) -> anyhow::Result<()> {
        let stream = &mut self.streams[index];
        let lsl_time = remote + stream.correction_s;
        let time_ns = self.clock.mpf_ns(lsl_time);
        let message = json!({"lsl_time": lsl_time, "remote_time": remote, "time_ns": time_ns, "values": values});
        let sequence = stream.samples;
        stream.samples += 1;
        let topic = stream.topic.clone();
        self.writer.write_json(&topic, SAMPLE_SCHEMA, &self.schema, &message, sequence, now_ns(), time_ns)?;
        Ok(())
    }

    fn measure_clock(&mut self) -> anyhow::Result<()> {
        self.clock = ClockMap::measure();
        self.last_clock = Instant::now();
        for stream in &mut self.streams {
            // Cached by liblsl between its own periodic measurements: this does not block.
            if let Ok(c) = stream.inlet.time_correction(0.1) {
                stream.correction_s = c;
            }
        }
        self.write_clock()
    }

    fn write_clock(&mut self) -> anyhow::Result<()> {
        let corrections: BTreeMap<&str, f64> =
            self.streams.iter().map(|s| (s.topic.as_str(), s.correction_s)).collect();
        let message = json!({
            "mpf_minus_lsl_ns": self.clock.mpf_minus_lsl_ns,
            "uncertainty_ns": self.clock.uncertainty_ns,
            "measured_ns": self.clock.measured_ns,
            "time_correction_s": corrections,
        });
        let schema = br#"{"title":"mpf.LslClock.v1","type":"object","description":"mpf_ns = lsl_s * 1e9 + mpf_minus_lsl_ns; a stream's lsl_time = remote_time + its time_correction_s"}"#;
        let at = self.clock.measured_ns;
        self.writer.write_json("/lsl/clock", "mpf.LslClock.v1", schema, &message, 0, now_ns(), at)?;
        Ok(())
    }
}

/// A stream name as one MCAP topic segment: letters, digits, `-` and `_` kept, others `_`.
pub fn topic_name(name: &str) -> String {
    let cleaned: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect();
    if cleaned.is_empty() {
        "unnamed".into()
    } else {
        cleaned
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stream_names_become_one_topic_segment() {
        assert_eq!(topic_name("EMG"), "EMG");
        assert_eq!(topic_name("Delsys Trigno/EMG 1"), "Delsys_Trigno_EMG_1");
        assert_eq!(topic_name(""), "unnamed");
    }

    #[test]
    fn a_config_out_of_range_is_refused_by_name() {
        let text = "max_chunk = 0";
        let value: toml::Value = toml::from_str(text).unwrap();
        let issue = (INLET_DESCRIPTOR.validate_config)(&value).unwrap_err();
        assert_eq!(issue.path, vec!["max_chunk".to_string()], "{issue:?}");
    }
}

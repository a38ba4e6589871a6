//! Every mpf channel of a recording as a table of raw samples: the `#[repr(C)]` bytes of each
//! sample, one after another, with the layout that names their fields
//! ([`bus_types::layout`]). A reader maps them as it likes (NumPy's structured arrays do, with
//! no copy per field), so no one writes a second decoder of our channels.

use crate::{segment_chain, stream_messages, ReadError};
use bus_types::layout::RecordLayout;
use bus_types::{BusSample, TopicType, TopicTypeVisitor};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One channel's samples.
#[derive(Debug)]
pub struct SampleTable {
    pub topic_type: TopicType,
    /// Each sample's bytes, `layout.size` apiece, in recording order.
    pub bytes: Vec<u8>,
    /// When each sample was recorded (the message's `log_time`, ns).
    pub log_time: Vec<u64>,
    pub layout: RecordLayout,
}

impl SampleTable {
    /// How many samples it holds.
    pub fn rows(&self) -> usize {
        self.log_time.len()
    }
}

/// One recorded Lab Streaming Layer stream (an lsl-inlet's `mpf.LslSample.v1` channel).
#[derive(Debug, Default)]
pub struct LslTable {
    /// Each sample's time on the recording host's LSL clock (s, time-corrected).
    pub lsl_time: Vec<f64>,
    /// The outlet's own timestamp (s).
    pub remote_time: Vec<f64>,
    /// The same instant on mpf's clock (ns).
    pub time_ns: Vec<u64>,
    /// Channels per sample.
    pub channels: usize,
    /// Numeric samples, row after row (NaN for a null).
    pub values: Vec<f64>,
    /// String samples (marker streams), row after row.
    pub text: Vec<String>,
}

/// The schema of a recorded LSL sample (written by the lsl-inlet node).
pub const LSL_SAMPLE_SCHEMA: &str = "mpf.LslSample.v1";

#[derive(serde::Deserialize)]
struct LslSample {
    lsl_time: f64,
    remote_time: f64,
    time_ns: u64,
    values: Vec<LslValue>,
}

#[derive(serde::Deserialize)]
#[serde(untagged)]
enum LslValue {
    Number(Option<f64>),
    Text(String),
}

impl LslTable {
    fn push(&mut self, data: &[u8]) -> Result<(), String> {
        let sample: LslSample = serde_json::from_slice(data).map_err(|e| e.to_string())?;
        if self.time_ns.is_empty() {
            self.channels = sample.values.len();
        } else if sample.values.len() != self.channels {
            return Err(format!("{} values where the stream has {} channels", sample.values.len(), self.channels));
        }
        for v in sample.values {
            match v {
                LslValue::Number(n) => self.values.push(n.unwrap_or(f64::NAN)),
                LslValue::Text(t) => self.text.push(t),
            }
        }
        self.lsl_time.push(sample.lsl_time);
        self.remote_time.push(sample.remote_time);
        self.time_ns.push(sample.time_ns);
        Ok(())
    }
}

/// What [`read_sample_tables`] read.
#[derive(Debug)]
pub struct SampleTables {
    /// By MCAP topic (`/transformer/hand_in_object`).
    pub tables: BTreeMap<String, SampleTable>,
    /// Recorded LSL streams, by MCAP topic (`/lsl/EMG`).
    pub lsl: BTreeMap<String, LslTable>,
    /// Channels that are not mpf samples (the Foxglove views), by topic: their schema name.
    pub other_channels: BTreeMap<String, String>,
    /// The segments read, in order.
    pub segments: Vec<PathBuf>,
    /// Set when a segment broke off; the tables hold everything before the break.
    pub damage: Option<ReadError>,
}

/// A message that is not the sample its channel says it is.
#[derive(Debug, thiserror::Error)]
#[error("{path}: message {index} on `{topic}` is not a {type_name}: {error}")]
pub struct BadSample {
    pub path: PathBuf,
    /// The message's index in its file, from 0.
    pub index: usize,
    pub topic: String,
    pub type_name: &'static str,
    /// What is wrong, with the field.
    pub error: String,
}

/// Why [`read_sample_tables`] gave nothing.
#[derive(Debug, thiserror::Error)]
pub enum TablesError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    BadSample(#[from] Box<BadSample>),
}

/// Reads every segment of the recording starting at `first` into one table per mpf channel
/// whose MCAP topic passes `keep`.
pub fn read_sample_tables(first: &Path, keep: impl Fn(&str) -> bool) -> Result<SampleTables, TablesError> {
    let mut tables: BTreeMap<String, SampleTable> = BTreeMap::new();
    let mut lsl: BTreeMap<String, LslTable> = BTreeMap::new();
    let mut other_channels = BTreeMap::new();
    let mut damage = None;
    let segments = segment_chain(first);
    for segment in &segments {
        let mut bad: Option<Box<BadSample>> = None;
        let mut index = 0usize;
        let found = stream_messages(segment, |m| {
            index += 1;
            if bad.is_some() || !keep(m.topic) {
                return;
            }
            let bad_sample = |type_name: &'static str, error: String| {
                Some(Box::new(BadSample {
                    path: segment.clone(),
                    index: index - 1,
                    topic: m.topic.to_string(),
                    type_name,
                    error,
                }))
            };
            if m.schema_name == LSL_SAMPLE_SCHEMA {
                if let Err(error) = lsl.entry(m.topic.to_string()).or_default().push(m.data) {
                    bad = bad_sample(LSL_SAMPLE_SCHEMA, error);
                }
                return;
            }
            // Keyed by topic: a key is allocated once per channel, never per message.
            let Some(topic_type) = m.topic_type else {
                if !other_channels.contains_key(m.topic) {
                    other_channels.insert(m.topic.to_string(), m.schema_name.to_string());
                }
                return;
            };
            if !tables.contains_key(m.topic) {
                let table =
                    SampleTable { topic_type, bytes: Vec::new(), log_time: Vec::new(), layout: topic_type.layout() };
                tables.insert(m.topic.to_string(), table);
            }
            let table = tables.get_mut(m.topic).expect("inserted above");
            match topic_type.visit(AppendSample { encoding: m.message_encoding, data: m.data, out: &mut table.bytes }) {
                Ok(()) => table.log_time.push(m.log_time),
                Err(error) => bad = bad_sample(topic_type.type_name(), error.to_string()),
            }
        })?;
        if let Some(bad) = bad {
            return Err(bad.into());
        }
        damage = damage.or(found);
    }
    Ok(SampleTables { tables, lsl, other_channels, segments, damage })
}

/// Decodes one message as the sample type visited and appends its bytes.
struct AppendSample<'a> {
    encoding: &'a str,
    data: &'a [u8],
    out: &'a mut Vec<u8>,
}

impl TopicTypeVisitor for AppendSample<'_> {
    type Output = Result<(), crate::SampleError>;
    fn visit<T: BusSample>(self) -> Self::Output {
        let sample = crate::decode_as::<T>(self.encoding, self.data)?;
        self.out.extend_from_slice(bytemuck::bytes_of(&sample));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{RecordingWriter, WriterOptions};
    use bus_types::{HandInObject, Pose, SampleFlags, TraceHeader};

    fn hand(sequence: u64) -> HandInObject {
        HandInObject {
            trace: TraceHeader::new(sequence, 1_000 + sequence),
            object_id: 3,
            flags: SampleFlags::VALID,
            object_pose_age_ns: 7,
            pose: Pose { translation: [0.1 * sequence as f64, 0.2, 0.3], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] },
            object_translation_sigma_m: 0.02,
            object_rotation_sigma_rad: 0.05,
            object_in_world: Pose { translation: [1.0, 2.0, 0.5], rotation_xyzw: [0.0, 0.0, 0.6, 0.8] },
        }
    }

    #[test]
    fn a_channel_reads_back_as_the_bytes_of_its_samples() {
        let dir = std::env::temp_dir().join(format!("mpf-tables-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("hands.mcap");
        let mut writer = RecordingWriter::create(&path, WriterOptions::default()).unwrap();
        let samples: Vec<HandInObject> = (0..5).map(hand).collect();
        for (i, s) in samples.iter().enumerate() {
            let mut encoded = Vec::new();
            writer.sample_encoding().encode(s, &mut encoded);
            let ty = TopicType::HandInObject;
            writer
                .write_sample_encoded("transformer.hand_in_object", ty, &s.trace, &encoded, 10 + i as u64, 0)
                .unwrap();
        }
        writer.finish().unwrap();
        let read = read_sample_tables(&path, |_| true).unwrap();
        let table = &read.tables["/transformer/hand_in_object"];
        assert_eq!(table.rows(), 5);
        assert_eq!(table.log_time, vec![10, 11, 12, 13, 14]);
        let back: &[HandInObject] = bytemuck::cast_slice(&table.bytes);
        assert_eq!(back, samples.as_slice());
        assert!(read.damage.is_none());
        let none = read_sample_tables(&path, |topic| topic == "/other").unwrap();
        assert!(none.tables.is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_recorded_lsl_stream_reads_as_columns_and_a_wrong_row_is_named() {
        let dir = std::env::temp_dir().join(format!("mpf-lsl-tables-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("emg.mcap");
        let mut writer = RecordingWriter::create(&path, WriterOptions::default()).unwrap();
        for i in 0..3u64 {
            let message = serde_json::json!({"lsl_time": 10.0 + i as f64 * 1e-3, "remote_time": 9.0,
                "time_ns": 1_000 + i, "values": [i as f64, null]});
            writer.write_json("/lsl/EMG", LSL_SAMPLE_SCHEMA, b"{}", &message, i, i, 1_000 + i).unwrap();
        }
        let marker = serde_json::json!({"lsl_time": 1.0, "remote_time": 1.0, "time_ns": 5, "values": ["go"]});
        writer.write_json("/lsl/Markers", LSL_SAMPLE_SCHEMA, b"{}", &marker, 0, 0, 5).unwrap();
        writer.finish().unwrap();
        let read = read_sample_tables(&path, |_| true).unwrap();
        let emg = &read.lsl["/lsl/EMG"];
        assert_eq!((emg.channels, emg.time_ns.clone()), (2, vec![1_000, 1_001, 1_002]));
        assert_eq!(emg.values[4], 2.0);
        assert!(emg.values[5].is_nan(), "null is NaN");
        assert_eq!(read.lsl["/lsl/Markers"].text, vec!["go".to_string()]);

        let mut writer = RecordingWriter::create(&dir.join("bad.mcap"), WriterOptions::default()).unwrap();
        let wide = serde_json::json!({"lsl_time": 1.0, "remote_time": 1.0, "time_ns": 5, "values": [1.0, 2.0, 3.0]});
        writer.write_json("/lsl/EMG", LSL_SAMPLE_SCHEMA, b"{}", &marker, 0, 0, 5).unwrap();
        writer.write_json("/lsl/EMG", LSL_SAMPLE_SCHEMA, b"{}", &wide, 1, 1, 5).unwrap();
        writer.finish().unwrap();
        let e = read_sample_tables(&dir.join("bad.mcap"), |_| true).unwrap_err().to_string();
        assert!(e.contains("bad.mcap: message 1 on `/lsl/EMG`") && e.contains("3 values"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

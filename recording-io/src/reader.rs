//! Reading recordings, keeping the intact part of a damaged file.

use seeded::Fnv1a;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A recording could not be read, or could be read only in part.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read recording {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not an MCAP file ({source}); record one with `mpf run` and a logger node")]
    NotMcap { path: PathBuf, source: mcap::McapError },
    #[error(
        "{path} is damaged or truncated after {intact_messages} intact messages ({source}); the intact part is used"
    )]
    Truncated { path: PathBuf, intact_messages: usize, source: mcap::McapError },
    #[error("{path}: message {index} on `{topic}` is not valid JSON: {source}")]
    BadJson { path: PathBuf, index: usize, topic: String, source: serde_json::Error },
}

/// One message of a recording.
#[derive(Debug, Clone)]
pub struct RecordedMessage {
    pub topic: String,
    /// The channel's schema name (`mpf.MocapFrame.v1`, `foxglove.PoseInFrame`), empty if none.
    pub schema_name: String,
    pub message_encoding: String,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

impl RecordedMessage {
    /// The bus type its channel carries (by the schema name of either encoding).
    pub fn topic_type(&self) -> Option<bus_types::TopicType> {
        bus_types::TopicType::from_name(&self.schema_name)
    }

    /// The payload as JSON: a bus sample's JSON view whatever its encoding (protobuf or JSON),
    /// any other JSON message as it is.
    pub fn json(&self) -> Result<serde_json::Value, serde_json::Error> {
        match bus_types::TopicType::from_name(&self.schema_name) {
            Some(ty) if self.message_encoding != "json" => {
                crate::decode_json_view(ty, &self.message_encoding, &self.data)
                    .map_err(|e| <serde_json::Error as serde::de::Error>::custom(e.to_string()))
            }
            _ => serde_json::from_slice(&self.data),
        }
    }
}

/// What was read of a recording.
#[derive(Debug)]
pub struct Recording {
    pub path: PathBuf,
    /// Messages in file order.
    pub messages: Vec<RecordedMessage>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments by name: (media type, bytes).
    pub attachments: BTreeMap<String, (String, Vec<u8>)>,
    /// Set when the file broke off; `messages` then holds the intact part.
    pub damage: Option<ReadError>,
    /// The files read: `path` alone, or every segment of it ([`crate::read_session`]).
    pub segments: Vec<PathBuf>,
}

/// One message as it streams past.
#[derive(Debug, Clone, Copy)]
pub struct MessageRef<'a> {
    pub topic: &'a str,
    pub schema_name: &'a str,
    /// The bus type `schema_name` names (JSON's or protobuf's), `None` for another schema.
    pub topic_type: Option<bus_types::TopicType>,
    pub message_encoding: &'a str,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
}

/// Reads every message of `path` whose topic passes `keep`, with its metadata and
/// attachments. The file is mapped and read once.
pub fn read_recording(path: &Path, keep: impl Fn(&str) -> bool) -> Result<Recording, ReadError> {
    let mapped = map(path)?;
    read_recording_bytes(path, mapped.bytes(), keep)
}

fn map(path: &Path) -> Result<crate::mapped::MappedFile, ReadError> {
    crate::mapped::MappedFile::open(path).map_err(|source| ReadError::Io { path: path.to_path_buf(), source })
}

/// [`read_recording`] of a file already in memory; `path` names it in errors.
pub fn read_recording_bytes(path: &Path, bytes: &[u8], keep: impl Fn(&str) -> bool) -> Result<Recording, ReadError> {
    let mut recording = Recording {
        path: path.to_path_buf(),
        messages: Vec::new(),
        metadata: BTreeMap::new(),
        attachments: BTreeMap::new(),
        damage: None,
        segments: vec![path.to_path_buf()],
    };
    let mut metadata = BTreeMap::new();
    let mut attachments = BTreeMap::new();
    // One pass: metadata and attachments come with the messages, up to any damage.
    let delivered = crate::bounded::for_each_record(
        bytes,
        |m| {
            if keep(&m.channel.channel.topic) {
                recording.messages.push(RecordedMessage {
                    topic: m.channel.channel.topic.clone(),
                    schema_name: m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                    message_encoding: m.channel.channel.message_encoding.clone(),
                    sequence: m.sequence,
                    log_time: m.log_time,
                    publish_time: m.publish_time,
                    data: m.data.to_vec(),
                });
            }
        },
        |record| match record {
            mcap::records::Record::Metadata(m) => {
                metadata.insert(m.name, m.metadata);
            }
            mcap::records::Record::Attachment { header, data, .. } => {
                attachments.insert(header.name, (header.media_type, data.into_owned()));
            }
            _ => {}
        },
        &|_| {},
    );
    recording.damage = damage_of(path, delivered)?;
    recording.metadata = metadata;
    recording.attachments = attachments;
    Ok(recording)
}

fn damage_of(path: &Path, delivered: Result<usize, (usize, mcap::McapError)>) -> Result<Option<ReadError>, ReadError> {
    match delivered {
        Ok(_) => Ok(None),
        Err((0, source @ mcap::McapError::BadMagic)) => Err(ReadError::NotMcap { path: path.to_path_buf(), source }),
        Err((intact_messages, source)) => {
            Ok(Some(ReadError::Truncated { path: path.to_path_buf(), intact_messages, source }))
        }
    }
}

/// Calls `on_message` for every message of `path` in file order without keeping them: the
/// file is mapped and read once, and what the reader has passed leaves memory, so resident
/// memory stays flat whatever the file's size. Returns the damage, if the file broke off
/// (everything before it was delivered).
///
/// ```no_run
/// let mut frames = 0;
/// let damage = recording_io::stream_messages(std::path::Path::new("recordings/small.mcap"), |m| {
///     if m.schema_name == "mpf.MocapFrame.v1" {
///         frames += 1;
///     }
/// })?;
/// println!("{frames} frames{}", damage.map(|d| format!(", then damage: {d}")).unwrap_or_default());
/// # Ok::<(), recording_io::ReadError>(())
/// ```
pub fn stream_messages(path: &Path, on_message: impl FnMut(MessageRef<'_>)) -> Result<Option<ReadError>, ReadError> {
    stream_mapped(path, on_message, false).map(|(damage, _)| damage)
}

/// [`stream_messages`] that also gives the file's [`file_hash`], computed in the same pass.
pub fn stream_messages_hashed(
    path: &Path,
    on_message: impl FnMut(MessageRef<'_>),
) -> Result<(Option<ReadError>, String), ReadError> {
    stream_mapped(path, on_message, true).map(|(damage, hash)| (damage, hash.expect("asked for")))
}

fn stream_mapped(
    path: &Path,
    mut on_message: impl FnMut(MessageRef<'_>),
    hash: bool,
) -> Result<(Option<ReadError>, Option<String>), ReadError> {
    let mapped = map(path)?;
    let bytes = mapped.bytes();
    let hasher = std::cell::Cell::new((Fnv1a::default(), 0usize));
    let advance = |to: usize| {
        // A damaged record's length can point past the end of the file.
        let to = to.min(bytes.len());
        if hash {
            let (mut h, from) = hasher.get();
            if to > from {
                h.update(&bytes[from..to]);
                hasher.set((h, to));
            }
        }
        mapped.passed(to);
    };
    let delivered = stream_records(bytes, &mut |m| on_message(message_ref(&m)), &advance);
    let damage = damage_of(path, delivered)?;
    // What the reader did not reach (after damage) still belongs to the file's hash.
    advance(bytes.len());
    Ok((damage, hash.then(|| hash_name(hasher.get().0, bytes.len()))))
}

/// Every message of a mapped file: a whole file decompressed on a second thread; one cut off
/// streamed as it goes (`parallel_read`). Where the threaded read meets damage inside a chunk,
/// the streamed reader reads the file again from the start and hands on only what comes after
/// the messages already delivered: a damaged file gives exactly what the streamed reader gives.
pub(crate) fn stream_records(
    bytes: &[u8],
    on_message: &mut dyn FnMut(crate::bounded::StreamedMessage<'_>),
    passed: &dyn Fn(usize),
) -> Result<usize, (usize, mcap::McapError)> {
    if !crate::parallel_read::fits_whole(bytes) {
        return crate::bounded::for_each_record(bytes, on_message, |_| {}, passed);
    }
    match crate::parallel_read::for_each_message_threaded(bytes, &mut *on_message, passed) {
        Ok(delivered) => Ok(delivered),
        Err((delivered, _)) => {
            let mut already = delivered;
            let rest = |m: crate::bounded::StreamedMessage<'_>| match already {
                0 => on_message(m),
                _ => already -= 1,
            };
            crate::bounded::for_each_record(bytes, rest, |_| {}, passed)
        }
    }
}

fn message_ref<'a>(m: &'a crate::bounded::StreamedMessage<'a>) -> MessageRef<'a> {
    MessageRef {
        topic: &m.channel.channel.topic,
        schema_name: m.channel.schema.as_ref().map(|s| s.name.as_str()).unwrap_or(""),
        topic_type: m.channel.topic_type,
        message_encoding: &m.channel.channel.message_encoding,
        sequence: m.sequence,
        log_time: m.log_time,
        publish_time: m.publish_time,
        data: m.data,
    }
}

/// [`stream_messages`] of a file already in memory; `path` names it in errors.
pub fn stream_message_bytes(
    path: &Path,
    bytes: &[u8],
    mut on_message: impl FnMut(MessageRef<'_>),
) -> Result<Option<ReadError>, ReadError> {
    // Bounded: a corrupt length is damage, not an allocation of what it says (`bounded`).
    damage_of(path, crate::bounded::for_each_message(bytes, |m| on_message(message_ref(&m))))
}

/// How a file's hash is written: `fnv1a64:<hash>:<length>`, the name of the dataset a model
/// was trained on.
fn hash_name(hash: Fnv1a, len: usize) -> String {
    format!("fnv1a64:{:016x}:{len}", hash.value())
}

/// A 64-bit FNV-1a hash of a file's bytes, to name the dataset a model was trained on (the
/// file is mapped, not read into memory).
pub fn file_hash(path: &Path) -> Result<String, ReadError> {
    let mapped = map(path)?;
    let mut h = Fnv1a::default();
    for (i, chunk) in mapped.bytes().chunks(1 << 20).enumerate() {
        h.update(chunk);
        mapped.passed((i + 1) << 20);
    }
    Ok(hash_name(h, mapped.bytes().len()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{RecordingWriter, WriterOptions};
    use bus_types::{BusJson, MocapFrame, TopicType, TraceHeader};

    fn write_frames(path: &Path, n: u64, flush_every: u64) -> RecordingWriter {
        let mut writer = RecordingWriter::create(path, WriterOptions::default()).unwrap();
        for i in 0..n {
            let frame = MocapFrame { trace: TraceHeader::new(i, 1_000 + i), frame_number: i, ..Default::default() };
            writer.write_sample("source.mocap", TopicType::MocapFrame, &frame.to_json(), 1_000 + i).unwrap();
            if (i + 1) % flush_every == 0 {
                writer.flush().unwrap();
            }
        }
        writer
    }

    #[test]
    fn a_sample_written_from_its_json_bytes_is_the_same_file_as_from_its_json_view() {
        let dir = std::env::temp_dir().join(format!("mpf-bytes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let options = WriterOptions { foxglove_views: false, ..Default::default() };
        let write = |name: &str, from_bytes: bool| {
            let path = dir.join(name);
            let mut writer = RecordingWriter::create(&path, options.clone()).unwrap();
            for i in 0..20u64 {
                let mut frame = MocapFrame {
                    trace: TraceHeader::new(i, 1_000 + i),
                    frame_number: i,
                    n_bodies: 1,
                    ..Default::default()
                };
                frame.bodies[0].pose.translation = [0.1 * i as f64, f64::NAN, -3.0];
                frame.bodies[0].name = bus_types::FixedName::new("hand");
                let hand = bus_types::HandInObject { trace: frame.trace, ..Default::default() };
                if from_bytes {
                    let mut json = Vec::new();
                    writer.sample_encoding().encode(&frame, &mut json);
                    writer
                        .write_sample_encoded(
                            "source.mocap",
                            TopicType::MocapFrame,
                            &frame.trace,
                            &json,
                            5 + i,
                            1_000 + i,
                        )
                        .unwrap();
                    json.clear();
                    writer.sample_encoding().encode(&hand, &mut json);
                    writer
                        .write_sample_encoded("t.hand", TopicType::HandInObject, &hand.trace, &json, 6 + i, 1_000 + i)
                        .unwrap();
                } else {
                    writer
                        .write_sample_at("source.mocap", TopicType::MocapFrame, &frame.to_json(), 5 + i, 1_000 + i)
                        .unwrap();
                    writer
                        .write_sample_at("t.hand", TopicType::HandInObject, &hand.to_json(), 6 + i, 1_000 + i)
                        .unwrap();
                }
            }
            writer.finish().unwrap();
            std::fs::read(&path).unwrap()
        };
        let (from_view, from_bytes) = (write("view.mcap", false), write("bytes.mcap", true));
        assert!(from_view == from_bytes, "the two ways of writing a sample gave different files");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn round_trip_with_metadata() {
        let dir = std::env::temp_dir().join(format!("mpf-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("round.mcap");
        let mut writer = write_frames(&path, 50, 1000);
        writer.write_metadata("mpf.logger", BTreeMap::from([("gaps".to_string(), "0".to_string())])).unwrap();
        writer.finish().unwrap();
        let recording = read_recording(&path, |t| t == "/source/mocap").unwrap();
        assert!(recording.damage.is_none());
        assert_eq!(recording.messages.len(), 50);
        assert_eq!(recording.messages[7].sequence, 7);
        let frame = MocapFrame::from_json(&recording.messages[7].json().unwrap()).unwrap();
        assert_eq!(frame.frame_number, 7);
        assert_eq!(recording.metadata["mpf.logger"]["gaps"], "0");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_chunk_claiming_an_absurd_size_is_damage_not_an_abort() {
        let small = Path::new(env!("CARGO_MANIFEST_DIR")).join("../recordings/small.mcap");
        let mut bytes = std::fs::read(small).unwrap();
        // The second chunk (the first holds the first messages): walk the record framing.
        let mut at = 8;
        let mut chunks = 0;
        loop {
            let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
            if bytes[at] == 0x06 {
                chunks += 1;
                if chunks == 2 {
                    break;
                }
            }
            at += 9 + len;
        }
        bytes[at + 9 + 16..at + 9 + 24].copy_from_slice(&u64::MAX.to_le_bytes());
        let bad = std::env::temp_dir().join(format!("mpf-badchunk-{}.mcap", std::process::id()));
        std::fs::write(&bad, &bytes).unwrap();
        let recording = read_recording(&bad, |_| true).unwrap();
        let damage = recording.damage.expect("reported").to_string();
        assert!(damage.contains("damaged or truncated after"), "{damage}");
        assert!(!recording.messages.is_empty(), "the first chunk's messages are kept");
        std::fs::remove_file(&bad).unwrap();
    }

    #[test]
    fn truncated_file_keeps_flushed_chunks() {
        let dir = std::env::temp_dir().join(format!("mpf-trunc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.mcap");
        let writer = write_frames(&path, 100, 10);
        // Simulate a crash: the writer never finishes; cut the file mid-way as well.
        std::mem::forget(writer);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let recording = read_recording(&path, |t| t == "/source/mocap").unwrap();
        assert!(matches!(recording.damage, Some(ReadError::Truncated { .. })), "{:?}", recording.damage);
        let n = recording.messages.len();
        assert!((30..100).contains(&n), "kept {n} messages");
        // Kept messages are a prefix, in order.
        for (i, m) in recording.messages.iter().enumerate() {
            assert_eq!(m.sequence as usize, i);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn streaming_gives_the_files_hash_in_the_same_pass() {
        let path = std::env::temp_dir().join(format!("mpf-hash-{}.mcap", std::process::id()));
        write_frames(&path, 300, 50).finish().unwrap();
        let mut n = 0;
        let (damage, hash) = stream_messages_hashed(&path, |_| n += 1).unwrap();
        assert!(damage.is_none());
        assert_eq!(n, 300);
        assert_eq!(hash, file_hash(&path).unwrap());
        let bytes = std::fs::read(&path).unwrap();
        assert!(hash.ends_with(&format!(":{}", bytes.len())), "{hash}");
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn hashing_a_file_cut_inside_a_chunk_reports_the_damage_instead_of_panicking() {
        // The chunk's record length then points past the end of the file (found by
        // `mpf train` on a damaged recording).
        let path = std::env::temp_dir().join(format!("mpf-hash-cut-{}.mcap", std::process::id()));
        let options = WriterOptions { compression: None, chunk_size: 1 << 20, ..WriterOptions::default() };
        let mut writer = RecordingWriter::create(&path, options).unwrap();
        let payload = serde_json::json!({ "pad": "x".repeat(100) });
        for i in 0..2000u64 {
            writer.write_json("/x", "x", b"{}", &payload, i, i, i).unwrap();
        }
        writer.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let mut n = 0;
        let (damage, hash) = stream_messages_hashed(&path, |_| n += 1).unwrap();
        assert!(damage.is_some(), "a cut file is damaged");
        assert!(n < 2000, "{n}");
        assert!(hash.ends_with(&format!(":{}", bytes.len() / 2)), "{hash}");
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn streaming_a_file_far_larger_than_a_release_step_keeps_memory_flat() {
        let path = std::env::temp_dir().join(format!("mpf-big-{}.mcap", std::process::id()));
        let options = WriterOptions { compression: None, ..WriterOptions::default() };
        let mut writer = RecordingWriter::create(&path, options).unwrap();
        let payload = serde_json::json!({ "pad": "x".repeat(1000) });
        for i in 0..40_000u64 {
            writer.write_json("/big", "big", b"{}", &payload, i, i, i).unwrap();
        }
        writer.finish().unwrap();
        let size_mb = std::fs::metadata(&path).unwrap().len() >> 20;
        assert!(size_mb >= 36, "{size_mb} MiB");
        let before = crate::resident_kb().unwrap();
        let (mut n, mut peak) = (0u64, before);
        stream_messages(&path, |_| {
            n += 1;
            if n % 500 == 0 {
                peak = peak.max(crate::resident_kb().unwrap());
            }
        })
        .unwrap();
        assert_eq!(n, 40_000);
        // A few release steps of the mapping at most, never the file.
        let grew_mb = (peak.saturating_sub(before)) >> 10;
        assert!(grew_mb < 24, "resident grew {grew_mb} MiB streaming a {size_mb} MiB file");
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn not_mcap_is_a_clear_error() {
        let path = std::env::temp_dir().join(format!("mpf-notmcap-{}.mcap", std::process::id()));
        std::fs::write(&path, b"hello, this is not an mcap file").unwrap();
        let err = read_recording(&path, |_| true).unwrap_err();
        assert!(err.to_string().contains("is not an MCAP file"), "{err}");
        std::fs::remove_file(&path).unwrap();
    }
}

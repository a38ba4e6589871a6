//! Writing recordings: our channels, Foxglove views, metadata, bounded loss on a crash.

use crate::mcap_topic;
use crate::prefix_file::PrefixFile;
#[cfg(feature = "views")]
use crate::views::views_of;
use bus_types::{BusJson, MocapFrame, TopicType, TraceHeader};
use mcap::records::{MessageHeader, Metadata};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::path::{Path, PathBuf};

/// A recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("cannot create recording {path}: {source}")]
    Create { path: PathBuf, source: std::io::Error },
    #[error("cannot write recording {path}: {source}")]
    Mcap { path: PathBuf, source: mcap::McapError },
    #[error("recording {path} was already finished")]
    Finished { path: PathBuf },
    #[error("{path}: the sample for `{topic}` is not one: {error}")]
    NotASample { path: PathBuf, topic: String, error: bus_types::JsonError },
}

/// Whether samples of `ty` have Foxglove views (the views give none for the others).
pub fn has_views(ty: TopicType) -> bool {
    !matches!(ty, TopicType::ControllerCommand | TopicType::TrialAnnotation)
}

/// Closed chunks kept in memory before they are written out, when nothing flushes.
const COMMIT_BYTES: usize = 1 << 20;

/// How a recording is written.
#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// zstd by default; `None` writes uncompressed chunks.
    pub compression: Option<mcap::Compression>,
    /// The compressor's level: 0 is its default (zstd 3). A bulk import uses zstd 1, which
    /// compresses our JSON channels about twice as fast for a slightly larger file.
    pub compression_level: u32,
    /// Chunk size in bytes before a chunk is closed on its own (flushes close it earlier).
    pub chunk_size: u64,
    /// Add Foxglove views (`/tf`, poses) beside our own channels (with the `views` feature,
    /// which is on by default; without it no views are written).
    pub foxglove_views: bool,
    /// The frame name object-frame poses are expressed in (the object's `/tf` child frame).
    pub object_frame: String,
    /// How our sample channels are encoded (protobuf by default).
    pub sample_encoding: crate::SampleEncoding,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Some(mcap::Compression::Zstd),
            compression_level: 0,
            chunk_size: 256 * 1024,
            foxglove_views: true,
            object_frame: "object".into(),
            sample_encoding: crate::SampleEncoding::default(),
        }
    }
}

/// How a channel's schema and messages are encoded.
struct Encoding<'a> {
    schema_name: &'a str,
    schema_encoding: &'a str,
    schema: &'a [u8],
    message: &'a str,
}

/// An MCAP file being written.
pub struct RecordingWriter {
    writer: Option<mcap::Writer<PrefixFile>>,
    /// The file's end that commits whole records: the file is a valid MCAP at every moment.
    file: PrefixFile,
    path: PathBuf,
    options: WriterOptions,
    schemas: HashMap<String, u16>,
    channels: HashMap<String, u16>,
    /// [`Self::channels`] by bus topic, for samples written from their JSON bytes.
    bus_channels: HashMap<String, u16>,
    messages_written: u64,
    /// A frame's JSON bytes, reused from frame to frame.
    scratch: Vec<u8>,
    /// What the views have put in `/tf`.
    #[cfg(feature = "views")]
    tf_frames: crate::views::TfFrames,
}

impl RecordingWriter {
    /// Creates (or truncates) `path`.
    pub fn create(path: &Path, options: WriterOptions) -> Result<Self, WriteError> {
        let file = File::create(path).map_err(|source| WriteError::Create { path: path.to_path_buf(), source })?;
        let file = PrefixFile::new(file);
        // Seeking off: the mcap crate builds each chunk in memory and writes it whole.
        let writer = mcap::WriteOptions::new()
            .disable_seeking(true)
            .compression(options.compression)
            .compression_level(options.compression_level)
            .chunk_size(Some(options.chunk_size))
            .compression_threads(0)
            .profile("")
            .library(concat!("mpf ", env!("CARGO_PKG_VERSION")))
            .create(file.clone())
            .map_err(|source| WriteError::Mcap { path: path.to_path_buf(), source })?;
        // From the start the file is a complete (empty) recording.
        file.commit().map_err(|e| WriteError::Mcap { path: path.to_path_buf(), source: mcap::McapError::Io(e) })?;
        Ok(Self {
            writer: Some(writer),
            file,
            path: path.to_path_buf(),
            options,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            bus_channels: HashMap::new(),
            messages_written: 0,
            scratch: Vec::new(),
            #[cfg(feature = "views")]
            tf_frames: Default::default(),
        })
    }

    fn mcap_err(&self, source: mcap::McapError) -> WriteError {
        WriteError::Mcap { path: self.path.clone(), source }
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<PrefixFile>, WriteError> {
        self.writer.as_mut().ok_or_else(|| WriteError::Finished { path: self.path.clone() })
    }

    /// After a record: chunks the mcap writer closed on its own reach the file once they add up
    /// to `COMMIT_BYTES` (a bulk writer that never flushes still writes as it goes, in bounded
    /// memory).
    fn commit_if_large(&mut self) -> Result<(), WriteError> {
        if self.file.pending_len() >= COMMIT_BYTES {
            self.file.commit().map_err(|e| self.mcap_err(mcap::McapError::Io(e)))?;
        }
        Ok(())
    }

    /// A JSON channel (ours) with its JSON schema.
    fn channel(&mut self, topic: &str, schema_name: &str, schema: &[u8]) -> Result<u16, WriteError> {
        self.channel_encoded(topic, Encoding { schema_name, schema_encoding: "jsonschema", schema, message: "json" })
    }

    /// A bus type's channel in this writer's sample encoding.
    fn sample_channel(&mut self, topic: &str, ty: TopicType) -> Result<u16, WriteError> {
        if let Some(id) = self.channels.get(topic) {
            return Ok(*id);
        }
        let encoding = self.options.sample_encoding;
        let (schema_name, schema_encoding, schema) = crate::encoding::channel_schema(ty, encoding);
        let message = encoding.message_encoding();
        self.channel_encoded(topic, Encoding { schema_name: &schema_name, schema_encoding, schema: &schema, message })
    }

    /// The encoding of this writer's sample channels: what [`Self::write_sample_encoded`] takes.
    pub fn sample_encoding(&self) -> crate::SampleEncoding {
        self.options.sample_encoding
    }

    fn channel_encoded(&mut self, topic: &str, encoding: Encoding<'_>) -> Result<u16, WriteError> {
        if let Some(id) = self.channels.get(topic) {
            return Ok(*id);
        }
        let schema_id = match self.schemas.get(encoding.schema_name) {
            Some(id) => *id,
            None => {
                let added = self.writer()?.add_schema(encoding.schema_name, encoding.schema_encoding, encoding.schema);
                let id = added.map_err(|e| self.mcap_err(e))?;
                self.schemas.insert(encoding.schema_name.to_string(), id);
                id
            }
        };
        let added = self.writer()?.add_channel(schema_id, topic, encoding.message, &BTreeMap::new());
        let id = added.map_err(|e| self.mcap_err(e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Writes one Foxglove view (the SDK's protobuf encoding and schema).
    #[cfg(feature = "views")]
    pub fn write_view(
        &mut self,
        view: &crate::View,
        sequence: u64,
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<(), WriteError> {
        let channel_id = match self.channels.get(&view.topic) {
            Some(id) => *id,
            None => {
                let schema = view.message.schema();
                let message = view.message.message_encoding();
                let encoding = Encoding {
                    schema_name: view.message.schema_name(),
                    schema_encoding: &schema.encoding,
                    schema: &schema.data,
                    message: &message,
                };
                self.channel_encoded(&view.topic, encoding)?
            }
        };
        self.scratch.clear();
        view.message.encode(&mut self.scratch);
        let header = MessageHeader {
            channel_id,
            sequence: sequence as u32,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        let writer = self.writer.as_mut().ok_or_else(|| WriteError::Finished { path: self.path.clone() })?;
        let written = writer.write_to_known_channel(&header, &self.scratch);
        written.map_err(|e| self.mcap_err(e))?;
        self.messages_written += 1;
        self.commit_if_large()
    }

    /// Writes one JSON message on `topic`, registering the channel and schema on first use.
    #[allow(clippy::too_many_arguments)]
    pub fn write_json(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &[u8],
        message: &serde_json::Value,
        sequence: u64,
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<(), WriteError> {
        let channel_id = self.channel(topic, schema_name, schema)?;
        let data = serde_json::to_vec(message).expect("a serde_json::Value always serialises");
        let header = MessageHeader {
            channel_id,
            sequence: sequence as u32,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.writer()?.write_to_known_channel(&header, &data).map_err(|e| self.mcap_err(e))?;
        self.messages_written += 1;
        self.commit_if_large()
    }

    /// Writes a bus sample on its own channel, then its Foxglove views.
    pub fn write_sample(
        &mut self,
        bus_topic: &str,
        ty: TopicType,
        sample: &serde_json::Value,
        log_time_ns: u64,
    ) -> Result<(), WriteError> {
        let capture_ns = sample.pointer("/trace/capture_ns").and_then(|v| v.as_u64()).unwrap_or(log_time_ns);
        self.write_sample_at(bus_topic, ty, sample, log_time_ns, capture_ns)
    }

    /// [`Self::write_sample`] with the MCAP publish time given too (a recorder on the capture
    /// clock keeps its receive time there).
    pub fn write_sample_at(
        &mut self,
        bus_topic: &str,
        ty: TopicType,
        sample: &serde_json::Value,
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<(), WriteError> {
        let topic = mcap_topic(bus_topic);
        let sequence = sample.pointer("/trace/origin_seq").and_then(|v| v.as_u64()).unwrap_or(0);
        match self.options.sample_encoding {
            crate::SampleEncoding::Json => {
                // The schema is written once, with the channel: not built again for every message.
                let schema = match self.channels.contains_key(&topic) {
                    true => Vec::new(),
                    false => serde_json::to_vec(&ty.json_schema()).expect("schemas serialise"),
                };
                self.write_json(&topic, ty.type_name(), &schema, sample, sequence, log_time_ns, publish_time_ns)?;
            }
            encoding => {
                let data = crate::encoding::encode_json_view(ty, sample, encoding)
                    .map_err(|error| WriteError::NotASample { path: self.path.clone(), topic: topic.clone(), error })?;
                let channel_id = self.sample_channel(&topic, ty)?;
                self.write_on(channel_id, sequence, log_time_ns, publish_time_ns, &data)?;
            }
        }
        self.write_views(bus_topic, ty, sample, sequence, log_time_ns, publish_time_ns)
    }

    /// Writes the Foxglove views of a bus sample given as its bytes (its `#[repr(C)]` layout)
    /// on their channels, where this writer writes views: drawn from the sample itself, no JSON
    /// tree built. The sample's own channel is written apart ([`Self::write_sample_encoded`]);
    /// a recorder calls this for the types that have views ([`crate::has_views`]).
    #[cfg_attr(not(feature = "views"), allow(unused_variables))]
    pub fn write_views_of_bytes(
        &mut self,
        bus_topic: &str,
        ty: TopicType,
        bytes: &[u8],
        sequence: u64,
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<(), WriteError> {
        #[cfg(feature = "views")]
        if self.options.foxglove_views {
            let topic = mcap_topic(bus_topic);
            let views =
                crate::views::views_of_bytes(ty, &topic, bytes, &self.options.object_frame, &mut self.tf_frames);
            self.write_view_list(views, sequence, log_time_ns, publish_time_ns)?;
        }
        Ok(())
    }

    /// [`Self::write_views_of_bytes`] of a sample given as its JSON view.
    #[cfg_attr(not(feature = "views"), allow(unused_variables))]
    fn write_views(
        &mut self,
        bus_topic: &str,
        ty: TopicType,
        sample: &serde_json::Value,
        sequence: u64,
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<(), WriteError> {
        #[cfg(feature = "views")]
        if self.options.foxglove_views {
            let topic = mcap_topic(bus_topic);
            let views = views_of(ty, &topic, sample, &self.options.object_frame, &mut self.tf_frames);
            self.write_view_list(views, sequence, log_time_ns, publish_time_ns)?;
        }
        Ok(())
    }

    #[cfg(feature = "views")]
    fn write_view_list(
        &mut self,
        views: Vec<crate::View>,
        sequence: u64,
        log: u64,
        publish: u64,
    ) -> Result<(), WriteError> {
        views.iter().try_for_each(|view| self.write_view(view, sequence, log, publish))
    }

    /// Writes a mocap frame on its channel, then its Foxglove views. Without views the JSON is
    /// written straight from the frame (no `Value` tree: imports and capture sessions record
    /// hundreds of thousands of frames).
    pub fn write_frame(&mut self, bus_topic: &str, frame: &MocapFrame, log_time_ns: u64) -> Result<(), WriteError> {
        if self.options.foxglove_views {
            return self.write_sample(bus_topic, TopicType::MocapFrame, &frame.to_json(), log_time_ns);
        }
        let mut encoded = std::mem::take(&mut self.scratch);
        encoded.clear();
        self.options.sample_encoding.encode(frame, &mut encoded);
        let written = self.write_sample_encoded(
            bus_topic,
            TopicType::MocapFrame,
            &frame.trace,
            &encoded,
            log_time_ns,
            frame.trace.capture_ns,
        );
        self.scratch = encoded;
        written
    }

    /// Whether samples get Foxglove views beside their own channel ([`WriterOptions`]).
    pub fn writes_views(&self) -> bool {
        cfg!(feature = "views") && self.options.foxglove_views
    }

    /// Writes a bus sample given as its bytes in this writer's [`Self::sample_encoding`]
    /// (`SampleEncoding::encode`), on its own channel only: views are built from the JSON view
    /// ([`Self::write_sample_at`]).
    pub fn write_sample_encoded(
        &mut self,
        bus_topic: &str,
        ty: TopicType,
        trace: &TraceHeader,
        encoded: &[u8],
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<(), WriteError> {
        // By bus topic: no MCAP topic name is built for each sample.
        let channel_id = match self.bus_channels.get(bus_topic) {
            Some(id) => *id,
            None => {
                let id = self.sample_channel(&mcap_topic(bus_topic), ty)?;
                self.bus_channels.insert(bus_topic.to_string(), id);
                id
            }
        };
        self.write_on(channel_id, trace.origin_seq, log_time_ns, publish_time_ns, encoded)
    }

    fn write_on(
        &mut self,
        channel_id: u16,
        sequence: u64,
        log: u64,
        publish: u64,
        data: &[u8],
    ) -> Result<(), WriteError> {
        let header = MessageHeader { channel_id, sequence: sequence as u32, log_time: log, publish_time: publish };
        let writer = self.writer.as_mut().ok_or_else(|| WriteError::Finished { path: self.path.clone() })?;
        let written = writer.write_to_known_channel(&header, data);
        written.map_err(|e| self.mcap_err(e))?;
        self.messages_written += 1;
        self.commit_if_large()
    }

    /// Writes a metadata record (name -> string map).
    pub fn write_metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<(), WriteError> {
        let metadata = Metadata { name: name.to_string(), metadata: entries };
        self.writer()?.write_metadata(&metadata).map_err(|e| self.mcap_err(e))?;
        self.commit_if_large()
    }

    /// Writes an attachment (a file carried inside the recording: a run's summary, a plot).
    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8], log_time: u64) -> Result<(), WriteError> {
        let attachment = mcap::Attachment {
            log_time,
            create_time: log_time,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: std::borrow::Cow::Borrowed(data),
        };
        self.writer()?.attach(&attachment).map_err(|e| self.mcap_err(e))?;
        self.commit_if_large()
    }

    /// Closes the open chunk and writes it to the file, which is then a complete recording of
    /// everything written so far: a crash after this loses nothing written before it, and the
    /// file opens as it is.
    pub fn flush(&mut self) -> Result<(), WriteError> {
        self.writer()?.flush().map_err(|e| self.mcap_err(e))?;
        self.file.commit().map_err(|e| self.mcap_err(mcap::McapError::Io(e)))
    }

    /// How many messages (own channels and views) were written.
    pub fn messages_written(&self) -> u64 {
        self.messages_written
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes the summary and closes the file; the result is checked, unlike a drop.
    pub fn finish(mut self) -> Result<u64, WriteError> {
        self.close()?;
        Ok(self.messages_written)
    }

    /// The mcap writer's summary and footer, written to the file as its last bytes.
    fn close(&mut self) -> Result<(), WriteError> {
        let mut writer = self.writer.take().ok_or_else(|| WriteError::Finished { path: self.path.clone() })?;
        writer.finish().map_err(|e| self.mcap_err(e))?;
        drop(writer.into_inner());
        self.file.commit_final().map_err(|e| self.mcap_err(mcap::McapError::Io(e)))
    }
}

impl Drop for RecordingWriter {
    /// Dropped without `finish` (an error on the way out): the file still gets everything
    /// written and its summary, as a finished one would; errors here have no one to go to.
    fn drop(&mut self) {
        if self.writer.is_some() {
            let _ = self.close();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::read_recording;
    use bus_types::{BusJson, TraceHeader};

    fn frame_json(seq: u64) -> serde_json::Value {
        MocapFrame { trace: TraceHeader::new(seq, 1000 + seq), ..Default::default() }.to_json()
    }

    #[test]
    fn a_killed_writers_file_is_a_complete_recording_up_to_its_last_flush() {
        let dir = std::env::temp_dir().join(format!("mpf-prefix-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("killed.mcap");
        let mut writer = RecordingWriter::create(&path, WriterOptions::default()).unwrap();
        let empty = read_recording(&path, |_| true).unwrap();
        assert!(empty.damage.is_none() && empty.messages.is_empty(), "complete from the start");
        writer.write_metadata("mpf.run", BTreeMap::from([("run_id".into(), "k".into())])).unwrap();
        for seq in 0..100u64 {
            writer.write_sample("source.mocap", TopicType::MocapFrame, &frame_json(seq), 2000 + seq).unwrap();
            if seq == 59 {
                writer.flush().unwrap();
            }
        }
        std::mem::forget(writer); // killed: nothing after the flush reaches the file
        let killed = read_recording(&path, |_| true).unwrap();
        assert!(killed.damage.is_none(), "{:?}", killed.damage);
        assert_eq!(killed.messages.iter().filter(|m| m.topic == "/source/mocap").count(), 60);
        assert_eq!(killed.metadata["mpf.run"]["run_id"], "k");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_writer_dropped_without_finish_still_leaves_every_message_and_the_summary() {
        let path = std::env::temp_dir().join(format!("mpf-prefix-drop-{}.mcap", std::process::id()));
        let mut writer = RecordingWriter::create(&path, WriterOptions::default()).unwrap();
        for seq in 0..50u64 {
            writer.write_sample("source.mocap", TopicType::MocapFrame, &frame_json(seq), 2000 + seq).unwrap();
        }
        drop(writer);
        let bytes = std::fs::read(&path).unwrap();
        assert!(mcap::read::Summary::read(&bytes).unwrap().is_some());
        assert_eq!(read_recording(&path, |t| t == "/source/mocap").unwrap().messages.len(), 50);
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn a_writer_that_never_flushes_writes_as_it_goes_and_finishes_with_a_summary() {
        let dir = std::env::temp_dir().join(format!("mpf-prefix-bulk-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bulk.mcap");
        let options = WriterOptions { foxglove_views: false, compression: None, ..Default::default() };
        let mut writer = RecordingWriter::create(&path, options).unwrap();
        let mut seq = 0;
        // Past COMMIT_BYTES of closed chunks, without a flush: they are on disk already.
        while std::fs::metadata(&path).unwrap().len() < COMMIT_BYTES as u64 {
            writer.write_sample("source.mocap", TopicType::MocapFrame, &frame_json(seq), 2000 + seq).unwrap();
            seq += 1;
            assert!(seq < 100_000, "nothing was written out");
        }
        assert!(writer.file.pending_len() < COMMIT_BYTES);
        let midway = read_recording(&path, |_| true).unwrap();
        assert!(midway.damage.is_none() && !midway.messages.is_empty());
        writer.finish().unwrap();
        let done = read_recording(&path, |_| true).unwrap();
        assert!(done.damage.is_none());
        assert_eq!(done.messages.len() as u64, seq);
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::read::Summary::read(&bytes).unwrap().expect("a finished file has its summary");
        assert_eq!(summary.stats.map(|s| s.message_count), Some(seq));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

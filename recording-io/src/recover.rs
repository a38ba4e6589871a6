//! `recover`: the intact part of a damaged recording (cut off in the middle of a write, a copy
//! that stopped short, a killed writer of mpf before 2026-12-20 with its unfinished chunk and no
//! footer) rewritten as a complete MCAP, with its summary, that every reader opens. A writer
//! killed today leaves a complete file (`prefix_file`) that needs none of this.

use crate::reader::ReadError;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// What a recovery did.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    pub messages: usize,
    pub metadata: usize,
    pub attachments: usize,
    /// Where and why the input broke off (None: it was complete).
    pub damage: Option<String>,
}

/// Why a recovery could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("{0} exists; recover never overwrites: choose another --out")]
    OutputExists(PathBuf),
    #[error("cannot write {path}: {message}")]
    Write { path: PathBuf, message: String },
}

/// Copies every intact message (with its channel and schema, unchanged), metadata record and
/// attachment of `damaged` into a new, complete file `out`, plus an `mpf.recovered` metadata
/// record saying what was recovered from where. `damaged` is only read.
pub fn recover(damaged: &Path, out: &Path) -> Result<Recovered, RecoverError> {
    if out.exists() {
        return Err(RecoverError::OutputExists(out.to_path_buf()));
    }
    let bytes = std::fs::read(damaged).map_err(|source| ReadError::Io { path: damaged.to_path_buf(), source })?;
    let mut copy = Rewrite::create(out)?;
    let mut report = Recovered { messages: 0, metadata: 0, attachments: 0, damage: None };
    let mut failure: Option<RecoverError> = None;
    // Bounded reading: a corrupt length is damage (`bounded`), never an allocation of it.
    let streamed = crate::bounded::for_each_message(&bytes, |message| {
        if failure.is_none() {
            match copy.message(&message) {
                Ok(()) => report.messages += 1,
                Err(e) => failure = Some(e),
            }
        }
    });
    if let Some(e) = failure {
        return Err(e);
    }
    match streamed {
        Ok(_) => {}
        Err((0, source @ mcap::McapError::BadMagic)) => {
            return Err(ReadError::NotMcap { path: damaged.to_path_buf(), source }.into())
        }
        Err((intact, e)) => report.damage = Some(format!("broke off after {intact} intact messages: {e}")),
    }
    // Metadata and attachments sit outside chunks: a linear pass up to the damage.
    let mut side: Result<(), RecoverError> = Ok(());
    crate::bounded::for_each_side_record(&bytes, |record| {
        if side.is_ok() {
            side = copy.side_record(record, &mut report);
        }
    });
    side?;
    copy.finish(damaged, &report)?;
    Ok(report)
}

/// The complete file being written: the schemas and channels copied so far, by their ids in
/// the damaged file.
struct Rewrite {
    writer: mcap::Writer<BufWriter<File>>,
    out: PathBuf,
    schemas: HashMap<(String, String, Vec<u8>), u16>,
    channels: HashMap<u16, u16>,
}

impl Rewrite {
    fn create(out: &Path) -> Result<Self, RecoverError> {
        let write_err =
            |e: &dyn std::fmt::Display| RecoverError::Write { path: out.to_path_buf(), message: e.to_string() };
        let file = File::create(out).map_err(|e| write_err(&e))?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .profile("")
            .library(concat!("mpf recover ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| write_err(&e))?;
        Ok(Self { writer, out: out.to_path_buf(), schemas: HashMap::new(), channels: HashMap::new() })
    }

    fn write_err(&self, e: &dyn std::fmt::Display) -> RecoverError {
        RecoverError::Write { path: self.out.clone(), message: e.to_string() }
    }

    /// One intact message, on its channel (added, with its schema, the first time).
    fn message(&mut self, message: &crate::bounded::StreamedMessage<'_>) -> Result<(), RecoverError> {
        let channel_id = self.channel(message.channel)?;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: message.sequence,
            log_time: message.log_time,
            publish_time: message.publish_time,
        };
        self.writer.write_to_known_channel(&header, message.data).map_err(|e| self.write_err(&e))
    }

    fn channel(&mut self, streamed: &crate::bounded::StreamedChannel) -> Result<u16, RecoverError> {
        let c = &streamed.channel;
        if let Some(id) = self.channels.get(&c.id) {
            return Ok(*id);
        }
        let schema_id = match &streamed.schema {
            Some(s) => {
                let key = (s.name.clone(), s.encoding.clone(), s.data.clone());
                match self.schemas.get(&key) {
                    Some(id) => *id,
                    None => {
                        let id =
                            self.writer.add_schema(&s.name, &s.encoding, &s.data).map_err(|e| self.write_err(&e))?;
                        self.schemas.insert(key, id);
                        id
                    }
                }
            }
            None => 0,
        };
        let id = self
            .writer
            .add_channel(schema_id, &c.topic, &c.message_encoding, &c.metadata)
            .map_err(|e| self.write_err(&e))?;
        self.channels.insert(c.id, id);
        Ok(id)
    }

    /// A metadata record or an attachment, as it was.
    fn side_record(&mut self, record: mcap::records::Record<'_>, report: &mut Recovered) -> Result<(), RecoverError> {
        match record {
            mcap::records::Record::Metadata(m) => self.writer.write_metadata(&m).map(|_| report.metadata += 1),
            mcap::records::Record::Attachment { header, data, .. } => {
                let attachment = mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data: std::borrow::Cow::Owned(data.into_owned()),
                };
                self.writer.attach(&attachment).map(|_| report.attachments += 1)
            }
            _ => Ok(()),
        }
        .map_err(|e| self.write_err(&e))
    }

    /// The `mpf.recovered` record, then the summary and footer that make the file complete.
    fn finish(mut self, damaged: &Path, report: &Recovered) -> Result<(), RecoverError> {
        let note = BTreeMap::from([
            ("from".to_string(), damaged.display().to_string()),
            ("messages".to_string(), report.messages.to_string()),
            ("damage".to_string(), report.damage.clone().unwrap_or_else(|| "none".into())),
        ]);
        self.writer
            .write_metadata(&mcap::records::Metadata { name: "mpf.recovered".into(), metadata: note })
            .map_err(|e| self.write_err(&e))?;
        self.writer.finish().map_err(|e| self.write_err(&e))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{read_recording, RecordingWriter, WriterOptions};
    use bus_types::{BusJson, MocapFrame, TopicType, TraceHeader};

    #[test]
    fn a_killed_writers_file_becomes_a_complete_one_with_its_intact_part() {
        let dir = std::env::temp_dir().join(format!("mpf-recover-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let damaged = dir.join("killed.mcap");
        let mut writer = RecordingWriter::create(&damaged, WriterOptions::default()).unwrap();
        writer.write_metadata("mpf.run", BTreeMap::from([("run_id".into(), "k".into())])).unwrap();
        for seq in 0..100u64 {
            let frame = MocapFrame { trace: TraceHeader::new(seq, 1000 + seq), ..Default::default() };
            writer.write_sample("source.mocap", TopicType::MocapFrame, &frame.to_json(), 2000 + seq).unwrap();
            if seq == 59 {
                writer.flush().unwrap(); // what a killed logger's last flush left
            }
        }
        std::mem::forget(writer); // killed: the open chunk and the summary are lost
                                  // A killed writer's file is complete up to its last flush; what it cannot survive is a
                                  // kill in the middle of writing (here: the last 100 bytes never reached the disk).
        let complete = read_recording(&damaged, |_| true).unwrap();
        assert!(complete.damage.is_none(), "{:?}", complete.damage);
        let cut = std::fs::OpenOptions::new().write(true).open(&damaged).unwrap();
        cut.set_len(std::fs::metadata(&damaged).unwrap().len() - 100).unwrap();
        drop(cut);
        let before = read_recording(&damaged, |_| true).unwrap();
        assert!(before.damage.is_some());
        let out = dir.join("recovered.mcap");
        let report = recover(&damaged, &out).unwrap();
        assert!(report.damage.is_some());
        let after = read_recording(&out, |_| true).unwrap();
        assert!(after.damage.is_none(), "the recovered file is complete");
        assert_eq!(after.messages.len(), before.messages.len());
        assert_eq!(report.messages, before.messages.len());
        assert!(after.messages.iter().filter(|m| m.topic == "/source/mocap").count() >= 60);
        assert_eq!(after.metadata["mpf.run"]["run_id"], "k");
        assert_eq!(after.metadata["mpf.recovered"]["from"], damaged.display().to_string());
        assert!(matches!(recover(&damaged, &out), Err(RecoverError::OutputExists(_))), "never overwrites");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

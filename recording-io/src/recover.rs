//! `recover`: the intact part of a damaged recording (a killed logger's file: an unfinished
//! chunk, no summary, no footer) rewritten as a complete MCAP that every reader opens.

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
    let write_err = |e: &dyn std::fmt::Display| RecoverError::Write { path: out.to_path_buf(), message: e.to_string() };
    let file = File::create(out).map_err(|e| write_err(&e))?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .library(concat!("mpf recover ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(|e| write_err(&e))?;
    let mut report = Recovered { messages: 0, metadata: 0, attachments: 0, damage: None };
    let mut schemas: HashMap<(String, String, Vec<u8>), u16> = HashMap::new();
    let mut channels: HashMap<u16, u16> = HashMap::new();
    let mut failure: Option<RecoverError> = None;
    // Bounded reading: a corrupt length is damage (`bounded`), never an allocation of it.
    let streamed = crate::bounded::for_each_message(&bytes, |message| {
        if failure.is_some() {
            return;
        }
        let mut copy = || -> Result<(), RecoverError> {
            let c = &message.channel.channel;
            let channel_id = match channels.get(&c.id) {
                Some(id) => *id,
                None => {
                    let schema_id = match &message.channel.schema {
                        Some(s) => {
                            let key = (s.name.clone(), s.encoding.clone(), s.data.clone());
                            match schemas.get(&key) {
                                Some(id) => *id,
                                None => {
                                    let id =
                                        writer.add_schema(&s.name, &s.encoding, &s.data).map_err(|e| write_err(&e))?;
                                    schemas.insert(key, id);
                                    id
                                }
                            }
                        }
                        None => 0,
                    };
                    let id = writer
                        .add_channel(schema_id, &c.topic, &c.message_encoding, &c.metadata)
                        .map_err(|e| write_err(&e))?;
                    channels.insert(c.id, id);
                    id
                }
            };
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence: message.sequence,
                log_time: message.log_time,
                publish_time: message.publish_time,
            };
            writer.write_to_known_channel(&header, message.data).map_err(|e| write_err(&e))?;
            report.messages += 1;
            Ok(())
        };
        if let Err(e) = copy() {
            failure = Some(e);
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
        if side.is_err() {
            return;
        }
        side = match record {
            mcap::records::Record::Metadata(m) => writer.write_metadata(&m).map(|_| report.metadata += 1),
            mcap::records::Record::Attachment { header, data, .. } => {
                let attachment = mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data: std::borrow::Cow::Owned(data.into_owned()),
                };
                writer.attach(&attachment).map(|_| report.attachments += 1)
            }
            _ => Ok(()),
        }
        .map_err(|e| write_err(&e));
    });
    side?;
    let note = BTreeMap::from([
        ("from".to_string(), damaged.display().to_string()),
        ("messages".to_string(), report.messages.to_string()),
        ("damage".to_string(), report.damage.clone().unwrap_or_else(|| "none".into())),
    ]);
    writer
        .write_metadata(&mcap::records::Metadata { name: "mpf.recovered".into(), metadata: note })
        .map_err(|e| write_err(&e))?;
    writer.finish().map_err(|e| write_err(&e))?;
    Ok(report)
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
        std::mem::forget(writer); // killed: the open chunk, the summary and the footer are lost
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

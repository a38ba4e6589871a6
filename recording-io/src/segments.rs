//! Recordings in segments: a logger that rolls over (by time or size) or restarts writes
//! `<stem>-1.<ext>`, `<stem>-2.<ext>`, ... beside its first file, each naming the one before it
//! in its `mpf.run` metadata (`previous_segment`). Readers given the first file read the chain.

use crate::reader::{stream_messages, stream_messages_hashed, ReadError, Recording};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// How much of a file's start holds its `mpf.run` metadata (written right after the header).
const HEAD_BYTES: u64 = 256 * 1024;

/// The `mpf.run` metadata of a recording, read from its first bytes only (empty if none).
pub fn run_metadata(path: &Path) -> BTreeMap<String, String> {
    let mut head = Vec::new();
    let read = std::fs::File::open(path).and_then(|f| f.take(HEAD_BYTES).read_to_end(&mut head));
    let mut found = BTreeMap::new();
    if read.is_ok() {
        crate::bounded::for_each_side_record(&head, |record| {
            if let mcap::records::Record::Metadata(m) = record {
                if m.name == "mpf.run" && found.is_empty() {
                    found = m.metadata;
                }
            }
        });
    }
    found
}

/// `<stem>-<n>.<ext>` beside `first`.
fn numbered(first: &Path, n: u32) -> PathBuf {
    let stem = first.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = first.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    first.with_file_name(format!("{stem}-{n}{ext}"))
}

/// The segments of the recording that starts at `first`, in order: `first`, then each sibling
/// `<stem>-<n>` of the same run whose `previous_segment` is the segment before it. A file of
/// another run that happens to sit beside it (a kept earlier recording) is not followed.
pub fn segment_chain(first: &Path) -> Vec<PathBuf> {
    let mut chain = vec![first.to_path_buf()];
    let run_id = run_metadata(first).get("run_id").cloned();
    let Some(run_id) = run_id else { return chain };
    let mut n = 1;
    loop {
        let candidate = numbered(first, n);
        if !candidate.exists() {
            return chain;
        }
        n += 1;
        let meta = run_metadata(&candidate);
        let previous_name =
            meta.get("previous_segment").and_then(|p| Path::new(p).file_name().map(|f| f.to_os_string()));
        let last_name = chain.last().and_then(|l| l.file_name().map(|f| f.to_os_string()));
        if meta.get("run_id") == Some(&run_id) && previous_name.is_some() && previous_name == last_name {
            chain.push(candidate);
        }
    }
}

/// [`crate::read_recording`] of every segment of the recording starting at `first`: messages
/// in segment order, metadata and attachments of later segments over earlier ones (the last
/// segment's `mpf.logger` counts cover the whole recording), the first damage found.
pub fn read_session(first: &Path, keep: impl Fn(&str) -> bool) -> Result<Recording, ReadError> {
    let chain = segment_chain(first);
    let mut session = crate::read_recording(&chain[0], &keep)?;
    for segment in &chain[1..] {
        let next = crate::read_recording(segment, &keep)?;
        session.messages.extend(next.messages);
        session.metadata.extend(next.metadata);
        session.attachments.extend(next.attachments);
        session.damage = session.damage.or(next.damage);
    }
    session.segments = chain;
    Ok(session)
}

/// [`stream_messages`] over every segment of the recording starting at `first`. Returns the
/// segments read and the first damage found.
pub fn stream_session(
    first: &Path,
    mut on_message: impl FnMut(crate::MessageRef<'_>),
) -> Result<(Vec<PathBuf>, Option<ReadError>), ReadError> {
    let chain = segment_chain(first);
    let mut damage = None;
    for segment in &chain {
        let found = stream_messages(segment, &mut on_message)?;
        damage = damage.or(found);
    }
    Ok((chain, damage))
}

/// What [`stream_session_hashed`] read: the segments, the hash of each, the first damage.
pub type HashedSession = (Vec<PathBuf>, Vec<String>, Option<ReadError>);

/// [`stream_session`] that also gives each segment's [`crate::file_hash`], computed in the
/// same pass (the file is read once).
pub fn stream_session_hashed(
    first: &Path,
    mut on_message: impl FnMut(crate::MessageRef<'_>),
) -> Result<HashedSession, ReadError> {
    let chain = segment_chain(first);
    let mut damage = None;
    let mut hashes = Vec::with_capacity(chain.len());
    for segment in &chain {
        let (found, hash) = stream_messages_hashed(segment, &mut on_message)?;
        damage = damage.or(found);
        hashes.push(hash);
    }
    Ok((chain, hashes, damage))
}

/// Where a logger writes: the configured file, or, when that exists (an earlier start of this
/// logger, or another run's recording), the first free `<stem>-<n>.<ext>` beside it. A
/// recorder never overwrites a file. Returns the path and the existing segments, oldest first.
pub fn next_segment(configured: &Path) -> (PathBuf, Vec<PathBuf>) {
    let mut existing = Vec::new();
    if !configured.exists() {
        return (configured.to_path_buf(), existing);
    }
    existing.push(configured.to_path_buf());
    let stem = configured.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = configured.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    for n in 1.. {
        let candidate = configured.with_file_name(format!("{stem}-{n}{ext}"));
        if !candidate.exists() {
            return (candidate, existing);
        }
        existing.push(candidate);
    }
    unreachable!("some segment number is free")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{RecordingWriter, WriterOptions};

    fn segment(path: &Path, run_id: &str, previous: Option<&Path>, frames: std::ops::Range<u32>) {
        let mut writer = RecordingWriter::create(path, WriterOptions::default()).unwrap();
        let mut meta = BTreeMap::from([("run_id".to_string(), run_id.to_string())]);
        if let Some(previous) = previous {
            meta.insert("previous_segment".into(), previous.display().to_string());
        }
        writer.write_metadata("mpf.run", meta).unwrap();
        for i in frames {
            let json = serde_json::json!({ "i": i });
            writer.write_json("/x", "x", b"{}", &json, u64::from(i), u64::from(i), u64::from(i)).unwrap();
        }
        writer.finish().unwrap();
    }

    #[test]
    fn a_chain_is_followed_in_order_and_another_runs_file_is_not() {
        let dir = std::env::temp_dir().join(format!("mpf-segments-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let first = dir.join("rec.mcap");
        segment(&first, "a", None, 0..3);
        // rec-1 belongs to another run (a kept earlier recording); rec-2 continues run a.
        segment(&dir.join("rec-1.mcap"), "b", None, 100..101);
        segment(&dir.join("rec-2.mcap"), "a", Some(&first), 3..5);
        segment(&dir.join("rec-3.mcap"), "a", Some(&dir.join("rec-2.mcap")), 5..6);
        let chain = segment_chain(&first);
        let names: Vec<_> = chain.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(names, ["rec.mcap", "rec-2.mcap", "rec-3.mcap"]);
        let session = read_session(&first, |_| true).unwrap();
        let sequences: Vec<u32> = session.messages.iter().map(|m| m.sequence).collect();
        assert_eq!(sequences, [0, 1, 2, 3, 4, 5]);
        assert_eq!(session.segments.len(), 3);
        let (streamed, damage) = stream_session(&first, |_| {}).unwrap();
        assert_eq!(streamed, chain);
        assert!(damage.is_none());
        // A file without run metadata is a chain of one.
        let plain = dir.join("plain.mcap");
        RecordingWriter::create(&plain, WriterOptions::default()).unwrap().finish().unwrap();
        assert_eq!(segment_chain(&plain), std::slice::from_ref(&plain));
        let _ = std::fs::remove_dir_all(&dir);
    }
}

//! The messages of a whole MCAP file in file order, its chunks decompressed on a second thread
//! while this one parses the chunk before: the replay source's read and the tables of
//! `mpf.read_recording` are bound by decompression and parsing in turn, and a machine has at
//! least two cores.
//!
//! Only a file whose records all fit inside it, with no compressed chunk over
//! [`PARALLEL_CHUNK_LIMIT`], is read this way ([`fits_whole`]); a file cut off anywhere is read
//! by [`crate::bounded::for_each_record`], which walks a chunk cut short as far as it goes.
//! Every length is bounded here as there. A chunk that does not decompress to the size it
//! declares stops the threaded read with the messages before it delivered, and the caller
//! hands the rest to the streamed reader (`reader::stream_mapped`), so a damaged file gives
//! exactly what it always gave.

use crate::bounded::{u64_at, Delivery, CHANNEL, CHUNK, MESSAGE, RECORD_LIMIT, SCHEMA};
use mcap::McapError;
use std::borrow::Cow;
use std::io::Read;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};

const MAGIC: &[u8] = b"\x89MCAP0\r\n";
const FOOTER: u8 = 0x02;
const DATA_END: u8 = 0x0F;

/// Decompressed chunks in flight between the two threads: enough to keep the decompressor
/// busy, few enough that memory stays a few MiB.
const IN_FLIGHT: usize = 4;

/// What the chunk thread hands on, in file order, with the file offset after it.
enum Block<'a> {
    /// A chunk's records, decompressed (or borrowed, when stored uncompressed).
    Records(Cow<'a, [u8]>, usize),
    /// One record outside any chunk (a schema, channel or message written unchunked).
    Record(u8, &'a [u8], usize),
    Damage(McapError),
}

/// The largest decompressed chunk read on the second thread: loggers write chunks of about 1 MiB,
/// and with [`IN_FLIGHT`] of them queued and their buffers recycled, a few such chunks bound the
/// memory even of a hostile file (a tiny chunk of zeros can declare 256 MiB). A file with a
/// larger compressed chunk is streamed.
const PARALLEL_CHUNK_LIMIT: usize = 8 << 20;

/// Whether a chunk is stored uncompressed, or declares at most [`PARALLEL_CHUNK_LIMIT`] bytes.
fn decompresses_small(chunk: &[u8]) -> bool {
    let uncompressed = u64_at(chunk, 16).and_then(|n| usize::try_from(n).ok());
    let name_len = chunk.get(28..32).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")));
    match (uncompressed, name_len) {
        (_, Some(0)) => true,
        (Some(n), Some(_)) => n <= PARALLEL_CHUNK_LIMIT,
        _ => false,
    }
}

/// Whether every record from the magic on fits inside `bytes` up to a footer (or the end): the
/// file is whole, and the threaded read gives exactly what the streamed one gives.
pub fn fits_whole(bytes: &[u8]) -> bool {
    if !bytes.starts_with(MAGIC) {
        return false;
    }
    let mut at = MAGIC.len();
    while at < bytes.len() {
        let (Some(&opcode), Some(len)) = (bytes.get(at), u64_at(bytes, at + 1)) else { return false };
        let Some(end) = usize::try_from(len).ok().filter(|l| *l <= RECORD_LIMIT).and_then(|l| (at + 9).checked_add(l))
        else {
            return false;
        };
        if end > bytes.len() || (opcode == CHUNK && !decompresses_small(&bytes[at + 9..end])) {
            return false;
        }
        if opcode == FOOTER {
            return true;
        }
        at = end;
    }
    at == bytes.len()
}

/// [`crate::bounded::for_each_record`]'s messages of a whole file (see [`fits_whole`]),
/// decompressed on a second thread. `passed` is told how far the parsing has come, first with
/// 0: [`fits_whole`]'s scan touched every record's header (and the kernel maps pages around
/// each), and none of it is needed before the parser gets there.
pub fn for_each_message_threaded(
    bytes: &[u8],
    on_message: impl FnMut(crate::bounded::StreamedMessage<'_>),
    passed: &dyn Fn(usize),
) -> Result<usize, (usize, McapError)> {
    passed(0);
    std::thread::scope(|scope| {
        let (blocks, received) = sync_channel(IN_FLIGHT);
        let (recycle, recycled) = sync_channel::<Vec<u8>>(IN_FLIGHT + 1);
        scope.spawn(move || decompress_chunks(bytes, &blocks, &recycled));
        parse_blocks(&received, &recycle, on_message, passed)
    })
}

/// The chunk thread: every top-level record in order; chunks decompressed into recycled
/// buffers. Stops at the footer, the data end, the first damage, or when the parser is gone.
fn decompress_chunks<'a>(bytes: &'a [u8], blocks: &SyncSender<Block<'a>>, recycled: &Receiver<Vec<u8>>) {
    let mut zstd = None;
    let mut at = MAGIC.len();
    while at + 9 <= bytes.len() {
        let opcode = bytes[at];
        let len = u64_at(bytes, at + 1).and_then(|l| usize::try_from(l).ok()).unwrap_or(usize::MAX);
        let Some(body) = (at + 9).checked_add(len).and_then(|end| bytes.get(at + 9..end)) else { break };
        let end = at + 9 + len;
        let block = match opcode {
            FOOTER | DATA_END => break,
            CHUNK => match chunk_records(body, recycled.try_recv().unwrap_or_default(), &mut zstd) {
                Ok(records) => Block::Records(records, end),
                Err(e) => Block::Damage(e),
            },
            SCHEMA | CHANNEL | MESSAGE => Block::Record(opcode, body, end),
            _ => {
                at = end;
                continue;
            }
        };
        let damaged = matches!(block, Block::Damage(_));
        if blocks.send(block).is_err() || damaged {
            return;
        }
        at = end;
    }
}

/// A chunk's records: its header read with every length checked, its records decompressed into
/// `buffer` to exactly the size it declares.
fn chunk_records<'a>(
    chunk: &'a [u8],
    mut buffer: Vec<u8>,
    zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
) -> Result<Cow<'a, [u8]>, McapError> {
    let too_large = || McapError::RecordTooLarge { opcode: CHUNK, len: chunk.len() as u64 };
    let uncompressed = u64_at(chunk, 16).and_then(|n| usize::try_from(n).ok()).ok_or_else(too_large)?;
    let name_len = chunk.get(28..32).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize);
    let name_end = name_len.and_then(|n| 32usize.checked_add(n)).ok_or_else(too_large)?;
    let compression = chunk.get(32..name_end).ok_or_else(too_large)?;
    let records_len = u64_at(chunk, name_end).and_then(|n| usize::try_from(n).ok()).ok_or_else(too_large)?;
    let records =
        (name_end + 8).checked_add(records_len).and_then(|end| chunk.get(name_end + 8..end)).ok_or_else(too_large)?;
    if compression.is_empty() {
        // Stored as they are: the declared size is not needed (the streamed reader ignores it).
        return Ok(Cow::Borrowed(records));
    }
    if uncompressed > PARALLEL_CHUNK_LIMIT {
        return Err(too_large());
    }
    buffer.clear();
    buffer.reserve(uncompressed);
    match compression {
        b"zstd" => {
            let decompressor = match zstd {
                Some(d) => d,
                None => zstd.insert(zstd::bulk::Decompressor::new().map_err(McapError::Io)?),
            };
            decompressor.decompress_to_buffer(records, &mut buffer).map_err(McapError::Io)?;
        }
        b"lz4" => {
            let mut decoder = lz4::Decoder::new(records).map_err(McapError::Io)?;
            // At most what the chunk declares, and one byte more to see it lied.
            decoder.by_ref().take(uncompressed as u64 + 1).read_to_end(&mut buffer).map_err(McapError::Io)?;
        }
        other => return Err(McapError::UnsupportedCompression(String::from_utf8_lossy(other).into_owned())),
    }
    if buffer.len() != uncompressed {
        return Err(McapError::DecompressionError(format!(
            "a chunk declares {uncompressed} bytes and decompresses to {}",
            buffer.len()
        )));
    }
    Ok(Cow::Owned(buffer))
}

/// The parsing thread (the caller's): every block's records in order, as
/// `for_each_record` delivers them; a chunk's buffer goes back to be reused.
fn parse_blocks(
    blocks: &Receiver<Block<'_>>,
    recycle: &SyncSender<Vec<u8>>,
    mut on_message: impl FnMut(crate::bounded::StreamedMessage<'_>),
    passed: &dyn Fn(usize),
) -> Result<usize, (usize, McapError)> {
    let mut delivery = Delivery::default();
    for block in blocks {
        match block {
            Block::Records(records, end) => {
                let mut at = 0usize;
                while at < records.len() {
                    let overrun =
                        || (delivery.delivered, McapError::RecordTooLarge { opcode: CHUNK, len: records.len() as u64 });
                    let opcode = records[at];
                    let len = u64_at(&records, at + 1).and_then(|l| usize::try_from(l).ok()).ok_or_else(overrun)?;
                    let data = (at + 9).checked_add(len).and_then(|e| records.get(at + 9..e)).ok_or_else(overrun)?;
                    delivery.record(opcode, data, &mut on_message)?;
                    at += 9 + len;
                }
                passed(end);
                if let Cow::Owned(buffer) = records {
                    let _ = recycle.try_send(buffer);
                }
            }
            Block::Record(opcode, data, end) => {
                delivery.record(opcode, data, &mut on_message)?;
                passed(end);
            }
            Block::Damage(e) => return Err((delivery.delivered, e)),
        }
    }
    Ok(delivery.delivered)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{RecordingWriter, WriterOptions};
    use bus_types::{BusJson, MocapFrame, TopicType, TraceHeader};

    fn recording(test: &str, compression: Option<mcap::Compression>, frames: u64) -> Vec<u8> {
        let dir = std::env::temp_dir().join(format!("mpf-parallel-{test}-{}-{compression:?}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.mcap");
        let options = WriterOptions { compression, chunk_size: 4096, ..Default::default() };
        let mut writer = RecordingWriter::create(&path, options).unwrap();
        for n in 0..frames {
            let frame = MocapFrame { frame_number: n, trace: TraceHeader::new(n, 1_000 + n), ..Default::default() };
            writer.write_sample("source.mocap", TopicType::MocapFrame, &frame.to_json(), 1_000 + n).unwrap();
        }
        writer.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        bytes
    }

    /// Each message's topic, log time and payload, and how the read ended.
    type Read = (Vec<(String, u64, Vec<u8>)>, Result<usize, String>);

    fn streamed(bytes: &[u8]) -> Read {
        let mut out = Vec::new();
        let r = crate::bounded::for_each_message(bytes, |m| {
            out.push((m.channel.channel.topic.clone(), m.log_time, m.data.to_vec()))
        });
        (out, r.map_err(|e| e.1.to_string()))
    }

    fn threaded(bytes: &[u8]) -> Read {
        let mut out = Vec::new();
        let r = for_each_message_threaded(
            bytes,
            |m| out.push((m.channel.channel.topic.clone(), m.log_time, m.data.to_vec())),
            &|_| {},
        );
        (out, r.map_err(|e| e.1.to_string()))
    }

    #[test]
    fn every_compression_reads_as_the_streamed_reader_reads_it() {
        for compression in [Some(mcap::Compression::Zstd), Some(mcap::Compression::Lz4), None] {
            let bytes = recording("same", compression, 3000);
            assert!(fits_whole(&bytes), "{compression:?}");
            let (expected, result) = streamed(&bytes);
            assert_eq!(result, Ok(3000));
            assert_eq!(threaded(&bytes), (expected, Ok(3000)), "{compression:?}");
        }
    }

    #[test]
    fn a_cut_file_is_not_whole_and_a_lying_chunk_is_damage_after_the_messages_before_it() {
        let bytes = recording("damage", Some(mcap::Compression::Zstd), 3000);
        assert!(!fits_whole(&bytes[..bytes.len() / 2]), "a cut file goes to the streamed reader");
        assert!(!fits_whole(b"not an mcap file"));
        // The second chunk's declared size, one byte more than its records decompress to.
        let first = MAGIC.len() + 9 + u64_at(&bytes, MAGIC.len() + 1).unwrap() as usize;
        let mut chunks = Vec::new();
        let mut at = first;
        while at + 9 <= bytes.len() && chunks.len() < 2 {
            if bytes[at] == CHUNK {
                chunks.push(at);
            }
            at += 9 + u64_at(&bytes, at + 1).unwrap() as usize;
        }
        let mut lying = bytes.clone();
        let size_at = chunks[1] + 9 + 16;
        let size = u64_at(&lying, size_at).unwrap() + 1;
        lying[size_at..size_at + 8].copy_from_slice(&size.to_le_bytes());
        let (messages, result) = threaded(&lying);
        assert!(result.as_ref().is_err_and(|e| e.contains("decompresses to")), "{result:?}");
        let (whole, _) = streamed(&bytes);
        assert!(!messages.is_empty() && messages.len() < whole.len());
        assert_eq!(messages[..], whole[..messages.len()], "what came before the damage, as it was");
        // What a reader of files gets: the threaded read, then the streamed reader past what it
        // delivered, exactly what the streamed reader alone gives.
        let mut out = Vec::new();
        let result = crate::reader::stream_records(
            &lying,
            &mut |m| out.push((m.channel.channel.topic.clone(), m.log_time, m.data.to_vec())),
            &|_| {},
        );
        assert_eq!((out, result.map_err(|e| e.1.to_string())), streamed(&lying));
        // A compressed chunk declaring more than the limit is streamed, not read ahead.
        let mut huge = bytes.clone();
        huge[size_at..size_at + 8].copy_from_slice(&(PARALLEL_CHUNK_LIMIT as u64 + 1).to_le_bytes());
        assert!(fits_whole(&bytes) && !fits_whole(&huge));
    }
}

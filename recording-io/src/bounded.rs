//! The messages of an MCAP buffer in file order, with every record length bounded.
//!
//! The mcap crate's `MessageStream` reads with no length limit: a corrupt length, of a chunk
//! or of a record inside one, made it reserve what the bytes said (exabytes) and abort the
//! process, which no `Result` can catch (found by fuzzing `read_recording`). Here the same
//! sans-io reader runs with a limit, so such a file is damage like any other. Inside a record,
//! a string's declared length is also believed by the parser (a 2 GiB reservation for a
//! corrupt metadata name, found the same way): only the records we use are parsed, and only
//! once every length they declare fits the record.

use mcap::records::{Channel, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;
use std::collections::HashMap;
use std::sync::Arc;

/// The longest record (and decompressed chunk) believed: far above what a logger writes
/// (chunks of about 1 MiB), far below what would exhaust memory.
pub const RECORD_LIMIT: usize = 256 << 20;

/// A schema as read.
#[derive(Debug)]
pub struct StreamedSchema {
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A channel as read, with its schema.
#[derive(Debug)]
pub struct StreamedChannel {
    pub channel: Channel,
    pub schema: Option<Arc<StreamedSchema>>,
    /// The bus type its schema names, found once per channel (not once per message).
    pub topic_type: Option<bus_types::TopicType>,
}

/// One message as it streams past.
#[derive(Debug)]
pub struct StreamedMessage<'a> {
    pub channel: &'a StreamedChannel,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
}

/// One field of a record's layout, for [`fits`].
#[derive(Clone, Copy)]
enum Field {
    Fixed(usize),
    /// A u32 length and that many bytes (strings, schema data).
    Bytes32,
    /// A u64 length and that many bytes (attachment data).
    Bytes64,
    /// A u32 byte length and that many bytes of string pairs (a string map).
    Map32,
}

pub(crate) const SCHEMA: u8 = 0x03;
pub(crate) const CHANNEL: u8 = 0x04;
pub(crate) const MESSAGE: u8 = 0x05;
const ATTACHMENT: u8 = 0x09;
const METADATA: u8 = 0x0C;

/// The layout (up to its last length-prefixed field) of the records parsed here.
fn layout(opcode: u8) -> Option<&'static [Field]> {
    use Field::*;
    Some(match opcode {
        SCHEMA => &[Fixed(2), Bytes32, Bytes32, Bytes32],
        CHANNEL => &[Fixed(4), Bytes32, Bytes32, Map32],
        MESSAGE => &[Fixed(22)],
        // The data's crc follows it: the parser slices up to it before checking the data fits.
        ATTACHMENT => &[Fixed(16), Bytes32, Bytes32, Bytes64, Fixed(4)],
        METADATA => &[Bytes32, Map32],
        _ => return None,
    })
}

/// Whether every length `data` declares for `layout` fits inside it.
fn fits(data: &[u8], layout: &[Field]) -> bool {
    let read = |at: usize, n: usize| -> Option<u64> {
        let b = data.get(at..at.checked_add(n)?)?;
        Some(b.iter().rev().fold(0u64, |v, x| (v << 8) | u64::from(*x)))
    };
    let skip = |at: usize, prefix: usize| -> Option<usize> {
        let len = usize::try_from(read(at, prefix)?).ok()?;
        let end = at.checked_add(prefix)?.checked_add(len)?;
        (end <= data.len()).then_some(end)
    };
    let mut at = 0usize;
    for field in layout {
        let next = match field {
            Field::Fixed(n) => at.checked_add(*n).filter(|end| *end <= data.len()),
            Field::Bytes32 => skip(at, 4),
            Field::Bytes64 => skip(at, 8),
            Field::Map32 => skip(at, 4).filter(|&end| {
                // Every key and value inside the map's bytes.
                let mut pair = at + 4;
                while pair < end {
                    match skip(pair, 4).and_then(|v| skip(v, 4)) {
                        Some(after) if after <= end => pair = after,
                        _ => return false,
                    }
                }
                true
            }),
        };
        match next {
            Some(end) => at = end,
            None => return false,
        }
    }
    true
}

/// A record the reader gave, parsed if it is one of `wanted` and its lengths fit.
pub(crate) fn parse_wanted<'a>(opcode: u8, data: &'a [u8], wanted: &[u8]) -> Result<Option<Record<'a>>, McapError> {
    if !wanted.contains(&opcode) {
        return Ok(None);
    }
    if !layout(opcode).is_some_and(|l| fits(data, l)) {
        // (a record whose declared contents overrun it is the same damage as an overlong record)
        return Err(McapError::RecordTooLarge { opcode, len: data.len() as u64 });
    }
    mcap::parse_record(opcode, data).map(Some)
}

/// Calls `on_record` for every metadata and attachment record outside the chunks (which are
/// not decompressed), until the end or the first damage.
pub fn for_each_side_record(bytes: &[u8], mut on_record: impl FnMut(Record<'_>)) {
    let options = LinearReaderOptions::default()
        .with_skip_end_magic(true)
        .with_emit_chunks(true)
        .with_record_length_limit(bytes.len().min(RECORD_LIMIT));
    let mut reader = LinearReader::new_with_options(options);
    let mut rest = bytes;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let len = need.min(rest.len());
                reader.insert(len).copy_from_slice(&rest[..len]);
                reader.notify_read(len);
                rest = &rest[len..];
            }
            Ok(LinearReadEvent::Record { opcode, data }) => match parse_wanted(opcode, data, &[METADATA, ATTACHMENT]) {
                Ok(Some(record)) => on_record(record),
                Ok(None) => {}
                Err(_) => return,
            },
            Err(_) => return,
        }
    }
}

pub(crate) const CHUNK: u8 = 0x06;
const FOOTER: u8 = 0x02;

pub(crate) fn u64_at(bytes: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(bytes.get(at..at.checked_add(8)?)?.try_into().ok()?))
}

/// Where the first uncompressed chunk whose records overrun it starts (with the inner
/// record's length), if any. The mcap crate subtracts such a record's length from what is left
/// of the chunk without checking it fits: an overflow panic, or, without overflow checks, a
/// wrapped count that reads on past the chunk (found by fuzzing `read_recording`). Compressed
/// chunks are bounded by their decompressed size and are not walked here.
fn overrunning_chunk(bytes: &[u8], passed: &dyn Fn(usize)) -> Option<(usize, u64)> {
    let mut at = 8; // the magic
    loop {
        passed(at);
        let opcode = *bytes.get(at)?;
        let len = u64_at(bytes, at + 1)?;
        let body = at.checked_add(9)?;
        if opcode == FOOTER {
            return None;
        }
        if opcode == CHUNK {
            // start and end time, uncompressed size, crc, compression, records' length. The
            // reader streams a chunk's records as they arrive, so a chunk cut off by the end
            // of the file is walked as far as it goes.
            let compression_len = u32::from_le_bytes(bytes.get(body + 28..body + 32)?.try_into().ok()?) as u64;
            let records_at = (body as u64).checked_add(32 + compression_len)?;
            let records_len = u64_at(bytes, usize::try_from(records_at).ok()?)?;
            if compression_len == 0 {
                // What the reader believes is left of the chunk, record after record.
                let mut left = records_len;
                let mut inner = usize::try_from(records_at + 8).ok()?;
                while left > 0 {
                    let Some(inner_len) = u64_at(bytes, inner + 1) else { break };
                    match inner_len.checked_add(9).filter(|need| *need <= left) {
                        Some(need) => {
                            left -= need;
                            inner = inner.checked_add(usize::try_from(need).ok()?)?;
                        }
                        None => return Some((at, inner_len)),
                    }
                }
            }
        }
        at = body.checked_add(usize::try_from(len).ok()?)?;
    }
}

/// The schemas and channels read so far and the messages delivered: what both readers (this
/// streamed one and `parallel_read`'s) do with each schema, channel and message record.
#[derive(Default)]
pub(crate) struct Delivery {
    schemas: HashMap<u16, Arc<StreamedSchema>>,
    channels: HashMap<u16, StreamedChannel>,
    pub(crate) delivered: usize,
}

impl Delivery {
    /// One record: a schema or channel remembered, a message handed to `on_message`, any other
    /// record skipped; a record whose lengths do not fit, or a message of an unknown channel,
    /// is damage (with the count delivered before it).
    pub(crate) fn record(
        &mut self,
        opcode: u8,
        data: &[u8],
        on_message: &mut impl FnMut(StreamedMessage<'_>),
    ) -> Result<(), (usize, McapError)> {
        let delivered = self.delivered;
        let Some(record) = parse_wanted(opcode, data, &[SCHEMA, CHANNEL, MESSAGE]).map_err(|e| (delivered, e))? else {
            return Ok(());
        };
        match record {
            Record::Schema { header, data } => {
                let schema = StreamedSchema { name: header.name, encoding: header.encoding, data: data.into_owned() };
                self.schemas.insert(header.id, Arc::new(schema));
            }
            Record::Channel(channel) => {
                // Schema id 0 means none; an unknown one is damage.
                let schema = match channel.schema_id {
                    0 => None,
                    id => Some(
                        self.schemas
                            .get(&id)
                            .cloned()
                            .ok_or((delivered, McapError::UnknownSchema(channel.topic.clone(), id)))?,
                    ),
                };
                let topic_type = schema.as_ref().and_then(|s| bus_types::TopicType::from_name(&s.name));
                self.channels.insert(channel.id, StreamedChannel { channel, schema, topic_type });
            }
            Record::Message { header, data } => {
                let channel = self
                    .channels
                    .get(&header.channel_id)
                    .ok_or((delivered, McapError::UnknownChannel(header.sequence, header.channel_id)))?;
                on_message(StreamedMessage {
                    channel,
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: &data,
                });
                self.delivered += 1;
            }
            _ => {}
        }
        Ok(())
    }
}

/// Calls `on_message` for every message of `bytes` (an MCAP file; its end magic may be
/// missing) until the end or the first error, which is returned after the intact messages were
/// delivered. Returns the number of messages delivered.
pub fn for_each_message(
    bytes: &[u8],
    on_message: impl FnMut(StreamedMessage<'_>),
) -> Result<usize, (usize, McapError)> {
    for_each_record(bytes, on_message, |_| {}, &|_| {})
}

/// [`for_each_message`] that also hands `on_side` every metadata and attachment record (one
/// pass over the file, not two; a side record whose lengths do not fit is skipped), and tells
/// `passed` how far into `bytes` the reader is, so a mapped file can give back what is behind
/// (`passed(0)`: a scan ahead of the reader is over, nothing it touched is needed yet).
pub fn for_each_record(
    bytes: &[u8],
    mut on_message: impl FnMut(StreamedMessage<'_>),
    mut on_side: impl FnMut(Record<'_>),
    passed: &dyn Fn(usize),
) -> Result<usize, (usize, McapError)> {
    let options = LinearReaderOptions::default().with_skip_end_magic(true).with_record_length_limit(RECORD_LIMIT);
    let mut reader = LinearReader::new_with_options(options);
    // A chunk the reader cannot be trusted with ends the intact part where it starts.
    let overrun = overrunning_chunk(bytes, passed);
    // The scan touched every chunk's header (and the kernel maps pages around each): none of
    // it is needed before the reader gets there.
    passed(0);
    let mut rest = &bytes[..overrun.map_or(bytes.len(), |(at, _)| at)];
    let mut consumed = 0usize;
    let mut delivery = Delivery::default();
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let len = need.min(rest.len());
                reader.insert(len).copy_from_slice(&rest[..len]);
                reader.notify_read(len);
                rest = &rest[len..];
                consumed += len;
                passed(consumed);
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
            Err(e) => return Err((delivery.delivered, e)),
        };
        if opcode == METADATA || opcode == ATTACHMENT {
            if let Ok(Some(record)) = parse_wanted(opcode, data, &[METADATA, ATTACHMENT]) {
                on_side(record);
            }
            continue;
        }
        delivery.record(opcode, data, &mut on_message)?;
    }
    match overrun {
        Some((_, len)) => Err((delivery.delivered, McapError::RecordTooLarge { opcode: CHUNK, len })),
        None => Ok(delivery.delivered),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The input the fuzzer found: an uncompressed chunk whose one record claims more than the
    /// chunk holds (the mcap reader's length arithmetic overflowed on it).
    const OVERRUNNING_CHUNK: [u8; 83] = [
        0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a, 0x06, 0x31, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x18, 0xc6, 0x40, 0xd4, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xa7, 0x6f, 0x72, 0x69, 0x67, 0x69,
        0x6e, 0xff, 0xff, 0xff, 0xff, 0xff, 0x5b, 0xff, 0xff, 0xff, 0x80,
    ];

    #[test]
    fn an_uncompressed_chunk_whose_record_overruns_it_is_damage_not_a_panic() {
        assert!(overrunning_chunk(&OVERRUNNING_CHUNK, &|_| {}).is_some());
        // The second input: the chunk itself runs past the end of the file, and its first
        // record claims more than the chunk's records (the reader streams them as they come).
        let mut cut = vec![0u8; 0xa0];
        cut[..8].copy_from_slice(b"\x89MCAP0\r\n");
        cut[8] = CHUNK;
        cut[9..17].copy_from_slice(&0x0831u64.to_le_bytes());
        cut[0x31] = 0x0a; // the records' length (10), after an empty compression name
        cut[0x39..0x42].copy_from_slice(&[0x05, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
        assert!(overrunning_chunk(&cut, &|_| {}).is_some());
        assert!(for_each_message(&cut, |_| {}).is_err());
        let result = for_each_message(&OVERRUNNING_CHUNK, |_| panic!("no message in it"));
        assert!(matches!(result, Err((0, _))), "{result:?}");

        // A real recording with uncompressed chunks reads whole; with one inner length made
        // too large, the messages before that chunk are delivered and the rest is damage.
        let path = std::env::temp_dir().join(format!("mpf-overrun-{}.mcap", std::process::id()));
        let options = crate::WriterOptions { compression: None, foxglove_views: false, ..Default::default() };
        let mut writer = crate::RecordingWriter::create(&path, options).unwrap();
        for i in 0..6u64 {
            let frame = bus_types::MocapFrame { trace: bus_types::TraceHeader::new(i, 10 + i), ..Default::default() };
            writer.write_frame("rig.mocap", &frame, 10 + i).unwrap();
            if i == 2 {
                writer.flush().unwrap();
            }
        }
        writer.finish().unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!(overrunning_chunk(&bytes, &|_| {}), None);
        assert_eq!(for_each_message(&bytes, |_| {}).unwrap(), 6);
        // The last chunk's first record: its length, past the chunk.
        let mut at = 8;
        let mut last_chunk_records = None;
        while let (Some(&opcode), Some(len)) = (bytes.get(at), u64_at(&bytes, at + 1)) {
            if opcode == FOOTER {
                break;
            }
            if opcode == CHUNK {
                let compression_len = u32::from_le_bytes(bytes[at + 9 + 28..at + 9 + 32].try_into().unwrap()) as usize;
                last_chunk_records = Some(at + 9 + 32 + compression_len + 8);
            }
            at += 9 + len as usize;
        }
        let inner = last_chunk_records.expect("the file has chunks");
        bytes[inner + 1..inner + 9].copy_from_slice(&u64::from(u32::MAX).to_le_bytes());
        assert!(overrunning_chunk(&bytes, &|_| {}).is_some());
        let mut delivered = 0;
        let result = for_each_message(&bytes, |_| delivered += 1);
        assert!(result.is_err(), "{result:?}");
        assert!(delivered >= 3, "the first chunk's messages are delivered ({delivered})");
    }

    #[test]
    fn an_attachment_without_room_for_its_crc_is_caught_before_parsing() {
        // log and create time, name "a", media type "b", 2 data bytes: then its crc.
        let mut ok = vec![0u8; 16];
        for s in [b"a", b"b"] {
            ok.extend_from_slice(&1u32.to_le_bytes());
            ok.extend_from_slice(s);
        }
        ok.extend_from_slice(&2u64.to_le_bytes());
        ok.extend_from_slice(b"xy");
        ok.extend_from_slice(&0u32.to_le_bytes());
        assert!(fits(&ok, layout(ATTACHMENT).unwrap()));
        // Found by fuzzing: the crc cut off made the parser slice backwards (a panic).
        let cut = &ok[..ok.len() - 3];
        assert!(!fits(cut, layout(ATTACHMENT).unwrap()));
        assert!(parse_wanted(ATTACHMENT, cut, &[ATTACHMENT]).is_err());
    }

    #[test]
    fn a_declared_length_past_the_record_is_caught_before_parsing() {
        // Metadata: name "ab", a map with one pair ("k", "v").
        let mut ok = Vec::new();
        ok.extend_from_slice(&2u32.to_le_bytes());
        ok.extend_from_slice(b"ab");
        ok.extend_from_slice(&10u32.to_le_bytes());
        for s in [b"k", b"v"] {
            ok.extend_from_slice(&1u32.to_le_bytes());
            ok.extend_from_slice(s);
        }
        assert!(fits(&ok, layout(METADATA).unwrap()));
        assert!(matches!(parse_wanted(METADATA, &ok, &[METADATA]), Ok(Some(Record::Metadata(_)))));
        // The name claims 2 GiB.
        let mut bad = ok.clone();
        bad[..4].copy_from_slice(&0x8800_0000u32.to_le_bytes());
        assert!(!fits(&bad, layout(METADATA).unwrap()));
        assert!(parse_wanted(METADATA, &bad, &[METADATA]).is_err());
        // A value inside the map claims more than the map holds.
        let mut inner = ok.clone();
        inner[15..19].copy_from_slice(&200u32.to_le_bytes());
        assert!(!fits(&inner, layout(METADATA).unwrap()));
    }
}

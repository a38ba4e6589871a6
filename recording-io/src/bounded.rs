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

const SCHEMA: u8 = 0x03;
const CHANNEL: u8 = 0x04;
const MESSAGE: u8 = 0x05;
const ATTACHMENT: u8 = 0x09;
const METADATA: u8 = 0x0C;

/// The layout (up to its last length-prefixed field) of the records parsed here.
fn layout(opcode: u8) -> Option<&'static [Field]> {
    use Field::*;
    Some(match opcode {
        SCHEMA => &[Fixed(2), Bytes32, Bytes32, Bytes32],
        CHANNEL => &[Fixed(4), Bytes32, Bytes32, Map32],
        MESSAGE => &[Fixed(22)],
        ATTACHMENT => &[Fixed(16), Bytes32, Bytes32, Bytes64],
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
fn parse_wanted<'a>(opcode: u8, data: &'a [u8], wanted: &[u8]) -> Result<Option<Record<'a>>, McapError> {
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

/// Calls `on_message` for every message of `bytes` (an MCAP file; its end magic may be
/// missing) until the end or the first error, which is returned after the intact messages were
/// delivered. Returns the number of messages delivered.
pub fn for_each_message(
    bytes: &[u8],
    mut on_message: impl FnMut(StreamedMessage<'_>),
) -> Result<usize, (usize, McapError)> {
    let options = LinearReaderOptions::default().with_skip_end_magic(true).with_record_length_limit(RECORD_LIMIT);
    let mut reader = LinearReader::new_with_options(options);
    let mut rest = bytes;
    let mut schemas: HashMap<u16, Arc<StreamedSchema>> = HashMap::new();
    let mut channels: HashMap<u16, StreamedChannel> = HashMap::new();
    let mut delivered = 0usize;
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let len = need.min(rest.len());
                reader.insert(len).copy_from_slice(&rest[..len]);
                reader.notify_read(len);
                rest = &rest[len..];
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
            Err(e) => return Err((delivered, e)),
        };
        let Some(record) = parse_wanted(opcode, data, &[SCHEMA, CHANNEL, MESSAGE]).map_err(|e| (delivered, e))? else {
            continue;
        };
        match record {
            Record::Schema { header, data } => {
                let schema = StreamedSchema { name: header.name, encoding: header.encoding, data: data.into_owned() };
                schemas.insert(header.id, Arc::new(schema));
            }
            Record::Channel(channel) => {
                // Schema id 0 means none; an unknown one is damage.
                let schema = match channel.schema_id {
                    0 => None,
                    id => Some(
                        schemas
                            .get(&id)
                            .cloned()
                            .ok_or((delivered, McapError::UnknownSchema(channel.topic.clone(), id)))?,
                    ),
                };
                channels.insert(channel.id, StreamedChannel { channel, schema });
            }
            Record::Message { header, data } => {
                let channel = channels
                    .get(&header.channel_id)
                    .ok_or((delivered, McapError::UnknownChannel(header.sequence, header.channel_id)))?;
                on_message(StreamedMessage {
                    channel,
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: &data,
                });
                delivered += 1;
            }
            _ => {}
        }
    }
    Ok(delivered)
}

#[cfg(test)]
mod tests {
    use super::*;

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

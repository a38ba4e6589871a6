//! The messages of an MCAP buffer in file order, with every record length bounded.
//!
//! The mcap crate's `MessageStream` reads with no length limit: a corrupt length, of a chunk
//! or of a record inside one, made it reserve what the bytes said (exabytes) and abort the
//! process, which no `Result` can catch (found by fuzzing `read_recording`). Here the same
//! sans-io reader runs with a limit, so such a file is damage like any other.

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

/// Calls `on_message` for every message of `bytes` (an MCAP file; its end magic may be
/// missing) until the end or the first error, which is returned after the intact messages were
/// delivered. Returns the number of messages delivered.
pub fn for_each_message(bytes: &[u8], mut on_message: impl FnMut(StreamedMessage<'_>)) -> Result<usize, (usize, McapError)> {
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
        match mcap::parse_record(opcode, data).map_err(|e| (delivered, e))? {
            Record::Schema { header, data } => {
                let schema = StreamedSchema { name: header.name, encoding: header.encoding, data: data.into_owned() };
                schemas.insert(header.id, Arc::new(schema));
            }
            Record::Channel(channel) => {
                // Schema id 0 means none; an unknown one is damage.
                let schema = match channel.schema_id {
                    0 => None,
                    id => Some(schemas.get(&id).cloned().ok_or((delivered, McapError::UnknownSchema(channel.topic.clone(), id)))?),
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

//! MCAP recordings: what the logger writes, what replay and evaluation read.
//!
//! - [`RecordingWriter`]: one channel per bus topic (protobuf by default, JSON per writer:
//!   [`SampleEncoding`]; every reader reads both through [`decode_sample`]), plus Foxglove well-known
//!   views (`/tf` transforms, `PoseInFrame` poses, the predicted grasp as a marker; the Foxglove
//!   SDK's types, protobuf-encoded) so a file opens in Foxglove's 3D panel.
//!   Chunks are closed by [`RecordingWriter::flush`] so a killed writer loses only the tail.
//!   [`BackgroundFrameWriter`] runs one on its own thread for bulk writes (imports).
//! - [`read_recording`]: every message of a file in order; a truncated file yields its intact
//!   part together with a [`ReadError`] saying where it broke.
//! - [`read_session`] / [`stream_session`]: the same over every segment of a recording a
//!   logger rolled over or restarted (`segments`).
//! - [`read_sample_tables`]: every mpf channel as the raw bytes of its samples, with their
//!   layout (what `mpf.read_recording` in Python maps as NumPy structured arrays).
//! - Files are mapped, not read into memory (`mapped`): a streaming pass gives back the pages
//!   behind it, so its resident memory is flat whatever the file's size.
//!
//! Conventions (see `mcap-foxglove.md` in the reference notes): `log_time` = when recorded,
//! `publish_time` = capture time, `sequence` = the source frame's sequence number, message
//! `timestamp` = capture time on every view of one frame.

mod background;
mod bounded;
mod encoding;
mod mapped;
mod parallel_read;
mod prefix_file;
mod reader;
mod recover;
mod segments;
mod tables;
#[cfg(feature = "views")]
mod views;
mod writer;

pub use background::BackgroundFrameWriter;
pub use encoding::{decode_as, decode_json_view, decode_sample, topic_type_of, SampleEncoding, SampleError};
pub use mapped::resident_kb;
pub use reader::{
    file_hash, read_recording, read_recording_bytes, stream_message_bytes, stream_messages, stream_messages_hashed,
    MessageRef, ReadError, RecordedMessage, Recording,
};
pub use recover::{recover, RecoverError, Recovered};
pub use segments::{next_segment, read_session, run_metadata, segment_chain, stream_session, stream_session_hashed};
pub use tables::{read_sample_tables, BadSample, LslTable, SampleTable, SampleTables, TablesError, LSL_SAMPLE_SCHEMA};
#[cfg(feature = "views")]
pub use views::{views_of, views_of_bytes, TfFrames, View, ViewMessage};
pub use writer::{has_views, RecordingWriter, WriteError, WriterOptions};

/// The MCAP topic of a bus topic (`source.mocap` -> `/source/mocap`).
pub fn mcap_topic(bus_topic: &str) -> String {
    format!("/{}", bus_topic.replace('.', "/"))
}

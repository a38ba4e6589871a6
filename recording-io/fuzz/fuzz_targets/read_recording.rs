//! Recordings come from outside (another lab's session, a killed logger, a disk that went bad):
//! reading one never panics; what it yields is the intact part, and every payload of our
//! schemas either decodes or is refused with an error, as the replay source and `mpf train`
//! decode them. Half the inputs corrupt a small valid recording's bytes (one byte changed, or
//! the file cut), so the fuzzer reaches past the header into chunks, records and payloads.
#![no_main]

use bus_types::{BusJson, MocapFrame, TopicType, TrialAnnotation};
use libfuzzer_sys::fuzz_target;
use std::path::Path;
use std::sync::OnceLock;

/// A small valid recording with every record kind the readers meet: schemas and channels of
/// our types, frames and a trial annotation in zstd chunks, metadata and an attachment (the
/// reader passes the Foxglove views' channels through as opaque bytes, like any foreign channel;
/// this build leaves the views out, see Cargo.toml). Small (a few KiB), so each execution is cheap and the mutations land in chunks,
/// records and payloads rather than in bulk data.
fn valid_recording() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let path = std::env::temp_dir().join(format!("mpf-fuzz-seed-{}.mcap", std::process::id()));
        let options = recording_io::WriterOptions { foxglove_views: false, ..Default::default() };
        let mut writer = recording_io::RecordingWriter::create(&path, options).unwrap();
        writer.write_metadata("mpf.run", [("run_id".to_string(), "fuzz".to_string())].into()).unwrap();
        let trial = TrialAnnotation { rest_start_ns: 1, reach_start_ns: 2, contact_ns: 3, end_ns: 4, ..Default::default() };
        writer.write_sample("rig.trials", TopicType::TrialAnnotation, &trial.to_json(), 1).unwrap();
        for i in 0..4u64 {
            let frame = MocapFrame { trace: bus_types::TraceHeader::new(i, 10 + i), n_bodies: 1, ..Default::default() };
            writer.write_sample("rig.mocap", TopicType::MocapFrame, &frame.to_json(), 10 + i).unwrap();
            if i == 1 {
                writer.flush().unwrap();
            }
        }
        writer.attach("summaries/x.md", "text/markdown", b"# x", 20).unwrap();
        writer.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        bytes
    })
}

fuzz_target!(|data: &[u8]| {
    let bytes: Vec<u8> = match data.split_first() {
        Some((&mode, rest)) if mode % 2 == 0 && rest.len() >= 4 => {
            let mut bytes = valid_recording().to_vec();
            let at = u32::from_le_bytes([rest[0], rest[1], rest[2], rest[3]]) as usize % bytes.len();
            match rest.get(4) {
                Some(&value) => bytes[at] = value,
                None => bytes.truncate(at),
            }
            bytes
        }
        _ => data.to_vec(),
    };
    // In memory: what `read_recording` does after its one read of the file.
    let Ok(recording) = recording_io::read_recording_bytes(Path::new("fuzz.mcap"), &bytes, |_| true) else { return };
    for message in &recording.messages {
        let Ok(json) = serde_json::from_slice::<serde_json::Value>(&message.data) else { continue };
        let schema = message.schema_name.as_str();
        if schema == TopicType::MocapFrame.type_name() {
            drop(MocapFrame::from_json(&json));
        } else if schema == TopicType::TrialAnnotation.type_name() {
            drop(TrialAnnotation::from_json(&json));
        }
    }
});

//! Recordings come from outside (another lab's session, a killed logger, a disk that went bad):
//! reading one never panics; what it yields is the intact part, and every payload of our
//! schemas either decodes or is refused with an error, as the replay source and `mpf train`
//! decode them. Half the inputs corrupt a valid recording's bytes (one byte changed, or the file
//! cut), so the fuzzer reaches past the header into chunks, records and payloads.
#![no_main]

use bus_types::{BusJson, MocapFrame, TopicType, TrialAnnotation};
use libfuzzer_sys::fuzz_target;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn valid_recording() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let small = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../recordings/small.mcap");
        let bytes = std::fs::read(small).unwrap();
        // The first 64 KiB: a header, schemas, channels and a few chunks of frames and trials.
        bytes[..bytes.len().min(64 * 1024)].to_vec()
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

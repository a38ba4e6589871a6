//! A capture session's recording, written and read back: the capture console's recorder
//! (every frame, each accepted trial's annotation, every decision, the protocol; resumable),
//! and a recording annotated after the fact (its frames read, corrections applied, the annotated
//! copy and its review written). The protocol's rules are `capture-protocol`'s (pure); this crate
//! owns the files.

mod annotated;
mod recorder;
mod review;

pub use annotated::{
    apply_fixes, check_existing, read_session_frames, write_annotated_copy, AnnotatedCopy, SessionFrames,
};
pub use recorder::{decision_json, SessionRecorder, DECISIONS_TOPIC, DECISION_SCHEMA};
pub use review::write_review;

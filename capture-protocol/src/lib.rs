//! A lab's capture protocol and the annotation of a session's trials.
//!
//! - [`Protocol`]: a TOML file naming the subjects, objects (the shipped catalogue plus a lab's
//!   own), pre-shapes, repetitions and order of a capture session, expanded to the list of
//!   trials in the order they are run. Errors name file:line:column.
//! - [`annotate`]: the reaches of a recorded session found from kinematics and labelled with
//!   the protocol's trials in order, with every doubt flagged for a person to review.
//!
//! Pure: no files are read here but the ones handed in as text.

mod annotate;
mod protocol;

pub use annotate::{annotate, AnnotateOptions, Annotated, Flag, FoundTrial, Frames, SessionTrack};
pub use protocol::{Order, PlannedTrial, Protocol, ProtocolError};

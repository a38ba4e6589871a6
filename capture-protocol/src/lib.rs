//! A lab's capture protocol and the annotation of a session's trials.
//!
//! - [`Protocol`]: a TOML file naming the subjects, objects (the shipped catalogue plus a lab's
//!   own), pre-shapes, repetitions and order of a capture session, expanded to the list of
//!   trials in the order they are run. Errors name file:line:column.
//! - [`annotate`]: the reaches of a recorded session found from kinematics and labelled with
//!   the protocol's trials in order, with every doubt flagged for a person to review.
//! - [`Console`]: the same, live, one trial at a time, with the operator's decisions (accept,
//!   flag, redo, skip, pause): the logic of `mpf session`'s capture console.
//!
//! Pure: no files are read here but the ones handed in as text.

mod annotate;
mod console;
mod labels;
mod protocol;

pub use annotate::{annotate, AnnotateOptions, Annotated, Flag, FoundTrial, Frames, SessionTrack};
pub use console::{
    scripted_decision, Console, ConsoleOptions, Decided, Decision, DecisionRecord, PendingReach, Phase, Refusal,
    ResumePoint, Tally,
};
pub use labels::{trial_annotation, BodyTrack, UnusableTrack};
pub use protocol::{Order, PlannedTrial, Protocol, ProtocolError};

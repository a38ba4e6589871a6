//! What the operator decides of a reach, what each decision leaves in the recording, and the
//! tally a resumed session starts from.

use crate::annotate::{Flag, Frames};
use crate::protocol::PlannedTrial;

/// What the operator can do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Keep the reach as the current trial.
    Accept,
    /// Keep it, marked for review.
    Flag,
    /// Discard the reach; the same trial is asked again.
    Redo,
    /// The current planned trial is left out; a reach waiting for a decision becomes the next
    /// trial's.
    Skip,
    Pause,
    Resume,
}

impl Decision {
    pub const ALL: [Decision; 6] =
        [Decision::Accept, Decision::Flag, Decision::Redo, Decision::Skip, Decision::Pause, Decision::Resume];

    pub fn code(self) -> &'static str {
        match self {
            Decision::Accept => "accept",
            Decision::Flag => "flag",
            Decision::Redo => "redo",
            Decision::Skip => "skip",
            Decision::Pause => "pause",
            Decision::Resume => "resume",
        }
    }

    pub fn from_code(code: &str) -> Option<Decision> {
        Decision::ALL.into_iter().find(|d| d.code() == code)
    }
}

/// A complete reach waiting for the operator.
#[derive(Debug, Clone, PartialEq)]
pub struct PendingReach {
    pub planned: PlannedTrial,
    /// Indices into the held frames.
    pub frames: Frames,
    pub flags: Vec<Flag>,
    pub reach_start_ns: u64,
    pub contact_ns: u64,
}

impl PendingReach {
    pub fn reach_s(&self) -> f64 {
        (self.contact_ns - self.reach_start_ns) as f64 / 1e9
    }
}

/// One decision, as the recording keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct DecisionRecord {
    /// Decisions of the session so far, this one included (1-based, across resumes).
    pub number: u32,
    pub decision: Decision,
    /// The planned trial it was about (none for pause and resume).
    pub planned: Option<PlannedTrial>,
    /// The reach it was about: capture times of its first frame, reach start, contact, last frame.
    pub reach_ns: Option<[u64; 4]>,
    pub flags: Vec<Flag>,
    /// The planned trial asked next (where a resumed session starts).
    pub next_planned: u32,
    /// Capture time of the latest frame when it was taken.
    pub capture_ns: u64,
}

/// Why the console refused a decision now, with what the operator can do instead.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    #[error("no complete reach to {} yet", .0.code())]
    NoReach(Decision),
    #[error("every planned trial is decided")]
    AllDecided,
    #[error("decide on the waiting reach first (accept, flag, redo or skip)")]
    ReachWaiting,
    #[error("already paused")]
    AlreadyPaused,
    #[error("not paused")]
    NotPaused,
}

/// What a decision hands out to be written, in this order: the accepted trial's annotation
/// (from `frames` at the indices in `accepted`), the frames, the record.
#[derive(Debug)]
pub struct Decided<F> {
    pub record: DecisionRecord,
    pub accepted: Option<(PlannedTrial, Frames)>,
    pub frames: Vec<F>,
}

/// Counts of the session's decisions (those before a resume included).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tally {
    pub accepted: u32,
    pub flagged: u32,
    pub redone: u32,
    pub skipped: u32,
}

impl Tally {
    pub fn count(&mut self, decision: Decision) {
        match decision {
            Decision::Accept => self.accepted += 1,
            Decision::Flag => self.flagged += 1,
            Decision::Redo => self.redone += 1,
            Decision::Skip => self.skipped += 1,
            Decision::Pause | Decision::Resume => {}
        }
    }
}

/// Where a resumed session starts: the trial to ask next, the decisions taken, their tally.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ResumePoint {
    pub next_planned: u32,
    pub decisions: u32,
    pub tally: Tally,
}

/// The scripted operator of the tests and of `mpf session --unattended`: a reach after a long
/// pause is taken for the next trial (the current one was left out), one soon after the last
/// or at the last trial's object (when another is planned) is discarded as a repeat, any other doubt is kept flagged for review, the rest accepted.
pub fn scripted_decision(reach: &PendingReach) -> Decision {
    if reach.flags.iter().any(|f| matches!(f, Flag::LongPause { .. })) {
        Decision::Skip
    } else if reach.flags.iter().any(|f| matches!(f, Flag::SoonAfter { .. } | Flag::ObjectUnchanged { .. })) {
        Decision::Redo
    } else if !reach.flags.is_empty() {
        Decision::Flag
    } else {
        Decision::Accept
    }
}

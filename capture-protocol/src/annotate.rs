//! A session's trials from kinematics, labelled from the protocol.
//!
//! Reaches are found by the kinematic segmenter (`motion_field::segment`: a reach starts at
//! the last rest frame before the hand moves faster than `move_speed` for `min_movement_s`, and
//! ends at contact, the first speed minimum under `contact_fraction` of its peak, near the
//! object and closer to it than where it started; returns move away and are not reaches). The
//! i-th reach gets the protocol's i-th trial. When the counts differ, the reaches after an
//! unusually long pause are taken to follow a skipped trial, and those after an unusually
//! short one to be extra; either way the session and each doubtful trial are flagged, never
//! silently dropped or shifted.

use crate::protocol::{PlannedTrial, Protocol};
use motion_field::segment::{bridge_dropouts, kinematic_segments, movement_start, speeds, SegmenterOptions};

/// What the annotator reads of a recording: per frame, its capture time, the hand's and the
/// object's positions (world) and whether each was tracked.
#[derive(Debug, Clone, Default)]
pub struct SessionTrack {
    pub capture_ns: Vec<u64>,
    pub hand: Vec<[f64; 3]>,
    pub hand_valid: Vec<bool>,
    pub object: Vec<[f64; 3]>,
    pub object_valid: Vec<bool>,
}

/// Thresholds of the annotator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnnotateOptions {
    /// The segmenter's (defaults: rest 0.03 m/s, move 0.15 m/s for 0.15 s, contact at 5 % of
    /// the peak speed, 37.5 ms (9 frames at 240 Hz) of smoothing; chosen on the synthetic rig, see `motion_field`).
    pub segmenter: SegmenterOptions,
    /// A reach shorter or longer than this (s) is flagged.
    pub min_reach_s: f64,
    pub max_reach_s: f64,
    /// A wrist this much (m) beyond the labelled object's extent (from its base-centre origin)
    /// at contact is flagged. On the synthetic rig the wrist ends at most 9.4 cm beyond it
    /// (400 trials, seed 9), so 11 cm flags no right label there.
    pub wrist_reach_m: f64,
    /// Tracking lost within this long (s) of contact is flagged.
    pub dropout_window_s: f64,
    /// A pause this many times the median between reach starts suggests a skipped trial; one
    /// this fraction of it, an extra reach.
    pub skip_factor: f64,
    pub extra_factor: f64,
}

impl Default for AnnotateOptions {
    fn default() -> Self {
        Self {
            // Wider than the field builder's (0.45 m, 5 cm closer), so a reach that ends far off
            // is found and flagged rather than missed, and one that starts beside a large object
            // (and so gets little closer to its origin) is found at all; a return still moves
            // away from the object.
            segmenter: SegmenterOptions { near_object: 0.8, min_approach: 0.01, ..SegmenterOptions::default() },
            min_reach_s: 0.25,
            max_reach_s: 4.0,
            wrist_reach_m: 0.11,
            dropout_window_s: 0.05,
            skip_factor: 1.6,
            extra_factor: 0.6,
        }
    }
}

/// Something a person should look at.
#[derive(Debug, Clone, PartialEq)]
pub enum Flag {
    /// The session: the protocol plans `planned` trials, `found` reaches were found.
    CountMismatch {
        found: usize,
        planned: usize,
    },
    /// A planned trial no reach was found for.
    Skipped,
    /// A reach the protocol has no trial for.
    Extra,
    TooShort {
        seconds: f64,
    },
    TooLong {
        seconds: f64,
    },
    /// The wrist at contact was `distance_m` from the labelled object's origin, more than its
    /// size allows (`limit_m`): another object, or not a grasp.
    FarFromObject {
        distance_m: f64,
        limit_m: f64,
    },
    /// The hand was not tracked at some frame within the window around contact.
    DropoutAtContact,
    /// Live: this reach started `seconds` after the last accepted one, far more than the
    /// typical `typical_s`: a planned trial may have been left out.
    LongPause {
        seconds: f64,
        typical_s: f64,
    },
    /// Live: this reach started only `seconds` after the last accepted one (typically
    /// `typical_s`): a repeat, or a stray movement.
    SoonAfter {
        seconds: f64,
        typical_s: f64,
    },
    /// The hand moved (faster than the segmenter's move speed, for its minimum movement time)
    /// `seconds` before this reach's start, since it last came to rest: the true reach may
    /// have started then, and this one be a later movement of the same trial.
    MovedBeforeStart {
        seconds: f64,
    },
    /// The reaches' count matches the protocol's, but an unusually short pause (an extra
    /// reach) and an unusually long one (a missed reach) lie between `from` and `to` (planned
    /// trial numbers): the labels in between would be one off. Realigned, this reach keeps the
    /// label the pauses give it.
    Realigned {
        from: u32,
        to: u32,
    },
    /// As [`Flag::Realigned`], but no reach beside the short pause leaves a typical pause when
    /// removed: the labels between `from` and `to` are kept, and may be one off.
    MaybeShifted {
        from: u32,
        to: u32,
    },
    /// Live: the protocol asks for another object than the last trial's, but the tracked object
    /// has not moved (`moved_m`) since: a repeat of the last trial, or the old object left out.
    ObjectUnchanged {
        moved_m: f64,
    },
}

impl Flag {
    /// A short stable name (the console's status line, decision records, scripts).
    pub fn code(&self) -> &'static str {
        match self {
            Flag::CountMismatch { .. } => "count-mismatch",
            Flag::Skipped => "skipped",
            Flag::Extra => "extra",
            Flag::TooShort { .. } => "too-short",
            Flag::TooLong { .. } => "too-long",
            Flag::FarFromObject { .. } => "far-from-object",
            Flag::DropoutAtContact => "dropout-at-contact",
            Flag::LongPause { .. } => "long-pause",
            Flag::SoonAfter { .. } => "soon-after",
            Flag::ObjectUnchanged { .. } => "object-unchanged",
            Flag::MovedBeforeStart { .. } => "moved-before-start",
            Flag::Realigned { .. } => "realigned",
            Flag::MaybeShifted { .. } => "maybe-shifted",
        }
    }
}

impl std::fmt::Display for Flag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Flag::CountMismatch { found, planned } => {
                write!(f, "{found} reaches found for {planned} planned trials")
            }
            Flag::Skipped => write!(f, "no reach found for this planned trial (skipped?)"),
            Flag::Extra => write!(f, "a reach the protocol has no trial for (a redo, or a stray movement)"),
            Flag::TooShort { seconds } => write!(f, "reach too short ({seconds:.2} s)"),
            Flag::TooLong { seconds } => write!(f, "reach too long ({seconds:.2} s)"),
            Flag::FarFromObject { distance_m, limit_m } => write!(
                f,
                "the wrist ended {:.0} cm from the object's origin, more than its size allows ({:.0} cm): another object?",
                100.0 * distance_m,
                100.0 * limit_m
            ),
            Flag::DropoutAtContact => write!(f, "hand tracking lost at contact"),
            Flag::LongPause { seconds, typical_s } => write!(
                f,
                "{seconds:.1} s since the last reach (typically {typical_s:.1} s): was a trial left out? [s] gives this reach the next trial's label"
            ),
            Flag::SoonAfter { seconds, typical_s } => write!(
                f,
                "only {seconds:.1} s since the last reach (typically {typical_s:.1} s): a repeat or a stray movement? [r] discards it"
            ),
            Flag::MovedBeforeStart { seconds } => write!(
                f,
                "the hand already moved {seconds:.2} s before this reach's start: was the reach missed, and this a later movement?"
            ),
            Flag::Realigned { from, to } => write!(
                f,
                "an extra reach and a missed one between trials {from} and {to}: labels realigned by the pauses, check them"
            ),
            Flag::MaybeShifted { from, to } => write!(
                f,
                "an unusually short and an unusually long pause between trials {from} and {to}: a reach may be extra and another missed, so these labels may be one off; check them"
            ),
            Flag::ObjectUnchanged { moved_m } => write!(
                f,
                "this trial's object is another, but the tracked object moved only {:.1} cm since the last trial: a repeat of it, or the old object still out? [r] discards it",
                100.0 * moved_m
            ),
        }
    }
}

/// One trial as found: its reach (if any), its label (if any), and what is doubtful.
#[derive(Debug, Clone, PartialEq)]
pub struct FoundTrial {
    pub planned: Option<PlannedTrial>,
    /// Frame indices into the track (absent for a skipped trial).
    pub frames: Option<Frames>,
    pub flags: Vec<Flag>,
}

/// Frame indices of a trial: its first frame, reach start, contact and last frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frames {
    pub rest_start: usize,
    pub reach_start: usize,
    pub contact: usize,
    pub end: usize,
}

/// The annotation of a session.
#[derive(Debug, Clone, PartialEq)]
pub struct Annotated {
    /// In session order; skipped planned trials and extra reaches included (flagged).
    pub trials: Vec<FoundTrial>,
    /// Session-level flags (a count mismatch).
    pub flags: Vec<Flag>,
    /// Frame rate estimated from the capture times (Hz).
    pub rate_hz: f64,
}

impl Annotated {
    /// Trials that carry a label and a reach: what becomes a trial annotation.
    pub fn labelled(&self) -> impl Iterator<Item = (&PlannedTrial, &Frames, &FoundTrial)> {
        self.trials.iter().filter_map(|t| Some((t.planned.as_ref()?, t.frames.as_ref()?, t)))
    }

    /// Every trial with a flag, and the session's flags.
    pub fn flagged(&self) -> usize {
        self.trials.iter().filter(|t| !t.flags.is_empty()).count()
    }
}

pub(crate) fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

pub(crate) fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// Annotates `track` with the trials of `protocol`.
pub fn annotate(track: &SessionTrack, protocol: &Protocol, options: &AnnotateOptions) -> Annotated {
    let n = track.capture_ns.len();
    let rate_hz = if n > 1 {
        (n - 1) as f64 * 1e9 / (track.capture_ns[n - 1].saturating_sub(track.capture_ns[0])).max(1) as f64
    } else {
        0.0
    };
    let hand = bridge_dropouts(&track.hand, &track.hand_valid);
    let object = bridge_dropouts(&track.object, &track.object_valid);
    let to_object: Vec<f64> = hand.iter().zip(&object).map(|(h, o)| distance(*h, *o)).collect();
    let segments = if n > 1 { kinematic_segments(&hand, &object, rate_hz, &options.segmenter) } else { vec![] };
    let v = if n > 1 { speeds(&hand, rate_hz, options.segmenter.smoothing_s) } else { vec![] };

    // Trial boundaries: where the hand came back to rest after each contact.
    let mut rest_starts = vec![0usize];
    for pair in segments.windows(2) {
        let (this, next) = (pair[0], pair[1]);
        let moved = (this.contact..next.start).find(|&k| v[k] > options.segmenter.move_speed);
        let settled = moved.and_then(|m| (m..next.start).find(|&k| v[k] < options.segmenter.rest_speed));
        rest_starts.push(settled.unwrap_or((this.contact + next.start) / 2).max(this.contact + 1));
    }
    let reaches: Vec<Frames> = segments
        .iter()
        .enumerate()
        .map(|(i, s)| Frames {
            rest_start: rest_starts[i].min(s.start),
            reach_start: movement_start(&v, s.start),
            contact: s.contact,
            end: rest_starts.get(i + 1).map(|r| r - 1).unwrap_or(n.saturating_sub(1)),
        })
        .collect();

    let planned = &protocol.trials;
    let (slots, realigned) = align(&reaches, &track.capture_ns, planned.len(), options);
    let realigned_trials = realigned_trials(&realigned, &slots, planned);
    let mut trials = Vec::new();
    for slot in slots {
        let (planned_trial, frames) = match slot {
            Slot::Both(p, r) => (Some(planned[p]), Some(reaches[r])),
            Slot::Skipped(p) => (Some(planned[p]), None),
            Slot::Extra(r) => (None, Some(reaches[r])),
        };
        let mut flags = Vec::new();
        match (&planned_trial, &frames) {
            (Some(_), None) => flags.push(Flag::Skipped),
            (None, Some(_)) => flags.push(Flag::Extra),
            _ => {}
        }
        if let Some(f) = frames {
            flags.extend(reach_flags(track, &to_object, &f, planned_trial.as_ref(), protocol, options, rate_hz));
            flags.extend(moved_before_start(&v, &track.capture_ns, &f, options, rate_hz));
        }
        let reach = match slot {
            Slot::Both(_, r) | Slot::Extra(r) => Some(r),
            Slot::Skipped(_) => None,
        };
        if let Some(&(_, _, from, to, moved)) =
            realigned_trials.iter().find(|(lo, hi, ..)| reach.is_some_and(|r| (*lo..=*hi).contains(&r)))
        {
            flags.push(if moved { Flag::Realigned { from, to } } else { Flag::MaybeShifted { from, to } });
        }
        trials.push(FoundTrial { planned: planned_trial, frames, flags });
    }
    let mut flags = Vec::new();
    if reaches.len() != planned.len() {
        flags.push(Flag::CountMismatch { found: reaches.len(), planned: planned.len() });
    }
    Annotated { trials, flags, rate_hz }
}

/// What is doubtful about one reach labelled `planned` (if labelled): its duration, a wrist
/// farther from the object than the labelled object's size allows, tracking lost at contact.
/// `to_object[i]` is the hand's distance to the object at frame `i` of `track`.
pub(crate) fn reach_flags(
    track: &SessionTrack,
    to_object: &[f64],
    f: &Frames,
    planned: Option<&PlannedTrial>,
    protocol: &Protocol,
    options: &AnnotateOptions,
    rate_hz: f64,
) -> Vec<Flag> {
    let mut flags = Vec::new();
    let n = track.capture_ns.len();
    let seconds = (track.capture_ns[f.contact] - track.capture_ns[f.reach_start]) as f64 / 1e9;
    if seconds < options.min_reach_s {
        flags.push(Flag::TooShort { seconds });
    } else if seconds > options.max_reach_s {
        flags.push(Flag::TooLong { seconds });
    }
    if let Some(p) = planned {
        let half = protocol.catalogue.objects[p.object_id as usize].shape.half_extents();
        // The origin is at the base: the object's far corner is within its full height.
        let size = (half[0].powi(2) + half[1].powi(2) + (2.0 * half[2]).powi(2)).sqrt();
        let limit_m = size + options.wrist_reach_m;
        let distance_m = to_object[f.contact];
        if distance_m > limit_m {
            flags.push(Flag::FarFromObject { distance_m, limit_m });
        }
    }
    let window = (options.dropout_window_s * rate_hz).ceil() as usize;
    let (lo, hi) = (f.contact.saturating_sub(window), (f.contact + window).min(n - 1));
    if track.hand_valid[lo..=hi].iter().any(|valid| !valid) {
        flags.push(Flag::DropoutAtContact);
    }
    flags
}

/// A sustained movement (over `move_speed` for `min_movement_s`) between the reach's rest
/// start and its start, which the reach's own start excludes: the hand set off earlier.
fn moved_before_start(
    v: &[f64],
    capture_ns: &[u64],
    f: &Frames,
    options: &AnnotateOptions,
    rate_hz: f64,
) -> Option<Flag> {
    let sustained = ((options.segmenter.min_movement_s * rate_hz).round() as usize).max(1);
    let mut run = 0;
    let before = v.get(f.rest_start..f.reach_start.min(v.len())).unwrap_or_default();
    for (k, speed) in (f.rest_start..).zip(before) {
        run = if *speed > options.segmenter.move_speed { run + 1 } else { 0 };
        if run >= sustained {
            let moved_at = k + 1 - sustained;
            let seconds = (capture_ns[f.reach_start] - capture_ns[moved_at]) as f64 / 1e9;
            return Some(Flag::MovedBeforeStart { seconds });
        }
    }
    None
}

/// Each realignment's reach range with the planned trials of its first and last labelled reach
/// (what its flag names), and whether labels were moved.
fn realigned_trials(
    realigned: &[Realignment],
    slots: &[Slot],
    planned: &[PlannedTrial],
) -> Vec<(usize, usize, u32, u32, bool)> {
    realigned
        .iter()
        .map(|&Realignment { first: lo, last: hi, moved }| {
            let trial_of = |r: usize, last: bool| {
                let labelled = slots.iter().filter_map(|s| match s {
                    Slot::Both(p, reach) if (lo..=hi).contains(reach) => Some((*reach, planned[*p].index)),
                    _ => None,
                });
                let found = if last { labelled.max_by_key(|(r, _)| *r) } else { labelled.min_by_key(|(r, _)| *r) };
                found.map(|(_, t)| t).unwrap_or(r as u32)
            };
            (lo, hi, trial_of(lo, false), trial_of(hi, true), moved)
        })
        .collect()
}

/// With as many reaches as trials: each long pause with the short pause nearest it (reach i
/// is preceded by pause i - 1). The extra reach is one beside the short pause whose removal
/// leaves a typical pause (within a third); a reach found late also makes a short pause, but
/// removing it leaves a long one: then nothing is moved and the trials between are returned
/// as doubtful.
fn explain_pauses(
    pauses: &[f64],
    typical: f64,
    start: &dyn Fn(usize) -> f64,
    extra: &mut [bool],
    skipped_before: &mut [usize],
    options: &AnnotateOptions,
) -> Vec<Realignment> {
    let reaches = extra.len();
    let mut realigned = Vec::new();
    let after = |keep: &dyn Fn(f64) -> bool| -> Vec<usize> {
        pauses.iter().enumerate().filter(|(_, p)| keep(**p)).map(|(i, _)| i + 1).collect()
    };
    let mut short = after(&|p| p < options.extra_factor * typical);
    let long = after(&|p| p > options.skip_factor * typical);
    for l in long {
        // The short pause nearest the long one; the extra reach is one beside it whose
        // removal leaves a typical pause (within a third). A reach found late also makes a
        // short pause, but removing it leaves a long one: then nothing is moved, and the
        // trials between are flagged as possibly one off.
        let Some(nearest) = (0..short.len()).min_by_key(|&i| short[i].abs_diff(l)) else { break };
        let s = short.remove(nearest);
        let merged = |r: usize| ((start(r + 1) - start(r - 1)) - typical).abs() / typical;
        let extra_reach = [s - 1, s]
            .into_iter()
            .filter(|&r| r >= 1 && r + 1 < reaches && merged(r) < 1.0 / 3.0)
            .min_by(|&a, &b| merged(a).total_cmp(&merged(b)));
        match extra_reach {
            Some(r) => {
                extra[r] = true;
                skipped_before[l] += 1;
                realigned.push(Realignment { first: r.min(l), last: r.max(l), moved: true });
            }
            None => realigned.push(Realignment { first: s.min(l), last: s.max(l), moved: false }),
        }
    }
    realigned
}

/// Reaches (first and last index) that a short and a long pause put in doubt, and whether
/// their labels were moved by one to explain the pauses.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Realignment {
    first: usize,
    last: usize,
    moved: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Slot {
    Both(usize, usize),
    Skipped(usize),
    Extra(usize),
}

/// Pairs `reaches` with `planned` trials in order. With fewer reaches, the longest pauses
/// between reach starts (beyond `skip_factor` x the median) each hide a skipped trial; with
/// more, the reaches after the shortest pauses (under `extra_factor` x the median) are extra.
/// What the pauses cannot explain is left at the end (skipped or extra there). With as many
/// reaches as trials, a short pause and a long one together are an extra reach and a missed
/// one: each long pause with the reach beside a short pause whose removal leaves a typical
/// pause, each pair is realigned, and the reaches between them (first and last
/// reach index) are returned to be flagged.
fn align(
    reaches: &[Frames],
    capture_ns: &[u64],
    planned: usize,
    options: &AnnotateOptions,
) -> (Vec<Slot>, Vec<Realignment>) {
    // On the capture clock: a recording with frames missing still shows the pause.
    let start = |i: usize| capture_ns[reaches[i].reach_start] as f64;
    let pauses: Vec<f64> = (1..reaches.len()).map(|i| start(i) - start(i - 1)).collect();
    let typical = median(&mut pauses.clone());
    // Reach index i is preceded by pause i - 1.
    let mut skipped_before = vec![0usize; reaches.len() + 1];
    let mut extra = vec![false; reaches.len()];
    let mut realigned = Vec::new();
    if reaches.len() == planned && typical > 0.0 {
        realigned = explain_pauses(&pauses, typical, &start, &mut extra, &mut skipped_before, options);
    } else if reaches.len() < planned && typical > 0.0 {
        let mut long: Vec<(usize, f64)> = pauses
            .iter()
            .enumerate()
            .filter(|(_, p)| **p > options.skip_factor * typical)
            .map(|(i, p)| (i + 1, *p))
            .collect();
        long.sort_by(|a, b| b.1.total_cmp(&a.1));
        let mut missing = planned - reaches.len();
        for (reach, pause) in long {
            if missing == 0 {
                break;
            }
            // A pause of k typical trials hides k - 1 of them.
            let hidden = ((pause / typical).round() as usize).saturating_sub(1).clamp(1, missing);
            skipped_before[reach] += hidden;
            missing -= hidden;
        }
        skipped_before[reaches.len()] += missing;
    } else if reaches.len() > planned && typical > 0.0 {
        let mut short: Vec<(usize, f64)> = pauses
            .iter()
            .enumerate()
            .filter(|(_, p)| **p < options.extra_factor * typical)
            .map(|(i, p)| (i + 1, *p))
            .collect();
        short.sort_by(|a, b| a.1.total_cmp(&b.1));
        for (reach, _) in short.into_iter().take(reaches.len() - planned) {
            extra[reach] = true;
        }
    }
    let mut slots = Vec::new();
    let mut next_planned = 0;
    for (r, is_extra) in extra.iter().enumerate() {
        for _ in 0..skipped_before[r] {
            if next_planned < planned {
                slots.push(Slot::Skipped(next_planned));
                next_planned += 1;
            }
        }
        if *is_extra || next_planned >= planned {
            slots.push(Slot::Extra(r));
        } else {
            slots.push(Slot::Both(next_planned, r));
            next_planned += 1;
        }
    }
    for p in next_planned..planned {
        slots.push(Slot::Skipped(p));
    }
    (slots, realigned)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reach(start: usize) -> Frames {
        Frames { rest_start: start, reach_start: start, contact: start + 10, end: start + 20 }
    }

    #[test]
    fn a_long_pause_hides_a_skipped_trial_and_a_short_one_an_extra_reach() {
        let options = AnnotateOptions::default();
        let clock: Vec<u64> = (0..1000).map(|i| i * 1000).collect();
        // Reaches every 100 frames; the one at 400 follows a pause of two trials.
        let skipped: Vec<Frames> = [0, 100, 200, 400, 500].map(reach).to_vec();
        let (slots, _) = align(&skipped, &clock, 6, &options);
        assert_eq!(
            slots,
            [
                Slot::Both(0, 0),
                Slot::Both(1, 1),
                Slot::Both(2, 2),
                Slot::Skipped(3),
                Slot::Both(4, 3),
                Slot::Both(5, 4)
            ]
        );
        // A redo 30 frames after a reach is the extra one.
        let extra: Vec<Frames> = [0, 100, 130, 230, 330].map(reach).to_vec();
        let (slots, _) = align(&extra, &clock, 4, &options);
        assert_eq!(slots, [Slot::Both(0, 0), Slot::Both(1, 1), Slot::Extra(2), Slot::Both(2, 3), Slot::Both(3, 4)]);
        // Counts that match pair in order.
        assert_eq!(align(&skipped, &clock, 5, &options).0.len(), 5);
    }
}

#[cfg(test)]
mod rig_tests {
    use super::*;
    use object_catalogue::Catalogue;
    use synthetic_rig::{Session, SessionOptions, TrialRecording};

    /// A synthetic session as the annotator reads it, and its protocol.
    fn session(trials: &[TrialRecording]) -> (SessionTrack, Protocol) {
        let mut track = SessionTrack::default();
        for trial in trials {
            for frame in &trial.frames {
                track.capture_ns.push(frame.trace.capture_ns);
                track.hand.push(frame.bodies[0].pose.translation);
                track.hand_valid.push(frame.bodies[0].is_valid());
                track.object.push(frame.bodies[1].pose.translation);
                track.object_valid.push(frame.bodies[1].is_valid());
            }
        }
        (track, crate::protocol::rig_protocol(trials))
    }

    fn flags_of(annotated: &Annotated, planned: u32) -> Vec<Flag> {
        annotated
            .trials
            .iter()
            .find(|t| t.planned.is_some_and(|p| p.index == planned))
            .map(|t| t.flags.clone())
            .unwrap_or_default()
    }

    /// The reaches labelled more than 100 ms from the rig's truth (start or contact), with
    /// whether each is flagged, and the planned trials of those.
    fn off_by_over_100_ms(trials: &[TrialRecording], annotated: &Annotated, track: &SessionTrack) -> Vec<(u32, bool)> {
        annotated
            .trials
            .iter()
            .filter_map(|t| {
                let (p, f) = (t.planned?, t.frames?);
                let truth = &trials[p.index as usize].annotation;
                let off = |found: usize, truth_ns: u64| track.capture_ns[found].abs_diff(truth_ns) > 100_000_000;
                (off(f.reach_start, truth.reach_start_ns) || off(f.contact, truth.contact_ns))
                    .then_some((p.index, !t.flags.is_empty()))
            })
            .collect()
    }

    #[test]
    fn a_reach_labelled_far_from_where_the_rig_put_it_is_flagged_and_a_shift_is_realigned() {
        // Seeds where the segmenter takes a later movement for a missed reach (4: trial 0; 5:
        // trials 18 and 34), and where an extra reach and a missed one leave the count right
        // but put trials 31-35 one off (4): every such reach flagged, the shift undone.
        for seed in [4, 5] {
            let options = SessionOptions { seed, max_trials: Some(60), ..Default::default() };
            let trials: Vec<TrialRecording> = Session::new(&Catalogue::ycb(), options).unwrap().collect();
            let (track, protocol) = session(&trials);
            let annotated = annotate(&track, &protocol, &AnnotateOptions::default());
            let off = off_by_over_100_ms(&trials, &annotated, &track);
            assert!(!off.is_empty(), "seed {seed}: the case this test is about");
            assert!(off.iter().all(|(_, flagged)| *flagged), "seed {seed}: unflagged reaches off by > 100 ms: {off:?}");
            if seed == 4 {
                let shifted: Vec<u32> = off.iter().map(|(t, _)| *t).filter(|t| (31..=35).contains(t)).collect();
                assert!(shifted.is_empty(), "trials {shifted:?} still one off");
                assert!(flags_of(&annotated, 33).iter().any(|f| matches!(f, Flag::Realigned { .. })));
                assert!(flags_of(&annotated, 0).iter().any(|f| matches!(f, Flag::MovedBeforeStart { .. })));
            }
        }
    }

    #[test]
    fn hand_overs_are_found_where_the_hand_comes_to_rest_on_the_moving_object() {
        // The object moves while the receiver rests and while it reaches: a reach starts when
        // the hand itself moves, and ends where it stops relative to the object.
        let options = SessionOptions {
            seed: 31,
            max_trials: Some(80),
            scene: synthetic_rig::Scene::Handover,
            ..Default::default()
        };
        let trials: Vec<TrialRecording> = Session::new(&Catalogue::ycb(), options).unwrap().collect();
        let (track, protocol) = session(&trials);
        let annotated = annotate(&track, &protocol, &AnnotateOptions::default());
        let off = off_by_over_100_ms(&trials, &annotated, &track);
        let found = annotated.labelled().count() - off.len();
        assert!(found >= 79, "{found} of 80 hand-overs found within 100 ms; off: {off:?}, {:?}", annotated.flags);
        assert!(off.iter().all(|(_, flagged)| *flagged), "unflagged reaches off by > 100 ms: {off:?}");
    }

    #[test]
    fn every_injected_fault_is_flagged_and_the_rest_keep_their_labels() {
        let options = SessionOptions { seed: 5, max_trials: Some(30), ..Default::default() };
        let trials: Vec<TrialRecording> = Session::new(&Catalogue::ycb(), options).unwrap().collect();
        let (track, protocol) = session(&trials);
        let clean = annotate(&track, &protocol, &AnnotateOptions::default());
        assert_eq!(clean.labelled().count(), 30, "{:?}", clean.flags);
        assert!(clean.flags.is_empty());

        // A skipped trial: trial 10 never happened (its frames are gone, the clock went on).
        let mut kept: Vec<TrialRecording> = trials.clone();
        kept.remove(10);
        let (track_skipped, _) = session(&kept);
        let skipped = annotate(&track_skipped, &protocol, &AnnotateOptions::default());
        assert!(skipped.flags.contains(&Flag::CountMismatch { found: 29, planned: 30 }), "{:?}", skipped.flags);
        assert_eq!(flags_of(&skipped, 10), [Flag::Skipped], "the skip is placed where it happened");
        let labels_after: Vec<u32> = skipped.labelled().map(|(p, _, _)| p.index).filter(|i| *i > 10).collect();
        assert_eq!(labels_after, (11..30).collect::<Vec<_>>(), "the trials after it keep their labels");

        // An extra reach: trial 20 done twice (a redo right after it, later trials shifted).
        let mut redo = trials.clone();
        let mut again = trials[20].clone();
        let span = |t: &TrialRecording| t.frames.last().unwrap().trace.capture_ns - t.frames[0].trace.capture_ns;
        let shift = span(&trials[20]) + 4_166_667;
        for frame in &mut again.frames {
            frame.trace.capture_ns += shift;
        }
        for later in &mut redo[21..] {
            for frame in &mut later.frames {
                frame.trace.capture_ns += shift;
            }
        }
        redo.insert(21, again);
        let (track_redo, _) = session(&redo);
        let extra = annotate(&track_redo, &protocol, &AnnotateOptions::default());
        assert!(extra.flags.contains(&Flag::CountMismatch { found: 31, planned: 30 }), "{:?}", extra.flags);
        assert_eq!(extra.trials.iter().filter(|t| t.flags.contains(&Flag::Extra)).count(), 1);

        // A dropout at contact: the hand untracked for 60 ms around trial 5's contact.
        let mut dropped = track.clone();
        let contact = clean.labelled().find(|(p, _, _)| p.index == 5).unwrap().1.contact;
        for valid in &mut dropped.hand_valid[contact - 7..contact + 7] {
            *valid = false;
        }
        let dropout = annotate(&dropped, &protocol, &AnnotateOptions::default());
        assert!(flags_of(&dropout, 5).contains(&Flag::DropoutAtContact), "{:?}", flags_of(&dropout, 5));

        // A wrong object: the trial whose wrist ended farthest from its object, labelled with a
        // small one. (What is caught is a wrist farther off than the labelled object allows; a
        // large object mistaken for a small one, not the other way round.)
        let catalogue = Catalogue::ycb();
        let reach_of = |t: &TrialRecording| {
            let f = &t.frames[t.contact_frame];
            distance(f.bodies[0].pose.translation, f.bodies[1].pose.translation)
        };
        let tall = (0..trials.len()).max_by(|a, b| reach_of(&trials[*a]).total_cmp(&reach_of(&trials[*b]))).unwrap();
        assert!(reach_of(&trials[tall]) > 0.2, "a wrist 20 cm off its object's origin");
        let mut wrong = protocol.clone();
        wrong.trials[tall].object_id = catalogue.object("large_marker").unwrap().id;
        let relabelled = annotate(&track, &wrong, &AnnotateOptions::default());
        assert!(
            flags_of(&relabelled, tall as u32).iter().any(|f| matches!(f, Flag::FarFromObject { .. })),
            "{:?}",
            flags_of(&relabelled, tall as u32)
        );
    }
}

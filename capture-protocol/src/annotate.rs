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
use motion_field::segment::{bridge_dropouts, kinematic_segments, speeds, SegmenterOptions};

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
    /// the peak speed, 9-frame smoothing; chosen on the synthetic rig, see `motion_field`).
    pub segmenter: SegmenterOptions,
    /// A reach shorter or longer than this (s) is flagged.
    pub min_reach_s: f64,
    pub max_reach_s: f64,
    /// A wrist this much (m) beyond the labelled object's bounding sphere at contact is flagged
    /// (the wrist sits some 5-12 cm off the surface it grasps).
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
            // Wider than the field builder's 0.45 m, so a reach that ends far off is found and
            // flagged rather than missed.
            segmenter: SegmenterOptions { near_object: 0.8, ..SegmenterOptions::default() },
            min_reach_s: 0.25,
            max_reach_s: 4.0,
            wrist_reach_m: 0.15,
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

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn median(values: &mut [f64]) -> f64 {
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
    let segments = if n > 1 { kinematic_segments(&hand, &to_object, rate_hz, &options.segmenter) } else { vec![] };
    let v = if n > 1 { speeds(&hand, rate_hz, options.segmenter.smoothing) } else { vec![] };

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
            reach_start: s.start,
            contact: s.contact,
            end: rest_starts.get(i + 1).map(|r| r - 1).unwrap_or(n.saturating_sub(1)),
        })
        .collect();

    let planned = &protocol.trials;
    let slots = align(&reaches, planned.len(), options);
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
            let seconds = (track.capture_ns[f.contact] - track.capture_ns[f.reach_start]) as f64 / 1e9;
            if seconds < options.min_reach_s {
                flags.push(Flag::TooShort { seconds });
            } else if seconds > options.max_reach_s {
                flags.push(Flag::TooLong { seconds });
            }
            if let Some(p) = &planned_trial {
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
        }
        trials.push(FoundTrial { planned: planned_trial, frames, flags });
    }
    let mut flags = Vec::new();
    if reaches.len() != planned.len() {
        flags.push(Flag::CountMismatch { found: reaches.len(), planned: planned.len() });
    }
    Annotated { trials, flags, rate_hz }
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
/// What the pauses cannot explain is left at the end (skipped or extra there).
fn align(reaches: &[Frames], planned: usize, options: &AnnotateOptions) -> Vec<Slot> {
    let pauses: Vec<f64> =
        (1..reaches.len()).map(|i| (reaches[i].reach_start - reaches[i - 1].reach_start) as f64).collect();
    let typical = median(&mut pauses.clone());
    // Reach index i is preceded by pause i - 1.
    let mut skipped_before = vec![0usize; reaches.len() + 1];
    let mut extra = vec![false; reaches.len()];
    if reaches.len() < planned && typical > 0.0 {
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
    slots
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
        // Reaches every 100 frames; the one at 400 follows a pause of two trials.
        let skipped: Vec<Frames> = [0, 100, 200, 400, 500].map(reach).to_vec();
        let slots = align(&skipped, 6, &options);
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
        let slots = align(&extra, 4, &options);
        assert_eq!(slots, [Slot::Both(0, 0), Slot::Both(1, 1), Slot::Extra(2), Slot::Both(2, 3), Slot::Both(3, 4)]);
        // Counts that match pair in order.
        assert_eq!(align(&skipped, 5, &options).len(), 5);
    }
}

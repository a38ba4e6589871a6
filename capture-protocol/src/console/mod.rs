//! The capture console's logic: one planned trial at a time, its reach found live from the
//! hand's speed (the annotator's segmenter and checks, run on the frames since the last
//! trial), and the operator's decisions. Pure: frames and decisions in, what to write out;
//! the terminal, the bus and the recording belong to `mpf session`.
//!
//! A trial's frames are held until it is decided, so that an accepted trial's annotation can
//! be written before its frames (readers take frames for the trials announced before them);
//! frames nobody will annotate (while paused, a redone reach, a long wait at rest) are handed
//! back at once to be written as they are.

mod decisions;

pub use decisions::{scripted_decision, Decided, Decision, DecisionRecord, PendingReach, Refusal, ResumePoint, Tally};

use crate::annotate::{distance, median, reach_flags, AnnotateOptions, Flag, Frames, SessionTrack};
use crate::protocol::{PlannedTrial, Protocol};
use motion_field::segment::{bridge_dropouts, kinematic_segments, movement_start, speeds, SegmenterOptions};

/// Thresholds of the console.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConsoleOptions {
    /// The annotator's: the same segmenter and the same checks as `mpf annotate`.
    pub annotate: AnnotateOptions,
    /// Back at rest: after the return, the speed stays under the rest threshold this long (s).
    pub settle_s: f64,
    /// Frames at rest older than this (s) are handed out (written without annotation); the
    /// last `keep_rest_s` of rest stay for the next reach's start.
    pub max_window_s: f64,
    pub keep_rest_s: f64,
    /// Re-segment at most this often (s of capture time).
    pub update_s: f64,
    /// The pause checks (long pause: a trial left out; short: a repeat) need this many pauses
    /// between accepted reaches to know the typical one.
    pub min_pauses: usize,
    /// A new object, planned, that has moved less than this (m) since the last trial is flagged.
    pub object_moved_m: f64,
}

impl Default for ConsoleOptions {
    fn default() -> Self {
        Self {
            annotate: AnnotateOptions::default(),
            settle_s: 0.2,
            max_window_s: 20.0,
            keep_rest_s: 3.0,
            update_s: 1.0 / 30.0,
            min_pauses: 4,
            object_moved_m: 0.01,
        }
    }
}

/// Where the current trial is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    AtRest,
    Reaching,
    Contact,
    Returning,
    /// The reach is complete and waits for the operator's decision.
    BackAtRest,
    Paused,
    /// Every planned trial is decided.
    Finished,
}

impl Phase {
    /// A short stable name (the console's status line).
    pub fn code(self) -> &'static str {
        match self {
            Phase::AtRest => "at-rest",
            Phase::Reaching => "reaching",
            Phase::Contact => "contact",
            Phase::Returning => "returning",
            Phase::BackAtRest => "decide",
            Phase::Paused => "paused",
            Phase::Finished => "complete",
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Phase::AtRest => "at rest",
            Phase::Reaching => "reaching",
            Phase::Contact => "contact",
            Phase::Returning => "returning",
            Phase::BackAtRest => "back at rest: decide",
            Phase::Paused => "paused",
            Phase::Finished => "protocol complete",
        }
    }
}

/// The console: frames in, the operator's decisions in, what to write out.
pub struct Console<F> {
    protocol: Protocol,
    options: ConsoleOptions,
    next: usize,
    window: SessionTrack,
    held: Vec<F>,
    pending: Option<PendingReach>,
    phase: Phase,
    last_update_ns: u64,
    first_ns: Option<u64>,
    latest_ns: u64,
    frames_seen: u64,
    tracking: (bool, bool),
    /// Reach start of the last accepted reach, while the pacing since it is unbroken.
    last_accepted_start: Option<u64>,
    /// The object (planned id, tracked position at contact) of the last accepted reach.
    last_accepted_object: Option<(u32, [f64; 3])>,
    pauses: Vec<f64>,
    /// No frames will follow: a reach whose return has begun ends at the last frame.
    stream_ended: bool,
    decisions: u32,
    tally: Tally,
}

impl<F> Console<F> {
    pub fn new(protocol: Protocol, options: ConsoleOptions, resume: ResumePoint) -> Self {
        let mut console = Self {
            next: resume.next_planned as usize,
            protocol,
            options,
            window: SessionTrack::default(),
            held: Vec::new(),
            pending: None,
            phase: Phase::AtRest,
            last_update_ns: 0,
            first_ns: None,
            latest_ns: 0,
            frames_seen: 0,
            tracking: (false, false),
            last_accepted_start: None,
            last_accepted_object: None,
            pauses: Vec::new(),
            stream_ended: false,
            decisions: resume.decisions,
            tally: resume.tally,
        };
        if console.next >= console.protocol.trials.len() {
            console.phase = Phase::Finished;
        }
        console
    }

    pub fn protocol(&self) -> &Protocol {
        &self.protocol
    }
    pub fn phase(&self) -> Phase {
        self.phase
    }
    /// The planned trial being asked (none once every trial is decided).
    pub fn current(&self) -> Option<&PlannedTrial> {
        self.protocol.trials.get(self.next)
    }
    /// The one after it.
    pub fn upcoming(&self) -> Option<&PlannedTrial> {
        self.protocol.trials.get(self.next + 1)
    }
    pub fn pending(&self) -> Option<&PendingReach> {
        self.pending.as_ref()
    }
    /// Whether the latest frame tracked the hand and the object.
    pub fn tracking(&self) -> (bool, bool) {
        self.tracking
    }
    pub fn tally(&self) -> Tally {
        self.tally
    }
    pub fn latest_ns(&self) -> u64 {
        self.latest_ns
    }
    /// Frame rate from the capture times seen so far (Hz).
    pub fn rate_hz(&self) -> f64 {
        match self.first_ns {
            Some(first) if self.frames_seen > 1 && self.latest_ns > first => {
                (self.frames_seen - 1) as f64 * 1e9 / (self.latest_ns - first) as f64
            }
            _ => 0.0,
        }
    }

    /// A frame: its capture time and, where tracked, the hand's and the object's positions.
    /// Returns frames to write now, unannotated.
    pub fn push(&mut self, capture_ns: u64, hand: Option<[f64; 3]>, object: Option<[f64; 3]>, frame: F) -> Vec<F> {
        self.first_ns.get_or_insert(capture_ns);
        self.latest_ns = self.latest_ns.max(capture_ns);
        self.frames_seen += 1;
        self.tracking = (hand.is_some(), object.is_some());
        if matches!(self.phase, Phase::Paused | Phase::Finished) {
            return vec![frame];
        }
        let last = |v: &Vec<[f64; 3]>| v.last().copied().unwrap_or_default();
        let (hand_pos, object_pos) =
            (hand.unwrap_or_else(|| last(&self.window.hand)), object.unwrap_or_else(|| last(&self.window.object)));
        self.window.capture_ns.push(capture_ns);
        self.window.hand.push(hand_pos);
        self.window.hand_valid.push(hand.is_some());
        self.window.object.push(object_pos);
        self.window.object_valid.push(object.is_some());
        self.held.push(frame);
        if capture_ns.saturating_sub(self.last_update_ns) as f64 >= self.options.update_s * 1e9 {
            self.last_update_ns = capture_ns;
            self.update();
        }
        self.trim()
    }

    /// Rest frames beyond the window's length go out unannotated (a subject waiting, an
    /// operator away): the held frames stay bounded.
    fn trim(&mut self) -> Vec<F> {
        let span = |w: &SessionTrack| match (w.capture_ns.first(), w.capture_ns.last()) {
            (Some(a), Some(b)) => (b - a) as f64 / 1e9,
            _ => 0.0,
        };
        let long = span(&self.window) > self.options.max_window_s;
        let too_long = span(&self.window) > 2.0 * self.options.max_window_s;
        if self.pending.is_some() || !long || (self.phase != Phase::AtRest && !too_long) {
            return Vec::new();
        }
        let keep_from = self.latest_ns.saturating_sub((self.options.keep_rest_s * 1e9) as u64);
        let cut = self.window.capture_ns.partition_point(|t| *t < keep_from);
        self.release_front(cut)
    }

    fn release_front(&mut self, count: usize) -> Vec<F> {
        let w = &mut self.window;
        w.capture_ns.drain(..count);
        w.hand.drain(..count);
        w.hand_valid.drain(..count);
        w.object.drain(..count);
        w.object_valid.drain(..count);
        self.held.drain(..count).collect()
    }

    /// The stream ended (a replay's end): a reach whose return has begun is complete at the
    /// last frame, so it can still be decided.
    pub fn end_of_stream(&mut self) {
        self.update();
        if self.phase == Phase::Returning {
            self.stream_ended = true;
            self.update();
        }
    }

    /// Re-segments the held frames: the phase, and a complete reach once the hand is back at rest.
    fn update(&mut self) {
        if self.pending.is_some() || matches!(self.phase, Phase::Paused | Phase::Finished) {
            return;
        }
        let n = self.window.capture_ns.len();
        let rate = self.rate_hz();
        if n < 3 || rate <= 0.0 {
            self.phase = Phase::AtRest;
            return;
        }
        let seg = self.options.annotate.segmenter;
        let (hand, object, to_object) = self.bridged();
        let v = speeds(&hand, rate, seg.smoothing_s);
        // The window starts at rest after the last trial's return, so its first movement is
        // the reach: no need for the offline rule that a reach ends near the object and closer
        // than it started (which misses a wrist that ends beside a large object's far side);
        // where it ended is checked, and flagged, instead.
        let every_movement = SegmenterOptions { near_object: f64::INFINITY, min_approach: f64::NEG_INFINITY, ..seg };
        let segments = kinematic_segments(&hand, &object, rate, &every_movement);
        let Some(reach) = segments.first() else {
            let recent = ((0.3 * rate) as usize).max(1);
            let moving = v[n.saturating_sub(recent)..].iter().any(|s| *s > seg.move_speed);
            self.phase = if moving { Phase::Reaching } else { Phase::AtRest };
            return;
        };
        let start = movement_start(&v, reach.start);
        let settle = ((self.options.settle_s * rate).ceil() as usize).max(1);
        let moved = (reach.contact..n).find(|&k| v[k] > seg.move_speed);
        let settled = moved
            .and_then(|m| (m..n).find(|&k| k + settle <= n && v[k..k + settle].iter().all(|s| *s < seg.rest_speed)))
            .or_else(|| moved.filter(|_| self.stream_ended).map(|_| n - 1));
        self.phase = match (moved, settled) {
            (None, _) => Phase::Contact,
            (Some(_), None) => Phase::Returning,
            (Some(_), Some(end)) => {
                let frames = Frames { rest_start: 0, reach_start: start, contact: reach.contact, end };
                self.pending = Some(self.pending_reach(frames, &to_object, rate, true));
                Phase::BackAtRest
            }
        };
    }

    /// The held hand positions with tracking dropouts bridged, and the hand's distance to the
    /// (bridged) object, frame by frame.
    /// The hand's and the object's positions with dropouts bridged, and their distances.
    fn bridged(&self) -> (Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<f64>) {
        let hand = bridge_dropouts(&self.window.hand, &self.window.hand_valid);
        let object = bridge_dropouts(&self.window.object, &self.window.object_valid);
        let to_object = hand.iter().zip(&object).map(|(h, o)| distance(*h, *o)).collect();
        (hand, object, to_object)
    }

    /// The reach at `frames`, labelled with the current trial, and what is doubtful about it.
    fn pending_reach(&self, frames: Frames, to_object: &[f64], rate: f64, pace: bool) -> PendingReach {
        let planned = self.protocol.trials[self.next];
        let mut flags =
            reach_flags(&self.window, to_object, &frames, Some(&planned), &self.protocol, &self.options.annotate, rate);
        let reach_start_ns = self.window.capture_ns[frames.reach_start];
        if let (true, Some(previous)) = (pace && self.pauses.len() >= self.options.min_pauses, self.last_accepted_start)
        {
            let seconds = reach_start_ns.saturating_sub(previous) as f64 / 1e9;
            let typical_s = median(&mut self.pauses.clone());
            if seconds > self.options.annotate.skip_factor * typical_s {
                flags.push(Flag::LongPause { seconds, typical_s });
            } else if seconds < self.options.annotate.extra_factor * typical_s {
                flags.push(Flag::SoonAfter { seconds, typical_s });
            }
        }
        if let Some((_, position)) = self.last_accepted_object.filter(|(id, _)| *id != planned.object_id) {
            let moved_m = distance(position, self.window.object[frames.contact]);
            if moved_m < self.options.object_moved_m {
                flags.push(Flag::ObjectUnchanged { moved_m });
            }
        }
        PendingReach { planned, frames, flags, reach_start_ns, contact_ns: self.window.capture_ns[frames.contact] }
    }

    fn record(
        &mut self,
        decision: Decision,
        planned: Option<PlannedTrial>,
        reach: Option<&PendingReach>,
    ) -> DecisionRecord {
        self.decisions += 1;
        self.tally.count(decision);
        let reach_ns = reach.map(|r| {
            let t = &self.window.capture_ns;
            [t[r.frames.rest_start], r.reach_start_ns, r.contact_ns, t[r.frames.end]]
        });
        DecisionRecord {
            number: self.decisions,
            decision,
            planned,
            reach_ns,
            flags: reach.map(|r| r.flags.clone()).unwrap_or_default(),
            next_planned: self.next as u32,
            capture_ns: self.latest_ns,
        }
    }

    /// The operator's decision. Refused (with what to do instead) when it does not apply now.
    pub fn decide(&mut self, decision: Decision) -> Result<Decided<F>, Refusal> {
        match decision {
            Decision::Accept | Decision::Flag | Decision::Redo => {
                let Some(reach) = self.pending.take() else {
                    return Err(Refusal::NoReach(decision));
                };
                let keep = decision != Decision::Redo;
                if keep {
                    self.next += 1;
                    if let Some(previous) = self.last_accepted_start {
                        self.pauses.push(reach.reach_start_ns.saturating_sub(previous) as f64 / 1e9);
                    }
                    self.last_accepted_start = Some(reach.reach_start_ns);
                    self.last_accepted_object =
                        Some((reach.planned.object_id, self.window.object[reach.frames.contact]));
                } else {
                    // A redo breaks the pacing: the repeat comes soon after by design.
                    self.last_accepted_start = None;
                }
                let record = self.record(decision, Some(reach.planned), Some(&reach));
                let frames = self.release_front(reach.frames.end + 1);
                self.after_decision();
                Ok(Decided { record, accepted: keep.then_some((reach.planned, reach.frames)), frames })
            }
            Decision::Skip => {
                let Some(&skipped) = self.current() else { return Err(Refusal::AllDecided) };
                self.next += 1;
                self.last_accepted_start = None;
                let reach = self.pending.take();
                // The record keeps the waiting reach and its doubts: why the trial was skipped.
                let record = self.record(Decision::Skip, Some(skipped), reach.as_ref());
                let mut frames = Vec::new();
                match reach {
                    // The waiting reach is the next trial's: labelled and checked again.
                    Some(r) if self.next < self.protocol.trials.len() => {
                        let (_, _, to_object) = self.bridged();
                        self.pending = Some(self.pending_reach(r.frames, &to_object, self.rate_hz(), false));
                    }
                    Some(r) => frames = self.release_front(r.frames.end + 1),
                    None => {}
                }
                self.after_decision();
                Ok(Decided { record, accepted: None, frames })
            }
            Decision::Pause => {
                if self.pending.is_some() {
                    return Err(Refusal::ReachWaiting);
                }
                if self.phase == Phase::Paused {
                    return Err(Refusal::AlreadyPaused);
                }
                self.last_accepted_start = None;
                let frames = self.release_front(self.held.len());
                self.phase = Phase::Paused;
                Ok(Decided { record: self.record(Decision::Pause, None, None), accepted: None, frames })
            }
            Decision::Resume => {
                if self.phase != Phase::Paused {
                    return Err(Refusal::NotPaused);
                }
                self.phase = Phase::AtRest;
                self.after_decision();
                Ok(Decided { record: self.record(Decision::Resume, None, None), accepted: None, frames: Vec::new() })
            }
        }
    }

    fn after_decision(&mut self) {
        if self.next >= self.protocol.trials.len() && self.pending.is_none() {
            self.phase = Phase::Finished;
            return;
        }
        if self.pending.is_some() {
            self.phase = Phase::BackAtRest;
            return;
        }
        // The frames after the decided reach may already hold the next one.
        self.phase = Phase::AtRest;
        self.update();
    }

    /// The end of the session: every held frame, to be written unannotated (a reach still
    /// waiting for a decision is not accepted).
    pub fn finish(&mut self) -> Vec<F> {
        self.pending = None;
        self.release_front(self.held.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use object_catalogue::Catalogue;
    use synthetic_rig::{Session, SessionOptions, TrialRecording};

    use crate::protocol::rig_protocol as protocol_of;

    /// What a console run gives: per decision, the record; per accepted trial, its planned
    /// index and reach start / contact times; every frame once.
    struct Run {
        records: Vec<DecisionRecord>,
        accepted: Vec<(u32, u64, u64)>,
        frames_out: usize,
    }

    fn decide_waiting(console: &mut Console<u64>, out: &mut Run) {
        while let Some(reach) = console.pending() {
            let decided = console.decide(scripted_decision(reach)).unwrap();
            if let Some((planned, f)) = decided.accepted {
                out.accepted.push((planned.index, decided.frames[f.reach_start], decided.frames[f.contact]));
            }
            out.frames_out += decided.frames.len();
            out.records.push(decided.record);
        }
    }

    /// Streams `trials` through a console driven by the scripted operator, deciding as soon as
    /// a reach waits (a fast operator; the frames after it keep arriving either way).
    fn run(trials: &[TrialRecording], protocol: Protocol, edit: impl Fn(usize, &mut bool)) -> Run {
        let mut console: Console<u64> = Console::new(protocol, ConsoleOptions::default(), ResumePoint::default());
        let mut out = Run { records: Vec::new(), accepted: Vec::new(), frames_out: 0 };
        let mut index = 0usize;
        let mut extra_frames = 0usize;
        for trial in trials {
            for frame in &trial.frames {
                let mut hand_valid = frame.bodies[0].is_valid();
                edit(index, &mut hand_valid);
                index += 1;
                let hand = hand_valid.then_some(frame.bodies[0].pose.translation);
                let object = frame.bodies[1].is_valid().then_some(frame.bodies[1].pose.translation);
                out.frames_out += console.push(frame.trace.capture_ns, hand, object, frame.trace.capture_ns).len();
                decide_waiting(&mut console, &mut out);
            }
        }
        // The subject stays at rest after the last trial (a live stream goes on).
        if let Some(last) = trials.last().and_then(|t| t.frames.last()) {
            let (hand, object) = (last.bodies[0].pose.translation, last.bodies[1].pose.translation);
            for k in 1..=240u64 {
                let t = last.trace.capture_ns + k * 4_166_667;
                out.frames_out += console.push(t, Some(hand), Some(object), t).len();
                extra_frames += 1;
            }
            decide_waiting(&mut console, &mut out);
        }
        out.frames_out += console.finish().len();
        out.frames_out -= extra_frames;
        out
    }

    fn session(seed: u64, n: usize) -> Vec<TrialRecording> {
        let options = SessionOptions { seed, max_trials: Some(n), ..Default::default() };
        Session::new(&Catalogue::ycb(), options).unwrap().collect()
    }

    #[test]
    fn a_clean_session_is_found_timed_and_labelled_live() {
        let trials = session(11, 60);
        let frames: usize = trials.iter().map(|t| t.frames.len()).sum();
        let result = run(&trials, protocol_of(&trials), |_, _| {});
        assert_eq!(result.frames_out, frames, "every frame is handed out once");
        let kept: Vec<u32> = result.accepted.iter().map(|a| a.0).collect();
        assert!(kept.len() >= 59, "found {} of 60", kept.len());
        let mut within = 0;
        for (index, start, contact) in &result.accepted {
            let truth = &trials[*index as usize].annotation;
            assert_eq!(*index, truth.trial, "labels in order");
            let close = |a: u64, b: u64| (a as i64 - b as i64).abs() <= 50_000_000;
            within += usize::from(close(*start, truth.reach_start_ns) && close(*contact, truth.contact_ns));
        }
        assert!(within * 100 >= kept.len() * 95, "{within} of {} within 50 ms", kept.len());
    }

    #[test]
    fn injected_faults_are_flagged_and_the_scripted_operator_keeps_the_labels_right() {
        let trials = session(5, 30);
        let protocol = protocol_of(&trials);

        // A trial left out: trial 10 never happened.
        let mut kept = trials.clone();
        kept.remove(10);
        let skipped = run(&kept, protocol.clone(), |_, _| {});
        let skip = skipped.records.iter().find(|r| r.decision == Decision::Skip).expect("a skip");
        assert_eq!(skip.planned.map(|p| p.index), Some(10), "{:?}", skipped.records);
        assert!(skip.flags.iter().any(|f| matches!(f, Flag::LongPause { .. })), "{:?}", skip.flags);
        let labels: Vec<u32> = skipped.accepted.iter().map(|a| a.0).collect();
        assert_eq!(labels, (0..30).filter(|i| *i != 10).collect::<Vec<_>>());

        // A repeat: a trial done twice, right after itself (the next trial plans another object).
        let r = (20..29).find(|&i| trials[i].annotation.object_id != trials[i + 1].annotation.object_id).unwrap();
        let mut redo = trials.clone();
        let mut again = trials[r].clone();
        let span = |t: &TrialRecording| t.frames.last().unwrap().trace.capture_ns - t.frames[0].trace.capture_ns;
        let shift = span(&trials[r]) + 4_166_667;
        for frame in &mut again.frames {
            frame.trace.capture_ns += shift;
        }
        for later in &mut redo[r + 1..] {
            for frame in &mut later.frames {
                frame.trace.capture_ns += shift;
            }
        }
        redo.insert(r + 1, again);
        let repeated = run(&redo, protocol.clone(), |_, _| {});
        assert_eq!(repeated.records.iter().filter(|r| r.decision == Decision::Redo).count(), 1);
        let labels: Vec<u32> = repeated.accepted.iter().map(|a| a.0).collect();
        assert_eq!(labels, (0..30).collect::<Vec<_>>());

        // A dropout at contact: the hand lost for 60 ms around trial 5's contact.
        let offset: usize = trials[..5].iter().map(|t| t.frames.len()).sum::<usize>() + trials[5].contact_frame;
        let dropped = run(&trials, protocol.clone(), |i, valid| {
            if i + 7 > offset && i < offset + 7 {
                *valid = false;
            }
        });
        let five = dropped.records.iter().find(|r| r.planned.is_some_and(|p| p.index == 5)).unwrap();
        assert_eq!(five.decision, Decision::Flag);
        assert!(five.flags.contains(&Flag::DropoutAtContact), "{:?}", five.flags);

        // A wrong object: the reach whose wrist ended farthest off, labelled with a small object.
        let reach_of = |t: &TrialRecording| {
            let f = &t.frames[t.contact_frame];
            distance(f.bodies[0].pose.translation, f.bodies[1].pose.translation)
        };
        let far = (0..trials.len()).max_by(|a, b| reach_of(&trials[*a]).total_cmp(&reach_of(&trials[*b]))).unwrap();
        let mut wrong = protocol.clone();
        wrong.trials[far].object_id = Catalogue::ycb().object("large_marker").unwrap().id;
        let relabelled = run(&trials, wrong, |_, _| {});
        let record = relabelled.records.iter().find(|r| r.planned.is_some_and(|p| p.index == far as u32)).unwrap();
        assert!(record.flags.iter().any(|f| matches!(f, Flag::FarFromObject { .. })), "{:?}", record.flags);
    }

    #[test]
    fn decisions_that_do_not_apply_are_refused_and_pause_hands_frames_out() {
        let trials = session(3, 2);
        let mut console: Console<u32> =
            Console::new(protocol_of(&trials), ConsoleOptions::default(), ResumePoint::default());
        assert!(console.decide(Decision::Accept).unwrap_err().to_string().contains("no complete reach"));
        assert!(console.decide(Decision::Resume).is_err());
        let paused = console.decide(Decision::Pause).unwrap();
        assert_eq!(console.phase(), Phase::Paused);
        assert!(paused.frames.is_empty());
        assert_eq!(console.push(1, Some([0.0; 3]), Some([0.0; 3]), 7), vec![7], "paused: written at once");
        console.decide(Decision::Resume).unwrap();
        console.decide(Decision::Skip).unwrap();
        let last = console.decide(Decision::Skip).unwrap();
        assert_eq!(last.record.next_planned, 2);
        assert_eq!(console.phase(), Phase::Finished);
        assert!(console.decide(Decision::Skip).is_err());
        assert_eq!(console.tally(), Tally { skipped: 2, ..Default::default() });
    }
}

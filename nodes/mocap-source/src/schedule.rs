//! One clock for everything a source replays, keyed on capture time.
//!
//! An item with capture time `c` is due at `start + (c + loop_offset - base) / speed`, so the
//! proportions between frames and annotations survive any speed. Released items are re-stamped:
//! frames get `origin_seq` = frames released so far (across loops) and `capture_ns` =
//! `start + (c + loop_offset - base)`, the recorded spacing from the first release whatever the
//! speed, so every node timed on the capture clock (the estimator's 30 Hz camera and latency,
//! the transformer's object age) gives the same output at any speed; annotations have their
//! times mapped the same way. The recorded frame number is kept.

use bus_types::{MocapFrame, TraceHeader, TrialAnnotation};
use std::collections::VecDeque;
use std::time::Duration;

/// Something a source publishes.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // both are bus samples sent by value; boxing a frame would allocate per frame
pub enum SourceItem {
    Frame(MocapFrame),
    Trial(TrialAnnotation),
}

impl SourceItem {
    /// The recorded capture time.
    pub fn capture_ns(&self) -> u64 {
        match self {
            SourceItem::Frame(f) => f.trace.capture_ns,
            SourceItem::Trial(t) => t.rest_start_ns,
        }
    }
}

/// Items released per call when replaying as fast as possible, so shutdown stays responsive.
pub const FAST_BATCH: usize = 64;

/// How a source paces what it replays (`speed` in a pipeline file).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// Items are due at the recorded spacing divided by this factor (1 = real time).
    Scaled(f64),
    /// Every item is due at once, released [`FAST_BATCH`] at a time (the graph, or its
    /// backpressure, sets the rate).
    AsFastAsPossible,
}

impl Pacing {
    /// The pace a pipeline file's `speed` names: 0 (or anything not above it) is as fast as
    /// possible.
    pub fn from_speed(speed: f64) -> Pacing {
        if speed > 0.0 {
            Pacing::Scaled(speed)
        } else {
            Pacing::AsFastAsPossible
        }
    }
}

/// The pacing of a stream of items.
#[derive(Debug)]
pub struct Schedule {
    queue: VecDeque<SourceItem>,
    /// Capture time mapped to the start (the first item's).
    base_ns: Option<u64>,
    start_wall_ns: Option<u64>,
    /// Added to capture times of later loop passes.
    loop_offset_ns: u64,
    pace: Pacing,
    frames_released: u64,
    trials_released: u64,
}

impl Schedule {
    pub fn new(pace: Pacing) -> Self {
        Self {
            queue: VecDeque::new(),
            base_ns: None,
            start_wall_ns: None,
            loop_offset_ns: 0,
            pace,
            frames_released: 0,
            trials_released: 0,
        }
    }

    /// Queues items (in capture order) for the current pass.
    pub fn push(&mut self, items: impl IntoIterator<Item = SourceItem>) {
        for item in items {
            if self.base_ns.is_none() {
                self.base_ns = Some(item.capture_ns());
            }
            self.queue.push_back(item);
        }
    }

    /// Starts a new pass whose capture times continue `pass_ns` after the previous pass's.
    pub fn next_pass(&mut self, pass_ns: u64) {
        self.loop_offset_ns += pass_ns;
    }

    /// The first queued frame (what a server announces in its model definitions).
    pub fn first_frame(&self) -> Option<&MocapFrame> {
        self.queue.iter().find_map(|i| if let SourceItem::Frame(f) = i { Some(f) } else { None })
    }

    /// The next item, if any.
    pub fn peek(&self) -> Option<&SourceItem> {
        self.queue.front()
    }

    /// Items still queued.
    pub fn queued(&self) -> usize {
        self.queue.len()
    }

    /// Recorded time since the first item (across loop passes).
    fn elapsed_of(&self, capture_ns: u64) -> u64 {
        let base = self.base_ns.unwrap_or(capture_ns);
        (capture_ns + self.loop_offset_ns).saturating_sub(base)
    }

    /// When an item is due on the host clock (scaled by the pace); `None` when every item is
    /// due at once.
    fn due_at(&self, capture_ns: u64) -> Option<u64> {
        match self.pace {
            Pacing::Scaled(speed) => {
                Some(self.start_wall_ns.unwrap_or(0) + (self.elapsed_of(capture_ns) as f64 / speed) as u64)
            }
            Pacing::AsFastAsPossible => None,
        }
    }

    /// The capture time an item is stamped with: the recorded spacing from the first release.
    fn stamp_of(&self, capture_ns: u64) -> u64 {
        self.start_wall_ns.unwrap_or(0) + self.elapsed_of(capture_ns)
    }

    /// Drops the front item as if it had been released (a restarted source skipping what its
    /// earlier start sent: frame numbering continues); true if there was one.
    pub fn skip_front(&mut self) -> bool {
        match self.queue.pop_front() {
            Some(SourceItem::Frame(_)) => {
                self.frames_released += 1;
                true
            }
            Some(SourceItem::Trial(_)) => {
                self.trials_released += 1;
                true
            }
            None => false,
        }
    }

    /// Moves the front item, as queued (not re-stamped), into `out`; false when none is left.
    pub fn skip_front_into(&mut self, out: &mut Vec<SourceItem>) -> bool {
        match self.queue.pop_front() {
            Some(item) => {
                out.push(item);
                true
            }
            None => false,
        }
    }

    /// Re-anchors the clock so the front item is due at `now_ns` (after a skip, the rest keeps
    /// the recorded spacing from now on instead of coming out in a burst).
    pub fn anchor_front_at(&mut self, now_ns: u64) {
        let Some(front) = self.queue.front().map(|i| i.capture_ns()) else { return };
        let base = self.base_ns.unwrap_or(front);
        let dt = (front + self.loop_offset_ns).saturating_sub(base);
        let ahead = match self.pace {
            Pacing::Scaled(speed) => (dt as f64 / speed) as u64,
            Pacing::AsFastAsPossible => 0,
        };
        self.start_wall_ns = Some(now_ns.saturating_sub(ahead));
    }

    /// Every item due at `now_ns`, re-stamped.
    pub fn due(&mut self, now_ns: u64) -> Vec<SourceItem> {
        if self.start_wall_ns.is_none() {
            self.start_wall_ns = Some(now_ns);
        }
        let mut out = Vec::new();
        while let Some(item) = self.queue.front() {
            let due_ns = self.due_at(item.capture_ns()).unwrap_or(now_ns);
            if due_ns > now_ns || (self.pace == Pacing::AsFastAsPossible && out.len() >= FAST_BATCH) {
                break;
            }
            out.push(self.release_front().expect("front exists"));
        }
        out
    }

    /// Pops the front item, re-stamped (see the module doc).
    fn release_front(&mut self) -> Option<SourceItem> {
        let item = self.queue.pop_front()?;
        Some(match item {
            SourceItem::Frame(mut frame) => {
                frame.trace = TraceHeader::new(self.frames_released, self.stamp_of(frame.trace.capture_ns));
                self.frames_released += 1;
                SourceItem::Frame(frame)
            }
            SourceItem::Trial(mut trial) => {
                let map = |t: u64| self.stamp_of(t);
                let rest_start_ns = map(trial.rest_start_ns);
                trial.reach_start_ns = map(trial.reach_start_ns);
                trial.contact_ns = map(trial.contact_ns);
                trial.end_ns = map(trial.end_ns);
                trial.rest_start_ns = rest_start_ns;
                trial.trace = TraceHeader::new(self.trials_released, rest_start_ns);
                self.trials_released += 1;
                SourceItem::Trial(trial)
            }
        })
    }

    /// The next queued item now, whatever its due time (lock-step runs: the graph, not the
    /// clock, paces them). Capture times keep the recorded spacing from the first release, so
    /// everything timed on the capture clock (the estimator's camera) behaves the same in every
    /// run.
    pub fn release_next(&mut self, now_ns: u64) -> Option<SourceItem> {
        if self.start_wall_ns.is_none() {
            self.start_wall_ns = Some(now_ns);
        }
        self.release_front()
    }

    /// How long until the next queued item is due; `None` when nothing is queued.
    pub fn next_due_in(&self, now_ns: u64) -> Option<Duration> {
        let item = self.queue.front()?;
        Some(match self.due_at(item.capture_ns()) {
            Some(due_ns) => Duration::from_nanos(due_ns.saturating_sub(now_ns)),
            None => Duration::ZERO,
        })
    }

    /// Frames released so far.
    pub fn frames_released(&self) -> u64 {
        self.frames_released
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(n: u64, period_ns: u64) -> Vec<SourceItem> {
        (0..n)
            .map(|i| {
                SourceItem::Frame(MocapFrame {
                    trace: TraceHeader::new(i, 1_000_000 + i * period_ns),
                    frame_number: 100 + i,
                    ..Default::default()
                })
            })
            .collect()
    }

    fn seqs(items: &[SourceItem]) -> Vec<u64> {
        items
            .iter()
            .filter_map(|i| if let SourceItem::Frame(f) = i { Some(f.trace.origin_seq) } else { None })
            .collect()
    }

    #[test]
    fn releases_on_the_recorded_clock_scaled_by_speed() {
        let mut schedule = Schedule::new(Pacing::Scaled(2.0));
        schedule.push(frames(10, 4_000_000));
        let start = 5_000_000_000;
        assert_eq!(schedule.due(start).len(), 1);
        assert_eq!(schedule.next_due_in(start), Some(Duration::from_millis(2)));
        let batch = schedule.due(start + 7_000_000);
        assert_eq!(seqs(&batch), vec![1, 2, 3]);
        let SourceItem::Frame(third) = batch[2] else { panic!() };
        // Stamped on the recorded spacing (12 ms in), released on the scaled one (6 ms in).
        assert_eq!(third.trace.capture_ns, start + 12_000_000);
        assert_eq!(third.frame_number, 103);
        assert_eq!(schedule.due(start + 1_000_000_000).len(), 6);
        assert_eq!(schedule.next_due_in(start), None);
    }

    #[test]
    fn later_passes_continue_the_clock_and_the_sequence() {
        let mut schedule = Schedule::new(Pacing::Scaled(1.0));
        schedule.push(frames(5, 4_000_000));
        let mut first = schedule.due(10_000_000_000);
        first.extend(schedule.due(11_000_000_000));
        assert_eq!(schedule.queued(), 0);
        schedule.next_pass(5 * 4_000_000);
        schedule.push(frames(5, 4_000_000));
        let second = schedule.due(20_000_000_000);
        let all: Vec<SourceItem> = first.into_iter().chain(second).collect();
        assert_eq!(seqs(&all), (0..10).collect::<Vec<_>>());
        let captures: Vec<u64> =
            all.iter().map(|i| if let SourceItem::Frame(f) = i { f.trace.capture_ns } else { 0 }).collect();
        assert!(captures.windows(2).all(|w| w[1] - w[0] == 4_000_000), "{captures:?}");
    }

    #[test]
    fn annotations_share_the_clock() {
        let mut schedule = Schedule::new(Pacing::Scaled(2.0));
        let trial = TrialAnnotation {
            rest_start_ns: 1_000_000,
            reach_start_ns: 3_000_000,
            contact_ns: 9_000_000,
            end_ns: 11_000_000,
            ..Default::default()
        };
        let mut items = vec![SourceItem::Trial(trial)];
        items.extend(frames(3, 4_000_000));
        schedule.push(items);
        let out = schedule.due(100);
        let SourceItem::Trial(t) = out[0] else { panic!() };
        assert_eq!((t.rest_start_ns, t.reach_start_ns, t.contact_ns), (100, 100 + 2_000_000, 100 + 8_000_000));
    }

    #[test]
    fn lock_step_releases_one_at_a_time_on_the_recorded_spacing() {
        let mut schedule = Schedule::new(Pacing::AsFastAsPossible);
        schedule.push(frames(3, 4_000_000));
        let start = 7_000_000_000;
        let captures: Vec<u64> = (0..3)
            .map(|i| match schedule.release_next(start + i * 123) {
                Some(SourceItem::Frame(f)) => f.trace.capture_ns,
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(captures, vec![start, start + 4_000_000, start + 8_000_000]);
        assert!(schedule.release_next(start).is_none());
    }

    #[test]
    fn as_fast_as_possible_batches() {
        let mut schedule = Schedule::new(Pacing::AsFastAsPossible);
        schedule.push(frames(100, 4_000_000));
        let batch = schedule.due(0);
        assert_eq!(batch.len(), FAST_BATCH);
        // Never 64 frames on one capture time: the recorded spacing, however fast the release.
        let captures: Vec<u64> =
            batch.iter().map(|i| if let SourceItem::Frame(f) = i { f.trace.capture_ns } else { 0 }).collect();
        assert!(captures.windows(2).all(|w| w[1] - w[0] == 4_000_000), "{captures:?}");
        assert_eq!(schedule.next_due_in(0), Some(Duration::ZERO));
        assert_eq!(schedule.due(0).len(), 100 - FAST_BATCH);
        assert_eq!(schedule.next_due_in(0), None);
    }
}

//! The reach start, found causally from kinematics.
//!
//! The offline segmenter (`motion_field::segment`) sees the whole recording; a live rig has only
//! the past. The same rules, run on the past: the hand is at rest while its speed stays under
//! `rest_speed`; a movement that stays above `move_speed` for `min_movement_s` and brings the
//! hand `min_approach` closer to the object (or `min_travel` from where it rested) is a reach,
//! which started at the last rest sample (or, for a hand whose markers jitter above the rest
//! speed, the last calm one);
//! it reaches contact when its speed falls under `contact_fraction` of its peak (or under
//! `rest_speed`). A reach that has not reached contact after `max_reach_s` has timed out: what
//! it predicts is no longer a reach's prediction. Speeds are finite differences over the shortest
//! trailing run of samples that spans `window_s`, so the detector lags the hand by the same time
//! at any frame rate (a count of samples lagged 40 ms at 100 Hz, and a contact found that late
//! fell after the true one). Defaults are the segmenter's thresholds (motion-field
//! `SegmenterOptions`), except the approach, which the causal rule must see within
//! `min_movement_s`.
//!
//! When the object moves (a hand-over: a giver carries it to the hand), the hand's position in
//! the object frame moves with it while the hand itself rests. Given where the hand and the
//! object are in the world ([`InWorld`]), rest, the reach's start and the return are the hand's
//! own motion whenever the object moves faster than `object_moving_speed`; the reach and its
//! contact are always the motion relative to the object, which is where the hand comes to rest on
//! it. On a standing object both are the same motion, and the rule is the one above.

use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Thresholds of the detector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OnsetConfig {
    pub rest_speed: f64,
    pub move_speed: f64,
    pub min_movement_s: f64,
    pub min_approach: f64,
    /// ...or this far (m) from where it rested, whatever its distance to the object (a hand
    /// resting beside a large object can reach it without getting closer to its centre).
    pub min_travel: f64,
    pub contact_fraction: f64,
    pub max_reach_s: f64,
    /// The speed's trailing window (s): the shortest run of recent samples spanning at least
    /// this long (8 intervals at 240 Hz). After a dropout it still spans this long, with fewer
    /// samples, never a few milliseconds of jitter.
    pub window_s: f64,
    /// A tracking gap longer than this (s) restarts the speed estimate.
    pub max_gap_s: f64,
    /// The object counts as moving above this speed (m/s; the segmenter's
    /// `OBJECT_MOVING_SPEED`): far above a tracked object's jitter, far below a giver's transport.
    pub object_moving_speed: f64,
}

impl Default for OnsetConfig {
    fn default() -> Self {
        Self {
            rest_speed: 0.03,
            move_speed: 0.15,
            min_movement_s: 0.15,
            min_approach: 0.02,
            min_travel: 0.05,
            contact_fraction: 0.05,
            max_reach_s: 3.0,
            window_s: 8.0 / 240.0,
            max_gap_s: 0.2,
            object_moving_speed: 0.05,
        }
    }
}

/// Where the hand is in the rest - reach - contact cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// At rest, or moving but not (yet) a reach.
    Idle,
    /// In a reach that started at `start_ns`.
    Reaching { start_ns: u64 },
    /// The reach that started at `start_ns` reached contact at `contact_ns`.
    Contact { start_ns: u64, contact_ns: u64 },
    /// The reach that started at `start_ns` never reached contact within `max_reach_s`.
    TimedOut { start_ns: u64 },
}

/// What one sample changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnsetEvent {
    None,
    /// A reach was recognised; it started at `start_ns` (the last rest sample, in the past).
    ReachStarted {
        start_ns: u64,
    },
    Contact {
        contact_ns: u64,
    },
    TimedOut,
}

/// Where the hand and the object are in the world (m), for one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InWorld {
    pub hand: [f64; 3],
    pub object: [f64; 3],
}

/// One recent sample: capture time, the hand in the object frame, and in the world if known.
type Recent = (u64, [f64; 3], Option<InWorld>);

/// The detector's state: a bounded window of recent samples, whatever the length of the run.
#[derive(Debug, Clone)]
pub struct OnsetDetector {
    config: OnsetConfig,
    recent: VecDeque<Recent>,
    phase: Phase,
    /// The last rest: capture time, distance to the object, position.
    last_rest: Option<(u64, f64, [f64; 3])>,
    moving_since: Option<u64>,
    peak_speed: f64,
    /// The object's world speed over the window at the last sample (0 where unknown).
    object_speed: f64,
}

fn distance(p: &[f64; 3]) -> f64 {
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
}

impl OnsetDetector {
    pub fn new(config: OnsetConfig) -> Self {
        Self {
            config,
            recent: VecDeque::new(),
            phase: Phase::Idle,
            last_rest: None,
            moving_since: None,
            peak_speed: 0.0,
            object_speed: 0.0,
        }
    }

    /// The object's speed in the world (m/s) over the window at the last sample; 0 where the
    /// samples carry no world.
    pub fn object_speed(&self) -> f64 {
        self.object_speed
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// One hand position in the object frame (so its norm is the distance to the object),
    /// captured at `t_ns`; `None` for an untracked or rejected sample. The object is taken to
    /// stand still; see [`update_in_world`](Self::update_in_world).
    pub fn update(&mut self, t_ns: u64, position: Option<[f64; 3]>) -> OnsetEvent {
        self.update_in_world(t_ns, position, None)
    }

    /// As [`update`](Self::update), with where the hand and the object are in the world: while
    /// the object moves, rest and the reach's start are the hand's own motion.
    pub fn update_in_world(&mut self, t_ns: u64, position: Option<[f64; 3]>, world: Option<InWorld>) -> OnsetEvent {
        let Some(position) = position.filter(|p| p.iter().all(|v| v.is_finite())) else {
            return OnsetEvent::None;
        };
        let world = world.filter(|w| w.hand.iter().chain(&w.object).all(|v| v.is_finite()));
        if self.recent.back().is_some_and(|(t, _, _)| t_ns <= *t) {
            return OnsetEvent::None; // out of order or repeated: the past does not change
        }
        let Some(speed) = self.record((t_ns, position, world)) else { return OnsetEvent::None };
        let seconds = |from: u64| t_ns.saturating_sub(from) as f64 * 1e-9;
        match self.phase {
            Phase::Idle => {
                // A calm hand whose markers jitter above the rest speed still sets the reference
                // when no true rest was seen for a while (1 s): else such a reach was never
                // recognised (23 of 817 reaches of the full synthetic session).
                let rest_is_stale = self.last_rest.is_none_or(|(t, _, _)| seconds(t) > 1.0);
                if speed < self.config.rest_speed || (speed <= self.config.move_speed && rest_is_stale) {
                    self.last_rest = Some((t_ns, distance(&position), position));
                    self.moving_since = None;
                } else if speed > self.config.move_speed {
                    let since = *self.moving_since.get_or_insert(t_ns);
                    let approached = self.last_rest.is_some_and(|(_, d, rest)| {
                        let travel = (0..3).map(|k| (position[k] - rest[k]).powi(2)).sum::<f64>().sqrt();
                        d - distance(&position) >= self.config.min_approach || travel >= self.config.min_travel
                    });
                    if seconds(since) >= self.config.min_movement_s && approached {
                        let start_ns = self.last_rest.map(|(t, _, _)| t).unwrap_or(since);
                        self.phase = Phase::Reaching { start_ns };
                        self.peak_speed = speed;
                        return OnsetEvent::ReachStarted { start_ns };
                    }
                } else {
                    self.moving_since = None;
                }
                OnsetEvent::None
            }
            Phase::Reaching { start_ns } => {
                self.peak_speed = self.peak_speed.max(speed);
                if speed < (self.config.contact_fraction * self.peak_speed).max(self.config.rest_speed) {
                    self.phase = Phase::Contact { start_ns, contact_ns: t_ns };
                    // Back to rest needs a return movement first (not the reach's own, whose
                    // start is still in `moving_since`): else the hand slowing at the object
                    // ended the reach within a few frames of contact.
                    self.moving_since = None;
                    OnsetEvent::Contact { contact_ns: t_ns }
                } else if seconds(start_ns) > self.config.max_reach_s {
                    self.phase = Phase::TimedOut { start_ns };
                    self.moving_since = None;
                    OnsetEvent::TimedOut
                } else {
                    OnsetEvent::None
                }
            }
            Phase::Contact { .. } | Phase::TimedOut { .. } => {
                // Hold, then the return: a new reach needs rest first.
                if speed < self.config.rest_speed && self.moving_since.is_some() {
                    self.phase = Phase::Idle;
                    self.last_rest = Some((t_ns, distance(&position), position));
                    self.moving_since = None;
                } else if speed > self.config.move_speed {
                    self.moving_since.get_or_insert(t_ns);
                }
                OnsetEvent::None
            }
        }
    }

    /// Adds a sample to the window and returns the speed the current phase reads: the motion
    /// relative to the object while reaching, else the hand's own (its world speed while the
    /// object moves, else the same relative one).
    fn record(&mut self, sample: Recent) -> Option<f64> {
        let t_ns = sample.0;
        if self.recent.back().is_some_and(|(t, _, _)| (t_ns - t) as f64 * 1e-9 > self.config.max_gap_s) {
            self.recent.clear();
        }
        self.recent.push_back(sample);
        // Drop the oldest sample while the rest still spans the window (1 us of slack for
        // capture stamps rounded to the nanosecond).
        let span_ns = (self.config.window_s * 1e9) as u64;
        while self.recent.len() > 2 && self.recent.get(1).is_some_and(|(t, _, _)| t_ns - t + 1_000 >= span_ns) {
            self.recent.pop_front();
        }
        let object_speed = self.speed(|(_, _, w)| w.map(|w| w.object));
        self.object_speed = object_speed.unwrap_or(0.0);
        let relative = self.speed(|(_, p, _)| Some(*p))?;
        if matches!(self.phase, Phase::Reaching { .. }) {
            return Some(relative);
        }
        Some(match (object_speed, self.speed(|(_, _, w)| w.map(|w| w.hand))) {
            (Some(o), Some(hand)) if o > self.config.object_moving_speed => hand,
            _ => relative,
        })
    }

    /// Speed (m/s) of a position (`at`: which one) over the trailing window, once it holds at
    /// least two samples that have it.
    fn speed(&self, at: impl Fn(&Recent) -> Option<[f64; 3]>) -> Option<f64> {
        let first = self.recent.front()?;
        let last = self.recent.back()?;
        let (t0, p0, t1, p1) = (first.0, at(first)?, last.0, at(last)?);
        if t1 <= t0 {
            return None;
        }
        let d = [p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]];
        Some(distance(&d) / ((t1 - t0) as f64 * 1e-9))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HZ: f64 = 240.0;

    /// Rest 0.5 s at 0.5 m from the object, a min-jerk reach of `duration` s to 0.05 m, hold
    /// 0.5 s, a return, rest: positions in the object frame.
    fn trial(duration: f64) -> (Vec<(u64, [f64; 3])>, u64, u64) {
        trial_at(duration, HZ)
    }

    fn trial_at(duration: f64, hz: f64) -> (Vec<(u64, [f64; 3])>, u64, u64) {
        let mut out = Vec::new();
        let mut t = 0.0;
        let step = 1.0 / hz;
        let ns = |t: f64| (t * 1e9) as u64;
        let min_jerk = |s: f64| 10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5);
        let at = |x: f64| [x, 0.1, 0.0];
        while t < 0.5 {
            out.push((ns(t), at(0.5)));
            t += step;
        }
        let reach_start = ns(t);
        let t0 = t;
        while t < t0 + duration {
            out.push((ns(t), at(0.5 - 0.45 * min_jerk((t - t0) / duration))));
            t += step;
        }
        let contact = ns(t);
        let t1 = t;
        while t < t1 + 0.5 {
            out.push((ns(t), at(0.05)));
            t += step;
        }
        let t2 = t;
        while t < t2 + duration {
            out.push((ns(t), at(0.05 + 0.45 * min_jerk((t - t2) / duration))));
            t += step;
        }
        let t3 = t;
        while t < t3 + 0.5 {
            out.push((ns(t), at(0.5)));
            t += step;
        }
        (out, reach_start, contact)
    }

    #[test]
    fn finds_each_reach_once_near_its_true_start_and_ignores_the_return() {
        let mut detector = OnsetDetector::new(OnsetConfig::default());
        let mut starts = Vec::new();
        let mut contacts = Vec::new();
        let mut truth = Vec::new();
        let mut offset = 0;
        for duration in [0.8, 1.0, 1.2] {
            let (samples, start, contact) = trial(duration);
            truth.push((start + offset, contact + offset));
            for (t, p) in &samples {
                match detector.update(t + offset, Some(*p)) {
                    OnsetEvent::ReachStarted { start_ns } => starts.push(start_ns),
                    OnsetEvent::Contact { contact_ns } => contacts.push(contact_ns),
                    _ => {}
                }
            }
            offset += samples.last().unwrap().0 + 10_000_000;
        }
        assert_eq!(starts.len(), 3, "one reach per trial, none for the returns: {starts:?}");
        assert_eq!(contacts.len(), 3);
        for ((start, contact), (true_start, true_contact)) in starts.iter().zip(&contacts).zip(&truth) {
            assert!(start.abs_diff(*true_start) < 80_000_000, "start {start} vs {true_start}");
            assert!(contact.abs_diff(*true_contact) < 150_000_000, "contact {contact} vs {true_contact}");
        }
    }

    #[test]
    fn a_reach_that_never_ends_times_out_and_bad_samples_are_ignored() {
        let mut detector = OnsetDetector::new(OnsetConfig::default());
        let mut t = 0u64;
        let step = (1e9 / HZ) as u64;
        for _ in 0..120 {
            detector.update(t, Some([0.9, 0.0, 0.0]));
            t += step;
        }
        assert_eq!(detector.update(t, Some([f64::NAN, 0.0, 0.0])), OnsetEvent::None);
        assert_eq!(detector.update(t, None), OnsetEvent::None);
        // Drifting towards the object at a steady 0.2 m/s, forever.
        let mut x = 0.9f64;
        let mut events = Vec::new();
        for _ in 0..(HZ as usize * 5) {
            x -= 0.2 / HZ;
            t += step;
            events.push(detector.update(t, Some([x.max(-5.0), 0.0, 0.0])));
        }
        assert!(events.iter().any(|e| matches!(e, OnsetEvent::ReachStarted { .. })));
        assert!(events.contains(&OnsetEvent::TimedOut));
        assert!(matches!(detector.phase(), Phase::TimedOut { .. }));
        // Bounded: the window's span at this rate (8 intervals at 240 Hz), plus the sample past it.
        assert!(detector.recent.len() <= 9, "{} samples kept", detector.recent.len());
    }

    #[test]
    fn start_and_contact_are_found_at_the_same_time_at_any_frame_rate() {
        // The speed window is a time: at 100 Hz a 9-sample window lagged 40 ms behind 240 Hz's,
        // and its contact came after the true one.
        let found = |hz: f64| {
            let (samples, start, contact) = trial_at(1.0, hz);
            let mut detector = OnsetDetector::new(OnsetConfig::default());
            let (mut found_start, mut found_contact) = (None, None);
            for (t, p) in &samples {
                match detector.update(*t, Some(*p)) {
                    OnsetEvent::ReachStarted { start_ns } => found_start = found_start.or(Some(start_ns)),
                    OnsetEvent::Contact { contact_ns } => found_contact = found_contact.or(Some(contact_ns)),
                    _ => {}
                }
            }
            let ms = |a: u64, b: u64| (a as f64 - b as f64) * 1e-6;
            (ms(found_start.expect("a start"), start), ms(found_contact.expect("a contact"), contact))
        };
        let (start_240, contact_240) = found(240.0);
        for hz in [100.0, 120.0, 180.0, 360.0, 1000.0] {
            let (start, contact) = found(hz);
            // Both are found on their own frame grid: one interval of each, and 2 ms for the
            // window's span, which is rounded up to whole intervals (40 ms at 100 Hz).
            let tolerance_ms = 1e3 / hz + 1e3 / 240.0 + 2.0;
            assert!((start - start_240).abs() <= tolerance_ms, "{hz} Hz: start {start} ms vs {start_240} ms");
            assert!((contact - contact_240).abs() <= tolerance_ms, "{hz} Hz: contact {contact} ms vs {contact_240} ms");
        }
    }

    /// A hand-over along x: the object comes from 1.2 m to 0.6 m (0.5-1.5 s) while the hand
    /// rests at 0; the hand sets off at 0.9 s and holds the object at 0.55 m (1.7 s), then carries
    /// it back to 0 (2.1-2.9 s). Samples: (t, hand in the object frame, hand and object in the world).
    fn hand_over() -> Vec<(u64, [f64; 3], InWorld)> {
        let min_jerk = |s: f64| {
            let s = s.clamp(0.0, 1.0);
            10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5)
        };
        let mut out = Vec::new();
        for i in 0..(3.4 * HZ) as usize {
            let t = i as f64 / HZ;
            let mut object = 1.2 - 0.6 * min_jerk((t - 0.5) / 1.0);
            let mut hand = 0.55 * min_jerk((t - 0.9) / 0.8);
            if t > 2.1 {
                hand = 0.55 * (1.0 - min_jerk((t - 2.1) / 0.8));
                object = hand + 0.05;
            }
            let world = InWorld { hand: [hand, 0.1, 0.0], object: [object, 0.0, 0.0] };
            out.push(((t * 1e9) as u64, [hand - object, 0.1, 0.0], world));
        }
        out
    }

    #[test]
    fn a_hand_over_starts_when_the_hand_moves_and_ends_at_rest_on_the_moving_object() {
        let run = |with_world: bool| {
            let mut detector = OnsetDetector::new(OnsetConfig::default());
            let mut events = Vec::new();
            for (t, relative, world) in hand_over() {
                match detector.update_in_world(t, Some(relative), with_world.then_some(world)) {
                    OnsetEvent::None => {}
                    event => events.push(event),
                }
            }
            (events, detector.phase())
        };
        let (events, phase) = run(true);
        let ms = 1_000_000;
        let starts: Vec<u64> = events
            .iter()
            .filter_map(|e| if let OnsetEvent::ReachStarted { start_ns } = e { Some(*start_ns) } else { None })
            .collect();
        assert_eq!(starts.len(), 1, "one reach, and not the carried return: {events:?}");
        assert!(starts[0].abs_diff(900 * ms) < 80 * ms, "start {} ms", starts[0] / ms);
        let contact =
            events
                .iter()
                .find_map(|e| if let OnsetEvent::Contact { contact_ns } = e { Some(*contact_ns) } else { None });
        let contact = contact.expect("a contact");
        assert!(contact.abs_diff(1700 * ms) < 150 * ms, "contact {} ms", contact / ms);
        assert!(matches!(phase, Phase::Idle), "back at rest after the return: {phase:?}");
        // Without the world, the object's approach reads as the hand's: a reach from the giver's
        // start, while the hand still rests.
        let (blind, _) = run(false);
        let blind_start =
            blind
                .iter()
                .find_map(|e| if let OnsetEvent::ReachStarted { start_ns } = e { Some(*start_ns) } else { None });
        assert!(blind_start.is_some_and(|s| s < 800 * ms), "{blind:?}");
    }

    #[test]
    fn contact_lasts_through_the_hold_until_the_return_comes_to_rest() {
        let (samples, _, contact) = trial(0.8);
        let mut detector = OnsetDetector::new(OnsetConfig::default());
        let mut phases = Vec::new();
        for (t, p) in &samples {
            detector.update(*t, Some(*p));
            phases.push((*t, detector.phase()));
        }
        // Through the whole hold (0.5 s after contact) the detector says contact...
        let hold: Vec<_> =
            phases.iter().filter(|(t, _)| *t > contact + 100_000_000 && *t < contact + 450_000_000).collect();
        assert!(!hold.is_empty() && hold.iter().all(|(_, p)| matches!(p, Phase::Contact { .. })), "{hold:?}");
        // ...and rest comes back only after the return.
        assert!(matches!(phases.last().unwrap().1, Phase::Idle));
    }
}

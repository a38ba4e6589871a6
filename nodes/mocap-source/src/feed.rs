//! Where paced items come from: a streamed recording (maybe looped) or the live synthetic rig.
//! Shared by the mocap-source and the simulated NatNet server, which stream the same feeds.

use crate::replay::{ReplayConfig, ReplayStream};
use crate::schedule::{Pacing, Schedule};
use crate::synthetic::{trial_items, SyntheticConfig};
use serde::{Deserialize, Serialize};

/// A feed of frames paced on their capture clock: `backend = "replay" | "synthetic"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "kebab-case")]
pub enum FeedConfig {
    Replay(ReplayConfig),
    Synthetic(SyntheticConfig),
}

/// An open feed.
pub enum Feed {
    Recording { stream: Box<ReplayStream>, looping: bool },
    Rig { session: Box<synthetic_rig::Session>, options: synthetic_rig::SessionOptions, looping: bool },
}

/// A feed with its pacing: what a source node releases, and when.
pub struct OpenFeed {
    feed: Feed,
    schedule: Schedule,
    max_frames: Option<u64>,
    frames_released: u64,
    exhausted: bool,
}

/// What a source does after releasing what was due.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// The next item is due in this long.
    Wait(std::time::Duration),
    /// Nothing more to release (the feed ended, or `max_frames` was reached).
    Finished,
}

impl FeedConfig {
    /// Loads the recording or plans the rig session.
    pub fn open(&self) -> anyhow::Result<OpenFeed> {
        Ok(match self {
            FeedConfig::Replay(c) => {
                let stream = ReplayStream::open(&c.file, c.topic.as_deref(), c.start_offset_s)?;
                tracing::info!(file = %c.file.display(), speed = c.speed, read_ahead = crate::replay::READ_AHEAD, "replaying (streamed)");
                OpenFeed::new(
                    Feed::Recording { stream: Box::new(stream), looping: c.loop_playback },
                    Schedule::new(Pacing::from_speed(c.speed)),
                    c.max_frames,
                )
            }
            FeedConfig::Synthetic(c) => {
                let options = c.session_options();
                let session = synthetic_rig::Session::new(&object_catalogue::Catalogue::ycb(), options.clone())?;
                tracing::info!(
                    trials = session.trial_count(),
                    seed = c.seed,
                    rate_hz = c.rate_hz,
                    "streaming the synthetic rig"
                );
                OpenFeed::new(
                    Feed::Rig { session: Box::new(session), options, looping: c.loop_playback },
                    Schedule::new(Pacing::from_speed(c.speed)),
                    None,
                )
            }
        })
    }
}

impl OpenFeed {
    fn new(feed: Feed, schedule: Schedule, max_frames: Option<u64>) -> Self {
        Self { feed, schedule, max_frames, frames_released: 0, exhausted: false }
    }

    /// Set once a replayed recording was read to a damaged end: only its intact part was
    /// replayed (known when the reader gets there, not at open).
    pub fn damage(&self) -> Option<String> {
        match &self.feed {
            Feed::Recording { stream, .. } => stream.summary().and_then(|s| {
                s.damage.as_ref().map(|d| format!("{d}: only its {} intact mocap frames are replayed", s.frames))
            }),
            Feed::Rig { .. } => None,
        }
    }

    /// Frames released so far.
    pub fn frames_released(&self) -> u64 {
        self.frames_released
    }

    /// Skips the first `items` items (frames and trial annotations) as released, so a restarted
    /// source resumes after the last item its earlier start sent; the next one is due at
    /// `now_ns`. Returns how many were skipped (fewer when the feed ends first).
    pub fn skip(&mut self, items: u64, now_ns: u64) -> anyhow::Result<u64> {
        let mut skipped = 0;
        while skipped < items {
            self.refill()?;
            let is_frame = matches!(self.schedule.peek(), Some(crate::SourceItem::Frame(_)));
            if !self.schedule.skip_front() {
                break;
            }
            if is_frame {
                self.frames_released += 1;
            }
            skipped += 1;
        }
        self.refill()?;
        self.schedule.anchor_front_at(now_ns);
        Ok(skipped)
    }

    /// The feed's first frame (what a server announces in its model definitions).
    pub fn first_frame(&mut self) -> anyhow::Result<Option<bus_types::MocapFrame>> {
        self.refill()?;
        Ok(self.schedule.first_frame().copied())
    }

    fn refill(&mut self) -> anyhow::Result<()> {
        if !self.exhausted && !self.feed.refill(&mut self.schedule)? {
            self.exhausted = true;
        }
        Ok(())
    }

    fn at_limit(&self) -> bool {
        self.max_frames.is_some_and(|m| self.frames_released >= m)
    }

    fn emit(
        &mut self,
        item: crate::SourceItem,
        emit: &mut impl FnMut(crate::SourceItem) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        if matches!(item, crate::SourceItem::Frame(_)) {
            self.frames_released += 1;
        }
        emit(item)
    }

    /// Hands `emit` every item due at `now_ns` (on the recorded clock, scaled by the speed).
    pub fn release_due(
        &mut self,
        now_ns: u64,
        mut emit: impl FnMut(crate::SourceItem) -> anyhow::Result<()>,
    ) -> anyhow::Result<Pace> {
        self.refill()?;
        for item in self.schedule.due(now_ns) {
            if matches!(item, crate::SourceItem::Frame(_)) && self.at_limit() {
                return Ok(Pace::Finished);
            }
            self.emit(item, &mut emit)?;
        }
        if self.at_limit() {
            return Ok(Pace::Finished);
        }
        Ok(match self.schedule.next_due_in(now_ns) {
            Some(wait) => Pace::Wait(wait),
            None if self.exhausted => Pace::Finished,
            None => Pace::Wait(std::time::Duration::ZERO),
        })
    }

    /// Lock-step: hands `emit` the next item whatever its due time; false when none is left.
    pub fn release_next(
        &mut self,
        now_ns: u64,
        mut emit: impl FnMut(crate::SourceItem) -> anyhow::Result<()>,
    ) -> anyhow::Result<bool> {
        self.refill()?;
        if self.at_limit() {
            return Ok(false);
        }
        match self.schedule.release_next(now_ns) {
            Some(item) => self.emit(item, &mut emit).map(|()| true),
            None => Ok(false),
        }
    }
}

impl Feed {
    /// Queues more (the stream's next items, or a rig trial when the schedule ran dry); returns
    /// false when the feed has nothing more.
    pub fn refill(&mut self, schedule: &mut Schedule) -> anyhow::Result<bool> {
        match self {
            // A stream tops the schedule up whenever it runs low.
            Feed::Recording { stream, looping } => stream.refill(schedule, *looping),
            Feed::Rig { .. } if schedule.queued() > 0 => Ok(true),
            Feed::Rig { session, options, looping } => {
                let trial = match session.next() {
                    Some(trial) => Some(trial),
                    None if *looping => {
                        let span = session.capture_ns(session.plan().len() as u64) - session.capture_ns(0);
                        **session = synthetic_rig::Session::new(&object_catalogue::Catalogue::ycb(), options.clone())?;
                        schedule.next_pass(span);
                        session.next()
                    }
                    None => None,
                };
                match trial {
                    Some(trial) => {
                        schedule.push(trial_items(&trial));
                        Ok(true)
                    }
                    None => Ok(false),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SourceItem;

    fn rig(speed: f64) -> OpenFeed {
        let config: FeedConfig = serde_json::from_value(serde_json::json!({
            "backend": "synthetic", "objects": ["mug"], "trials": 2, "speed": speed
        }))
        .unwrap();
        config.open().unwrap()
    }

    #[test]
    fn lock_step_and_paced_release_the_same_items_then_finish() {
        let (mut stepped, mut paced) = (Vec::new(), Vec::new());
        let mut feed = rig(1.0);
        while feed
            .release_next(0, |item| {
                stepped.push(item);
                Ok(())
            })
            .unwrap()
        {}
        let mut feed = rig(0.0);
        let mut now = 0;
        while feed
            .release_due(now, |item| {
                paced.push(item);
                Ok(())
            })
            .unwrap()
            != Pace::Finished
        {
            now += 1;
        }
        let trials = |items: &[SourceItem]| items.iter().filter(|i| matches!(i, SourceItem::Trial(_))).count();
        assert_eq!((trials(&stepped), trials(&paced)), (2, 2));
        assert_eq!(stepped.len(), paced.len());
        assert!(stepped.len() > 100);
        assert_eq!(feed.frames_released() as usize, paced.len() - 2);
    }
}

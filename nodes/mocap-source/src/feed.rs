//! Where paced items come from: a loaded recording (maybe looped) or the live synthetic rig.
//! Shared by the mocap-source and the simulated NatNet server, which stream the same feeds.

use crate::replay::{load_recording, ReplayConfig};
use crate::schedule::Schedule;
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
    Recording { items: Vec<crate::SourceItem>, pass_ns: u64, looping: bool, first_pass: bool },
    Rig { session: synthetic_rig::Session, options: synthetic_rig::SessionOptions, looping: bool },
}

/// A feed with its pacing.
pub struct OpenFeed {
    pub feed: Feed,
    pub schedule: Schedule,
    pub max_frames: Option<u64>,
}

impl FeedConfig {
    /// Loads the recording or plans the rig session.
    pub fn open(&self) -> anyhow::Result<OpenFeed> {
        Ok(match self {
            FeedConfig::Replay(c) => {
                let loaded = load_recording(&c.file, c.topic.as_deref(), c.start_offset_s)?;
                if let Some(damage) = &loaded.damage {
                    tracing::error!("{damage}; replaying the {} intact mocap frames", loaded.frames);
                }
                tracing::info!(file = %c.file.display(), frames = loaded.frames, trials = loaded.trials, speed = c.speed, "replaying");
                OpenFeed {
                    feed: Feed::Recording {
                        items: loaded.items,
                        pass_ns: loaded.pass_ns,
                        looping: c.loop_playback,
                        first_pass: true,
                    },
                    schedule: Schedule::new(c.speed),
                    max_frames: c.max_frames,
                }
            }
            FeedConfig::Synthetic(c) => {
                let options = c.session_options();
                let session = synthetic_rig::Session::new(&object_catalogue::Catalogue::ycb(), options.clone())
                    .map_err(anyhow::Error::msg)?;
                tracing::info!(
                    trials = session.trial_count(),
                    seed = c.seed,
                    rate_hz = c.rate_hz,
                    "streaming the synthetic rig"
                );
                OpenFeed {
                    feed: Feed::Rig { session, options, looping: c.loop_playback },
                    schedule: Schedule::new(c.speed),
                    max_frames: None,
                }
            }
        })
    }
}

impl Feed {
    /// Queues the next batch (a recording pass, a rig trial) when the schedule ran dry; returns
    /// false when the feed has nothing more.
    pub fn refill(&mut self, schedule: &mut Schedule) -> anyhow::Result<bool> {
        if schedule.queued() > 0 {
            return Ok(true);
        }
        match self {
            Feed::Recording { items, pass_ns, looping, first_pass } => {
                if !*first_pass && !*looping {
                    return Ok(false);
                }
                if !*first_pass {
                    schedule.next_pass(*pass_ns);
                }
                *first_pass = false;
                schedule.push(items.iter().copied());
                Ok(true)
            }
            Feed::Rig { session, options, looping } => {
                let trial = match session.next() {
                    Some(trial) => Some(trial),
                    None if *looping => {
                        let span = session.capture_ns(session.plan().len() as u64) - session.capture_ns(0);
                        *session = synthetic_rig::Session::new(&object_catalogue::Catalogue::ycb(), options.clone())
                            .map_err(anyhow::Error::msg)?;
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

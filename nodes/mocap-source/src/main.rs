//! `mpf-mocap-source`: started by the launcher; see the library for the logic.

use bus_types::{MocapFrame, TrialAnnotation};
use mpf_mocap_source::{load_recording, trial_items, Config, Schedule, SourceItem, DESCRIPTOR};
use node_kit::{now_ns, Next};

/// Where the items come from: a loaded recording (replayed, maybe looped) or the live rig.
enum Feed {
    Recording { items: Vec<SourceItem>, pass_ns: u64, looping: bool },
    Rig { session: synthetic_rig::Session, options: synthetic_rig::SessionOptions, looping: bool },
}

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let config: Config = ctx.config()?;
        let (mut schedule, mut feed, max_frames) = match config {
            Config::Replay(c) => {
                let loaded = load_recording(&c.file, c.topic.as_deref(), c.start_offset_s)?;
                if let Some(damage) = &loaded.damage {
                    tracing::error!("{damage}; replaying the {} intact mocap frames", loaded.frames);
                }
                tracing::info!(file = %c.file.display(), frames = loaded.frames, trials = loaded.trials, speed = c.speed, "replaying");
                (
                    Schedule::new(c.speed),
                    Feed::Recording { items: loaded.items, pass_ns: loaded.pass_ns, looping: c.loop_playback },
                    c.max_frames,
                )
            }
            Config::Synthetic(c) => {
                let options = c.session_options();
                let session = synthetic_rig::Session::new(&object_catalogue::Catalogue::ycb(), options.clone())
                    .map_err(anyhow::Error::msg)?;
                tracing::info!(
                    trials = session.trial_count(),
                    seed = c.seed,
                    rate_hz = c.rate_hz,
                    "streaming the synthetic rig"
                );
                (Schedule::new(c.speed), Feed::Rig { session, options, looping: c.loop_playback }, None)
            }
        };
        let mocap = ctx.publish::<MocapFrame>("mocap")?;
        let trials = match ctx.spec.outputs.iter().any(|o| o.name == "trials") {
            true => Some(ctx.publish::<TrialAnnotation>("trials")?),
            false => None,
        };
        let mut first_pass = true;
        let mut frames_sent = 0u64;
        let mut exhausted = false;
        ctx.run(&[], |_wake| {
            // Keep the schedule fed: a trial ahead for the rig, the next pass of a loop.
            if schedule.queued() == 0 {
                match &mut feed {
                    Feed::Recording { items, pass_ns, looping } => {
                        if first_pass || *looping {
                            if !first_pass {
                                schedule.next_pass(*pass_ns);
                            }
                            schedule.push(items.iter().copied());
                        } else {
                            exhausted = true;
                        }
                    }
                    Feed::Rig { session, options, looping } => {
                        let trial = match session.next() {
                            Some(trial) => Some(trial),
                            None if *looping => {
                                let span = session.capture_ns(session.plan().len() as u64) - session.capture_ns(0);
                                *session =
                                    synthetic_rig::Session::new(&object_catalogue::Catalogue::ycb(), options.clone())
                                        .map_err(anyhow::Error::msg)?;
                                schedule.next_pass(span);
                                session.next()
                            }
                            None => None,
                        };
                        match trial {
                            Some(trial) => schedule.push(trial_items(&trial)),
                            None => exhausted = true,
                        }
                    }
                }
                first_pass = false;
            }
            let now = now_ns();
            for item in schedule.due(now) {
                match item {
                    SourceItem::Frame(frame) => {
                        if max_frames.is_some_and(|m| frames_sent >= m) {
                            return Ok(Next::Stop);
                        }
                        mocap.send(frame, now_ns())?;
                        frames_sent += 1;
                    }
                    SourceItem::Trial(trial) => {
                        if let Some(out) = &trials {
                            out.send(trial, now_ns())?;
                        }
                    }
                }
            }
            if max_frames.is_some_and(|m| frames_sent >= m) {
                return Ok(Next::Stop);
            }
            Ok(match schedule.next_due_in(now_ns()) {
                Some(wait) => Next::WaitFor(wait),
                None if exhausted => Next::Stop,
                None => Next::WaitFor(std::time::Duration::ZERO),
            })
        })?;
        tracing::info!(frames = frames_sent, "source finished");
        Ok(())
    })
}

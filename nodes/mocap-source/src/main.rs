//! `mpf-mocap-source`: started by the launcher; see the library for the logic.

use bus_types::{MocapFrame, TrialAnnotation};
use mpf_mocap_source::{Config, NatNetSource, SourceItem, DESCRIPTOR};
use node_kit::{now_ns, Next};

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let config: Config = ctx.config()?;
        let mocap = ctx.publish::<MocapFrame>("mocap")?;
        let trials = match ctx.spec.outputs.iter().any(|o| o.name == "trials") {
            true => Some(ctx.publish::<TrialAnnotation>("trials")?),
            false => None,
        };
        let feed_config = match config {
            Config::Natnet(c) => {
                // Live frames are published as they arrive; Motive carries no trial annotations.
                let mut source = NatNetSource::new(c)?;
                ctx.run(&[], |_wake| {
                    for frame in source.poll()? {
                        mocap.send(frame, now_ns())?;
                    }
                    Ok(if source.finished() { Next::Stop } else { Next::WaitFor(std::time::Duration::ZERO) })
                })?;
                source.report();
                return Ok(());
            }
            Config::Replay(c) => mpf_mocap_source::FeedConfig::Replay(c),
            Config::Synthetic(c) => mpf_mocap_source::FeedConfig::Synthetic(c),
        };
        let mpf_mocap_source::OpenFeed { mut feed, mut schedule, max_frames } = feed_config.open()?;
        let mut frames_sent = 0u64;
        let mut exhausted = false;
        ctx.run(&[], |_wake| {
            if !exhausted && !feed.refill(&mut schedule)? {
                exhausted = true;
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

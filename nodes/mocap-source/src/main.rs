//! `mpf-mocap-source`: started by the launcher; see the library for the logic.

use bus_types::{MocapFrame, TrialAnnotation};
use mpf_mocap_source::{Config, NatNetSource, SourceItem, DESCRIPTOR};
use node_kit::lockstep::Quiescence;
use node_kit::{now_ns, Next};

/// A lock-stepped graph that stays busy this long has lost a sample or a node.
const LOCKSTEP_STALL: std::time::Duration = std::time::Duration::from_secs(10);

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
        if let Some(gate) = ctx.lockstep_gate()? {
            // Lock-step: one item at a time, each released when the graph has processed the last.
            tracing::info!("lock-step replay: the graph paces the source");
            let mut waiting_since: Option<std::time::Instant> = None;
            ctx.run(&[&gate], |_wake| loop {
                if waiting_since.is_some() {
                    if let Quiescence::Busy(what) = gate.quiescence()? {
                        let waited = waiting_since.map(|t| t.elapsed()).unwrap_or_default();
                        if waited > LOCKSTEP_STALL {
                            anyhow::bail!("lock-step stalled for {waited:?}: {what} (did a node restart?)");
                        }
                        return Ok(Next::Wait);
                    }
                }
                if !exhausted && !feed.refill(&mut schedule)? {
                    exhausted = true;
                }
                if max_frames.is_some_and(|m| frames_sent >= m) {
                    return Ok(Next::Stop);
                }
                let Some(item) = schedule.release_next(now_ns()) else { return Ok(Next::Stop) };
                match item {
                    SourceItem::Frame(frame) => {
                        mocap.send(frame, now_ns())?;
                        frames_sent += 1;
                    }
                    SourceItem::Trial(trial) => {
                        if let Some(out) = &trials {
                            out.send(trial, now_ns())?;
                        }
                    }
                }
                waiting_since = Some(std::time::Instant::now());
            })?;
            tracing::info!(frames = frames_sent, "source finished");
            return Ok(());
        }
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

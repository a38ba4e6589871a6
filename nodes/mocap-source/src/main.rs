//! `mpf-mocap-source`: started by the launcher; see the library for the logic.

use mpf_mocap_source::{Config, NatNetSource, Pace, SourceItem, DESCRIPTOR};
use node_kit::lockstep::StallWatch;
use node_kit::{now_ns, Next};

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let config: Config = ctx.config()?;
        let mocap = ctx.output(&mpf_mocap_source::MOCAP)?;
        let trials = ctx.optional_output(&mpf_mocap_source::TRIALS)?;
        let feed_config = match config {
            // Live frames are published as they arrive; Motive carries no trial annotations.
            Config::Natnet(c) => return stream_natnet(&ctx, c, &mocap),
            Config::Replay(c) => mpf_mocap_source::FeedConfig::Replay(c),
            Config::Synthetic(c) => mpf_mocap_source::FeedConfig::Synthetic(c),
        };
        let mut feed = feed_config.open()?;
        // A restarted source resumes after the last item its earlier start sent (frame numbers
        // continue), instead of sending the recording again from frame 0.
        let (mut progress, resume_after) = match ctx.progress()? {
            Some((progress, previous)) => (Some(progress), previous),
            None => (None, 0),
        };
        if resume_after > 0 {
            let skipped = feed.skip(resume_after, now_ns())?;
            tracing::warn!(
                items = skipped,
                frames = feed.frames_released(),
                "restarted: resuming after what the earlier start sent"
            );
        }
        let mut released = resume_after;
        let mut publish = |item: SourceItem| -> anyhow::Result<()> {
            match item {
                SourceItem::Frame(frame) => mocap.send(frame, now_ns()).map(|_| ())?,
                SourceItem::Trial(trial) => node_kit::send_if_declared(trials.as_ref(), trial, now_ns())?,
            }
            released += 1;
            if let Some(p) = &mut progress {
                p.record(released)?;
            }
            Ok(())
        };
        if let Some(gate) = ctx.lockstep_gate()? {
            // Lock-step: one item at a time, each released when the graph has processed the last.
            tracing::info!("lock-step replay: the graph paces the source");
            let mut watch = StallWatch::new(node_kit::lockstep::STALL_LIMIT);
            ctx.run(&[&gate], |_wake| {
                if watch.still_busy(gate.quiescence()?, std::time::Instant::now())? {
                    return Ok(Next::Wait);
                }
                if !feed.release_next(now_ns(), &mut publish)? {
                    return Ok(Next::Stop);
                }
                watch.released(std::time::Instant::now());
                Ok(Next::Wait)
            })?;
        } else {
            ctx.run(&[], |_wake| {
                Ok(match feed.release_due(now_ns(), &mut publish)? {
                    Pace::Wait(wait) => Next::WaitFor(wait),
                    Pace::Finished => Next::Stop,
                })
            })?;
        }
        if let (Some(damage), Some(dir)) = (feed.damage(), ctx.summary_dir()) {
            write_damage_summary(&dir, &ctx.spec.node_id, &damage.to_string())?;
        }
        let frames_sent = feed.frames_released();
        tracing::info!(frames = frames_sent, "source finished");
        Ok(())
    })
}

/// The NatNet backend: frames as Motive streams them, until the client reports the end.
fn stream_natnet(
    ctx: &node_kit::NodeContext<node_kit::IpcService>,
    config: mpf_mocap_source::NatNetConfig,
    mocap: &node_kit::Outbox<node_kit::IpcService, bus_types::MocapFrame>,
) -> anyhow::Result<()> {
    let mut source = NatNetSource::new(config)?;
    ctx.run(&[], |_wake| {
        for frame in source.poll()? {
            mocap.send(frame, now_ns())?;
        }
        Ok(if source.finished() { Next::Stop } else { Next::WaitFor(std::time::Duration::ZERO) })
    })?;
    source.report();
    Ok(())
}

/// A damaged recording is said at exit by `mpf run` (it prints every summary), not only in
/// this node's log.
fn write_damage_summary(dir: &std::path::Path, node: &str, damage: &str) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    let text = format!("## Replay source (`{node}`)\n\n**Damaged recording**: {damage}. `mpf recover FILE` rewrites the intact part as a complete file.\n");
    std::fs::write(dir.join(format!("{node}.md")), text)?;
    Ok(())
}

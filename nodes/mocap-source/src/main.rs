//! `mpf-mocap-source`: started by the launcher; see the library for the logic.

use bus_types::MocapFrame;
use mpf_mocap_source::{load_frames, Config, ReplaySchedule, DESCRIPTOR};
use node_kit::{now_ns, Next};

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let Config::Replay(config) = ctx.config()?;
        let (frames, damage) = load_frames(&config.file, config.topic.as_deref())?;
        if let Some(damage) = damage {
            tracing::error!("{damage}; replaying the {} intact mocap frames", frames.len());
        }
        let mut schedule = ReplaySchedule::new(frames, &config);
        tracing::info!(file = %config.file.display(), frames = schedule.frames_per_pass(), speed = config.speed, "replaying");
        let mocap = ctx.publish::<MocapFrame>("mocap")?;
        ctx.run(&[], |_wake| {
            let now = now_ns();
            for frame in schedule.due(now) {
                mocap.send(frame, now_ns())?;
            }
            Ok(match schedule.next_due_in(now_ns()) {
                Some(wait) => Next::WaitFor(wait),
                None => Next::Stop,
            })
        })?;
        tracing::info!(released = schedule.released(), "replay finished");
        Ok(())
    })
}

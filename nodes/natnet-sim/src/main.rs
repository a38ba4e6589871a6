//! `mpf-natnet-sim`: started by the launcher; see the library for the logic.

use bus_types::TrialAnnotation;
use mpf_mocap_source::{OpenFeed, SourceItem};
use mpf_natnet_sim::{model_for, Config, DESCRIPTOR};
use natnet_link::SimServer;
use node_kit::{now_ns, Next};
use std::time::Duration;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let config: Config = ctx.config()?;
        let server_config = config.server_config().map_err(anyhow::Error::msg)?;
        let OpenFeed { mut feed, mut schedule, max_frames } = config.feed.open()?;
        feed.refill(&mut schedule)?;
        let first = *schedule.first_frame().ok_or_else(|| anyhow::anyhow!("the feed has no mocap frames"))?;
        let model = model_for(&first);
        let mut server = SimServer::bind(server_config.clone(), &model).map_err(|e| {
            anyhow::anyhow!(
                "cannot bind the NatNet command port {}:{}: {e} (is Motive or another natnet-sim running? set `command_port`)",
                server_config.interface,
                server_config.command_port
            )
        })?;
        tracing::info!(
            command = %server.command_addr()?,
            transport = ?server_config.transport,
            version = %server_config.version,
            bodies = ?model.rigid_bodies().map(|(n, id)| format!("{n}#{id}")).collect::<Vec<_>>(),
            "simulated Motive server up"
        );
        let trials = match ctx.spec.outputs.iter().any(|o| o.name == "trials") {
            true => Some(ctx.publish::<TrialAnnotation>("trials")?),
            false => None,
        };
        let mut frames_sent = 0u64;
        let mut exhausted = false;
        ctx.run(&[], |_wake| {
            server.poll()?;
            if config.wait_for_client && frames_sent == 0 && !server.has_listeners() {
                return Ok(Next::WaitFor(Duration::from_millis(2)));
            }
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
                        let natnet_frame = server.frame_for(&frame, frame.frame_number as i32, now_ns());
                        server.send(&natnet_frame)?;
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
            // Commands are answered at least every 2 ms while frames are paced.
            Ok(match schedule.next_due_in(now_ns()) {
                Some(wait) => Next::WaitFor(wait.min(Duration::from_millis(2))),
                None if exhausted => Next::Stop,
                None => Next::WaitFor(Duration::ZERO),
            })
        })?;
        let counts = server.counts();
        tracing::info!(
            frames = counts.frames_sent,
            datagrams = counts.datagrams_sent,
            connects = counts.connects,
            keepalives = counts.keepalives,
            clients_dropped = counts.clients_dropped,
            "natnet-sim finished"
        );
        Ok(())
    })
}

//! `mpf-natnet-sim`: started by the launcher; see the library for the logic.

use mpf_mocap_source::{Pace, SourceItem};
use mpf_natnet_sim::{model_for, Config, DESCRIPTOR};
use natnet_link::SimServer;
use node_kit::{now_ns, Next};
use std::time::Duration;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let config: Config = ctx.config()?;
        let server_config = config.server_config()?;
        let mut feed = config.feed.open()?;
        let first = feed.first_frame()?.ok_or_else(|| anyhow::anyhow!("the feed has no mocap frames"))?;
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
        let trials = ctx.optional_output(&mpf_mocap_source::TRIALS)?;
        ctx.run(&[], |_wake| {
            server.poll()?;
            if config.wait_for_client && feed.frames_released() == 0 && !server.has_listeners() {
                return Ok(Next::WaitFor(Duration::from_millis(2)));
            }
            let pace = feed.release_due(now_ns(), |item| match item {
                SourceItem::Frame(frame) => {
                    let natnet_frame = server.frame_for(&frame, frame.frame_number as i32, now_ns());
                    Ok(server.send(&natnet_frame)?)
                }
                SourceItem::Trial(trial) => node_kit::send_if_declared(trials.as_ref(), trial, now_ns()),
            })?;
            // Commands are answered at least every 2 ms while frames are paced.
            Ok(match pace {
                Pace::Wait(wait) => Next::WaitFor(wait.min(Duration::from_millis(2))),
                Pace::Finished => Next::Stop,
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

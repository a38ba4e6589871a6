//! `mpf-foxglove-view`: started by the launcher; see the library for the logic.

use mpf_foxglove_view::{serve, Config, LiveView, DESCRIPTOR};
use node_kit::{Next, Waitable, Wake};

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let config: Config = ctx.config()?;
        let inboxes = ctx.subscribe_all()?;
        let context = foxglove::Context::new();
        let mut view = LiveView::new(context.clone(), &config);
        for inbox in &inboxes {
            view.advertise(inbox.topic(), inbox.topic_type())?;
        }
        let server = serve(&context, &config.host, config.port)?;
        let url = format!("ws://{}:{}", config.host, server.port());
        tracing::info!(url = %url, topics = inboxes.len(), "serving the live view");
        ctx.announce(&format!(
            "live view `{}`: open {url} in the Foxglove app (Open connection > Foxglove WebSocket)",
            ctx.spec.node_id
        ))?;
        let waitables: Vec<&dyn Waitable<_>> = inboxes.iter().map(|i| i.as_ref() as &dyn Waitable<_>).collect();
        ctx.run(&waitables, |wake| {
            for inbox in &inboxes {
                while let Some(sample) = inbox.receive_any()? {
                    view.publish(&sample)?;
                }
            }
            Ok(if wake == Wake::Shutdown { Next::Stop } else { Next::Wait })
        })?;
        tracing::info!(logged = view.logged, clients = server.client_count(), "live view stopped");
        server.stop().wait_blocking();
        Ok(())
    })
}

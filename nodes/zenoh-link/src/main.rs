//! `mpf-zenoh-link`: started by the launcher of one host's part of a graph; see the library.

use mpf_zenoh_link::{silence_alert, streamed_topics, Change, Config, Silence, DESCRIPTOR};
use node_kit::zenoh_link::ZenohLink;
use node_kit::{Next, NodeContext, Waitable, Wake};
use std::time::{Duration, Instant};

/// How long the link waits for its peers before the graph starts anyway.
const PEER_WAIT: Duration = Duration::from_secs(8);

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let config: Config = ctx.config()?;
        let topics = config.topics()?;
        let mut link =
            ZenohLink::open(&ctx.domain(), &config.run, &config.host, &config.listen, &config.connect, &topics)?;
        tracing::info!(host = %config.host, listen = ?config.listen, connect = ?config.connect, outgoing = ?config.outgoing, incoming = ?config.incoming, "link open");
        wait_for_peers(&ctx, &mut link, &config)?;
        let inboxes = ctx.subscribe_all()?;
        let incoming: Vec<usize> =
            (0..inboxes.len()).filter(|i| config.incoming.iter().any(|t| t == inboxes[*i].topic())).collect();
        // Woken by what this host's nodes send, and by what arrives from the others.
        let carrier = link.carrier_wake(&ctx.domain(), &config.host)?;
        let mut waitables: Vec<&dyn Waitable<_>> = inboxes.iter().map(|i| i.as_ref() as &dyn Waitable<_>).collect();
        waitables.push(&carrier);
        let streamed = streamed_topics(&topics);
        let mut silence = Silence::default();
        let mut last_tick = Instant::now();
        ctx.run(&waitables, |wake| {
            carrier.drain();
            link.step()?;
            for (i, inbox) in inboxes.iter().enumerate() {
                let mut arrived = false;
                while inbox.receive_trace()?.is_some() {
                    arrived = true;
                }
                if arrived && incoming.contains(&i) {
                    if let Some(Change::Resumed(topic, after)) = silence.heard(inbox.topic()) {
                        tracing::info!(%topic, silent_ms = after.as_millis() as u64, "samples again");
                    }
                }
            }
            if last_tick.elapsed() >= Duration::from_millis(100) {
                let dt = last_tick.elapsed();
                last_tick = Instant::now();
                for what in watch_peers(&link, &mut silence, &streamed, dt) {
                    ctx.alert(&silence_alert(&config, &what));
                }
            }
            // Without a wake: the turn that runs discovery, the manifests and the silence watch.
            Ok(if wake == Wake::Shutdown { Next::Stop } else { Next::WaitFor(Duration::from_micros(config.poll_us)) })
        })?;
        // What was sent last is still on its way.
        for _ in 0..20 {
            link.step()?;
            std::thread::sleep(Duration::from_millis(5));
        }
        let (discovery, propagation) = (&link.timings().discovery, &link.timings().propagation);
        let us = |h: &node_kit::LatencyHistogram, p: f64| h.percentile(p).unwrap_or(0) / 1000;
        tracing::info!(
            discovery_p50_us = us(discovery, 0.5),
            discovery_max_us = us(discovery, 1.0),
            discoveries = discovery.len(),
            propagation_p50_us = us(propagation, 0.5),
            propagation_p99_us = us(propagation, 0.99),
            propagation_max_us = us(propagation, 1.0),
            turns = propagation.len(),
            "link turns"
        );
        link.close();
        Ok(())
    })
}

/// Bridges up on both sides before this host's sources start (the launcher starts them once
/// this node is ready), so the first samples cross too; after [`PEER_WAIT`] the graph starts
/// anyway, with an alert, and the link keeps trying.
fn wait_for_peers(
    ctx: &NodeContext<node_kit::IpcService>,
    link: &mut ZenohLink,
    config: &Config,
) -> anyhow::Result<()> {
    let peers_expected = !config.connect.is_empty();
    let waited = Instant::now();
    loop {
        link.step()?;
        let peers_up = link.peers().any(|(_, _, bridged)| bridged) || !peers_expected;
        if link.bridged() && peers_up {
            // The peers' subscriptions reach this session's routing a moment after their
            // manifests: give them that moment before the sources start.
            let settle = Instant::now();
            while settle.elapsed() < Duration::from_millis(300) {
                link.step()?;
                std::thread::sleep(Duration::from_millis(5));
            }
            tracing::info!(after_ms = waited.elapsed().as_millis() as u64, "link and peers up");
            return Ok(());
        }
        if waited.elapsed() >= PEER_WAIT {
            ctx.alert(&format!(
                "host `{}`: no peer host's link answered within {} s (connecting to {}); the graph starts and the link keeps trying: start the other hosts' parts (`mpf run ... --host NAME`) and check that the address is reachable",
                config.host,
                PEER_WAIT.as_secs(),
                config.connect.join(", ")
            ));
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// One tick of the silence watch: peers heard lately are marked heard; what went silent (a
/// streamed topic, or `host <name>`) is returned.
fn watch_peers(link: &ZenohLink, silence: &mut Silence, streamed: &[String], dt: Duration) -> Vec<String> {
    for (host, age, _) in link.peers() {
        if age < Duration::from_millis(300) {
            if let Some(Change::Resumed(peer, after)) = silence.heard(&peer_name(host)) {
                tracing::info!(%peer, silent_ms = after.as_millis() as u64, "peer back");
            }
        }
    }
    let peers: Vec<String> = link.peers().map(|(host, _, _)| peer_name(host)).collect();
    let watched = streamed.iter().map(String::as_str).chain(peers.iter().map(String::as_str));
    silence
        .tick(watched, dt)
        .into_iter()
        .filter_map(|change| match change {
            Change::WentSilent(what) => Some(what),
            _ => None,
        })
        .collect()
}

fn peer_name(host: &str) -> String {
    format!("host {host}")
}

//! A Foxglove WebSocket client for `mpf-bench demo`'s live-view run: subscribes to every
//! channel the live view advertises, as the Foxglove app does, counts what arrives and measures
//! source receive -> client receive for every prediction.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};
use tungstenite::{ClientRequestBuilder, Message};

/// What the client saw.
#[derive(Debug, Default)]
pub struct LiveClient {
    /// Messages received per topic.
    pub per_topic: BTreeMap<String, u64>,
    /// Source receive -> client receive of each prediction (ns), sorted.
    pub prediction_latency_ns: Vec<u64>,
}

/// The URL a run's live view announced (`<run dir>/announcements/<node>.txt`).
fn announced_url(run_dir: &Path, node: &str) -> Option<String> {
    let text =
        std::fs::read_to_string(launcher::RunLayout::new(run_dir).announcements_dir().join(format!("{node}.txt")))
            .ok()?;
    Some(text[text.find("ws://")?..].split_whitespace().next()?.to_string())
}

/// Waits (up to 30 s) for the view of the run in `run_dir` to announce itself, then listens
/// until `stop_after` passes or the server closes.
pub fn watch(run_dir: &Path, node: &str, stop_after: Duration) -> anyhow::Result<LiveClient> {
    let deadline = Instant::now() + Duration::from_secs(30);
    let url = loop {
        if let Some(url) = announced_url(run_dir, node) {
            break url;
        }
        anyhow::ensure!(Instant::now() < deadline, "the live view in {} never announced its URL", run_dir.display());
        std::thread::sleep(Duration::from_millis(50));
    };
    // The announcement can be a previous run's (the run directory is reused): the server may
    // not listen yet, so keep trying until the deadline.
    let mut socket = loop {
        let request = ClientRequestBuilder::new(url.parse()?).with_sub_protocol("foxglove.sdk.v1");
        match tungstenite::connect(request) {
            Ok((socket, _)) => break socket,
            Err(e) if Instant::now() >= deadline => return Err(e.into()),
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    };
    if let tungstenite::stream::MaybeTlsStream::Plain(stream) = socket.get_ref() {
        stream.set_read_timeout(Some(Duration::from_millis(200)))?;
    }
    let mut seen = LiveClient::default();
    let mut topics: BTreeMap<u64, String> = BTreeMap::new();
    let mut subscriptions: Vec<String> = Vec::new();
    let until = Instant::now() + stop_after;
    while Instant::now() < until {
        let message = match socket.read() {
            Ok(message) => message,
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) =>
            {
                continue
            }
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => break,
            Err(e) => return Err(e.into()),
        };
        match message {
            Message::Text(text) => {
                let op: serde_json::Value = serde_json::from_str(&text)?;
                if op["op"] != "advertise" {
                    continue;
                }
                let mut subscribe = Vec::new();
                for channel in op["channels"].as_array().into_iter().flatten() {
                    let (Some(id), Some(topic)) = (channel["id"].as_u64(), channel["topic"].as_str()) else { continue };
                    topics.insert(id, topic.to_string());
                    subscriptions.push(topic.to_string());
                    subscribe.push(serde_json::json!({ "id": subscriptions.len(), "channelId": id }));
                }
                let request = serde_json::json!({ "op": "subscribe", "subscriptions": subscribe });
                socket.send(Message::Text(request.to_string().into()))?;
            }
            Message::Binary(data) if data.first() == Some(&1) && data.len() >= 13 => {
                let received = node_kit::now_ns();
                let subscription = u32::from_le_bytes(data[1..5].try_into()?) as usize;
                let Some(topic) = subscriptions.get(subscription.wrapping_sub(1)) else { continue };
                *seen.per_topic.entry(topic.clone()).or_default() += 1;
                if topic == "/infer/prediction" {
                    let json: serde_json::Value = serde_json::from_slice(&data[13..])?;
                    if let Some(source_recv) = json["trace"]["stamps"][0]["recv_ns"].as_u64() {
                        seen.prediction_latency_ns.push(received.saturating_sub(source_recv));
                    }
                }
            }
            _ => {}
        }
    }
    let _ = socket.close(None);
    seen.prediction_latency_ns.sort_unstable();
    Ok(seen)
}

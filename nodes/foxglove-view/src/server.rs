//! The SDK's WebSocket server and the live view it serves.

use crate::kind::{Config, PORT_SEARCH};
use bus_types::TopicType;
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use std::collections::{HashMap, HashSet};
use std::sync::Arc;

/// Starts the SDK's WebSocket server for `context` on `host`, at `port` or the first free port
/// of the next [`PORT_SEARCH`]; `port = 0` lets the system choose.
pub fn serve(context: &Arc<Context>, host: &str, port: u16) -> anyhow::Result<WebSocketServerHandle> {
    let last = if port == 0 { 0 } else { port.saturating_add(PORT_SEARCH) };
    let mut tried = port;
    loop {
        let started = WebSocketServer::new().name("mpf").context(context).bind(host, tried).start_blocking();
        match started {
            Ok(handle) => return Ok(handle),
            Err(foxglove::FoxgloveError::Bind(e)) if tried < last => {
                tracing::debug!("port {tried} on {host}: {e}; trying the next");
                tried += 1;
            }
            Err(e) => anyhow::bail!(
                "cannot serve the live view on {host}:{port}{}: {e}; set `config.port` to a free port, or switch the view off with --set <node>.enabled=false",
                if last > port { format!("..{last}") } else { String::new() }
            ),
        }
    }
}

/// The live view's logic: a Foxglove channel per topic, messages logged as samples arrive.
pub struct LiveView {
    context: Arc<Context>,
    /// Our own channels, by bus topic.
    own: HashMap<String, Arc<RawChannel>>,
    /// View channels, by their topic (made on first use, as the logger makes them).
    views: HashMap<String, Arc<RawChannel>>,
    /// Bus topics whose views were built at least once.
    views_built_for: HashSet<String>,
    object_frame: String,
    /// What the views have put in `/tf`.
    tf_frames: recording_io::TfFrames,
    with_views: bool,
    scratch: Vec<u8>,
    /// Messages logged (own and views).
    pub logged: u64,
}

impl LiveView {
    /// A view logging into `context` (to the server started on it, or to any other sink).
    pub fn new(context: Arc<Context>, config: &Config) -> Self {
        Self {
            context,
            own: HashMap::new(),
            views: HashMap::new(),
            views_built_for: HashSet::new(),
            object_frame: config.object_frame.clone(),
            tf_frames: Default::default(),
            with_views: config.views,
            scratch: Vec::new(),
            logged: 0,
        }
    }

    /// Advertises a bus topic as the logger records it: its `/node/port` topic, our JSON, and
    /// the type's JSON schema under its versioned name.
    pub fn advertise(&mut self, bus_topic: &str, ty: TopicType) -> anyhow::Result<()> {
        let schema = serde_json::to_vec(&ty.json_schema())?;
        let channel = ChannelBuilder::new(recording_io::mcap_topic(bus_topic))
            .context(&self.context)
            .message_encoding("json")
            .schema(Schema::new(ty.type_name(), "jsonschema", schema))
            .build_raw()
            .map_err(|e| anyhow::anyhow!("cannot advertise `{bus_topic}`: {e}"))?;
        self.own.insert(bus_topic.to_string(), channel);
        Ok(())
    }

    /// Serves one sample and its views.
    pub fn publish(&mut self, sample: &node_kit::AnySample) -> anyhow::Result<()> {
        let at = PartialMetadata { log_time: Some(sample.trace.capture_ns) };
        let Some(channel) = self.own.get(&sample.topic) else {
            anyhow::bail!("sample on `{}`, which was not advertised", sample.topic)
        };
        if channel.has_sinks() {
            self.scratch.clear();
            sample.write_json(&mut self.scratch);
            channel.log_with_meta(&self.scratch, at);
            self.logged += 1;
        }
        if !self.with_views {
            return Ok(());
        }
        // While no client listens to anything, views are not built (past each topic's first
        // sample, which advertises its views): a client that subscribes brings them back, and
        // views that appear later (a prediction's marker, once one is valid) are advertised then.
        let listened = || self.own.values().chain(self.views.values()).any(|c| c.has_sinks());
        if self.views_built_for.contains(&sample.topic) && !listened() {
            return Ok(());
        }
        self.views_built_for.insert(sample.topic.clone());
        let topic = recording_io::mcap_topic(&sample.topic);
        for view in recording_io::views_of(sample.ty, &topic, &sample.json(), &self.object_frame, &mut self.tf_frames) {
            let channel = match self.views.get(&view.topic) {
                Some(channel) => channel,
                None => {
                    let schema = view.message.schema();
                    let channel = ChannelBuilder::new(&view.topic)
                        .context(&self.context)
                        .message_encoding(view.message.message_encoding())
                        .schema(schema)
                        .build_raw()
                        .map_err(|e| anyhow::anyhow!("cannot advertise the view `{}`: {e}", view.topic))?;
                    self.views.entry(view.topic.clone()).or_insert(channel)
                }
            };
            if channel.has_sinks() {
                self.scratch.clear();
                view.message.encode(&mut self.scratch);
                channel.log_with_meta(&self.scratch, at);
                self.logged += 1;
            }
        }
        Ok(())
    }

    /// Topics advertised so far (own and views).
    pub fn topics(&self) -> Vec<String> {
        let mut topics: Vec<String> =
            self.own.values().chain(self.views.values()).map(|c| c.topic().to_string()).collect();
        topics.sort();
        topics
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{MocapFrame, Pose};

    fn frame_sample() -> node_kit::AnySample {
        let frame = MocapFrame::of_bodies(1, 5_000_000_000, &[(1, "hand", Pose::IDENTITY)]);
        node_kit::AnySample::new("source.mocap", frame, 5_000_000_100)
    }

    #[test]
    fn topics_are_advertised_as_the_logger_records_them_with_views_made_on_first_use() {
        let context = Context::new();
        let mut view = LiveView::new(context, &Config::default());
        view.advertise("source.mocap", TopicType::MocapFrame).unwrap();
        assert_eq!(view.topics(), ["/source/mocap"]);
        view.publish(&frame_sample()).unwrap();
        assert_eq!(view.topics(), ["/pose/hand", "/source/mocap", "/tf"]);
        // Nothing is encoded while no client listens.
        assert_eq!(view.logged, 0);
        let own = &view.own["source.mocap"];
        assert_eq!(own.message_encoding(), "json");
        assert_eq!(own.schema().unwrap().name, "mpf.MocapFrame.v1");
        assert_eq!(view.views["/tf"].schema().unwrap().encoding, "protobuf");
    }

    #[test]
    fn an_unadvertised_topic_is_an_error_not_a_silent_drop() {
        let mut view = LiveView::new(Context::new(), &Config::default());
        let e = view.publish(&frame_sample()).unwrap_err();
        assert!(e.to_string().contains("source.mocap"), "{e}");
    }

    #[test]
    fn views_can_be_switched_off() {
        let config = Config { views: false, ..Default::default() };
        let mut view = LiveView::new(Context::new(), &config);
        view.advertise("source.mocap", TopicType::MocapFrame).unwrap();
        view.publish(&frame_sample()).unwrap();
        assert_eq!(view.topics(), ["/source/mocap"]);
    }

    #[test]
    fn a_taken_port_moves_to_the_next_free_one() {
        let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = taken.local_addr().unwrap().port();
        let server = serve(&Context::new(), "127.0.0.1", port).unwrap();
        assert_ne!(server.port(), port);
        assert!(server.port() > port && server.port() <= port + PORT_SEARCH);
        server.stop().wait_blocking();
    }
}

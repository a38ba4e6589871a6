//! The link between hosts: inserted by `mpf run --host NAME` into the part of a graph placed on
//! several machines (`[hosts]`), never written in a pipeline file.
//!
//! The carrying itself is iceoryx2's link over Zenoh (`node_kit::zenoh_link`). This crate holds
//! what the link node decides: which topics, and when a peer has gone silent ([`Silence`]).

use bus_types::TopicType;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Duration;

/// The config `pipeline_spec::hosts::local_part` writes for the link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The pipeline's name: the hosts' links meet under `mpf/<run>`.
    pub run: String,
    /// This host.
    pub host: String,
    /// Zenoh endpoints to listen on.
    pub listen: Vec<String>,
    /// The other hosts' endpoints.
    pub connect: Vec<String>,
    /// Topics written here and read elsewhere.
    pub outgoing: Vec<String>,
    /// Topics written elsewhere and read here.
    pub incoming: Vec<String>,
    /// Topic -> type name, for every crossing topic.
    pub types: BTreeMap<String, String>,
    /// The longest (us) the link sleeps without a wake (a sample from this host's nodes or from
    /// another host wakes it at once): the pace of its housekeeping, discovery, manifests and
    /// the silence watch, and the fallback should a wake be missed (MPF_LINK_POLL_US overrides
    /// it, for benchmarks).
    #[serde(default = "default_poll_us")]
    pub poll_us: u64,
}

fn default_poll_us() -> u64 {
    std::env::var("MPF_LINK_POLL_US").ok().and_then(|v| v.parse().ok()).unwrap_or(5_000)
}

impl Config {
    /// Every crossing topic with its type and direction (true: outgoing).
    pub fn topics(&self) -> anyhow::Result<Vec<(String, TopicType, bool)>> {
        let mut topics = Vec::new();
        for (topic, outgoing) in self.outgoing.iter().map(|t| (t, true)).chain(self.incoming.iter().map(|t| (t, false)))
        {
            let name = self.types.get(topic).ok_or_else(|| anyhow::anyhow!("no type given for topic `{topic}`"))?;
            let ty =
                TopicType::from_name(name).ok_or_else(|| anyhow::anyhow!("topic `{topic}`: unknown type `{name}`"))?;
            topics.push((topic.clone(), ty, outgoing));
        }
        Ok(topics)
    }
}

/// What the pipeline validator knows of this kind (declared beside `local_part`, which adds
/// it: `mpf` knows the kind without linking Zenoh).
pub use pipeline_spec::hosts::LINK_DESCRIPTOR as DESCRIPTOR;

/// How long a topic or a peer may be silent before the link says so.
pub const SILENCE: Duration = Duration::from_secs(1);

/// Silence on what this host receives from the others: one alert when a topic or a peer has
/// said nothing for [`SILENCE`], one line when it speaks again.
#[derive(Debug, Default)]
pub struct Silence {
    /// Per watched thing: silent for how long as of the last check, and whether reported.
    quiet: BTreeMap<String, (Duration, bool)>,
}

/// A change worth telling the person running the graph.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Change {
    WentSilent(String),
    Resumed(String, Duration),
}

impl Silence {
    /// Something was heard from `what` (a topic's sample, a peer's manifest).
    pub fn heard(&mut self, what: &str) -> Option<Change> {
        let (quiet, reported) = self.quiet.insert(what.to_string(), (Duration::ZERO, false)).unwrap_or_default();
        reported.then(|| Change::Resumed(what.to_string(), quiet))
    }

    /// Time passed (`dt`) for everything watched (`watched`: registered on first sight).
    pub fn tick<'a>(&mut self, watched: impl IntoIterator<Item = &'a str>, dt: Duration) -> Vec<Change> {
        let mut changes = Vec::new();
        for what in watched {
            let (quiet, reported) = self.quiet.entry(what.to_string()).or_default();
            *quiet += dt;
            if *quiet >= SILENCE && !*reported {
                *reported = true;
                changes.push(Change::WentSilent(what.to_string()));
            }
        }
        changes
    }
}

/// Topics that stream (not trial annotations or a controller's rate-limited commands) and
/// come in from another host: a second without one means the writer or the way to it is gone.
pub fn streamed_topics(topics: &[(String, TopicType, bool)]) -> Vec<String> {
    topics
        .iter()
        .filter(|(_, ty, outgoing)| {
            !outgoing && !matches!(ty, TopicType::TrialAnnotation | TopicType::ControllerCommand)
        })
        .map(|(topic, _, _)| topic.clone())
        .collect()
}

/// The alert for something gone silent: a peer host's link (`host <name>`) or a topic.
pub fn silence_alert(config: &Config, what: &str) -> String {
    let endpoints = config.connect.join(", ");
    match what.strip_prefix("host ") {
        Some(peer) => format!(
            "host `{}`: the link of host `{peer}` has not been heard for 1 s (at {endpoints}); this host keeps running",
            config.host
        ),
        None => format!(
            "host `{}`: no samples on {what} for 1 s; check that the host writing it runs its part (`mpf run ... --host NAME`) and that {endpoints} is reachable",
            config.host
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_silent_topic_is_reported_once_within_a_second_and_its_return_once() {
        let mut silence = Silence::default();
        let step = Duration::from_millis(100);
        let mut changes = Vec::new();
        for _ in 0..9 {
            changes.extend(silence.tick(["a.out"], step));
        }
        assert!(changes.is_empty(), "0.9 s is not yet silence");
        changes.extend(silence.tick(["a.out"], step));
        assert_eq!(changes, [Change::WentSilent("a.out".into())]);
        assert!(silence.tick(["a.out"], step * 20).is_empty(), "reported once");
        assert_eq!(silence.heard("a.out"), Some(Change::Resumed("a.out".into(), Duration::from_millis(3000))));
        assert_eq!(silence.heard("a.out"), None);
    }

    #[test]
    fn the_config_names_every_crossing_topic_with_its_type() {
        let config = Config {
            run: "demo".into(),
            host: "a".into(),
            listen: vec![],
            connect: vec![],
            outgoing: vec!["transformer.hand_in_object".into()],
            incoming: vec!["infer.prediction".into()],
            types: BTreeMap::from([
                ("transformer.hand_in_object".into(), "HandInObject".into()),
                ("infer.prediction".into(), "GraspPrediction".into()),
            ]),
            poll_us: 100,
        };
        let topics = config.topics().unwrap();
        assert_eq!(topics[0], ("transformer.hand_in_object".into(), TopicType::HandInObject, true));
        assert_eq!(topics[1], ("infer.prediction".into(), TopicType::GraspPrediction, false));
    }
}
